//! Resource limits: a model too large for the rig is refused with a typed error before the
//! work starts (never a hang or an allocation of what the file merely claims), and a model at
//! the bone limit builds. The limits and the times they stand for: `MAX_BONES`,
//! `MAX_VERTICES` and `MAX_OBJ_BINDINGS` in `src/model.rs`.

use std::fmt::Write;
use std::time::Instant;

use glam::{Mat4, Vec3};
use marionette_rig::build::{BuildOptions, build_ragdoll};
use marionette_rig::gltf_loader::{GltfOptions, load_gltf_slice};
use marionette_rig::model::{MAX_BONES, MAX_INFLUENCES, MAX_OBJ_BINDINGS, MAX_VERTICES};
use marionette_rig::obj_loader::{ObjOptions, load_obj_skinned_from_memory};
use marionette_rig::{Bone, RigError, Skeleton, SkinnedMesh, SkinnedModel};

/// A binary tree of `bones` bones 0.1 m apart per level, `verts` vertices spread round the
/// bones' heads (each bound to its bone), in triangles of three consecutive vertices.
fn synthetic(bones: usize, verts: usize) -> SkinnedModel {
    let mut list = Vec::with_capacity(bones);
    for i in 0..bones {
        let depth = (usize::BITS - (i + 1).leading_zeros()) as f32;
        let a = i as f32;
        let head = Vec3::new((a * 0.37).sin(), 1.0, (a * 0.61).cos()) * depth * 0.1;
        list.push(Bone {
            name: format!("bone{i}"),
            parent: (i > 0).then(|| (i - 1) / 2),
            bind_transform: Mat4::from_translation(head),
            rest_local: Mat4::IDENTITY,
        });
    }
    let mut seed = 12345u64;
    let mut jitter = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5
    };
    let mut positions = Vec::with_capacity(verts);
    let mut influences = Vec::with_capacity(verts);
    for v in 0..verts {
        let b = v % bones;
        let head = list[b].bind_transform.w_axis.truncate();
        positions.push(head + Vec3::new(jitter(), jitter(), jitter()) * 0.08);
        let mut inf = [(0u32, 0.0f32); MAX_INFLUENCES];
        inf[0] = (b as u32, 1.0);
        influences.push(inf);
    }
    let triangles = (0..verts as u32 / 3)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    SkinnedModel {
        source: "synthetic".into(),
        skeleton: Skeleton { bones: list },
        mesh: SkinnedMesh {
            positions,
            normals: Vec::new(),
            influences,
            triangles,
        },
        animations: Vec::new(),
    }
}

fn too_large(result: Result<impl std::fmt::Debug, RigError>, what: &str) {
    match result {
        Err(RigError::TooLarge {
            what: w,
            count,
            limit,
            ..
        }) => {
            assert!(w.starts_with(what), "{w}");
            assert!(count > limit);
        }
        other => panic!("expected a refusal of too many {what}, got {other:?}"),
    }
}

#[test]
fn build_refuses_too_many_bones_or_vertices_before_working() {
    let started = Instant::now();
    too_large(
        build_ragdoll(
            &synthetic(MAX_BONES + 1, 3 * MAX_BONES + 3),
            &BuildOptions::default(),
        ),
        "bones",
    );
    too_large(
        build_ragdoll(&synthetic(19, MAX_VERTICES + 1), &BuildOptions::default()),
        "vertices",
    );
    // Refused up front: well under what building them would take (seconds).
    assert!(started.elapsed().as_secs_f32() < 5.0);
}

/// At the bone limit the build is linear and completes: every bone its body and joint.
#[test]
fn a_model_at_the_bone_limit_builds() {
    let settings = build_ragdoll(
        &synthetic(MAX_BONES, 30 * MAX_BONES),
        &BuildOptions::default(),
    )
    .expect("a model at the bone limit builds");
    assert_eq!(settings.parts.len(), MAX_BONES);
    assert_eq!(settings.joints.len(), MAX_BONES - 1);
    assert!(
        settings
            .parts
            .iter()
            .all(|p| p.mass.is_finite() && p.mass > 0.0)
    );
}

