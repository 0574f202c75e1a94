//! Changing the world while it runs: despawning bodies and joints between steps leaves the
//! rest stepping exactly as if they had never been there; spawning later works; stale
//! caches do not pile up.

use marionette_physics::glam::{Quat, Vec3};
use marionette_physics::scenes::{self, HumanoidOptions, SpawnedHumanoid};
use marionette_physics::{PhysicsContext, PhysicsEvent, Pose, Settings, state_hash};

const DT: f32 = 1.0 / 60.0;

/// Capsule humanoids dropped in a heap at `x`, spawned by `spawn_one`.
fn placements(x: f32) -> Vec<Pose> {
    (0..3)
        .map(|k| {
            Pose::new(
                Vec3::new(x + 0.2 * k as f32, 0.6 + 0.5 * k as f32, 0.1 * k as f32),
                Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)
                    * Quat::from_rotation_x(0.7 * k as f32),
            )
        })
        .collect()
}

fn spawn(world: &mut hecs::World, at: &Pose) -> SpawnedHumanoid {
    scenes::spawn_capsule_humanoid(world, at, HumanoidOptions::default()).unwrap()
}

/// Two heaps of ragdolls, 30 m apart, spawned interleaved; after 60 steps the far heap is
/// despawned (bodies and joints). The near heap never touched it, so the world must step
/// bit-identically to one that only ever had the near heap: before the despawn, at it, and
/// after. The despawn ends the far heap's floor contacts with events.
#[test]
fn despawning_a_separate_heap_leaves_the_rest_bit_identical() {
    let settings = Settings {
        substeps: 4,
        ..Settings::default()
    };
    let (near, far) = (placements(0.0), placements(30.0));
    let mut both = hecs::World::new();
    scenes::spawn_ground(&mut both);
    let mut only = hecs::World::new();
    scenes::spawn_ground(&mut only);
    let mut far_entities = Vec::new();
    for (a, b) in near.iter().zip(&far) {
        spawn(&mut both, a);
        let f = spawn(&mut both, b);
        far_entities.extend(f.bodies.iter().chain(&f.joints).copied());
        spawn(&mut only, a);
    }
    let far_bodies: Vec<hecs::Entity> = far_entities
        .iter()
        .copied()
        .filter(|&e| both.get::<&marionette_physics::RigidBody>(e).is_ok())
        .collect();
    let (mut pa, mut pb) = (PhysicsContext::new(settings), PhysicsContext::new(settings));
    let hash_near = |w: &hecs::World, skip: &[hecs::Entity]| {
        // The near heap and the ground only: copy them into a scratch world in entity order.
        let mut scratch = hecs::World::new();
        let mut rows: Vec<_> = w
            .query::<(hecs::Entity, &Pose, &marionette_physics::Velocity)>()
            .iter()
            .filter(|(e, _, _)| !skip.contains(e))
            .map(|(e, p, v)| (e.to_bits(), *p, *v))
            .collect();
        rows.sort_by_key(|r| r.0);
        for (_, p, v) in rows {
            scratch.spawn((marionette_physics::RigidBody::fixed(), p, v));
        }
        state_hash(&scratch)
    };
    for step in 0..180 {
        if step == 60 {
            for &e in &far_entities {
                both.despawn(e).unwrap();
            }
        }
        pa.step(&mut both, DT).unwrap();
        pb.step(&mut only, DT).unwrap();
        if step == 60 {
            let ended = pa
                .drain_events()
                .filter(|e| {
                    matches!(e, PhysicsEvent::ContactEnded { entity_a, entity_b }
                        if far_bodies.contains(entity_a) || far_bodies.contains(entity_b))
                })
                .count();
            assert!(ended > 0, "the far heap's contacts should end");
        }
        let skip = if step < 60 { &far_bodies[..] } else { &[] };
        assert_eq!(hash_near(&both, skip), hash_near(&only, &[]), "step {step}");
    }
    assert_eq!(state_hash(&both), state_hash(&only));
}

/// A heap that gains a ragdoll mid-run keeps stepping, and the new one lands on it; joint
/// impulses of despawned joints are forgotten.
#[test]
fn spawning_later_and_no_stale_joint_impulses() {
    let mut world = hecs::World::new();
    scenes::spawn_ground(&mut world);
    let mut physics = PhysicsContext::new(Settings::default());
    let first = spawn(&mut world, &placements(0.0)[0]);
    for _ in 0..30 {
        physics.step(&mut world, DT).unwrap();
    }
    let second = spawn(&mut world, &placements(0.0)[2]);
    for _ in 0..120 {
        physics.step(&mut world, DT).unwrap();
    }
    let y = world.get::<&Pose>(second.bodies[0]).unwrap().position.y;
    assert!(
        y < 0.6 && y > 0.05,
        "the second ragdoll lies on the first or the floor: {y}"
    );
    for &j in &first.joints {
        assert!(physics.joint_impulses(j).is_some());
    }
    for &e in first.bodies.iter().chain(&first.joints) {
        world.despawn(e).unwrap();
    }
    physics.step(&mut world, DT).unwrap();
    for &j in &first.joints {
        assert!(
            physics.joint_impulses(j).is_none(),
            "stale impulses of {j:?}"
        );
    }
}
