//! Checks of the world before a step changes anything (settings in range, every number
//! finite, every joint naming two distinct rigid bodies with sane limits, static-only shapes
//! on static bodies), and the optional checks after it ([`StepChecks`]: finite, not at the
//! speed bounds, nothing zeroed by the solver).

use crate::collider::Collider;
use crate::components::{BodyKind, ExternalForce, RigidBody, Velocity};
use crate::error::PhysicsError;
use crate::joint::{AxisMotion, Joint, JointAxis, Spring};
use crate::math::Pose;
use crate::settings::{Settings, StepChecks};
use crate::shape::Shape;

/// The checks after step number `step` (see [`StepChecks`]): `zeroed` is the body whose
/// velocity the solver found non-finite and zeroed, if any. The first problem is returned.
pub fn check_after_step(
    world: &hecs::World,
    checks: &StepChecks,
    step: u64,
    zeroed: Option<hecs::Entity>,
) -> Result<(), PhysicsError> {
    let fail = |entity, reason: String| {
        Err(PhysicsError::StepCheck {
            step,
            entity,
            reason,
        })
    };
    if let Some(entity) = zeroed {
        // The step's inputs were checked finite, so only the solver can have made this.
        return fail(
            entity,
            "the solver computed a non-finite velocity (zeroed so no NaN reached the world): \
             a solver blow-up; the bodies' masses, inertias and joint frames are the usual \
             suspects"
                .to_owned(),
        );
    }
    for (entity, body, pose, vel) in world
        .query::<(hecs::Entity, &RigidBody, &Pose, &Velocity)>()
        .iter()
    {
        if !pose.is_finite() {
            return fail(entity, format!("pose is not finite ({pose:?})"));
        }
        if !(vel.linear.is_finite() && vel.angular.is_finite()) {
            return fail(entity, format!("velocity is not finite ({vel:?})"));
        }
        if body.kind != BodyKind::Dynamic {
            continue;
        }
        let speeds = [
            (
                "linear",
                vel.linear.length(),
                checks.max_linear_speed,
                "m/s",
            ),
            (
                "angular",
                vel.angular.length(),
                checks.max_angular_speed,
                "rad/s",
            ),
        ];
        for (kind, speed, bound, unit) in speeds {
            // 1e-4 below the bound: a clamped speed comes out at the bound within rounding.
            if speed >= bound * (1.0 - 1e-4) {
                return fail(
                    entity,
                    format!(
                        "{kind} speed {speed:.2} {unit} reached the bound of {bound} {unit} \
                         (StepChecks::max_{kind}_speed)"
                    ),
                );
            }
        }
    }
    Ok(())
}

/// A pose the step can use: finite, with a rotation that is a unit quaternion give or take
/// drift (length within 0.7..1.4; the step normalises it). Found by fuzzing: a finite
/// quaternion with a component of 4e37 passed a mere non-zero test, its length overflowed
/// and its normalisation made the pose NaN.
fn sane_pose(pose: &Pose) -> bool {
    let len2 = pose.rotation.length_squared();
    pose.is_finite() && (0.5..=2.0).contains(&len2)
}

/// Validates the settings, `dt` and the world; the first problem found is returned.
pub fn validate_world(
    world: &hecs::World,
    settings: &Settings,
    dt: f32,
) -> Result<(), PhysicsError> {
    validate_world_with(world, settings, dt, &mut Vec::new())
}

