//! Step events: contacts began and ended with their impulse, joint force reports and breaks,
//! sleep and wake, in a deterministic order.

mod common;

use common::{dynamic_body, static_body};
use marionette_physics::glam::Vec3;
use marionette_physics::scenes;
use marionette_physics::{
    Collider, Joint, PhysicsContext, PhysicsEvent, Pose, RigidBody, Settings, Shape, Velocity,
};

const DT: f32 = 1.0 / 60.0;
const G: f32 = 9.81;

/// A 2 kg ball dropped from 0.5 m (its bottom) onto a static box floor.
fn ball_drop() -> (hecs::World, PhysicsContext, hecs::Entity, hecs::Entity) {
    let mut world = hecs::World::new();
    let ground = scenes::spawn_ground(&mut world);
    let shape = Shape::sphere(0.1);
    let mp = shape.mass_properties_with_mass(2.0).unwrap();
    let ball = world.spawn((
        RigidBody::dynamic().with_mass_properties(mp).unwrap(),
        Pose::from_translation(Vec3::new(0.0, 0.6, 0.0)),
        Velocity::default(),
        Collider::new(shape),
    ));
    (
        world,
        PhysicsContext::new(Settings::default()),
        ground,
        ball,
    )
}

/// One `ContactBegan` when the ball lands, carrying the impact: with no restitution the
/// contact stops the ball, so its impulse over the landing step is the momentum it had plus
/// what gravity adds in that step, m (sqrt(2 g h) + g dt) at most; the landing step may catch
/// the ball a little before the full drop, so at least 80 % of it. No `ContactEnded` while it
/// rests; it falls asleep once (`Slept`), wakes when pushed (`Woke`), and lifting it off the
/// floor ends the contact.
#[test]
fn contact_began_with_the_impact_then_sleep_wake_and_end() {
    let (mut world, mut physics, ground, ball) = ball_drop();
    let mut events = Vec::new();
    let mut landed_at = None;
    for step in 0..400 {
        physics.step(&mut world, DT).unwrap();
        for e in physics.drain_events() {
            if matches!(e, PhysicsEvent::ContactBegan { .. }) && landed_at.is_none() {
                landed_at = Some(step);
            }
            events.push(e);
        }
    }
    let began: Vec<_> = events
        .iter()
        .filter(|e| matches!(e, PhysicsEvent::ContactBegan { .. }))
        .collect();
    assert_eq!(began.len(), 1, "{events:?}");
    let PhysicsEvent::ContactBegan {
        entity_a,
        entity_b,
        point,
        normal,
        impulse,
    } = *began[0]
    else {
        unreachable!()
    };
    // The pair in entity order, normal from a to b.
    assert_eq!((entity_a, entity_b), (ground, ball));
    assert!((normal - Vec3::Y).length() < 1e-3, "{normal}");
    // The point is the manifold's at the step's start (speculative contacts touch within the
    // step): within one step's travel, sqrt(2 g h) dt, of the floor.
    assert!(point.y.abs() < (2.0 * G * 0.5f32).sqrt() * DT, "{point}");
    assert!(point.x.abs() < 1e-3 && point.z.abs() < 1e-3, "{point}");
    let full = 2.0 * ((2.0 * G * 0.5f32).sqrt() + G * DT);
    assert!(
        impulse <= 1.02 * full && impulse >= 0.8 * full,
        "impulse {impulse} N s, at most {full}"
    );
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, PhysicsEvent::ContactEnded { .. })),
        "{events:?}"
    );
    let slept = events
        .iter()
        .filter(|e| **e == PhysicsEvent::Slept { body: ball })
        .count();
    assert_eq!(slept, 1, "the ball should fall asleep once in 400 steps");

    // A push wakes it.
    world
        .insert_one(
            ball,
            marionette_physics::ExternalForce {
                force: Vec3::new(5.0, 0.0, 0.0),
                torque: Vec3::ZERO,
            },
        )
        .unwrap();
    physics.step(&mut world, DT).unwrap();
    let e: Vec<_> = physics.drain_events().collect();
    assert!(e.contains(&PhysicsEvent::Woke { body: ball }), "{e:?}");
    // Thrown upward it leaves the floor: the contact ends.
    world.get::<&mut Velocity>(ball).unwrap().linear = Vec3::new(0.0, 5.0, 0.0);
    let mut ended = 0;
    for _ in 0..10 {
        physics.step(&mut world, DT).unwrap();
        ended += physics
            .drain_events()
            .filter(|e| {
                *e == PhysicsEvent::ContactEnded {
                    entity_a: ground,
                    entity_b: ball,
                }
            })
            .count();
    }
    assert_eq!(ended, 1);
}

