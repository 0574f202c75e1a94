//! Baking: the shipped humanoid thrown tumbling onto the ground as a ragdoll, recorded every
//! frame, written as GLB and read back with our own loader and with the `gltf` crate. The
//! animation must give back the recorded bone-to-world transforms (0.1 mm, 0.1 mrad), the
//! mesh and skin must survive, rotation keys must stay on one hemisphere, the same run must
//! give the same bytes, and bad clips must be refused with typed errors.

use std::sync::OnceLock;

use glam::{EulerRot, Mat4, Quat, Vec3};
use gltf::animation::util::ReadOutputs;
use marionette_physics::{PhysicsContext, Pose, Settings, Velocity, scenes};
use marionette_rig::animation::{pose_at, sample_local};
use marionette_rig::export::largest_influences;
use marionette_rig::gltf_loader::{GltfOptions, load_gltf, load_gltf_slice};
use marionette_rig::humanoid::{humanoid_model_path, load_humanoid};
use marionette_rig::ragdoll::spawn_ragdoll;
use marionette_rig::{
    BakedClip, ExportProblem, RagdollSettings, RigError, SkinnedModel, write_glb, write_glb_file,
};

/// Frames after the first: 40 steps of 1/60 s, the thrown body lands in them.
const STEPS: usize = 40;
const DT: f32 = 1.0 / 60.0;
/// What the round trip must reproduce: 0.1 mm and 0.1 mrad, far below what the solver's joint
/// gaps (millimetres) would show, far above f32 rounding at a few metres (~1e-7 m).
const TRANSLATION_TOLERANCE_M: f32 = 1e-4;
const ROTATION_TOLERANCE_RAD: f32 = 1e-4;

struct Baked {
    model: SkinnedModel,
    clip: BakedClip,
    bytes: Vec<u8>,
}

fn humanoid() -> &'static (SkinnedModel, RagdollSettings) {
    static HUMANOID: OnceLock<(SkinnedModel, RagdollSettings)> = OnceLock::new();
    HUMANOID.get_or_init(|| {
        let model = load_gltf(&humanoid_model_path(), &GltfOptions::default()).unwrap();
        let settings = load_humanoid().unwrap();
        assert_eq!(settings.skeleton, model.skeleton);
        (model, settings)
    })
}

/// The humanoid 1.2 m up, tilted and turned, spinning at 6 rad/s (mostly about Y) and
/// drifting, dropped onto the ground: the root turns past half a turn, where quaternions
/// read off matrices change hemisphere, and the limbs flail when it lands.
fn simulate() -> BakedClip {
    let (_, settings) = humanoid();
    let mut world = hecs::World::new();
    scenes::spawn_ground(&mut world);
    let mut context = PhysicsContext::new(Settings::default());
    let rotation = Quat::from_euler(EulerRot::YXZ, 2.0, 0.4, -0.3);
    let placement = Pose::new(Vec3::new(0.3, 1.2, -0.2), rotation);
    let ragdoll = spawn_ragdoll(&mut world, &mut context, settings, &placement).unwrap();
    let spin = Vec3::new(1.5, 6.0, -2.0);
    let drift = Vec3::new(0.5, 1.0, 0.0);
    let centre = placement.position;
    for (i, &body) in ragdoll.bodies.iter().enumerate() {
        let pose = *world.get::<&Pose>(body).unwrap();
        let com = pose.transform_point(settings.parts[i].local_com);
        *world.get::<&mut Velocity>(body).unwrap() = Velocity {
            linear: drift + spin.cross(com - centre),
            angular: spin,
        };
    }
    let mut clip = BakedClip::new("tumble");
    clip.record(0.0, &world, &ragdoll, settings).unwrap();
    for step in 1..=STEPS {
        context.step(&mut world, DT).unwrap();
        clip.record(step as f32 * DT, &world, &ragdoll, settings)
            .unwrap();
    }
    clip
}

fn baked() -> &'static Baked {
    static BAKED: OnceLock<Baked> = OnceLock::new();
    BAKED.get_or_init(|| {
        let clip = simulate();
        let model = humanoid().0.clone();
        let bytes = write_glb(&model, &clip).unwrap();
        Baked { model, clip, bytes }
    })
}

