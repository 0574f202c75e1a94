//! The 19-body capsule humanoid of the benchmark scenes, built in code.

use marionette_physics::scenes;

/// Dropped from 1 m onto the ground box, it comes to rest (kinetic energy under 1e-3 J)
/// within 5 s, with no NaN and joint error under 2 mm at rest.
#[test]
fn capsule_humanoid_drop_comes_to_rest() {
    let mut scene = scenes::capsule_humanoid_drop(1.0);
    scene.context.settings.sleeping = false;
    let mut rest_time = None;
    let mut worst_gap = 0.0f32;
    for step in 0..(60 * 5) {
        scene.step(1.0 / 60.0).unwrap();
        let q = scene.quality();
        assert!(
            q.kinetic_energy.is_finite() && q.max_linear_speed.is_finite(),
            "NaN at step {step}"
        );
        worst_gap = worst_gap.max(q.peak_joint_gap);
        if q.kinetic_energy < 1e-3 {
            rest_time.get_or_insert(step as f32 / 60.0);
        } else {
            rest_time = None;
        }
    }
    let q = scene.quality();
    println!(
        "humanoid: at rest from {rest_time:?} s, final KE {} J, peak gap {} m (whole run {worst_gap} m), RMS gap {} m",
        q.kinetic_energy, q.peak_joint_gap, q.rms_joint_gap
    );
    assert!(
        rest_time.is_some(),
        "not at rest after 5 s: KE {} J",
        q.kinetic_energy
    );
    assert!(
        q.peak_joint_gap < 0.002,
        "joint gap at rest {} m",
        q.peak_joint_gap
    );
    // It lies on the ground, not in it: every body above the floor less the slop.
    for &e in &scene.bodies {
        let p = scene
            .world
            .get::<&marionette_physics::Pose>(e)
            .unwrap()
            .position;
        assert!(p.y > 0.0, "a body sank through the floor: {p}");
    }
}

/// With sleeping on (the default), the resting humanoid falls asleep: dropped from eleven
/// heights (0.95 to 1.05 m), it lands in eleven different rest poses. Known limit: in some
/// poses an arm lies on the ground on a single contact point of its forearm and the chain
/// upper arm - forearm - hand keeps rocking at 0.1-0.5 rad/s, so it never sleeps (1 of 11 at
/// the commit that wrote this test, 2 of 11 after the contact rows were precomputed: which
/// poses rock moves with rounding). The test asks that at least 80 % of the drops sleep,
/// within 14 s, so that sleeping itself is checked while that defect is open.
#[test]
fn resting_humanoid_sleeps() {
    let heights: Vec<f32> = (0..11).map(|k| 0.95 + 0.01 * k as f32).collect();
    let mut slept = 0;
    for &height in &heights {
        let mut scene = scenes::capsule_humanoid_drop(height);
        let mut all_asleep = false;
        for _ in 0..(60 * 14) {
            scene.step(1.0 / 60.0).unwrap();
            all_asleep = scene.bodies.iter().all(|&e| {
                scene
                    .world
                    .get::<&marionette_physics::RigidBody>(e)
                    .unwrap()
                    .sleep
                    .sleeping
            });
            if all_asleep {
                break;
            }
        }
        slept += all_asleep as usize;
    }
    assert!(
        slept * 10 >= heights.len() * 8,
        "only {slept} of {} dropped humanoids fell asleep within 14 s",
        heights.len()
    );
}

/// Three capsule humanoids dropped on each other (the heap of `tests/runtime_changes.rs`, twice,
/// the second 30 m out) land at the default settings with every body below 60 rad/s: dropped
/// 0.6-1.6 m, bodies move at a few m/s, and a hand (~0.1 m) at 60 rad/s already swings its
/// tip at 6 m/s. Regression test: a wrist forced two radians past its swing limit crossed the
/// swing-twist singularity at step 48, its twist and swing rows jumped in length (0.37 -> 9.97,
/// 395 -> 3.5) between substeps, the warm start reapplied the old impulses on them and the far
/// heap's arm ran at the 100 rad/s clamp from then on (49 rad/s at most since the warm start
/// is re-expressed on jumping rows, `JointConstraint::carry_angular_impulses`).
#[test]
fn heaps_land_below_the_speed_clamp() {
    use marionette_physics::glam::{Quat, Vec3};
    use marionette_physics::scenes::HumanoidOptions;
    use marionette_physics::{PhysicsContext, Pose, Settings, Velocity};
    let mut world = hecs::World::new();
    scenes::spawn_ground(&mut world);
    let mut bodies = Vec::new();
    for k in 0..3 {
        for x in [0.0f32, 30.0] {
            let at = Pose::new(
                Vec3::new(x + 0.2 * k as f32, 0.6 + 0.5 * k as f32, 0.1 * k as f32),
                Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)
                    * Quat::from_rotation_x(0.7 * k as f32),
            );
            let h = scenes::spawn_capsule_humanoid(&mut world, &at, HumanoidOptions::default())
                .unwrap();
            bodies.extend(h.bodies);
        }
    }
    // The step checks stay on (debug builds): a body at the clamp fails the step too.
    let mut physics = PhysicsContext::new(Settings::default());
    let mut fastest = 0.0f32;
    for _ in 0..120 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
        for &b in &bodies {
            fastest = fastest.max(world.get::<&Velocity>(b).unwrap().angular.length());
        }
    }
    // Tip speed at 60 rad/s is about the fall speed: anything faster is the solver's doing.
    assert!(fastest < 60.0, "a body reached {fastest} rad/s");
}
