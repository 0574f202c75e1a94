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

use glam::{Quat, Vec3};
use marionette_controllers::{ControllerRegistry, SceneFile};
use marionette_physics::{
    AxisMotion, Collider, ConvexHull, Drive, ExternalForce, Joint, JointAxis, OrientationDrive,
    PhysicsContext, PhysicsError, Pose, RigidBody, Settings, Shape, Spring, SwingLimit, Velocity,
};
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

/// The input read as a stream of choices: bytes, and numbers either in a range or raw f32
/// bits (NaN, infinities, denormals and all), so both sane and insane worlds get built.
struct Choices<'a>(&'a [u8]);

impl Choices<'_> {
    fn byte(&mut self) -> u8 {
        let (&b, rest) = self.0.split_first().unwrap_or((&0, &[]));
        self.0 = rest;
        b
    }

    /// A number in `lo..=hi`, or (one time in 16) any f32 at all.
    fn num(&mut self, lo: f32, hi: f32) -> f32 {
        let tag = self.byte();
        if tag & 15 == 15 {
            f32::from_le_bytes([self.byte(), self.byte(), self.byte(), self.byte()])
        } else {
            let t = u16::from_le_bytes([self.byte(), self.byte()]) as f32 / u16::MAX as f32;
            lo + t * (hi - lo)
        }
    }

    fn vec(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.num(lo, hi), self.num(lo, hi), self.num(lo, hi))
    }

    fn rotation(&mut self) -> Quat {
        let q = Quat::from_xyzw(
            self.num(-1.0, 1.0),
            self.num(-1.0, 1.0),
            self.num(-1.0, 1.0),
            self.num(-1.0, 1.0),
        );
        // Mostly unit, sometimes whatever came out (the step must refuse that).
        if self.byte() & 7 == 0 {
            q
        } else {
            q.normalize()
        }
    }

    fn axis(&mut self) -> JointAxis {
        let motion = match self.byte() % 3 {
            0 => AxisMotion::Free,
            1 => AxisMotion::Locked,
            _ => AxisMotion::Limited {
                min: self.num(-4.0, 1.0),
                max: self.num(-1.0, 4.0),
            },
        };
        let drive = (self.byte() & 3 == 0).then(|| Drive {
            target_position: self.num(-3.0, 3.0),
            target_velocity: self.num(-10.0, 10.0),
            spring: self.spring(),
            max_force: self.num(0.0, 1.0e4),
        });
        JointAxis { motion, drive }
    }

    fn spring(&mut self) -> Spring {
        if self.byte() & 1 == 0 {
            Spring::Frequency {
                hertz: self.num(0.0, 50.0),
                damping_ratio: self.num(0.0, 3.0),
            }
        } else {
            Spring::Stiffness {
                stiffness: self.num(0.0, 1.0e5),
                damping: self.num(0.0, 1.0e3),
            }
        }
    }
}