/// Translation (m) and rotation (rad) distance between two bone transforms. The angle is
/// `2 atan2(|v|, |w|)` of the relative rotation: `acos` of a dot product near 1 cannot
/// resolve 1e-4 rad in f32.
fn distance(a: &Mat4, b: &Mat4) -> (f32, f32) {
    let (_, ra, ta) = a.to_scale_rotation_translation();
    let (_, rb, tb) = b.to_scale_rotation_translation();
    let r = ra.normalize().conjugate() * rb.normalize();
    ((ta - tb).length(), 2.0 * r.xyz().length().atan2(r.w.abs()))
}

/// The worst distance over frames and bones between the recorded transforms and `sampled`.
fn worst(clip: &BakedClip, sampled: impl Fn(usize) -> Vec<Mat4>) -> (f32, f32) {
    let mut worst = (0.0f32, 0.0f32);
    for (k, recorded) in clip.bone_to_world.iter().enumerate() {
        let got = sampled(k);
        assert_eq!(got.len(), recorded.len());
        for (a, b) in got.iter().zip(recorded) {
            let (dt, dr) = distance(a, b);
            worst = (worst.0.max(dt), worst.1.max(dr));
        }
    }
    worst
}

#[test]
fn round_trip_through_our_loader_gives_back_the_recorded_motion() {
    let b = baked();
    let bones = &b.model.skeleton.bones;
    let loaded = load_gltf_slice(&b.bytes, "tumble.glb", &GltfOptions::default()).unwrap();
    let names = |m: &SkinnedModel| -> Vec<(String, Option<usize>)> {
        m.skeleton
            .bones
            .iter()
            .map(|b| (b.name.clone(), b.parent))
            .collect()
    };
    assert_eq!(names(&loaded), names(&b.model));
    assert_eq!(loaded.animations.len(), 1);
    let animation = &loaded.animations[0];
    assert_eq!(animation.name, "tumble");
    assert!((animation.duration - STEPS as f32 * DT).abs() < 1e-6);
    assert_eq!(animation.tracks.len(), bones.len());
    for (i, track) in animation.tracks.iter().enumerate() {
        assert_eq!(track.bone, i);
        let rotation_times: Vec<f32> = track.rotations.iter().map(|k| k.0).collect();
        let translation_times: Vec<f32> = track.translations.iter().map(|k| k.0).collect();
        assert_eq!(rotation_times, b.clip.times, "{}", bones[i].name);
        assert_eq!(translation_times, b.clip.times, "{}", bones[i].name);
    }

    // Sample every track at each frame time and compose the hierarchy, root bones placed in
    // the model root (the world), as a glTF reader does.
    let composed = |k: usize| {
        let t = b.clip.times[k];
        let mut out: Vec<Mat4> = Vec::with_capacity(bones.len());
        for (i, track) in animation.tracks.iter().enumerate() {
            let (r, tr) = sample_local(track, t);
            let local = Mat4::from_rotation_translation(r.unwrap(), tr.unwrap());
            out.push(match loaded.skeleton.bones[i].parent {
                Some(p) => out[p] * local,
                None => local,
            });
        }
        out
    };
    let (dt, dr) = worst(&b.clip, composed);
    eprintln!(
        "our loader, composed: worst {:.4} mm, {:.2e} rad over {} frames x {} bones",
        dt * 1e3,
        dr,
        b.clip.frame_count(),
        bones.len()
    );
    assert!(dt < TRANSLATION_TOLERANCE_M, "translation off by {dt} m");
    assert!(dr < ROTATION_TOLERANCE_RAD, "rotation off by {dr} rad");

    // The same through pose_at, the sampler the viewer and the rig use.
    let (dt, dr) = worst(&b.clip, |k| pose_at(&loaded, 0, b.clip.times[k]));
    eprintln!(
        "our loader, pose_at: worst {:.4} mm, {dr:.2e} rad",
        dt * 1e3
    );
    assert!(
        dt < TRANSLATION_TOLERANCE_M,
        "pose_at translation off by {dt} m"
    );
    assert!(
        dr < ROTATION_TOLERANCE_RAD,
        "pose_at rotation off by {dr} rad"
    );

    // Halfway between two keys the bones are between the two recorded poses: the keys
    // interpolate the short way (the long way would swing a bone by most of a turn). A root's
    // world rotation is its slerp, exactly half way; a child's composes its chain's slerps,
    // which may stray a little from half way (rotations about different axes do not commute).
    for k in 0..b.clip.frame_count() - 1 {
        let t = 0.5 * (b.clip.times[k] + b.clip.times[k + 1]);
        let mid = pose_at(&loaded, 0, t);
        for (i, m) in mid.iter().enumerate() {
            let (a, c) = (&b.clip.bone_to_world[k][i], &b.clip.bone_to_world[k + 1][i]);
            let ((_, before), (_, after), (_, step)) =
                (distance(m, a), distance(m, c), distance(a, c));
            let slack = if bones[i].parent.is_none() {
                1e-4
            } else {
                0.05
            };
            assert!(
                before.max(after) <= 0.5 * step + slack,
                "frame {k}, bone {}: {before} and {after} rad from keys {step} rad apart",
                bones[i].name
            );
        }
    }
}

