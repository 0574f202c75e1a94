//! Shape casts and overlap tests against a world: the cast's first hit agrees with a fine
//! sequence of overlap tests, analytic cases, filters and bad input.

use std::sync::Arc;

use marionette_physics::glam::{Quat, Vec3};
use marionette_physics::query::{QueryFilter, SceneQuery};
use marionette_physics::{Collider, ConvexHull, Pose, RigidBody, Shape, TriMesh, Velocity, scenes};

fn fixed(world: &mut hecs::World, shape: Shape, pose: Pose) -> hecs::Entity {
    world.spawn((
        RigidBody::fixed(),
        pose,
        Velocity::default(),
        Collider::new(shape),
    ))
}

/// A floor plane, a tilted box, a hull, a sphere and a bumpy triangle mesh.
fn obstacle_course() -> hecs::World {
    let mut world = hecs::World::new();
    fixed(&mut world, Shape::plane(Vec3::Y), Pose::IDENTITY);
    fixed(
        &mut world,
        Shape::cuboid(Vec3::new(0.4, 0.3, 0.5)),
        Pose::new(
            Vec3::new(2.0, 0.5, 0.0),
            Quat::from_euler(glam::EulerRot::XYZ, 0.3, 0.5, 0.2),
        ),
    );
    let hull = ConvexHull::from_points(&[
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.6, 0.1, 0.0),
        Vec3::new(0.2, 0.7, 0.1),
        Vec3::new(0.1, 0.2, 0.6),
        Vec3::new(0.5, 0.5, 0.5),
    ])
    .unwrap();
    fixed(
        &mut world,
        Shape::ConvexHull(Arc::new(hull)),
        Pose::new(Vec3::new(-1.5, 0.4, 0.5), Quat::from_rotation_y(0.7)),
    );
    fixed(
        &mut world,
        Shape::sphere(0.35),
        Pose::from_translation(Vec3::new(0.0, 0.8, -2.0)),
    );
    // A 2 x 2 m patch of bumps, 8 x 8 cells.
    let n = 9;
    let mut vertices = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (x, z) = (i as f32 * 0.25 - 1.0, j as f32 * 0.25 - 1.0);
            vertices.push(Vec3::new(
                x,
                0.15 * (3.0 * x).sin() * (2.0 * z).cos() + 0.2,
                z,
            ));
        }
    }
    let mut triangles = Vec::new();
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let a = (j * n + i) as u32;
            triangles.push([a, a + n as u32, a + n as u32 + 1]);
            triangles.push([a, a + n as u32 + 1, a + 1]);
        }
    }
    let mesh = TriMesh::new(vertices, triangles).unwrap();
    fixed(
        &mut world,
        Shape::TriMesh(Arc::new(mesh)),
        Pose::from_translation(Vec3::new(0.0, 0.0, 2.5)),
    );
    world
}

/// The first `t` (0.2 mm apart) at which the swept shape overlaps anything, and what.
fn first_overlap(
    query: &SceneQuery,
    world: &hecs::World,
    shape: &Shape,
    pose: &Pose,
    dir: Vec3,
    max: f32,
) -> Option<(f32, hecs::Entity)> {
    let step = 2e-4;
    let mut hits = Vec::new();
    let mut t = 0.0;
    while t <= max {
        hits.clear();
        let at = Pose::new(pose.position + dir * t, pose.rotation);
        query
            .overlaps(world, shape, &at, &QueryFilter::new(), &mut hits)
            .unwrap();
        if let Some(&e) = hits.first() {
            return Some((t, e));
        }
        t += step;
    }
    None
}

