//! The pose-tracking controller: follows a keyframed animation clip with joint drives, so the
//! character moves as animated and still reacts to pushes.
//!
//! This module owns [`JointClip`] (a clip of the model resampled as every body's model-space
//! rotation, from which each joint's target relative rotation follows), and
//! [`PoseTrackingController`].
//!
//! - **Targets**: at clip time `t` the target of joint `j` (parts `a`, `b`, joint frames `fa`,
//!   `fb` on them) is `conj(R_a(t) fa) (R_b(t) fb)`, the relative rotation the joint measures
//!   when the bodies are posed as the animation poses their bones; its target angular
//!   velocity is the finite difference of two samples, in the target frame (the drive's
//!   convention). Each tracked joint gets an implicit orientation drive of stiffness
//!   `strength * stiffness_scale * m g l` (the mass the joint moves and its lever arm, as the
//!   balance controller sizes its posture), critically damped about `m l^2`, capped at human
//!   joint strength: so it gives under a push instead of being a kinematic puppet.
//! - **Per-part strength**: [`PoseTrackingParams::strength`] scales the drives by part-name
//!   prefix (`"forearm" = 0.5` softens both forearms; 0 leaves a part limp).
//! - **Lower body**: with `balance_legs` (the default) the legs are not tracked; an inner
//!   [`BalanceController`] holds them in their stance posture and runs the ankle strategy, so
//!   the upper body follows the clip while the legs keep the character standing (the
//!   thesis's upper- and lower-body controllers combined). Its preconditions are this
//!   controller's, and its failure is this controller's failure.
//! - **Fails** when the mean tracking error of the tracked joints stays above
//!   `fail_error_deg` for `fail_time` (a push the drives cannot ride out), when the pelvis
//!   tilts past `fail_tilt_deg`, or when the balancing legs fail. A clip that does not loop
//!   succeeds at its end.

use std::collections::BTreeMap;
use std::sync::Arc;

use glam::{Quat, Vec3};
use marionette_physics::{OrientationDrive, Spring};
use marionette_rig::{RagdollSettings, SkinnedModel};
use serde::{Deserialize, Serialize};

use crate::balance::{BalanceController, BalanceParams, human_torque_cap};
use crate::controller::{ControlContext, Controller, Goal, Status};
use crate::error::{ControllerError, check_params};

/// A clip resampled at a fixed rate as every part's model-space body rotation.
#[derive(Clone, Debug, PartialEq)]
pub struct JointClip {
    /// The animation's name.
    pub name: String,
    /// Duration (s).
    pub duration: f32,
    /// Samples per second.
    pub rate_hz: f32,
    /// Per sample, per part (in the settings' part order): the body's model-space rotation.
    body_rotations: Vec<Vec<Quat>>,
}

/// Rotation of a rigid 4x4 transform (scale stripped), normalised.
fn rotation_of(m: &glam::Mat4) -> Quat {
    let (_, r, _) = m.to_scale_rotation_translation();
    r.normalize()
}

/// Most part rotations a [`JointClip`] holds (samples times parts): 4 Mi quaternions, 64 MiB.
pub const MAX_CLIP_SAMPLES: usize = 1 << 22;

