//! Baking simulated motion into a glTF file that Blender and game engines open.
//!
//! This module owns [`BakedClip`] (frame times and, per frame, every bone's bone-to-world
//! matrix, recorded from a ragdoll with [`crate::ragdoll::bone_transforms`]), its conversion
//! to the bones' local keyframes ([`BakedClip::to_animation`]) and the writer of a skinned
//! model with such a clip as binary glTF ([`write_glb`], [`write_glb_file`]). The container
//! itself is [`crate::glb`]'s.
//!
//! # What the file holds
//!
//! Model space is the world the clip was recorded in: metres, Y up, as glTF.
//!
//! - **Nodes**: node `i` is bone `i` (same name, the skeleton's hierarchy), its transform
//!   the rigid part of its `rest_local` (scale and shear stripped: the animation replaces
//!   translation and rotation, and a leftover scale would distort every key); the last node
//!   holds the mesh and the skin. The scene's roots are the root bones and the mesh node.
//! - **Skin**: the bone nodes as joints, inverse bind matrices the inverses of the bones'
//!   bind transforms (their rigid part: the loaders' bind transforms are rigid already), the
//!   root bone as the skeleton root when there is one root.
//! - **Mesh**: one triangle primitive: `POSITION`, `NORMAL` (when the model has normals),
//!   `JOINTS_0`/`WEIGHTS_0` and 16- or 32-bit indices. glTF readers are only obliged to
//!   read 4 influences per vertex, so each vertex keeps its 4 largest (ties: the lower bone
//!   index), renormalised so that the stored f32 weights sum to 1.
//! - **Animation**: one clip, for every bone a translation and a rotation channel, `LINEAR`,
//!   keyed at the clip's frame times (s). The keys are each bone's local transform: `local =
//!   inverse(parent_world) * world` (a root bone's relative to the model root, i.e. its
//!   bone-to-world transform), scale and shear stripped, and each rotation key on the
//!   hemisphere of the one before (q and -q are the same rotation, but interpolating between
//!   keys on opposite hemispheres goes the long way round).
//!
//! Deterministic: the same model and clip give the same bytes (JSON keys sorted, no map
//! order involved).

use std::path::Path;

use glam::{Mat4, Quat};
use serde_json::{Value, json};

use crate::error::{ExportProblem, RigError};
use crate::glb::{
    ARRAY_BUFFER, AccessorType, ELEMENT_ARRAY_BUFFER, GlbBuilder, UNSIGNED_INT, UNSIGNED_SHORT,
};
use crate::model::{Animation, BoneTrack, MAX_INFLUENCES, Skeleton, SkinnedModel};
use crate::ragdoll::{Ragdoll, bone_transforms};
use crate::rigid::Rigid;
use crate::settings::RagdollSettings;

/// The `asset.generator` of exported files.
const GENERATOR: &str = concat!("marionette-rig ", env!("CARGO_PKG_VERSION"), " export");

/// Influences per vertex in the exported file (`JOINTS_0`/`WEIGHTS_0`).
pub const EXPORTED_INFLUENCES: usize = 4;

/// A recorded motion: frame times and every bone's bone-to-world transform at each.
///
/// Record it with [`record`](Self::record) after each step of a simulation (or
/// [`push_frame`](Self::push_frame) with matrices from anywhere), then write it with
/// [`write_glb`]. Nothing is checked while recording; writing checks everything.
///
/// ```
/// use glam::{Mat4, Vec3};
/// use marionette_rig::export::{BakedClip, write_glb};
/// use marionette_rig::gltf_loader::{GltfOptions, load_gltf_slice};
/// use marionette_rig::model::MAX_INFLUENCES;
/// use marionette_rig::{Bone, Skeleton, SkinnedMesh, SkinnedModel};
///
/// let mut influences = [(0, 0.0); MAX_INFLUENCES];
/// influences[0] = (0, 1.0);
/// let bone = Bone {
///     name: "root".into(),
///     parent: None,
///     bind_transform: Mat4::IDENTITY,
///     rest_local: Mat4::IDENTITY,
/// };
/// let model = SkinnedModel {
///     source: "triangle".into(),
///     skeleton: Skeleton { bones: vec![bone] },
///     mesh: SkinnedMesh {
///         positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
///         normals: vec![],
///         influences: vec![influences; 3],
///         triangles: vec![[0, 1, 2]],
///     },
///     animations: vec![],
/// };
/// // The bone rises 1 m in 1 s.
/// let mut clip = BakedClip::new("rise");
/// clip.push_frame(0.0, &[Mat4::IDENTITY]);
/// clip.push_frame(1.0, &[Mat4::from_translation(Vec3::Y)]);
/// let bytes = write_glb(&model, &clip)?;
///
/// let loaded = load_gltf_slice(&bytes, "rise.glb", &GltfOptions::default())?;
/// let track = &loaded.animations[0].tracks[0];
/// assert_eq!(track.translations, vec![(0.0, Vec3::ZERO), (1.0, Vec3::Y)]);
/// # Ok::<(), marionette_rig::RigError>(())
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BakedClip {
    /// The clip's name (the glTF animation's).
    pub name: String,
    /// Frame times (s): finite, from 0 up, strictly increasing.
    pub times: Vec<f32>,
    /// Per frame, the bone-to-world transform of every bone of the skeleton, in bone order.
    pub bone_to_world: Vec<Vec<Mat4>>,
}