/// A world built from the input — up to 12 bodies (spheres, capsules, boxes, hulls) over a
/// floor, with up to 8 joints of any axis motions, limits and drives, forces, and settings —
/// stepped 8 times. Refusals (before a step: a typed error, nothing changed) and tripped step
/// checks at the speed bounds are fair answers to an insane world; a panic, or a non-finite
/// pose or velocity reaching the world after the step accepted its inputs, is a bug.
pub fn world(data: &[u8]) {
    let mut c = Choices(data);
    let mut settings = Settings {
        substeps: 1 + (c.byte() % 8) as u32,
        parallel: c.byte() & 1 == 0,
        sleeping: c.byte() & 1 == 0,
        ..Settings::default()
    };
    settings.checks.enabled = true;
    if c.byte() & 7 == 0 {
        settings.contact_hertz = c.num(1.0, 120.0);
        settings.joint_hertz = c.num(1.0, 240.0);
        settings.gravity = c.vec(-20.0, 20.0);
    }
    let mut world = hecs::World::new();
    let mut context = PhysicsContext::new(settings);
    world.spawn((
        RigidBody::fixed(),
        Pose::default(),
        Velocity::default(),
        Collider::new(Shape::plane(Vec3::Y)),
    ));
    let mut bodies = Vec::new();
    for _ in 0..c.byte() % 13 {
        let shape = match c.byte() % 4 {
            0 => Shape::sphere(c.num(0.01, 1.0)),
            1 => Shape::capsule(c.num(0.01, 1.0), c.num(0.01, 0.5)),
            2 => Shape::cuboid(c.vec(0.01, 1.0)),
            _ => {
                let points: Vec<Vec3> = (0..4 + c.byte() % 8).map(|_| c.vec(-0.5, 0.5)).collect();
                match ConvexHull::from_points(&points) {
                    Ok(h) => Shape::ConvexHull(std::sync::Arc::new(h)),
                    Err(_) => Shape::sphere(0.1),
                }
            }
        };
        let Some(mp) = shape.mass_properties_with_mass(c.num(0.01, 100.0)) else {
            continue;
        };
        let Ok(body) = RigidBody::dynamic().with_mass_properties(mp) else {
            continue;
        };
        let pose = Pose::new(c.vec(-2.0, 2.0) + Vec3::Y * 2.0, c.rotation());
        let velocity = Velocity {
            linear: c.vec(-20.0, 20.0),
            angular: c.vec(-20.0, 20.0),
        };
        let e = world.spawn((body, pose, velocity, Collider::new(shape)));
        if c.byte() & 3 == 0 {
            let force = ExternalForce {
                force: c.vec(-1.0e4, 1.0e4),
                torque: c.vec(-1.0e3, 1.0e3),
            };
            world.insert_one(e, force).expect("the body exists");
        }
        bodies.push(e);
    }
    if bodies.len() >= 2 {
        for _ in 0..c.byte() % 9 {
            let a = bodies[c.byte() as usize % bodies.len()];
            let b = bodies[c.byte() as usize % bodies.len()];
            let frame_a = Pose::new(c.vec(-0.5, 0.5), c.rotation());
            let frame_b = Pose::new(c.vec(-0.5, 0.5), c.rotation());
            let mut joint = Joint::spherical(a, b, frame_a, frame_b)
                .with_linear([c.axis(), c.axis(), c.axis()])
                .with_angular([c.axis(), c.axis(), c.axis()]);
            if c.byte() & 1 == 0 {
                joint = joint.with_swing_limit(SwingLimit::Cone);
            }
            if c.byte() & 3 == 0 {
                joint = joint.with_orientation_drive(OrientationDrive {
                    target: c.rotation(),
                    target_angular_velocity: c.vec(-5.0, 5.0),
                    spring: c.spring(),
                    max_torque: c.num(0.0, 1.0e3),
                });
            }
            world.spawn((joint,));
        }
    }
    // FUZZ_DUMP=1 prints the world before it is stepped (to see what a crashing input built).
    if std::env::var("FUZZ_DUMP").is_ok() {
        for (e, rb, pose, vel, col) in world
            .query::<(hecs::Entity, &RigidBody, &Pose, &Velocity, &Collider)>()
            .iter()
        {
            eprintln!(
                "{e:?} m {} I {:?} {:?} {:?} {:?}",
                rb.mass(),
                rb.principal_inertia(),
                pose,
                vel,
                col.shape
            );
        }
        for (e, j) in world.query::<(hecs::Entity, &Joint)>().iter() {
            eprintln!("{e:?} {j:?}");
        }
        eprintln!("{:?}", context.settings);
    }
    for i in 0..8 {
        match context.step(&mut world, 1.0 / 60.0) {
            Ok(_) => {}
            Err(PhysicsError::StepCheck { reason, .. }) if reason.contains("not finite") => {
                panic!("step {i}: a non-finite state reached the world: {reason}")
            }
            // The speed bounds, or a velocity the solver zeroed: an insane world, reported.
            Err(PhysicsError::StepCheck { .. }) => return,
            // Refused before the step: nothing changed, and the next step would refuse too.
            Err(_) => return,
        }
    }
}