impl JointClip {
    /// Resamples animation `clip` of `model` (the model `settings` were built from) at
    /// `rate_hz`.
    ///
    /// Errors ([`ControllerError::InvalidConfig`]): no animation of that name, a rate that is not
    /// finite and positive, a skeleton that does not match the settings, a pose that is not
    /// finite, a clip that would take more than [`MAX_CLIP_SAMPLES`] samples of every part
    /// (64 MiB of rotations: at 60 Hz, about 45 minutes of a 19-part humanoid).
    pub fn from_model(
        model: &SkinnedModel,
        settings: &RagdollSettings,
        clip: &str,
        rate_hz: f32,
    ) -> Result<JointClip, ControllerError> {
        let index = crate::character::clip_index(model, clip)?;
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(ControllerError::config(format!(
                "clip sample rate {rate_hz} Hz: must be finite and positive"
            )));
        }
        let bones = &settings.skeleton.bones;
        if model.skeleton.bones.len() != bones.len() {
            return Err(ControllerError::config(format!(
                "the model has {} bones, the ragdoll settings {}",
                model.skeleton.bones.len(),
                bones.len()
            )));
        }
        let duration = model.animations[index].duration.max(0.0);
        // At least two samples, so that a velocity can be taken from them. A clip is refused
        // before its samples are allocated: its duration comes from the file's key times.
        let samples_f = (duration * rate_hz).ceil() + 1.0;
        let budget = MAX_CLIP_SAMPLES / settings.parts.len().max(1);
        if samples_f.is_nan() || samples_f > budget as f32 {
            return Err(ControllerError::config(format!(
                "clip '{clip}' lasts {duration} s: {samples_f} samples at {rate_hz} Hz of {} parts \
                 exceed the pose tracker's {MAX_CLIP_SAMPLES} part samples",
                settings.parts.len()
            )));
        }
        let samples = (samples_f as usize).max(2);
        let mut body_rotations = Vec::with_capacity(samples);
        for k in 0..samples {
            let t = (k as f32 / rate_hz).min(duration);
            let bone_to_model = marionette_rig::animation::pose_at(model, index, t);
            let mut row = Vec::with_capacity(settings.parts.len());
            for part in &settings.parts {
                let (Some(m), Some(bone)) = (bone_to_model.get(part.bone), bones.get(part.bone))
                else {
                    return Err(ControllerError::config(format!(
                        "part '{}' names bone {} of {}",
                        part.name,
                        part.bone,
                        bones.len()
                    )));
                };
                // body = bone pose * inverse(bind) * body frame, as the rig places bodies.
                let q = rotation_of(m)
                    * rotation_of(&bone.bind_transform).conjugate()
                    * part.body_frame.rotation;
                if !q.is_finite() {
                    return Err(ControllerError::config(format!(
                        "clip '{clip}' at {t} s: the pose of part '{}' is not finite",
                        part.name
                    )));
                }
                row.push(q.normalize());
            }
            body_rotations.push(row);
        }
        Ok(JointClip {
            name: clip.to_owned(),
            duration,
            rate_hz,
            body_rotations,
        })
    }

    /// Number of parts per sample.
    pub fn parts(&self) -> usize {
        self.body_rotations.first().map_or(0, Vec::len)
    }

    /// Part `part`'s model-space rotation at clip time `t` (clamped to the clip), spherically
    /// interpolated between samples.
    pub fn body_rotation(&self, part: usize, t: f32) -> Quat {
        let last = self.body_rotations.len() - 1;
        let x = (t.clamp(0.0, self.duration) * self.rate_hz).max(0.0);
        let k = (x.floor() as usize).min(last);
        let u = (x - k as f32).clamp(0.0, 1.0);
        let a = self.body_rotations[k][part];
        let b = self.body_rotations[(k + 1).min(last)][part];
        a.slerp(b, u)
    }
}

/// The pose-tracking controller's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseTrackingParams {
    /// The animation to follow; the controller bids on `Goal::FollowAnimation` of this name.
    pub clip: String,
    /// Whether the clip starts over at its end (otherwise the controller succeeds there).
    pub looping: bool,
    /// How fast the clip plays (1: as keyed).
    pub playback_speed: f32,
    /// Clip time at activation (s): where in the clip the tracking starts.
    pub start_s: f32,
    /// Drive stiffness in units of the joint's gravitational stiffness `m g l`.
    pub stiffness_scale: f32,
    /// Damping ratio of the drives (about the moved mass's inertia `m l^2`).
    pub damping_ratio: f32,
    /// Smallest drive stiffness (N m / rad), for joints that move almost nothing.
    pub min_stiffness: f32,
    /// Strength per part-name prefix (the longest matching prefix wins; unmatched parts 1).
    pub strength: BTreeMap<String, f32>,
    /// Legs balance (the inner balance controller) instead of tracking the clip.
    pub balance_legs: bool,
    /// The inner balance controller's parameters.
    pub balance: BalanceParams,
    /// Mean tracking error of the tracked joints at which it fails (degrees)...
    pub fail_error_deg: f32,
    /// ... when it lasts this long (s).
    pub fail_time: f32,
    /// Pelvis tilt at which it fails (degrees).
    pub fail_tilt_deg: f32,
}

impl Default for PoseTrackingParams {
    fn default() -> Self {
        PoseTrackingParams {
            clip: String::new(),
            looping: true,
            playback_speed: 1.0,
            start_s: 0.0,
            stiffness_scale: 6.0,
            damping_ratio: 1.0,
            min_stiffness: 20.0,
            strength: BTreeMap::new(),
            balance_legs: true,
            balance: BalanceParams::default(),
            fail_error_deg: 30.0,
            fail_time: 0.3,
            fail_tilt_deg: 45.0,
        }
    }
}

