//! The contact constraint: non-penetration, Coulomb friction and restitution.
//!
//! Per point, with lever arms `rA`, `rB` from the centres of mass and normal `n` (A to B):
//!
//! ```text
//! C    = separation = dot(n, (pB + rB) - (pA + rA)) + offset  >= 0
//! Cdot = dot(n, vB + wB x rB - vA - wA x rA)
//! J    = [-n, -(rA x n), n, rB x n]
//! K    = 1/mA + 1/mB + (rA x n) IA^-1 (rA x n) + (rB x n) IB^-1 (rB x n)
//! ```
//!
//! The separation is recomputed every substep from the bodies' current positions (soft step),
//! so the bias follows the bodies within a step. Positive separation is a speculative contact:
//! the bias only stops the bodies from closing more than the gap in one substep. Friction uses
//! two tangent rows bounded together by the Coulomb disc `|lambda_t| <= mu lambda_n`.
//! Friction is solved before non-penetration because the last rows solved count most.
//!
//! Static friction has a position level too: each point keeps an anchor on both bodies
//! where it started to stick, and while it sticks the biased friction rows pull the anchors
//! back together (soft, like the normal row). Without it, a foot under an oscillating load
//! creeps a few millimetres per second, because velocity-level friction never undoes a slip
//! that one Gauss-Seidel pass failed to stop. An anchor more than [`MAX_ANCHOR_DRIFT`] off,
//! or a point that slides (its friction at the Coulomb limit) or lifts off, is re-anchored
//! where it is.
//!
//! Each row keeps its angular Jacobians `rA x d`, `rB x d` and their images under the inverse
//! inertias, `IA^-1 (rA x d)`, `IB^-1 (rB x d)`, from `prepare`: the lever arms and the world
//! inertias are fixed for the step, so a pass reads velocities and applies an impulse with dot
//! products and scaled adds only (no matrix product or cross product per row), and touches
//! nothing of the bodies but their velocities and inverse masses. The rows and the pair's
//! velocities are 16-byte SIMD vectors (`Vec3A`): the same IEEE operations in the same order as
//! the scalar code, so the results are bit-identical, in a quarter fewer instructions.

use glam::{Vec3, Vec3A};

use super::body::SolverBody;
use super::softness::Softness;
use crate::math::orthonormal_basis;

/// An anchor farther than this from its point (m, tangential) is dropped and set anew.
pub const MAX_ANCHOR_DRIFT: f32 = 0.01;

/// A point slides when its friction impulse reaches this fraction of the Coulomb limit.
const SLIDING_FRACTION: f32 = 0.98;

/// One row's angular Jacobians for a direction `d` (the normal or a tangent), fixed for the
/// step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactRow {
    /// `anchor_a x d` (m): A's angular velocity along it is A's share of the row's speed.
    pub lever_a: Vec3A,
    /// `anchor_b x d` (m).
    pub lever_b: Vec3A,
    /// `IA^-1 (anchor_a x d)` (1/(kg m)): A's angular velocity change per unit impulse.
    pub angular_a: Vec3A,
    /// `IB^-1 (anchor_b x d)` (1/(kg m)).
    pub angular_b: Vec3A,
}

impl ContactRow {
    /// The row for direction `d` at lever arms `ra`, `rb` and its effective mass (kg; 0 when
    /// neither body can move along it).
    #[inline(always)]
    fn new(a: &SolverBody, b: &SolverBody, ra: Vec3, rb: Vec3, d: Vec3) -> (ContactRow, f32) {
        let (ra, rb, d) = (Vec3A::from(ra), Vec3A::from(rb), Vec3A::from(d));
        let (lever_a, lever_b) = (ra.cross(d), rb.cross(d));
        let (angular_a, angular_b) = (a.inv_inertia * lever_a, b.inv_inertia * lever_b);
        let row = ContactRow {
            lever_a,
            lever_b,
            angular_a,
            angular_b,
        };
        let k = a.inv_mass + b.inv_mass + lever_a.dot(angular_a) + lever_b.dot(angular_b);
        (row, if k > 0.0 { 1.0 / k } else { 0.0 })
    }

