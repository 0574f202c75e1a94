//! Solver and collision settings, in SI units.

use glam::Vec3;

/// Settings of a [`PhysicsContext`](crate::PhysicsContext).
///
/// The defaults are tuned for humanoids at 60 Hz: 4 substeps, contact slop 5 mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Gravity (m/s^2).
    pub gravity: Vec3,
    /// Substeps per step (each: integrate velocities, warm start, solve, integrate positions, relax).
    pub substeps: u32,
    /// Solve iterations with bias per substep.
    pub solve_iterations: u32,
    /// Relax iterations (no bias) per substep.
    pub relax_iterations: u32,
    /// Stiffness of contacts (Hz), clamped to a quarter of the substep rate.
    pub contact_hertz: f32,
    /// Damping ratio of contacts.
    pub contact_damping_ratio: f32,
    /// Largest speed at which the solver pushes overlapping shapes apart (m/s).
    pub contact_push_max_velocity: f32,
    /// Penetration left alone at rest, so stacks do not jitter (m); 2 mm by default.
    pub contact_slop: f32,
    /// Distance below which separated shapes already make speculative contacts (m).
    pub speculative_distance: f32,
    /// Stiffness of joint rows (Hz), clamped to half of the substep rate.
    pub joint_hertz: f32,
    /// Damping ratio of joint rows.
    pub joint_damping_ratio: f32,
    /// Whether joints and contacts reuse last step's impulses.
    pub warm_starting: bool,
    /// Approaching speed above which restitution applies (m/s).
    pub restitution_threshold: f32,
    /// Largest linear speed of any body (m/s): a guard against blow-ups.
    pub max_linear_speed: f32,
    /// Largest angular speed of any body (rad/s).
    pub max_angular_speed: f32,
    /// Whether bodies may sleep.
    pub sleeping: bool,
    /// Linear speed under which a body counts as idle (m/s).
    pub sleep_linear_threshold: f32,
    /// Angular speed under which a body counts as idle (rad/s).
    pub sleep_angular_threshold: f32,
    /// How long a whole island must be idle before it sleeps (s).
    pub time_to_sleep: f32,
    /// Whether independent islands are solved in parallel on the current rayon thread pool
    /// (the global one, or the one a `ThreadPool::install` runs the step in). The results are
    /// bit-identical either way and whatever the number of threads; false keeps the step on
    /// the calling thread. Called from outside any rayon pool, a step hands its work over
    /// through rayon's shared queue, which allocates a small block about every 63 steps; a game
    /// loop running inside `ThreadPool::install` allocates nothing.
    pub parallel: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            gravity: Vec3::new(0.0, -9.81, 0.0),
            substeps: 4,
            solve_iterations: 1,
            relax_iterations: 1,
            contact_hertz: 30.0,
            contact_damping_ratio: 10.0,
            contact_push_max_velocity: 3.0,
            contact_slop: 0.002,
            speculative_distance: 0.02,
            joint_hertz: 120.0,
            joint_damping_ratio: 2.0,
            warm_starting: true,
            restitution_threshold: 1.0,
            max_linear_speed: 100.0,
            max_angular_speed: 100.0,
            sleeping: true,
            sleep_linear_threshold: 0.05,
            sleep_angular_threshold: 0.05,
            time_to_sleep: 0.5,
            parallel: true,
        }
    }
}

impl Settings {
    /// The contact stiffness actually used at step `dt` (Hz): `contact_hertz`, at most a
    /// quarter of the substep rate.
    pub fn effective_contact_hertz(&self, dt: f32) -> f32 {
        self.contact_hertz
            .min(0.25 * self.substeps.max(1) as f32 / dt)
    }

    /// The joint stiffness actually used at step `dt` (Hz): `joint_hertz`, at most a quarter
    /// of the substep rate (60 Hz at 4 substeps of a 60 Hz step, 120 Hz at 8).
    pub fn effective_joint_hertz(&self, dt: f32) -> f32 {
        self.joint_hertz
            .min(0.25 * self.substeps.max(1) as f32 / dt)
    }
}