impl BakedClip {
    /// An empty clip called `name`.
    pub fn new(name: impl Into<String>) -> Self {
        BakedClip {
            name: name.into(),
            ..Default::default()
        }
    }

    /// Appends a frame at `time` (s): one bone-to-world matrix per bone.
    pub fn push_frame(&mut self, time: f32, bone_to_world: &[Mat4]) {
        self.times.push(time);
        self.bone_to_world.push(bone_to_world.to_vec());
    }

    /// Appends a frame at `time` (s) with the bone transforms of `ragdoll` as its bodies
    /// are posed in `world` ([`bone_transforms`]).
    ///
    /// Errors: as [`bone_transforms`] (the ragdoll does not match the settings, a body has
    /// no pose); nothing is appended then.
    pub fn record(
        &mut self,
        time: f32,
        world: &hecs::World,
        ragdoll: &Ragdoll,
        settings: &RagdollSettings,
    ) -> Result<(), RigError> {
        let mut frame = Vec::with_capacity(settings.skeleton.bones.len());
        bone_transforms(world, ragdoll, settings, &mut frame)?;
        self.times.push(time);
        self.bone_to_world.push(frame);
        Ok(())
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.times.len()
    }

    /// The clip as keyframes of `skeleton`'s bones: a track per bone with a rotation and a
    /// translation key per frame, the bone's local transform (see the
    /// [module documentation](self)), rotations on one hemisphere from key to key (the
    /// first with `w >= 0`). `duration` is the last frame's time.
    ///
    /// Errors ([`RigError::Export`]): no frame, not as many frame times as frames of
    /// matrices, a frame without one matrix per bone, a time not finite, negative or not
    /// after the one before, a matrix that is not finite or is degenerate; a skeleton in
    /// which a parent does not come before its child ([`RigError::InvalidModel`]).
    pub fn to_animation(&self, skeleton: &Skeleton) -> Result<Animation, RigError> {
        let fail = |problem| {
            Err(RigError::Export {
                clip: self.name.clone(),
                problem,
            })
        };
        let bones = &skeleton.bones;
        if self.times.is_empty() && self.bone_to_world.is_empty() {
            return fail(ExportProblem::EmptyClip);
        }
        if self.times.len() != self.bone_to_world.len() {
            return fail(ExportProblem::FrameCount {
                times: self.times.len(),
                frames: self.bone_to_world.len(),
            });
        }
        for (i, bone) in bones.iter().enumerate() {
            if bone.parent.is_some_and(|p| p >= i) {
                return Err(RigError::model(
                    format!("clip '{}'", self.name),
                    format!(
                        "bone {i} '{}': its parent does not come before it",
                        bone.name
                    ),
                ));
            }
        }
        let mut previous = None;
        for (frame, (&time, matrices)) in self.times.iter().zip(&self.bone_to_world).enumerate() {
            if matrices.len() != bones.len() {
                return fail(ExportProblem::BoneCount {
                    frame,
                    matrices: matrices.len(),
                    bones: bones.len(),
                });
            }
            if !(time.is_finite() && time >= 0.0 && previous.is_none_or(|p| time > p)) {
                return fail(ExportProblem::FrameTime { frame, time });
            }
            previous = Some(time);
        }

        let mut tracks: Vec<BoneTrack> = (0..bones.len())
            .map(|bone| BoneTrack {
                bone,
                rotations: Vec::with_capacity(self.times.len()),
                translations: Vec::with_capacity(self.times.len()),
            })
            .collect();
        let mut world = Vec::with_capacity(bones.len());
        for (frame, (&time, matrices)) in self.times.iter().zip(&self.bone_to_world).enumerate() {
            world.clear();
            for (bone, m) in bones.iter().zip(matrices) {
                let bad = |problem| RigError::Export {
                    clip: self.name.clone(),
                    problem,
                };
                if !m.is_finite() {
                    return Err(bad(ExportProblem::NonFiniteTransform {
                        frame,
                        bone: bone.name.clone(),
                    }));
                }
                let rigid = Rigid::from_mat4(m).ok_or_else(|| {
                    bad(ExportProblem::DegenerateTransform {
                        frame,
                        bone: bone.name.clone(),
                    })
                })?;
                world.push(rigid);
            }
            for (i, (bone, track)) in bones.iter().zip(&mut tracks).enumerate() {
                let local = match bone.parent {
                    Some(p) => world[p].inverse().mul(world[i]),
                    None => world[i],
                };
                let mut rotation = local.rotation;
                let reference = track.rotations.last().map_or(Quat::IDENTITY, |k| k.1);
                if reference.dot(rotation) < 0.0 {
                    rotation = -rotation;
                }
                track.rotations.push((time, rotation));
                track.translations.push((time, local.translation));
            }
        }
        Ok(Animation {
            name: self.name.clone(),
            duration: *self.times.last().unwrap_or(&0.0),
            tracks,
        })
    }
}

