//! Closed-form inverse kinematics of UR-type arms (three parallel shoulder/elbow/wrist-1 axes,
//! spherical-offset wrist): up to 8 branches, shoulder × wrist × elbow.
//!
//! The derivation follows the standard DH structure of the arm (Hawkins 2013, "Analytic inverse
//! kinematics for the Universal Robots UR-5/UR-10 arms"), written here as three subproblems:
//! 1. q1 from the wrist centre p₀₅ = p₀₆ − d6·z₆: its component along z₁ must equal d4.
//! 2. q5 and q6 from the z₁ row of R₀₆, which is (sin q5·cos q6, −sin q5·sin q6, cos q5).
//! 3. q2, q3, q4 from the planar 2R chain left in T₁₄ = A₁⁻¹·T₀₆·A₆⁻¹·A₅⁻¹.

use std::f64::consts::TAU;

use crate::chain::{DhChain, Frame};
use crate::pose::normalize_angle;

/// Below this |sin q5| the wrist is singular: q6 and q2+q3+q4 only matter through their sum,
/// and q6 is set to the caller's hint.
const WRIST_SINGULAR_EPS: f64 = 1e-10;
/// How far (relative) a squared distance may fall below a workspace boundary through rounding
/// and still be taken as on the boundary.
const BOUNDARY_EPS: f64 = 1e-10;
/// Two branches closer than this in every joint are the same solution.
const DISTINCT_EPS: f64 = 1e-9;

/// The link lengths of a UR-type arm, checked once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct UrGeometry {
    a2: f64,
    a3: f64,
    d4: f64,
    d6: f64,
}

impl UrGeometry {
    /// The geometry, or `None` if the chain is not UR-shaped.
    pub(crate) fn of(chain: &DhChain) -> Option<Self> {
        use std::f64::consts::FRAC_PI_2;
        let j = chain.joints();
        let near = |x: f64, y: f64| (x - y).abs() < 1e-12;
        let shaped = j.len() == 6
            && near(j[0].a, 0.0)
            && near(j[0].alpha, FRAC_PI_2)
            && near(j[1].d, 0.0)
            && near(j[1].alpha, 0.0)
            && near(j[2].d, 0.0)
            && near(j[2].alpha, 0.0)
            && near(j[3].a, 0.0)
            && near(j[3].alpha, FRAC_PI_2)
            && near(j[4].a, 0.0)
            && near(j[4].alpha, -FRAC_PI_2)
            && near(j[5].a, 0.0)
            && near(j[5].alpha, 0.0)
            && j[3].d.abs() > 1e-9
            && j[5].d.abs() > 1e-9
            && j.iter().all(|joint| joint.theta_offset == 0.0);
        // d1 and d5 enter through the link transforms A1 and A5, applied whole below.
        shaped.then(|| Self {
            a2: j[1].a,
            a3: j[2].a,
            d4: j[3].d,
            d6: j[5].d,
        })
    }
}

/// Up to 8 IK branches in a fixed buffer (no allocation on the hot path).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolutions {
    solutions: [[f64; 6]; 8],
    len: usize,
}

impl IkSolutions {
    const fn empty() -> Self {
        Self {
            solutions: [[0.0; 6]; 8],
            len: 0,
        }
    }

    /// Number of branches found.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no branch exists.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The branches, each `[q1..q6]` in (−π, π] (or shifted by 2π to fit the joint limits).
    pub fn as_slice(&self) -> &[[f64; 6]] {
        &self.solutions[..self.len]
    }

    fn push_distinct(&mut self, q: [f64; 6]) {
        let duplicate = self.as_slice().iter().any(|s| {
            s.iter()
                .zip(&q)
                .all(|(a, b)| normalize_angle(a - b).abs() < DISTINCT_EPS)
        });
        if !duplicate && self.len < 8 {
            self.solutions[self.len] = q;
            self.len += 1;
        }
    }
}

/// Why a target has no closed-form solution (for error messages).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum NoSolution {
    /// The wrist centre is closer to the base axis than the shoulder offset d4.
    InsideShoulderCylinder,
    /// The planar shoulder–elbow chain cannot span the distance (|cos q3| > 1).
    ElbowOutOfReach,
    /// Branches existed but none fit the joint limits.
    OutsideJointLimits,
}

impl NoSolution {
    pub(crate) fn describe(self) -> &'static str {
        match self {
            NoSolution::InsideShoulderCylinder => {
                "wrist centre lies inside the shoulder-offset cylinder around the base axis"
            }
            NoSolution::ElbowOutOfReach => "the target is out of the arm's reach (elbow)",
            NoSolution::OutsideJointLimits => "every branch violates a joint limit",
        }
    }
}

