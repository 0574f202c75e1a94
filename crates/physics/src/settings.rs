//! Solver and collision settings, in SI units.

use glam::Vec3;

use crate::error::PhysicsError;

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
    /// The checks after each step (on in debug builds and tests, off in release builds).
    pub checks: StepChecks,
}

/// The validation pass after each step: every body's pose and velocity finite, no dynamic
/// body at the speed bounds, and no velocity the solver had to zero because it came out
/// non-finite. When one trips, [`PhysicsContext::step`](crate::PhysicsContext::step) returns
/// [`PhysicsError::StepCheck`] naming the body and what was wrong; the step has been taken
/// (the world holds the state that tripped it, for inspection). The checks only read: the
/// world evolves bit for bit the same with them on or off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepChecks {
    /// Whether the checks run. Default: `cfg!(debug_assertions)`, so debug builds and
    /// `cargo test` check every step and release builds pay nothing.
    pub enabled: bool,
    /// A dynamic body this fast after a step trips the check (m/s). Default: the solver's
    /// own clamp ([`Settings::max_linear_speed`], 100 m/s): a body that reaches it was being
    /// clamped, which is a blow-up or a body driven faster than the world allows.
    pub max_linear_speed: f32,
    /// Likewise for the angular speed (rad/s); default the solver's clamp, 100 rad/s.
    pub max_angular_speed: f32,
}

impl Default for StepChecks {
    fn default() -> Self {
        StepChecks {
            enabled: cfg!(debug_assertions),
            max_linear_speed: DEFAULT_MAX_LINEAR_SPEED,
            max_angular_speed: DEFAULT_MAX_ANGULAR_SPEED,
        }
    }
}

/// The solver's default speed clamps (m/s, rad/s), shared by the step checks' defaults.
const DEFAULT_MAX_LINEAR_SPEED: f32 = 100.0;
const DEFAULT_MAX_ANGULAR_SPEED: f32 = 100.0;

/// Most substeps (and solve or relax iterations) a step may ask for: beyond this a step would
/// take seconds, which is a typo, not a setting.
pub const MAX_SUBSTEPS: u32 = 256;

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
            max_linear_speed: DEFAULT_MAX_LINEAR_SPEED,
            max_angular_speed: DEFAULT_MAX_ANGULAR_SPEED,
            sleeping: true,
            sleep_linear_threshold: 0.05,
            sleep_angular_threshold: 0.05,
            time_to_sleep: 0.5,
            parallel: true,
            checks: StepChecks::default(),
        }
    }
}

impl Settings {
    /// Checks every field: finite where a number must be (the speed clamps and
    /// `time_to_sleep` may be infinite, to switch them off), positive where it divides, counts
    /// at most [`MAX_SUBSTEPS`]. [`PhysicsContext::step`](crate::PhysicsContext::step) calls it
    /// first, so bad settings are an error, never a NaN or a step that does not end.
    ///
    /// ```
    /// use marionette_physics::Settings;
    ///
    /// assert!(Settings::default().validate().is_ok());
    /// let typo = Settings { substeps: 40_000, ..Settings::default() };
    /// assert!(typo.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), PhysicsError> {
        let bad =
            |field: &str, why: &str| Err(PhysicsError::InvalidSettings(format!("{field} {why}")));
        if !self.gravity.is_finite() {
            return bad("gravity", &format!("must be finite, got {}", self.gravity));
        }
        for (field, n) in [
            ("substeps", self.substeps),
            ("solve_iterations", self.solve_iterations),
            ("relax_iterations", self.relax_iterations),
        ] {
            if n > MAX_SUBSTEPS {
                return bad(field, &format!("must be at most {MAX_SUBSTEPS}, got {n}"));
            }
        }
        for (field, v) in [
            ("contact_hertz", self.contact_hertz),
            ("joint_hertz", self.joint_hertz),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, &format!("must be finite and positive, got {v}"));
            }
        }
        for (field, v) in [
            ("contact_damping_ratio", self.contact_damping_ratio),
            ("joint_damping_ratio", self.joint_damping_ratio),
            ("contact_push_max_velocity", self.contact_push_max_velocity),
            ("contact_slop", self.contact_slop),
            ("speculative_distance", self.speculative_distance),
            ("restitution_threshold", self.restitution_threshold),
            ("sleep_linear_threshold", self.sleep_linear_threshold),
            ("sleep_angular_threshold", self.sleep_angular_threshold),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, &format!("must be finite and not negative, got {v}"));
            }
        }
        for (field, v) in [
            ("max_linear_speed", self.max_linear_speed),
            ("max_angular_speed", self.max_angular_speed),
            ("checks.max_linear_speed", self.checks.max_linear_speed),
            ("checks.max_angular_speed", self.checks.max_angular_speed),
        ] {
            if v.is_nan() || v <= 0.0 {
                return bad(
                    field,
                    &format!("must be positive (infinite allowed), got {v}"),
                );
            }
        }
        if self.time_to_sleep.is_nan() || self.time_to_sleep < 0.0 {
            return bad(
                "time_to_sleep",
                &format!("must not be negative, got {}", self.time_to_sleep),
            );
        }
        Ok(())
    }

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