    /// The relative speed along the row (B's point minus A's, m/s); `dv_linear` is
    /// `dot(d, vB - vA)`.
    #[inline(always)]
    fn speed(&self, dv_linear: f32, v: &PairVelocities) -> f32 {
        dv_linear + self.lever_b.dot(v.angular_b) - self.lever_a.dot(v.angular_a)
    }

    /// Applies `lambda` (N s) of the row's angular part, equal and opposite.
    #[inline(always)]
    fn apply_angular(&self, lambda: f32, v: &mut PairVelocities) {
        v.angular_a -= self.angular_a * lambda;
        v.angular_b += self.angular_b * lambda;
    }
}

/// The velocities of a constraint's two bodies while a pass works on them, with their inverse
/// masses: all a contact pass reads or writes of the bodies.
#[derive(Clone, Copy, Debug)]
struct PairVelocities {
    linear_a: Vec3A,
    angular_a: Vec3A,
    linear_b: Vec3A,
    angular_b: Vec3A,
    inv_mass_a: f32,
    inv_mass_b: f32,
}

impl PairVelocities {
    #[inline(always)]
    fn load(bodies: &[SolverBody], ia: usize, ib: usize) -> PairVelocities {
        let (a, b) = (&bodies[ia], &bodies[ib]);
        PairVelocities {
            linear_a: a.linear_velocity,
            angular_a: a.angular_velocity,
            linear_b: b.linear_velocity,
            angular_b: b.angular_velocity,
            inv_mass_a: a.inv_mass,
            inv_mass_b: b.inv_mass,
        }
    }

    /// Writes the velocities back. A static body (inverse mass and inertia zero) is never
    /// changed by an impulse, so writing it back is harmless, and A == B never happens.
    #[inline(always)]
    fn store(&self, bodies: &mut [SolverBody], ia: usize, ib: usize) {
        let a = &mut bodies[ia];
        a.linear_velocity = self.linear_a;
        a.angular_velocity = self.angular_a;
        let b = &mut bodies[ib];
        b.linear_velocity = self.linear_b;
        b.angular_velocity = self.angular_b;
    }

    /// Applies the linear impulse `p` (N s), -p on A and +p on B.
    #[inline(always)]
    fn apply_linear(&mut self, p: Vec3A) {
        self.linear_a -= p * self.inv_mass_a;
        self.linear_b += p * self.inv_mass_b;
    }
}

/// One point of a contact constraint.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactConstraintPoint {
    /// Lever arm from A's centre of mass at the start of the step (m, world).
    pub anchor_a: Vec3,
    /// Lever arm from B's centre of mass at the start of the step (m, world).
    pub anchor_b: Vec3,
    /// `anchor_a` in A's body axes, to follow A's rotation within the step.
    pub body_anchor_a: Vec3,
    /// `anchor_b` in B's body axes.
    pub body_anchor_b: Vec3,
    /// Separation minus the anchors' offset along the normal at the start (m).
    pub base_separation: f32,
    /// Effective mass of the normal row (kg).
    pub normal_mass: f32,
    /// Effective masses of the two tangent rows (kg).
    pub tangent_mass: [f32; 2],
    /// The rows' angular Jacobians: normal, tangent 1, tangent 2.
    pub rows: [ContactRow; 3],
    /// Accumulated normal impulse (N s).
    pub normal_impulse: f32,
    /// Accumulated tangent impulses (N s).
    pub tangent_impulse: [f32; 2],
    /// Largest normal impulse of the step, to decide restitution (N s).
    pub max_normal_impulse: f32,
    /// Normal relative velocity at the start of the step (m/s), for restitution.
    pub relative_velocity: f32,
    /// Static-friction anchors on A and B (relative to each COM, body axes, m).
    pub friction_anchor: (Vec3, Vec3),
    /// Tangential anchor offset at the start of the step minus the lever arms' (m), per
    /// tangent: the friction rows' position error is this plus the tangential relative motion.
    pub base_drift: [f32; 2],
    /// Normal impulse summed over the step's substeps (N s): what the contact transmitted in
    /// the whole step (the accumulated impulse is one substep's).
    pub step_normal_impulse: f32,
    /// Friction impulse summed over the step's substeps, world (N s).
    pub step_friction_impulse: Vec3,
}

