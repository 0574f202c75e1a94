//! Contact checks: stacks, pyramids, tunnelling, restitution, friction.

mod common;
use common::*;

use marionette_physics::glam::Vec3;
use marionette_physics::scenes;
use marionette_physics::{
    Collider, Joint, PhysicsContext, Pose, RigidBody, Settings, Shape, Velocity,
};

/// Ten 1 m boxes stand for 10 s: the top drifts under 1 cm sideways, and the bottom box
/// rests within slop + 2 mm of the floor.
#[test]
fn ten_box_stack_stands() {
    let mut scene = scenes::box_stack(10, 0.5);
    scene.context.settings.sleeping = false;
    let slop = scene.context.settings.contact_slop;
    let top = *scene.bodies.last().unwrap();
    let bottom = scene.bodies[0];
    let start = pose(&scene.world, top).position;
    for _ in 0..600 {
        scene.step(1.0 / 60.0).unwrap();
    }
    let end = pose(&scene.world, top).position;
    let drift = Vec3::new(end.x - start.x, 0.0, end.z - start.z).length();
    assert!(drift < 0.01, "top box drifted {drift} m");
    let bottom_y = pose(&scene.world, bottom).position.y;
    // Resting penetration is at most the slop; the box centre is half a box above the floor.
    let sink = 0.5 - bottom_y;
    assert!(
        sink.abs() < slop + 0.002,
        "bottom box centre at {bottom_y} m (sinks {sink} m)"
    );
    let q = scene.quality();
    assert!(
        q.max_linear_speed < 0.01,
        "stack still moving: {} m/s",
        q.max_linear_speed
    );
}

/// A pyramid with a 20-box base (210 boxes of 0.5 m) stands for 5 s: no box slides sideways
/// or tips, and it comes to rest. Vertically each of the 20 layers settles by its 1 mm spawn
/// gap plus at most the slop and the soft contact's sag under the load above it.
#[test]
fn pyramid_of_20_stands() {
    let mut scene = scenes::pyramid(20, 0.25);
    scene.context.settings.sleeping = false;
    let slop = scene.context.settings.contact_slop;
    let start: Vec<_> = scene
        .bodies
        .iter()
        .map(|&e| pose(&scene.world, e))
        .collect();
    for i in 0..300 {
        let st = scene.context.step(&mut scene.world, 1.0 / 60.0).unwrap();
        if i > 10 {
            // Warm starting finds most of last step's points again (ids are stable).
            assert!(
                st.matched_points as f32 > 0.9 * st.contact_points as f32,
                "{st:?}"
            );
        }
    }
    let (mut sideways, mut tipped, mut sunk) = (0.0f32, 0.0f32, 0.0f32);
    for (&e, p0) in scene.bodies.iter().zip(&start) {
        let p = pose(&scene.world, e);
        let d = p.position - p0.position;
        sideways = sideways.max(Vec3::new(d.x, 0.0, d.z).length());
        tipped = tipped.max(
            marionette_physics::math::rotation_vector(p.rotation * p0.rotation.conjugate())
                .length(),
        );
        sunk = sunk.max(-d.y);
    }
    println!(
        "pyramid: sideways {sideways:.4} m, tipped {:.3} deg, top sank {sunk:.4} m",
        tipped.to_degrees()
    );
    // Standing: no box moves sideways by more than a tenth of its size.
    assert!(sideways < 0.05, "a box slid {sideways} m");
    assert!(
        tipped < 2f32.to_radians(),
        "a box tipped {} degrees",
        tipped.to_degrees()
    );
    assert!(
        sunk < 20.0 * (0.001 + slop + 0.003),
        "the top sank {sunk} m"
    );
    let q = scene.quality();
    assert!(
        q.max_linear_speed < 0.05,
        "pyramid still moving: {} m/s",
        q.max_linear_speed
    );
}

