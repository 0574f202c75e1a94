//! The rig crate's typed errors: every one names the file (when there is one) and what is wrong.

use std::path::PathBuf;
use thiserror::Error;

/// Everything that can go wrong when loading a model, building a ragdoll from it or
/// exporting its motion.
#[derive(Debug, Error)]
pub enum RigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The glTF importer refused the file (not glTF, truncated, JSON error, missing buffer...).
    #[error("{path}: not a valid glTF file: {message}")]
    Gltf {
        /// The file.
        path: PathBuf,
        /// What the importer said.
        message: String,
    },
    /// The OBJ loader refused the file.
    #[error("{path}: not a valid OBJ file: {message}")]
    Obj {
        /// The file.
        path: PathBuf,
        /// What the loader said.
        message: String,
    },
    /// The model is readable but unusable as a skinned humanoid.
    #[error("{path}: {message}")]
    InvalidModel {
        /// The file (or the model's name when it came from memory).
        path: PathBuf,
        /// What is wrong, and where.
        message: String,
    },
    /// A settings file (limits, properties, skeleton, name mapping) is malformed.
    #[error("{path}: {message}")]
    InvalidSettings {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where (line, bone, field).
        message: String,
    },
    /// The model is larger than the rig accepts (see [`MAX_BONES`](crate::model::MAX_BONES)
    /// and [`MAX_VERTICES`](crate::model::MAX_VERTICES)): refused before the work starts.
    #[error("{path}: {count} {what} is more than the {limit} the rig accepts")]
    TooLarge {
        /// The file (or the model's name when it came from memory).
        path: PathBuf,
        /// What there is too much of ("bones", "vertices", ...).
        what: &'static str,
        /// How many there are.
        count: usize,
        /// The limit.
        limit: usize,
    },
    /// The file could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A baked clip (or the GLB it would make) cannot be exported; the model itself is
    /// checked too, and its problems are [`RigError::InvalidModel`].
    #[error("cannot export clip '{clip}': {problem}")]
    Export {
        /// The clip's name.
        clip: String,
        /// What is wrong.
        problem: ExportProblem,
    },
    /// The physics engine refused something built from the model.
    #[error("{context}: {source}")]
    Physics {
        /// What was being built (for example "body for bone upper_arm_l").
        context: String,
        /// The physics error.
        source: marionette_physics::PhysicsError,
    },
}

/// Why a baked clip cannot be written as a glTF animation ([`RigError::Export`]).
#[derive(Clone, Debug, Error, PartialEq)]
pub enum ExportProblem {
    /// The clip has no frame.
    #[error("the clip has no frame")]
    EmptyClip,
    /// The clip has a different number of frame times and frames of matrices.
    #[error("{times} frame times for {frames} frames of bone matrices")]
    FrameCount {
        /// Frame times.
        times: usize,
        /// Frames of bone matrices.
        frames: usize,
    },
    /// A frame does not have one matrix per bone of the skeleton.
    #[error("frame {frame} has {matrices} bone matrices, the skeleton has {bones} bones")]
    BoneCount {
        /// The frame (0-based).
        frame: usize,
        /// Matrices in that frame.
        matrices: usize,
        /// Bones in the skeleton.
        bones: usize,
    },
    /// A frame time is not finite, negative, or not after the previous frame's.
    #[error("frame {frame} is at t = {time} s: times must be finite, >= 0 and strictly increasing")]
    FrameTime {
        /// The frame (0-based).
        frame: usize,
        /// Its time (s).
        time: f32,
    },
    /// A bone-to-world matrix holds a NaN or an infinity.
    #[error("frame {frame}: the matrix of bone '{bone}' is not finite")]
    NonFiniteTransform {
        /// The frame (0-based).
        frame: usize,
        /// The bone's name.
        bone: String,
    },
    /// A bone-to-world matrix has no rotation in it (a zero or collapsed axis).
    #[error("frame {frame}: the matrix of bone '{bone}' is degenerate (no rotation)")]
    DegenerateTransform {
        /// The frame (0-based).
        frame: usize,
        /// The bone's name.
        bone: String,
    },
    /// The GLB would exceed the container's 4 GiB limit.
    #[error("the GLB would be {bytes} bytes, over the format's 4 GiB limit")]
    TooLarge {
        /// Its size.
        bytes: u64,
    },
    /// The glTF document given to the GLB writer is not a JSON object.
    #[error("the glTF document is not a JSON object")]
    NotAnObject,
}

impl RigError {
    /// A [`RigError::TooLarge`] unless `count <= limit`.
    pub(crate) fn check_size(
        path: impl Into<PathBuf>,
        what: &'static str,
        count: usize,
        limit: usize,
    ) -> Result<(), RigError> {
        if count <= limit {
            Ok(())
        } else {
            Err(RigError::TooLarge {
                path: path.into(),
                what,
                count,
                limit,
            })
        }
    }

    /// An [`RigError::InvalidModel`] for `path`.
    pub fn model(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        RigError::InvalidModel {
            path: path.into(),
            message: message.into(),
        }
    }

    /// An [`RigError::InvalidSettings`] for `path`.
    pub fn settings(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        RigError::InvalidSettings {
            path: path.into(),
            message: message.into(),
        }
    }
}