/// A contact manifold prepared for the solver.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactConstraint {
    /// Dense index of body A.
    pub body_a: u32,
    /// Dense index of body B.
    pub body_b: u32,
    /// World normal from A to B.
    pub normal: Vec3,
    /// Tangent directions.
    pub tangents: [Vec3; 2],
    /// Combined friction coefficient.
    pub friction: f32,
    /// Combined restitution.
    pub restitution: f32,
    /// Softness when biased (against static bodies it is stiffer).
    pub softness: Softness,
    /// Rolling resistance lever (m): the resisting torque is at most this times the
    /// manifold's normal force.
    pub rolling_lever: f32,
    /// Effective mass of the relative rotation (inverse of `IA^-1 + IB^-1`).
    pub rolling_mass: glam::Mat3,
    /// Accumulated rolling-resistance angular impulse (N m s), world.
    pub rolling_impulse: Vec3,
    /// Number of valid points.
    pub count: u32,
    /// The points.
    pub points: [ContactConstraintPoint; 4],
    /// Each point's relative displacement within the step (B's anchor minus A's, m, world) at
    /// the bodies' current positions. Positions only change when the solver integrates them,
    /// so one evaluation per substep serves the relax pass and the next substep's solve.
    offsets: [Vec3A; 4],
    offsets_valid: bool,
}

/// What `prepare` needs of one manifold point.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactInput {
    /// World contact point (m).
    pub world_point: Vec3,
    /// Separation (m).
    pub separation: f32,
    /// Warm-start normal impulse (N s).
    pub normal_impulse: f32,
    /// Warm-start friction impulse as a world vector (N s).
    pub friction_impulse: Vec3,
    /// The point's static-friction anchors from the last step, if any (see
    /// [`PointImpulse::anchor`](crate::PointImpulse::anchor)).
    pub anchor: Option<(Vec3, Vec3)>,
}

/// Shared step constants of the contact rows.
#[derive(Clone, Copy, Debug)]
pub struct ContactParams {
    /// Substep (s).
    pub h: f32,
    /// 1 / h (1/s).
    pub inv_h: f32,
    /// Penetration left alone (m).
    pub slop: f32,
    /// Largest push-out speed (m/s).
    pub push_max: f32,
}

