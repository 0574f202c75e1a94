//! Solver bodies: the hot per-body state of one step, in a flat array indexed by dense id.
//!
//! Positions are kept as the change of the centre of mass since the start of the step
//! (`delta_position`) so that contact and joint errors are computed from small numbers
//! far from the origin too; rotations are the current world rotation of the body frame.
//! Static bodies have zero inverse mass and are never integrated, so no row needs a branch.
//! Vectors and the inverse inertia are 16-byte SIMD types (`Vec3A`, `Mat3A`): the rows do the
//! same IEEE operations in the same order as with scalar vectors (bit-identical results) in
//! fewer instructions.

use glam::{Mat3A, Quat, Vec3A};

/// The hot state of one body during a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverBody {
    /// Linear velocity of the centre of mass (m/s).
    pub linear_velocity: Vec3A,
    /// Angular velocity (rad/s).
    pub angular_velocity: Vec3A,
    /// Change of the world centre of mass since the start of the step (m).
    pub delta_position: Vec3A,
    /// Current world rotation of the body frame.
    pub rotation: Quat,
    /// Inverse mass (1/kg); 0 for static, kinematic and sleeping bodies.
    pub inv_mass: f32,
    /// World inverse inertia (1/(kg m^2)), fixed for the step.
    pub inv_inertia: Mat3A,
}

impl SolverBody {
    /// A body that never moves.
    pub const STATIC: SolverBody = SolverBody {
        linear_velocity: Vec3A::ZERO,
        angular_velocity: Vec3A::ZERO,
        delta_position: Vec3A::ZERO,
        rotation: Quat::IDENTITY,
        inv_mass: 0.0,
        inv_inertia: Mat3A::ZERO,
    };

    /// Applies an impulse `p` (N s) at lever arm `r` (m, from the centre of mass), with `sign`
    /// +1 or -1.
    #[inline(always)]
    pub fn apply_impulse(&mut self, p: Vec3A, r: Vec3A) {
        self.linear_velocity += self.inv_mass * p;
        self.angular_velocity += self.inv_inertia * r.cross(p);
    }

    /// Applies an angular impulse (N m s).
    #[inline(always)]
    pub fn apply_angular_impulse(&mut self, l: Vec3A) {
        self.angular_velocity += self.inv_inertia * l;
    }

    /// Velocity of the material point at lever arm `r` (m/s).
    #[inline(always)]
    pub fn point_velocity(&self, r: Vec3A) -> Vec3A {
        self.linear_velocity + self.angular_velocity.cross(r)
    }
}

/// Per-body constants of the step that the integrators need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyIntegration {
    /// Constant linear acceleration: gravity times scale (m/s^2) plus force / mass.
    pub linear_acceleration: Vec3A,
    /// Constant angular acceleration from the applied torque (rad/s^2).
    pub angular_acceleration: Vec3A,
    /// Linear damping (1/s).
    pub linear_damping: f32,
    /// Angular damping (1/s).
    pub angular_damping: f32,
    /// Whether the body is integrated: dynamic and awake, or kinematic.
    pub moves: bool,
    /// Whether forces act on it (dynamic and awake).
    pub dynamic: bool,
}

/// Integrate velocities over one substep `h`: forces, gravity and damping. Returns the first
/// body whose velocity came out non-finite (and was zeroed), if any.
pub fn integrate_velocities(
    bodies: &mut [SolverBody],
    integration: &[BodyIntegration],
    h: f32,
    max_linear: f32,
    max_angular: f32,
) -> Option<usize> {
    let mut first_bad = None;
    for (i, (b, k)) in bodies.iter_mut().zip(integration).enumerate() {
        if !k.dynamic {
            continue;
        }
        // Implicit damping: unconditionally stable whatever the coefficient.
        let v = (b.linear_velocity + h * k.linear_acceleration) / (1.0 + h * k.linear_damping);
        let w = (b.angular_velocity + h * k.angular_acceleration) / (1.0 + h * k.angular_damping);
        let mut bad = false;
        b.linear_velocity = clamp_speed(v, max_linear, &mut bad);
        b.angular_velocity = clamp_speed(w, max_angular, &mut bad);
        if bad {
            first_bad = first_bad.or(Some(i));
        }
    }
    first_bad
}

/// Clamps a velocity to `max`. A non-finite one, which only a solver blow-up can make (the
/// step's inputs are checked finite), becomes zero, so no NaN ever reaches a pose, and sets
/// `bad`, so the step can say which body it was.
#[inline(always)]
pub(crate) fn clamp_speed(v: Vec3A, max: f32, bad: &mut bool) -> Vec3A {
    let len2 = v.length_squared();
    if len2 <= max * max {
        v
    } else if len2.is_finite() {
        v * (max / len2.sqrt())
    } else {
        *bad = true;
        Vec3A::ZERO
    }
}

/// Integrate positions over one substep `h`; velocities are clamped to the sanity bounds first.
/// Returns the first body whose velocity was non-finite (and was zeroed), if any.
pub fn integrate_positions(
    bodies: &mut [SolverBody],
    integration: &[BodyIntegration],
    h: f32,
    max_linear: f32,
    max_angular: f32,
) -> Option<usize> {
    let mut first_bad = None;
    for (i, (b, k)) in bodies.iter_mut().zip(integration).enumerate() {
        if !k.moves {
            continue;
        }
        let mut bad = false;
        b.linear_velocity = clamp_speed(b.linear_velocity, max_linear, &mut bad);
        b.angular_velocity = clamp_speed(b.angular_velocity, max_angular, &mut bad);
        if bad {
            first_bad = first_bad.or(Some(i));
        }
        b.delta_position += h * b.linear_velocity;
        let w = b.angular_velocity;
        let q = b.rotation;
        let dq = Quat::from_xyzw(w.x, w.y, w.z, 0.0) * q;
        b.rotation = Quat::from_xyzw(
            q.x + 0.5 * h * dq.x,
            q.y + 0.5 * h * dq.y,
            q.z + 0.5 * h * dq.z,
            q.w + 0.5 * h * dq.w,
        )
        .normalize();
    }
    first_bad
}
