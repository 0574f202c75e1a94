//! glTF 2.0 loading: a `.gltf` or `.glb` file (or bytes in memory) to a [`SkinnedModel`] in
//! metres, Y up, in the bind pose given by the skin's inverse bind matrices.
//!
//! This module owns the reading of one skin of a glTF document: its joints (the bones), the
//! meshes it deforms (the skinned mesh, merged), and the animation channels that drive its
//! joints. The container and JSON are parsed by the `gltf` crate; buffers are fetched through
//! its import machinery (`gltf::buffer::Data`), but images are never decoded (textures play no
//! part in a rig, and a missing or odd texture must not stop one). Accessors are read by our
//! own bounds-checked reader, so that a malformed file gives a [`RigError`] and never a panic.
//!
//! # What the loader does, step by step
//!
//! 1. **Skin.** [`GltfOptions::skin`] names it; otherwise the skin of the mesh named by
//!    [`GltfOptions::mesh`]; otherwise the skin with the most joints (the first on a tie).
//! 2. **Bones.** Every joint of the skin is a bone. Its parent is the nearest ancestor *node*
//!    that is also a joint of the skin (roots: `None`). Bones are ordered parents first: the
//!    skin's joint order, except that a joint whose parent has not been placed yet is
//!    preceded by its unplaced ancestors (root first). A bone's name is its node's name, or
//!    `joint_<i>` (`i`: the joint's index in the skin) for an unnamed node; a name already
//!    taken gets the suffix `_2`, `_3`, ... (the first bone in bone order keeps the plain
//!    name).
//! 3. **Model space.** The skinned vertex positions live in the skin's bind space, which the
//!    skeleton's wrapper nodes (a `Z_UP` root, a centimetre scale node) take to the scene.
//!    Let `P` be the global transform of the parent node of the first root joint in bone
//!    order (identity if that joint is a scene root; further roots are taken to share its
//!    space, as they do in exported files). Then
//!    - vertex positions are `P * position`, normals `inverse(transpose(P3)) * normal`
//!      normalized (`P3`: the linear part of `P`);
//!    - a bone's bind transform is `P * inverse(IBM_j)`, **with the scale removed**: its
//!      translation (the head) is kept as it is, its linear part is replaced by the nearest
//!      rotation (Gram-Schmidt of its columns, right-handed; a mirrored frame loses its
//!      mirror). glTF units are metres, so a wrapper scale of 0.01 around a centimetre model
//!      gives metres here; a scale baked into the inverse bind matrices changes nothing but
//!      the (discarded) scale of the bone frames.
//! 4. **Rest pose.** `rest_local` is the joint node's transform relative to its parent *bone*
//!    in the scene's rest pose (node TRS or matrix, composed through any non-joint nodes in
//!    between), with the same scale removal: with `F(n)` the rigid part (translation,
//!    nearest rotation) of node `n`'s global transform, a root's `rest_local` is `F(n)` (it is
//!    relative to model space) and a child's is `inverse(F(parent)) * F(n)`. Translations are
//!    therefore in metres even under a scaled wrapper.
//! 5. **Animations.** For every animation, each channel that targets a joint node gives that
//!    bone rotation and translation keys (scale and morph-weight channels are ignored; a
//!    second channel for the same bone and property is ignored too; channels on non-joint
//!    nodes, including wrappers, are ignored). The interpolation is taken as linear: for
//!    `STEP` the key values are kept as they are, for `CUBICSPLINE` the values are kept and the
//!    tangents dropped. Keys are converted like `rest_local`: a key `(t, r)` of node `n`
//!    under direct parent node `q` becomes the translation `inverse(F(parent bone)) * G(q) * t`
//!    and the rotation `rot(F(parent bone))^-1 * rot(G(q)) * r` (`G`: global rest transform),
//!    so keys are relative to the parent bone's frame and in metres; a bone with no key for a
//!    property keeps its `rest_local` one. `duration` is the largest key time of the
//!    animation's channels on joints (scale channels included).
//! 6. **Mesh.** Every primitive of the chosen meshes (each mesh once, however many nodes
//!    instance it; the mesh node's own transform is ignored, as glTF skinning prescribes) is
//!    merged. `TRIANGLES` primitives are read as they are, `TRIANGLE_STRIP` and
//!    `TRIANGLE_FAN` are unrolled to triangles, points and lines are skipped (an error if no
//!    triangle is left). Influences come from `JOINTS_0`/`WEIGHTS_0` and, when present,
//!    `JOINTS_1`/`WEIGHTS_1` (up to 8): zero weights are dropped, the same joint listed twice
//!    in a vertex is merged (weights added), nothing is normalized; joint indices (into the
//!    skin's joint list) become bone indices. Weights must be finite and non-negative, a
//!    weighted joint index must exist in the skin (a zero-weight slot may hold any index),
//!    and every vertex needs one non-zero weight. Normals are kept only if every primitive has
//!    them and all are finite and non-zero; otherwise the mesh has no normals.
//! 7. **Target height.** With [`GltfOptions::target_height`], the model is scaled uniformly
//!    about the model origin so that the Y extent of its vertices is that height: positions,
//!    bind and rest translations and animation translations are multiplied by the same factor.
//!
//! Errors are [`RigError::Io`] (the file cannot be read), [`RigError::Gltf`] (not glTF,
//! truncated, JSON or validation errors, a buffer that cannot be fetched) and
//! [`RigError::InvalidModel`] (readable, but no usable skin: no skin, no skinned mesh, NaN
//! data, all-zero weights, joint index out of range, a cycle in the node hierarchy...);
//! an invalid [`GltfOptions::target_height`] is [`RigError::InvalidSettings`].

use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Quat, Vec3, Vec4};
use gltf::accessor::{DataType, Dimensions};
use gltf::animation::{Interpolation, Property};
use gltf::mesh::{Mode, Semantic};

use crate::error::RigError;
use crate::model::{
    Animation, Bone, BoneTrack, MAX_BONES, MAX_INFLUENCES, MAX_VERTICES, Skeleton, SkinnedMesh,
    SkinnedModel,
};
use crate::rigid::{Rigid, nearest_rotation};

/// What to load from a glTF file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GltfOptions {
    /// The skin to load, by name. Default: the skin of [`mesh`](Self::mesh) when that is
    /// given, otherwise the skin with the most joints (the first on a tie).
    pub skin: Option<String>,
    /// The skinned mesh(es) to load, by mesh name or by the name of a node that instances a
    /// mesh (every match is merged). Default: every mesh skinned by the chosen skin, merged.
    pub mesh: Option<String>,
    /// Scale the model uniformly so that its bind-pose height (the Y extent of the skinned
    /// vertices) is this (m). For models in arbitrary units, such as the Fox. Default: keep
    /// the file's size (glTF units are metres).
    pub target_height: Option<f32>,
}