/// Boxes sleep when at rest and wake when hit.
#[test]
fn stack_sleeps_and_wakes() {
    let mut scene = scenes::box_stack(3, 0.5);
    for _ in 0..180 {
        scene.step(1.0 / 60.0).unwrap();
    }
    let asleep = |s: &scenes::Scene| {
        s.bodies
            .iter()
            .all(|&e| s.world.get::<&RigidBody>(e).unwrap().sleep.sleeping)
    };
    assert!(asleep(&scene), "the stack falls asleep within 3 s");
    // A push wakes the whole island.
    let top = *scene.bodies.last().unwrap();
    scene.world.get::<&mut Velocity>(top).unwrap().linear = Vec3::new(1.0, 0.0, 0.0);
    scene.step(1.0 / 60.0).unwrap();
    let awake = scene
        .bodies
        .iter()
        .all(|&e| !scene.world.get::<&RigidBody>(e).unwrap().sleep.sleeping);
    assert!(awake, "touching bodies wake together");
}

/// A box dropped with restitution 0.5 from 1 m bounces back to about a quarter of a metre
/// (e^2 h), less what the contact slop and speculative margin take.
#[test]
fn restitution_bounces() {
    let mut world = hecs::World::new();
    world.spawn((
        RigidBody::fixed(),
        Pose::IDENTITY,
        Velocity::default(),
        Collider::new(Shape::plane(Vec3::Y)),
    ));
    let shape = Shape::cuboid(Vec3::splat(0.1));
    let b = dynamic_body(
        &mut world,
        &shape,
        1.0,
        Pose::from_translation(Vec3::new(0.0, 1.1, 0.0)),
    );
    world
        .insert_one(b, Collider::new(shape).with_restitution(0.5))
        .unwrap();
    let mut ctx = PhysicsContext::new(no_sleep());
    let mut bounced = false;
    let mut apex = 0.0f32;
    for _ in 0..120 {
        ctx.step(&mut world, 1.0 / 60.0).unwrap();
        let v = velocity(&world, b).linear.y;
        let y = pose(&world, b).position.y - 0.1;
        if v > 0.5 {
            bounced = true;
        }
        if bounced {
            apex = apex.max(y);
        }
    }
    assert!(bounced, "the box bounces");
    assert!(
        (apex - 0.25).abs() < 0.05,
        "bounce apex {apex} m, expected ~0.25 m"
    );
}

/// Plane pairs are culled by the collider's grown box: a box high above a plane makes no
/// candidate pair, and one thrown down fast (its sweep grows the box) still meets the plane
/// in time and comes to rest on it, never below it.
#[test]
fn plane_pairs_are_culled_above_the_reach_and_kept_within_it() {
    let mut world = hecs::World::new();
    world.spawn((
        RigidBody::fixed(),
        Pose::IDENTITY,
        Velocity::default(),
        Collider::new(Shape::plane(Vec3::Y)),
    ));
    let shape = Shape::cuboid(Vec3::splat(0.1));
    let b = dynamic_body(
        &mut world,
        &shape,
        1.0,
        Pose::from_translation(Vec3::new(0.0, 5.0, 0.0)),
    );
    world.insert_one(b, Collider::new(shape)).unwrap();
    let mut ctx = PhysicsContext::new(no_sleep());
    let stats = ctx.step(&mut world, 1.0 / 60.0).unwrap();
    assert_eq!(stats.candidate_pairs, 0, "a box 4.9 m above the plane");
    // Thrown down at 60 m/s from 1.5 m: 1 m a step, the plane reached within two steps.
    world.get::<&mut Pose>(b).unwrap().position.y = 1.5;
    world.get::<&mut Velocity>(b).unwrap().linear = Vec3::new(0.0, -60.0, 0.0);
    let mut lowest = f32::INFINITY;
    for _ in 0..120 {
        ctx.step(&mut world, 1.0 / 60.0).unwrap();
        lowest = lowest.min(pose(&world, b).position.y - 0.1);
    }
    let rest = pose(&world, b).position.y - 0.1;
    let slop = ctx.settings.contact_slop;
    assert!(lowest > -0.02, "the box went {lowest} m into the plane");
    assert!(rest.abs() < slop + 0.002, "rests {rest} m from the plane");
}