/// A glTF file's accessor counts are claims: a POSITION accessor of 5 M vertices over a
/// buffer of 16 bytes and a skin of MAX_BONES + 1 joints are refused as too large before
/// anything is read (not as a short buffer, after allocating for the claim).
#[test]
fn gltf_claims_beyond_the_limits_are_refused_before_reading() {
    let claim = |count: usize, joints: usize| {
        let nodes: Vec<String> = (0..joints)
            .map(|i| format!("{{\"name\":\"j{i}\"}}"))
            .chain(std::iter::once(
                "{\"name\":\"m\",\"mesh\":0,\"skin\":0}".to_owned(),
            ))
            .collect();
        let joint_list: Vec<String> = (0..joints).map(|i| i.to_string()).collect();
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0,{mesh}]}}],
            "nodes":[{nodes}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"JOINTS_0":1,"WEIGHTS_0":2}}}}]}}],
            "skins":[{{"joints":[{joint_list}]}}],
            "buffers":[{{"byteLength":16,"uri":"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAAAAAA=="}}],
            "bufferViews":[{{"buffer":0,"byteLength":16}}],
            "accessors":[
              {{"bufferView":0,"componentType":5126,"count":{count},"type":"VEC3","min":[0,0,0],"max":[1,1,1]}},
              {{"bufferView":0,"componentType":5121,"count":{count},"type":"VEC4"}},
              {{"bufferView":0,"componentType":5126,"count":{count},"type":"VEC4"}}]}}"#,
            mesh = joints,
            nodes = nodes.join(","),
            joint_list = joint_list.join(","),
        )
    };
    let started = Instant::now();
    too_large(
        load_gltf_slice(
            claim(5_000_000, 1).as_bytes(),
            "claims",
            &GltfOptions::default(),
        ),
        "vertices",
    );
    too_large(
        load_gltf_slice(
            claim(3, MAX_BONES + 1).as_bytes(),
            "claims",
            &GltfOptions::default(),
        ),
        "bones",
    );
    assert!(started.elapsed().as_secs_f32() < 5.0);
}

/// The OBJ path: a skeleton file of too many bones is refused while it is read (its name
/// checks are quadratic), and a binding of too many vertices to too many bones up front.
#[test]
fn obj_skeletons_and_bindings_beyond_the_limits_are_refused() {
    let mut skeleton = String::new();
    for b in 0..=MAX_BONES {
        let parent = if b == 0 {
            "-".to_owned()
        } else {
            format!("b{}", b - 1)
        };
        writeln!(skeleton, "b{b} {parent} {} 0 0 {} 0 0", b, b + 1).unwrap();
    }
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let options = ObjOptions {
        group: None,
        scale: 1.0,
    };
    too_large(
        load_obj_skinned_from_memory(obj.as_bytes(), &skeleton, "many.obj", &options),
        "bones",
    );

    // 1000 bones and enough vertices to pass MAX_OBJ_BINDINGS.
    let bones = 1000;
    let verts = MAX_OBJ_BINDINGS / bones + 3;
    let mut skeleton = String::new();
    for b in 0..bones {
        let parent = if b == 0 {
            "-".to_owned()
        } else {
            format!("b{}", b - 1)
        };
        writeln!(skeleton, "b{b} {parent} {} 0 0 {} 0 0", b, b + 1).unwrap();
    }
    let mut obj = String::with_capacity(verts * 12);
    for v in 0..verts {
        writeln!(obj, "v {} 0 {}", v % 1000, v / 1000).unwrap();
    }
    for t in 0..verts / 3 {
        writeln!(obj, "f {} {} {}", 3 * t + 1, 3 * t + 2, 3 * t + 3).unwrap();
    }
    let started = Instant::now();
    too_large(
        load_obj_skinned_from_memory(obj.as_bytes(), &skeleton, "dense.obj", &options),
        "vertex-to-bone",
    );
    eprintln!(
        "refused {verts} vertices x {bones} bones in {:.2} s (parsing included)",
        started.elapsed().as_secs_f32()
    );
}
