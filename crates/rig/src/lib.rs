//! # marionette-rig
//!
//! From a skinned humanoid (glTF or OBJ) to a physical puppet: one convex rigid body per bone,
//! generated from the vertices that bone moves, and a 6-DOF joint between each parent and
//! child, with limits from a human-editable file.
//!
//! The pipeline: load ([`gltf_loader`], [`obj_loader`]) a [`SkinnedModel`] -> build
//! ([`build`]) a serializable [`RagdollSettings`] (parts, hulls, masses, joints, limits) ->
//! spawn it into a `hecs::World` as a [`ragdoll::Ragdoll`]. [`limits`] reads and writes the limits file,
//! [`names`] maps bone names to the canonical ones. The way back: [`export`] records the
//! simulated motion as a [`BakedClip`] and writes the model with it as a glTF animation.
#![deny(missing_docs)]
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod animation;
pub mod build;
pub mod error;
pub mod export;
pub mod glb;
pub mod gltf_loader;
pub mod humanoid;
pub mod limits;
pub mod model;
pub mod names;
pub mod obj_loader;
pub mod ragdoll;
mod rigid;
pub mod settings;

pub use error::{ExportProblem, RigError};
pub use export::{BakedClip, write_glb, write_glb_file};
pub use model::{Animation, Bone, BoneTrack, Skeleton, SkinnedMesh, SkinnedModel};
pub use settings::{
    AngleRange, Frame, JointLimits, JointSettings, LinearRange, PartSettings, PartShape,
    RagdollSettings,
};
