//! The controller interface: this module owns the [`Controller`] trait, the [`Goal`] a
//! character is given, a controller's [`Status`], and [`ControlContext`], the one door
//! through which a controller touches the world.
//!
//! A controller reads the whole world and the physics context's contacts, but writes only
//! its own character's joint drives, joint torques and body forces, and only finite values:
//! a NaN or an infinite value is refused with [`ControllerError::NonFinite`] and nothing is
//! written.

use glam::Vec3;
use marionette_physics::{Drive, ExternalForce, Joint, OrientationDrive, PhysicsContext};
use serde::{Deserialize, Serialize};

use crate::character::{Character, JointDrives};
use crate::error::ControllerError;
use crate::state::CharacterState;

/// The desired postconditions of a character: what the supervisor asks the controllers for.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
#[non_exhaustive]
pub enum Goal {
    /// Stay upright on both feet.
    #[default]
    Stand,
    /// Lie still (let the body come to rest).
    LieStill,
    /// Follow a named animation of the model.
    FollowAnimation {
        /// The animation's name.
        name: String,
    },
}

/// What a running controller reports about itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Working; its expected performance holds.
    Running,
    /// Its postconditions are reached.
    Succeeded,
    /// Its expected performance no longer holds.
    Failed,
}

/// A controller of a character, used as `Box<dyn Controller>`.
///
/// The supervisor calls [`bid`](Controller::bid) in every bidding round,
/// [`activate`](Controller::activate) when it wins, [`step`](Controller::step) every frame
/// while it is active, [`status`](Controller::status) every frame before the step, and
/// [`deactivate`](Controller::deactivate) when it loses control, which must remove every
/// drive and force it set.
///
/// ```
/// use marionette_controllers::{ControlContext, Controller, ControllerError, Goal, Status};
///
/// /// Lets the body go limp, like the ragdoll, but only when asked to lie still.
/// struct Limp;
///
/// impl Controller for Limp {
///     fn name(&self) -> &str { "limp" }
///     fn bid(&self, _: &ControlContext, goal: &Goal) -> f32 {
///         if *goal == Goal::LieStill { 0.5 } else { 0.0 }
///     }
///     fn status(&self, _: &ControlContext) -> Status { Status::Running }
///     fn activate(&mut self, _: &mut ControlContext) -> Result<(), ControllerError> { Ok(()) }
///     fn step(&mut self, _: &mut ControlContext, _dt: f32) -> Result<(), ControllerError> {
///         Ok(())
///     }
///     fn deactivate(&mut self, _: &mut ControlContext) {}
/// }
/// ```
pub trait Controller: Send + Sync {
    /// The name it is registered and shown under.
    fn name(&self) -> &str;
    /// How well it can reach `goal` from the current situation: 0 when its preconditions
    /// fail, otherwise a positive value (1 is a confident bid).
    fn bid(&self, ctx: &ControlContext, goal: &Goal) -> f32;
    /// Running, succeeded, or failed.
    fn status(&self, ctx: &ControlContext) -> Status;
    /// Takes control: set up drives from the current state.
    fn activate(&mut self, ctx: &mut ControlContext) -> Result<(), ControllerError>;
    /// One frame of control before the physics step of `dt` seconds.
    fn step(&mut self, ctx: &mut ControlContext, dt: f32) -> Result<(), ControllerError>;
    /// Gives control back: remove every drive and force it set.
    fn deactivate(&mut self, ctx: &mut ControlContext);
    /// A copy of this controller with its state, so that a supervised simulation can be
    /// snapshotted and restored (the push test restores every trial from one snapshot).
    /// `None` (the default) when the controller cannot be copied; snapshots then fail with a
    /// clear error.
    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        None
    }
}

/// A controller's view of the world: read access to everything, write access to its own
/// character's joint drives, joint torques and body forces.
pub struct ControlContext<'w> {
    world: &'w mut hecs::World,
    physics: &'w PhysicsContext,
    character: &'w Character,
    state: &'w CharacterState,
    goal: &'w Goal,
    controller: &'w str,
    applied: Vec<(hecs::Entity, Vec3, Vec3)>,
    time_scale: f32,
}

impl<'w> ControlContext<'w> {
    /// A context for `controller` acting on `character`.
    pub fn new(
        world: &'w mut hecs::World,
        physics: &'w PhysicsContext,
        character: &'w Character,
        state: &'w CharacterState,
        goal: &'w Goal,
        controller: &'w str,
    ) -> Self {
        ControlContext {
            world,
            physics,
            character,
            state,
            goal,
            controller,
            applied: Vec::new(),
            time_scale: 1.0,
        }
    }

