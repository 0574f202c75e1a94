//! Bad input gets a typed error and leaves the world unchanged.

mod common;
use common::*;

use marionette_physics::glam::{Mat3, Quat, Vec3};
use marionette_physics::{
    ConvexHull, ExternalForce, Joint, JointAxis, MassProperties, PhysicsContext, PhysicsError,
    Pose, RigidBody, Settings, Shape, Velocity, scenes, state_hash,
};

fn world_with_ball() -> (hecs::World, hecs::Entity, hecs::Entity) {
    let mut world = hecs::World::new();
    let ground = static_body(&mut world, Vec3::ZERO);
    let ball = dynamic_collider(
        &mut world,
        Shape::sphere(0.1),
        1.0,
        Pose::from_translation(Vec3::new(0.0, 1.0, 0.0)),
    );
    (world, ground, ball)
}

/// Steps once and checks that the error is the expected one and nothing moved.
fn assert_refused(world: &mut hecs::World, dt: f32, expected: impl Fn(&PhysicsError) -> bool) {
    let mut ctx = PhysicsContext::new(Settings::default());
    let before = state_hash(world);
    let err = ctx.step(world, dt).expect_err("the step must refuse");
    assert!(expected(&err), "unexpected error: {err}");
    assert_eq!(state_hash(world), before, "the world changed");
    assert_eq!(ctx.step_count(), 0);
}

#[test]
fn bad_time_steps() {
    for dt in [0.0, -1.0 / 60.0, f32::NAN, f32::INFINITY] {
        let (mut world, _, _) = world_with_ball();
        assert_refused(&mut world, dt, |e| {
            matches!(e, PhysicsError::InvalidTimeStep(_))
        });
    }
}

/// Spoils one quantity of a body.
type Spoil = fn(&mut hecs::World, hecs::Entity);

#[test]
fn non_finite_pose_velocity_force_torque() {
    const POSE: &str = "pose (or its rotation is not a unit quaternion)";
    let cases: [(&str, Spoil); 8] = [
        (POSE, |w, e| {
            w.get::<&mut Pose>(e).unwrap().position.x = f32::NAN
        }),
        (POSE, |w, e| {
            w.get::<&mut Pose>(e).unwrap().rotation = Quat::from_xyzw(f32::INFINITY, 0.0, 0.0, 1.0)
        }),
        // Finite but not a rotation (found by fuzzing: its length overflowed to infinity in
        // the normalisation, and the pose became NaN).
        (POSE, |w, e| {
            w.get::<&mut Pose>(e).unwrap().rotation = Quat::from_xyzw(0.8, 0.9, -4.2e37, -1.0)
        }),
        (POSE, |w, e| {
            w.get::<&mut Pose>(e).unwrap().rotation = Quat::from_xyzw(0.0, 0.0, 0.0, 0.1)
        }),
        ("linear velocity", |w, e| {
            w.get::<&mut Velocity>(e).unwrap().linear.y = f32::NAN
        }),
        ("angular velocity", |w, e| {
            w.get::<&mut Velocity>(e).unwrap().angular.z = f32::NEG_INFINITY
        }),
        ("force", |w, e| {
            w.insert_one(
                e,
                ExternalForce {
                    force: Vec3::new(f32::NAN, 0.0, 0.0),
                    torque: Vec3::ZERO,
                },
            )
            .unwrap()
        }),
        ("torque", |w, e| {
            w.insert_one(
                e,
                ExternalForce {
                    force: Vec3::ZERO,
                    torque: Vec3::splat(f32::INFINITY),
                },
            )
            .unwrap()
        }),
    ];
    for (what, spoil) in cases {
        let (mut world, _, ball) = world_with_ball();
        spoil(&mut world, ball);
        assert_refused(
            &mut world,
            1.0 / 60.0,
            |e| matches!(e, PhysicsError::NonFinite { what: w, entity } if *w == what && *entity == ball),
        );
    }
}