/// [`validate_world`] with a scratch list the step keeps: `bodies[entity id]` is set to the
/// bits of every entity that is a body, so each joint's two bodies are checked by an array
/// lookup instead of two entity lookups in hecs (the lookups were 2 % of a pile step).
pub(crate) fn validate_world_with(
    world: &hecs::World,
    settings: &Settings,
    dt: f32,
    bodies: &mut Vec<u64>,
) -> Result<(), PhysicsError> {
    bodies.clear();
    if !(dt.is_finite() && dt > 0.0) {
        return Err(PhysicsError::InvalidTimeStep(dt));
    }
    settings.validate()?;
    for (entity, t) in world
        .query::<(hecs::Entity, &crate::components::KinematicTarget)>()
        .iter()
    {
        if !sane_pose(&t.pose) {
            return Err(PhysicsError::NonFinite {
                what: "kinematic target (or its rotation is not a unit quaternion)",
                entity,
            });
        }
    }
    for (entity, body, pose, vel, force, collider) in world
        .query::<(
            hecs::Entity,
            &RigidBody,
            &Pose,
            &Velocity,
            Option<&ExternalForce>,
            Option<&Collider>,
        )>()
        .iter()
    {
        let index = entity.id() as usize;
        if bodies.len() <= index {
            bodies.resize(index + 1, 0);
        }
        bodies[index] = entity.to_bits().get();
        if !sane_pose(pose) {
            return Err(PhysicsError::NonFinite {
                what: "pose (or its rotation is not a unit quaternion)",
                entity,
            });
        }

        if !vel.linear.is_finite() {
            return Err(PhysicsError::NonFinite {
                what: "linear velocity",
                entity,
            });
        }
        if !vel.angular.is_finite() {
            return Err(PhysicsError::NonFinite {
                what: "angular velocity",
                entity,
            });
        }
        if let Some(f) = force {
            if !f.force.is_finite() {
                return Err(PhysicsError::NonFinite {
                    what: "force",
                    entity,
                });
            }
            if !f.torque.is_finite() {
                return Err(PhysicsError::NonFinite {
                    what: "torque",
                    entity,
                });
            }
        }
        if !(body.linear_damping.is_finite()
            && body.linear_damping >= 0.0
            && body.angular_damping.is_finite()
            && body.angular_damping >= 0.0)
        {
            return Err(PhysicsError::NonFinite {
                what: "damping",
                entity,
            });
        }
        if !body.gravity_scale.is_finite() {
            return Err(PhysicsError::NonFinite {
                what: "gravity scale",
                entity,
            });
        }
        if let Some(c) = collider {
            if c.shape.is_static_only() && body.kind != BodyKind::Static {
                return Err(PhysicsError::StaticOnlyShape(entity));
            }
            validate_shape(&c.shape)?;
            if !c.local_pose.is_finite() {
                return Err(PhysicsError::NonFinite {
                    what: "collider pose",
                    entity,
                });
            }
            if !(c.friction.is_finite()
                && c.friction >= 0.0
                && c.restitution.is_finite()
                && c.restitution >= 0.0
                && c.rolling_resistance.is_finite()
                && c.rolling_resistance >= 0.0)
            {
                return Err(PhysicsError::NonFinite {
                    what: "friction or restitution",
                    entity,
                });
            }
        }
    }
    for (entity, joint) in world.query::<(hecs::Entity, &Joint)>().iter() {
        let is_body = |e: hecs::Entity| bodies.get(e.id() as usize) == Some(&e.to_bits().get());
        check_joint(entity, joint, is_body)?;
    }
    Ok(())
}

fn validate_shape(shape: &Shape) -> Result<(), PhysicsError> {
    let ok = |x: f32| x.is_finite() && x > 0.0;
    match shape {
        Shape::Sphere { radius } if !ok(*radius) => Err(PhysicsError::InvalidShape(format!(
            "sphere radius {radius}"
        ))),
        Shape::Capsule {
            half_height,
            radius,
        } if !ok(*radius) || !half_height.is_finite() || *half_height < 0.0 => {
            Err(PhysicsError::InvalidShape(format!(
                "capsule half-height {half_height}, radius {radius}"
            )))
        }
        Shape::Cuboid { half_extents }
            if !(ok(half_extents.x) && ok(half_extents.y) && ok(half_extents.z)) =>
        {
            Err(PhysicsError::InvalidShape(format!(
                "box half-extents {half_extents:?}"
            )))
        }
        Shape::Plane { normal }
            if !(normal.is_finite() && (normal.length() - 1.0).abs() < 1e-3) =>
        {
            Err(PhysicsError::InvalidShape(format!(
                "plane normal {normal:?} is not a unit vector"
            )))
        }
        _ => Ok(()),
    }
}

/// Validates one joint against the world.
pub fn validate_joint(
    world: &hecs::World,
    entity: hecs::Entity,
    joint: &Joint,
) -> Result<(), PhysicsError> {
    check_joint(entity, joint, |body| {
        world.satisfies::<(&RigidBody, &Pose, &Velocity)>(body)
    })
}

