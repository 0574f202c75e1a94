//! The shipped humanoid: 19 bodies, 18 joints, 70 kg, hulls that hold their bones' vertices,
//! and a ragdoll that settles on the floor.

use marionette_physics::glam::Vec3;
use marionette_physics::{PhysicsContext, Pose, Settings, Velocity, scenes};
use marionette_rig::gltf_loader::{GltfOptions, load_gltf};
use marionette_rig::humanoid::{HUMANOID_MASS_KG, humanoid_model_path, load_humanoid};
use marionette_rig::limits::{LimitsFile, humanoid_limits};
use marionette_rig::ragdoll::spawn_ragdoll;
use marionette_rig::{PartShape, humanoid};

#[test]
fn shipped_humanoid_rigs_as_specified() {
    let s = load_humanoid().unwrap();
    assert_eq!(s.parts.len(), 19);
    assert_eq!(s.joints.len(), 18);
    for p in &s.parts {
        assert!(
            p.mass.is_finite() && p.mass > 0.0,
            "{}: mass {}",
            p.name,
            p.mass
        );
        assert!(p.inertia.is_finite(), "{}", p.name);
    }
    let total = s.total_mass();
    assert!(
        (total - HUMANOID_MASS_KG).abs() <= 0.01 * HUMANOID_MASS_KG,
        "total mass {total} kg"
    );
    for name in marionette_rig::names::CANONICAL_BONES {
        assert!(s.part(name).is_some(), "no part named {name}");
    }
}

/// Each hull holds at least 95 % of the vertices its bone moves, to within the 1 cm that the
/// reduction to 32 hull vertices may shave off a rounded surface.
#[test]
fn hulls_hold_their_bones_vertices() {
    let model = load_gltf(&humanoid_model_path(), &GltfOptions::default()).unwrap();
    let s = load_humanoid().unwrap();
    for part in &s.parts {
        let PartShape::Hull { points } = &part.shape else {
            panic!("{}: not a hull", part.name)
        };
        let hull = marionette_physics::ConvexHull::from_points(points).unwrap();
        let to_body = part.body_frame.to_pose().inverse();
        let (mut inside, mut total) = (0usize, 0usize);
        for (v, inf) in model.mesh.positions.iter().zip(&model.mesh.influences) {
            // The bone that influences the vertex most (ties: the lower index), as the rig does.
            let best = inf.iter().fold((u32::MAX, 0.0f32), |b, &(bone, w)| {
                if w > b.1 || (w == b.1 && bone < b.0) {
                    (bone, w)
                } else {
                    b
                }
            });
            if best.0 as usize != part.bone {
                continue;
            }
            total += 1;
            let p = to_body.transform_point(*v);
            if hull
                .faces()
                .iter()
                .all(|f| f.normal.dot(p) - f.distance <= 0.01)
            {
                inside += 1;
            }
        }
        assert!(total > 0, "{} moves no vertex", part.name);
        assert!(
            inside as f32 >= 0.95 * total as f32,
            "{}: {inside} of {total} vertices inside",
            part.name
        );
    }
}

/// Dropped onto the ground box from seven heights (0.4 to 0.8 m, so the test does not hang on
/// one landing) it comes to rest: from some time within 5 s on, through 6 s, every body is
/// slower than 0.1 m/s, and its joints hold (gap under 5 mm). Before the narrowphase kept the
/// deepest vertex of a hull's manifold, the drop from 0.5 m left a hand 11 mm in the ground,
/// bouncing at 0.1 m/s for good.
#[test]
fn shipped_humanoid_ragdoll_settles() {
    let s = load_humanoid().unwrap();
    for height in [0.4f32, 0.45, 0.5, 0.55, 0.6, 0.7, 0.8] {
        let mut world = hecs::World::new();
        scenes::spawn_ground(&mut world);
        let mut ctx = PhysicsContext::new(Settings::default());
        let r = spawn_ragdoll(
            &mut world,
            &mut ctx,
            &s,
            &Pose::from_translation(Vec3::new(0.0, height, 0.0)),
        )
        .unwrap();
        // The last frame at which some body moved at 0.1 m/s or more.
        let mut last_moving = None;
        let mut fastest = (0.0f32, 0usize);
        for frame in 0..360 {
            ctx.step(&mut world, 1.0 / 60.0).unwrap();
            for (i, &e) in r.bodies.iter().enumerate() {
                let v = world.get::<&Velocity>(e).unwrap().linear.length();
                if v >= 0.1 {
                    last_moving = Some(frame);
                    if frame >= 300 && v > fastest.0 {
                        fastest = (v, i);
                    }
                }
            }
        }
        assert!(
            last_moving.is_none_or(|f| f < 300),
            "from {height} m: still moving after 5 s ({} at {} m/s, last at frame {last_moving:?})",
            s.parts[fastest.1].name,
            fastest.0
        );
        for &j in &r.joints {
            let gap = scenes::joint_gap(&world, j).unwrap();
            assert!(gap < 0.005, "from {height} m: joint gap {gap} m");
        }
    }
}

/// The committed limits and properties files are what the generator writes.
#[test]
fn committed_limits_and_properties_are_current() {
    let limits = LimitsFile::load(humanoid::humanoid_limits_path()).unwrap();
    assert_eq!(
        limits,
        humanoid_limits(),
        "assets/humanoid.limits.toml is stale: rerun `cargo run -p marionette-rig --example make_humanoid`"
    );
    let text = std::fs::read_to_string(humanoid::humanoid_properties_path()).unwrap();
    assert_eq!(
        text,
        humanoid::humanoid_properties().to_toml_string(),
        "assets/humanoid.properties.toml is stale: rerun make_humanoid"
    );
}
