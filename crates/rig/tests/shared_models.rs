//! Every reference model under `MARIONETTE_SHARED_MODELS` rigs up and settles as a ragdoll.
//!
//! The models are external (for tests only, never copied into the repository). When the
//! variable is unset the tests return early; when it is set, a missing file fails the test.

use std::path::PathBuf;

use marionette_physics::glam::Vec3;
use marionette_physics::glam::{Mat4, Quat};
use marionette_physics::{PhysicsContext, Pose, Settings, Velocity, scenes};
use marionette_rig::animation::{joint_angles, joints_of, limits_from_animation, pose_at};
use marionette_rig::build::{BuildOptions, MassRatioOptions, build_ragdoll};
use marionette_rig::gltf_loader::{GltfOptions, load_gltf};
use marionette_rig::ragdoll::spawn_ragdoll;
use marionette_rig::{AngleRange, RagdollSettings, SkinnedModel};

fn shared(rel: &str) -> Option<PathBuf> {
    let root = std::env::var_os("MARIONETTE_SHARED_MODELS")?;
    let path = PathBuf::from(root).join(rel);
    assert!(
        path.exists(),
        "MARIONETTE_SHARED_MODELS is set but {} is missing",
        path.display()
    );
    Some(path)
}

/// Drops the ragdoll from 0.5 m above the floor (its lowest point) and steps 5 s: every body
/// ends slower than 0.1 m/s and none has moved farther than toppling allows. A body at
/// height y that falls and topples about the model's feet travels at most the chord
/// `sqrt(2) (y + 0.5 m)`; a 0.3 m allowance covers the slide and roll after landing. So the
/// bound is `sqrt(2) (height + 0.5) + 0.3` m, the model's height measured from its hulls.
fn settles(settings: &RagdollSettings, name: &str) {
    let (mut low, mut high) = (f32::INFINITY, f32::NEG_INFINITY);
    for p in &settings.parts {
        if let marionette_rig::PartShape::Hull { points } = &p.shape {
            let frame = p.body_frame.to_pose();
            for &q in points {
                let y = frame.transform_point(q).y;
                low = low.min(y);
                high = high.max(y);
            }
        }
    }
    let height = high - low;
    settles_within(settings, name, 2f32.sqrt() * (height + 0.5) + 0.3);
}

/// [`settles`] with another bound on how far a body may move (m).
fn settles_within(settings: &RagdollSettings, name: &str, max_move: f32) {
    let mut world = hecs::World::new();
    scenes::spawn_ground(&mut world);
    let mut ctx = PhysicsContext::new(Settings::default());
    // The lowest point of any collision shape, so the drop is 0.5 m from the model's feet.
    let lowest = settings
        .parts
        .iter()
        .flat_map(|p| {
            let frame = p.body_frame.to_pose();
            let points: Vec<Vec3> = match &p.shape {
                marionette_rig::PartShape::Hull { points } => {
                    points.iter().map(|&q| frame.transform_point(q)).collect()
                }
                marionette_rig::PartShape::Capsule { center, .. } => {
                    vec![frame.transform_point(*center)]
                }
            };
            points
        })
        .map(|q| q.y)
        .fold(f32::INFINITY, f32::min);
    let placement = Pose::from_translation(Vec3::new(0.0, 0.5 - lowest, 0.0));
    let ragdoll = spawn_ragdoll(&mut world, &mut ctx, settings, &placement).unwrap();
    let start: Vec<Vec3> = ragdoll
        .bodies
        .iter()
        .map(|&e| world.get::<&Pose>(e).unwrap().position)
        .collect();
    for _ in 0..300 {
        ctx.step(&mut world, 1.0 / 60.0).unwrap();
    }
    for (i, &e) in ragdoll.bodies.iter().enumerate() {
        let v = world.get::<&Velocity>(e).unwrap();
        let p = world.get::<&Pose>(e).unwrap().position;
        assert!(p.is_finite(), "{name}: body {i} is not finite");
        assert!(
            v.linear.length() < 0.1,
            "{name}: body {} still moves at {} m/s",
            settings.parts[i].name,
            v.linear.length()
        );
        assert!(
            (p - start[i]).length() < max_move,
            "{name}: body {} moved {} m",
            settings.parts[i].name,
            (p - start[i]).length()
        );
    }
}

fn rotation(m: &Mat4) -> Quat {
    m.to_scale_rotation_translation().1.normalize()
}

