//! # marionette-physics
//!
//! Rigid bodies, convex collision and 6-DOF joints stored as entities of a [`hecs::World`],
//! solved by Marionette's own soft-step sequential-impulse solver.
//!
//! The step reads top to bottom (see [`PhysicsContext::step`]): broadphase -> narrowphase ->
//! islands -> solver substeps (integrate velocities, warm start, solve, integrate positions,
//! relax) -> restitution -> store impulses -> sleep. Awake islands are solved as independent
//! groups, in parallel on rayon when [`Settings::parallel`] is set, with bit-identical results.
#![deny(missing_docs)]
// `!(x > 0.0)` is how this crate rejects NaN along with non-positive values: keep it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod broadphase;
pub mod collider;
pub mod components;
mod contact_index;
pub mod context;
pub mod debug_draw;
pub mod error;
pub mod events;
pub mod islands;
pub mod joint;
pub mod math;
pub mod memory;
pub mod narrowphase;
pub mod query;
pub mod scenes;
pub mod settings;
pub mod shape;
pub mod shape_query;
pub mod snapshot;
pub mod solver;
pub mod validate;

pub use collider::{Collider, CollisionFilter};
pub use components::{
    BodyKind, ExternalForce, KinematicTarget, MAX_MASS, MIN_MASS, RigidBody, SleepState, Velocity,
};
pub use context::{
    Contact, PhysicsContext, PointImpulse, REUSE_ANGLE, REUSE_DISTANCE, StageTimings, StepStats,
};
pub use error::PhysicsError;
pub use events::PhysicsEvent;
pub use joint::{
    AxisMotion, Drive, Joint, JointAxis, JointMassScale, OrientationDrive, Spring, SwingLimit,
};
pub use math::Pose;
pub use memory::MemoryReport;
pub use settings::{MAX_SUBSTEPS, Settings, StepChecks};
pub use shape::{Aabb, ConvexHull, MassProperties, Shape, TriMesh};
pub use snapshot::{PhysicsSnapshot, state_hash};

pub use glam;
pub use hecs;