/// A capsule swept at every obstacle from several sides finds the same first hit as 0.2 mm
/// steps of overlap tests, within 1 mm (the cast stops 0.1 mm short, the steps overshoot by
/// less than one step).
#[test]
fn capsule_cast_agrees_with_fine_overlap_tests() {
    let world = obstacle_course();
    let query = SceneQuery::new(&world);
    let capsule = Shape::capsule(0.3, 0.15);
    let tilted = Quat::from_rotation_z(0.6) * Quat::from_rotation_x(0.2);
    let casts = [
        // (start, direction, rotation)
        (Vec3::new(2.0, 2.5, 0.1), Vec3::NEG_Y, Quat::IDENTITY), // onto the box
        (Vec3::new(-0.5, 0.6, 0.1), Vec3::X, tilted),            // sideways into the box
        (Vec3::new(-3.0, 0.7, 0.7), Vec3::new(1.0, -0.1, 0.0), tilted), // into the hull
        (Vec3::new(0.1, 0.9, -4.0), Vec3::Z, Quat::IDENTITY),    // into the sphere
        (Vec3::new(0.3, 2.0, 2.3), Vec3::new(0.2, -1.0, 0.1), tilted), // onto the mesh
        (Vec3::new(-3.0, 2.0, -3.0), Vec3::NEG_Y, Quat::IDENTITY), // onto the floor
    ];
    for (k, (start, dir, rotation)) in casts.into_iter().enumerate() {
        let dir = dir.normalize();
        let pose = Pose::new(start, rotation);
        let hit = query
            .shape_cast(&world, &capsule, &pose, dir, 5.0, &QueryFilter::new())
            .unwrap()
            .unwrap_or_else(|| panic!("cast {k} missed"));
        let (t, entity) = first_overlap(&query, &world, &capsule, &pose, dir, 5.0).unwrap();
        assert_eq!(hit.entity, entity, "cast {k}");
        assert!(
            (hit.toi - t).abs() < 1e-3,
            "cast {k}: toi {} vs overlap at {t}",
            hit.toi
        );
        // The normal faces the capsule: moving against it.
        assert!(hit.normal.dot(dir) < 0.0, "cast {k}: normal {}", hit.normal);
    }
}

#[test]
fn analytic_casts() {
    let mut world = hecs::World::new();
    let floor = fixed(&mut world, Shape::plane(Vec3::Y), Pose::IDENTITY);
    let query = SceneQuery::new(&world);
    let f = QueryFilter::new();
    // A ball of 0.5 m dropped from 2 m touches after 1.5 m.
    let hit = query
        .shape_cast(
            &world,
            &Shape::sphere(0.5),
            &Pose::from_translation(Vec3::new(0.0, 2.0, 0.0)),
            Vec3::NEG_Y,
            10.0,
            &f,
        )
        .unwrap()
        .unwrap();
    assert_eq!(hit.entity, floor);
    assert!((hit.toi - 1.5).abs() < 2e-4, "{}", hit.toi);
    assert!((hit.normal - Vec3::Y).length() < 1e-4);
    assert!((hit.point - Vec3::ZERO).length() < 1e-3, "{}", hit.point);
    // A cube turned 45 degrees about Z lands on an edge: 0.5 sqrt 2 below its centre.
    let cube = Shape::cuboid(Vec3::splat(0.5));
    let pose = Pose::new(
        Vec3::new(0.0, 3.0, 0.0),
        Quat::from_rotation_z(std::f32::consts::FRAC_PI_4),
    );
    let hit = query
        .shape_cast(&world, &cube, &pose, Vec3::NEG_Y, 10.0, &f)
        .unwrap()
        .unwrap();
    assert!(
        (hit.toi - (3.0 - 0.5 * 2f32.sqrt())).abs() < 2e-4,
        "{}",
        hit.toi
    );
    // Out of reach: no hit; already touching: toi 0.
    assert!(
        query
            .shape_cast(&world, &cube, &pose, Vec3::NEG_Y, 2.0, &f)
            .unwrap()
            .is_none()
    );
    let resting = Pose::from_translation(Vec3::new(0.0, 0.4, 0.0));
    assert_eq!(
        query
            .shape_cast(&world, &cube, &resting, Vec3::X, 1.0, &f)
            .unwrap()
            .unwrap()
            .toi,
        0.0
    );
    // Moving away from the floor never hits it.
    assert!(
        query
            .shape_cast(&world, &cube, &pose, Vec3::Y, 10.0, &f)
            .unwrap()
            .is_none()
    );
}

