//! Compliant contact simulation of a hexagon socket sleeve exploring a hexagon head.
//!
//! The robot runs a scripted exploration (approach along the axis, a circle while pressing, a
//! twist search) with the sleeve hung on a passive compliance (lateral springs, the axial
//! telescopic spring, a torsional spring). Contacts are penalty springs between sample points
//! of one body and the signed distance field of the other (sleeve points against the head and
//! the cover, head points against the sleeve's socket), with regularised Coulomb friction. The
//! compliance is solved quasi-statically every sub-step. Once the head is inside the socket
//! (seated, `clamped`), the controller presses the sleeve onto its axial stop and turns it in
//! the loosening direction until the measured torque reaches the test torque, which it then
//! holds. The same contact model carries that phase: the sleeve turns through the clearance
//! play until its flats bear on the head's, the drive's torsional spring winds up, and the
//! head, held by its thread's static friction, stays (a clamped screw: the trace stalls at the
//! test torque) or breaks away, keeps turning against the running torque and rises with the
//! pitch (the screw coming out). The sensor adds bias, drift, a random walk, white noise and
//! machine vibration.

use std::f64::consts::{FRAC_PI_6, PI, TAU};

use unbolt_datasets::{ForceLabels, ForceOutcome};

use crate::camera::SLEEVE_WALL_M;
use crate::force::params::ForceParams;
use crate::noise::{gaussian, mix64};

/// Shortest trace the exploration script fits into.
pub(crate) const MIN_STEPS: usize = unbolt_datasets::MIN_FORCE_STEPS;

/// Sub-steps per sample and quasi-static iterations per sub-step (more once seated, where the
/// head's turn joins the unknowns).
const SUBSTEPS: usize = 3;
const ITERATIONS: usize = 2;
const SEATED_ITERATIONS: usize = 6;
const HEAD_ITERATIONS: usize = 3;
/// Socket depth (m).
const SOCKET_DEPTH_M: f64 = 0.006;
/// Head insertion into the socket that counts as seated (m): past the mouth chamfer and the
/// head's own chamfer, so the flats are engaged.
const SEATED_DEPTH_M: f64 = 0.0018;
/// Outline points per depth of the head.
const HEAD_RING_POINTS: usize = 18;
/// Command overtravel past the believed head top during approach and circle (m), and during
/// the twist search.
const OVERTRAVEL_M: f64 = 0.002;
const TWIST_OVERTRAVEL_M: f64 = 0.0035;
/// Start of the approach before the believed head top (m).
const APPROACH_START_M: f64 = -0.0025;
/// Radius of the exploration circle (m).
const CIRCLE_M: f64 = 0.001;
/// Amplitude of the twist search (rad): covers the ±30° yaw range.
const TWIST_RAD: f64 = 35.0 * PI / 180.0;
/// Loosening rotation speed of the torque test (rad per step at 100 Hz: 30°/s), and the
/// drive's speed without load (150°/s).
const TEST_SPEED_RAD: f64 = 0.3 * PI / 180.0;
const FREE_SPEED_RAD: f64 = 1.5 * PI / 180.0;
/// Once seated the command goes this far past the believed head top (m), beyond the socket's
/// depth, so that the sleeve rests on its axial stop (the head top on the socket floor or the
/// mouth on the cover) with the telescopic spring compressed.
const SEATED_PRESS_M: f64 = SOCKET_DEPTH_M + 0.0015;
/// Steps the controller takes to press after seating before the torque test starts.
const SETTLE_STEPS: usize = 5;
/// Stiffening of the head-in-socket contacts once seated: the flats then bear on each other
/// along their length rather than at points on the chamfers, and the penalty stiffness of the
/// approach would let a test torque of a few N·m push the head through the socket's walls.
const FLAT_BEARING_FACTOR: f64 = 10.0;
/// Turn of the head beyond which the screw is coming out (rad).
const SCREW_OUT_TURN_RAD: f64 = 3.0 * PI / 180.0;
/// Sliding speed below which friction is scaled down (m/s).
const FRICTION_V_EPS: f64 = 0.0005;

type V = [f64; 3];

fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn scale(a: V, k: f64) -> V {
    [a[0] * k, a[1] * k, a[2] * k]
}

fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

type M = [[f64; 3]; 3];