/// Loads a skinned model from a `.gltf` (with embedded or external buffers) or `.glb` file.
///
/// See the [module documentation](self) for what is read and how it is converted.
///
/// ```no_run
/// use marionette_rig::gltf_loader::{GltfOptions, load_gltf};
/// use std::path::Path;
///
/// let options = GltfOptions { target_height: Some(0.8), ..Default::default() };
/// let fox = load_gltf(Path::new("Fox.glb"), &options)?;
/// println!("{} bones, {} vertices", fox.skeleton.bones.len(), fox.mesh.positions.len());
/// # Ok::<(), marionette_rig::RigError>(())
/// ```
pub fn load_gltf(path: &Path, options: &GltfOptions) -> Result<SkinnedModel, RigError> {
    let bytes = std::fs::read(path).map_err(|source| RigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // External buffers are resolved next to the file, as glTF prescribes.
    let base = path.parent().unwrap_or_else(|| Path::new(""));
    load_bytes(&bytes, path.to_path_buf(), Some(base), options)
}

/// Loads a skinned model from the bytes of a `.gltf` or `.glb` file held in memory. `name`
/// identifies the model in errors and in [`SkinnedModel::source`].
///
/// Buffers must be embedded (GLB binary chunk or `data:` URIs): with no folder to resolve
/// them in, a buffer that refers to an external file is an error.
///
/// ```no_run
/// use marionette_rig::gltf_loader::{GltfOptions, load_gltf_slice};
///
/// let bytes = std::fs::read("CesiumMan.glb").unwrap();
/// let man = load_gltf_slice(&bytes, "CesiumMan", &GltfOptions::default())?;
/// assert_eq!(man.skeleton.bones.len(), 19);
/// # Ok::<(), marionette_rig::RigError>(())
/// ```
pub fn load_gltf_slice(
    bytes: &[u8],
    name: &str,
    options: &GltfOptions,
) -> Result<SkinnedModel, RigError> {
    load_bytes(bytes, PathBuf::from(name), None, options)
}

fn gltf_error(path: &Path, message: impl Into<String>) -> RigError {
    RigError::Gltf {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Checks a GLB header before the `gltf` crate sees it: it subtracts the header size from
/// the declared length unchecked, so a declared length below 12 would overflow.
fn check_glb_header(bytes: &[u8], path: &Path) -> Result<(), RigError> {
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    if bytes.len() < 20 {
        return Err(gltf_error(
            path,
            format!(
                "GLB file of {} bytes is truncated: the header and first chunk header need 20",
                bytes.len()
            ),
        ));
    }
    let word = |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let version = word(4);
    if version != 2 {
        return Err(gltf_error(
            path,
            format!("GLB version {version} is not supported (only glTF 2.0)"),
        ));
    }
    let declared = word(8) as usize;
    if declared < 20 {
        return Err(gltf_error(
            path,
            format!(
                "GLB header declares a total length of {declared} bytes, less than its headers"
            ),
        ));
    }
    if declared > bytes.len() {
        return Err(gltf_error(
            path,
            format!(
                "GLB header declares {declared} bytes but only {} are present (truncated file?)",
                bytes.len()
            ),
        ));
    }
    Ok(())
}

/// Whether `uri`, percent-decoded, is valid UTF-8 (the `gltf` crate unwraps that decoding
/// for relative URIs, so an invalid one must be refused before it gets there).
fn percent_decodes_to_utf8(uri: &str) -> bool {
    let raw = uri.as_bytes();
    let mut out = Vec::with_capacity(raw.len());
    let mut i = 0;
    while i < raw.len() {
        if raw[i] == b'%' && i + 2 < raw.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(raw[i + 1]), hex(raw[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(raw[i]);
        i += 1;
    }
    String::from_utf8(out).is_ok()
}

fn load_buffers(
    document: &gltf::Document,
    mut blob: Option<Vec<u8>>,
    base: Option<&Path>,
    path: &Path,
) -> Result<Vec<Vec<u8>>, RigError> {
    let mut buffers = Vec::new();
    for buffer in document.buffers() {
        let i = buffer.index();
        let source = buffer.source();
        let described = match source {
            gltf::buffer::Source::Bin => {
                if blob.is_none() {
                    return Err(gltf_error(
                        path,
                        format!("buffer {i} refers to the GLB binary chunk, which is missing"),
                    ));
                }
                "the GLB binary chunk".to_string()
            }
            gltf::buffer::Source::Uri(uri) => {
                let is_data = uri.starts_with("data:");
                if !is_data && base.is_none() {
                    return Err(gltf_error(
                        path,
                        format!(
                            "buffer {i} refers to the external file '{uri}': bytes loaded from \
                             memory must embed their buffers (load from a path instead)"
                        ),
                    ));
                }
                if !is_data && !uri.contains(':') && !percent_decodes_to_utf8(uri) {
                    return Err(gltf_error(
                        path,
                        format!("buffer {i}: URI '{uri}' is not valid percent-encoded UTF-8"),
                    ));
                }
                if is_data {
                    format!("buffer {i} (data URI)")
                } else {
                    let shown = base
                        .map(|b| b.join(uri))
                        .unwrap_or_else(|| PathBuf::from(uri));
                    format!("buffer {i} ('{}')", shown.display())
                }
            }
        };
        let data = gltf::buffer::Data::from_source_and_blob(source, base, &mut blob)
            .map_err(|e| gltf_error(path, format!("cannot read {described}: {e}")))?;
        if data.0.len() < buffer.length() {
            return Err(gltf_error(
                path,
                format!(
                    "{described} holds {} bytes, but the document declares {}",
                    data.0.len(),
                    buffer.length()
                ),
            ));
        }
        buffers.push(data.0);
    }
    Ok(buffers)
}

/// What the `gltf` crate's own validation indexes without a bounds check (found by fuzzing,
/// gltf-json 1.4.1): a primitive's `POSITION` accessor. Checked here first, so such a file is
/// an error instead of a panic.
fn check_before_validation(root: &gltf::json::Root, path: &Path) -> Result<(), RigError> {
    use gltf::json::validation::Checked;
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            let positions = primitive
                .attributes
                .get(&Checked::Valid(gltf::json::mesh::Semantic::Positions));
            if let Some(index) = positions
                && index.value() >= root.accessors.len()
            {
                return Err(gltf_error(
                    path,
                    format!(
                        "mesh {m} primitive {p}: POSITION accessor {} does not exist ({} accessors)",
                        index.value(),
                        root.accessors.len()
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn load_bytes(
    bytes: &[u8],
    path: PathBuf,
    base: Option<&Path>,
    options: &GltfOptions,
) -> Result<SkinnedModel, RigError> {
    check_glb_header(bytes, &path)?;
    let parse_error = |e: gltf::Error| {
        let kind = match e {
            gltf::Error::Binary(_) => "GLB container error",
            gltf::Error::Deserialize(_) => "JSON error",
            gltf::Error::Validation(_) => "invalid document",
            _ => "cannot parse",
        };
        gltf_error(&path, format!("{kind}: {e}"))
    };
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(parse_error)?;
    check_before_validation(document.as_json(), &path)?;
    let document = gltf::Document::from_json(document.into_json()).map_err(parse_error)?;
    let buffers = load_buffers(&document, blob, base, &path)?;
    let loader = Loader {
        path,
        document: &document,
        buffers: &buffers,
    };
    loader.load(options)
}

/// Most components an accessor without a buffer view (zeros plus sparse values) may have.
const MAX_VIEWLESS_COMPONENTS: usize = 1 << 26;

/// The accessor element kinds we accept for one attribute.
struct Expect {
    dims: Dimensions,
    types: &'static [DataType],
    /// Integer components are normalized to [0, 1] (unsigned) or [-1, 1] (signed).
    normalize_ints: bool,
}

const FLOAT_ONLY: &[DataType] = &[DataType::F32];
const INDEX_TYPES: &[DataType] = &[DataType::U8, DataType::U16, DataType::U32];
const JOINT_TYPES: &[DataType] = &[DataType::U8, DataType::U16];
const WEIGHT_TYPES: &[DataType] = &[DataType::F32, DataType::U8, DataType::U16];
const ROTATION_TYPES: &[DataType] = &[
    DataType::F32,
    DataType::I8,
    DataType::U8,
    DataType::I16,
    DataType::U16,
];

fn dims_name(d: Dimensions) -> &'static str {
    match d {
        Dimensions::Scalar => "SCALAR",
        Dimensions::Vec2 => "VEC2",
        Dimensions::Vec3 => "VEC3",
        Dimensions::Vec4 => "VEC4",
        Dimensions::Mat2 => "MAT2",
        Dimensions::Mat3 => "MAT3",
        Dimensions::Mat4 => "MAT4",
    }
}

/// One component at `bytes[at..]` (little-endian), as f64 (exact for every glTF type).
fn component(bytes: &[u8], at: usize, ty: DataType, normalize: bool) -> f64 {
    let b = |k: usize| bytes[at + k];
    let raw = match ty {
        DataType::I8 => f64::from(b(0) as i8),
        DataType::U8 => f64::from(b(0)),
        DataType::I16 => f64::from(i16::from_le_bytes([b(0), b(1)])),
        DataType::U16 => f64::from(u16::from_le_bytes([b(0), b(1)])),
        DataType::U32 => f64::from(u32::from_le_bytes([b(0), b(1), b(2), b(3)])),
        DataType::F32 => f64::from(f32::from_le_bytes([b(0), b(1), b(2), b(3)])),
    };
    if !normalize {
        return raw;
    }
    // glTF's normalized-integer conventions.
    match ty {
        DataType::I8 => (raw / 127.0).max(-1.0),
        DataType::U8 => raw / 255.0,
        DataType::I16 => (raw / 32767.0).max(-1.0),
        DataType::U16 => raw / 65535.0,
        DataType::U32 | DataType::F32 => raw,
    }
}

/// The loader's state: the document, its buffers and where it came from.
struct Loader<'a> {
    path: PathBuf,
    document: &'a gltf::Document,
    buffers: &'a [Vec<u8>],
}

/// The node hierarchy in the scene's rest pose.
struct Hierarchy {
    parent: Vec<Option<usize>>,
    global: Vec<Mat4>,
}

/// The chosen skin's joints, as bones.
struct Joints {
    /// Node index of each joint (skin order).
    nodes: Vec<usize>,
    /// Bone order: joint indices, parents first.
    order: Vec<usize>,
    /// Joint index -> bone index.
    bone_of_joint: Vec<usize>,
    /// Joint index -> parent joint index.
    parent_joint: Vec<Option<usize>>,
}

impl Loader<'_> {
    fn err(&self, message: impl Into<String>) -> RigError {
        RigError::model(&self.path, message)
    }

    /// Reads an accessor as `count` elements of `n` components each (flattened), after
    /// checking its type and that every byte it needs lies inside its buffer.
    fn read(
        &self,
        accessor: &gltf::Accessor,
        what: &str,
        expect: &Expect,
    ) -> Result<Vec<f64>, RigError> {
        let index = accessor.index();
        let dims = accessor.dimensions();
        let ty = accessor.data_type();
        if dims != expect.dims || !expect.types.contains(&ty) {
            return Err(self.err(format!(
                "{what}: accessor {index} is {} of {ty:?}, expected {} of {:?}",
                dims_name(dims),
                dims_name(expect.dims),
                expect.types
            )));
        }
        let n = dims.multiplicity();
        let size = ty.size();
        let count = accessor.count();
        let overflow = || self.err(format!("{what}: accessor {index} is too large"));
        let total = count.checked_mul(n).ok_or_else(overflow)?;
        let normalize = expect.normalize_ints && ty != DataType::F32;
        if count == 0 {
            return Ok(Vec::new());
        }
        // Check the bytes before allocating anything `count` long.
        let dense = match accessor.view() {
            Some(view) => {
                let elem = n * size;
                let stride = view.stride().unwrap_or(elem);
                if stride < elem {
                    return Err(self.err(format!(
                        "{what}: accessor {index}: buffer view {} has a stride of {stride} bytes, \
                         less than the {elem}-byte element",
                        view.index()
                    )));
                }
                let bytes = self.view_bytes(&view, what)?;
                let end = (count - 1)
                    .checked_mul(stride)
                    .and_then(|x| x.checked_add(accessor.offset()))
                    .and_then(|x| x.checked_add(elem))
                    .ok_or_else(overflow)?;
                if end > bytes.len() {
                    return Err(self.err(format!(
                        "{what}: accessor {index} needs {end} bytes of buffer view {}, which has {}",
                        view.index(),
                        bytes.len()
                    )));
                }
                Some((bytes, stride))
            }
            None => {
                // All zeros but for sparse substitutions: no bytes bound the count.
                if total > MAX_VIEWLESS_COMPONENTS {
                    return Err(overflow());
                }
                None
            }
        };
        let mut out = vec![0.0f64; total];
        if let Some((bytes, stride)) = dense {
            for i in 0..count {
                let at = accessor.offset() + i * stride;
                for c in 0..n {
                    out[i * n + c] = component(bytes, at + c * size, ty, normalize);
                }
            }
        }
        if let Some(sparse) = accessor.sparse() {
            let k = sparse.count();
            let indices = sparse.indices();
            let values = sparse.values();
            let index_ty = match indices.index_type() {
                gltf::accessor::sparse::IndexType::U8 => DataType::U8,
                gltf::accessor::sparse::IndexType::U16 => DataType::U16,
                gltf::accessor::sparse::IndexType::U32 => DataType::U32,
            };
            let index_bytes = self.view_bytes(&indices.view(), what)?;
            let value_bytes = self.view_bytes(&values.view(), what)?;
            let index_end = k
                .checked_mul(index_ty.size())
                .and_then(|x| x.checked_add(indices.offset()))
                .ok_or_else(overflow)?;
            let value_end = k
                .checked_mul(n * size)
                .and_then(|x| x.checked_add(values.offset()))
                .ok_or_else(overflow)?;
            if index_end > index_bytes.len() || value_end > value_bytes.len() {
                return Err(self.err(format!(
                    "{what}: sparse accessor {index} reaches past its buffer views"
                )));
            }
            for s in 0..k {
                let target = component(
                    index_bytes,
                    indices.offset() + s * index_ty.size(),
                    index_ty,
                    false,
                ) as usize;
                if target >= count {
                    return Err(self.err(format!(
                        "{what}: sparse accessor {index} substitutes element {target}, but it has {count}"
                    )));
                }
                let at = values.offset() + s * n * size;
                for c in 0..n {
                    out[target * n + c] = component(value_bytes, at + c * size, ty, normalize);
                }
            }
        }
        Ok(out)
    }

    fn view_bytes(&self, view: &gltf::buffer::View, what: &str) -> Result<&[u8], RigError> {
        let buffer = &self.buffers[view.buffer().index()];
        view.offset()
            .checked_add(view.length())
            .and_then(|end| buffer.get(view.offset()..end))
            .ok_or_else(|| {
                self.err(format!(
                    "{what}: buffer view {} reaches past the end of buffer {} ({} bytes)",
                    view.index(),
                    view.buffer().index(),
                    buffer.len()
                ))
            })
    }

    fn node_label(&self, i: usize) -> String {
        match self.document.nodes().nth(i).and_then(|n| n.name()) {
            Some(name) => format!("node {i} ('{name}')"),
            None => format!("node {i}"),
        }
    }

    fn hierarchy(&self) -> Result<Hierarchy, RigError> {
        let n = self.document.nodes().len();
        let mut parent: Vec<Option<usize>> = vec![None; n];
        for node in self.document.nodes() {
            for child in node.children() {
                let c = child.index();
                if let Some(p) = parent[c]
                    && p != node.index()
                {
                    return Err(self.err(format!(
                        "{} is a child of both node {p} and node {}: the node hierarchy must be a tree",
                        self.node_label(c),
                        node.index()
                    )));
                }
                parent[c] = Some(node.index());
            }
        }
        // Depth by walking up; more than n steps means the walk went round a cycle.
        let mut depth = vec![0usize; n];
        for (i, d) in depth.iter_mut().enumerate() {
            let mut at = i;
            let mut steps = 0;
            while let Some(p) = parent[at] {
                steps += 1;
                if steps > n {
                    return Err(self.err(format!(
                        "the node hierarchy has a cycle through {}",
                        self.node_label(i)
                    )));
                }
                at = p;
            }
            *d = steps;
        }
        let mut by_depth: Vec<usize> = (0..n).collect();
        by_depth.sort_by_key(|&i| depth[i]);
        let nodes: Vec<gltf::Node> = self.document.nodes().collect();
        let mut global = vec![Mat4::IDENTITY; n];
        for i in by_depth {
            let local = Mat4::from_cols_array_2d(&nodes[i].transform().matrix());
            global[i] = match parent[i] {
                Some(p) => global[p] * local,
                None => local,
            };
        }
        Ok(Hierarchy { parent, global })
    }

    fn choose_skin(&self, options: &GltfOptions) -> Result<gltf::Skin<'_>, RigError> {
        let skins: Vec<gltf::Skin> = self.document.skins().collect();
        if skins.is_empty() {
            return Err(self.err("no skin in the file: it is not a skinned model"));
        }
        let skin_label = |s: &gltf::Skin| match s.name() {
            Some(name) => format!("'{name}'"),
            None => format!("#{} (unnamed)", s.index()),
        };
        if let Some(name) = &options.skin {
            return skins
                .iter()
                .find(|s| s.name() == Some(name.as_str()))
                .cloned()
                .ok_or_else(|| {
                    let known: Vec<String> = skins.iter().map(skin_label).collect();
                    self.err(format!(
                        "no skin named '{name}' (skins: {})",
                        known.join(", ")
                    ))
                });
        }
        if let Some(name) = &options.mesh {
            let meshes = self.meshes_named(name)?;
            let skinned = self
                .document
                .nodes()
                .filter(|n| n.mesh().is_some_and(|m| meshes.contains(&m.index())))
                .find_map(|n| n.skin());
            return skinned.ok_or_else(|| {
                self.err(format!(
                    "mesh '{name}' has no skin: no node instances it with a skin"
                ))
            });
        }
        let mut best = skins[0].clone();
        for s in &skins[1..] {
            if s.joints().len() > best.joints().len() {
                best = s.clone();
            }
        }
        Ok(best)
    }

    /// Mesh indices matching `name` (mesh name, or name of a node instancing the mesh).
    fn meshes_named(&self, name: &str) -> Result<Vec<usize>, RigError> {
        let mut found: Vec<usize> = self
            .document
            .meshes()
            .filter(|m| m.name() == Some(name))
            .map(|m| m.index())
            .collect();
        found.extend(
            self.document
                .nodes()
                .filter(|n| n.name() == Some(name))
                .filter_map(|n| n.mesh().map(|m| m.index())),
        );
        found.sort_unstable();
        found.dedup();
        if found.is_empty() {
            let known: Vec<String> = self
                .document
                .meshes()
                .map(|m| match m.name() {
                    Some(n) => format!("'{n}'"),
                    None => format!("#{} (unnamed)", m.index()),
                })
                .collect();
            return Err(self.err(format!(
                "no mesh named '{name}' (meshes: {})",
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            )));
        }
        Ok(found)
    }

    fn skin_label(skin: &gltf::Skin) -> String {
        match skin.name() {
            Some(name) => format!("skin '{name}'"),
            None => format!("skin #{}", skin.index()),
        }
    }

    fn choose_meshes(
        &self,
        skin: &gltf::Skin,
        options: &GltfOptions,
    ) -> Result<Vec<usize>, RigError> {
        let with_skin = |m: usize| {
            self.document.nodes().any(|n| {
                n.mesh().is_some_and(|x| x.index() == m)
                    && n.skin().is_some_and(|s| s.index() == skin.index())
            })
        };
        if let Some(name) = &options.mesh {
            let meshes = self.meshes_named(name)?;
            let any_skin = meshes.iter().any(|&m| {
                self.document
                    .nodes()
                    .any(|n| n.mesh().is_some_and(|x| x.index() == m) && n.skin().is_some())
            });
            if !any_skin {
                return Err(self.err(format!(
                    "mesh '{name}' has no skin: no node instances it with a skin"
                )));
            }
            let chosen: Vec<usize> = meshes.into_iter().filter(|&m| with_skin(m)).collect();
            if chosen.is_empty() {
                return Err(self.err(format!(
                    "mesh '{name}' is not skinned by {}",
                    Self::skin_label(skin)
                )));
            }
            return Ok(chosen);
        }
        let chosen: Vec<usize> = self
            .document
            .meshes()
            .map(|m| m.index())
            .filter(|&m| with_skin(m))
            .collect();
        if chosen.is_empty() {
            return Err(self.err(format!(
                "no skinned mesh uses {}: no node instances a mesh with it",
                Self::skin_label(skin)
            )));
        }
        Ok(chosen)
    }

    fn joints(&self, skin: &gltf::Skin, hierarchy: &Hierarchy) -> Result<Joints, RigError> {
        RigError::check_size(&self.path, "bones", skin.joints().len(), MAX_BONES)?;
        let nodes: Vec<usize> = skin.joints().map(|n| n.index()).collect();
        let label = Self::skin_label(skin);
        if nodes.is_empty() {
            return Err(self.err(format!("{label} has no joints")));
        }
        let node_count = self.document.nodes().len();
        let mut joint_of_node: Vec<Option<usize>> = vec![None; node_count];
        for (j, &n) in nodes.iter().enumerate() {
            if let Some(first) = joint_of_node[n] {
                return Err(self.err(format!(
                    "{label} lists {} twice (joints {first} and {j})",
                    self.node_label(n)
                )));
            }
            joint_of_node[n] = Some(j);
        }
        let parent_joint: Vec<Option<usize>> = nodes
            .iter()
            .map(|&n| {
                let mut at = hierarchy.parent[n];
                while let Some(p) = at {
                    if let Some(j) = joint_of_node[p] {
                        return Some(j);
                    }
                    at = hierarchy.parent[p];
                }
                None
            })
            .collect();
        // Parents first, keeping the skin order otherwise. The hierarchy is acyclic, so
        // every upward chain ends.
        let mut emitted = vec![false; nodes.len()];
        let mut order = Vec::with_capacity(nodes.len());
        for j in 0..nodes.len() {
            let mut chain = Vec::new();
            let mut at = Some(j);
            while let Some(k) = at {
                if emitted[k] {
                    break;
                }
                chain.push(k);
                at = parent_joint[k];
            }
            for &k in chain.iter().rev() {
                emitted[k] = true;
                order.push(k);
            }
        }
        let mut bone_of_joint = vec![0; nodes.len()];
        for (b, &j) in order.iter().enumerate() {
            bone_of_joint[j] = b;
        }
        Ok(Joints {
            nodes,
            order,
            bone_of_joint,
            parent_joint,
        })
    }

    fn inverse_bind_matrices(
        &self,
        skin: &gltf::Skin,
        joint_count: usize,
    ) -> Result<Vec<Mat4>, RigError> {
        let label = Self::skin_label(skin);
        let Some(accessor) = skin.inverse_bind_matrices() else {
            // glTF: without the accessor every inverse bind matrix is the identity.
            return Ok(vec![Mat4::IDENTITY; joint_count]);
        };
        let what = format!("{label}: inverse bind matrices");
        let data = self.read(
            &accessor,
            &what,
            &Expect {
                dims: Dimensions::Mat4,
                types: FLOAT_ONLY,
                normalize_ints: false,
            },
        )?;
        if data.len() / 16 < joint_count {
            return Err(self.err(format!(
                "{what}: {} matrices for {joint_count} joints",
                data.len() / 16
            )));
        }
        let mut out = Vec::with_capacity(joint_count);
        for j in 0..joint_count {
            let mut cols = [0.0f32; 16];
            for (c, v) in cols.iter_mut().enumerate() {
                *v = data[j * 16 + c] as f32;
            }
            let m = Mat4::from_cols_array(&cols);
            if !m.is_finite() {
                return Err(self.err(format!(
                    "{what}: the matrix of joint {j} is not finite (NaN or infinite)"
                )));
            }
            let det = m.determinant();
            if !(det.abs() > 1e-12) || !det.is_finite() {
                return Err(self.err(format!(
                    "{what}: the matrix of joint {j} is singular (determinant {det})"
                )));
            }
            out.push(m);
        }
        Ok(out)
    }

    fn load(&self, options: &GltfOptions) -> Result<SkinnedModel, RigError> {
        if let Some(h) = options.target_height
            && !(h.is_finite() && h > 0.0)
        {
            return Err(RigError::settings(
                &self.path,
                format!("target_height must be finite and positive, got {h}"),
            ));
        }
        let hierarchy = self.hierarchy()?;
        let skin = self.choose_skin(options)?;
        let meshes = self.choose_meshes(&skin, options)?;
        let joints = self.joints(&skin, &hierarchy)?;
        let ibms = self.inverse_bind_matrices(&skin, joints.nodes.len())?;

        // P: the global transform of the parent node of the first root joint.
        let first_root = joints.order[0];
        let p_model = hierarchy.parent[joints.nodes[first_root]]
            .map(|p| hierarchy.global[p])
            .unwrap_or(Mat4::IDENTITY);
        if !p_model.is_finite() || !(p_model.determinant().abs() > 1e-12) {
            return Err(self.err(format!(
                "the transform of the skeleton's parent node ({}) is singular or not finite",
                hierarchy.parent[joints.nodes[first_root]]
                    .map(|p| self.node_label(p))
                    .unwrap_or_default()
            )));
        }

        let skeleton = self.skeleton(&skin, &joints, &ibms, &hierarchy, p_model)?;
        let mesh = self.mesh(&meshes, &joints, p_model)?;
        let animations = self.animations(&joints, &hierarchy)?;
        let mut model = SkinnedModel {
            source: self.path.display().to_string(),
            skeleton,
            mesh,
            animations,
        };
        if let Some(target) = options.target_height {
            let (lo, hi) = model
                .mesh
                .positions
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.y), hi.max(p.y))
                });
            let height = hi - lo;
            if !(height > 0.0) || !height.is_finite() {
                return Err(self.err(format!(
                    "cannot scale to a target height: the model's height is {height}"
                )));
            }
            scale_model(&mut model, target / height);
        }
        Ok(model)
    }

    fn skeleton(
        &self,
        skin: &gltf::Skin,
        joints: &Joints,
        ibms: &[Mat4],
        hierarchy: &Hierarchy,
        p_model: Mat4,
    ) -> Result<Skeleton, RigError> {
        let label = Self::skin_label(skin);
        let node_names: Vec<Option<String>> = self
            .document
            .nodes()
            .map(|n| n.name().map(str::to_string))
            .collect();
        let mut taken: Vec<String> = Vec::new();
        let mut bones = Vec::with_capacity(joints.order.len());
        for &j in &joints.order {
            let node = joints.nodes[j];
            let base = node_names[node]
                .clone()
                .unwrap_or_else(|| format!("joint_{j}"));
            let mut name = base.clone();
            let mut suffix = 2;
            while taken.contains(&name) {
                name = format!("{base}_{suffix}");
                suffix += 1;
            }
            taken.push(name.clone());

            let bind = Rigid::from_mat4(&(p_model * ibms[j].inverse())).ok_or_else(|| {
                self.err(format!(
                    "{label}: the bind transform of joint {j} ({}) is degenerate",
                    self.node_label(node)
                ))
            })?;
            let rest = self.rest_frame(hierarchy, node)?;
            let parent = joints.parent_joint[j];
            let rest_local = match parent {
                Some(pj) => self
                    .rest_frame(hierarchy, joints.nodes[pj])?
                    .inverse()
                    .mul(rest),
                None => rest,
            };
            bones.push(Bone {
                name,
                parent: parent.map(|pj| joints.bone_of_joint[pj]),
                bind_transform: bind.to_mat4(),
                rest_local: rest_local.to_mat4(),
            });
        }
        Ok(Skeleton { bones })
    }

    /// `F(n)`: the rigid part of node `n`'s global rest transform.
    fn rest_frame(&self, hierarchy: &Hierarchy, node: usize) -> Result<Rigid, RigError> {
        Rigid::from_mat4(&hierarchy.global[node]).ok_or_else(|| {
            self.err(format!(
                "the rest transform of {} is degenerate or not finite",
                self.node_label(node)
            ))
        })
    }

    fn mesh(
        &self,
        meshes: &[usize],
        joints: &Joints,
        p_model: Mat4,
    ) -> Result<SkinnedMesh, RigError> {
        let p3 = Mat3::from_mat4(p_model);
        let normal_matrix = p3.inverse().transpose();
        let mut out = SkinnedMesh::default();
        let mut normals_ok = true;
        let mut skipped_modes: Vec<String> = Vec::new();
        let all: Vec<gltf::Mesh> = self.document.meshes().collect();
        for &m in meshes {
            let mesh = &all[m];
            let mesh_label = match mesh.name() {
                Some(n) => format!("mesh '{n}'"),
                None => format!("mesh #{m}"),
            };
            for primitive in mesh.primitives() {
                let label = format!("{mesh_label}, primitive {}", primitive.index());
                let mode = primitive.mode();
                if !matches!(
                    mode,
                    Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
                ) {
                    skipped_modes.push(format!("{label} ({mode:?})"));
                    continue;
                }
                let base = out.positions.len();
                let positions_acc = primitive
                    .get(&Semantic::Positions)
                    .ok_or_else(|| self.err(format!("{label} has no POSITION")))?;
                // Before the read: the count is the file's claim, the limit is ours.
                RigError::check_size(
                    &self.path,
                    "vertices",
                    base.saturating_add(positions_acc.count()),
                    MAX_VERTICES,
                )?;
                let raw = self.read(
                    &positions_acc,
                    &format!("{label}: POSITION"),
                    &Expect {
                        dims: Dimensions::Vec3,
                        types: FLOAT_ONLY,
                        normalize_ints: false,
                    },
                )?;
                let count = raw.len() / 3;
                for v in 0..count {
                    let p = Vec3::new(
                        raw[3 * v] as f32,
                        raw[3 * v + 1] as f32,
                        raw[3 * v + 2] as f32,
                    );
                    let model_p = p_model.transform_point3(p);
                    if !p.is_finite() || !model_p.is_finite() {
                        return Err(self.err(format!(
                            "{label}: vertex {v} has a position that is not finite: {p:?}"
                        )));
                    }
                    out.positions.push(model_p);
                }
                match primitive.get(&Semantic::Normals) {
                    Some(acc) if normals_ok => {
                        let raw = self.read(
                            &acc,
                            &format!("{label}: NORMAL"),
                            &Expect {
                                dims: Dimensions::Vec3,
                                types: FLOAT_ONLY,
                                normalize_ints: false,
                            },
                        )?;
                        if raw.len() / 3 != count {
                            normals_ok = false;
                        } else {
                            for v in 0..count {
                                let n = Vec3::new(
                                    raw[3 * v] as f32,
                                    raw[3 * v + 1] as f32,
                                    raw[3 * v + 2] as f32,
                                );
                                match (normal_matrix * n).try_normalize() {
                                    Some(model_n) => out.normals.push(model_n),
                                    None => {
                                        normals_ok = false;
                                        break;
                                    }
                                }
                            }
                        }
                    }
                    _ => normals_ok = false,
                }
                self.influences(&primitive, &label, count, joints, &mut out.influences)?;
                self.triangles(&primitive, &label, mode, count, base, &mut out.triangles)?;
            }
        }
        if !normals_ok {
            out.normals.clear();
        }
        if out.triangles.is_empty() {
            let skipped = if skipped_modes.is_empty() {
                String::new()
            } else {
                format!(" (skipped, not triangles: {})", skipped_modes.join(", "))
            };
            return Err(self.err(format!("the skinned mesh has no triangles{skipped}")));
        }
        Ok(out)
    }

    fn influences(
        &self,
        primitive: &gltf::Primitive,
        label: &str,
        count: usize,
        joints: &Joints,
        out: &mut Vec<[(u32, f32); MAX_INFLUENCES]>,
    ) -> Result<(), RigError> {
        let mut sets: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for set in 0..2u32 {
            let j_acc = primitive.get(&Semantic::Joints(set));
            let w_acc = primitive.get(&Semantic::Weights(set));
            let (j_acc, w_acc) = match (j_acc, w_acc) {
                (Some(j), Some(w)) => (j, w),
                (None, None) if set > 0 => break,
                _ => {
                    return Err(self.err(format!(
                        "{label} has no JOINTS_{set}/WEIGHTS_{set} pair: it is not skinned"
                    )));
                }
            };
            let js = self.read(
                &j_acc,
                &format!("{label}: JOINTS_{set}"),
                &Expect {
                    dims: Dimensions::Vec4,
                    types: JOINT_TYPES,
                    normalize_ints: false,
                },
            )?;
            let ws = self.read(
                &w_acc,
                &format!("{label}: WEIGHTS_{set}"),
                &Expect {
                    dims: Dimensions::Vec4,
                    types: WEIGHT_TYPES,
                    normalize_ints: true,
                },
            )?;
            if js.len() / 4 != count || ws.len() / 4 != count {
                return Err(self.err(format!(
                    "{label}: JOINTS_{set}/WEIGHTS_{set} have {}/{} entries for {count} vertices",
                    js.len() / 4,
                    ws.len() / 4
                )));
            }
            sets.push((js, ws));
        }
        let joint_count = joints.nodes.len();
        for v in 0..count {
            let mut list = [(0u32, 0.0f32); MAX_INFLUENCES];
            let mut used = 0;
            for (set, (js, ws)) in sets.iter().enumerate() {
                for k in 0..4 {
                    let w = ws[4 * v + k] as f32;
                    if !w.is_finite() || w < 0.0 {
                        return Err(self.err(format!(
                            "{label}: vertex {v} has weight {w} in WEIGHTS_{set}: weights must be \
                             finite and non-negative"
                        )));
                    }
                    if w == 0.0 {
                        continue;
                    }
                    let j = js[4 * v + k] as usize;
                    if j >= joint_count {
                        return Err(self.err(format!(
                            "{label}: vertex {v} uses joint index {j} (JOINTS_{set}), out of range: \
                             the skin has {joint_count} joints"
                        )));
                    }
                    let bone = joints.bone_of_joint[j] as u32;
                    if let Some(slot) = list[..used].iter_mut().find(|(b, _)| *b == bone) {
                        slot.1 += w;
                    } else {
                        list[used] = (bone, w);
                        used += 1;
                    }
                }
            }
            if used == 0 {
                return Err(self.err(format!(
                    "{label}: vertex {v} has zero weight on all its influences"
                )));
            }
            out.push(list);
        }
        Ok(())
    }

    fn triangles(
        &self,
        primitive: &gltf::Primitive,
        label: &str,
        mode: Mode,
        count: usize,
        base: usize,
        out: &mut Vec<[u32; 3]>,
    ) -> Result<(), RigError> {
        let indices: Vec<usize> = match primitive.indices() {
            Some(acc) => self
                .read(
                    &acc,
                    &format!("{label}: indices"),
                    &Expect {
                        dims: Dimensions::Scalar,
                        types: INDEX_TYPES,
                        normalize_ints: false,
                    },
                )?
                .into_iter()
                .map(|i| i as usize)
                .collect(),
            None => (0..count).collect(),
        };
        if let Some((k, &i)) = indices.iter().enumerate().find(|(_, i)| **i >= count) {
            return Err(self.err(format!(
                "{label}: index {k} is {i}, out of range of its {count} vertices"
            )));
        }
        let total = base + count;
        if u32::try_from(total).is_err() {
            return Err(self.err(format!("{label}: more vertices than 32-bit indices allow")));
        }
        let at = |i: usize| (base + i) as u32;
        match mode {
            Mode::Triangles => {
                if !indices.len().is_multiple_of(3) {
                    return Err(self.err(format!(
                        "{label}: {} indices, not a multiple of 3 for triangles",
                        indices.len()
                    )));
                }
                out.extend(
                    indices
                        .chunks_exact(3)
                        .map(|t| [at(t[0]), at(t[1]), at(t[2])]),
                );
            }
            Mode::TriangleStrip => {
                // Every other triangle is flipped so all keep the strip's winding.
                for k in 2..indices.len() {
                    let (a, b, c) = (indices[k - 2], indices[k - 1], indices[k]);
                    out.push(if k % 2 == 0 {
                        [at(a), at(b), at(c)]
                    } else {
                        [at(b), at(a), at(c)]
                    });
                }
            }
            Mode::TriangleFan => {
                for k in 2..indices.len() {
                    out.push([at(indices[0]), at(indices[k - 1]), at(indices[k])]);
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn animations(
        &self,
        joints: &Joints,
        hierarchy: &Hierarchy,
    ) -> Result<Vec<Animation>, RigError> {
        let node_count = self.document.nodes().len();
        let mut joint_of_node: Vec<Option<usize>> = vec![None; node_count];
        for (j, &n) in joints.nodes.iter().enumerate() {
            joint_of_node[n] = Some(j);
        }
        let mut out = Vec::new();
        for animation in self.document.animations() {
            let name = animation
                .name()
                .map(str::to_string)
                .unwrap_or_else(|| format!("animation_{}", animation.index()));
            let mut tracks: Vec<BoneTrack> = Vec::new();
            let mut have_rot: Vec<usize> = Vec::new();
            let mut have_trans: Vec<usize> = Vec::new();
            let mut duration = 0.0f32;
            for channel in animation.channels() {
                let node = channel.target().node().index();
                let Some(j) = joint_of_node[node] else {
                    continue;
                };
                let label = format!(
                    "animation '{name}', channel {} ({})",
                    channel.index(),
                    self.node_label(node)
                );
                let sampler = channel.sampler();
                let times: Vec<f32> = self
                    .read(
                        &sampler.input(),
                        &format!("{label}: key times"),
                        &Expect {
                            dims: Dimensions::Scalar,
                            types: FLOAT_ONLY,
                            normalize_ints: false,
                        },
                    )?
                    .into_iter()
                    .map(|t| t as f32)
                    .collect();
                if let Some(t) = times.iter().find(|t| !t.is_finite()) {
                    return Err(self.err(format!("{label}: key time {t} is not finite")));
                }
                duration = times.iter().fold(duration, |d, &t| d.max(t));
                let property = channel.target().property();
                let bone = joints.bone_of_joint[j];
                let (have, dims, types) = match property {
                    Property::Rotation => (&mut have_rot, Dimensions::Vec4, ROTATION_TYPES),
                    Property::Translation => (&mut have_trans, Dimensions::Vec3, FLOAT_ONLY),
                    Property::Scale | Property::MorphTargetWeights => continue,
                };
                if have.contains(&bone) {
                    continue;
                }
                have.push(bone);
                let n = dims.multiplicity();
                let values = self.read(
                    &sampler.output(),
                    &format!("{label}: key values"),
                    &Expect {
                        dims,
                        types,
                        normalize_ints: true,
                    },
                )?;
                let per_key = match sampler.interpolation() {
                    Interpolation::CubicSpline => 3,
                    Interpolation::Linear | Interpolation::Step => 1,
                };
                if values.len() / n != times.len() * per_key {
                    return Err(self.err(format!(
                        "{label}: {} key values for {} key times",
                        values.len() / n,
                        times.len()
                    )));
                }
                // Cubic spline keys are (in-tangent, value, out-tangent): keep the value.
                let value_at = |k: usize, c: usize| {
                    let e = if per_key == 3 { 3 * k + 1 } else { k };
                    values[e * n + c] as f32
                };
                let parent_frame = match joints.parent_joint[j] {
                    Some(pj) => self.rest_frame(hierarchy, joints.nodes[pj])?,
                    None => Rigid::IDENTITY,
                };
                let parent_inv = parent_frame.inverse();
                let direct_parent = hierarchy.parent[node]
                    .map(|q| hierarchy.global[q])
                    .unwrap_or(Mat4::IDENTITY);
                let track_index = match tracks.iter().position(|t| t.bone == bone) {
                    Some(i) => i,
                    None => {
                        tracks.push(BoneTrack {
                            bone,
                            ..Default::default()
                        });
                        tracks.len() - 1
                    }
                };
                let track = &mut tracks[track_index];
                match property {
                    Property::Rotation => {
                        let q_rot =
                            nearest_rotation(Mat3::from_mat4(direct_parent)).ok_or_else(|| {
                                self.err(format!("{label}: degenerate parent transform"))
                            })?;
                        let offset = parent_inv.rotation * q_rot;
                        for (k, &t) in times.iter().enumerate() {
                            let r = Quat::from_vec4(Vec4::new(
                                value_at(k, 0),
                                value_at(k, 1),
                                value_at(k, 2),
                                value_at(k, 3),
                            ));
                            let unit = r.try_normalize_quat().ok_or_else(|| {
                                self.err(format!(
                                    "{label}: rotation key {k} is not a rotation: {r:?}"
                                ))
                            })?;
                            track.rotations.push((t, (offset * unit).normalize()));
                        }
                    }
                    Property::Translation => {
                        for (k, &t) in times.iter().enumerate() {
                            let v = Vec3::new(value_at(k, 0), value_at(k, 1), value_at(k, 2));
                            let local =
                                parent_inv.transform_point(direct_parent.transform_point3(v));
                            if !local.is_finite() {
                                return Err(self.err(format!(
                                    "{label}: translation key {k} is not finite: {v:?}"
                                )));
                            }
                            track.translations.push((t, local));
                        }
                    }
                    Property::Scale | Property::MorphTargetWeights => {}
                }
            }
            tracks.sort_by_key(|t| t.bone);
            out.push(Animation {
                name,
                duration,
                tracks,
            });
        }
        Ok(out)
    }
}

/// Quaternion normalization that refuses zero or non-finite quaternions.
trait TryNormalizeQuat: Sized {
    fn try_normalize_quat(self) -> Option<Self>;
}

impl TryNormalizeQuat for Quat {
    fn try_normalize_quat(self) -> Option<Quat> {
        let len = self.length();
        (len.is_finite() && len > 1e-6).then(|| self / len)
    }
}

/// Scales a model uniformly about the model origin: positions, bind and rest translations,
/// animation translations.
fn scale_model(model: &mut SkinnedModel, factor: f32) {
    for p in &mut model.mesh.positions {
        *p *= factor;
    }
    for bone in &mut model.skeleton.bones {
        bone.bind_transform.w_axis = (bone.bind_transform.w_axis.truncate() * factor).extend(1.0);
        bone.rest_local.w_axis = (bone.rest_local.w_axis.truncate() * factor).extend(1.0);
    }
    for animation in &mut model.animations {
        for track in &mut animation.tracks {
            for (_, t) in &mut track.translations {
                *t *= factor;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{Value, json};

    // ---------------------------------------------------------------- shared models

    /// A shared reference model, `None` when `MARIONETTE_SHARED_MODELS` is unset; a missing
    /// file while it is set is a failure.
    fn shared(relative: &str) -> Option<PathBuf> {
        let root = std::env::var_os("MARIONETTE_SHARED_MODELS")?;
        let path = Path::new(&root).join(relative);
        assert!(path.is_file(), "{} is missing", path.display());
        Some(path)
    }

    fn bounds(model: &SkinnedModel) -> (Vec3, Vec3) {
        model
            .mesh
            .positions
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            })
    }

    fn height(model: &SkinnedModel) -> f32 {
        let (lo, hi) = bounds(model);
        hi.y - lo.y
    }

    /// Bone globals from composing `rest_local` down the hierarchy.
    fn rest_globals(skeleton: &Skeleton) -> Vec<Mat4> {
        let mut out: Vec<Mat4> = Vec::new();
        for b in &skeleton.bones {
            out.push(match b.parent {
                Some(p) => out[p] * b.rest_local,
                None => b.rest_local,
            });
        }
        out
    }

    /// Bone globals in the first key of every track of `animation`.
    fn first_key_globals(model: &SkinnedModel, animation: &Animation) -> Vec<Mat4> {
        let mut locals: Vec<Mat4> = model.skeleton.bones.iter().map(|b| b.rest_local).collect();
        for t in &animation.tracks {
            let (_, mut rot, mut trans) = locals[t.bone].to_scale_rotation_translation();
            if let Some(&(_, r)) = t.rotations.first() {
                rot = r;
            }
            if let Some(&(_, v)) = t.translations.first() {
                trans = v;
            }
            locals[t.bone] = Mat4::from_rotation_translation(rot, trans);
        }
        let mut out: Vec<Mat4> = Vec::new();
        for (b, local) in model.skeleton.bones.iter().zip(locals) {
            out.push(match b.parent {
                Some(p) => out[p] * local,
                None => local,
            });
        }
        out
    }

    /// Invariants every loaded model must meet.
    fn check_invariants(model: &SkinnedModel) {
        let bones = &model.skeleton.bones;
        for (i, b) in bones.iter().enumerate() {
            if let Some(p) = b.parent {
                assert!(p < i, "bone {i} ({}) comes before its parent {p}", b.name);
            }
            assert!(b.bind_transform.is_finite() && b.rest_local.is_finite());
            // Scale removed: the linear part is a rotation.
            let m = Mat3::from_mat4(b.bind_transform);
            assert!(
                (m.transpose() * m).abs_diff_eq(Mat3::IDENTITY, 1e-4),
                "bone {} bind frame is not a rotation: {m:?}",
                b.name
            );
            assert!((m.determinant() - 1.0).abs() < 1e-4);
        }
        for (i, name) in bones.iter().map(|b| &b.name).enumerate() {
            assert!(
                !bones[..i].iter().any(|b| &b.name == name),
                "duplicate bone name {name}"
            );
        }
        let n = model.mesh.positions.len();
        assert_eq!(model.mesh.influences.len(), n);
        assert!(model.mesh.normals.is_empty() || model.mesh.normals.len() == n);
        for nrm in &model.mesh.normals {
            assert!((nrm.length() - 1.0).abs() < 1e-4);
        }
        for inf in &model.mesh.influences {
            assert!(inf[0].1 > 0.0, "first influence has no weight: {inf:?}");
            for &(b, w) in inf {
                assert!(w >= 0.0 && w.is_finite());
                assert!(w == 0.0 || (b as usize) < bones.len());
            }
        }
        for t in &model.mesh.triangles {
            assert!(t.iter().all(|&i| (i as usize) < n));
        }
        for a in &model.animations {
            for t in &a.tracks {
                assert!(t.bone < bones.len());
                for &(time, q) in &t.rotations {
                    assert!(time <= a.duration + 1e-6);
                    assert!((q.length() - 1.0).abs() < 1e-4);
                }
                for &(time, v) in &t.translations {
                    assert!(time <= a.duration + 1e-6 && v.is_finite());
                }
            }
        }
    }

    fn head_of(model: &SkinnedModel, name: &str) -> Vec3 {
        let i = model
            .skeleton
            .find(name)
            .unwrap_or_else(|| panic!("no bone {name}"));
        model.skeleton.bones[i].head()
    }

    /// The README says that CesiumMan's and RiggedFigure's node rest pose equals their bind
    /// pose: composing `rest_local` must then land on the bind transforms built from the
    /// inverse bind matrices, which checks `P`, the scale removal and the composition.
    fn check_rest_equals_bind(model: &SkinnedModel, tolerance: f32) {
        for (b, g) in model
            .skeleton
            .bones
            .iter()
            .zip(rest_globals(&model.skeleton))
        {
            assert!(
                g.abs_diff_eq(b.bind_transform, tolerance),
                "bone {}: rest {g:?} vs bind {:?}",
                b.name,
                b.bind_transform
            );
        }
    }

    #[test]
    fn cesium_man() {
        let Some(path) = shared("CesiumMan/CesiumMan.glb") else {
            return;
        };
        let model = load_gltf(&path, &GltfOptions::default()).unwrap();
        check_invariants(&model);
        assert_eq!(model.skeleton.bones.len(), 19);
        assert_eq!(model.mesh.positions.len(), 3273);
        assert_eq!(model.mesh.normals.len(), 3273);
        // 1.51 m tall, standing on y = 0 after the Z_UP wrapper.
        let (lo, hi) = bounds(&model);
        assert!(
            (height(&model) - 1.51).abs() < 0.02,
            "height {}",
            height(&model)
        );
        assert!(lo.y.abs() < 0.02, "feet at {}", lo.y);
        // Narrow front to back (a T-pose is wide in X, thin in Z).
        assert!(hi.z - lo.z < 0.4 && hi.x - lo.x > 1.0);
        let pelvis = head_of(&model, "Skeleton_torso_joint_1");
        let head = head_of(&model, "Skeleton_neck_joint_2");
        assert!(head.y - pelvis.y > 0.5, "head {head} pelvis {pelvis}");
        for foot in ["leg_joint_L_5", "leg_joint_R_5"] {
            assert!(
                head_of(&model, foot).y - lo.y < 0.1,
                "{foot} not near the bottom"
            );
        }
        // Multi-bone weights survive.
        let multi = model
            .mesh
            .influences
            .iter()
            .filter(|i| i[1].1 > 0.0)
            .count();
        assert_eq!(multi, 2815);
        check_rest_equals_bind(&model, 2e-3);
        assert_eq!(model.animations.len(), 1);
        let walk = &model.animations[0];
        assert!(
            (walk.duration - 2.0).abs() < 0.1,
            "duration {}",
            walk.duration
        );
        assert_eq!(walk.tracks.len(), 19);
        // The walk's keys are in model space: upright, the head above the pelvis.
        let posed = first_key_globals(&model, walk);
        let up = posed[model.skeleton.find("Skeleton_neck_joint_2").unwrap()]
            .w_axis
            .y
            - posed[model.skeleton.find("Skeleton_torso_joint_1").unwrap()]
                .w_axis
                .y;
        assert!(up > 0.4, "posed head above pelvis by {up}");
        // Every vertex lies near its main bone's head (a body segment is < 0.7 m).
        for (p, inf) in model.mesh.positions.iter().zip(&model.mesh.influences) {
            let main = inf.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0 as usize;
            let d = (*p - model.skeleton.bones[main].head()).length();
            assert!(d < 0.7, "vertex {p} is {d} m from its bone");
        }
    }

    #[test]
    fn rigged_figure() {
        let Some(path) = shared("RiggedFigure/RiggedFigure.glb") else {
            return;
        };
        let model = load_gltf(&path, &GltfOptions::default()).unwrap();
        check_invariants(&model);
        assert_eq!(model.skeleton.bones.len(), 19);
        assert_eq!(model.mesh.positions.len(), 370);
        assert!(
            (height(&model) - 1.45).abs() < 0.02,
            "height {}",
            height(&model)
        );
        let (lo, _) = bounds(&model);
        assert!(lo.y.abs() < 0.02);
        let head = head_of(&model, "neck_joint_2");
        let pelvis = head_of(&model, "torso_joint_1");
        assert!(head.y - pelvis.y > 0.45, "head {head} pelvis {pelvis}");
        assert!(head_of(&model, "leg_joint_L_5").y - lo.y < 0.1);
        check_rest_equals_bind(&model, 2e-3);
        assert_eq!(model.animations.len(), 1);
        assert!((model.animations[0].duration - 1.25).abs() < 0.05);
    }

    #[test]
    fn rigged_simple() {
        let Some(path) = shared("RiggedSimple/RiggedSimple.glb") else {
            return;
        };
        let model = load_gltf(&path, &GltfOptions::default()).unwrap();
        check_invariants(&model);
        assert_eq!(model.skeleton.bones.len(), 2);
        assert_eq!(model.mesh.positions.len(), 160);
        // The 9.15-unit cylinder stands along +Y after its Z_UP wrapper.
        assert!(
            (height(&model) - 9.15).abs() < 0.05,
            "height {}",
            height(&model)
        );
        let (lo, hi) = bounds(&model);
        assert!(hi.x - lo.x < 2.1 && hi.z - lo.z < 2.1);
        assert_eq!(model.skeleton.bones[1].parent, Some(0));
        assert!(model.skeleton.bones[1].head().y > model.skeleton.bones[0].head().y + 4.0);
        assert_eq!(model.animations.len(), 1);
    }

    #[test]
    fn simple_skin() {
        let Some(path) = shared("SimpleSkin/SimpleSkin.gltf") else {
            return;
        };
        let model = load_gltf(&path, &GltfOptions::default()).unwrap();
        check_invariants(&model);
        assert_eq!(model.skeleton.bones.len(), 2);
        assert_eq!(model.mesh.positions.len(), 10);
        assert_eq!(model.mesh.triangles.len(), 8);
        // Unnamed nodes: named after their joint index.
        assert_eq!(model.skeleton.bones[0].name, "joint_0");
        assert_eq!(model.skeleton.bones[1].name, "joint_1");
        assert!(model.skeleton.bones[1].head().abs_diff_eq(Vec3::Y, 1e-6));
        assert!((height(&model) - 2.0).abs() < 1e-5);
        assert_eq!(model.animations.len(), 1);
        assert!((model.animations[0].duration - 5.5).abs() < 1e-4);
        // The same bytes load from memory (all buffers are data URIs).
        let bytes = std::fs::read(&path).unwrap();
        let again = load_gltf_slice(&bytes, "SimpleSkin", &GltfOptions::default()).unwrap();
        assert_eq!(again.mesh, model.mesh);
        assert_eq!(again.source, "SimpleSkin");
    }

    #[test]
    fn fox_raw_and_scaled() {
        let Some(path) = shared("Fox/Fox.glb") else {
            return;
        };
        let raw = load_gltf(&path, &GltfOptions::default()).unwrap();
        check_invariants(&raw);
        assert_eq!(raw.skeleton.bones.len(), 24);
        assert_eq!(raw.mesh.positions.len(), 1728);
        assert_eq!(raw.animations.len(), 3);
        // Raw size: about 155 units nose to tail.
        let (lo, hi) = bounds(&raw);
        assert!((hi.z - lo.z - 155.0).abs() < 5.0, "length {}", hi.z - lo.z);
        let options = GltfOptions {
            target_height: Some(0.8),
            ..Default::default()
        };
        let fox = load_gltf(&path, &options).unwrap();
        check_invariants(&fox);
        assert!((height(&fox) - 0.8).abs() < 1e-4, "height {}", height(&fox));
        let k = 0.8 / height(&raw);
        for (a, b) in raw.skeleton.bones.iter().zip(&fox.skeleton.bones) {
            assert!((a.head() * k).abs_diff_eq(b.head(), 1e-4));
            assert!(
                (a.rest_local.w_axis.truncate() * k)
                    .abs_diff_eq(b.rest_local.w_axis.truncate(), 1e-4)
            );
        }
        for (a, b) in raw.animations.iter().zip(&fox.animations) {
            assert_eq!(a.duration, b.duration);
            for (ta, tb) in a.tracks.iter().zip(&b.tracks) {
                assert_eq!(ta.rotations, tb.rotations);
                for ((_, va), (_, vb)) in ta.translations.iter().zip(&tb.translations) {
                    assert!((*va * k).abs_diff_eq(*vb, 1e-4));
                }
            }
        }
    }

    // ---------------------------------------------------------------- in-memory documents

    fn base64(data: &[u8]) -> String {
        const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut out = String::new();
        for chunk in data.chunks(3) {
            let b = [
                chunk[0],
                *chunk.get(1).unwrap_or(&0),
                *chunk.get(2).unwrap_or(&0),
            ];
            let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
            for k in 0..4 {
                if k <= chunk.len() {
                    out.push(ALPHABET[((n >> (18 - 6 * k)) & 63) as usize] as char);
                } else {
                    out.push('=');
                }
            }
        }
        out
    }

    /// One binary buffer with its views and accessors, built up by the tests.
    #[derive(Default)]
    struct Data {
        bin: Vec<u8>,
        views: Vec<Value>,
        accessors: Vec<Value>,
    }

    impl Data {
        fn view(&mut self, bytes: &[u8]) -> usize {
            while !self.bin.len().is_multiple_of(4) {
                self.bin.push(0);
            }
            self.views.push(json!({
                "buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()
            }));
            self.bin.extend_from_slice(bytes);
            self.views.len() - 1
        }

        fn accessor(&mut self, bytes: &[u8], component: u32, ty: &str, count: usize) -> usize {
            let view = self.view(bytes);
            self.accessors.push(json!({
                "bufferView": view, "componentType": component, "type": ty, "count": count
            }));
            self.accessors.len() - 1
        }

        fn f32s(&mut self, values: &[f32], ty: &str, n: usize) -> usize {
            let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            let a = self.accessor(&bytes, 5126, ty, values.len() / n);
            if n == 3 {
                // POSITION needs min and max; NaNs are skipped (JSON cannot hold them).
                let mut lo = [f32::INFINITY; 3];
                let mut hi = [f32::NEG_INFINITY; 3];
                for p in values.chunks(3) {
                    for c in (0..3).filter(|&c| p[c].is_finite()) {
                        lo[c] = lo[c].min(p[c]);
                        hi[c] = hi[c].max(p[c]);
                    }
                }
                self.accessors[a]["min"] = json!(lo);
                self.accessors[a]["max"] = json!(hi);
            }
            a
        }

        fn u16s(&mut self, values: &[u16], ty: &str, n: usize) -> usize {
            let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            self.accessor(&bytes, 5123, ty, values.len() / n)
        }
    }

    /// The parts of a small two-bone test rig, edited by each test before [`Rig::doc`].
    ///
    /// A leg in centimetres under a wrapper scaled by 0.01: the hip joint at 100 cm, the
    /// knee 50 cm below it; a strip of six vertices from y = 100 cm down to 50 cm at
    /// x = +-10 cm. The skin lists the knee first, so the loader must reorder the bones
    /// and remap joint indices. An animation moves the hip and bends the knee.
    struct Rig {
        positions: Vec<f32>,
        normals: Vec<f32>,
        joints: Vec<u16>,
        weights: Vec<f32>,
        indices: Vec<u16>,
        ibms: Vec<f32>,
        nodes: Value,
        scene_nodes: Value,
        skins: Value,
        mode: Option<u32>,
    }

    impl Rig {
        fn new() -> Rig {
            let positions = vec![
                -10.0, 100.0, 0.0, 10.0, 100.0, 0.0, //
                -10.0, 75.0, 0.0, 10.0, 75.0, 0.0, //
                -10.0, 50.0, 0.0, 10.0, 50.0, 0.0,
            ];
            // Joint 0 of the skin is the knee, joint 1 the hip.
            let joints = vec![
                1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
            ];
            let weights = vec![
                1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0,
                1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
            ];
            // Inverse bind matrices in the wrapper's (centimetre) space: knee at 50, hip at 100.
            let ibm = |y: f32| Mat4::from_translation(Vec3::new(0.0, -y, 0.0)).to_cols_array();
            let mut ibms = ibm(50.0).to_vec();
            ibms.extend(ibm(100.0));
            Rig {
                positions,
                normals: [0.0, 0.0, 1.0].repeat(6),
                joints,
                weights,
                indices: vec![0, 2, 1, 1, 2, 3, 2, 4, 3, 3, 4, 5],
                ibms,
                nodes: json!([
                    {"name": "leg", "mesh": 0, "skin": 0},
                    {"name": "wrapper", "scale": [0.01, 0.01, 0.01], "children": [2]},
                    {"name": "hip", "translation": [0.0, 100.0, 0.0], "children": [3]},
                    {"name": "knee", "translation": [0.0, -50.0, 0.0]}
                ]),
                scene_nodes: json!([0, 1]),
                skins: json!([{"name": "legskin", "joints": [3, 2]}]),
                mode: None,
            }
        }

        /// The document and its binary buffer.
        fn build(&self) -> (Value, Vec<u8>) {
            let mut d = Data::default();
            let pos = d.f32s(&self.positions, "VEC3", 3);
            let nrm = d.f32s(&self.normals, "VEC3", 3);
            let jnt = d.u16s(&self.joints, "VEC4", 4);
            let wgt = d.f32s(&self.weights, "VEC4", 4);
            let idx = d.u16s(&self.indices, "SCALAR", 1);
            let ibm = d.f32s(&self.ibms, "MAT4", 16);
            let times = d.f32s(&[0.0, 1.0], "SCALAR", 1);
            let hip_moves = d.f32s(&[0.0, 100.0, 0.0, 0.0, 110.0, 0.0], "VEC3", 3);
            let bend = Quat::from_rotation_x(1.0);
            let knee_bends = d.f32s(
                &[0.0, 0.0, 0.0, 1.0, bend.x, bend.y, bend.z, bend.w],
                "VEC4",
                4,
            );
            let mut primitive = json!({
                "attributes": {"POSITION": pos, "NORMAL": nrm, "JOINTS_0": jnt, "WEIGHTS_0": wgt},
                "indices": idx
            });
            if let Some(mode) = self.mode {
                primitive["mode"] = json!(mode);
            }
            let mut skins = self.skins.clone();
            if let Some(s) = skins.get_mut(0) {
                s["inverseBindMatrices"] = json!(ibm);
            }
            let doc = json!({
                "asset": {"version": "2.0"},
                "scene": 0,
                "scenes": [{"nodes": self.scene_nodes}],
                "nodes": self.nodes,
                "meshes": [{"name": "legmesh", "primitives": [primitive]}],
                "skins": skins,
                "animations": [{
                    "name": "step",
                    "samplers": [
                        {"input": times, "output": hip_moves},
                        {"input": times, "output": knee_bends}
                    ],
                    "channels": [
                        {"sampler": 0, "target": {"node": 2, "path": "translation"}},
                        {"sampler": 1, "target": {"node": 3, "path": "rotation"}}
                    ]
                }],
                "accessors": d.accessors,
                "bufferViews": d.views,
                "buffers": [{"byteLength": d.bin.len()}]
            });
            (doc, d.bin)
        }

        /// As a `.gltf` with a data URI.
        fn gltf(&self) -> Vec<u8> {
            let (mut doc, bin) = self.build();
            doc["buffers"][0]["uri"] = json!(format!(
                "data:application/octet-stream;base64,{}",
                base64(&bin)
            ));
            serde_json::to_vec(&doc).unwrap()
        }

        /// As a `.glb`.
        fn glb(&self) -> Vec<u8> {
            let (doc, mut bin) = self.build();
            let mut json_bytes = serde_json::to_vec(&doc).unwrap();
            while !json_bytes.len().is_multiple_of(4) {
                json_bytes.push(b' ');
            }
            while !bin.len().is_multiple_of(4) {
                bin.push(0);
            }
            let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
            let mut out = Vec::new();
            out.extend_from_slice(b"glTF");
            out.extend_from_slice(&2u32.to_le_bytes());
            out.extend_from_slice(&(total as u32).to_le_bytes());
            out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
            out.extend_from_slice(b"JSON");
            out.extend_from_slice(&json_bytes);
            out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&bin);
            out
        }

        fn load(&self) -> Result<SkinnedModel, RigError> {
            load_gltf_slice(&self.gltf(), "rig.gltf", &GltfOptions::default())
        }
    }

    /// The error's message, which must name the model.
    fn message(result: Result<SkinnedModel, RigError>) -> String {
        let e = result.expect_err("expected an error");
        let text = e.to_string();
        assert!(
            text.starts_with("rig.gltf: ") || text.contains("rig"),
            "{text}"
        );
        text
    }

    fn invalid_model(result: Result<SkinnedModel, RigError>, needle: &str) {
        match result {
            Err(RigError::InvalidModel { path, message }) => {
                assert_eq!(path, PathBuf::from("rig.gltf"));
                assert!(message.contains(needle), "'{message}' lacks '{needle}'");
            }
            other => panic!("expected InvalidModel with '{needle}', got {other:?}"),
        }
    }

    fn gltf_error(result: Result<SkinnedModel, RigError>, needle: &str) {
        match result {
            Err(RigError::Gltf { message, .. }) => {
                assert!(message.contains(needle), "'{message}' lacks '{needle}'");
            }
            other => panic!("expected a glTF error with '{needle}', got {other:?}"),
        }
    }

    #[test]
    fn centimetre_rig_loads_in_metres() {
        let model = Rig::new().load().unwrap();
        check_invariants(&model);
        let bones = &model.skeleton.bones;
        assert_eq!(bones.len(), 2);
        // Reordered parents first.
        assert_eq!((bones[0].name.as_str(), bones[0].parent), ("hip", None));
        assert_eq!((bones[1].name.as_str(), bones[1].parent), ("knee", Some(0)));
        // The 0.01 wrapper takes centimetres to metres; the frames keep no scale.
        assert!(
            bones[0]
                .bind_transform
                .abs_diff_eq(Mat4::from_translation(Vec3::Y), 1e-6)
        );
        assert!(
            bones[1]
                .bind_transform
                .abs_diff_eq(Mat4::from_translation(0.5 * Vec3::Y), 1e-6)
        );
        assert!(
            bones[0]
                .rest_local
                .abs_diff_eq(Mat4::from_translation(Vec3::Y), 1e-6)
        );
        assert!(
            bones[1]
                .rest_local
                .abs_diff_eq(Mat4::from_translation(-0.5 * Vec3::Y), 1e-6)
        );
        let (lo, hi) = bounds(&model);
        assert!(lo.abs_diff_eq(Vec3::new(-0.1, 0.5, 0.0), 1e-6), "{lo}");
        assert!(hi.abs_diff_eq(Vec3::new(0.1, 1.0, 0.0), 1e-6), "{hi}");
        assert_eq!(model.mesh.normals[0], Vec3::Z);
        assert_eq!(model.mesh.triangles.len(), 4);
        // Skin joint 1 (the hip) is bone 0, skin joint 0 (the knee) bone 1.
        let inf = &model.mesh.influences;
        assert_eq!(&inf[0][..2], &[(0, 1.0), (0, 0.0)]);
        assert_eq!(&inf[2][..3], &[(0, 0.5), (1, 0.5), (0, 0.0)]);
        assert_eq!(&inf[5][..2], &[(1, 1.0), (0, 0.0)]);
        // Animation: the hip translation keys in metres, the knee bend as in the file.
        let step = &model.animations[0];
        assert_eq!(step.name, "step");
        assert_eq!(step.duration, 1.0);
        assert_eq!(step.tracks.len(), 2);
        let hip = &step.tracks[0];
        assert_eq!(hip.bone, 0);
        assert!(hip.rotations.is_empty());
        assert!(hip.translations[0].1.abs_diff_eq(Vec3::Y, 1e-6));
        assert!(hip.translations[1].1.abs_diff_eq(1.1 * Vec3::Y, 1e-6));
        let knee = &step.tracks[1];
        assert_eq!(knee.bone, 1);
        assert!(
            knee.rotations[1]
                .1
                .abs_diff_eq(Quat::from_rotation_x(1.0), 1e-6)
        );
        assert_eq!(knee.rotations[1].0, 1.0);
    }

    #[test]
    fn glb_and_gltf_give_the_same_model() {
        let rig = Rig::new();
        let a = rig.load().unwrap();
        let b = load_gltf_slice(&rig.glb(), "rig.gltf", &GltfOptions::default()).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn z_up_wrapper_gives_y_up() {
        // The same leg authored Z up in metres under a -90 degree X rotation (as CesiumMan).
        let mut rig = Rig::new();
        rig.positions = vec![
            -0.1, 0.0, 1.0, 0.1, 0.0, 1.0, -0.1, 0.0, 0.75, 0.1, 0.0, 0.75, -0.1, 0.0, 0.5, 0.1,
            0.0, 0.5,
        ];
        rig.normals = [0.0, -1.0, 0.0].repeat(6);
        let ibm = |z: f32| Mat4::from_translation(Vec3::new(0.0, 0.0, -z)).to_cols_array();
        rig.ibms = ibm(0.5).to_vec();
        rig.ibms.extend(ibm(1.0));
        let q = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
        rig.nodes = json!([
            {"name": "leg", "mesh": 0, "skin": 0},
            {"name": "Z_UP", "rotation": [q.x, q.y, q.z, q.w], "children": [2]},
            {"name": "hip", "translation": [0.0, 0.0, 1.0], "children": [3]},
            {"name": "knee", "translation": [0.0, 0.0, -0.5]}
        ]);
        let model = rig.load().unwrap();
        check_invariants(&model);
        let (lo, hi) = bounds(&model);
        assert!(lo.abs_diff_eq(Vec3::new(-0.1, 0.5, 0.0), 1e-6), "{lo}");
        assert!(hi.abs_diff_eq(Vec3::new(0.1, 1.0, 0.0), 1e-6), "{hi}");
        // A normal along -Y (Z-up front) becomes +Z.
        assert!(model.mesh.normals[0].abs_diff_eq(Vec3::Z, 1e-6));
        assert!(model.skeleton.bones[0].head().abs_diff_eq(Vec3::Y, 1e-6));
        assert!(
            model.skeleton.bones[1]
                .head()
                .abs_diff_eq(0.5 * Vec3::Y, 1e-6)
        );
        // The bind frames carry the wrapper's rotation, and the rest pose agrees with them.
        check_rest_equals_bind(&model, 1e-5);
        // The hip's translation key (authored Z up in the wrapper) comes out Y up.
        let hip = &model.animations[0].tracks[0];
        assert!(
            hip.translations[0]
                .1
                .abs_diff_eq(Vec3::new(0.0, 0.0, -100.0), 1e-3)
        );
    }

    #[test]
    fn target_height_scales_everything() {
        let options = GltfOptions {
            target_height: Some(2.0),
            ..Default::default()
        };
        let model = load_gltf_slice(&Rig::new().gltf(), "rig.gltf", &options).unwrap();
        // The leg is 0.5 m tall: everything is scaled by 4.
        assert!((height(&model) - 2.0).abs() < 1e-5);
        assert!(
            model.skeleton.bones[0]
                .head()
                .abs_diff_eq(4.0 * Vec3::Y, 1e-5)
        );
        assert!(
            model.skeleton.bones[1]
                .rest_local
                .w_axis
                .abs_diff_eq(Vec4::new(0.0, -2.0, 0.0, 1.0), 1e-5)
        );
        let hip = &model.animations[0].tracks[0];
        assert!(hip.translations[1].1.abs_diff_eq(4.4 * Vec3::Y, 1e-5));
        for bad in [0.0, -1.0, f32::NAN] {
            let options = GltfOptions {
                target_height: Some(bad),
                ..Default::default()
            };
            let r = load_gltf_slice(&Rig::new().gltf(), "rig.gltf", &options);
            assert!(matches!(r, Err(RigError::InvalidSettings { .. })), "{r:?}");
        }
    }

    #[test]
    fn eight_influences_and_names() {
        // Two extra sets: JOINTS_1/WEIGHTS_1 give each vertex a fifth influence.
        let rig = Rig::new();
        let (mut doc, mut bin) = rig.build();
        let mut d = Data {
            bin: std::mem::take(&mut bin),
            views: serde_json::from_value(doc["bufferViews"].clone()).unwrap(),
            accessors: serde_json::from_value(doc["accessors"].clone()).unwrap(),
        };
        let j1 = d.u16s(&[0, 0, 0, 0].repeat(6), "VEC4", 4);
        let w1 = d.f32s(&[0.25, 0.0, 0.0, 0.0].repeat(6), "VEC4", 4);
        doc["meshes"][0]["primitives"][0]["attributes"]["JOINTS_1"] = json!(j1);
        doc["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_1"] = json!(w1);
        doc["accessors"] = json!(d.accessors);
        doc["bufferViews"] = json!(d.views);
        doc["buffers"] = json!([{"byteLength": d.bin.len(),
            "uri": format!("data:application/octet-stream;base64,{}", base64(&d.bin))}]);
        // Same name twice: the second gets a suffix.
        doc["nodes"][3]["name"] = json!("hip");
        let bytes = serde_json::to_vec(&doc).unwrap();
        let model = load_gltf_slice(&bytes, "rig.gltf", &GltfOptions::default()).unwrap();
        check_invariants(&model);
        assert_eq!(model.skeleton.bones[0].name, "hip");
        assert_eq!(model.skeleton.bones[1].name, "hip_2");
        // Vertex 0: the hip (bone 0) at 1, then the knee (skin joint 0, bone 1) at 0.25.
        assert_eq!(
            &model.mesh.influences[0][..3],
            &[(0, 1.0), (1, 0.25), (0, 0.0)]
        );
        // Vertex 4: the knee twice (1 + 0.25), merged.
        assert_eq!(&model.mesh.influences[4][..2], &[(1, 1.25), (0, 0.0)]);
    }

    #[test]
    fn choosing_skin_and_mesh_by_name() {
        let rig = Rig::new();
        let by_skin = GltfOptions {
            skin: Some("legskin".into()),
            ..Default::default()
        };
        let by_mesh = GltfOptions {
            mesh: Some("legmesh".into()),
            ..Default::default()
        };
        let by_node = GltfOptions {
            mesh: Some("leg".into()),
            ..Default::default()
        };
        let plain = rig.load().unwrap();
        for options in [by_skin, by_mesh, by_node] {
            let m = load_gltf_slice(&rig.gltf(), "rig.gltf", &options).unwrap();
            assert_eq!(m, plain);
        }
        let no_skin = GltfOptions {
            skin: Some("tail".into()),
            ..Default::default()
        };
        invalid_model(
            load_gltf_slice(&rig.gltf(), "rig.gltf", &no_skin),
            "no skin named 'tail' (skins: 'legskin')",
        );
        let no_mesh = GltfOptions {
            mesh: Some("arm".into()),
            ..Default::default()
        };
        invalid_model(
            load_gltf_slice(&rig.gltf(), "rig.gltf", &no_mesh),
            "no mesh named 'arm'",
        );
    }

    #[test]
    fn mesh_without_skin_is_refused_by_name() {
        let rig = Rig::new();
        let (mut doc, bin) = rig.build();
        // A second, unskinned mesh instance: a prop.
        let prim = doc["meshes"][0]["primitives"][0].clone();
        doc["meshes"]
            .as_array_mut()
            .unwrap()
            .push(json!({"name": "prop", "primitives": [prim]}));
        doc["nodes"]
            .as_array_mut()
            .unwrap()
            .push(json!({"name": "prop_node", "mesh": 1}));
        doc["scenes"][0]["nodes"] = json!([0, 1, 4]);
        doc["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64(&bin)
        ));
        let bytes = serde_json::to_vec(&doc).unwrap();
        // Default: the prop is not part of the skinned mesh.
        let model = load_gltf_slice(&bytes, "rig.gltf", &GltfOptions::default()).unwrap();
        assert_eq!(model.mesh.positions.len(), 6);
        let options = GltfOptions {
            mesh: Some("prop".into()),
            ..Default::default()
        };
        invalid_model(
            load_gltf_slice(&bytes, "rig.gltf", &options),
            "mesh 'prop' has no skin",
        );
        let options = GltfOptions {
            skin: Some("legskin".into()),
            mesh: Some("prop".into()),
            ..Default::default()
        };
        invalid_model(
            load_gltf_slice(&bytes, "rig.gltf", &options),
            "mesh 'prop' has no skin",
        );
    }

    #[test]
    fn no_skin_and_no_skinned_mesh() {
        let mut rig = Rig::new();
        rig.skins = json!([]);
        rig.nodes[0] = json!({"name": "leg", "mesh": 0});
        invalid_model(rig.load(), "no skin in the file");
        let mut rig = Rig::new();
        rig.nodes[0] = json!({"name": "leg", "mesh": 0});
        invalid_model(rig.load(), "no skinned mesh uses skin 'legskin'");
    }

    #[test]
    fn non_finite_data_is_refused() {
        let mut rig = Rig::new();
        rig.positions[4] = f32::NAN;
        invalid_model(rig.load(), "vertex 1 has a position that is not finite");
        let mut rig = Rig::new();
        rig.positions[0] = f32::INFINITY;
        invalid_model(rig.load(), "vertex 0 has a position that is not finite");
        let mut rig = Rig::new();
        rig.ibms[17] = f32::NAN;
        invalid_model(rig.load(), "matrix of joint 1 is not finite");
        let mut rig = Rig::new();
        rig.ibms[..16].copy_from_slice(&[0.0; 16]);
        invalid_model(rig.load(), "matrix of joint 0 is singular");
        let mut rig = Rig::new();
        rig.weights[1] = f32::NAN;
        invalid_model(rig.load(), "vertex 0 has weight NaN");
    }

    #[test]
    fn zero_weights_and_bad_joint_indices() {
        let mut rig = Rig::new();
        rig.weights[8..12].copy_from_slice(&[0.0; 4]);
        invalid_model(rig.load(), "vertex 2 has zero weight on all its influences");
        let mut rig = Rig::new();
        rig.joints[12] = 5;
        invalid_model(
            rig.load(),
            "vertex 3 uses joint index 5 (JOINTS_0), out of range: the skin has 2 joints",
        );
        // A zero-weight slot may name any joint.
        let mut rig = Rig::new();
        rig.joints[3] = 200;
        assert!(rig.load().is_ok());
        let mut rig = Rig::new();
        rig.indices[5] = 6;
        invalid_model(rig.load(), "index 5 is 6, out of range of its 6 vertices");
    }

    #[test]
    fn node_cycles_and_shared_children() {
        // hip and knee each other's child: no node leads to them from the scene.
        let mut rig = Rig::new();
        rig.nodes[1]["children"] = json!([]);
        rig.nodes[3]["children"] = json!([2]);
        invalid_model(rig.load(), "cycle");
        // The knee claimed by two parents.
        let mut rig = Rig::new();
        rig.nodes[1]["children"] = json!([2, 3]);
        invalid_model(rig.load(), "is a child of both");
    }

    #[test]
    fn joint_listed_twice() {
        let mut rig = Rig::new();
        rig.skins = json!([{"name": "legskin", "joints": [3, 3]}]);
        invalid_model(rig.load(), "lists node 3 ('knee') twice");
    }

    #[test]
    fn primitive_modes() {
        // Points only: nothing to skin.
        let mut rig = Rig::new();
        rig.mode = Some(0);
        invalid_model(rig.load(), "no triangles");
        // A strip of the 6 vertices in order gives 4 triangles, all of the strip's winding.
        let mut rig = Rig::new();
        rig.mode = Some(5);
        rig.indices = vec![0, 1, 2, 3, 4, 5];
        let m = rig.load().unwrap();
        assert_eq!(
            m.mesh.triangles,
            vec![[0, 1, 2], [2, 1, 3], [2, 3, 4], [4, 3, 5]]
        );
        let n0 = {
            let p = &m.mesh.positions;
            let t = m.mesh.triangles[0].map(|i| p[i as usize]);
            (t[1] - t[0]).cross(t[2] - t[0]).normalize()
        };
        for t in &m.mesh.triangles {
            let p = t.map(|i| m.mesh.positions[i as usize]);
            assert!(
                (p[1] - p[0])
                    .cross(p[2] - p[0])
                    .normalize()
                    .abs_diff_eq(n0, 1e-5)
            );
        }
        let mut rig = Rig::new();
        rig.indices.pop();
        invalid_model(rig.load(), "not a multiple of 3");
    }

    #[test]
    fn wrong_accessor_types_and_bounds() {
        // POSITION declared VEC4 (min/max still 3 long, so validation passes).
        let (mut doc, bin) = Rig::new().build();
        doc["accessors"][0]["type"] = json!("VEC4");
        doc["accessors"][0]["count"] = json!(4);
        doc["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64(&bin)
        ));
        let r = load_gltf_slice(
            &serde_json::to_vec(&doc).unwrap(),
            "rig.gltf",
            &GltfOptions::default(),
        );
        invalid_model(r, "POSITION: accessor 0 is VEC4 of F32, expected VEC3");
        // An accessor longer than its view.
        let (mut doc, bin) = Rig::new().build();
        doc["accessors"][0]["count"] = json!(7);
        doc["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64(&bin)
        ));
        let r = load_gltf_slice(
            &serde_json::to_vec(&doc).unwrap(),
            "rig.gltf",
            &GltfOptions::default(),
        );
        invalid_model(
            r,
            "accessor 0 needs 84 bytes of buffer view 0, which has 72",
        );
        // Weights as a byte stride smaller than an element.
        let (mut doc, bin) = Rig::new().build();
        doc["bufferViews"][3]["byteStride"] = json!(8);
        doc["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64(&bin)
        ));
        let r = load_gltf_slice(
            &serde_json::to_vec(&doc).unwrap(),
            "rig.gltf",
            &GltfOptions::default(),
        );
        invalid_model(r, "stride of 8 bytes, less than the 16-byte element");
        // An absurd count must not overflow.
        let (mut doc, bin) = Rig::new().build();
        doc["accessors"][4]["count"] = json!(u64::MAX / 2);
        doc["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64(&bin)
        ));
        let r = load_gltf_slice(
            &serde_json::to_vec(&doc).unwrap(),
            "rig.gltf",
            &GltfOptions::default(),
        );
        assert!(r.is_err());
    }

    #[test]
    fn not_gltf_truncated_and_json_errors() {
        // Deterministic pseudo-random bytes.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for len in [0usize, 1, 7, 64, 1000] {
            let bytes: Vec<u8> = (0..len)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    (state >> 24) as u8
                })
                .collect();
            let r = load_gltf_slice(&bytes, "rig.gltf", &GltfOptions::default());
            assert!(matches!(r, Err(RigError::Gltf { .. })), "{r:?}");
            // The same bytes behind a GLB magic.
            let mut glb = b"glTF".to_vec();
            glb.extend(&bytes);
            let r = load_gltf_slice(&glb, "rig.gltf", &GltfOptions::default());
            assert!(matches!(r, Err(RigError::Gltf { .. })), "{r:?}");
        }
        let glb = Rig::new().glb();
        for cut in [4, 12, 19, 20, 27, 100, glb.len() / 2, glb.len() - 1] {
            let r = load_gltf_slice(&glb[..cut], "rig.gltf", &GltfOptions::default());
            assert!(matches!(r, Err(RigError::Gltf { .. })), "cut {cut}: {r:?}");
        }
        gltf_error(
            load_gltf_slice(&glb[..100], "rig.gltf", &GltfOptions::default()),
            "truncated",
        );
        // A header that declares less than itself.
        let mut tiny = glb.clone();
        tiny[8..12].copy_from_slice(&4u32.to_le_bytes());
        gltf_error(
            load_gltf_slice(&tiny, "rig.gltf", &GltfOptions::default()),
            "less than its headers",
        );
        // JSON errors: syntax, then a document that parses but is not glTF.
        gltf_error(
            load_gltf_slice(b"{\"asset\": {", "rig.gltf", &GltfOptions::default()),
            "JSON error",
        );
        gltf_error(
            load_gltf_slice(b"{\"nodes\": 3}", "rig.gltf", &GltfOptions::default()),
            "JSON error",
        );
        let (mut doc, _) = Rig::new().build();
        doc["nodes"][1]["children"] = json!([9]);
        let r = load_gltf_slice(
            &serde_json::to_vec(&doc).unwrap(),
            "rig.gltf",
            &GltfOptions::default(),
        );
        gltf_error(r, "invalid document");
        // Every error names the model.
        assert!(
            message(load_gltf_slice(
                b"nope",
                "rig.gltf",
                &GltfOptions::default()
            ))
            .starts_with("rig.gltf: ")
        );
    }

    #[test]
    fn corrupted_numbers_and_bytes_do_not_panic() {
        let (doc, bin) = Rig::new().build();
        let uri = format!("data:application/octet-stream;base64,{}", base64(&bin));
        let fields = [
            ("accessors", "count"),
            ("accessors", "byteOffset"),
            ("accessors", "componentType"),
            ("accessors", "bufferView"),
            ("bufferViews", "byteOffset"),
            ("bufferViews", "byteLength"),
            ("bufferViews", "byteStride"),
        ];
        let values = [
            json!(0),
            json!(1),
            json!(3),
            json!(4),
            json!(5121),
            json!(5125),
            json!(1000),
            json!(u32::MAX),
        ];
        let mut tried = 0;
        for (array, field) in fields {
            for i in 0..doc[array].as_array().unwrap().len() {
                for v in &values {
                    let mut d = doc.clone();
                    d[array][i][field] = v.clone();
                    d["buffers"][0]["uri"] = json!(uri);
                    let bytes = serde_json::to_vec(&d).unwrap();
                    // Any outcome but a panic; a success must still be a sane model.
                    if let Ok(m) = load_gltf_slice(&bytes, "rig.gltf", &GltfOptions::default()) {
                        assert!(m.mesh.positions.iter().all(|p| p.is_finite()));
                    }
                    tried += 1;
                }
            }
        }
        assert!(tried > 100);
        // Flipped bytes in the GLB binary chunk.
        let glb = Rig::new().glb();
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200 {
            let mut bytes = glb.clone();
            for _ in 0..4 {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let at = (state % bytes.len() as u64) as usize;
                bytes[at] ^= (state >> 32) as u8 | 1;
            }
            if let Ok(m) = load_gltf_slice(&bytes, "rig.gltf", &GltfOptions::default()) {
                assert!(m.mesh.positions.iter().all(|p| p.is_finite()));
                assert!(
                    m.skeleton
                        .bones
                        .iter()
                        .all(|b| b.bind_transform.is_finite())
                );
            }
        }
    }

    #[test]
    fn external_and_missing_buffers() {
        let (mut doc, bin) = Rig::new().build();
        doc["buffers"][0]["uri"] = json!("leg.bin");
        let text = serde_json::to_vec(&doc).unwrap();
        gltf_error(
            load_gltf_slice(&text, "rig.gltf", &GltfOptions::default()),
            "external file 'leg.bin'",
        );
        let dir = std::env::temp_dir().join(format!("marionette-gltf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rig.gltf");
        std::fs::write(&path, &text).unwrap();
        // Missing buffer file.
        let r = load_gltf(&path, &GltfOptions::default());
        match &r {
            Err(RigError::Gltf { path: p, message }) => {
                assert_eq!(p, &path);
                assert!(message.contains("leg.bin"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        // Present: loads.
        std::fs::write(dir.join("leg.bin"), &bin).unwrap();
        let model = load_gltf(&path, &GltfOptions::default()).unwrap();
        assert_eq!(model, Rig::new().load().unwrap().with_source(&path));
        // Too short.
        std::fs::write(dir.join("leg.bin"), &bin[..bin.len() / 2]).unwrap();
        gltf_error(
            load_gltf(&path, &GltfOptions::default()),
            "the document declares",
        );
        // A URI whose percent-encoding is not UTF-8.
        doc["buffers"][0]["uri"] = json!("%FF%FE.bin");
        std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
        gltf_error(load_gltf(&path, &GltfOptions::default()), "percent-encoded");
        // No file at all.
        let missing = dir.join("nothing.glb");
        assert!(matches!(
            load_gltf(&missing, &GltfOptions::default()),
            Err(RigError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    trait WithSource {
        fn with_source(self, path: &Path) -> Self;
    }

    impl WithSource for SkinnedModel {
        fn with_source(mut self, path: &Path) -> Self {
            self.source = path.display().to_string();
            self
        }
    }

    #[test]
    fn animation_edge_cases() {
        // Step and cubic-spline samplers: values kept, tangents dropped.
        let (mut doc, mut bin) = Rig::new().build();
        let mut d = Data {
            bin: std::mem::take(&mut bin),
            views: serde_json::from_value(doc["bufferViews"].clone()).unwrap(),
            accessors: serde_json::from_value(doc["accessors"].clone()).unwrap(),
        };
        let times = d.f32s(&[0.0, 2.0], "SCALAR", 1);
        let cubic = d.f32s(
            &[
                9.0, 9.0, 9.0, 0.0, 100.0, 0.0, 9.0, 9.0, 9.0, //
                9.0, 9.0, 9.0, 0.0, 120.0, 0.0, 9.0, 9.0, 9.0,
            ],
            "VEC3",
            3,
        );
        let scales = d.f32s(&[1.0, 1.0, 1.0, 2.0, 2.0, 2.0], "VEC3", 3);
        let late = d.f32s(&[0.0, 3.0], "SCALAR", 1);
        doc["animations"][0]["samplers"] = json!([
            {"input": times, "output": cubic, "interpolation": "CUBICSPLINE"},
            {"input": late, "output": scales, "interpolation": "STEP"},
            {"input": times, "output": cubic, "interpolation": "CUBICSPLINE"}
        ]);
        doc["animations"][0]["channels"] = json!([
            {"sampler": 0, "target": {"node": 2, "path": "translation"}},
            {"sampler": 1, "target": {"node": 3, "path": "scale"}},
            {"sampler": 0, "target": {"node": 1, "path": "translation"}},
            {"sampler": 2, "target": {"node": 2, "path": "translation"}}
        ]);
        doc["accessors"] = json!(d.accessors);
        doc["bufferViews"] = json!(d.views);
        doc["buffers"] = json!([{"byteLength": d.bin.len(),
            "uri": format!("data:application/octet-stream;base64,{}", base64(&d.bin))}]);
        let bytes = serde_json::to_vec(&doc).unwrap();
        let model = load_gltf_slice(&bytes, "rig.gltf", &GltfOptions::default()).unwrap();
        let step = &model.animations[0];
        // The scale channel's last key (3 s) counts for the duration; the wrapper's channel
        // and the duplicate hip channel are ignored.
        assert_eq!(step.duration, 3.0);
        assert_eq!(step.tracks.len(), 1);
        let hip = &step.tracks[0];
        assert_eq!(hip.translations.len(), 2);
        assert!(hip.translations[1].1.abs_diff_eq(1.2 * Vec3::Y, 1e-6));
        assert_eq!(hip.translations[1].0, 2.0);
        // Values and times that do not match.
        doc["animations"][0]["samplers"][0]["interpolation"] = json!("LINEAR");
        let r = load_gltf_slice(
            &serde_json::to_vec(&doc).unwrap(),
            "rig.gltf",
            &GltfOptions::default(),
        );
        invalid_model(r, "6 key values for 2 key times");
    }
}