#[test]
fn filters_and_bad_input() {
    let mut world = hecs::World::new();
    let near = fixed(
        &mut world,
        Shape::sphere(0.5),
        Pose::from_translation(Vec3::new(2.0, 0.0, 0.0)),
    );
    let shape = Shape::cuboid(Vec3::splat(0.2));
    let mp = shape.mass_properties_with_mass(1.0).unwrap();
    let far = world.spawn((
        RigidBody::dynamic().with_mass_properties(mp).unwrap(),
        Pose::from_translation(Vec3::new(4.0, 0.0, 0.0)),
        Velocity::default(),
        Collider::new(shape),
    ));
    let query = SceneQuery::new(&world);
    let ball = Shape::sphere(0.1);
    let cast = |f: &QueryFilter| {
        query
            .shape_cast(&world, &ball, &Pose::IDENTITY, Vec3::X, 10.0, f)
            .unwrap()
            .map(|h| h.entity)
    };
    assert_eq!(cast(&QueryFilter::new()), Some(near));
    assert_eq!(cast(&QueryFilter::new().excluding(near)), Some(far));
    assert_eq!(cast(&QueryFilter::new().only_dynamic()), Some(far));
    assert_eq!(cast(&QueryFilter::new().with_groups(1, 0)), None);
    let f = QueryFilter::new();
    // Inputs a query cannot answer are typed errors, not silent misses.
    let refused = |e: marionette_physics::PhysicsError| {
        matches!(e, marionette_physics::PhysicsError::InvalidQuery(_))
    };
    for (dir, max) in [
        (Vec3::ZERO, 1.0),
        (Vec3::NAN, 1.0),
        (Vec3::X, f32::NAN),
        (Vec3::X, -1.0),
    ] {
        let r = query.shape_cast(&world, &ball, &Pose::IDENTITY, dir, max, &f);
        assert!(r.is_err_and(refused), "dir {dir}, max {max}");
    }
    let plane = Shape::plane(Vec3::Y);
    let r = query.shape_cast(&world, &plane, &Pose::IDENTITY, Vec3::X, 1.0, &f);
    assert!(r.is_err_and(refused));
    let mut out = Vec::new();
    let nan_pose = Pose::from_translation(Vec3::NAN);
    assert!(
        query
            .overlaps(&world, &ball, &nan_pose, &f, &mut out)
            .is_err_and(refused)
    );
    assert!(out.is_empty());
    for (origin, dir, max) in [
        (Vec3::NAN, Vec3::X, 1.0),
        (Vec3::ZERO, Vec3::ZERO, 1.0),
        (Vec3::ZERO, Vec3::new(f32::INFINITY, 0.0, 0.0), 1.0),
        (Vec3::ZERO, Vec3::X, -1.0),
        (Vec3::ZERO, Vec3::X, f32::NAN),
    ] {
        let ray = marionette_physics::query::Ray::new(origin, dir);
        assert!(query.ray_cast(&world, &ray, max, &f).is_err_and(refused));
    }
    let bad_box = marionette_physics::Aabb::new(Vec3::ONE, Vec3::ZERO);
    assert!(
        query
            .bodies_in_aabb(&world, &bad_box, &f, &mut out)
            .is_err_and(refused)
    );
    assert!(out.is_empty());
    // Overlaps: both bodies under a long box, sorted by id, filters applied.
    let long = Shape::cuboid(Vec3::new(3.0, 0.3, 0.3));
    let at = Pose::from_translation(Vec3::new(3.0, 0.0, 0.0));
    query.overlaps(&world, &long, &at, &f, &mut out).unwrap();
    assert_eq!(out, [near, far]);
    out.clear();
    query
        .overlaps(
            &world,
            &long,
            &at,
            &QueryFilter::new().only_dynamic(),
            &mut out,
        )
        .unwrap();
    assert_eq!(out, [far]);
    let _ = scenes::spawn_ground;
}
