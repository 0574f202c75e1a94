//! The physics crate's typed errors.

use thiserror::Error;

use crate::shape::{HullError, TriMeshError};

/// Everything that can go wrong when building or stepping a physics world.
///
/// A function that returns an error leaves the world as it was.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PhysicsError {
    /// A time step that is zero, negative or not finite.
    #[error("invalid time step {0} s: it must be finite and positive")]
    InvalidTimeStep(f32),
    /// A value that must be finite was NaN or infinite.
    #[error("{what} of entity {entity:?} is not finite")]
    NonFinite {
        /// Which quantity (for example "pose", "linear velocity", "force").
        what: &'static str,
        /// The entity it belongs to.
        entity: hecs::Entity,
    },
    /// A mass outside [`MIN_MASS`](crate::components::MIN_MASS) ..=
    /// [`MAX_MASS`](crate::components::MAX_MASS) (zero, negative, not finite, or absurd).
    #[error("invalid mass {0} kg: it must be between 1e-6 and 1e9 kg")]
    InvalidMass(f32),
    /// Inertia with a zero, negative or non-finite principal moment.
    #[error("invalid inertia {0:?} kg m^2: principal moments must be finite and positive")]
    InvalidInertia([f32; 3]),
    /// A joint names an entity that has no rigid body.
    #[error("joint {joint:?} names entity {body:?}, which is not a rigid body")]
    MissingBody {
        /// The joint entity.
        joint: hecs::Entity,
        /// The missing body.
        body: hecs::Entity,
    },
    /// A joint connects a body to itself.
    #[error("joint {0:?} connects a body to itself")]
    SelfJoint(hecs::Entity),
    /// A joint's limits are inverted or not finite.
    #[error("joint {joint:?}: invalid limit on {axis}: {reason}")]
    InvalidJointLimit {
        /// The joint entity.
        joint: hecs::Entity,
        /// Which axis, for example "angular x".
        axis: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A static-only shape (plane, triangle mesh) on a body that is not static.
    #[error("entity {0:?}: planes and triangle meshes can only belong to static bodies")]
    StaticOnlyShape(hecs::Entity),
    /// A shape with a non-positive or non-finite size.
    #[error("invalid shape: {0}")]
    InvalidShape(String),
    /// A degenerate convex hull.
    #[error(transparent)]
    Hull(#[from] HullError),
    /// A malformed triangle mesh.
    #[error(transparent)]
    TriMesh(#[from] TriMeshError),
    /// An entity that does not exist or lacks the component asked for.
    #[error("entity {0:?} is not a rigid body of this world")]
    NoSuchBody(hecs::Entity),
    /// A [`Settings`](crate::Settings) field out of its range.
    #[error("invalid settings: {0}")]
    InvalidSettings(String),
    /// The check after a step tripped (see [`StepChecks`](crate::StepChecks)): the step was
    /// taken, and this body is in a state no sane simulation reaches.
    #[error("after step {step}: body {entity:?}: {reason}")]
    StepCheck {
        /// The number of the step that tripped it (0 for the first step of a context).
        step: u64,
        /// The body.
        entity: hecs::Entity,
        /// What is wrong, with its values.
        reason: String,
    },
    /// A scene query with an input it cannot answer (a non-finite or zero direction, a
    /// non-finite origin, pose or box, a negative or NaN distance).
    #[error("invalid query: {0}")]
    InvalidQuery(String),
    /// A snapshot restored into a world whose entities no longer match it.
    #[error("snapshot does not match the world: {0}")]
    SnapshotMismatch(String),
}