/// The GLB file of `model` (mesh, bones, skin) animated by `clip` (see the
/// [module documentation](self) for what it holds). `clip` must have been recorded from
/// `model`'s skeleton (the same bones, in the same order).
///
/// Errors: the clip's, as [`BakedClip::to_animation`]; a model that cannot be written
/// ([`RigError::InvalidModel`]: no bone, more bones than 16-bit joint indices hold, a
/// degenerate bind or rest transform, no triangle, a vertex that is not finite or has no
/// positive weight, an index or influence out of range, normals that do not match the
/// vertices); a file over 4 GiB ([`ExportProblem::TooLarge`]).
pub fn write_glb(model: &SkinnedModel, clip: &BakedClip) -> Result<Vec<u8>, RigError> {
    let animation = clip.to_animation(&model.skeleton)?;
    model_glb(model, &animation).map_err(|e| match e {
        ModelError::Model(message) => RigError::model(model.source.as_str(), message),
        ModelError::Container(problem) => RigError::Export {
            clip: clip.name.clone(),
            problem,
        },
    })
}

/// Writes [`write_glb`]'s file to `path` and returns its size in bytes.
///
/// Errors: as [`write_glb`] (nothing is written then), and [`RigError::Write`] when the file
/// cannot be written.
pub fn write_glb_file(
    path: &Path,
    model: &SkinnedModel,
    clip: &BakedClip,
) -> Result<usize, RigError> {
    let bytes = write_glb(model, clip)?;
    std::fs::write(path, &bytes).map_err(|source| RigError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(bytes.len())
}

/// A vertex's [`EXPORTED_INFLUENCES`] largest influences (the same bone listed twice counts
/// once, with the weights added; ties: the lower bone index), renormalised so that the f32
/// weights sum to 1, the unused slots `(0, 0.0)`. `None` when no weight is positive.
pub fn largest_influences(
    influences: &[(u32, f32); MAX_INFLUENCES],
) -> Option<[(u32, f32); EXPORTED_INFLUENCES]> {
    let mut merged: Vec<(u32, f32)> = Vec::with_capacity(MAX_INFLUENCES);
    for &(bone, w) in influences {
        if !(w > 0.0) {
            continue;
        }
        match merged.iter_mut().find(|(b, _)| *b == bone) {
            Some(m) => m.1 += w,
            None => merged.push((bone, w)),
        }
    }
    merged.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    merged.truncate(EXPORTED_INFLUENCES);
    let total: f64 = merged.iter().map(|m| f64::from(m.1)).sum();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let mut out = [(0u32, 0.0f32); EXPORTED_INFLUENCES];
    for (slot, &(bone, w)) in out.iter_mut().zip(&merged) {
        *slot = (bone, (f64::from(w) / total) as f32);
    }
    // The f32 rounding residue goes on the heaviest weight, so the stored sum is 1.
    let sum: f32 = out.iter().map(|o| o.1).sum();
    out[0].1 += 1.0 - sum;
    Some(out)
}

enum ModelError {
    Model(String),
    Container(ExportProblem),
}

/// The file's name for the model, mesh and skin: the stem of the model's source, so the bytes
/// do not depend on where the model was loaded from.
fn model_name(model: &SkinnedModel) -> String {
    Path::new(&model.source)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "model".to_owned())
}