/// A box on a 20 degree slope with friction 0.6 (> tan 20 = 0.36) stays; with 0.2 it slides.
#[test]
fn friction_holds_on_a_slope() {
    for (mu, should_slide) in [(0.6f32, false), (0.2f32, true)] {
        let mut world = hecs::World::new();
        let angle = 20f32.to_radians();
        let rot = marionette_physics::glam::Quat::from_rotation_z(angle);
        world.spawn((
            RigidBody::fixed(),
            Pose::new(Vec3::ZERO, rot),
            Velocity::default(),
            Collider::new(Shape::cuboid(Vec3::new(5.0, 0.5, 5.0))).with_friction(mu),
        ));
        let shape = Shape::cuboid(Vec3::splat(0.2));
        let start = rot * Vec3::new(0.0, 0.7, 0.0);
        let b = dynamic_body(&mut world, &shape, 2.0, Pose::new(start, rot));
        world
            .insert_one(b, Collider::new(shape).with_friction(mu))
            .unwrap();
        let mut ctx = PhysicsContext::new(no_sleep());
        run(&mut ctx, &mut world, 120);
        let moved = (pose(&world, b).position - start).length();
        if should_slide {
            assert!(moved > 0.5, "mu {mu}: slid only {moved} m");
        } else {
            assert!(moved < 0.02, "mu {mu}: crept {moved} m");
        }
    }
}

/// A 0.1 m sphere at 50 m/s does not pass through a 2 cm thick floor box.
#[test]
fn fast_sphere_does_not_tunnel() {
    let mut world = hecs::World::new();
    world.spawn((
        RigidBody::fixed(),
        Pose::IDENTITY,
        Velocity::default(),
        Collider::new(Shape::cuboid(Vec3::new(5.0, 0.01, 5.0))),
    ));
    let b = dynamic_collider(
        &mut world,
        Shape::sphere(0.1),
        1.0,
        Pose::from_translation(Vec3::new(0.0, 3.0, 0.0)),
    );
    world.get::<&mut Velocity>(b).unwrap().linear = Vec3::new(0.0, -50.0, 0.0);
    let mut ctx = PhysicsContext::new(no_sleep());
    let mut lowest = f32::INFINITY;
    for _ in 0..60 {
        ctx.step(&mut world, 1.0 / 60.0).unwrap();
        lowest = lowest.min(pose(&world, b).position.y);
    }
    assert!(
        lowest > 0.0,
        "the sphere went through the floor: lowest centre {lowest} m"
    );
    let y = pose(&world, b).position.y;
    assert!(
        (y - 0.11).abs() < 0.01,
        "the sphere rests on the floor: {y} m"
    );
}

/// Bad settings and shapes give typed errors and change nothing.
#[test]
fn static_only_shapes_on_dynamic_bodies_are_refused() {
    let mut world = hecs::World::new();
    let e = world.spawn((
        RigidBody::dynamic(),
        Pose::IDENTITY,
        Velocity::default(),
        Collider::new(Shape::plane(Vec3::Y)),
    ));
    let mut ctx = PhysicsContext::new(Settings::default());
    let err = ctx.step(&mut world, 1.0 / 60.0).unwrap_err();
    assert_eq!(err, marionette_physics::PhysicsError::StaticOnlyShape(e));
    assert_eq!(pose(&world, e), Pose::IDENTITY);
}

/// Two overlapping spheres 2 cm apart in height, one resting on the other.
fn two_spheres(world: &mut hecs::World) -> (hecs::Entity, hecs::Entity) {
    world.spawn((
        RigidBody::fixed(),
        Pose::IDENTITY,
        Velocity::default(),
        Collider::new(Shape::plane(Vec3::Y)),
    ));
    let low = dynamic_collider(
        world,
        Shape::sphere(0.1),
        1.0,
        Pose::from_translation(Vec3::new(0.0, 0.1, 0.0)),
    );
    let high = dynamic_collider(
        world,
        Shape::sphere(0.1),
        1.0,
        Pose::from_translation(Vec3::new(0.0, 0.31, 0.0)),
    );
    (low, high)
}

