//! The protective-fall controller: when nothing can recover the stance, the arms reach
//! towards the fall and the head is held off the ground, so the hands, not the chest or the
//! face, meet the ground first.
//!
//! - **Bid**: the character is falling — the capture point more than `trigger_excursion`
//!   outside the support polygon, or no foot on the ground, or the pelvis tilted past
//!   `trigger_tilt_deg` — and the centre of mass still above `min_com_height`: 0.6 (above the
//!   ragdoll's 0.1, below a standing controller's confident bid).
//! - **Arms**: each upper arm is turned, by an explicit PD torque across the shoulder in the
//!   world frame (about the arm's own inertia, with gravity compensation; an implicit drive
//!   would see only the upper arm's inertia and be capped by the solver far below what
//!   swings a whole arm), to point along the fall direction `reach_down_deg` below the
//!   horizontal; the elbows are held slightly bent (`elbow_flex_deg`) so the arms give on
//!   impact instead of locking. Only the swing across the bone is driven and damped (the
//!   arm's spin about its bone has a fiftieth of that inertia), the torque is applied across
//!   the clavicle too (its reaction lands on the trunk, not on the light clavicle), and an arm
//!   that touches the ground posts: it is held in the direction it touched in rather than
//!   pressed on towards the reach.
//! - **Head**: the neck and head joints are held at their posture at activation (a frequency
//!   drive of `head_hertz`), which keeps the head from whipping into the ground.
//! - **Succeeds** once the body lies on the ground (a body other than a foot touching it and
//!   the COM slower than `rest_speed`) or after `max_time_s`; it never fails (there is
//!   nothing to hand over to but the ragdoll).

use glam::{Quat, Vec2, Vec3};
use marionette_physics::{Joint, OrientationDrive, Pose, Spring};
use serde::{Deserialize, Serialize};

use crate::balance::human_torque_cap;
use crate::controller::{ControlContext, Controller, Goal, Status};
use crate::error::{ControllerError, check_params};

/// The protective-fall controller's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProtectiveFallParams {
    /// A capture point this far outside the support polygon is a fall (m).
    pub trigger_excursion: f32,
    /// A pelvis tilted this far is a fall (degrees).
    pub trigger_tilt_deg: f32,
    /// Below this COM height the fall is over: it does not bid (m).
    pub min_com_height: f32,
    /// The arms point along the fall direction this far below the horizontal (degrees).
    pub reach_down_deg: f32,
    /// Natural frequency of the arms' swing (Hz).
    pub arm_hertz: f32,
    /// Elbow flexion held during the fall (degrees).
    pub elbow_flex_deg: f32,
    /// Natural frequency of the neck and head hold (Hz).
    pub head_hertz: f32,
    /// COM speed below which the body is at rest on the ground (m/s).
    pub rest_speed: f32,
    /// Longest it holds the body (s).
    pub max_time_s: f32,
}

impl Default for ProtectiveFallParams {
    fn default() -> Self {
        ProtectiveFallParams {
            trigger_excursion: 0.1,
            trigger_tilt_deg: 20.0,
            min_com_height: 0.5,
            reach_down_deg: 45.0,
            arm_hertz: 4.0,
            elbow_flex_deg: 20.0,
            head_hertz: 3.0,
            rest_speed: 0.1,
            max_time_s: 3.0,
        }
    }
}

impl ProtectiveFallParams {
    fn validate(&self) -> Result<(), ControllerError> {
        check_params(
            "protective fall",
            &[],
            &[
                ("trigger_excursion", self.trigger_excursion),
                ("trigger_tilt_deg", self.trigger_tilt_deg),
                ("min_com_height", self.min_com_height),
                ("reach_down_deg", self.reach_down_deg),
                ("arm_hertz", self.arm_hertz),
                ("elbow_flex_deg", self.elbow_flex_deg),
                ("head_hertz", self.head_hertz),
                ("rest_speed", self.rest_speed),
                ("max_time_s", self.max_time_s),
            ],
        )
    }
}

/// One arm: the shoulder joint (clavicle to upper arm) and the elbow (upper arm to forearm).
#[derive(Clone, Copy, Debug)]
struct Arm {
    shoulder: usize,
    elbow: Option<usize>,
    /// The joint above the shoulder (the clavicle's, to the chest), if any: the shoulder's
    /// torque is applied across it too, so its reaction lands on the heavy trunk rather than
    /// on the light clavicle.
    clavicle: Option<usize>,
    /// The upper arm's direction (world) when the arm first touched the ground: from then on
    /// the arm is held there, posted, instead of reaching on.
    posted: Option<Vec3>,
}