impl PoseTrackingParams {
    fn validate(&self) -> Result<(), ControllerError> {
        let mut non_negative = vec![
            ("damping_ratio", self.damping_ratio),
            ("min_stiffness", self.min_stiffness),
            ("fail_time", self.fail_time),
            ("fail_tilt_deg", self.fail_tilt_deg),
            ("start_s", self.start_s),
        ];
        non_negative.extend(self.strength.iter().map(|(k, v)| (k.as_str(), *v)));
        check_params(
            "pose tracking",
            &[
                ("playback_speed", self.playback_speed),
                ("stiffness_scale", self.stiffness_scale),
                ("fail_error_deg", self.fail_error_deg),
            ],
            &non_negative,
        )
    }

    /// The strength of part `name`: the value of the longest matching prefix, else 1.
    pub fn strength_of(&self, name: &str) -> f32 {
        self.strength
            .iter()
            .filter(|(prefix, _)| name.starts_with(prefix.as_str()))
            .max_by_key(|(prefix, _)| prefix.len())
            .map_or(1.0, |(_, s)| *s)
    }
}

/// Whether part `name` is a leg's (held by the balancing legs, not tracked).
fn is_leg(name: &str) -> bool {
    ["thigh", "shin", "foot", "toe"]
        .iter()
        .any(|p| name.starts_with(p))
}

/// One tracked joint.
#[derive(Clone, Debug)]
struct Tracked {
    joint: usize,
    parts: (usize, usize),
    /// Joint frame rotations on A and B (body frames).
    frames: (Quat, Quat),
    spring: Spring,
    max_torque: f32,
}

/// Follows a clip with joint drives; see the module documentation.
///
/// ```
/// use marionette_controllers::{Controller, PoseTrackingController, PoseTrackingParams};
///
/// let (model, settings) = marionette_controllers::scene::load_model("humanoid", None, None).unwrap();
/// let clip = model.animations[0].name.clone();
/// let params = PoseTrackingParams { clip: clip.clone(), ..Default::default() };
/// let tracking = PoseTrackingController::new(&model, &settings, params).unwrap();
/// assert_eq!(tracking.name(), "pose_tracking");
/// assert!(tracking.clip().duration > 0.0);
/// ```
#[derive(Clone, Debug)]
pub struct PoseTrackingController {
    params: PoseTrackingParams,
    clip: Arc<JointClip>,
    balance: BalanceController,
    tracked: Vec<Tracked>,
    start: f32,
    error_since: Option<f32>,
    /// Mean tracking error of the tracked joints in the last step (rad).
    pub last_error: f32,
}

impl PoseTrackingController {
    /// A controller following `params.clip` of `model` (the model `settings` were built
    /// from), resampled at 60 Hz.
    ///
    /// Errors: parameters out of range, no clip of that name, a clip the rig refuses.
    pub fn new(
        model: &SkinnedModel,
        settings: &RagdollSettings,
        params: PoseTrackingParams,
    ) -> Result<Self, ControllerError> {
        params.validate()?;
        let clip = JointClip::from_model(model, settings, &params.clip, 60.0)?;
        Ok(PoseTrackingController {
            balance: BalanceController::new(params.balance.clone()),
            params,
            clip: Arc::new(clip),
            tracked: Vec::new(),
            start: 0.0,
            error_since: None,
            last_error: 0.0,
        })
    }

    /// The resampled clip.
    pub fn clip(&self) -> &JointClip {
        &self.clip
    }

    /// The parameters.
    pub fn params(&self) -> &PoseTrackingParams {
        &self.params
    }

    /// Clip time at character time `time` (s).
    fn clip_time(&self, time: f32) -> f32 {
        let t = self.params.start_s + (time - self.start) * self.params.playback_speed;
        let d = self.clip.duration;
        if self.params.looping && d > 0.0 {
            t.rem_euclid(d)
        } else {
            t.clamp(0.0, d)
        }
    }

    /// Target relative rotation of a tracked joint at clip time `t`.
    fn target(&self, tr: &Tracked, t: f32) -> Quat {
        let qa = self.clip.body_rotation(tr.parts.0, t) * tr.frames.0;
        let qb = self.clip.body_rotation(tr.parts.1, t) * tr.frames.1;
        let q = (qa.conjugate() * qb).normalize();
        if q.w < 0.0 { -q } else { q }
    }

    fn clip_is_over(&self, time: f32) -> bool {
        !self.params.looping
            && self.params.start_s + (time - self.start) * self.params.playback_speed
                >= self.clip.duration
    }
}

impl Controller for PoseTrackingController {
    fn name(&self) -> &str {
        "pose_tracking"
    }

    fn bid(&self, ctx: &ControlContext, goal: &Goal) -> f32 {
        match goal {
            Goal::FollowAnimation { name } if *name == self.params.clip => {}
            _ => return 0.0,
        }
        if self.clip.parts() != ctx.character().bodies.len() {
            return 0.0;
        }
        if self.params.balance_legs {
            // Standing is the precondition: the same as the balance controller's.
            if self.balance.bid(ctx, &Goal::Stand) > 0.0 {
                1.0
            } else {
                0.0
            }
        } else {
            0.8
        }
    }

