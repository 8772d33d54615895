; Screw disassembly of an EV battery pack: the robot action primitives of Fig. 4 of the paper
; (Peng et al., "Industrial-grade trustworthy embodied system for power battery disassembly based
; on the disassembly NeuroSymbolic World Model"), for the MAU (sleeve end-effector) and the SAU
; (cutting tool), lifted over screws and sleeves so that one problem is one pack of N screws.
;
; Reading guide
; - Every predicate of Fig. 4 is a neural predicate in the paper: the runtime observes it. The
;   effects below are the EXPECTED effects that planning assumes; what the neural predicates
;   observe after a primitive decides (execution monitor, eq. 12-13), as in the paper's
;   rusted-screw example. Nothing here claims the world behaves as planned.
; - Fig. 4 writes every predicate without arguments ("the target"). Here a predicate about the
;   target takes the screw as an argument, and one bookkeeping atom, (tool_free), says that the
;   end-effector is at no unfinished screw (see move).
; - Fig. 4's target_match ("the mounted sleeve fits the screw") and exist_sleeve ("a sleeve that
;   fits exists in the rack") are not stored as atoms: a stored target_match would go stale for
;   every other screw when the sleeve is changed. They are expressed with sleeve objects:
;   target_match(s) = (mounted ?v) and (fits ?v ?s); exist_sleeve(s) = some ?v with (fits ?v ?s).
; - Plans are robot-agnostic (paper eq. 8): which robot executes a primitive is decided after
;   planning by the competency libraries (Fig. 4: move and aim_v: both robots; aim_f, recognize,
;   insert, quick_dis, clean_obs, change, disassemble: MAU; aim, insert_cut, cut: SAU).
; - Requirements: STRIPS, typing, negative preconditions. No equality is needed: the two sleeve
;   arguments of `change` can never be equal in an applicable grounding (see there).

(define (domain battery-disassembly)
  (:requirements :strips :typing :negative-preconditions)

  (:types screw sleeve)

  (:predicates
    (have_coarse_pose ?s - screw)     ; rule 1: coarse pose known (cloud layer / global camera)
    (near_screw ?s - screw)           ; rule 2: the end-effector is near ?s
    (above_screw ?s - screw)          ; rule 3: the end-effector hovers coaxially above ?s
    (pattern ?s - screw)              ; rules 4-5: the visual pattern of ?s was found
    (target_aim ?s - screw)           ; rule 6: precise pose of ?s estimated, tool aligned
    (target_clear ?s - screw)         ; rule 12: no obstacle around ?s
    (complete_recognize ?s - screw)   ; rule 7: type, size and corrosion of ?s recognised
    (target_rust ?s - screw)          ; rules 8, 13: ?s is rusted or damaged (non-detachable)
    (clamped ?s - screw)              ; a tool (sleeve or cutter) is fitted on ?s
    (disassembled ?s - screw)         ; rule 14
    (familiar_scenes ?s - screw)      ; rule 11: ?s matches a scene disassembled before
    (mounted ?v - sleeve)             ; ?v is on the MAU's quick-change interface
    (fits ?v - sleeve ?s - screw)     ; ?v matches the head of ?s (rule 9)
    (tool_free))                      ; the end-effector is at no unfinished screw

  ; Move (both robots): approach a screw. Fig. 4: pre have_coarse_pose, ~near_screw; eff
  ; near_screw, above_screw. Lifted over screws, nothing would stop a plan from being "near"
  ; several screws at once and interleaving their primitives, which one end-effector cannot do.
  ; (tool_free) serialises the work: move takes the free tool to one screw, disassemble or
  ; quick_dis frees it again (the arm retracts with the removed screw: Fig. 4's "move away").
  ; tool_free is observable like the neural predicates -- the end-effector is at no unfinished
  ; screw -- so a displaced tool is re-approached by planning move again from what is observed.
  ; (not (disassembled ?s)) keeps the tool away from screws already removed (rule 14).
  (:action move
    :parameters (?s - screw)
    :precondition (and (tool_free) (have_coarse_pose ?s) (not (near_screw ?s))
                       (not (disassembled ?s)))
    :effect (and (not (tool_free)) (near_screw ?s) (above_screw ?s)))

  ; Aim_V (both robots): visual fine positioning, tried first (rule 4). As in Fig. 4.
  (:action aim_v
    :parameters (?s - screw)
    :precondition (and (not (pattern ?s)) (near_screw ?s) (not (target_aim ?s)))
    :effect (and (pattern ?s) (above_screw ?s) (target_aim ?s)))

  ; Aim_F (MAU): force-based fine positioning, only after vision ran (pattern, rule 5). Fig. 4
  ; requires ~above_screw although move and aim_v both give above_screw; we keep that as written:
  ; aim_f is the recovery after an insertion that went down (insert deletes above_screw) and
  ; missed, so that target_aim is observed false while the tool is at contact height. That is
  ; the paper's example: {move, aim_v, recognize, insert, disassemble}, clamped observed false
  ; after insert -> replan {aim_f, insert, disassemble}.
  (:action aim_f
    :parameters (?s - screw)
    :precondition (and (pattern ?s) (near_screw ?s) (not (above_screw ?s)) (not (target_aim ?s)))
    :effect (and (not (pattern ?s)) (above_screw ?s) (target_aim ?s)))

  ; Recognize (MAU): type, size and corrosion of the screw. Fig. 4 lists target_match,
  ; exist_sleeve and ~target_rust as expected effects. A STRIPS delete of target_rust would let a
  ; plan "un-rust" a screw known to be rusted by looking at it, and target_match/exist_sleeve are
  ; sleeve facts here (see the header). Recognize therefore only adds complete_recognize: what it
  ; reveals (rust, head type) is observed, and planning under the closed-world assumption expects
  ; "not rusted" for a screw not known to be rusted -- the same optimistic expectation as Fig. 4.
  ; If the observation says rusted, insert's precondition fails and the monitor replans (cut).
  (:action recognize
    :parameters (?s - screw)
    :precondition (and (above_screw ?s) (target_aim ?s) (target_clear ?s))
    :effect (and (complete_recognize ?s)))

  ; Insert (MAU): fit the sleeve ?v onto the screw. Fig. 4's target_match is
  ; (mounted ?v) (fits ?v ?s).
  (:action insert
    :parameters (?s - screw ?v - sleeve)
    :precondition (and (target_aim ?s) (above_screw ?s) (complete_recognize ?s)
                       (mounted ?v) (fits ?v ?s) (not (target_rust ?s)))
    :effect (and (clamped ?s) (not (above_screw ?s))))

  ; Quick_dis (MAU). Fig. 4: pre familiar_scenes, clamped; eff disassembled -- the same effect as
  ; disassemble, so unit-cost planning could pick either arbitrarily. We make the two exclusive on
  ; familiar_scenes: quick_dis for a familiar screw (rule 11), disassemble otherwise. Both also
  ; require ~target_rust (rule 8): the cutter's insert_cut also sets clamped, and a rusted screw
  ; must be cut before it is unscrewed. Both release the tool: the sleeve comes off with the
  ; screw (delete clamped), the arm retracts (delete near_screw) and is free for the next screw.
  (:action quick_dis
    :parameters (?s - screw)
    :precondition (and (familiar_scenes ?s) (clamped ?s) (not (disassembled ?s))
                       (not (target_rust ?s)))
    :effect (and (disassembled ?s) (not (clamped ?s)) (not (near_screw ?s)) (tool_free)))

  ; Clean_obs (MAU): clear obstacles around the screw. As in Fig. 4.
  (:action clean_obs
    :parameters (?s - screw)
    :precondition (and (above_screw ?s) (not (target_clear ?s)))
    :effect (and (target_clear ?s)))

  ; Change (MAU): replace the sleeve ?from by ?to, which fits ?s. Fig. 4: pre complete_recognize,
  ; exist_sleeve, ~target_match, ~target_rust; eff target_match. Here exist_sleeve is
  ; (fits ?to ?s), ~target_match is (not (fits ?from ?s)), and the effect swaps what is mounted.
  ; ?from = ?to is never applicable ((fits ?to ?s) and (not (fits ?from ?s)) contradict).
  (:action change
    :parameters (?s - screw ?from - sleeve ?to - sleeve)
    :precondition (and (complete_recognize ?s) (mounted ?from) (not (fits ?from ?s))
                       (fits ?to ?s) (not (target_rust ?s)))
    :effect (and (not (mounted ?from)) (mounted ?to)))

  ; Disassemble (MAU): unscrew. Fig. 4: pre clamped, ~disassembled; eff disassembled. Exclusive
  ; with quick_dis on familiar_scenes and guarded by ~target_rust (see quick_dis).
  (:action disassemble
    :parameters (?s - screw)
    :precondition (and (clamped ?s) (not (disassembled ?s)) (not (familiar_scenes ?s))
                       (not (target_rust ?s)))
    :effect (and (disassembled ?s) (not (clamped ?s)) (not (near_screw ?s)) (tool_free)))

  ; Aim (SAU): "does not change the symbol space" (Fig. 4), so no effect. The SAU aims at the
  ; pose the MAU shares with it; a planner never needs it, and the task assignment runs it inside
  ; the coordination segment that hands a screw over to the SAU. It requires the shared precise
  ; pose (target_aim), which Fig. 4 leaves unstated.
  (:action aim
    :parameters (?s - screw)
    :precondition (and (target_aim ?s))
    :effect (and))

  ; Insert (SAU, cutting feed): approach a rusted screw with the cutter. Fig. 4 also requires
  ; target_match, a sleeve fact that does not apply to the cutter; we drop it.
  (:action insert_cut
    :parameters (?s - screw)
    :precondition (and (target_aim ?s) (above_screw ?s) (complete_recognize ?s) (target_rust ?s))
    :effect (and (clamped ?s) (not (above_screw ?s))))

  ; Cut (SAU): slot the rusted head. Fig. 4: pre target_rust, clamped, ~above_screw; eff
  ; above_screw, complete_recognize, target_match, ~target_rust. Two decisions: (1) the cutter
  ; withdraws (delete clamped), because Fig. 4's effects are exactly the preconditions of the MAU's
  ; insert, so the MAU must fit its sleeve afterwards; otherwise disassemble would unscrew what
  ; the cutter holds. (2) target_match becomes (fits ?v ?s) for the sleeve ?v mounted on the MAU:
  ; the slot is cut to the profile of the tool that will turn it. ~target_rust is the expected
  ; re-evaluation of detachability (rule 13), which the monitor checks against observation.
  (:action cut
    :parameters (?s - screw ?v - sleeve)
    :precondition (and (target_rust ?s) (clamped ?s) (not (above_screw ?s)) (mounted ?v))
    :effect (and (above_screw ?s) (complete_recognize ?s) (not (target_rust ?s))
                 (not (clamped ?s)) (fits ?v ?s)))
)