/// Rigs the model, derives its joint limits from its first clip (10 degree margin), checks
/// that every pose of the clip lies within them, and applies them.
fn rig(path: PathBuf, options: &GltfOptions) -> (SkinnedModel, RagdollSettings) {
    let model = load_gltf(&path, options).unwrap_or_else(|e| panic!("{e}"));
    // Arbitrary models have parts of a gram next to parts of a kilogram (the Fox's leg
    // bones): the explicit conditioning step is what such models need.
    let options = BuildOptions {
        mass_ratio: Some(MassRatioOptions::default()),
        ..BuildOptions::default()
    };
    let mut settings = build_ragdoll(&model, &options).unwrap_or_else(|e| panic!("{e}"));
    let joints = joints_of(&settings);
    let limits =
        limits_from_animation(&model, 0, &joints, 10.0, 120).unwrap_or_else(|e| panic!("{e}"));
    let bind: Vec<Quat> = model
        .skeleton
        .bones
        .iter()
        .map(|b| rotation(&b.bind_transform))
        .collect();
    let duration = model.animations[0].duration;
    for k in 0..=60 {
        let pose = pose_at(&model, 0, duration * k as f32 / 60.0);
        for j in &joints {
            let frame_a =
                rotation(&pose[j.parent_bone]) * bind[j.parent_bone].conjugate() * j.frame_in_model;
            let frame_b =
                rotation(&pose[j.child_bone]) * bind[j.child_bone].conjugate() * j.frame_in_model;
            let angles = joint_angles(frame_a.conjugate() * frame_b);
            let l = limits.get(&j.name).expect("every joint has limits");
            for (axis, (value, range)) in [
                (angles.x, l.twist),
                (angles.y, l.swing_y),
                (angles.z, l.swing_z),
            ]
            .into_iter()
            .enumerate()
            {
                if let AngleRange::Limited { min, max } = range {
                    assert!(
                        value >= min - 1e-3 && value <= max + 1e-3,
                        "{}: joint {} axis {axis} at {value} rad outside [{min}, {max}]",
                        model.source,
                        j.name
                    );
                }
            }
        }
    }
    limits
        .apply(&mut settings)
        .unwrap_or_else(|e| panic!("{e}"));
    (model, settings)
}

#[test]
fn cesium_man_rigs_and_settles() {
    let Some(path) = shared("CesiumMan/CesiumMan.glb") else {
        return;
    };
    let (_, s) = rig(path, &GltfOptions::default());
    assert!(s.parts.len() >= 15, "{} parts", s.parts.len());
    settles(&s, "CesiumMan");
}

#[test]
fn rigged_figure_rigs_and_settles() {
    let Some(path) = shared("RiggedFigure/RiggedFigure.glb") else {
        return;
    };
    let (_, s) = rig(path, &GltfOptions::default());
    settles(&s, "RiggedFigure");
}

#[test]
fn rigged_simple_rigs_and_settles() {
    let Some(path) = shared("RiggedSimple/RiggedSimple.glb") else {
        return;
    };
    // A bending cylinder 9.15 units long in arbitrary units: scaled to 1 m, like the Fox.
    let options = GltfOptions {
        target_height: Some(1.0),
        ..GltfOptions::default()
    };
    let (_, s) = rig(path, &options);
    settles(&s, "RiggedSimple");
}

#[test]
fn simple_skin_rigs_and_settles() {
    let Some(path) = shared("SimpleSkin/SimpleSkin.gltf") else {
        return;
    };
    let (_, s) = rig(path, &GltfOptions::default());
    settles(&s, "SimpleSkin");
}

#[test]
fn fox_rigs_and_settles() {
    let Some(path) = shared("Fox/Fox.glb") else {
        return;
    };
    let options = GltfOptions {
        target_height: Some(0.8),
        ..GltfOptions::default()
    };
    let (_, s) = rig(path, &options);
    settles(&s, "Fox");
}

/// Writes our 19-bone skeleton file for MakeHuman's base mesh: each joint is the mean of the
/// vertices `default.mhskel` lists for it (decimetres), each of our bones spanning a chain of
/// MakeHuman's bones (head of the first, tail of the last).
fn makehuman_skeleton(obj: &std::path::Path, mhskel: &std::path::Path, out: &std::path::Path) {
    let text = std::fs::read_to_string(obj).unwrap();
    let vertices: Vec<Vec3> = text
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let c: Vec<f32> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            Vec3::new(c[0], c[1], c[2])
        })
        .collect();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(mhskel).unwrap()).unwrap();
    let joint = |name: &str| -> Vec3 {
        let ids = json["joints"][name].as_array().unwrap();
        ids.iter()
            .map(|i| vertices[i.as_u64().unwrap() as usize])
            .sum::<Vec3>()
            / ids.len() as f32
    };
    let end = |bone: &str, which: &str| joint(json["bones"][bone][which].as_str().unwrap());
    let chains: [(&str, &str, &str, &str); 19] = [
        ("pelvis", "-", "root", "root"),
        ("spine", "pelvis", "spine05", "spine03"),
        ("chest", "spine", "spine02", "spine01"),
        ("neck", "chest", "neck01", "neck03"),
        ("head", "neck", "head", "head"),
        ("clavicle_l", "chest", "clavicle.L", "shoulder01.L"),
        ("upper_arm_l", "clavicle_l", "upperarm01.L", "upperarm02.L"),
        ("forearm_l", "upper_arm_l", "lowerarm01.L", "lowerarm02.L"),
        ("hand_l", "forearm_l", "wrist.L", "wrist.L"),
        ("clavicle_r", "chest", "clavicle.R", "shoulder01.R"),
        ("upper_arm_r", "clavicle_r", "upperarm01.R", "upperarm02.R"),
        ("forearm_r", "upper_arm_r", "lowerarm01.R", "lowerarm02.R"),
        ("hand_r", "forearm_r", "wrist.R", "wrist.R"),
        ("thigh_l", "pelvis", "upperleg01.L", "upperleg02.L"),
        ("shin_l", "thigh_l", "lowerleg01.L", "lowerleg02.L"),
        ("foot_l", "shin_l", "foot.L", "foot.L"),
        ("thigh_r", "pelvis", "upperleg01.R", "upperleg02.R"),
        ("shin_r", "thigh_r", "lowerleg01.R", "lowerleg02.R"),
        ("foot_r", "shin_r", "foot.R", "foot.R"),
    ];
    let mut skel =
        String::from("# Our 19 bones for MakeHuman's base mesh, read off default.mhskel (dm)\n");
    for (name, parent, first, last) in chains {
        let (h, t) = (end(first, "head"), end(last, "tail"));
        skel += &format!(
            "{name} {parent} {} {} {} {} {} {}\n",
            h.x, h.y, h.z, t.x, t.y, t.z
        );
    }
    std::fs::write(out, skel).unwrap();
}

