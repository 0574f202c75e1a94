//! Joint mass scaling (`JointMassScale`): what it buys on a heavy-on-light chain, what it costs
//! in momentum, and its validation.

mod common;

use common::{dynamic_body, gap, no_sleep, static_body};
use marionette_physics::glam::{Quat, Vec3};
use marionette_physics::{
    Joint, JointMassScale, PhysicsContext, PhysicsError, Pose, RigidBody, Settings, Shape, Velocity,
};

const DT: f32 = 1.0 / 60.0;
const LINK_MASS: f32 = 0.1;
const WEIGHT_MASS: f32 = 20.0;

/// A static anchor, four 0.1 kg links 0.2 m apart hanging below it, and a 20 kg weight at the
/// bottom: a 200:1 ratio across the last joint. Returns the world and the joints, top first.
fn chain(
    settings: Settings,
    max_ratio: Option<f32>,
) -> (hecs::World, PhysicsContext, Vec<hecs::Entity>) {
    let mut world = hecs::World::new();
    let physics = PhysicsContext::new(settings);
    let top = Vec3::new(0.0, 3.0, 0.0);
    let mut previous = (static_body(&mut world, top), 0.0f32);
    let shape = Shape::cuboid(Vec3::splat(0.05));
    let mut joints = Vec::new();
    for k in 1..=5 {
        let mass = if k == 5 { WEIGHT_MASS } else { LINK_MASS };
        let pose = Pose::from_translation(top - Vec3::Y * (0.2 * k as f32));
        let body = dynamic_body(&mut world, &shape, mass, pose);
        let anchor = top - Vec3::Y * (0.2 * k as f32 - 0.1);
        let pa = *world.get::<&Pose>(previous.0).unwrap();
        let scale = match max_ratio {
            // The static anchor has no mass: conditioned() leaves that joint alone.
            Some(r) => JointMassScale::conditioned(previous.1, mass, r),
            None => JointMassScale::NONE,
        };
        let joint = Joint::at_world_frame(previous.0, &pa, body, &pose, anchor, Quat::IDENTITY)
            .with_mass_scale(scale);
        joints.push(world.spawn((joint,)));
        previous = (body, mass);
    }
    (world, physics, joints)
}

/// The weight: body B of the last joint.
fn joints_last(joints: &[hecs::Entity], world: &hecs::World) -> hecs::Entity {
    world.get::<&Joint>(*joints.last().unwrap()).unwrap().body_b
}

/// RMS of the joint gaps (m) over the last second of three.
fn hanging_gap(max_ratio: Option<f32>) -> f32 {
    let settings = Settings {
        substeps: 2,
        ..no_sleep()
    };
    let (mut world, mut physics, joints) = chain(settings, max_ratio);
    let (mut sum, mut n) = (0.0f64, 0);
    for step in 0..180 {
        physics.step(&mut world, DT).unwrap();
        let y = world
            .get::<&Pose>(joints_last(&joints, &world))
            .unwrap()
            .position
            .y;
        assert!(y.is_finite(), "non-finite at step {step}");
        if step >= 120 {
            for &j in &joints {
                sum += (gap(&world, j) as f64).powi(2);
                n += 1;
            }
        }
    }
    (sum / n as f64).sqrt() as f32
}

/// The 20 kg weight on 0.1 kg links stretches the chain at 2 substeps: each solver pass moves
/// the links and barely the weight. Seeing the weight as at most 2x a link in the joint that
/// holds it (and the links as they are) shares the correction, and the chain closes: its RMS
/// gap falls to less than half. Both must be well above the solver's float noise (10 um) for
/// the comparison to mean anything.
#[test]
fn conditioning_closes_a_heavy_on_light_chain() {
    let plain = hanging_gap(None);
    let conditioned = hanging_gap(Some(2.0));
    println!(
        "RMS joint gap: {:.3} mm plain, {:.3} mm conditioned to 2:1",
        plain * 1e3,
        conditioned * 1e3
    );
    assert!(
        plain > 1e-3,
        "the plain chain should stretch visibly: {plain} m"
    );
    assert!(
        conditioned < 0.5 * plain,
        "conditioning should close the chain: {conditioned} m vs {plain} m"
    );
}

