//! The soft-step sequential-impulse solver.
//!
//! Per step: prepare (in the context) -> for each substep {integrate velocities, warm start,
//! solve with bias, integrate positions, relax without bias} -> restitution. Joints are solved
//! before contacts in every pass, so non-penetration has the last word. The arrays are flat and
//! indexed by dense body id; nothing in the substep loop allocates or hashes.
//!
//! Files: `body.rs` (solver bodies and integrators), `softness.rs` (soft rows), `contact.rs`
//! (contact constraint), `joint.rs` (the 6-DOF joint), `groups.rs` (the step split into
//! independent island groups, solved in parallel with results identical to a serial solve).

pub mod body;
pub mod contact;
pub mod groups;
pub mod joint;
pub mod softness;

pub use body::SolverBody;
pub use contact::{ContactConstraint, ContactInput, ContactParams};
pub use joint::{JointConstraint, JointImpulses, JointParams};
pub use softness::Softness;

use crate::settings::Settings;
use body::{BodyIntegration, integrate_positions, integrate_velocities};

/// Runs the substeps and restitution over prepared constraints. Returns the first body (by
/// index into `bodies`) whose velocity came out non-finite at some point and was zeroed by
/// the speed clamp: contained, but a sign of a solver blow-up that the step reports.
#[allow(clippy::too_many_arguments)]
pub fn solve(
    bodies: &mut [SolverBody],
    integration: &[BodyIntegration],
    joints: &mut [JointConstraint],
    contacts: &mut [ContactConstraint],
    settings: &Settings,
    contact_params: &ContactParams,
    joint_params: &JointParams,
    substeps: u32,
    h: f32,
) -> Option<usize> {
    let mut first_bad = None;
    for substep in 0..substeps {
        let bad = integrate_velocities(
            bodies,
            integration,
            h,
            settings.max_linear_speed,
            settings.max_angular_speed,
        );
        first_bad = first_bad.or(bad);
        // Joint geometry is evaluated once per position state: by the first relax iteration
        // after positions moved, or here at the first substep (or when there is no relax).
        let refresh = substep == 0 || settings.relax_iterations == 0;
        if settings.warm_starting || substep > 0 {
            // Within a step the impulses of the previous substep always warm start.
            for j in joints.iter_mut() {
                j.warm_start(bodies, refresh);
            }
            for c in contacts.iter() {
                c.warm_start(bodies);
            }
        }
        for it in 0..settings.solve_iterations.max(1) {
            for j in joints.iter_mut() {
                j.solve(bodies, joint_params, true, it == 0, false);
            }
            for c in contacts.iter_mut() {
                c.solve(bodies, contact_params, true, refresh && it == 0);
            }
        }
        let bad = integrate_positions(
            bodies,
            integration,
            h,
            settings.max_linear_speed,
            settings.max_angular_speed,
        );
        first_bad = first_bad.or(bad);
        for it in 0..settings.relax_iterations {
            for j in joints.iter_mut() {
                j.solve(bodies, joint_params, false, it == 0, it == 0);
            }
            for c in contacts.iter_mut() {
                c.solve(bodies, contact_params, false, it == 0);
            }
        }
        for c in contacts.iter_mut() {
            c.accumulate_step();
        }
    }
    for c in contacts.iter_mut() {
        c.apply_restitution(bodies, settings.restitution_threshold);
    }
    // What leaves the step is bounded too (restitution and the last relax act after the clamp).
    for (i, (b, k)) in bodies.iter_mut().zip(integration).enumerate() {
        if k.moves {
            let mut bad = false;
            b.linear_velocity =
                body::clamp_speed(b.linear_velocity, settings.max_linear_speed, &mut bad);
            b.angular_velocity =
                body::clamp_speed(b.angular_velocity, settings.max_angular_speed, &mut bad);
            if bad {
                first_bad = first_bad.or(Some(i));
            }
        }
    }
    first_bad
}