fn f64_array(values: &[f32]) -> Value {
    json!(values.iter().map(|&v| f64::from(v)).collect::<Vec<_>>())
}

fn model_glb(model: &SkinnedModel, animation: &Animation) -> Result<Vec<u8>, ModelError> {
    let bad = |m: String| Err(ModelError::Model(m));
    let bones = &model.skeleton.bones;
    let mesh = &model.mesh;
    if bones.is_empty() {
        return bad("the skeleton has no bone".into());
    }
    if bones.len() > usize::from(u16::MAX) {
        return bad(format!(
            "{} bones: glTF joint indices are 16-bit here",
            bones.len()
        ));
    }
    let vertex_count = mesh.positions.len();
    if mesh.triangles.is_empty() || vertex_count == 0 {
        return bad("the mesh has no triangle".into());
    }
    if mesh.influences.len() != vertex_count {
        return bad(format!(
            "{} influence lists for {vertex_count} vertices",
            mesh.influences.len()
        ));
    }
    if !(mesh.normals.is_empty() || mesh.normals.len() == vertex_count) {
        return bad(format!(
            "{} normals for {vertex_count} vertices",
            mesh.normals.len()
        ));
    }
    if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return bad(format!("vertex {v}: position is not finite"));
    }
    if let Some(v) = mesh
        .normals
        .iter()
        .position(|n| !(n.is_finite() && n.length_squared() > 0.0))
    {
        return bad(format!("vertex {v}: normal is not finite and non-zero"));
    }
    if let Some(t) = mesh
        .triangles
        .iter()
        .position(|t| t.iter().any(|&i| i as usize >= vertex_count))
    {
        return bad(format!(
            "triangle {t} indexes past the {vertex_count} vertices"
        ));
    }

    let mut glb = GlbBuilder::new();
    let name = model_name(model);

    // The mesh.
    let positions: Vec<f32> = mesh.positions.iter().flat_map(|p| p.to_array()).collect();
    let position_accessor =
        glb.f32_accessor(&positions, AccessorType::Vec3, Some(ARRAY_BUFFER), true);
    let mut attributes = json!({"POSITION": position_accessor});
    if !mesh.normals.is_empty() {
        // glTF wants unit normals; the model's are unit up to rounding.
        let normals: Vec<f32> = mesh
            .normals
            .iter()
            .flat_map(|n| n.normalize().to_array())
            .collect();
        attributes["NORMAL"] =
            json!(glb.f32_accessor(&normals, AccessorType::Vec3, Some(ARRAY_BUFFER), false));
    }
    let mut joint_bytes = Vec::with_capacity(vertex_count * 8);
    let mut weights = Vec::with_capacity(vertex_count * 4);
    for (v, influences) in mesh.influences.iter().enumerate() {
        if let Some(&(_, w)) = influences
            .iter()
            .find(|(_, w)| !(w.is_finite() && *w >= 0.0))
        {
            return bad(format!(
                "vertex {v}: weight {w} is not finite and non-negative"
            ));
        }
        if let Some(&(b, _)) = influences
            .iter()
            .find(|(b, w)| *w > 0.0 && *b as usize >= bones.len())
        {
            return bad(format!(
                "vertex {v}: bone {b} out of range of the {} bones",
                bones.len()
            ));
        }
        let Some(kept) = largest_influences(influences) else {
            return bad(format!("vertex {v} has no positive weight"));
        };
        for (bone, w) in kept {
            // In range of u16: checked against the bone count above.
            joint_bytes.extend_from_slice(&(bone as u16).to_le_bytes());
            weights.push(w);
        }
    }
    let view = glb.view(&joint_bytes, Some(ARRAY_BUFFER));
    attributes["JOINTS_0"] = json!(glb.accessor(json!({
        "bufferView": view,
        "componentType": UNSIGNED_SHORT,
        "count": vertex_count,
        "type": "VEC4",
    })));
    attributes["WEIGHTS_0"] =
        json!(glb.f32_accessor(&weights, AccessorType::Vec4, Some(ARRAY_BUFFER), false));
    let indices = mesh.triangles.iter().flatten().copied();
    // 16-bit indices when they fit (65535 stays unused: it restarts strips in some APIs).
    let (index_bytes, index_type): (Vec<u8>, u32) = if vertex_count <= usize::from(u16::MAX) {
        (
            indices.flat_map(|i| (i as u16).to_le_bytes()).collect(),
            UNSIGNED_SHORT,
        )
    } else {
        (indices.flat_map(u32::to_le_bytes).collect(), UNSIGNED_INT)
    };
    let view = glb.view(&index_bytes, Some(ELEMENT_ARRAY_BUFFER));
    let index_accessor = glb.accessor(json!({
        "bufferView": view,
        "componentType": index_type,
        "count": mesh.triangles.len() * 3,
        "type": "SCALAR",
    }));

    // The bones: nodes in skeleton order, and the skin.
    let mut inverse_binds = Vec::with_capacity(bones.len() * 16);
    let mut nodes = Vec::with_capacity(bones.len() + 1);
    let mut scene_nodes = Vec::new();
    for (i, bone) in bones.iter().enumerate() {
        let Some(bind) = Rigid::from_mat4(&bone.bind_transform) else {
            return bad(format!("bone '{}': degenerate bind transform", bone.name));
        };
        let Some(rest) = Rigid::from_mat4(&bone.rest_local) else {
            return bad(format!("bone '{}': degenerate rest transform", bone.name));
        };
        inverse_binds.extend(bind.inverse().to_mat4().to_cols_array());
        let mut node = json!({
            "name": bone.name,
            "translation": f64_array(&rest.translation.to_array()),
            "rotation": f64_array(&rest.rotation.to_array()),
        });
        let children: Vec<usize> = model.skeleton.children(i).collect();
        if !children.is_empty() {
            node["children"] = json!(children);
        }
        nodes.push(node);
        if bone.parent.is_none() {
            scene_nodes.push(i);
        }
    }
    let mesh_node = bones.len();
    nodes.push(json!({"name": name, "mesh": 0, "skin": 0}));
    scene_nodes.push(mesh_node);
    let ibm_accessor = glb.f32_accessor(&inverse_binds, AccessorType::Mat4, None, false);
    let mut skin = json!({
        "name": name,
        "inverseBindMatrices": ibm_accessor,
        "joints": (0..bones.len()).collect::<Vec<_>>(),
    });
    if let [root] = scene_nodes[..scene_nodes.len() - 1] {
        skin["skeleton"] = json!(root);
    }

    // The animation: channels share their key times' accessor when the times are the same.
    let mut time_accessors: Vec<(Vec<f32>, usize)> = Vec::new();
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    let mut input = |glb: &mut GlbBuilder, times: Vec<f32>| {
        if let Some((_, a)) = time_accessors.iter().find(|(t, _)| *t == times) {
            return *a;
        }
        let a = glb.f32_accessor(&times, AccessorType::Scalar, None, true);
        time_accessors.push((times, a));
        a
    };
    for track in &animation.tracks {
        let paths = [
            (
                "translation",
                AccessorType::Vec3,
                track.translations.iter().map(|k| k.0).collect::<Vec<_>>(),
                track
                    .translations
                    .iter()
                    .flat_map(|k| k.1.to_array())
                    .collect::<Vec<_>>(),
            ),
            (
                "rotation",
                AccessorType::Vec4,
                track.rotations.iter().map(|k| k.0).collect(),
                track
                    .rotations
                    .iter()
                    .flat_map(|k| k.1.normalize().to_array())
                    .collect(),
            ),
        ];
        for (path, kind, times, values) in paths {
            if times.is_empty() {
                continue;
            }
            let time_accessor = input(&mut glb, times);
            let output = glb.f32_accessor(&values, kind, None, false);
            channels.push(json!({
                "sampler": samplers.len(),
                "target": {"node": track.bone, "path": path},
            }));
            samplers.push(json!({
                "input": time_accessor,
                "output": output,
                "interpolation": "LINEAR",
            }));
        }
    }

    let document = json!({
        "asset": {"version": "2.0", "generator": GENERATOR},
        "scene": 0,
        "scenes": [{"name": name, "nodes": scene_nodes}],
        "nodes": nodes,
        "skins": [skin],
        "meshes": [{
            "name": name,
            "primitives": [{
                "attributes": attributes,
                "indices": index_accessor,
                "material": 0,
                "mode": 4,
            }],
        }],
        "materials": [{
            "name": "default",
            "pbrMetallicRoughness": {
                "baseColorFactor": [0.8, 0.8, 0.8, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 0.7,
            },
        }],
        "animations": [{"name": animation.name, "samplers": samplers, "channels": channels}],
    });
    glb.finish(document).map_err(ModelError::Container)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// The angle (rad) between two rotations, accurate near 0 (unlike `acos` of their dot).
    fn angle(a: Quat, b: Quat) -> f32 {
        let r = a.conjugate() * b;
        2.0 * r.xyz().length().atan2(r.w.abs())
    }

    #[test]
    fn largest_influences_keep_four_and_sum_to_one() {
        let mut inf = [(0u32, 0.0f32); MAX_INFLUENCES];
        let listed = [
            (3, 0.1),
            (5, 0.4),
            (7, 0.05),
            (2, 0.3),
            (9, 0.2),
            (5, 0.1),
            (4, 0.2),
        ];
        inf[..listed.len()].copy_from_slice(&listed);
        let kept = largest_influences(&inf).unwrap();
        // Bone 5 twice (0.5), then 2 (0.3), then 4 and 9 (0.2, the lower index first).
        assert_eq!(kept.map(|k| k.0), [5, 2, 4, 9]);
        let total = 0.5 + 0.3 + 0.2 + 0.2;
        for (k, want) in kept.iter().zip([0.5, 0.3, 0.2, 0.2]) {
            assert!((k.1 - want / total).abs() < 1e-6, "{kept:?}");
        }
        assert_eq!(kept.iter().map(|k| k.1).sum::<f32>(), 1.0);
        assert!(largest_influences(&[(1, 0.0); MAX_INFLUENCES]).is_none());
        let mut one = [(0u32, 0.0f32); MAX_INFLUENCES];
        one[0] = (6, 0.25);
        assert_eq!(
            largest_influences(&one),
            Some([(6, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)])
        );
    }

    /// Two root bones (no single skeleton root) and a vertex with 6 influences: the file
    /// loads back with both roots, the 4 largest weights renormalised, and the keys.
    #[test]
    fn two_roots_and_many_influences_load_back() {
        use crate::gltf_loader::{GltfOptions, load_gltf_slice};
        use crate::model::{Bone, SkinnedMesh};
        let bone = |name: &str, parent, head: Vec3| Bone {
            name: name.into(),
            parent,
            bind_transform: Mat4::from_translation(head),
            rest_local: Mat4::from_translation(head),
        };
        let mut bones = vec![bone("a", None, Vec3::ZERO), bone("b", None, Vec3::X)];
        for k in 0..4 {
            bones.push(bone(&format!("c{k}"), Some(0), Vec3::Y));
        }
        let mut many = [(0u32, 0.0f32); MAX_INFLUENCES];
        many[..6].copy_from_slice(&[(0, 0.3), (1, 0.1), (2, 0.25), (3, 0.05), (4, 0.2), (5, 0.1)]);
        let mut one = [(0u32, 0.0f32); MAX_INFLUENCES];
        one[0] = (1, 2.0);
        let model = SkinnedModel {
            source: "/some/where/pair.obj".into(),
            skeleton: Skeleton { bones },
            mesh: SkinnedMesh {
                positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
                normals: vec![Vec3::Z; 3],
                influences: vec![many, one, one],
                triangles: vec![[0, 1, 2]],
            },
            animations: vec![],
        };
        let mut clip = BakedClip::new("pair");
        for k in 0..3 {
            let lift = Mat4::from_translation(Vec3::new(0.0, 0.1 * k as f32, 0.0));
            let frame: Vec<Mat4> = model
                .skeleton
                .bones
                .iter()
                .map(|b| lift * b.bind_transform)
                .collect();
            clip.push_frame(k as f32 * 0.5, &frame);
        }
        let bytes = write_glb(&model, &clip).unwrap();
        let loaded = load_gltf_slice(&bytes, "pair.glb", &GltfOptions::default()).unwrap();
        let parents: Vec<Option<usize>> = loaded.skeleton.bones.iter().map(|b| b.parent).collect();
        assert_eq!(
            parents,
            vec![None, None, Some(0), Some(0), Some(0), Some(0)]
        );
        assert_eq!(loaded.mesh.normals, model.mesh.normals);
        let mut kept: Vec<(u32, f32)> = loaded.mesh.influences[0]
            .iter()
            .copied()
            .filter(|i| i.1 > 0.0)
            .collect();
        kept.sort_by_key(|i| i.0);
        let total = 0.3 + 0.25 + 0.2 + 0.1;
        let want = [
            (0, 0.3 / total),
            (1, 0.1 / total),
            (2, 0.25 / total),
            (4, 0.2 / total),
        ];
        assert_eq!(kept.len(), 4, "{kept:?}");
        for (got, want) in kept.iter().zip(want) {
            assert_eq!(got.0, want.0);
            assert!((got.1 - want.1).abs() < 1e-6, "{kept:?}");
        }
        assert_eq!(loaded.mesh.influences[1][0], (1, 1.0));
        let animation = &loaded.animations[0];
        let b = &animation.tracks[1];
        assert_eq!(b.translations[2], (1.0, Vec3::new(1.0, 0.2, 0.0)));
        // The file names come from the source's stem, not its folder.
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("\"name\":\"pair\"") && !text.contains("some/where"));
    }

    #[test]
    fn local_keys_are_parent_relative_and_on_one_hemisphere() {
        use crate::model::Bone;
        let bone = |name: &str, parent| Bone {
            name: name.into(),
            parent,
            bind_transform: Mat4::IDENTITY,
            rest_local: Mat4::IDENTITY,
        };
        let skeleton = Skeleton {
            bones: vec![bone("a", None), bone("b", Some(0))],
        };
        let mut clip = BakedClip::new("spin");
        // The root turns about Y by 5.6 rad; the child sits 1 m along the root's X,
        // turned 0.3 rad about Z, and is scaled 2x (the scale must not reach the keys).
        for k in 0..8 {
            let angle = 0.8 * k as f32;
            let root = Mat4::from_rotation_translation(Quat::from_rotation_y(angle), Vec3::Y);
            let child = root
                * Mat4::from_scale_rotation_translation(
                    Vec3::splat(2.0),
                    Quat::from_rotation_z(0.3),
                    Vec3::X,
                );
            clip.push_frame(k as f32 / 60.0, &[root, child]);
        }
        let animation = clip.to_animation(&skeleton).unwrap();
        let (root, child) = (&animation.tracks[0], &animation.tracks[1]);
        for k in 0..8 {
            let want = Quat::from_rotation_y(0.8 * k as f32);
            assert!(angle(root.rotations[k].1, want) < 1e-5);
            assert!((root.translations[k].1 - Vec3::Y).length() < 1e-6);
            assert!(angle(child.rotations[k].1, Quat::from_rotation_z(0.3)) < 1e-5);
            assert!((child.translations[k].1 - Vec3::X).length() < 1e-5);
        }
        // The quaternions read straight off the matrices change hemisphere on the way (so
        // this clip tests the fix); the keys do not.
        let raw: Vec<Quat> = (0..8)
            .map(|k| Quat::from_mat4(&clip.bone_to_world[k][0]))
            .collect();
        assert!(raw.windows(2).any(|w| w[0].dot(w[1]) < 0.0));
        for w in root.rotations.windows(2) {
            assert!(w[0].1.dot(w[1].1) >= 0.0);
        }
        assert!((animation.duration - 7.0 / 60.0).abs() < 1e-7);
    }
}