/// Groups and masks, the explicit exclusion set and jointed pairs keep bodies from colliding.
#[test]
fn collision_filtering() {
    // Default: the upper sphere rests on the lower one.
    let mut world = hecs::World::new();
    let (_, high) = two_spheres(&mut world);
    let mut ctx = PhysicsContext::new(no_sleep());
    run(&mut ctx, &mut world, 60);
    assert!(pose(&world, high).position.y > 0.28, "stacked");

    // Disjoint groups: it falls through onto the plane.
    let mut world = hecs::World::new();
    let (low, high) = two_spheres(&mut world);
    world.get::<&mut Collider>(low).unwrap().filter = marionette_physics::CollisionFilter {
        groups: 2,
        mask: !4,
    };
    world.get::<&mut Collider>(high).unwrap().filter = marionette_physics::CollisionFilter {
        groups: 4,
        mask: !2,
    };
    let mut ctx = PhysicsContext::new(no_sleep());
    run(&mut ctx, &mut world, 60);
    assert!(
        pose(&world, high).position.y < 0.12,
        "groups and masks: {}",
        pose(&world, high).position.y
    );

    // Excluded pair.
    let mut world = hecs::World::new();
    let (low, high) = two_spheres(&mut world);
    let mut ctx = PhysicsContext::new(no_sleep());
    ctx.exclude_pair(high, low);
    assert!(ctx.is_pair_excluded(low, high));
    run(&mut ctx, &mut world, 60);
    assert!(pose(&world, high).position.y < 0.12, "excluded pair");

    // Jointed pair (a free 6-DOF joint only to link them): no collision unless asked for.
    for collide in [false, true] {
        let mut world = hecs::World::new();
        let (low, high) = two_spheres(&mut world);
        let mut joint =
            marionette_physics::Joint::spherical(low, high, Pose::IDENTITY, Pose::IDENTITY)
                .with_collide_connected(collide);
        joint.linear = [marionette_physics::JointAxis::FREE; 3];
        world.spawn((joint,));
        let mut ctx = PhysicsContext::new(no_sleep());
        run(&mut ctx, &mut world, 60);
        let y = pose(&world, high).position.y;
        assert_eq!(
            y > 0.28,
            collide,
            "jointed pair, collide_connected = {collide}: y = {y}"
        );
    }
}

/// A force on a sleeping body wakes it.
#[test]
fn force_wakes_a_sleeper() {
    let mut scene = scenes::box_stack(1, 0.5);
    for _ in 0..120 {
        scene.step(1.0 / 60.0).unwrap();
    }
    let b = scene.bodies[0];
    assert!(scene.world.get::<&RigidBody>(b).unwrap().sleep.sleeping);
    scene
        .world
        .insert_one(
            b,
            marionette_physics::ExternalForce {
                force: Vec3::new(0.0, 20000.0, 0.0),
                torque: Vec3::ZERO,
            },
        )
        .unwrap();
    scene.step(1.0 / 60.0).unwrap();
    assert!(!scene.world.get::<&RigidBody>(b).unwrap().sleep.sleeping);
    assert!(velocity(&scene.world, b).linear.y > 0.1, "the force acted");
}

/// Static friction has a position level: a 1 kg "foot" box under a 69 kg block (fixed joint)
/// on a 15 degree slope with friction 0.8 (tan 15 deg = 0.27, far inside the cone) must not
/// creep. Velocity-level friction alone lets it slide 14 cm in 10 s at 4 substeps (measured
/// before the anchors); the anchors hold it to the spring's settling offset of a few
/// millimetres.
#[test]
fn loaded_light_box_does_not_creep_down_a_slope() {
    let mut world = hecs::World::new();
    let rot = marionette_physics::glam::Quat::from_rotation_z(15f32.to_radians());
    world.spawn((
        RigidBody::fixed(),
        Pose::new(Vec3::ZERO, rot),
        Velocity::default(),
        Collider::new(Shape::cuboid(Vec3::new(5.0, 0.5, 5.0))).with_friction(0.8),
    ));
    let foot_shape = Shape::cuboid(Vec3::new(0.1, 0.025, 0.05));
    let foot = dynamic_body(
        &mut world,
        &foot_shape,
        1.0,
        Pose::new(rot * Vec3::new(0.0, 0.525, 0.0), rot),
    );
    world
        .insert_one(foot, Collider::new(foot_shape).with_friction(0.8))
        .unwrap();
    let block = dynamic_body(
        &mut world,
        &Shape::cuboid(Vec3::splat(0.1)),
        69.0,
        Pose::new(rot * Vec3::new(0.0, 0.66, 0.0), rot),
    );
    world.spawn((Joint::fixed(
        foot,
        block,
        Pose::from_translation(Vec3::new(0.0, 0.025, 0.0)),
        Pose::from_translation(Vec3::new(0.0, -0.11, 0.0)),
    ),));
    let mut ctx = PhysicsContext::new(no_sleep());
    run(&mut ctx, &mut world, 60);
    let start = pose(&world, foot).position;
    run(&mut ctx, &mut world, 600);
    let crept = (pose(&world, foot).position - start).length();
    eprintln!("the loaded box crept {:.2} mm in 10 s", crept * 1000.0);
    assert!(crept < 0.005, "the loaded box crept {crept} m in 10 s");
}