/// Every distinct branch for `base_from_flange`, within the chain's joint limits.
///
/// `q6_hint` is used for q6 at a wrist singularity (any value is exact there).
pub(crate) fn solve(
    geometry: &UrGeometry,
    chain: &DhChain,
    base_from_flange: &Frame,
    q6_hint: f64,
) -> Result<IkSolutions, NoSolution> {
    let UrGeometry { a2, a3, d4, d6 } = *geometry;
    let r = &base_from_flange.r;
    let p06 = base_from_flange.p;
    let z6 = r.column(2);
    let p05 = p06 - d6 * z6;

    let mut out = IkSolutions::empty();
    let mut reason = NoSolution::InsideShoulderCylinder;

    // 1. Shoulder: p05x·sin q1 − p05y·cos q1 = d4, i.e. ρ·sin(q1 − φ) = d4, so
    // q1 − φ = atan2(d4, ±√(ρ² − d4²)), the root factored to stay accurate near ρ = |d4|.
    let rho = p05.x.hypot(p05.y);
    let radicand = (rho - d4.abs()) * (rho + d4.abs());
    if radicand < -BOUNDARY_EPS * d4 * d4 {
        return Err(reason);
    }
    let root = radicand.max(0.0).sqrt();
    let phi = p05.y.atan2(p05.x);
    for q1 in [phi + d4.atan2(root), phi + d4.atan2(-root)] {
        let (s1, c1) = q1.sin_cos();
        // 2. Wrist. With z1 = (sin q1, −cos q1, 0), the z1 row of R06 is (s5·c6, −s5·s6, c5).
        // Reading |s5| as the norm of the first two entries keeps q5 accurate near the wrist
        // singularity, where acos(c5) would lose half the digits.
        let u = s1 * r[(0, 0)] - c1 * r[(1, 0)];
        let v = -(s1 * r[(0, 1)] - c1 * r[(1, 1)]);
        let c5 = s1 * r[(0, 2)] - c1 * r[(1, 2)];
        let s5_abs = u.hypot(v);
        for sign in [1.0, -1.0] {
            let q5 = (sign * s5_abs).atan2(c5);
            let q6 = if s5_abs < WRIST_SINGULAR_EPS {
                q6_hint
            } else {
                (sign * v).atan2(sign * u)
            };
            // 3. Planar 2R chain: T14 = A1⁻¹·T06·A6⁻¹·A5⁻¹.
            let t14 = chain
                .link(0, q1)
                .inverse()
                .then(base_from_flange)
                .then(&chain.link(5, q6).inverse())
                .then(&chain.link(4, q5).inverse());
            let (x, y) = (t14.p.x, t14.p.y);
            let q234 = t14.r[(1, 0)].atan2(t14.r[(0, 0)]);
            let Some((s3_abs, c3)) = elbow(a2, a3, x.hypot(y)) else {
                reason = NoSolution::ElbowOutOfReach;
                continue;
            };
            for q3 in [s3_abs.atan2(c3), (-s3_abs).atan2(c3)] {
                let s3 = q3.sin();
                let q2 = y.atan2(x) - (a3 * s3).atan2(a2 + a3 * q3.cos());
                let q4 = q234 - q2 - q3;
                let theta = [q1, q2, q3, q4, q5, q6];
                match fit_limits(chain, theta) {
                    Some(q) => out.push_distinct(q),
                    None => reason = NoSolution::OutsideJointLimits,
                }
            }
        }
    }
    if out.is_empty() { Err(reason) } else { Ok(out) }
}

/// (|sin q3|, cos q3) of the elbow for a shoulder–wrist distance `r`, or `None` out of reach.
///
/// cos q3 = (r² − a2² − a3²) / (2·a2·a3); the sine comes from the factored form
/// (L − r)(L + r)(r − Δ)(r + Δ) with L = |a2| + |a3|, Δ = ||a2| − |a3||, which stays accurate
/// when the arm is stretched or folded (q3 → 0 or π).
#[inline]
fn elbow(a2: f64, a3: f64, r: f64) -> Option<(f64, f64)> {
    let n = 2.0 * a2 * a3;
    let (l, delta) = (a2.abs() + a3.abs(), (a2.abs() - a3.abs()).abs());
    let outer = (l - r) * (l + r);
    let inner = (r - delta) * (r + delta);
    let slack = BOUNDARY_EPS * l * l;
    if outer < -slack || inner < -slack {
        return None;
    }
    let c3 = (r * r - a2 * a2 - a3 * a3) / n;
    let s3 = (outer.max(0.0) * inner.max(0.0)).sqrt() / n.abs();
    Some((s3, c3))
}

/// Joint values normalised to (−π, π], then shifted by ±2π where that brings a value inside
/// its limits.
fn fit_limits(chain: &DhChain, theta: [f64; 6]) -> Option<[f64; 6]> {
    let mut q = [0.0; 6];
    for (i, joint) in chain.joints().iter().enumerate() {
        let v = normalize_angle(theta[i]);
        q[i] = [v, v - TAU, v + TAU]
            .into_iter()
            .find(|c| joint.limits.contains(*c))?;
    }
    Some(q)
}