/// Validates one joint; `is_body` says whether an entity is a body (rigid body, pose and
/// velocity).
fn check_joint(
    entity: hecs::Entity,
    joint: &Joint,
    is_body: impl Fn(hecs::Entity) -> bool,
) -> Result<(), PhysicsError> {
    for body in [joint.body_a, joint.body_b] {
        if !is_body(body) {
            return Err(PhysicsError::MissingBody {
                joint: entity,
                body,
            });
        }
    }
    if joint.body_a == joint.body_b {
        return Err(PhysicsError::SelfJoint(entity));
    }
    if !joint.local_frame_a.is_finite() || !joint.local_frame_b.is_finite() {
        return Err(PhysicsError::NonFinite {
            what: "joint frame",
            entity,
        });
    }
    const NAMES: [&str; 6] = [
        "linear x",
        "linear y",
        "linear z",
        "angular x",
        "angular y",
        "angular z",
    ];
    for (k, axis) in joint.linear.iter().chain(joint.angular.iter()).enumerate() {
        check_axis(entity, NAMES[k], axis, k >= 3)?;
    }
    for (what, threshold) in [
        ("break force", joint.break_force),
        ("break torque", joint.break_torque),
        ("force report threshold", joint.report_force_above),
    ] {
        // Infinity is allowed (never); NaN and negatives are not.
        if threshold.is_some_and(|t| t.is_nan() || t < 0.0) {
            return Err(PhysicsError::InvalidJointLimit {
                joint: entity,
                axis: what,
                reason: format!("{threshold:?} must be >= 0"),
            });
        }
    }
    if !joint.mass_scale.is_valid() {
        return Err(PhysicsError::InvalidJointLimit {
            joint: entity,
            axis: "mass scale",
            reason: format!("{:?} must be finite and >= 0", joint.mass_scale),
        });
    }
    if let Some(d) = &joint.orientation_drive {
        let target_ok = d.target.is_finite()
            && d.target.length_squared() > 1e-12
            && d.target_angular_velocity.is_finite();
        if !target_ok || !check_spring(&d.spring) || d.max_torque.is_nan() || d.max_torque < 0.0 {
            return Err(PhysicsError::InvalidJointLimit {
                joint: entity,
                axis: "orientation drive",
                reason: "non-finite or negative parameters".into(),
            });
        }
    }
    Ok(())
}

fn check_spring(s: &Spring) -> bool {
    match *s {
        Spring::Frequency {
            hertz,
            damping_ratio,
        } => hertz.is_finite() && hertz >= 0.0 && damping_ratio.is_finite() && damping_ratio >= 0.0,
        Spring::Stiffness { stiffness, damping } => {
            !stiffness.is_nan() && stiffness >= 0.0 && !damping.is_nan() && damping >= 0.0
        }
    }
}

fn check_axis(
    joint: hecs::Entity,
    name: &'static str,
    axis: &JointAxis,
    angular: bool,
) -> Result<(), PhysicsError> {
    if let AxisMotion::Limited { min, max } = axis.motion {
        if !(min.is_finite() && max.is_finite()) {
            return Err(PhysicsError::InvalidJointLimit {
                joint,
                axis: name,
                reason: format!("limits [{min}, {max}] are not finite"),
            });
        }
        if min > max {
            return Err(PhysicsError::InvalidJointLimit {
                joint,
                axis: name,
                reason: format!("min {min} > max {max}"),
            });
        }
        if angular && (min < -std::f32::consts::PI - 1e-4 || max > std::f32::consts::PI + 1e-4) {
            return Err(PhysicsError::InvalidJointLimit {
                joint,
                axis: name,
                reason: format!("angular limits [{min}, {max}] leave [-pi, pi]"),
            });
        }
    }
    if let Some(d) = &axis.drive {
        let target_ok = d.target_position.is_finite() && d.target_velocity.is_finite();
        if !target_ok || !check_spring(&d.spring) || d.max_force.is_nan() || d.max_force < 0.0 {
            return Err(PhysicsError::InvalidJointLimit {
                joint,
                axis: name,
                reason: "drive with non-finite or negative parameters".into(),
            });
        }
    }
    Ok(())
}
