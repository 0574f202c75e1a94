//! The ragdoll controller: the supervisor's default. No drives, no forces; it never fails and
//! always bids a small positive value, so the character always has a controller and falls
//! like a ragdoll when nothing better can hold it.

use crate::controller::{ControlContext, Controller, Goal, Status};
use crate::error::ControllerError;

/// The ragdoll's bid: small and positive, so any controller that can do better wins.
pub const RAGDOLL_BID: f32 = 0.1;

/// Does nothing, on purpose: the body moves under gravity, contacts and its joint limits.
#[derive(Clone, Copy, Debug, Default)]
pub struct RagdollController;

impl Controller for RagdollController {
    fn name(&self) -> &str {
        "ragdoll"
    }

    fn bid(&self, _ctx: &ControlContext, _goal: &Goal) -> f32 {
        RAGDOLL_BID
    }

    fn status(&self, _ctx: &ControlContext) -> Status {
        Status::Running
    }

    fn activate(&mut self, _ctx: &mut ControlContext) -> Result<(), ControllerError> {
        Ok(())
    }

    fn step(&mut self, _ctx: &mut ControlContext, _dt: f32) -> Result<(), ControllerError> {
        Ok(())
    }

    fn deactivate(&mut self, _ctx: &mut ControlContext) {}

    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        Some(Box::new(*self))
    }
}
