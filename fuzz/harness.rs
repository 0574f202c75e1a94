//! What each fuzz target does with one input, shared by the targets in `fuzz_targets/` and by
//! the regression test (`tests/fuzz_regressions.rs`, which runs every saved crashing input
//! through the same function in `cargo test`).
//!
//! Each function feeds the input to a public entry point. A typed error is a correct answer;
//! a panic, a hang, or an accepted input that leaves something non-finite downstream is a bug.
//! An accepted model or file is carried on through the rest of the pipeline (build, spawn, a
//! few physics steps), because a loader that accepts what the solver then chokes on has
//! passed the problem on, not solved it.

use std::path::Path;
use std::sync::OnceLock;

use glam::Vec3;
use marionette_controllers::{ControllerRegistry, SceneFile};
use marionette_physics::{Collider, PhysicsContext, Pose, RigidBody, Settings, Shape, Velocity};
use marionette_rig::build::{BuildOptions, build_ragdoll};
use marionette_rig::gltf_loader::{GltfOptions, load_gltf_slice};
use marionette_rig::humanoid::humanoid_model_path;
use marionette_rig::limits::{LimitsFile, PropertiesFile};
use marionette_rig::names::{NameMap, canonical_names};
use marionette_rig::obj_loader::{ObjOptions, load_obj_skinned_from_memory};
use marionette_rig::ragdoll::spawn_ragdoll;
use marionette_rig::{RagdollSettings, SkinnedModel};

/// Frames of physics an accepted ragdoll is stepped for.
const STEPS: usize = 3;

/// The shipped humanoid's model, loaded once.
fn humanoid() -> &'static SkinnedModel {
    static MODEL: OnceLock<SkinnedModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        marionette_rig::gltf_loader::load_gltf(&humanoid_model_path(), &GltfOptions::default())
            .expect("the shipped humanoid loads")
    })
}

/// The shipped humanoid's ragdoll before any limits file, built once.
fn humanoid_settings() -> &'static RagdollSettings {
    static SETTINGS: OnceLock<RagdollSettings> = OnceLock::new();
    SETTINGS.get_or_init(|| {
        build_ragdoll(humanoid(), &BuildOptions::default()).expect("the shipped humanoid builds")
    })
}

fn check_model(model: &SkinnedModel) {
    for bone in &model.skeleton.bones {
        assert!(
            bone.bind_transform.is_finite() && bone.rest_local.is_finite(),
            "accepted model has a non-finite bone transform ({})",
            bone.name
        );
    }
    assert!(
        model.mesh.positions.iter().all(|p| p.is_finite()),
        "accepted model has a non-finite vertex"
    );
    let n = model.mesh.positions.len() as u32;
    assert!(
        model.mesh.triangles.iter().flatten().all(|&i| i < n),
        "accepted model has a triangle index out of range"
    );
    let bones = model.skeleton.bones.len() as u32;
    for list in &model.mesh.influences {
        for &(bone, weight) in list {
            assert!(weight.is_finite(), "accepted model has a non-finite weight");
            assert!(
                weight == 0.0 || bone < bones,
                "accepted model has an influence on bone {bone} of {bones}"
            );
        }
    }
}

/// Spawns accepted ragdoll settings above a floor and steps them: every step must succeed.
fn simulate(settings: &RagdollSettings) {
    for part in &settings.parts {
        assert!(
            part.mass.is_finite() && part.mass > 0.0,
            "accepted part {} has mass {}",
            part.name,
            part.mass
        );
    }
    let mut world = hecs::World::new();
    let mut context = PhysicsContext::new(Settings::default());
    world.spawn((
        RigidBody::fixed(),
        Pose::default(),
        Velocity::default(),
        Collider::new(Shape::plane(Vec3::Y)),
    ));
    let placement = Pose::from_translation(Vec3::new(0.0, 0.05, 0.0));
    if let Err(e) = spawn_ragdoll(&mut world, &mut context, settings, &placement) {
        // Refusing at spawn is allowed, but only with a typed error.
        let _ = e.to_string();
        return;
    }
    for i in 0..STEPS {
        if let Err(e) = context.step(&mut world, 1.0 / 60.0) {
            panic!("step {i} of an accepted ragdoll failed: {e}");
        }
    }
}

/// A `.gltf` or `.glb` file: load, build the ragdoll, spawn and step it.
pub fn gltf(data: &[u8]) {
    let Ok(model) = load_gltf_slice(data, "fuzz.glb", &GltfOptions::default()) else {
        return;
    };
    check_model(&model);
    let Ok(settings) = build_ragdoll(&model, &BuildOptions::default()) else {
        return;
    };
    simulate(&settings);
}

/// An OBJ mesh and a skeleton text file, separated by the first NUL byte of the input.
pub fn obj(data: &[u8]) {
    let split = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let (obj, rest) = data.split_at(split);
    let skeleton = String::from_utf8_lossy(rest.get(1..).unwrap_or_default());
    let options = ObjOptions {
        group: None,
        scale: 1.0,
    };
    let Ok(model) = load_obj_skinned_from_memory(obj, &skeleton, "fuzz.obj", &options) else {
        return;
    };
    check_model(&model);
    let Ok(settings) = build_ragdoll(&model, &BuildOptions::default()) else {
        return;
    };
    simulate(&settings);
}

/// A limits file, applied to the shipped humanoid's ragdoll.
pub fn limits(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = LimitsFile::from_toml_str(text, "fuzz.limits.toml") else {
        return;
    };
    let mut settings = humanoid_settings().clone();
    if file.apply(&mut settings).is_err() {
        return;
    }
    // What was accepted must write and read back to the same limits.
    let again = LimitsFile::from_toml_str(&file.to_toml_string(), "again.toml")
        .expect("a limits file we wrote reads back");
    for name in file.names() {
        assert_eq!(
            file.get(name),
            again.get(name),
            "limits of {name} changed on a round trip"
        );
    }
    simulate(&settings);
}

/// A properties file, applied to the build of the shipped humanoid.
pub fn properties(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = PropertiesFile::from_toml_str(text, "fuzz.properties.toml") else {
        return;
    };
    let mut options = BuildOptions::default();
    file.apply_to(&mut options);
    let Ok(settings) = build_ragdoll(humanoid(), &options) else {
        return;
    };
    simulate(&settings);
}

/// A bone-name map file, applied to the shipped humanoid's skeleton.
pub fn names(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(map) = NameMap::from_toml_str(text, "fuzz.names.toml") else {
        return;
    };
    let names = canonical_names(&humanoid().skeleton, Some(&map));
    assert_eq!(names.len(), humanoid().skeleton.bones.len());
}

/// A scene file: parse, build the simulation (models load from disk: the shipped humanoid or
/// whatever path the scene names), run a few frames.
pub fn scene(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    // Relative paths in the scene resolve against the shipped scenes' folder.
    let base = humanoid_model_path()
        .parent()
        .map(|assets| assets.join("scenes").join("fuzz.toml"))
        .unwrap_or_else(|| Path::new("fuzz.toml").to_path_buf());
    let Ok(scene) = SceneFile::from_toml_str(text, &base) else {
        return;
    };
    let Ok(mut sim) = scene.build(&ControllerRegistry::with_builtins()) else {
        return;
    };
    for i in 0..STEPS {
        if let Err(e) = sim.step() {
            panic!("frame {i} of an accepted scene failed: {e}");
        }
    }
}