#[test]
fn bad_masses_and_inertias() {
    let unit = Shape::sphere(0.1).mass_properties(1000.0).unwrap();
    for mass in [0.0, -1.0, f32::NAN, f32::INFINITY, 1.0e12, 1.0e-9] {
        let r = RigidBody::dynamic().with_mass_properties(MassProperties { mass, ..unit });
        assert!(
            matches!(r, Err(PhysicsError::InvalidMass(_))),
            "mass {mass}: {r:?}"
        );
    }
    for inertia in [
        Mat3::ZERO,
        Mat3::from_diagonal(Vec3::new(1.0, -1.0, 1.0)),
        Mat3::from_diagonal(Vec3::new(1.0, f32::NAN, 1.0)),
        Mat3::from_diagonal(Vec3::new(1.0, 1.0, 0.0)),
    ] {
        let r = RigidBody::dynamic().with_mass_properties(MassProperties { inertia, ..unit });
        assert!(
            matches!(r, Err(PhysicsError::InvalidInertia(_))),
            "inertia {inertia:?}: {r:?}"
        );
    }
    // A failed set leaves the body as it was.
    let mut body = RigidBody::dynamic().with_mass_properties(unit).unwrap();
    let before = body;
    assert!(
        body.set_mass_properties(MassProperties { mass: -2.0, ..unit })
            .is_err()
    );
    assert_eq!(body, before);
}

#[test]
fn degenerate_hulls_are_refused() {
    let flat = [
        Vec3::ZERO,
        Vec3::X,
        Vec3::Y,
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.5, 0.5, 0.0),
    ];
    assert!(ConvexHull::from_points(&flat).is_err(), "coplanar points");
    assert!(
        ConvexHull::from_points(&[Vec3::ZERO, Vec3::X, Vec3::Y]).is_err(),
        "three points"
    );
    assert!(
        ConvexHull::from_points(&[Vec3::ONE; 10]).is_err(),
        "coincident points"
    );
    let line: Vec<Vec3> = (0..10).map(|i| Vec3::X * i as f32).collect();
    assert!(ConvexHull::from_points(&line).is_err(), "collinear points");
    let nan = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(0.0, 0.0, f32::NAN)];
    assert!(ConvexHull::from_points(&nan).is_err(), "NaN point");
}

#[test]
fn bad_joints() {
    // A joint naming an entity without a body.
    let (mut world, ground, ball) = world_with_ball();
    let ghost = world.spawn(());
    let j = world.spawn((Joint::spherical(
        ground,
        ghost,
        Pose::IDENTITY,
        Pose::IDENTITY,
    ),));
    assert_refused(&mut world, 1.0 / 60.0, |e| {
        *e == PhysicsError::MissingBody {
            joint: j,
            body: ghost,
        }
    });
    // A despawned body.
    let (mut world, ground, ball2) = world_with_ball();
    let j = world.spawn((Joint::spherical(
        ground,
        ball2,
        Pose::IDENTITY,
        Pose::IDENTITY,
    ),));
    world.despawn(ball2).unwrap();
    assert_refused(&mut world, 1.0 / 60.0, |e| {
        *e == PhysicsError::MissingBody {
            joint: j,
            body: ball2,
        }
    });
    // The same body twice.
    let (mut world2, _, b) = world_with_ball();
    let j = world2.spawn((Joint::spherical(b, b, Pose::IDENTITY, Pose::IDENTITY),));
    assert_refused(&mut world2, 1.0 / 60.0, |e| {
        *e == PhysicsError::SelfJoint(j)
    });
    // Inverted and non-finite limits.
    for axis in [
        JointAxis::limited(1.0, -1.0),
        JointAxis::limited(f32::NAN, 1.0),
    ] {
        let (mut world3, ground3, ball3) = world_with_ball();
        world3.spawn((
            Joint::spherical(ground3, ball3, Pose::IDENTITY, Pose::IDENTITY).with_angular([
                axis,
                JointAxis::FREE,
                JointAxis::FREE,
            ]),
        ));
        assert_refused(&mut world3, 1.0 / 60.0, |e| {
            matches!(e, PhysicsError::InvalidJointLimit { .. })
        });
    }
    let _ = ball;
}

#[test]
fn bad_shapes() {
    for shape in [
        Shape::sphere(0.0),
        Shape::sphere(f32::NAN),
        Shape::capsule(-1.0, 0.1),
        Shape::cuboid(Vec3::new(1.0, 0.0, 1.0)),
    ] {
        let mut world = hecs::World::new();
        world.spawn((
            RigidBody::fixed(),
            Pose::IDENTITY,
            Velocity::default(),
            marionette_physics::Collider::new(shape),
        ));
        assert_refused(&mut world, 1.0 / 60.0, |e| {
            matches!(e, PhysicsError::InvalidShape(_))
        });
    }
}

/// A valid scene still steps after all that: the checks do not reject good input.
#[test]
fn good_input_steps() {
    let mut scene = scenes::box_stack(2, 0.5);
    scene.step(1.0 / 60.0).unwrap();
}

