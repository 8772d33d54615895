; Screw disassembly of an EV battery pack: the robot action primitives of Fig. 4 of the paper
; (Peng et al., "Industrial-grade trustworthy embodied system for power battery disassembly based
; on the disassembly NeuroSymbolic World Model"), for the MAU (sleeve end-effector) and the SAU
; (cutting tool), lifted over robots, screws and sleeves so that one problem is one pack of N
; screws worked by the robots of the cell.
;
; Reading guide
; - Every predicate of Fig. 4 is a neural predicate in the paper: the runtime observes it. The
;   effects below are the EXPECTED effects that planning assumes; what the neural predicates
;   observe after a primitive decides (execution monitor, eq. 12-13), as in the paper's
;   rusted-screw example. Nothing here claims the world behaves as planned.
; - Fig. 4 writes every predicate without arguments ("the target", "the end-effector"). Here a
;   predicate about the target takes the screw, and a predicate about an end-effector also takes
;   the robot that carries it: near_screw, above_screw, pattern, target_aim, clamped, cutter_on
;   and mounted say WHICH robot's tool is where. Without that, the SAU's cut would leave the
;   MAU's stale alignment (target_aim) standing, and two tools could be "at" one screw at once.
; - Plans therefore name the robot of every step, e.g. (move mau s1). The paper's planner is
;   robot-agnostic (eq. 8) and assigns robots afterwards (eq. 9); with one robot per tool kind
;   erasing the robot argument gives that plan back. The Task Assignment Agent still checks each
;   step against the live competency libraries (eq. 9, rule 17), finds the collaboration
;   boundaries (eq. 10) and inserts the coordination segments (eq. 11).
; - Competency libraries (Fig. 4) are static facts of the problem: (sleeve_unit ?r) for the
;   robot with the sleeve end-effector, force sensor and camera (aim_f, recognize, insert,
;   quick_dis, clean_obs, change, disassemble), (cutter_unit ?r) for the robot with the cutter
;   (aim, insert_cut, cut); move, retreat and aim_v need neither (Fig. 4: both robots).
;   (available ?r) is static too: a robot the runtime reports unavailable is left out of the
;   next replan, so grounding drops its primitives (the "dynamically maintained" libraries of
;   eq. 9).
; - Bookkeeping atoms, kept by the runtime from the commands it ran rather than perceived:
;   (engaged ?r ?s) "?r was sent to ?s and has not left it", (tool_free ?r) "?r is engaged at no
;   screw", and (mounted ?r ?v). They tie a robot to its screw even when a neural predicate
;   misreports where the tool is, so that every observed failure of a primitive leaves a way
;   back (retreat, then approach again).
; - Two robots meet at a screw only in the hand-over of a rusted screw (aim, insert_cut, cut):
;   the MAU stays engaged and keeps its alignment while the coordination segment moves it aside
;   (eq. 11, 14: separation checked on live poses) and back; the monitor checks the MAU's
;   alignment on observation before its insert, and replans (aim_f, or retreat and approach)
;   when the return did not restore it. A planned retreat-and-return instead would cost four
;   primitives per rusted screw that the delete relaxation cannot see (the MAU's first approach
;   and alignment already "hold" in it), and A* with LM-cut would drown in them.
; - Fig. 4's target_match ("the mounted sleeve fits the screw") and exist_sleeve ("a sleeve that
;   fits exists in the rack") are not stored as atoms: a stored target_match would go stale for
;   every other screw when the sleeve is changed. They are expressed with sleeve objects:
;   target_match(r, s) = (mounted ?r ?v) and (fits ?v ?s); exist_sleeve(s) = some ?v with
;   (fits ?v ?s).
; - Requirements: STRIPS, typing, negative preconditions. No equality is needed: the two sleeve
;   arguments of `change` can never be equal in an applicable grounding (see there).

(define (domain battery-disassembly)
  (:requirements :strips :typing :negative-preconditions)

  (:types screw sleeve robot)

  (:predicates
    (have_coarse_pose ?s - screw)     ; rule 1: coarse pose known (cloud layer / global camera)
    (near_screw ?r - robot ?s - screw)   ; rule 2: ?r's end-effector is near ?s
    (above_screw ?r - robot ?s - screw)  ; rule 3: ?r's end-effector hovers coaxially above ?s
    (pattern ?r - robot ?s - screw)      ; rules 4-5: ?r's camera found the visual pattern of ?s
    (target_aim ?r - robot ?s - screw)   ; rule 6: ?r's tool is aligned on the precise pose of ?s
    (target_clear ?s - screw)         ; rule 12: no obstacle around ?s
    (complete_recognize ?s - screw)   ; rule 7: type, size and corrosion of ?s recognised
    (target_rust ?s - screw)          ; rules 8, 13: ?s is rusted or damaged (non-detachable)
    (clamped ?r - robot ?s - screw)      ; ?r's sleeve is fitted on ?s
    (cutter_on ?r - robot ?s - screw)    ; ?r's cutter is fed into ?s
    (disassembled ?s - screw)         ; rule 14
    (familiar_scenes ?s - screw)      ; rule 11: ?s matches a scene disassembled before
    (mounted ?r - robot ?v - sleeve)     ; ?v is on ?r's quick-change interface
    (fits ?v - sleeve ?s - screw)     ; ?v matches the head of ?s (rule 9)
    (engaged ?r - robot ?s - screw)      ; bookkeeping: ?r was sent to ?s and has not left
    (tool_free ?r - robot)            ; bookkeeping: ?r is engaged at no screw
    (available ?r - robot)            ; static: ?r can be given primitives
    (sleeve_unit ?r - robot)          ; static: ?r carries the sleeve end-effector (Fig. 2a)
    (cutter_unit ?r - robot))         ; static: ?r carries the cutting tool (Fig. 2b)

  ; Move (both robots): approach a screw. Fig. 4: pre have_coarse_pose, ~near_screw; eff
  ; near_screw, above_screw. Lifted over screws, nothing would stop a plan from being "near"
  ; several screws at once and interleaving their primitives, which one end-effector cannot do:
  ; (tool_free ?r) serialises a robot's work and (engaged ?r ?s) records where it was sent.
  ; Fig. 4's ~near_screw is replaced by tool_free: a free robot may approach even when a neural
  ; predicate still reports it near the screw it just left (a stale observation must not strand
  ; it). (not (disassembled ?s)) keeps the tool away from screws already removed (rule 14).
  (:action move
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (tool_free ?r) (have_coarse_pose ?s)
                       (not (disassembled ?s)))
    :effect (and (not (tool_free ?r)) (engaged ?r ?s) (near_screw ?r ?s) (above_screw ?r ?s)))

  ; Retreat (both robots): Fig. 4's Move also means "move away from the target bolt". The robot
  ; leaves ?s for a stand-off pose: every fact about its end-effector at ?s is gone (a sleeve or
  ; cutter still on the screw is pulled off), the screw is free for another end-effector, and
  ; the robot is free for another screw. It is the way back from any observed failure at a
  ; screw (a missed insertion, a displaced tool, a lost alignment): retreat, approach again.
  ; disassemble and quick_dis end with the same retreat (the arm leaves with the removed screw).
  (:action retreat
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (engaged ?r ?s))
    :effect (and (not (engaged ?r ?s)) (tool_free ?r)
                 (not (near_screw ?r ?s)) (not (above_screw ?r ?s)) (not (pattern ?r ?s))
                 (not (target_aim ?r ?s)) (not (clamped ?r ?s)) (not (cutter_on ?r ?s))))

  ; Aim_V (both robots): visual fine positioning, tried first (rule 4). As in Fig. 4, with the
  ; robot's own pattern and alignment; (engaged ?r ?s) ties it to the screw the robot was sent
  ; to. Unlike Fig. 4 it also needs (target_clear ?s): a camera cannot estimate the pose of a
  ; head an obstacle covers, so a known obstacle is cleaned away first (without it a planner may
  ; put aim_v before clean_obs again after every failed look).
  (:action aim_v
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (engaged ?r ?s) (near_screw ?r ?s) (target_clear ?s)
                       (not (pattern ?r ?s)) (not (target_aim ?r ?s)))
    :effect (and (pattern ?r ?s) (above_screw ?r ?s) (target_aim ?r ?s)))

  ; Aim_F (MAU): force-based fine positioning, only after vision ran (pattern, rule 5). Fig. 4
  ; requires ~above_screw although move and aim_v both give above_screw; we keep that as written:
  ; aim_f is the recovery after an insertion that went down (insert deletes above_screw) and
  ; missed, so that target_aim is observed false while the tool is at contact height. That is
  ; the paper's example: {move, aim_v, recognize, insert, disassemble}, clamped observed false
  ; after insert -> replan {aim_f, insert, disassemble}.
  (:action aim_f
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (sleeve_unit ?r) (engaged ?r ?s) (pattern ?r ?s)
                       (near_screw ?r ?s) (not (above_screw ?r ?s)) (not (target_aim ?r ?s)))
    :effect (and (not (pattern ?r ?s)) (above_screw ?r ?s) (target_aim ?r ?s)))

  ; Recognize (MAU): type, size and corrosion of the screw. Fig. 4 lists target_match,
  ; exist_sleeve and ~target_rust as expected effects. A STRIPS delete of target_rust would let a
  ; plan "un-rust" a screw known to be rusted by looking at it, and target_match/exist_sleeve are
  ; sleeve facts here (see the header). Recognize therefore only adds complete_recognize: what it
  ; reveals (rust, head type) is observed, and planning under the closed-world assumption expects
  ; "not rusted" for a screw not known to be rusted -- the same optimistic expectation as Fig. 4.
  ; If the observation says rusted, insert's precondition fails and the monitor replans (cut).
  (:action recognize
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (sleeve_unit ?r) (engaged ?r ?s) (above_screw ?r ?s)
                       (target_aim ?r ?s) (target_clear ?s))
    :effect (and (complete_recognize ?s)))

  ; Insert (MAU): fit the sleeve ?v onto the screw. Fig. 4's target_match is
  ; (mounted ?r ?v) (fits ?v ?s).
  (:action insert
    :parameters (?r - robot ?s - screw ?v - sleeve)
    :precondition (and (available ?r) (sleeve_unit ?r) (engaged ?r ?s) (target_aim ?r ?s)
                       (above_screw ?r ?s) (complete_recognize ?s) (mounted ?r ?v) (fits ?v ?s)
                       (not (target_rust ?s)))
    :effect (and (clamped ?r ?s) (not (above_screw ?r ?s))))

  ; Quick_dis (MAU). Fig. 4: pre familiar_scenes, clamped; eff disassembled -- the same effect as
  ; disassemble, so unit-cost planning could pick either arbitrarily. We make the two exclusive on
  ; familiar_scenes: quick_dis for a familiar screw (rule 11), disassemble otherwise. Both also
  ; require ~target_rust (rule 8): a rusted screw must be cut before it is unscrewed. Both end
  ; with the retreat: the sleeve comes off with the screw, the arm leaves with it, and the robot
  ; and the screw's place are free again.
  (:action quick_dis
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (sleeve_unit ?r) (engaged ?r ?s) (familiar_scenes ?s)
                       (clamped ?r ?s) (not (disassembled ?s)) (not (target_rust ?s)))
    :effect (and (disassembled ?s)
                 (not (engaged ?r ?s)) (tool_free ?r)
                 (not (near_screw ?r ?s)) (not (above_screw ?r ?s)) (not (pattern ?r ?s))
                 (not (target_aim ?r ?s)) (not (clamped ?r ?s))))

  ; Clean_obs (MAU): clear obstacles around the screw. As in Fig. 4.
  (:action clean_obs
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (sleeve_unit ?r) (engaged ?r ?s) (above_screw ?r ?s)
                       (not (target_clear ?s)))
    :effect (and (target_clear ?s)))

  ; Change (MAU): replace the sleeve ?from by ?to, which fits ?s. Fig. 4: pre complete_recognize,
  ; exist_sleeve, ~target_match, ~target_rust; eff target_match. Here exist_sleeve is
  ; (fits ?to ?s), ~target_match is (not (fits ?from ?s)), and the effect swaps what is mounted.
  ; ?from = ?to is never applicable ((fits ?to ?s) and (not (fits ?from ?s)) contradict).
  ; (engaged ?r ?s): the sleeve is changed for the screw the robot works at; without it a plan
  ; could justify a change by any recognised screw the new sleeve happens to fit. The rack is
  ; reached from there and the robot comes back: change needs no other position.
  (:action change
    :parameters (?r - robot ?s - screw ?from - sleeve ?to - sleeve)
    :precondition (and (available ?r) (sleeve_unit ?r) (engaged ?r ?s) (complete_recognize ?s)
                       (mounted ?r ?from) (not (fits ?from ?s)) (fits ?to ?s)
                       (not (target_rust ?s)))
    :effect (and (not (mounted ?r ?from)) (mounted ?r ?to)))

  ; Disassemble (MAU): unscrew. Fig. 4: pre clamped, ~disassembled; eff disassembled. Exclusive
  ; with quick_dis on familiar_scenes, guarded by ~target_rust, and ends with the retreat (see
  ; quick_dis).
  (:action disassemble
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (sleeve_unit ?r) (engaged ?r ?s) (clamped ?r ?s)
                       (not (disassembled ?s)) (not (familiar_scenes ?s))
                       (not (target_rust ?s)))
    :effect (and (disassembled ?s)
                 (not (engaged ?r ?s)) (tool_free ?r)
                 (not (near_screw ?r ?s)) (not (above_screw ?r ?s)) (not (pattern ?r ?s))
                 (not (target_aim ?r ?s)) (not (clamped ?r ?s))))

  ; Aim (SAU): take over a recognised screw from the sleeve unit ?m that works at it: the cutter
  ; comes in on the precise pose that ?m estimated and shares in the coordination segment (pose
  ; sharing, rule 19), so ?m must be engaged and aligned there. Fig. 4 says aim "does not change
  ; the symbol space"; with robot identity it is what brings the SAU's own tool to the screw and
  ; aligns it (engaged, near_screw, above_screw, target_aim of the SAU), so it has those effects
  ; and needs the SAU free, like move.
  (:action aim
    :parameters (?r - robot ?s - screw ?m - robot)
    :precondition (and (available ?r) (cutter_unit ?r) (tool_free ?r) (complete_recognize ?s)
                       (sleeve_unit ?m) (engaged ?m ?s) (target_aim ?m ?s))
    :effect (and (not (tool_free ?r)) (engaged ?r ?s) (near_screw ?r ?s) (above_screw ?r ?s)
                 (target_aim ?r ?s)))

  ; Insert (SAU, cutting feed): feed the cutter into a rusted screw. Fig. 4 also requires
  ; target_match, a sleeve fact that does not apply to the cutter; we drop it. Fig. 4's effect
  ; is clamped; here the cutter has its own atom, (cutter_on ?r ?s): the MAU's sleeve is not on
  ; the screw, so disassemble must not see it clamped, and the delete relaxation of the
  ; heuristics sees that the MAU's insert is still needed after the cut.
  (:action insert_cut
    :parameters (?r - robot ?s - screw)
    :precondition (and (available ?r) (cutter_unit ?r) (engaged ?r ?s) (target_aim ?r ?s)
                       (above_screw ?r ?s) (complete_recognize ?s) (target_rust ?s))
    :effect (and (cutter_on ?r ?s) (not (above_screw ?r ?s))))

  ; Cut (SAU): slot the rusted head. Fig. 4: pre target_rust, clamped, ~above_screw; eff
  ; above_screw, complete_recognize, target_match, ~target_rust. Clamped is the cutter's
  ; (cutter_on ?r ?s) here (see insert_cut). Fig. 4's above_screw is the cutter withdrawing;
  ; here it withdraws and the SAU leaves the screw (the retreat's effects), because the MAU's
  ; sleeve comes next and the SAU may have another rusted screw to cut: a separate retreat would
  ; be one more step per rusted screw that the delete relaxation cannot see (tool_free of the
  ; SAU "holds" from the start). target_match becomes (fits ?v ?s) for the sleeve ?v mounted on
  ; the sleeve unit ?m: the slot is cut to the profile of the tool that will turn it.
  ; ~target_rust is the expected re-evaluation of detachability (rule 13), which the monitor
  ; checks against observation.
  (:action cut
    :parameters (?r - robot ?s - screw ?m - robot ?v - sleeve)
    :precondition (and (available ?r) (cutter_unit ?r) (engaged ?r ?s) (target_rust ?s)
                       (cutter_on ?r ?s) (not (above_screw ?r ?s)) (sleeve_unit ?m)
                       (mounted ?m ?v))
    :effect (and (complete_recognize ?s) (not (target_rust ?s)) (fits ?v ?s)
                 (not (engaged ?r ?s)) (tool_free ?r)
                 (not (near_screw ?r ?s)) (not (above_screw ?r ?s)) (not (pattern ?r ?s))
                 (not (target_aim ?r ?s)) (not (cutter_on ?r ?s))))
)