fn mat_vec(m: &M, v: V) -> V {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn mat_t_vec(m: &M, v: V) -> V {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

fn mat_mul(a: &M, b: &M) -> M {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

fn rot_x(a: f64) -> M {
    let (s, c) = a.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

fn rot_y(a: f64) -> M {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

fn rot_z(a: f64) -> M {
    let (s, c) = a.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// Flat normals of a hexagon with flats parallel to x.
fn hex_normals() -> [[f64; 2]; 3] {
    [30f64, 90.0, 150.0].map(|d| {
        let a = d.to_radians();
        [a.cos(), a.sin()]
    })
}

/// max_i |n_i·p| and its gradient.
fn hex_dist(normals: &[[f64; 2]; 3], x: f64, y: f64) -> (f64, [f64; 2]) {
    let mut best = (f64::NEG_INFINITY, [0.0, 0.0]);
    for n in normals {
        let v = n[0] * x + n[1] * y;
        let a = v.abs();
        if a > best.0 {
            let s = if v >= 0.0 { 1.0 } else { -1.0 };
            best = (a, [n[0] * s, n[1] * s]);
        }
    }
    best
}

/// The head (screw frame G: z into the cover, origin at the top centre, head for 0 ≤ z ≤ H,
/// cover for z ≥ H) and the sleeve (frame S: z along the approach, mouth at z = 0, the socket
/// behind it for −D ≤ z ≤ 0).
struct Geometry {
    normals: [[f64; 2]; 3],
    half_af: f64,
    height: f64,
    chamfer_r: f64,
    sleeve_half_af: f64,
    mouth_chamfer: f64,
    sleeve_outer_r: f64,
}

impl Geometry {
    /// Signed distance (negative inside) to head ∪ cover, and the outward normal, in G.
    fn head_sdf(&self, p: V) -> (f64, V) {
        let (hd, g) = hex_dist(&self.normals, p[0], p[1]);
        let mut best = (hd - self.half_af, [g[0], g[1], 0.0]);
        let top = -p[2];
        if top > best.0 {
            best = (top, [0.0, 0.0, -1.0]);
        }
        let r = p[0].hypot(p[1]).max(1e-12);
        let (s30, c30) = FRAC_PI_6.sin_cos();
        let ch = s30 * (r - self.chamfer_r) - c30 * p[2];
        if ch > best.0 {
            best = (ch, [s30 * p[0] / r, s30 * p[1] / r, -c30]);
        }
        let bottom = p[2] - self.height;
        if bottom > best.0 {
            best = (bottom, [0.0, 0.0, 1.0]);
        }
        let cover = self.height - p[2];
        if cover < best.0 {
            best = (cover, [0.0, 0.0, -1.0]);
        }
        best
    }

    /// Signed distance to the sleeve's solid, and the outward normal, in S.
    fn sleeve_sdf(&self, q: V) -> (f64, V) {
        let (hd, g) = hex_dist(&self.normals, q[0], q[1]);
        // The socket cavity, widening over the mouth chamfer.
        let in_chamfer = q[2] > -self.mouth_chamfer;
        let widen = (self.mouth_chamfer + q[2]).max(0.0);
        let c_hex = hd - self.sleeve_half_af - widen;
        let (mut cav, mut cav_g) = if in_chamfer {
            let k = std::f64::consts::FRAC_1_SQRT_2;
            (c_hex * k, [g[0] * k, g[1] * k, -k])
        } else {
            (c_hex, [g[0], g[1], 0.0])
        };
        let c_depth = -SOCKET_DEPTH_M - q[2];
        if c_depth > cav {
            cav = c_depth;
            cav_g = [0.0, 0.0, -1.0];
        }
        let mut best = (-cav, scale(cav_g, -1.0));
        if q[2] > best.0 {
            best = (q[2], [0.0, 0.0, 1.0]);
        }
        let r = q[0].hypot(q[1]).max(1e-12);
        let outer = r - self.sleeve_outer_r;
        if outer > best.0 {
            best = (outer, [q[0] / r, q[1] / r, 0.0]);
        }
        best
    }
}

/// Contact wrench on the sleeve in the command frame C: force, moment about the sleeve origin,
/// and a diagonal stiffness estimate (x, y, z, rotation about z) for the quasi-static update.
struct ContactWrench {
    force: V,
    moment: V,
    stiffness: [f64; 4],
}

struct Sim<'a> {
    p: &'a ForceParams,
    geo: Geometry,
    sleeve_points: Vec<V>,
    head_points: Vec<V>,
    /// C_from_G rotation of the tilt alone, the head's yaw, and the translation, before the
    /// head turns.
    r_tilt: M,
    yaw: f64,
    t_cg: V,
    /// Distance of the head top ahead of the mouth beyond which nothing can touch (m).
    clear_margin: f64,
}

/// Sleeve pose in C: position and rotation about z.
#[derive(Debug, Clone, Copy)]
struct Pose {
    pos: V,
    psi: f64,
}

impl<'a> Sim<'a> {
    fn new(p: &'a ForceParams) -> Self {
        let h = &p.head;
        let half_af = h.across_flats_m / 2.0;
        let sleeve_half_af = half_af + h.clearance_m / 2.0;
        let geo = Geometry {
            normals: hex_normals(),
            half_af,
            height: h.height_m,
            chamfer_r: 0.95 * half_af,
            sleeve_half_af,
            mouth_chamfer: h.mouth_chamfer_m,
            sleeve_outer_r: sleeve_half_af * 2.0 / 3f64.sqrt() + SLEEVE_WALL_M,
        };
        let corner = |r: f64, k: usize| -> [f64; 2] {
            // Corners of a hexagon with flats parallel to x sit at 0°, 60°, …
            let a = k as f64 * PI / 3.0;
            [r * a.cos(), r * a.sin()]
        };
        let mut sleeve_points = Vec::new();
        let mouth = sleeve_half_af + h.mouth_chamfer_m;
        let ring = |half: f64, per_edge: usize, z: f64, out: &mut Vec<V>| {
            let rc = half * 2.0 / 3f64.sqrt();
            for k in 0..6 {
                let a = corner(rc, k);
                let b = corner(rc, k + 1);
                for j in 0..per_edge {
                    let t = j as f64 / per_edge as f64;
                    out.push([a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, z]);
                }
            }
        };
        ring(mouth, 3, 0.0, &mut sleeve_points);
        ring(sleeve_half_af, 2, -h.mouth_chamfer_m, &mut sleeve_points);
        ring(
            sleeve_half_af,
            1,
            -h.mouth_chamfer_m - 0.002,
            &mut sleeve_points,
        );
        for (rad, n) in [(mouth + 0.0005, 12), (mouth + 0.0015, 12)] {
            for k in 0..n {
                let a = TAU * (k as f64 + 0.5) / n as f64;
                sleeve_points.push([rad * a.cos(), rad * a.sin(), 0.0]);
            }
        }
        // The head's outline (hexagon cut by the top chamfer's cone) at several depths.
        let mut head_points = Vec::new();
        let tan30 = FRAC_PI_6.tan();
        for z in [0.0001, 0.0004, 0.0008, 0.0014, 0.0022] {
            let z = f64::min(z, h.height_m);
            let cone_r = geo.chamfer_r + z / tan30;
            for k in 0..HEAD_RING_POINTS {
                let a = TAU * k as f64 / HEAD_RING_POINTS as f64;
                // Distance to the hexagon's boundary along direction a.
                let (hd, _) = hex_dist(&geo.normals, a.cos(), a.sin());
                let r = (half_af / hd).min(cone_r);
                head_points.push([r * a.cos(), r * a.sin(), z]);
            }
        }
        let mis = &p.misalignment;
        let r_tilt = mat_mul(&rot_y(mis.tilt_y_rad), &rot_x(mis.tilt_x_rad));
        let reach = geo.sleeve_outer_r + mis.dx_m.hypot(mis.dy_m) + CIRCLE_M;
        let clear_margin = reach * mis.tilt_rad().sin() + 1e-4;
        Self {
            p,
            geo,
            sleeve_points,
            head_points,
            r_tilt,
            yaw: mis.yaw_rad,
            t_cg: [mis.dx_m, mis.dy_m, mis.dz_m],
            clear_margin,
        }
    }

    /// The head's frame in C (rotation, origin) once it has turned by `turn` about its axis
    /// (negative is loosening) and risen with the thread's pitch.
    fn head_frame(&self, turn: f64) -> (M, V) {
        let r = mat_mul(&self.r_tilt, &rot_z(self.yaw + turn));
        let rise = -self.p.screw.pitch_m * turn / TAU;
        // Rising is towards the sleeve: −z of the head frame.
        let t = add(self.t_cg, mat_vec(&self.r_tilt, [0.0, 0.0, -rise]));
        (r, t)
    }

    /// The contact wrench at sleeve pose `pose` with the head turned by `turn` (previous
    /// pose and turn `prev`, `prev_turn`, for friction: the sliding of each contact point
    /// relative to the head).
    /// `bearing` scales the stiffness of the head's contacts with the socket (see
    /// [`FLAT_BEARING_FACTOR`]).
    fn wrench(
        &self,
        pose: Pose,
        turn: f64,
        prev: Pose,
        prev_turn: f64,
        dt: f64,
        bearing: f64,
    ) -> ContactWrench {
        let (r_cg, t_cg) = self.head_frame(turn);
        let (r_cg_prev, t_cg_prev) = self.head_frame(prev_turn);
        let k = self.p.contact.contact_stiffness_n_per_m;
        let mu = self.p.contact.friction;
        let r_cs = rot_z(pose.psi);
        let r_cs_prev = rot_z(prev.psi);
        let mut out = ContactWrench {
            force: [0.0; 3],
            moment: [0.0; 3],
            stiffness: [0.0; 4],
        };
        // Nothing touches while the mouth is clear of the head: the head's top face, tilted
        // by at most the tilt range over the sleeve's radius, lies beyond it.
        let top_along_axis = t_cg[2] - pose.pos[2];
        if top_along_axis > self.clear_margin {
            return out;
        }
        let mut push = |point_c: V, f: V, n: V, k: f64| {
            let r = sub(point_c, pose.pos);
            out.force = add(out.force, f);
            out.moment = add(out.moment, cross(r, f));
            let m = cross(r, n);
            out.stiffness[0] += k * n[0] * n[0];
            out.stiffness[1] += k * n[1] * n[1];
            out.stiffness[2] += k * n[2] * n[2];
            out.stiffness[3] += k * m[2] * m[2];
        };
        // Sleeve points against the head and the cover.
        for &ps in &self.sleeve_points {
            let pc = add(mat_vec(&r_cs, ps), pose.pos);
            let pg = mat_t_vec(&r_cg, sub(pc, t_cg));
            let (d, ng) = self.geo.head_sdf(pg);
            if d >= 0.0 {
                continue;
            }
            let n = mat_vec(&r_cg, ng);
            let fn_mag = -k * d;
            let mut f = scale(n, fn_mag);
            // Friction against the sliding of this sleeve point over the head.
            let prev_c = add(mat_vec(&r_cs_prev, ps), prev.pos);
            let prev_g = mat_t_vec(&r_cg_prev, sub(prev_c, t_cg_prev));
            let v = scale(mat_vec(&r_cg, sub(pg, prev_g)), 1.0 / dt);
            let vt = sub(v, scale(n, dot(v, n)));
            let speed = dot(vt, vt).sqrt();
            if speed > 0.0 {
                f = add(f, scale(vt, -mu * fn_mag / (speed + FRICTION_V_EPS)));
            }
            push(pc, f, n, k);
        }
        // Head points against the socket.
        let k_head = k * bearing;
        let r_sc = [
            [r_cs[0][0], r_cs[1][0], r_cs[2][0]],
            [r_cs[0][1], r_cs[1][1], r_cs[2][1]],
            [r_cs[0][2], r_cs[1][2], r_cs[2][2]],
        ];
        for &pg in &self.head_points {
            let pc = add(mat_vec(&r_cg, pg), t_cg);
            let qs = mat_vec(&r_sc, sub(pc, pose.pos));
            let (d, ns) = self.geo.sleeve_sdf(qs);
            if d >= 0.0 {
                continue;
            }
            let n = mat_vec(&r_cs, ns);
            // The head pushes the sleeve along −n (into the sleeve's outward normal reversed).
            let f = scale(n, k_head * d);
            push(pc, f, n, k_head);
        }
        out
    }

    /// Whether the head has entered the socket.
    fn seated(&self, pose: Pose) -> bool {
        let top_c = self.t_cg;
        let r_cs = rot_z(pose.psi);
        let q = mat_t_vec(&r_cs, sub(top_c, pose.pos));
        // The flats must also be turned onto each other within twice the rotational play a
        // hexagon has in a socket of this clearance (≈ clearance·√3 / across-flats): the soft
        // penalty contacts of the approach would otherwise let a head "enter" turned.
        let play = 2.0 * self.p.head.clearance_m * 3f64.sqrt() / self.p.head.across_flats_m;
        let off = (self.yaw - pose.psi + FRAC_PI_6).rem_euclid(PI / 3.0) - FRAC_PI_6;
        q[2] < -SEATED_DEPTH_M
            && q[0].hypot(q[1]) < self.geo.sleeve_half_af
            && off.abs() < 2.0 * play
    }
}

/// Commanded pose (x, y, z, ψ) of the exploration script at fractional step `s`.
fn command(s: f64, steps: usize) -> (V, f64) {
    let t = s / steps as f64;
    let (a_end, b_end, c_end) = (0.25, 0.5, 0.85);
    if t < a_end {
        let z = APPROACH_START_M + (OVERTRAVEL_M - APPROACH_START_M) * (t / a_end);
        ([0.0, 0.0, z], 0.0)
    } else if t < b_end {
        let u = (t - a_end) / (b_end - a_end);
        let rho = CIRCLE_M * (4.0 * u).min(1.0) * (4.0 * (1.0 - u)).min(1.0);
        let th = TAU * u;
        ([rho * th.cos(), rho * th.sin(), OVERTRAVEL_M], 0.0)
    } else if t < c_end {
        let u = (t - b_end) / (c_end - b_end);
        let z = OVERTRAVEL_M + (TWIST_OVERTRAVEL_M - OVERTRAVEL_M) * (5.0 * u).min(1.0);
        ([0.0, 0.0, z], TWIST_RAD * (TAU * u).sin())
    } else {
        ([0.0, 0.0, TWIST_OVERTRAVEL_M + 0.0005], 0.0)
    }
}

/// The clamp test after seating: the command presses to [`SEATED_PRESS_M`] and, after
/// [`SETTLE_STEPS`], turns the sleeve in the loosening direction (−ψ) at [`TEST_SPEED_RAD`]
/// per step, slowing so that the measured torque reaches the test torque and then holding it.
#[derive(Debug, Clone, Copy)]
struct ClampTest {
    seated_step: usize,
    /// Commanded depth and turn when the sleeve seated.
    z_seat: f64,
    psi: f64,
    /// The command's turn at the start of the current step.
    psi_prev: f64,
}

impl ClampTest {
    /// The command for the next step, from the torque the sensor measured last (N·m, the
    /// drive's torsional spring; positive resists loosening).
    fn advance(&mut self, step: usize, measured_tz: f64, p: &ForceParams) {
        self.psi_prev = self.psi;
        if self.testing(step) {
            let k = p.contact.torsional_stiffness_nm_per_rad;
            let room = (p.screw.test_torque_nm - measured_tz) / k;
            // Unloaded (or wound the other way by the twist search) the drive turns at its
            // free speed; under load at the test speed.
            let speed = if measured_tz < 0.0 {
                FREE_SPEED_RAD
            } else {
                TEST_SPEED_RAD
            };
            self.psi -= room.clamp(0.0, speed);
        }
    }

    /// Whether the torque test (the turning) has started by step `step`.
    fn testing(&self, step: usize) -> bool {
        step >= self.seated_step + SETTLE_STEPS
    }

    /// The stiffening of the head-in-socket contacts at fraction `f` of step `step`: from
    /// the approach's to the flats' bearing over the settling steps, as the press seats the
    /// flats along their length.
    fn bearing(&self, step: usize, f: f64) -> f64 {
        let k = (step - self.seated_step) as f64 + f;
        1.0 + (FLAT_BEARING_FACTOR - 1.0) * (k / SETTLE_STEPS as f64).min(1.0)
    }

    /// Commanded pose at fraction `f` ∈ (0, 1] of step `step`.
    fn command(&self, step: usize, f: f64) -> (V, f64) {
        let k = (step - self.seated_step) as f64 + f;
        let u = (k / SETTLE_STEPS as f64).min(1.0);
        let z = self.z_seat + (SEATED_PRESS_M - self.z_seat) * u;
        (
            [0.0, 0.0, z],
            self.psi_prev + (self.psi - self.psi_prev) * f,
        )
    }
}

/// Simulates the wrench trace and labels of a parameter set.
pub(crate) fn simulate(p: &ForceParams) -> (Vec<[f32; 6]>, ForceLabels) {
    let sim = Sim::new(p);
    let c = &p.contact;
    let stiff = [
        c.lateral_stiffness_n_per_m,
        c.lateral_stiffness_n_per_m,
        c.axial_stiffness_n_per_m,
        c.torsional_stiffness_nm_per_rad,
    ];
    let mut u = [0.0f64; 4];
    let dt_sub = p.dt_s / SUBSTEPS as f64;
    let (pos0, psi0) = command(0.0, p.steps);
    let mut prev = Pose {
        pos: pos0,
        psi: psi0,
    };
    let mut clean: Vec<[f64; 6]> = Vec::with_capacity(p.steps);
    let mut clamp: Option<ClampTest> = None;
    // The head's turn about its axis and whether its thread has broken loose.
    let mut turn = 0.0f64;
    let mut broke_loose = false;
    let mut measured_tz = 0.0;
    for step in 0..p.steps {
        if let Some(t) = clamp.as_mut() {
            t.advance(step, measured_tz, p);
        }
        let iterations = if clamp.is_some() {
            SEATED_ITERATIONS
        } else {
            ITERATIONS
        };
        let mut moment = [0.0; 3];
        let mut pose = prev;
        let mut psi_cmd = 0.0;
        for sub_i in 0..SUBSTEPS {
            let f = (sub_i + 1) as f64 / SUBSTEPS as f64;
            let (pos_cmd, psi) = match &clamp {
                Some(t) => t.command(step, f),
                None => command(step as f64 + f, p.steps),
            };
            psi_cmd = psi;
            let prev_turn = turn;
            for _ in 0..iterations {
                pose = Pose {
                    pos: [pos_cmd[0] + u[0], pos_cmd[1] + u[1], pos_cmd[2] + u[2]],
                    psi: psi + u[3],
                };
                let bearing = clamp.map_or(1.0, |t| t.bearing(step, f));
                let w = sim.wrench(pose, turn, prev, prev_turn, dt_sub, bearing);
                let load = [w.force[0], w.force[1], w.force[2], w.moment[2]];
                for i in 0..4 {
                    let residual = load[i] - stiff[i] * u[i];
                    u[i] += 0.9 * residual / (stiff[i] + w.stiffness[i]);
                }
                moment = w.moment;
            }
            pose = Pose {
                pos: [pos_cmd[0] + u[0], pos_cmd[1] + u[1], pos_cmd[2] + u[2]],
                psi: psi + u[3],
            };
            // The loosening torque on the head is the contacts' moment on the sleeve about the
            // axis, reversed: the head turns while it exceeds the thread's friction — the
            // breakaway torque until it first moves, the running torque after — until the
            // contacts carry no more than that (Newton steps on the contacts' torsional
            // stiffness, the sleeve held).
            let testing = clamp.is_some_and(|t| t.testing(step));
            for _ in 0..if testing { HEAD_ITERATIONS } else { 0 } {
                let w = sim.wrench(pose, turn, prev, prev_turn, dt_sub, FLAT_BEARING_FACTOR);
                let loosening = w.moment[2];
                let friction = if broke_loose {
                    p.screw.running_nm
                } else {
                    p.screw.breakaway_nm
                };
                if loosening <= friction || w.stiffness[3] <= 0.0 {
                    break;
                }
                broke_loose = true;
                turn -= 0.9 * (loosening - p.screw.running_nm) / w.stiffness[3];
            }
            prev = pose;
        }
        // What the sensor sees: the compliance's spring forces and the contact moments, in the
        // sensor frame (turned with the commanded ψ, lever arm along the axis).
        let f_c = [stiff[0] * u[0], stiff[1] * u[1], stiff[2] * u[2]];
        let r_sc = rot_z(-psi_cmd);
        let f = mat_vec(&r_sc, f_c);
        let mut m = mat_vec(&r_sc, moment);
        m[0] -= c.lever_m * f[1];
        m[1] += c.lever_m * f[0];
        m[2] = stiff[3] * u[3];
        measured_tz = m[2];
        let w = [f[0], f[1], f[2], m[0], m[1], m[2]];
        clean.push(w);
        if clamp.is_none() && sim.seated(pose) {
            clamp = Some(ClampTest {
                seated_step: step,
                z_seat: pos_cmd_z(step, p.steps),
                psi: psi_cmd,
                psi_prev: psi_cmd,
            });
        }
    }
    let seated_step = clamp.map(|t| t.seated_step);
    let outcome = match seated_step {
        None => ForceOutcome::NotSeated,
        Some(_) if -turn >= SCREW_OUT_TURN_RAD => ForceOutcome::ScrewOut,
        Some(_) => ForceOutcome::Seated,
    };
    let wrench = add_sensor_noise(p, &clean);
    let labels = ForceLabels {
        misalignment: p.misalignment,
        outcome,
        seated: seated_step.is_some(),
        screw_out: outcome == ForceOutcome::ScrewOut,
        seated_step,
    };
    (wrench, labels)
}

/// The scripted command's depth at the end of step `step`.
fn pos_cmd_z(step: usize, steps: usize) -> f64 {
    command(step as f64 + 1.0, steps).0[2]
}

fn add_sensor_noise(p: &ForceParams, clean: &[[f64; 6]]) -> Vec<[f32; 6]> {
    let nz = &p.noise;
    let seed = nz.noise_seed;
    let mut walk = [0.0f64; 6];
    let phase: [f64; 3] = [0, 1, 2].map(|c| TAU * crate::noise::unit_f64(mix64(seed, 900 + c)));
    clean
        .iter()
        .enumerate()
        .map(|(t, w)| {
            let time = t as f64 * p.dt_s;
            let mut out = [0.0f32; 6];
            for c in 0..6 {
                let sigma = if c < 3 {
                    nz.force_sigma_n
                } else {
                    nz.torque_sigma_nm
                };
                let k = (t * 6 + c) as u64;
                let g = gaussian(mix64(seed, 4 * k), mix64(seed, 4 * k + 1));
                let g2 = gaussian(mix64(seed, 4 * k + 2), mix64(seed, 4 * k + 3));
                walk[c] += nz.random_walk * sigma * g2;
                let mut v = w[c] + nz.bias[c] + nz.drift_per_s[c] * time + walk[c] + sigma * g;
                if c < 3 {
                    v += nz.vibration_n * (TAU * nz.vibration_hz * time + phase[c]).sin();
                }
                out[c] = v as f32;
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::force::sample_force_params;
    use unbolt_datasets::{Distribution, Misalignment};

    fn quiet(m: Misalignment, loose: bool) -> ForceParams {
        let mut p = sample_force_params(Distribution::Lab, 1, 0, 150);
        p.misalignment = m;
        p.noise.force_sigma_n = 0.0;
        p.noise.torque_sigma_nm = 0.0;
        p.noise.bias = [0.0; 6];
        p.noise.drift_per_s = [0.0; 6];
        p.noise.random_walk = 0.0;
        p.noise.vibration_n = 0.0;
        p.screw.test_torque_nm = if loose {
            p.screw.breakaway_nm * 1.4
        } else {
            p.screw.breakaway_nm * 0.7
        };
        p
    }

    fn mis(dx: f64, dz: f64, yaw_deg: f64) -> Misalignment {
        Misalignment {
            dx_m: dx,
            dy_m: 0.0,
            dz_m: dz,
            tilt_x_rad: 0.0,
            tilt_y_rad: 0.0,
            yaw_rad: yaw_deg.to_radians(),
        }
    }

    #[test]
    fn an_aligned_sleeve_seats_and_a_far_one_does_not() {
        let (_, labels) = simulate(&quiet(mis(0.0, 0.0, 12.0), false));
        assert!(labels.seated, "{labels:?}");
        assert_eq!(labels.outcome, ForceOutcome::Seated);
        let (_, labels) = simulate(&quiet(mis(0.0028, 0.0, 12.0), false));
        assert!(!labels.seated, "{labels:?}");
    }

    #[test]
    fn a_loose_screw_comes_out_once_seated() {
        let (w, labels) = simulate(&quiet(mis(0.0003, 0.0, -20.0), true));
        assert_eq!(labels.outcome, ForceOutcome::ScrewOut, "{labels:?}");
        // After breakaway the torque falls back to the running torque (< breakaway).
        let p = quiet(mis(0.0003, 0.0, -20.0), true);
        let peak = w.iter().map(|s| s[5]).fold(f32::MIN, f32::max);
        let last = w.last().unwrap()[5];
        // The sensor reads the drive's spring, which trails the torque on the head by the
        // sub-step solve: within 10 %.
        assert!(f64::from(peak) >= 0.9 * p.screw.breakaway_nm, "peak {peak}");
        assert!(f64::from(last) < 0.8 * p.screw.breakaway_nm, "last {last}");
    }

    #[test]
    fn contact_starts_later_when_the_head_is_further_away() {
        let onset = |dz: f64| {
            let (w, _) = simulate(&quiet(mis(0.0015, dz, 25.0), false));
            w.iter().position(|s| s[2] < -1.0).unwrap()
        };
        // The approach runs at 4.5 mm over 37.5 steps (0.12 mm/step): 2 mm further ≈ 17 steps.
        let (near, far) = (onset(-0.001), onset(0.001));
        assert!(far > near + 12 && far < near + 22, "near {near}, far {far}");
    }

    #[test]
    fn lateral_force_points_along_the_offset() {
        // On the mouth chamfer the head pushes the sleeve away from itself: a head offset to
        // +x gives a reaction with negative x on the sleeve.
        let (w, _) = simulate(&quiet(mis(0.0006, 0.0, 25.0), false));
        let fx_mean = w[30..37].iter().map(|s| f64::from(s[0])).sum::<f64>() / 7.0;
        let fz_mean = w[30..37].iter().map(|s| f64::from(s[2])).sum::<f64>() / 7.0;
        assert!(fz_mean < -0.5, "fz {fz_mean}");
        assert!(fx_mean.abs() > 0.05, "fx {fx_mean}");
    }

    /// The clean trace of a seated sample from its seating step on.
    fn seated_tail(p: &ForceParams) -> (Vec<[f32; 6]>, ForceLabels, usize) {
        let (w, labels) = simulate(p);
        let s0 = labels.seated_step.expect("seats");
        (w, labels, s0)
    }

    #[test]
    fn a_clamped_screw_stalls_at_the_test_torque() {
        let p = quiet(mis(0.0002, 0.0, 8.0), false);
        let (w, labels, s0) = seated_tail(&p);
        assert_eq!(labels.outcome, ForceOutcome::Seated, "{labels:?}");
        let tz: Vec<f64> = w[s0..].iter().map(|s| f64::from(s[5])).collect();
        let peak = tz.iter().copied().fold(f64::MIN, f64::max);
        // The torque rises to the test torque (0.7 × breakaway here) and the trace's last ten
        // steps sit on it: the drive stalls against the clamped head.
        let test = p.screw.test_torque_nm;
        assert!(
            (peak - test).abs() < 0.05 * test,
            "peak {peak}, test {test}"
        );
        let tail = &tz[tz.len() - 10..];
        assert!(
            tail.iter().all(|t| (t - test).abs() < 0.05 * test),
            "tail {tail:?}, test {test}"
        );
        assert!(peak < p.screw.breakaway_nm);
    }

    #[test]
    fn clamped_or_coming_out_follows_the_torques_not_a_flag() {
        // A test torque above the breakaway torque turns the head out; below it the head holds,
        // whatever the sampler meant the screw to be.
        let mut p = quiet(mis(0.0002, 0.0, 8.0), false);
        p.screw.test_torque_nm = 1.3 * p.screw.breakaway_nm;
        let (w, labels, s0) = seated_tail(&p);
        assert_eq!(labels.outcome, ForceOutcome::ScrewOut, "{labels:?}");
        // The torque peaks near the breakaway torque, then falls to the running torque; the
        // rising head pushes the sleeve back (Fz more negative than when it seated).
        let tz: Vec<f64> = w[s0..].iter().map(|s| f64::from(s[5])).collect();
        let peak = tz.iter().copied().fold(f64::MIN, f64::max);
        assert!(
            peak > 0.9 * p.screw.breakaway_nm && peak < 1.15 * p.screw.breakaway_nm,
            "peak {peak}, breakaway {}",
            p.screw.breakaway_nm
        );
        let last = *tz.last().unwrap();
        assert!(
            last < 0.5 * (p.screw.breakaway_nm + p.screw.running_nm),
            "last {last}, running {}",
            p.screw.running_nm
        );
        let mut q = p.clone();
        q.screw.test_torque_nm = 0.9 * q.screw.breakaway_nm;
        let (_, held, _) = seated_tail(&q);
        assert_eq!(held.outcome, ForceOutcome::Seated, "{held:?}");
    }

    #[test]
    fn yaw_shows_in_the_seated_torque() {
        // Before the torque test, the drive's torsional spring holds the sleeve where the twist
        // search left it on the head's flats: its wind-up, the measured Tz, depends on the yaw.
        let settled_tz = |yaw_deg: f64| {
            let p = quiet(mis(0.0002, 0.0, yaw_deg), false);
            let (w, _, s0) = seated_tail(&p);
            w[s0 + 2..s0 + SETTLE_STEPS]
                .iter()
                .map(|s| f64::from(s[5]))
                .sum::<f64>()
                / (SETTLE_STEPS - 2) as f64
        };
        let (a, b) = (settled_tz(-15.0), settled_tz(12.0));
        // The lab sensor's torque noise is 2–4 mN·m.
        assert!((a - b).abs() > 0.05, "Tz {a} at −15°, {b} at 12°");
    }

    #[test]
    fn the_lever_arm_is_the_sleeves() {
        for i in 0..20 {
            let p = sample_force_params(Distribution::Line, 4, i, 150);
            assert_eq!(p.contact.lever_m, p.head.sleeve.sensor_to_mouth_m());
        }
    }
}