/// Two bodies (10 kg and 0.5 kg) joined by a ball joint, spun rigidly in zero gravity about
/// their centre of mass, so the joint carries the centripetal load. With true masses the
/// joint's equal and opposite impulses keep the pair's momentum (to float noise); conditioned,
/// the pair's centre of mass drifts: the cost `JointMassScale` documents. Moving rigidly in a
/// straight line the joint carries nothing, and conditioning changes nothing.
#[test]
fn conditioning_trades_momentum_under_load_only() {
    let run = |scale: JointMassScale, spin: bool| -> (Vec3, Vec3) {
        let mut world = hecs::World::new();
        let mut physics = PhysicsContext::new(Settings {
            gravity: Vec3::ZERO,
            ..no_sleep()
        });
        let shape = Shape::cuboid(Vec3::splat(0.1));
        let pa = Pose::from_translation(Vec3::new(0.0, 1.0, 0.0));
        let pb = Pose::from_translation(Vec3::new(0.5, 1.0, 0.0));
        let a = dynamic_body(&mut world, &shape, 10.0, pa);
        let b = dynamic_body(&mut world, &shape, 0.5, pb);
        let joint =
            Joint::at_world_frame(a, &pa, b, &pb, Vec3::new(0.25, 1.0, 0.0), Quat::IDENTITY)
                .with_mass_scale(scale);
        world.spawn((joint,));
        let com = (pa.position * 10.0 + pb.position * 0.5) / 10.5;
        let w = if spin {
            Vec3::new(0.0, 4.0, 1.0)
        } else {
            Vec3::ZERO
        };
        let drift = Vec3::new(0.3, 0.0, -0.2);
        for (e, p) in [(a, pa.position), (b, pb.position)] {
            let mut v = world.get::<&mut Velocity>(e).unwrap();
            v.angular = w;
            v.linear = drift + w.cross(p - com);
        }
        let momentum = |world: &hecs::World| {
            [a, b].iter().fold(Vec3::ZERO, |s, &e| {
                s + world.get::<&Velocity>(e).unwrap().linear
                    * world.get::<&RigidBody>(e).unwrap().mass()
            })
        };
        let before = momentum(&world);
        for _ in 0..120 {
            physics.step(&mut world, DT).unwrap();
        }
        (before, momentum(&world))
    };
    let conditioned = JointMassScale::conditioned(10.0, 0.5, 2.0);
    assert!(!conditioned.is_none());
    let (p0, p1) = run(JointMassScale::NONE, true);
    let plain_drift = (p1 - p0).length();
    let (q0, q1) = run(conditioned, true);
    let conditioned_drift = (q1 - q0).length();
    println!(
        "spinning pair: momentum change {plain_drift:.2e} N s plain, {conditioned_drift:.2e} N s conditioned"
    );
    // Float noise on ~3 N s of momentum over 120 steps.
    assert!(
        plain_drift < 1e-4,
        "true masses conserve momentum: {plain_drift}"
    );
    assert!(
        conditioned_drift > 100.0 * plain_drift.max(1e-6),
        "conditioning under load is documented not to conserve momentum: {conditioned_drift}"
    );
    let (r0, r1) = run(conditioned, false);
    assert!(
        (r1 - r0).length() < 1e-4,
        "an unloaded conditioned joint keeps momentum: {}",
        (r1 - r0).length()
    );
}

/// Non-finite or negative scales are refused with the joint named.
#[test]
fn bad_mass_scales_are_refused() {
    for bad in [f32::NAN, -1.0, f32::INFINITY] {
        let mut world = hecs::World::new();
        let mut physics = PhysicsContext::new(no_sleep());
        let anchor = static_body(&mut world, Vec3::Y);
        let shape = Shape::cuboid(Vec3::splat(0.1));
        let pose = Pose::from_translation(Vec3::new(0.0, 0.5, 0.0));
        let body = dynamic_body(&mut world, &shape, 1.0, pose);
        let pa = *world.get::<&Pose>(anchor).unwrap();
        let scale = JointMassScale {
            inv_mass_b: bad,
            ..JointMassScale::NONE
        };
        let joint =
            world.spawn((
                Joint::at_world_frame(anchor, &pa, body, &pose, Vec3::Y, Quat::IDENTITY)
                    .with_mass_scale(scale),
            ));
        match physics.step(&mut world, DT) {
            Err(PhysicsError::InvalidJointLimit { joint: j, axis, .. }) => {
                assert_eq!(j, joint);
                assert_eq!(axis, "mass scale");
            }
            other => panic!("scale {bad}: expected a mass-scale error, got {other:?}"),
        }
    }
    // The ratio helper: static sides, bad ratios and ratios within bounds leave the joint alone.
    assert!(JointMassScale::conditioned(0.0, 5.0, 2.0).is_none());
    assert!(JointMassScale::conditioned(5.0, 1.0, f32::NAN).is_none());
    assert!(JointMassScale::conditioned(5.0, 1.0, 0.5).is_none());
    assert!(JointMassScale::conditioned(5.0, 4.0, 2.0).is_none());
    let s = JointMassScale::conditioned(1.0, 8.0, 2.0);
    assert_eq!(
        (s.inv_mass_a, s.inv_mass_b, s.inv_inertia_b),
        (1.0, 4.0, 4.0)
    );
}
