//! The loaded model, independent of its file format: a skeleton in its bind pose, a skinned
//! mesh, and animation clips. Everything is in the model space of the bind pose, in metres,
//! Y up (loaders convert units, wrapper nodes and up axes on the way in).

use glam::{Mat4, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// One bone of a skeleton.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bone {
    /// The bone's name in the source file.
    pub name: String,
    /// Index of the parent bone, `None` for a root. Parents come before children.
    pub parent: Option<usize>,
    /// Bone-to-model transform in the bind pose (for glTF: the inverse of the inverse bind
    /// matrix, taken to model space). Its translation is the bone's head (joint position).
    pub bind_transform: Mat4,
    /// The bone's rest transform relative to its parent (the node's local transform), used
    /// as the reference for animation.
    pub rest_local: Mat4,
}

impl Bone {
    /// The bone's head (joint position) in model space (m).
    pub fn head(&self) -> Vec3 {
        self.bind_transform.w_axis.truncate()
    }
}

/// A skeleton: bones with parents before children.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    /// The bones.
    pub bones: Vec<Bone>,
}

impl Skeleton {
    /// Index of the bone named `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.bones.iter().position(|b| b.name == name)
    }

    /// Indices of the children of bone `i`.
    pub fn children(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        self.bones
            .iter()
            .enumerate()
            .filter(move |(_, b)| b.parent == Some(i))
            .map(|(k, _)| k)
    }
}

/// Maximum bone influences kept per vertex.
pub const MAX_INFLUENCES: usize = 8;

/// Most bones a model may have. Loaders and [`build_ragdoll`](crate::build::build_ragdoll)
/// refuse more with [`RigError::TooLarge`](crate::RigError::TooLarge) before doing the work.
/// Building scales linearly (about 1.7 ms a bone on a 2-core machine): a model at both this
/// and [`MAX_VERTICES`] builds in about 7 s and 0.4 GB, measured with a synthetic model
/// (`crates/rig/tests/resource_limits.rs` checks the refusals and a model at the limits).
pub const MAX_BONES: usize = 1024;

/// Most skinned-mesh vertices a model may have (4 Mi); see [`MAX_BONES`].
pub const MAX_VERTICES: usize = 1 << 22;

/// Most vertex-to-bone distance tests the OBJ loader's nearest-bone binding may make
/// (vertices x bones, 2^28, about 3 s): beyond it the model is refused, since a skin with
/// weights (glTF) binds in linear time.
pub const MAX_OBJ_BINDINGS: usize = 1 << 28;

/// A skinned triangle mesh in the bind pose.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkinnedMesh {
    /// Vertex positions in model space (m).
    pub positions: Vec<Vec3>,
    /// Vertex normals in model space (unit), or empty.
    pub normals: Vec<Vec3>,
    /// Per vertex, up to [`MAX_INFLUENCES`] `(bone index, weight)` pairs, the unused ones
    /// `(0, 0.0)`. Weights are as in the file: they need not sum to 1.
    pub influences: Vec<[(u32, f32); MAX_INFLUENCES]>,
    /// Triangles (indices into `positions`).
    pub triangles: Vec<[u32; 3]>,
}

/// One animated bone: keyframes of its local transform (relative to its parent).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BoneTrack {
    /// The bone.
    pub bone: usize,
    /// Rotation keys: time (s) and local rotation.
    pub rotations: Vec<(f32, Quat)>,
    /// Translation keys: time (s) and local translation (model units converted to m).
    pub translations: Vec<(f32, Vec3)>,
}

/// An animation clip.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Animation {
    /// Clip name.
    pub name: String,
    /// Duration (s).
    pub duration: f32,
    /// Tracks, at most one per bone.
    pub tracks: Vec<BoneTrack>,
}

/// A skinned model: skeleton, mesh and clips, in metres, Y up.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkinnedModel {
    /// Where it came from (a path, or a name for models built in memory).
    pub source: String,
    /// The skeleton in its bind pose.
    pub skeleton: Skeleton,
    /// The skinned mesh.
    pub mesh: SkinnedMesh,
    /// Animation clips.
    pub animations: Vec<Animation>,
}