    fn status(&self, ctx: &ControlContext) -> Status {
        let s = ctx.state();
        if s.trunk_tilt > self.params.fail_tilt_deg.to_radians() {
            return Status::Failed;
        }
        if self.params.balance_legs && self.balance.status(ctx) == Status::Failed {
            return Status::Failed;
        }
        if let Some(since) = self.error_since
            && s.time - since >= self.params.fail_time
        {
            return Status::Failed;
        }
        if self.clip_is_over(s.time) {
            return Status::Succeeded;
        }
        Status::Running
    }

    fn activate(&mut self, ctx: &mut ControlContext) -> Result<(), ControllerError> {
        let character = ctx.character();
        if self.clip.parts() != character.bodies.len() {
            return Err(ControllerError::config(format!(
                "clip '{}' has {} parts, the character {}",
                self.clip.name,
                self.clip.parts(),
                character.bodies.len()
            )));
        }
        if self.params.balance_legs {
            self.balance.activate(ctx)?;
        }
        let state = ctx.state();
        let g = ctx.physics().settings.gravity.length();
        let p = self.params.clone();
        self.tracked.clear();
        for j in 0..character.joints.len() {
            let (pa, pb) = character.joint_parts[j];
            let name = &character.part_names[pb];
            if p.balance_legs && is_leg(name) {
                continue;
            }
            let joint = ctx.joint(j)?;
            // The mass the joint moves (its child side) and its lever arm.
            let pivot = state.body_poses[pa].transform_point(joint.local_frame_a.position);
            let (m, com) = state.mass_and_com(character, &character.child_subtree[j]);
            let l = (com - pivot).length().max(0.02);
            let strength = p.strength_of(name);
            let k = strength * (p.stiffness_scale * m * g * l).max(p.min_stiffness);
            let damping = 2.0 * p.damping_ratio * (k * m * l * l).sqrt();
            self.tracked.push(Tracked {
                joint: j,
                parts: (pa, pb),
                frames: (joint.local_frame_a.rotation, joint.local_frame_b.rotation),
                spring: Spring::Stiffness {
                    stiffness: k,
                    damping,
                },
                max_torque: human_torque_cap(name),
            });
        }
        self.start = state.time;
        self.error_since = None;
        self.last_error = 0.0;
        Ok(())
    }

    fn step(&mut self, ctx: &mut ControlContext, dt: f32) -> Result<(), ControllerError> {
        let time = ctx.state().time;
        let t = self.clip_time(time);
        let h = 1.0 / self.clip.rate_hz;
        let speed = self.params.playback_speed;
        let state = ctx.state();
        // The mean angle between each tracked joint's rotation (this frame's state) and its
        // target, for the failure test.
        let mut error_sum = 0.0;
        for i in 0..self.tracked.len() {
            let tr = &self.tracked[i];
            let target = self.target(tr, t);
            if let Some(js) = state.joints.get(tr.joint) {
                error_sum += js.relative.angle_between(target);
            }
            // The target's angular velocity in the target frame: d/dt q = q w / 2.
            let ahead = self.target(tr, (t + h).min(self.clip.duration));
            let span = (t + h).min(self.clip.duration) - t;
            let velocity = if span > 0.0 {
                (target.conjugate() * ahead).normalize().to_scaled_axis() * (speed / span)
            } else {
                Vec3::ZERO
            };
            let drive = OrientationDrive {
                target,
                target_angular_velocity: velocity,
                spring: tr.spring,
                max_torque: tr.max_torque,
            };
            let joint = tr.joint;
            ctx.set_orientation_drive(joint, Some(drive))?;
        }
        if self.params.balance_legs {
            self.balance.step(ctx, dt)?;
        }
        self.last_error = if self.tracked.is_empty() {
            0.0
        } else {
            error_sum / self.tracked.len() as f32
        };
        if self.last_error > self.params.fail_error_deg.to_radians() {
            self.error_since.get_or_insert(time);
        } else {
            self.error_since = None;
        }
        Ok(())
    }

    fn deactivate(&mut self, ctx: &mut ControlContext) {
        if self.params.balance_legs {
            self.balance.deactivate(ctx);
        }
        for j in 0..ctx.character().joints.len() {
            // Errors here mean the joint is gone; there is nothing left to remove then.
            let _ = ctx.reset_drives(j);
        }
        self.tracked.clear();
        self.error_since = None;
    }

    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        Some(Box::new(self.clone()))
    }
}