/// MakeHuman's `body` group with our skeleton file rigs up and settles (no animation in the
/// model: the shipped humanoid's clinical limits by canonical name, their widest range per axis
/// made symmetric, since MakeHuman's A-pose frames differ from the humanoid's T-pose).
#[test]
fn makehuman_obj_rigs_and_settles() {
    let Some(obj) = shared("MakeHuman-base/base.obj") else {
        return;
    };
    let mhskel = shared("MakeHuman-base/default.mhskel").unwrap();
    let dir = std::env::temp_dir().join(format!("marionette-makehuman-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let skel = dir.join("makehuman.skel");
    makehuman_skeleton(&obj, &mhskel, &skel);
    let options = marionette_rig::obj_loader::ObjOptions {
        group: Some("body".into()),
        scale: 0.1,
    };
    let model = marionette_rig::obj_loader::load_obj_skinned(&obj, &skel, &options)
        .unwrap_or_else(|e| panic!("{e}"));
    let _ = std::fs::remove_dir_all(&dir);
    // The loader: the `body` group alone, 1.67 m in metres, every bone moving vertices, the
    // feet lowest and the head highest, left on +X.
    assert_eq!(model.skeleton.bones.len(), 19);
    assert_eq!(model.mesh.positions.len(), 13380);
    let (lo, hi) = model
        .mesh
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    assert!((hi.y - lo.y - 1.67).abs() < 0.03, "height {}", hi.y - lo.y);
    let sk = &model.skeleton;
    let head = |n: &str| sk.bones[sk.find(n).unwrap()].head();
    assert!(head("head").y - head("pelvis").y > 0.5);
    assert!(head("foot_l").y - lo.y < 0.15 && head("foot_r").y - lo.y < 0.15);
    assert!(head("upper_arm_l").x > 0.1 && head("upper_arm_r").x < -0.1);
    let bone_of = |v: usize| model.mesh.influences[v][0].0 as usize;
    for b in 0..19 {
        assert!(
            (0..model.mesh.positions.len()).any(|v| bone_of(v) == b),
            "bone {} moves nothing",
            sk.bones[b].name
        );
    }
    let by_height = |a: &usize, b: &usize| {
        model.mesh.positions[*a]
            .y
            .total_cmp(&model.mesh.positions[*b].y)
    };
    let lowest = (0..model.mesh.positions.len()).min_by(by_height).unwrap();
    let highest = (0..model.mesh.positions.len()).max_by(by_height).unwrap();
    assert!(sk.bones[bone_of(lowest)].name.starts_with("foot_"));
    assert_eq!(sk.bones[bone_of(highest)].name, "head");
    let build = BuildOptions {
        mass_ratio: Some(MassRatioOptions::default()),
        target_mass: Some(70.0),
        ..BuildOptions::default()
    };
    let mut s = build_ragdoll(&model, &build).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.parts.len(), 19);
    let symmetric = |r: AngleRange| match r {
        AngleRange::Limited { min, max } => {
            let m = min.abs().max(max.abs());
            AngleRange::Limited { min: -m, max: m }
        }
        other => other,
    };
    let clinical = marionette_rig::limits::humanoid_limits();
    for j in &mut s.joints {
        if let Some(l) = clinical.get(&s.parts[j.child].name) {
            j.limits.twist = symmetric(l.twist);
            j.limits.swing_y = symmetric(l.swing_y);
            j.limits.swing_z = symmetric(l.swing_z);
        }
    }
    // The head of this 1.67 m figure starts 2.2 m above the floor; toppling flat, which a
    // ragdoll dropped on its feet does, moves it about 2.1 m: the 2 m bound of the others
    // cannot hold for it, so it gets 2.5 m (still far below any body escaping).
    settles_within(&s, "MakeHuman", 2.5);
}