/// Each foot contact point carries a static-friction anchor while it carries load.
#[test]
fn resting_contacts_carry_friction_anchors() {
    let (mut world, b) = box_on_plane(1.0);
    let mut ctx = PhysicsContext::new(no_sleep());
    run(&mut ctx, &mut world, 30);
    let contact = ctx
        .contacts()
        .iter()
        .find(|c| c.entity_a == b || c.entity_b == b)
        .expect("the box touches the plane");
    assert_eq!(contact.manifold.count, 4);
    for k in 0..4 {
        assert!(contact.impulses[k].normal > 0.0);
        assert!(
            contact.impulses[k].anchor.is_some(),
            "point {k} has no anchor"
        );
    }
}

/// A rounded hull resting on its sole keeps its manifold on the sole: the reduction prefers
/// points within 5 mm of the deepest over a tip 15 mm up that spans more area.
#[test]
fn manifold_prefers_touching_points_over_speculative_tips() {
    // A sole of four corners at y = 0 (0.2 x 0.1 m) and a raised tip far ahead at y = 0.015.
    let points = [
        Vec3::new(-0.05, 0.0, 0.0),
        Vec3::new(0.05, 0.0, 0.0),
        Vec3::new(-0.05, 0.0, 0.15),
        Vec3::new(0.05, 0.0, 0.15),
        Vec3::new(0.0, 0.015, 0.25),
        Vec3::new(-0.05, 0.06, 0.0),
        Vec3::new(0.05, 0.06, 0.0),
        Vec3::new(0.0, 0.06, 0.2),
    ];
    let hull = marionette_physics::ConvexHull::from_points(&points).unwrap();
    let shape = Shape::ConvexHull(std::sync::Arc::new(hull));
    let mut out = Vec::new();
    marionette_physics::narrowphase::collide(
        &shape,
        &Pose::from_translation(Vec3::new(0.0, 0.0005, 0.0)),
        &Shape::plane(Vec3::Y),
        &Pose::IDENTITY,
        0.02,
        &mut out,
    );
    let m = out.first().expect("the hull touches the plane");
    assert_eq!(m.count, 4);
    for p in m.points() {
        assert!(p.separation < 0.005, "a speculative point was kept: {p:?}");
    }
}

/// `detect_contacts` finds what touches without moving anything.
#[test]
fn detect_contacts_moves_nothing() {
    let (mut world, b) = box_on_plane(1.0);
    let start = pose(&world, b);
    let mut ctx = PhysicsContext::new(no_sleep());
    assert!(ctx.contacts().is_empty());
    ctx.detect_contacts(&mut world).unwrap();
    assert_eq!(ctx.contacts().len(), 1);
    assert_eq!(ctx.contacts()[0].manifold.count, 4);
    assert_eq!(pose(&world, b), start);
    assert_eq!(velocity(&world, b), Velocity::default());
    assert_eq!(ctx.step_count(), 0);
}

