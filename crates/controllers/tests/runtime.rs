//! Run-time hand-offs of a character: spawned from a running animation with its momentum,
//! gravity scale, and switching its bodies between kinematic and dynamic.

use marionette_controllers::Character;
use marionette_controllers::scene::load_model;
use marionette_physics::glam::{Quat, Vec2, Vec3};
use marionette_physics::{BodyKind, PhysicsContext, Pose, RigidBody, Velocity};

fn setup() -> (
    hecs::World,
    PhysicsContext,
    marionette_rig::SkinnedModel,
    marionette_rig::RagdollSettings,
    Character,
) {
    let (model, settings) = load_model("humanoid", None, None).unwrap();
    let mut world = hecs::World::new();
    let mut physics = PhysicsContext::new(marionette_controllers::character_settings());
    let ch = Character::spawn_standing(
        "runner",
        &mut world,
        &mut physics,
        &settings,
        0.0,
        Vec2::ZERO,
        0.0,
    )
    .unwrap();
    (world, physics, model, settings, ch)
}

fn momentum(world: &hecs::World, ch: &Character) -> (Vec3, f32) {
    let mut p = Vec3::ZERO;
    let mut m = 0.0;
    for &e in &ch.bodies {
        let b = world.get::<&RigidBody>(e).unwrap();
        p += world.get::<&Velocity>(e).unwrap().linear * b.mass();
        m += b.mass();
    }
    (p, m)
}

fn world_com(world: &hecs::World, ch: &Character) -> Vec3 {
    let mut sum = Vec3::ZERO;
    let mut m = 0.0;
    for &e in &ch.bodies {
        let b = world.get::<&RigidBody>(e).unwrap();
        sum += b.world_com(&world.get::<&Pose>(e).unwrap()) * b.mass();
        m += b.mass();
    }
    sum / m
}

/// The placement at time `t` of a root moving at `v` and turning at `w` from `start`.
fn placement_at(start: &Pose, v: Vec3, w: Vec3, t: f32) -> Pose {
    Pose::new(
        start.position + v * t,
        (Quat::from_scaled_axis(w * t) * start.rotation).normalize(),
    )
}

/// A character placed in its clip mid-motion while its root runs at 3 m/s and turns at
/// 0.8 rad/s: the bodies' momentum is the animation's, M dx_com/dt, measured independently
/// from the poses 1/120 s either side (a central difference of the whole body's COM), within
/// 1 %. In place (no root motion) the limbs' momentum alone (12 N s, mostly vertical in
/// this frame of the clip) agrees within 1 % of itself too.
#[test]
fn spawned_from_a_running_animation_keeps_the_animations_momentum() {
    let (mut world, mut physics, model, settings, ch) = setup();
    let clip = model.animations[0].name.clone();
    let t = 2.3;
    let start = Pose::new(Vec3::new(0.0, 0.3, 0.0), Quat::from_rotation_y(0.4));
    let h = 1.0 / 120.0;
    for (v, w) in [
        (Vec3::new(3.0, 0.0, 0.5), Vec3::new(0.0, 0.8, 0.0)),
        (Vec3::ZERO, Vec3::ZERO),
    ] {
        // The reference: the whole body's COM either side of t.
        let mut com = [Vec3::ZERO; 2];
        for (k, dt) in [-h, h].into_iter().enumerate() {
            ch.place_in_motion(
                &mut world,
                &mut physics,
                &settings,
                &model,
                (&clip, t + dt),
                &placement_at(&start, v, w, dt),
                (v, w),
            )
            .unwrap();
            com[k] = world_com(&world, &ch);
        }
        ch.place_in_motion(
            &mut world,
            &mut physics,
            &settings,
            &model,
            (&clip, t),
            &start,
            (v, w),
        )
        .unwrap();
        let (p, mass) = momentum(&world, &ch);
        let expected = mass * (com[1] - com[0]) / (2.0 * h);
        assert!(
            (p - expected).length() <= 0.01 * expected.length(),
            "momentum {p} N s, the animation's {expected} N s"
        );
    }
    // Bad numbers are refused.
    assert!(
        ch.place_in_motion(
            &mut world,
            &mut physics,
            &settings,
            &model,
            (&clip, t),
            &start,
            (Vec3::NAN, Vec3::ZERO),
        )
        .is_err()
    );
    assert!(
        ch.place_in_motion(
            &mut world,
            &mut physics,
            &settings,
            &model,
            ("no such clip", t),
            &start,
            (Vec3::ZERO, Vec3::ZERO),
        )
        .is_err()
    );
}

/// Legs kinematic (held where they are), the rest dynamic: the upper body hangs on the
/// pelvis without falling through; turned dynamic again, the whole body falls as a ragdoll.
/// Gravity scale 0 keeps a ragdoll afloat.
#[test]
fn kinematic_parts_and_gravity_scale() {
    let (mut world, mut physics, _model, _settings, ch) = setup();
    let legs: Vec<usize> = ch
        .part_names
        .iter()
        .enumerate()
        .filter(|(_, n)| {
            n.contains("thigh") || n.contains("shin") || n.contains("foot") || *n == "pelvis"
        })
        .map(|(i, _)| i)
        .collect();
    assert!(legs.len() >= 5, "{:?}", ch.part_names);
    for &i in &legs {
        PhysicsContext::set_body_kind(&mut world, ch.bodies[i], BodyKind::Kinematic).unwrap();
    }
    let pelvis = ch.require_part("pelvis").unwrap();
    let y0 = world.get::<&Pose>(ch.bodies[pelvis]).unwrap().position.y;
    for _ in 0..60 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
    }
    let y1 = world.get::<&Pose>(ch.bodies[pelvis]).unwrap().position.y;
    assert_eq!(y0, y1, "kinematic pelvis with zero velocity stays");
    let head = ch.require_part("head").unwrap();
    let head_y = world.get::<&Pose>(ch.bodies[head]).unwrap().position.y;
    assert!(head_y > y1, "the upper body stays above the held pelvis");
    for &i in &legs {
        PhysicsContext::set_body_kind(&mut world, ch.bodies[i], BodyKind::Dynamic).unwrap();
    }
    for _ in 0..180 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
    }
    let fallen = world.get::<&Pose>(ch.bodies[head]).unwrap().position.y;
    assert!(fallen < 0.5, "a limp ragdoll falls: head at {fallen} m");

    let (mut world, mut physics, _model, _settings, ch) = setup();
    ch.set_gravity_scale(&mut world, 0.0).unwrap();
    // Lift it off the floor first so nothing pushes it.
    for &e in &ch.bodies {
        world.get::<&mut Pose>(e).unwrap().position.y += 0.5;
    }
    let before = world_com(&world, &ch);
    for _ in 0..60 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
    }
    let after = world_com(&world, &ch);
    assert!(
        (after - before).length() < 1e-3,
        "weightless drift {}",
        (after - before).length()
    );
    assert!(ch.set_gravity_scale(&mut world, f32::NAN).is_err());
}