/// Spoils one field of the settings.
type SpoilSettings = fn(&mut Settings);

#[test]
fn bad_settings_are_refused() {
    let spoil: [(&str, SpoilSettings); 7] = [
        ("gravity", |s| s.gravity.y = f32::NAN),
        ("substeps", |s| s.substeps = 1_000_000),
        ("relax_iterations", |s| s.relax_iterations = 100_000),
        ("contact_hertz", |s| s.contact_hertz = 0.0),
        ("joint_damping_ratio", |s| {
            s.joint_damping_ratio = f32::INFINITY
        }),
        ("max_linear_speed", |s| s.max_linear_speed = f32::NAN),
        ("time_to_sleep", |s| s.time_to_sleep = -1.0),
    ];
    for (field, f) in spoil {
        let (mut world, _, _) = world_with_ball();
        let mut settings = Settings::default();
        f(&mut settings);
        let mut ctx = PhysicsContext::new(settings);
        let before = state_hash(&world);
        let err = ctx.step(&mut world, 1.0 / 60.0).expect_err(field);
        assert!(
            matches!(&err, PhysicsError::InvalidSettings(m) if m.starts_with(field)),
            "{field}: {err}"
        );
        assert_eq!(state_hash(&world), before, "{field}: the world changed");
    }
    // Infinite clamps switch them off: allowed.
    let (mut world, _, _) = world_with_ball();
    let settings = Settings {
        max_linear_speed: f32::INFINITY,
        time_to_sleep: f32::INFINITY,
        ..Settings::default()
    };
    PhysicsContext::new(settings)
        .step(&mut world, 1.0 / 60.0)
        .unwrap();
}

fn checked(enabled: bool) -> Settings {
    let mut s = Settings::default();
    s.checks.enabled = enabled;
    s
}

/// A body thrown at 300 m/s is clamped by the solver to 100 m/s: the check says so, names
/// the body, and the world is the same as without the check.
#[test]
fn the_check_after_a_step_names_a_body_at_the_speed_bound() {
    let mut hashes = Vec::new();
    for enabled in [true, false] {
        let (mut world, _, ball) = world_with_ball();
        world.get::<&mut Velocity>(ball).unwrap().linear = Vec3::new(300.0, 0.0, 0.0);
        let mut ctx = PhysicsContext::new(checked(enabled));
        let result = ctx.step(&mut world, 1.0 / 60.0);
        if enabled {
            match result {
                Err(PhysicsError::StepCheck {
                    step,
                    entity,
                    reason,
                }) => {
                    assert_eq!((step, entity), (0, ball));
                    assert!(reason.contains("linear speed"), "{reason}");
                }
                other => panic!("expected a step check, got {other:?}"),
            }
        } else {
            result.unwrap();
        }
        // The step was taken either way: the ball moved at the clamped speed.
        let v = world.get::<&Velocity>(ball).unwrap().linear.length();
        assert!((v - 100.0).abs() < 0.01, "speed {v}");
        hashes.push(state_hash(&world));
    }
    assert_eq!(hashes[0], hashes[1], "the checks changed the simulation");
}

/// A force whose acceleration overflows f32 (finite force, light body) makes an infinite
/// velocity inside the solver: it is zeroed there (no NaN reaches the world) and reported.
#[test]
fn a_non_finite_velocity_inside_the_solver_is_contained_and_named() {
    for enabled in [true, false] {
        let (mut world, _, ball) = world_with_ball();
        world
            .insert_one(
                ball,
                ExternalForce {
                    force: Vec3::new(0.0, 3.0e38, 0.0),
                    torque: Vec3::ZERO,
                },
            )
            .unwrap();
        let mut ctx = PhysicsContext::new(checked(enabled));
        let result = ctx.step(&mut world, 1.0 / 60.0);
        if enabled {
            match result {
                Err(PhysicsError::StepCheck { entity, reason, .. }) => {
                    assert_eq!(entity, ball);
                    assert!(reason.contains("non-finite velocity"), "{reason}");
                }
                other => panic!("expected a step check, got {other:?}"),
            }
        } else {
            assert_eq!(result.unwrap().zeroed_velocity, Some(ball));
        }
        let pose = *world.get::<&Pose>(ball).unwrap();
        let vel = *world.get::<&Velocity>(ball).unwrap();
        assert!(pose.is_finite() && vel.linear.is_finite() && vel.angular.is_finite());
    }
}
