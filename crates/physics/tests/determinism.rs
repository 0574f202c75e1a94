//! Determinism and snapshot/restore: bit-identical results.

use marionette_physics::glam::Vec3;
use marionette_physics::scenes::{self, HumanoidOptions, Scene};
use marionette_physics::{Pose, state_hash};

/// The capsule humanoid dropped onto a 5-box stack: small enough for a test build.
fn humanoid_on_stack() -> Scene {
    let mut scene = scenes::box_stack(5, 0.25);
    // Awake all along, so every one of the steps exercises the whole pipeline.
    scene.context.settings.sleeping = false;
    let placement = Pose::from_translation(Vec3::new(0.1, 2.5 + 0.95, 0.05));
    let h =
        scenes::spawn_capsule_humanoid(&mut scene.world, &placement, HumanoidOptions::default())
            .unwrap();
    scene.bodies.extend(h.bodies);
    scene.joints.extend(h.joints);
    scene
}

#[test]
fn same_inputs_give_bit_identical_states() {
    let run = || {
        let mut s = humanoid_on_stack();
        for _ in 0..1000 {
            s.step(1.0 / 60.0).unwrap();
        }
        (state_hash(&s.world), s.quality())
    };
    let (a, qa) = run();
    let (b, _) = run();
    assert_eq!(a, b, "two runs of the same scene differ");
    assert!(qa.max_linear_speed.is_finite());
}

#[test]
fn restored_snapshot_continues_bit_identically() {
    let mut s = humanoid_on_stack();
    for _ in 0..120 {
        s.step(1.0 / 60.0).unwrap();
    }
    let saved = s.context.snapshot(&s.world);
    let hash_at_save = state_hash(&s.world);
    for _ in 0..200 {
        s.step(1.0 / 60.0).unwrap();
    }
    let reference = state_hash(&s.world);
    s.context.restore(&mut s.world, &saved).unwrap();
    assert_eq!(
        state_hash(&s.world),
        hash_at_save,
        "restore brings the saved state back"
    );
    for _ in 0..200 {
        s.step(1.0 / 60.0).unwrap();
    }
    assert_eq!(
        state_hash(&s.world),
        reference,
        "the restored world continues bit-identically"
    );
}

#[test]
fn restore_into_a_changed_world_is_refused() {
    let mut s = scenes::box_stack(2, 0.5);
    let saved = s.context.snapshot(&s.world);
    let gone = s.bodies[1];
    s.world.despawn(gone).unwrap();
    let before = state_hash(&s.world);
    assert!(s.context.restore(&mut s.world, &saved).is_err());
    assert_eq!(state_hash(&s.world), before, "nothing changed");
}

/// A world large enough for the parallel pair search and contact preparation (30 ragdolls
/// dropped in ten heaps: 571 proxies, over 256 manifolds once they land) gives the serial
/// run's state hash at every step on pools of 1, 2 and 3 threads.
#[test]
fn a_large_world_does_not_depend_on_threads() {
    let run = |parallel: bool, threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let scenes::Scene {
                mut world,
                mut context,
                ..
            } = scenes::ragdoll_heaps(30, HumanoidOptions::default());
            context.settings.parallel = parallel;
            let mut hashes = Vec::new();
            let mut most_manifolds = 0;
            for _ in 0..120 {
                let stats = context.step(&mut world, 1.0 / 60.0).unwrap();
                most_manifolds = most_manifolds.max(stats.manifolds);
                hashes.push(state_hash(&world));
            }
            let colliders = world
                .query::<&marionette_physics::Collider>()
                .iter()
                .count();
            (hashes, most_manifolds, colliders)
        })
    };
    let (serial, manifolds, colliders) = run(false, 1);
    assert!(
        colliders > 512 && manifolds > 256,
        "large enough for the parallel paths: {colliders} colliders, {manifolds} manifolds"
    );
    for threads in [1, 2, 3] {
        let (parallel, _, _) = run(true, threads);
        assert_eq!(parallel, serial, "{threads} threads");
    }
}

/// Several islands (the humanoid on the stack, three humanoids apart, two boxes on one moving
/// kinematic slab, a free-flying ball) stepped serially, and in parallel on pools of 1, 2 and
/// 3 threads: every step's state hash is the same. The solver splits the step by island (a
/// split that depends on the scene alone), so threads change who solves what, never the bits.
#[test]
fn results_do_not_depend_on_threads() {
    use marionette_physics::{Collider, KinematicTarget, RigidBody, Shape, Velocity};
    let build = |parallel: bool| {
        let mut s = humanoid_on_stack();
        s.context.settings.parallel = parallel;
        for k in 0..3 {
            let placement = Pose::from_translation(Vec3::new(3.0 + 2.0 * k as f32, 1.5, 0.0));
            let h = scenes::spawn_capsule_humanoid(
                &mut s.world,
                &placement,
                HumanoidOptions::default(),
            )
            .unwrap();
            s.bodies.extend(h.bodies);
            s.joints.extend(h.joints);
        }
        // A kinematic slab sliding under two boxes that are two islands of their own.
        let slab_pose = Pose::from_translation(Vec3::new(-4.0, 0.5, 0.0));
        let slab = s.world.spawn((
            RigidBody::kinematic(),
            slab_pose,
            Velocity::default(),
            Collider::new(Shape::cuboid(Vec3::new(1.5, 0.1, 0.5))),
        ));
        let mut target = slab_pose;
        target.position.x += 0.01;
        s.world
            .insert_one(slab, KinematicTarget { pose: target })
            .unwrap();
        for x in [-5.0, -3.0] {
            let shape = Shape::cuboid(Vec3::splat(0.2));
            let mp = shape.mass_properties_with_mass(2.0).unwrap();
            s.world.spawn((
                RigidBody::dynamic().with_mass_properties(mp).unwrap(),
                Pose::from_translation(Vec3::new(x, 0.85, 0.0)),
                Velocity::default(),
                Collider::new(shape),
            ));
        }
        let ball = Shape::sphere(0.1);
        let mp = ball.mass_properties_with_mass(1.0).unwrap();
        s.world.spawn((
            RigidBody::dynamic().with_mass_properties(mp).unwrap(),
            Pose::from_translation(Vec3::new(0.0, 8.0, 6.0)),
            Velocity {
                linear: Vec3::new(1.0, 2.0, 0.0),
                angular: Vec3::ZERO,
            },
            Collider::new(ball),
        ));
        (s, slab)
    };
    let run = |parallel: bool, threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (mut s, slab) = build(parallel);
            let mut hashes = Vec::new();
            let mut most_groups = 0;
            for step in 0..150 {
                let mut target = *s.world.get::<&Pose>(slab).unwrap();
                target.position.x += 0.01 * (step as f32 * 0.05).cos();
                s.world
                    .insert_one(slab, KinematicTarget { pose: target })
                    .unwrap();
                let stats = s.context.step(&mut s.world, 1.0 / 60.0).unwrap();
                most_groups = most_groups.max(stats.solver_groups);
                hashes.push(state_hash(&s.world));
            }
            (hashes, most_groups)
        })
    };
    let (serial, groups) = run(false, 1);
    assert!(
        groups >= 6,
        "the scene should split into several groups: {groups}"
    );
    for threads in [1, 2, 3] {
        let (parallel, _) = run(true, threads);
        let first_difference = serial.iter().zip(&parallel).position(|(a, b)| a != b);
        assert_eq!(
            first_difference, None,
            "{threads} threads: the state differs from the serial run from step {first_difference:?}"
        );
    }
}