    /// The context of a character whose time runs `s` times the world's (see
    /// [`Supervisor::set_time_scale`](crate::Supervisor::set_time_scale)): what the
    /// controller writes is turned into world terms — drives through
    /// [`crate::character::time_scaled_drive`], forces and torques x s^2.
    pub fn with_time_scale(mut self, s: f32) -> Self {
        self.time_scale = s;
        self
    }

    /// How fast the character's time runs against the world's (1: the same).
    pub fn time_scale(&self) -> f32 {
        self.time_scale
    }

    /// The forces and torques this context added: `(body entity, force, torque)`.
    pub fn take_applied(&mut self) -> Vec<(hecs::Entity, Vec3, Vec3)> {
        std::mem::take(&mut self.applied)
    }

    /// Takes back every force and torque this context added (for a controller that failed
    /// halfway through its step: nothing it did may act).
    pub fn undo_forces(&mut self) {
        for (e, force, torque) in std::mem::take(&mut self.applied) {
            let _ = add_external_force(self.world, e, -force, -torque);
        }
    }

    /// The world (read only).
    pub fn world(&self) -> &hecs::World {
        self.world
    }

    /// The physics context: settings, contacts, joint impulses.
    pub fn physics(&self) -> &'w PhysicsContext {
        self.physics
    }

    /// The character controlled.
    pub fn character(&self) -> &'w Character {
        self.character
    }

    /// The character's state this frame.
    pub fn state(&self) -> &'w CharacterState {
        self.state
    }

    /// The current goal.
    pub fn goal(&self) -> &'w Goal {
        self.goal
    }

    /// A copy of the character's joint `joint` as it is in the world (frames, axes, drives).
    /// Errors: an index out of range, a joint gone from the world.
    pub fn joint(&self, joint: usize) -> Result<Joint, ControllerError> {
        let e = self.joint_entity(joint)?;
        self.world
            .get::<&Joint>(e)
            .map(|j| (*j).clone())
            .map_err(|_| ControllerError::MissingEntity(format!("joint {joint}")))
    }

    fn joint_entity(&self, joint: usize) -> Result<hecs::Entity, ControllerError> {
        self.character
            .joints
            .get(joint)
            .copied()
            .ok_or_else(|| ControllerError::OutOfRange {
                controller: self.controller.to_owned(),
                what: "joint",
                index: joint,
                len: self.character.joints.len(),
            })
    }

    fn part_entity(&self, part: usize) -> Result<hecs::Entity, ControllerError> {
        self.character
            .bodies
            .get(part)
            .copied()
            .ok_or_else(|| ControllerError::OutOfRange {
                controller: self.controller.to_owned(),
                what: "part",
                index: part,
                len: self.character.bodies.len(),
            })
    }

    fn non_finite(&self, what: String) -> ControllerError {
        ControllerError::NonFinite {
            controller: self.controller.to_owned(),
            what,
        }
    }

    fn with_joint<R>(
        &mut self,
        joint: usize,
        f: impl FnOnce(&mut Joint) -> R,
    ) -> Result<R, ControllerError> {
        let e = self.joint_entity(joint)?;
        let mut j = self
            .world
            .get::<&mut Joint>(e)
            .map_err(|_| ControllerError::MissingEntity(format!("joint {joint}")))?;
        Ok(f(&mut j))
    }

    /// Sets (or with `None` removes) the whole-orientation drive of `joint`.
    pub fn set_orientation_drive(
        &mut self,
        joint: usize,
        drive: Option<OrientationDrive>,
    ) -> Result<(), ControllerError> {
        let _ = self.joint_entity(joint)?;
        if let Some(d) = &drive
            && !orientation_drive_is_valid(d)
        {
            let name = self.character.joint_name(joint).to_owned();
            return Err(self.non_finite(format!("orientation drive on '{name}'")));
        }
        let s = self.time_scale;
        let drive = drive.map(|d| crate::character::time_scaled_orientation(d, s));
        self.with_joint(joint, |j| j.orientation_drive = drive)
    }

    /// Sets (or removes) the drive of angular axis `axis` (0 twist, 1 swing Y, 2 swing Z).
    pub fn set_angular_drive(
        &mut self,
        joint: usize,
        axis: usize,
        drive: Option<Drive>,
    ) -> Result<(), ControllerError> {
        let _ = self.joint_entity(joint)?;
        if axis > 2 {
            return Err(ControllerError::config(format!("angular axis {axis} > 2")));
        }
        if let Some(d) = &drive
            && !drive_is_valid(d)
        {
            return Err(self.non_finite(format!("drive on joint {joint} axis {axis}")));
        }
        let s = self.time_scale;
        let drive = drive.map(|d| crate::character::time_scaled_drive(d, s));
        self.with_joint(joint, |j| j.angular[axis].drive = drive)
    }

    /// Restores every drive of `joint` to what it was at spawn.
    pub fn reset_drives(&mut self, joint: usize) -> Result<(), ControllerError> {
        let baseline: JointDrives =
            *self.character.baseline_drives.get(joint).ok_or_else(|| {
                ControllerError::OutOfRange {
                    controller: self.controller.to_owned(),
                    what: "joint",
                    index: joint,
                    len: self.character.joints.len(),
                }
            })?;
        self.with_joint(joint, |j| baseline.write_to(j))
    }

    /// Applies a torque (N m, world frame) across `joint` for the next step: `+torque` on
    /// the child body, `-torque` on the parent (internal: the character's momentum is kept).
    pub fn add_joint_torque(&mut self, joint: usize, torque: Vec3) -> Result<(), ControllerError> {
        let _ = self.joint_entity(joint)?;
        if !torque.is_finite() {
            let name = self.character.joint_name(joint).to_owned();
            return Err(self.non_finite(format!("joint torque on '{name}'")));
        }
        let (pa, pb) = self.character.joint_parts[joint];
        self.add_force(pb, Vec3::ZERO, torque)?;
        self.add_force(pa, Vec3::ZERO, -torque)
    }

    /// Applies a force (N, world) at a world point of body `part` for the next step.
    pub fn add_body_force(
        &mut self,
        part: usize,
        force: Vec3,
        world_point: Vec3,
    ) -> Result<(), ControllerError> {
        let _ = self.part_entity(part)?;
        if !(force.is_finite() && world_point.is_finite()) {
            let name = self.character.part_names[part].clone();
            return Err(self.non_finite(format!("force on '{name}'")));
        }
        let com = self
            .state
            .body_coms
            .get(part)
            .copied()
            .unwrap_or(world_point);
        let torque = (world_point - com).cross(force);
        self.add_force(part, force, torque)
    }

    fn add_force(&mut self, part: usize, force: Vec3, torque: Vec3) -> Result<(), ControllerError> {
        let e = self.part_entity(part)?;
        // In the character's time a force acts s^2 as hard per world second squared.
        let s2 = self.time_scale * self.time_scale;
        let (force, torque) = (force * s2, torque * s2);
        add_external_force(self.world, e, force, torque)
            .map_err(|_| ControllerError::MissingEntity(self.character.part_names[part].clone()))?;
        self.applied.push((e, force, torque));
        Ok(())
    }
}