#[test]
fn round_trip_through_the_gltf_crate_gives_back_the_recorded_motion() {
    let b = baked();
    let bones = &b.model.skeleton.bones;
    let (document, buffers, _) = gltf::import_slice(&b.bytes).unwrap();
    let data = |buffer: gltf::Buffer| buffers.get(buffer.index()).map(|d| &d.0[..]);
    let nodes: Vec<gltf::Node> = document.nodes().collect();
    assert_eq!(nodes.len(), bones.len() + 1);
    let mut parent = vec![None; nodes.len()];
    for node in &nodes {
        for child in node.children() {
            parent[child.index()] = Some(node.index());
        }
    }
    for (i, bone) in bones.iter().enumerate() {
        assert_eq!(nodes[i].name(), Some(bone.name.as_str()));
        assert_eq!(parent[i], bone.parent);
    }

    let animations: Vec<gltf::Animation> = document.animations().collect();
    assert_eq!(animations.len(), 1);
    let frames = b.clip.frame_count();
    // Per node: the translation and rotation keys.
    let mut translations: Vec<Option<Vec<Vec3>>> = vec![None; bones.len()];
    let mut rotations: Vec<Option<Vec<Quat>>> = vec![None; bones.len()];
    let mut channel_count = 0;
    for channel in animations[0].channels() {
        channel_count += 1;
        assert_eq!(
            channel.sampler().interpolation(),
            gltf::animation::Interpolation::Linear
        );
        let node = channel.target().node().index();
        assert!(node < bones.len(), "a channel on the mesh node");
        let reader = channel.reader(data);
        let times: Vec<f32> = reader.read_inputs().unwrap().collect();
        assert_eq!(times, b.clip.times);
        match reader.read_outputs().unwrap() {
            ReadOutputs::Translations(t) => {
                let keys: Vec<Vec3> = t.map(Vec3::from_array).collect();
                assert_eq!(keys.len(), frames);
                assert!(translations[node].replace(keys).is_none(), "two channels");
            }
            ReadOutputs::Rotations(r) => {
                let keys: Vec<Quat> = r.into_f32().map(Quat::from_array).collect();
                assert_eq!(keys.len(), frames);
                assert!(rotations[node].replace(keys).is_none(), "two channels");
            }
            _ => panic!("a scale or weights channel"),
        }
    }
    assert_eq!(channel_count, 2 * bones.len());

    // At key k every node's local transform is its keys (scale: the node's own, 1).
    let composed = |k: usize| {
        let mut out: Vec<Mat4> = Vec::with_capacity(bones.len());
        for i in 0..bones.len() {
            let (_, _, scale) = nodes[i].transform().decomposed();
            let local = Mat4::from_scale_rotation_translation(
                Vec3::from_array(scale),
                rotations[i].as_ref().unwrap()[k],
                translations[i].as_ref().unwrap()[k],
            );
            out.push(match parent[i] {
                Some(p) => out[p] * local,
                None => local,
            });
        }
        out
    };
    let (dt, dr) = worst(&b.clip, composed);
    eprintln!(
        "gltf crate, composed: worst {:.4} mm, {dr:.2e} rad",
        dt * 1e3
    );
    assert!(dt < TRANSLATION_TOLERANCE_M, "translation off by {dt} m");
    assert!(dr < ROTATION_TOLERANCE_RAD, "rotation off by {dr} rad");

    // Rotation keys stay on one hemisphere from frame to frame.
    for (i, keys) in rotations.iter().enumerate() {
        for (k, w) in keys.as_ref().unwrap().windows(2).enumerate() {
            assert!(
                w[0].dot(w[1]) >= 0.0,
                "bone {}: keys {k} and {} on opposite hemispheres",
                bones[i].name,
                k + 1
            );
        }
    }
}