/// Reaches with the arms into a fall; see the module documentation.
///
/// ```
/// use marionette_controllers::{Controller, ProtectiveFallController, ProtectiveFallParams};
///
/// let fall = ProtectiveFallController::new(ProtectiveFallParams::default()).unwrap();
/// assert_eq!(fall.name(), "protective_fall");
/// let bad = ProtectiveFallParams { arm_hertz: f32::NAN, ..Default::default() };
/// assert!(ProtectiveFallController::new(bad).is_err());
/// ```
#[derive(Clone, Debug)]
pub struct ProtectiveFallController {
    params: ProtectiveFallParams,
    arms: Vec<Arm>,
    /// Neck and head joints with their posture at activation.
    head: Vec<(usize, Quat)>,
    start: f32,
    /// The horizontal direction of the fall (world XZ, unit), fixed at activation.
    pub direction: Option<Vec2>,
}

/// Holds joint `j` at the relative rotation `target` with a critically damped frequency drive
/// of `hertz`, capped at the child's human strength.
fn hold_joint(
    ctx: &mut ControlContext,
    j: usize,
    target: Quat,
    hertz: f32,
) -> Result<(), ControllerError> {
    let c = ctx.character();
    let drive = OrientationDrive {
        target,
        target_angular_velocity: Vec3::ZERO,
        spring: Spring::Frequency {
            hertz,
            damping_ratio: 1.0,
        },
        max_torque: human_torque_cap(&c.part_names[c.joint_parts[j].1]),
    };
    ctx.set_orientation_drive(j, Some(drive))
}

/// World position of a joint's anchor on its parent body.
fn anchor(world: &hecs::World, joint: hecs::Entity) -> Option<Vec3> {
    let j = world.get::<&Joint>(joint).ok()?;
    let pa = *world.get::<&Pose>(j.body_a).ok()?;
    Some(pa.transform_point(j.local_frame_a.position))
}