impl ContactConstraint {
    /// Prepares the rows of one manifold. `com_a`, `com_b` are the world centres of mass at
    /// the start of the step.
    #[allow(clippy::too_many_arguments)]
    pub fn prepare(
        body_a: u32,
        body_b: u32,
        a: &SolverBody,
        b: &SolverBody,
        com_a: Vec3,
        com_b: Vec3,
        normal: Vec3,
        inputs: &[ContactInput],
        friction: f32,
        restitution: f32,
        rolling_lever: f32,
        softness: Softness,
    ) -> ContactConstraint {
        let (t1, t2) = orthonormal_basis(normal);
        let mut c = ContactConstraint {
            body_a,
            body_b,
            normal,
            tangents: [t1, t2],
            friction,
            restitution,
            softness,
            rolling_lever,
            rolling_mass: if rolling_lever > 0.0 {
                crate::math::invert_or_zero(glam::Mat3::from(a.inv_inertia + b.inv_inertia))
            } else {
                glam::Mat3::ZERO
            },
            rolling_impulse: Vec3::ZERO,
            count: inputs.len().min(4) as u32,
            points: Default::default(),
            offsets: [Vec3A::ZERO; 4],
            offsets_valid: false,
        };
        let (qa_inv, qb_inv) = (a.rotation.inverse(), b.rotation.inverse());
        for (p, input) in c.points.iter_mut().zip(inputs) {
            let ra = input.world_point - com_a;
            let rb = input.world_point - com_b;
            let (normal_row, normal_mass) = ContactRow::new(a, b, ra, rb, normal);
            let (t1_row, t1_mass) = ContactRow::new(a, b, ra, rb, t1);
            let (t2_row, t2_mass) = ContactRow::new(a, b, ra, rb, t2);
            let (body_ra, body_rb) = (qa_inv * ra, qb_inv * rb);
            // The anchors' tangential offset now; a fresh or far anchor starts at the point.
            let mut friction_anchor = (body_ra, body_rb);
            let mut drift = Vec3::ZERO;
            if let Some((anchor_a, anchor_b)) = input.anchor {
                let d = (com_b + b.rotation * anchor_b) - (com_a + a.rotation * anchor_a);
                let d = d - normal * d.dot(normal);
                if d.is_finite() && d.length_squared() <= MAX_ANCHOR_DRIFT * MAX_ANCHOR_DRIFT {
                    friction_anchor = (anchor_a, anchor_b);
                    drift = d;
                }
            }
            let lever = rb - ra;
            *p = ContactConstraintPoint {
                anchor_a: ra,
                anchor_b: rb,
                body_anchor_a: body_ra,
                body_anchor_b: body_rb,
                friction_anchor,
                base_drift: [(drift - lever).dot(t1), (drift - lever).dot(t2)],
                step_normal_impulse: 0.0,
                step_friction_impulse: Vec3::ZERO,
                base_separation: input.separation - normal.dot(rb - ra),
                normal_mass,
                tangent_mass: [t1_mass, t2_mass],
                rows: [normal_row, t1_row, t2_row],
                normal_impulse: input.normal_impulse,
                tangent_impulse: [
                    input.friction_impulse.dot(t1),
                    input.friction_impulse.dot(t2),
                ],
                max_normal_impulse: 0.0,
                relative_velocity: Vec3A::from(normal)
                    .dot(b.point_velocity(rb.into()) - a.point_velocity(ra.into())),
            };
        }
        c
    }

    /// Applies the accumulated impulses of the previous step.
    pub fn warm_start(&self, bodies: &mut [SolverBody]) {
        let (ia, ib) = (self.body_a as usize, self.body_b as usize);
        let mut v = PairVelocities::load(bodies, ia, ib);
        if self.rolling_lever > 0.0 {
            let rolling = Vec3A::from(self.rolling_impulse);
            v.angular_a -= bodies[ia].inv_inertia * rolling;
            v.angular_b += bodies[ib].inv_inertia * rolling;
        }
        let (n, t1, t2) = (
            Vec3A::from(self.normal),
            Vec3A::from(self.tangents[0]),
            Vec3A::from(self.tangents[1]),
        );
        let mut linear = Vec3A::ZERO;
        for p in &self.points[..self.count as usize] {
            let (ln, lt) = (p.normal_impulse, p.tangent_impulse);
            linear += n * ln + t1 * lt[0] + t2 * lt[1];
            p.rows[0].apply_angular(ln, &mut v);
            p.rows[1].apply_angular(lt[0], &mut v);
            p.rows[2].apply_angular(lt[1], &mut v);
        }
        v.apply_linear(linear);
        v.store(bodies, ia, ib);
    }