/// The impulse a contact transmits over a whole step (all substeps) carries a resting body's
/// weight exactly: summed over the points and divided by the step it is m g, while one
/// substep's accumulated impulse is a fraction of it.
#[test]
fn step_impulses_carry_the_weight_of_a_resting_box() {
    let (mut world, b) = box_on_plane(3.0);
    let mut ctx = PhysicsContext::new(no_sleep());
    run(&mut ctx, &mut world, 60);
    let dt = 1.0 / 60.0;
    let c = ctx
        .contacts()
        .iter()
        .find(|c| c.entity_a == b || c.entity_b == b)
        .unwrap();
    let n = c.manifold.count as usize;
    let step: f32 = c.impulses[..n].iter().map(|i| i.step_normal).sum();
    let last: f32 = c.impulses[..n].iter().map(|i| i.normal).sum();
    let weight = 3.0 * 9.81;
    assert!(
        (step / dt - weight).abs() < 0.001 * weight,
        "{} N vs {weight} N",
        step / dt
    );
    let substeps = ctx.settings.substeps as f32;
    assert!((last * substeps / dt - weight).abs() < 0.01 * weight);
}

/// A 0.2 m box of `mass` kg resting on the plane y = 0.
fn box_on_plane(mass: f32) -> (hecs::World, hecs::Entity) {
    let mut world = hecs::World::new();
    world.spawn((
        RigidBody::fixed(),
        Pose::IDENTITY,
        Velocity::default(),
        Collider::new(Shape::plane(Vec3::Y)),
    ));
    let b = dynamic_collider(
        &mut world,
        Shape::cuboid(Vec3::splat(0.1)),
        mass,
        Pose::from_translation(Vec3::new(0.0, 0.1, 0.0)),
    );
    (world, b)
}

/// Resting boxes keep their box-box manifolds from step to step (the pair has not moved
/// relative to itself: `REUSE_DISTANCE`, `REUSE_ANGLE`), the reused points agree with a fresh
/// narrowphase at the same poses within what that motion allows, and a box sliding on the
/// ground box is collided afresh every step.
#[test]
fn resting_box_pairs_reuse_their_manifolds_and_moving_ones_do_not() {
    use marionette_physics::narrowphase;
    use marionette_physics::{REUSE_ANGLE, REUSE_DISTANCE};
    let mut scene = scenes::box_stack(3, 0.5);
    scene.context.settings.sleeping = false;
    let mut reused_steps = 0;
    for step in 0..180 {
        let stats = scene.context.step(&mut scene.world, 1.0 / 60.0).unwrap();
        if step >= 120 && stats.reused_manifolds >= 2 {
            reused_steps += 1;
        }
    }
    assert!(
        reused_steps >= 54,
        "the two box-box pairs were reused in {reused_steps} of 60 settled steps"
    );
    // Each box-box manifold against a fresh narrowphase: the reuse bound is the translation
    // bound plus the rotation bound times the box's half diagonal.
    let bound = REUSE_DISTANCE + REUSE_ANGLE * 0.5 * 3f32.sqrt();
    let mut worst = 0.0f32;
    let mut compared = 0;
    for c in scene.context.contacts() {
        let (Ok(ca), Ok(cb)) = (
            scene.world.get::<&Collider>(c.entity_a),
            scene.world.get::<&Collider>(c.entity_b),
        ) else {
            continue;
        };
        if !matches!(ca.shape, Shape::Cuboid { .. }) || !matches!(cb.shape, Shape::Cuboid { .. }) {
            continue;
        }
        let pa = ca.world_pose(&pose(&scene.world, c.entity_a));
        let pb = cb.world_pose(&pose(&scene.world, c.entity_b));
        let mut fresh = Vec::new();
        narrowphase::collide(&ca.shape, &pa, &cb.shape, &pb, 0.02, &mut fresh);
        let fresh = &fresh[0];
        for p in c.manifold.points() {
            let q = fresh
                .points()
                .iter()
                .min_by(|x, y| {
                    (x.point - p.point)
                        .length()
                        .total_cmp(&(y.point - p.point).length())
                })
                .unwrap();
            worst = worst.max((q.separation - p.separation).abs());
            compared += 1;
        }
        assert!(c.manifold.normal.dot(fresh.normal) > (REUSE_ANGLE).cos());
    }
    eprintln!(
        "reused vs fresh separation: {worst:.2e} m at worst over {compared} points (bound {bound:.4} m)"
    );
    assert!(compared >= 8);
    assert!(worst <= bound, "{worst} m");

    // A box sliding at 1 m/s on the ground box moves 17 mm a step relative to it: its one
    // pair is collided afresh every step.
    let mut scene = scenes::box_stack(1, 0.5);
    scene.context.settings.sleeping = false;
    let mut resting = 0;
    for _ in 0..60 {
        resting += scene
            .context
            .step(&mut scene.world, 1.0 / 60.0)
            .unwrap()
            .reused_manifolds;
    }
    assert!(
        resting >= 50,
        "a resting box reused its manifold in {resting} of 60 steps"
    );
    let top = scene.bodies[0];
    let mut reused = 0;
    for _ in 0..10 {
        scene.world.get::<&mut Velocity>(top).unwrap().linear.x = 1.0;
        reused += scene
            .context
            .step(&mut scene.world, 1.0 / 60.0)
            .unwrap()
            .reused_manifolds;
    }
    assert_eq!(reused, 0, "a sliding pair reused its manifold");

    // A collider whose shape is replaced is collided afresh even though nothing moved: a box
    // 0.1 m taller at the same pose reaches 0.1 m into the ground box.
    let mut scene = scenes::box_stack(1, 0.5);
    scene.context.settings.sleeping = false;
    for _ in 0..60 {
        scene.step(1.0 / 60.0).unwrap();
    }
    let b = scene.bodies[0];
    scene.world.get::<&mut Collider>(b).unwrap().shape = Shape::cuboid(Vec3::new(0.5, 0.6, 0.5));
    let stats = scene.context.step(&mut scene.world, 1.0 / 60.0).unwrap();
    assert_eq!(
        stats.reused_manifolds, 0,
        "a replaced shape reused the old points"
    );
    let deepest = scene
        .context
        .contacts()
        .iter()
        .flat_map(|c| c.manifold.points())
        .map(|p| p.separation)
        .fold(f32::INFINITY, f32::min);
    assert!(
        deepest < -0.05,
        "the taller box's points: deepest {deepest} m"
    );
}

