//! Marionette controllers: the [`Controller`] trait, the [`Supervisor`] that hands the body
//! to the best bidder each frame, the built-in [`RagdollController`] and
//! [`BalanceController`], the [`CharacterState`] they read, scene files and the push test.
//!
//! One frame of a supervised character:
//!
//! 1. **state** — [`CharacterState::update`]: COM, support polygon, capture point, joints,
//!    from the world and the last step's contacts;
//! 2. **round** — when due, every controller bids; `weight * bid` decides; the old controller
//!    is deactivated and the new one activated before the step;
//! 3. **control** — the active controller's [`Controller::step`] writes drives, joint torques
//!    and forces through its [`ControlContext`];
//! 4. **physics** — the caller steps the [`marionette_physics::PhysicsContext`].
//!
//! See `ARCHITECTURE.md` at the workspace root for where new controllers go.
#![deny(missing_docs)]

pub mod balance;
pub mod character;
pub mod controller;
pub mod error;
pub mod get_up;
pub mod pose_tracking;
pub mod protective;
pub mod pushtest;
pub mod ragdoll;
pub mod registry;
pub mod scene;
pub mod sim;
pub mod soak;
pub mod state;
pub mod stepping;
pub mod supervisor;

pub use balance::{BalanceController, BalanceParams};
pub use character::{Character, JointDrives};
pub use controller::{ControlContext, Controller, Goal, Status};
pub use error::ControllerError;
pub use get_up::{GetUpController, GetUpParams, Lying, Phase as GetUpPhase};
pub use pose_tracking::{JointClip, PoseTrackingController, PoseTrackingParams};
pub use protective::{ProtectiveFallController, ProtectiveFallParams};
pub use pushtest::{PushTestOptions, PushTestReport, run_push_test};
pub use ragdoll::RagdollController;
pub use registry::{ControllerRegistry, ModelContext};
pub use scene::SceneFile;
pub use sim::{FrameTiming, Push, SimEvent, Simulation, SimulationSnapshot, character_settings};
pub use state::{CharacterState, JointState, SupportPolygon};
pub use stepping::{SteppingController, SteppingParams};
pub use supervisor::{
    Bid, BiddingRound, RoundReason, Supervisor, SupervisorConfig, Timeline, run_supervisors,
};