    /// One pass over the rows; `use_bias` false is the relax pass (rigid, no position bias).
    /// `refresh` says that the bodies moved since the points' offsets were last evaluated
    /// (the first pass after integrating positions).
    pub fn solve(
        &mut self,
        bodies: &mut [SolverBody],
        params: &ContactParams,
        use_bias: bool,
        refresh: bool,
    ) {
        let (ia, ib) = (self.body_a as usize, self.body_b as usize);
        let mut v = PairVelocities::load(bodies, ia, ib);
        let n = Vec3A::from(self.normal);
        let count = self.count as usize;

        // Rolling resistance: a torque against the relative rotation, bounded by the normal force.
        if self.rolling_lever > 0.0 {
            let total_normal: f32 = self.points[..count].iter().map(|p| p.normal_impulse).sum();
            let limit = self.rolling_lever * total_normal;
            let old = self.rolling_impulse;
            let mut new = old - self.rolling_mass * Vec3::from(v.angular_b - v.angular_a);
            let len2 = new.length_squared();
            if len2 > limit * limit {
                new *= limit / len2.sqrt();
            }
            self.rolling_impulse = new;
            let change = Vec3A::from(new - old);
            v.angular_a -= bodies[ia].inv_inertia * change;
            v.angular_b += bodies[ib].inv_inertia * change;
        }

        // Each point's relative displacement within the step, for the biased rows. Impulses
        // change velocities only, so it holds for both loops below.
        if refresh || !self.offsets_valid {
            let (a, b) = (&bodies[ia], &bodies[ib]);
            for (o, p) in self.offsets.iter_mut().zip(&self.points[..count]) {
                let ra = Vec3A::from(a.rotation * p.body_anchor_a);
                let rb = Vec3A::from(b.rotation * p.body_anchor_b);
                *o = (b.delta_position - a.delta_position) + (rb - ra);
            }
            self.offsets_valid = true;
        }
        let offsets = self.offsets;

        // Friction first: non-penetration, solved last, has the final word.
        let (t1, t2) = (Vec3A::from(self.tangents[0]), Vec3A::from(self.tangents[1]));
        let (mass_scale, impulse_scale) = if use_bias {
            (self.softness.mass_scale, self.softness.impulse_scale)
        } else {
            (1.0, 0.0)
        };
        for (p, &d) in self.points[..count].iter_mut().zip(&offsets) {
            let dv = v.linear_b - v.linear_a;
            let speed = [
                p.rows[1].speed(dv.dot(t1), &v),
                p.rows[2].speed(dv.dot(t2), &v),
            ];
            let limit = self.friction * p.normal_impulse;
            let old = p.tangent_impulse;
            // Biased: pull the static-friction anchors together, softly; relaxed: rigid.
            let (bias, mass_scale, impulse_scale) = if use_bias && p.normal_impulse > 0.0 {
                let rate = self.softness.bias_rate;
                (
                    [
                        rate * (d.dot(t1) + p.base_drift[0]),
                        rate * (d.dot(t2) + p.base_drift[1]),
                    ],
                    mass_scale,
                    impulse_scale,
                )
            } else {
                ([0.0; 2], 1.0, 0.0)
            };
            let mut new = [
                old[0]
                    - p.tangent_mass[0] * mass_scale * (speed[0] + bias[0])
                    - impulse_scale * old[0],
                old[1]
                    - p.tangent_mass[1] * mass_scale * (speed[1] + bias[1])
                    - impulse_scale * old[1],
            ];
            let len2 = new[0] * new[0] + new[1] * new[1];
            if len2 > limit * limit {
                let s = limit / len2.sqrt();
                new = [new[0] * s, new[1] * s];
            }
            p.tangent_impulse = new;
            let delta = [new[0] - old[0], new[1] - old[1]];
            v.apply_linear(t1 * delta[0] + t2 * delta[1]);
            p.rows[1].apply_angular(delta[0], &mut v);
            p.rows[2].apply_angular(delta[1], &mut v);
        }

        for (p, &d) in self.points[..count].iter_mut().zip(&offsets) {
            // Current separation from the bodies' motion within the step.
            let s = n.dot(d) + p.base_separation;
            let (bias, mass_scale, impulse_scale) = if s > 0.0 {
                // Speculative: allow closing exactly the gap in this substep.
                (s * params.inv_h, 1.0, 0.0)
            } else if use_bias {
                let c = (s + params.slop).min(0.0);
                (
                    (self.softness.bias_rate * c).max(-params.push_max),
                    mass_scale,
                    impulse_scale,
                )
            } else {
                (0.0, 1.0, 0.0)
            };
            let vn = p.rows[0].speed(n.dot(v.linear_b - v.linear_a), &v);
            let impulse =
                -p.normal_mass * mass_scale * (vn + bias) - impulse_scale * p.normal_impulse;
            let new = (p.normal_impulse + impulse).max(0.0);
            let delta = new - p.normal_impulse;
            p.normal_impulse = new;
            p.max_normal_impulse = p.max_normal_impulse.max(new);
            v.apply_linear(n * delta);
            p.rows[0].apply_angular(delta, &mut v);
        }
        v.store(bodies, ia, ib);
    }