/// The clip tests the hemisphere fix: the local rotations read straight off the recorded
/// matrices do change hemisphere between frames, the written keys do not.
#[test]
fn rotation_keys_stay_on_one_hemisphere() {
    let b = baked();
    let bones = &b.model.skeleton.bones;
    let mut raw_flips = 0;
    for i in 0..bones.len() {
        let local = |k: usize| {
            let m = &b.clip.bone_to_world[k];
            let local = match bones[i].parent {
                Some(p) => m[p].inverse() * m[i],
                None => m[i],
            };
            Quat::from_mat4(&local)
        };
        raw_flips += (1..b.clip.frame_count())
            .filter(|&k| local(k - 1).dot(local(k)) < 0.0)
            .count();
    }
    assert!(raw_flips > 0, "the clip never crosses a hemisphere");
    let loaded = load_gltf_slice(&b.bytes, "tumble.glb", &GltfOptions::default()).unwrap();
    for track in &loaded.animations[0].tracks {
        for w in track.rotations.windows(2) {
            assert!(
                w[0].1.dot(w[1].1) >= 0.0,
                "bone {}: keys at {} s and {} s",
                bones[track.bone].name,
                w[0].0,
                w[1].0
            );
        }
    }
}

#[test]
fn mesh_and_skin_survive() {
    let b = baked();
    let original = &b.model;
    let loaded = load_gltf_slice(&b.bytes, "tumble.glb", &GltfOptions::default()).unwrap();
    assert_eq!(loaded.mesh.positions.len(), original.mesh.positions.len());
    assert_eq!(loaded.mesh.triangles.len(), original.mesh.triangles.len());
    // Written as f32, read as f32: exact.
    assert_eq!(loaded.mesh.positions, original.mesh.positions);
    assert_eq!(loaded.mesh.triangles, original.mesh.triangles);
    assert_eq!(loaded.mesh.normals.len(), original.mesh.normals.len());
    for (a, n) in loaded.mesh.normals.iter().zip(&original.mesh.normals) {
        assert!((*a - *n).length() < 1e-6);
    }
    // The influences are the 4 largest, renormalised (the shipped humanoid has at most 4,
    // summing to 1, so they are also the original ones).
    for (v, (got, want)) in loaded
        .mesh
        .influences
        .iter()
        .zip(&original.mesh.influences)
        .enumerate()
    {
        let kept = largest_influences(want).unwrap();
        for (bone, w) in kept.iter().filter(|k| k.1 > 0.0) {
            let found = got.iter().find(|g| g.0 == *bone).map_or(0.0, |g| g.1);
            let before = want.iter().find(|g| g.0 == *bone).map_or(0.0, |g| g.1);
            assert!(
                (found - w).abs() < 1e-6 && (found - before).abs() < 1e-6,
                "vertex {v}: {got:?} for {want:?}"
            );
        }
    }
    for (a, bone) in loaded.skeleton.bones.iter().zip(&original.skeleton.bones) {
        let (dt, dr) = distance(&a.bind_transform, &bone.bind_transform);
        assert!(
            dt < 1e-6 && dr < 1e-6,
            "{}: bind off by {dt} m, {dr} rad",
            bone.name
        );
        let (dt, dr) = distance(&a.rest_local, &bone.rest_local);
        assert!(
            dt < 1e-6 && dr < 1e-6,
            "{}: rest off by {dt} m, {dr} rad",
            bone.name
        );
    }

    // The skin as the gltf crate sees it: joints are the bone nodes, inverse bind matrices
    // the inverses of the bind transforms.
    let (document, buffers, _) = gltf::import_slice(&b.bytes).unwrap();
    let skin = document.skins().next().unwrap();
    let joints: Vec<usize> = skin.joints().map(|n| n.index()).collect();
    assert_eq!(
        joints,
        (0..original.skeleton.bones.len()).collect::<Vec<_>>()
    );
    assert_eq!(skin.skeleton().map(|n| n.index()), Some(0));
    let reader = skin.reader(|buffer| buffers.get(buffer.index()).map(|d| &d.0[..]));
    let ibms: Vec<Mat4> = reader
        .read_inverse_bind_matrices()
        .unwrap()
        .map(|m| Mat4::from_cols_array_2d(&m))
        .collect();
    assert_eq!(ibms.len(), original.skeleton.bones.len());
    for (ibm, bone) in ibms.iter().zip(&original.skeleton.bones) {
        let want = bone.bind_transform.inverse();
        assert!(
            ibm.abs_diff_eq(want, 1e-5),
            "{}: {ibm} vs {want}",
            bone.name
        );
        assert_eq!(ibm.row(3), glam::Vec4::W, "{}: not affine", bone.name);
    }
    let primitive = document
        .meshes()
        .next()
        .unwrap()
        .primitives()
        .next()
        .unwrap();
    let reader = primitive.reader(|buffer| buffers.get(buffer.index()).map(|d| &d.0[..]));
    assert_eq!(
        reader.read_positions().unwrap().count(),
        original.mesh.positions.len()
    );
    assert_eq!(
        reader.read_indices().unwrap().into_u32().count(),
        3 * original.mesh.triangles.len()
    );
    for w in reader.read_weights(0).unwrap().into_f32() {
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6, "weights {w:?}");
    }
}

