//! Kinematic targets and switching bodies between kinematic and dynamic at run time.

mod common;

use marionette_physics::glam::{Quat, Vec3};
use marionette_physics::{
    BodyKind, Collider, KinematicTarget, PhysicsContext, Pose, RigidBody, Settings, Shape,
    Velocity, scenes,
};

const DT: f32 = 1.0 / 60.0;

/// A kinematic box driven along a circle while turning, pushing a dynamic box on the way:
/// after every step it sits on its target to 1e-6 m (and 1e-6 in the quaternion), and its
/// velocity is the one the step implies. Switched to dynamic, it keeps that velocity and
/// falls under gravity; switched back it follows targets again.
#[test]
fn a_kinematic_body_follows_its_target_and_hands_over_its_velocity() {
    let mut world = hecs::World::new();
    scenes::spawn_ground(&mut world);
    let shape = Shape::cuboid(Vec3::new(0.3, 0.1, 0.2));
    let mp = shape.mass_properties_with_mass(20.0).unwrap();
    let mover = world.spawn((
        RigidBody::kinematic().with_mass_properties(mp).unwrap(),
        Pose::from_translation(Vec3::new(1.0, 0.5, 0.0)),
        Velocity::default(),
        Collider::new(shape.clone()),
    ));
    common::dynamic_collider(
        &mut world,
        Shape::cuboid(Vec3::splat(0.1)),
        1.0,
        Pose::from_translation(Vec3::new(0.0, 0.1, 1.0)),
    );
    let mut physics = PhysicsContext::new(Settings::default());
    let target_at = |t: f32| {
        Pose::new(
            Vec3::new(t.cos(), 0.5, t.sin()),
            Quat::from_rotation_y(-t) * Quat::from_rotation_x(0.3 * t),
        )
    };
    let mut last = *world.get::<&Pose>(mover).unwrap();
    for k in 1..=240 {
        let target = target_at(k as f32 * DT);
        world
            .insert_one(mover, KinematicTarget { pose: target })
            .unwrap();
        physics.step(&mut world, DT).unwrap();
        let pose = *world.get::<&Pose>(mover).unwrap();
        assert!(
            (pose.position - target.position).length() < 1e-6,
            "step {k}"
        );
        assert!(
            pose.rotation.dot(target.rotation).abs() > 1.0 - 1e-6,
            "step {k}"
        );
        // The velocity of its centre (the COM is at the origin) is the step's displacement.
        let v = world.get::<&Velocity>(mover).unwrap().linear;
        let implied = (pose.position - last.position) / DT;
        assert!((v - implied).length() < 1e-3, "step {k}: {v} vs {implied}");
        last = pose;
    }
    // Hand over: dynamic, with the circle's velocity (1 rad/s on a 1 m radius).
    world.remove_one::<KinematicTarget>(mover).unwrap();
    let v0 = world.get::<&Velocity>(mover).unwrap().linear;
    assert!((v0.length() - 1.0).abs() < 0.01, "{v0}");
    PhysicsContext::set_body_kind(&mut world, mover, BodyKind::Dynamic).unwrap();
    let p0 = world.get::<&Pose>(mover).unwrap().position;
    for _ in 0..6 {
        physics.step(&mut world, DT).unwrap();
    }
    let p1 = world.get::<&Pose>(mover).unwrap().position;
    let t = 6.0 * DT;
    // Ballistic: the horizontal velocity carries on, gravity pulls it down g t^2 / 2.
    let horizontal = Vec3::new(p1.x - p0.x, 0.0, p1.z - p0.z);
    assert!(
        (horizontal - Vec3::new(v0.x, 0.0, v0.z) * t).length() < 2e-3,
        "{horizontal}"
    );
    assert!(((p0.y - p1.y) - 0.5 * 9.81 * t * t).abs() < 5e-3);
    // And back to kinematic: it follows again at once.
    PhysicsContext::set_body_kind(&mut world, mover, BodyKind::Kinematic).unwrap();
    let target = Pose::from_translation(Vec3::new(0.0, 1.0, 0.0));
    world
        .insert_one(mover, KinematicTarget { pose: target })
        .unwrap();
    physics.step(&mut world, DT).unwrap();
    assert!((world.get::<&Pose>(mover).unwrap().position - target.position).length() < 1e-6);
}

#[test]
fn bad_targets_and_missing_bodies_are_errors() {
    let mut world = hecs::World::new();
    let b = world.spawn((RigidBody::kinematic(), Pose::IDENTITY, Velocity::default()));
    let mut physics = PhysicsContext::new(Settings::default());
    world
        .insert_one(
            b,
            KinematicTarget {
                pose: Pose::from_translation(Vec3::NAN),
            },
        )
        .unwrap();
    assert!(physics.step(&mut world, DT).is_err());
    assert_eq!(*world.get::<&Pose>(b).unwrap(), Pose::IDENTITY);
    let gone = world.spawn(());
    world.despawn(gone).unwrap();
    assert!(PhysicsContext::set_body_kind(&mut world, gone, BodyKind::Dynamic).is_err());
}