    /// Adds this substep's accumulated impulses to the step's totals (after the relax pass).
    pub fn accumulate_step(&mut self) {
        let (t1, t2) = (self.tangents[0], self.tangents[1]);
        for p in &mut self.points[..self.count as usize] {
            p.step_normal_impulse += p.normal_impulse;
            p.step_friction_impulse += t1 * p.tangent_impulse[0] + t2 * p.tangent_impulse[1];
        }
    }

    /// Restitution after the substeps: points that were approaching faster than the
    /// threshold and carried impulse bounce back with `restitution` times that speed.
    pub fn apply_restitution(&mut self, bodies: &mut [SolverBody], threshold: f32) {
        if self.restitution == 0.0 {
            return;
        }
        let (ia, ib) = (self.body_a as usize, self.body_b as usize);
        let mut v = PairVelocities::load(bodies, ia, ib);
        let n = Vec3A::from(self.normal);
        // A few passes: the points of one face are coupled through the body's rotation, and
        // one sequential pass leaves the bounce short of `e v`.
        for _ in 0..4 {
            for p in &mut self.points[..self.count as usize] {
                if p.relative_velocity > -threshold || p.max_normal_impulse == 0.0 {
                    continue;
                }
                let vn = p.rows[0].speed(n.dot(v.linear_b - v.linear_a), &v);
                let impulse = -p.normal_mass * (vn + self.restitution * p.relative_velocity);
                let new = (p.normal_impulse + impulse).max(0.0);
                let delta = new - p.normal_impulse;
                p.normal_impulse = new;
                p.step_normal_impulse += delta;
                p.max_normal_impulse = p.max_normal_impulse.max(new);
                v.apply_linear(n * delta);
                p.rows[0].apply_angular(delta, &mut v);
            }
        }
        v.store(bodies, ia, ib);
    }

    /// The static-friction anchor point `i` carries into the next step: kept while it
    /// sticks, moved to where the point is when it slides, none when it carried no load.
    pub fn next_anchor(&self, i: usize) -> Option<(Vec3, Vec3)> {
        let p = &self.points[i];
        if p.normal_impulse <= 0.0 {
            return None;
        }
        let limit = self.friction * p.normal_impulse;
        let t = p.tangent_impulse;
        let sliding = t[0] * t[0] + t[1] * t[1] >= (SLIDING_FRACTION * limit).powi(2);
        let anchor = if sliding {
            (p.body_anchor_a, p.body_anchor_b)
        } else {
            p.friction_anchor
        };
        (anchor.0.is_finite() && anchor.1.is_finite()).then_some(anchor)
    }

    /// The accumulated friction impulse of point `i` as a world vector (N s).
    pub fn friction_impulse(&self, i: usize) -> Vec3 {
        let p = &self.points[i];
        self.tangents[0] * p.tangent_impulse[0] + self.tangents[1] * p.tangent_impulse[1]
    }
}

/// Writes back what a pass over a pair changed: the velocities (positions, rotations and
/// masses are constant within a pass; writing only these keeps the copy-out small). A static
/// body (inverse mass and inertia zero) is never changed by `apply_impulse`, so writing it
/// back is harmless, and A == B never happens.
#[inline(always)]
pub(crate) fn write_pair(
    bodies: &mut [SolverBody],
    ia: usize,
    ib: usize,
    a: &SolverBody,
    b: &SolverBody,
) {
    for (i, body) in [(ia, a), (ib, b)] {
        let dst = &mut bodies[i];
        dst.linear_velocity = body.linear_velocity;
        dst.angular_velocity = body.angular_velocity;
    }
}