/// A 10 kg body hanging from a static anchor: the joint carries its weight, m g = 98.1 N.
/// With a report threshold of 50 N every step reports about that force; a second hanger whose
/// joint breaks at 80 N breaks in its first step, once, and then falls freely.
#[test]
fn joint_force_reports_and_breaks() {
    let mut world = hecs::World::new();
    let mut physics = PhysicsContext::new(Settings::default());
    let anchor = static_body(&mut world, Vec3::new(0.0, 2.0, 0.0));
    let anchor2 = static_body(&mut world, Vec3::new(2.0, 2.0, 0.0));
    let shape = Shape::cuboid(Vec3::splat(0.1));
    let hanger = dynamic_body(
        &mut world,
        &shape,
        10.0,
        Pose::from_translation(Vec3::new(0.0, 1.5, 0.0)),
    );
    let falling = dynamic_body(
        &mut world,
        &shape,
        10.0,
        Pose::from_translation(Vec3::new(2.0, 1.5, 0.0)),
    );
    let at = |a: hecs::Entity, b: hecs::Entity, x: f32, w: &hecs::World| {
        let pa = *w.get::<&Pose>(a).unwrap();
        let pb = *w.get::<&Pose>(b).unwrap();
        Joint::at_world_frame(a, &pa, b, &pb, Vec3::new(x, 2.0, 0.0), Default::default())
    };
    let holding = world.spawn((at(anchor, hanger, 0.0, &world).with_force_report(50.0),));
    let breaking =
        world.spawn((at(anchor2, falling, 2.0, &world).with_break_limits(Some(80.0), None),));
    let mut reports = Vec::new();
    let mut broke = 0;
    for _ in 0..120 {
        physics.step(&mut world, DT).unwrap();
        for e in physics.drain_events() {
            match e {
                PhysicsEvent::JointForce { joint, force, .. } => {
                    assert_eq!(joint, holding);
                    reports.push(force);
                }
                PhysicsEvent::JointBroke { joint, force, .. } => {
                    assert_eq!(joint, breaking);
                    assert!(force > 80.0);
                    broke += 1;
                }
                _ => {}
            }
        }
    }
    assert_eq!(broke, 1);
    assert!(world.get::<&Joint>(breaking).unwrap().broken);
    assert!(!world.get::<&Joint>(holding).unwrap().broken);
    // Every step after the first few (the pendulum settles from its spawn) reports m g.
    assert!(reports.len() >= 110, "{} reports", reports.len());
    for f in &reports[10..] {
        assert!((f - 10.0 * G).abs() < 0.02 * 10.0 * G, "force {f} N");
    }
    // The broken one fell freely from its first step: 2 s of free fall minus a step.
    let y = world.get::<&Pose>(falling).unwrap().position.y;
    let t = 119.0 * DT;
    let expected = 1.5 - 0.5 * G * t * t;
    assert!(
        (y - expected).abs() < 0.1,
        "y {y}, free fall gives {expected}"
    );
    // Bad thresholds are refused.
    world.get::<&mut Joint>(holding).unwrap().break_force = Some(f32::NAN);
    assert!(physics.step(&mut world, DT).is_err());
}

/// The same pile gives the same events in the same order, twice; within a step, contacts
/// ended come before contacts began, each sorted by pair.
#[test]
fn event_order_is_deterministic() {
    let run = || {
        let mut scene = scenes::pyramid(6, 0.25);
        let mut log = Vec::new();
        for step in 0..240 {
            scene.step(DT).unwrap();
            let events: Vec<PhysicsEvent> = scene.context.drain_events().collect();
            // Within the step: the documented order.
            let rank = |e: &PhysicsEvent| match e {
                PhysicsEvent::ContactEnded { .. } => 0,
                PhysicsEvent::ContactBegan { .. } => 1,
                PhysicsEvent::JointForce { .. } | PhysicsEvent::JointBroke { .. } => 2,
                PhysicsEvent::Woke { .. } => 3,
                PhysicsEvent::Slept { .. } => 4,
            };
            assert!(
                events.windows(2).all(|w| rank(&w[0]) <= rank(&w[1])),
                "step {step}: {events:?}"
            );
            log.extend(events.into_iter().map(|e| format!("{step} {e:?}")));
        }
        log
    };
    let (a, b) = (run(), run());
    assert!(a.iter().any(|e| e.contains("ContactBegan")));
    assert!(
        a.iter().any(|e| e.contains("Slept")),
        "the pyramid should come to rest"
    );
    assert_eq!(a, b);
}

/// A snapshot restores the touching pairs: the events after a restore are those of the
/// original run, and events from before it are dropped.
#[test]
fn restore_replays_the_same_events() {
    let (mut world, mut physics, _, _) = ball_drop();
    for _ in 0..10 {
        physics.step(&mut world, DT).unwrap();
    }
    physics.drain_events().for_each(drop);
    let snap = physics.snapshot(&world);
    let mut first = Vec::new();
    for _ in 0..60 {
        physics.step(&mut world, DT).unwrap();
        first.extend(physics.drain_events());
    }
    physics.step(&mut world, DT).unwrap(); // undrained: a restore drops them
    physics.restore(&mut world, &snap).unwrap();
    assert!(physics.events().is_empty());
    let mut second = Vec::new();
    for _ in 0..60 {
        physics.step(&mut world, DT).unwrap();
        second.extend(physics.drain_events());
    }
    assert!(!first.is_empty());
    assert_eq!(first, second);
}