/// `contacts_of` answers what a scan of `contacts()` for the body would, in the same order,
/// for every body of a settling humanoid and a box stack; a despawned body's slot, reused by a
/// new entity, gives the old entity nothing.
#[test]
fn contacts_of_matches_a_scan_of_every_contact() {
    for mut scene in [
        scenes::capsule_humanoid_drop(0.3),
        scenes::box_stack(5, 0.5),
    ] {
        let mut checked = 0;
        for step in 0..120 {
            scene.step(1.0 / 60.0).unwrap();
            if step % 20 != 19 {
                continue;
            }
            let bodies: Vec<hecs::Entity> = scene.world.iter().map(|e| e.entity()).collect();
            for &e in &bodies {
                let scan: Vec<(hecs::Entity, hecs::Entity, u32)> = scene
                    .context
                    .contacts()
                    .iter()
                    .filter(|c| c.entity_a == e || c.entity_b == e)
                    .map(|c| (c.entity_a, c.entity_b, c.manifold.count))
                    .collect();
                let lookup: Vec<(hecs::Entity, hecs::Entity, u32)> = scene
                    .context
                    .contacts_of(e)
                    .map(|c| (c.entity_a, c.entity_b, c.manifold.count))
                    .collect();
                assert_eq!(lookup, scan, "body {e:?} at step {step}");
                checked += scan.len();
            }
        }
        assert!(checked > 0, "the scene made no contact to check");
    }
    // A slot reused after a despawn: the stale entity names no contact.
    let mut scene = scenes::box_stack(2, 0.5);
    scene.step(1.0 / 60.0).unwrap();
    let top = *scene.bodies.last().unwrap();
    let before = scene.context.contacts_of(top).count();
    assert!(before > 0);
    scene.world.despawn(top).unwrap();
    let newcomer = scene.world.spawn(());
    assert_eq!(newcomer.id(), top.id(), "hecs reuses the slot");
    // Until the next step the contacts are last step's, naming the old entity.
    assert_eq!(scene.context.contacts_of(top).count(), before);
    assert_eq!(scene.context.contacts_of(newcomer).count(), 0);
}