/// Adds force and torque to an entity's [`ExternalForce`], inserting the component if absent.
pub(crate) fn add_external_force(
    world: &mut hecs::World,
    e: hecs::Entity,
    force: Vec3,
    torque: Vec3,
) -> Result<(), hecs::NoSuchEntity> {
    if let Ok(mut f) = world.get::<&mut ExternalForce>(e) {
        f.force += force;
        f.torque += torque;
        return Ok(());
    }
    world
        .insert_one(e, ExternalForce { force, torque })
        .map_err(|_| hecs::NoSuchEntity)
}

fn spring_is_valid(s: &marionette_physics::Spring) -> bool {
    match *s {
        marionette_physics::Spring::Frequency {
            hertz,
            damping_ratio,
        } => hertz.is_finite() && damping_ratio.is_finite() && hertz >= 0.0 && damping_ratio >= 0.0,
        marionette_physics::Spring::Stiffness { stiffness, damping } => {
            stiffness.is_finite() && stiffness >= 0.0 && !damping.is_nan() && damping >= 0.0
        }
    }
}

fn drive_is_valid(d: &Drive) -> bool {
    d.target_position.is_finite()
        && d.target_velocity.is_finite()
        && spring_is_valid(&d.spring)
        && !d.max_force.is_nan()
        && d.max_force >= 0.0
}

fn orientation_drive_is_valid(d: &OrientationDrive) -> bool {
    d.target.is_finite()
        && d.target_angular_velocity.is_finite()
        && spring_is_valid(&d.spring)
        && !d.max_torque.is_nan()
        && d.max_torque >= 0.0
}