impl ProtectiveFallController {
    /// A protective-fall controller with `params`. Errors: a parameter that is not finite
    /// or negative.
    pub fn new(params: ProtectiveFallParams) -> Result<Self, ControllerError> {
        params.validate()?;
        Ok(ProtectiveFallController {
            params,
            arms: Vec::new(),
            head: Vec::new(),
            start: 0.0,
            direction: None,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &ProtectiveFallParams {
        &self.params
    }

    /// The direction the body falls in (world XZ), when it falls.
    fn falling(&self, ctx: &ControlContext) -> Option<Vec2> {
        let s = ctx.state();
        let p = &self.params;
        if s.com_height < p.min_com_height {
            return None;
        }
        let velocity = Vec2::new(s.com_velocity.x, s.com_velocity.z);
        let excursion = -s.capture_point_to_support_edge;
        let airborne = s.feet_on_ground.iter().all(|&f| !f);
        let tilted = s.trunk_tilt > p.trigger_tilt_deg.to_radians();
        if !(excursion > p.trigger_excursion || airborne || tilted) {
            return None;
        }
        // Where the body is going: the capture point's side of the polygon, or the COM's
        // velocity when there is no polygon.
        let towards = match s.support.centre() {
            Some(c) => s.capture_point - c,
            None => velocity,
        };
        (towards.length_squared() > 1e-8).then(|| towards.normalize())
    }
}

impl Controller for ProtectiveFallController {
    fn name(&self) -> &str {
        "protective_fall"
    }

    fn bid(&self, ctx: &ControlContext, _goal: &Goal) -> f32 {
        if self.falling(ctx).is_some() {
            0.6
        } else {
            0.0
        }
    }

    fn status(&self, ctx: &ControlContext) -> Status {
        let s = ctx.state();
        let lying =
            !s.non_foot_contacts.is_empty() && s.com_velocity.length() < self.params.rest_speed;
        if lying || s.time - self.start >= self.params.max_time_s {
            Status::Succeeded
        } else {
            Status::Running
        }
    }

    fn activate(&mut self, ctx: &mut ControlContext) -> Result<(), ControllerError> {
        let c = ctx.character();
        let s = ctx.state();
        self.direction = self.falling(ctx).or_else(|| {
            let f = c.facing();
            Some(Vec2::new(f.x, f.z))
        });
        self.arms.clear();
        self.head.clear();
        for j in 0..c.joints.len() {
            let child = &c.part_names[c.joint_parts[j].1];
            if child.starts_with("upper_arm") {
                let elbow = (0..c.joints.len()).find(|&k| {
                    c.joint_parts[k].0 == c.joint_parts[j].1
                        && c.part_names[c.joint_parts[k].1].starts_with("forearm")
                });
                let clavicle =
                    (0..c.joints.len()).find(|&k| c.joint_parts[k].1 == c.joint_parts[j].0);
                self.arms.push(Arm {
                    shoulder: j,
                    elbow,
                    clavicle,
                    posted: None,
                });
            } else if child == "neck" || child == "head" {
                let relative = s.joints.get(j).map_or(Quat::IDENTITY, |js| js.relative);
                self.head.push((j, relative));
            }
        }
        self.start = s.time;
        Ok(())
    }

    fn step(&mut self, ctx: &mut ControlContext, dt: f32) -> Result<(), ControllerError> {
        let Some(dir) = self.direction else {
            return Ok(());
        };
        let c = ctx.character();
        let s = ctx.state();
        let p = &self.params;
        let gravity = ctx.physics().settings.gravity;
        let down = p.reach_down_deg.to_radians();
        let reach = (Vec3::new(dir.x, 0.0, dir.y) * down.cos() - Vec3::Y * down.sin()).normalize();
        let w = std::f32::consts::TAU * p.arm_hertz;
        for arm in &mut self.arms {
            let (parent, upper) = c.joint_parts[arm.shoulder];
            let Some(elbow_joint) = arm.elbow else {
                continue;
            };
            let shoulder = anchor(ctx.world(), c.joints[arm.shoulder])
                .ok_or_else(|| ControllerError::MissingEntity("shoulder".into()))?;
            let elbow = anchor(ctx.world(), c.joints[elbow_joint])
                .ok_or_else(|| ControllerError::MissingEntity("elbow".into()))?;
            let bone = (elbow - shoulder).normalize_or_zero();
            let sub = &c.child_subtree[arm.shoulder];
            // Once the arm touches the ground it posts: held where it touched, so that it
            // carries the trunk down instead of pressing on towards `reach` (which pressed a
            // light hand between the ground and the shoulder's torque: chatter).
            if arm.posted.is_none() && sub.iter().any(|part| s.non_foot_contacts.contains(part)) {
                arm.posted = Some(bone);
            }
            // Turn the upper arm so that its bone points along `reach` (or where it posted).
            let turn = Quat::from_rotation_arc(bone, arm.posted.unwrap_or(reach));
            let error = turn.to_scaled_axis();
            let (m, com) = s.mass_and_com(c, sub);
            let inertia = m * (com - shoulder).length_squared().max(0.02 * 0.02);
            // Only the swing across the bone is driven (and damped): `inertia` is the arm's
            // swing inertia, and damping its spin about the bone with it — 50 times what
            // that spin's inertia is — made the explicit damping overshoot, frame after frame,
            // until the solver's speed clamp held the hand at 100 rad/s.
            let relative = s.body_velocities[upper].angular - s.body_velocities[parent].angular;
            let rate = relative - bone * relative.dot(bone);
            let hold = -(com - shoulder).cross(gravity * m);
            // The torque is held for the whole frame, and it acts on the upper arm first: with
            // the elbow giving, what it turns can be as little as the upper arm alone (about a
            // quarter of the arm's inertia). Gains set on the whole arm's inertia then reversed
            // the upper arm's rate within a frame and the arms flailed at 20-45 rad/s in the
            // air until a hand hit the solver's 100 rad/s bound. So the damping may at most
            // stop the upper arm's own rate within a frame, and the spring is held to the
            // same bound (an explicit spring is stable while omega dt stays below 2).
            let (m_upper, com_upper) = s.mass_and_com(c, &[upper]);
            let inertia_upper =
                4.0 / 3.0 * m_upper * (com_upper - shoulder).length_squared().max(0.02 * 0.02);
            let frame = dt.max(1e-4);
            let damping = (2.0 * w * inertia).min(inertia_upper / frame);
            let stiffness = (w * w * inertia).min(inertia_upper / (frame * frame));
            let torque = stiffness * error - damping * rate + hold;
            let cap = human_torque_cap(&c.part_names[upper]);
            let torque = torque.clamp_length_max(cap);
            ctx.add_joint_torque(arm.shoulder, torque)?;
            if let Some(k) = arm.clavicle {
                // The clavicle gets +torque and -torque (net zero), the trunk the reaction.
                ctx.add_joint_torque(k, torque)?;
            }
            // The elbow slightly bent: flexion is the joint frame's negative swing Y (the rig's
            // convention for a hinge about the frame's Y), straight at the bind pose.
            let flex = Quat::from_rotation_y(-p.elbow_flex_deg.to_radians());
            hold_joint(ctx, elbow_joint, flex, p.arm_hertz)?;
        }
        for &(j, relative) in &self.head {
            hold_joint(ctx, j, relative, p.head_hertz)?;
        }
        Ok(())
    }

    fn deactivate(&mut self, ctx: &mut ControlContext) {
        for j in 0..ctx.character().joints.len() {
            // Errors here mean the joint is gone; there is nothing left to remove then.
            let _ = ctx.reset_drives(j);
        }
        self.arms.clear();
        self.head.clear();
        self.direction = None;
    }

    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        Some(Box::new(self.clone()))
    }
}