#[test]
fn the_same_simulation_exports_the_same_bytes() {
    let b = baked();
    let again = write_glb(&b.model, &simulate()).unwrap();
    assert!(again == b.bytes, "the second export differs");
    let dir = std::env::temp_dir().join(format!("marionette-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tumble.glb");
    let written = write_glb_file(&path, &b.model, &b.clip).unwrap();
    assert_eq!(written, b.bytes.len());
    assert!(std::fs::read(&path).unwrap() == b.bytes);
    let from_file = load_gltf(&path, &GltfOptions::default()).unwrap();
    assert_eq!(
        from_file.animations[0].tracks.len(),
        b.model.skeleton.bones.len()
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_clips_are_refused_with_typed_errors() {
    let (model, _) = humanoid();
    let bones = &model.skeleton.bones;
    let bind: Vec<Mat4> = bones.iter().map(|b| b.bind_transform).collect();
    let problem = |clip: &BakedClip| match write_glb(model, clip) {
        Err(RigError::Export {
            clip: name,
            problem,
        }) => {
            assert_eq!(name, clip.name);
            problem
        }
        other => panic!("expected an export error, got {:?}", other.map(|b| b.len())),
    };

    assert_eq!(problem(&BakedClip::new("empty")), ExportProblem::EmptyClip);

    let mut nan = BakedClip::new("nan");
    nan.push_frame(0.0, &bind);
    let mut frame = bind.clone();
    frame[3].w_axis.y = f32::NAN;
    nan.push_frame(DT, &frame);
    assert_eq!(
        problem(&nan),
        ExportProblem::NonFiniteTransform {
            frame: 1,
            bone: bones[3].name.clone()
        }
    );

    let mut short = BakedClip::new("short");
    short.push_frame(0.0, &bind[1..]);
    assert_eq!(
        problem(&short),
        ExportProblem::BoneCount {
            frame: 0,
            matrices: bones.len() - 1,
            bones: bones.len()
        }
    );

    let mut collapsed = BakedClip::new("collapsed");
    let mut frame = bind.clone();
    frame[5] = Mat4::from_scale(Vec3::new(0.0, 1.0, 1.0));
    collapsed.push_frame(0.0, &frame);
    assert_eq!(
        problem(&collapsed),
        ExportProblem::DegenerateTransform {
            frame: 0,
            bone: bones[5].name.clone()
        }
    );

    let mut backwards = BakedClip::new("backwards");
    backwards.push_frame(0.5, &bind);
    backwards.push_frame(0.5, &bind);
    assert_eq!(
        problem(&backwards),
        ExportProblem::FrameTime {
            frame: 1,
            time: 0.5
        }
    );

    let mut unmatched = BakedClip::new("unmatched");
    unmatched.push_frame(0.0, &bind);
    unmatched.times.push(DT);
    assert_eq!(
        problem(&unmatched),
        ExportProblem::FrameCount {
            times: 2,
            frames: 1
        }
    );

    // A clip that is fine, to a folder that does not exist: nothing is written.
    let mut fine = BakedClip::new("fine");
    fine.push_frame(0.0, &bind);
    let path = std::env::temp_dir()
        .join(format!("marionette-no-such-dir-{}", std::process::id()))
        .join("fine.glb");
    match write_glb_file(&path, model, &fine) {
        Err(RigError::Write { path: p, .. }) => assert_eq!(p, path),
        other => panic!("expected a write error, got {other:?}"),
    }
    assert!(!path.exists());
}
