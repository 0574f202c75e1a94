//! The get-up controller: from lying on the ground, face down (prone) or face up (supine),
//! back to standing, then it hands the body to balance.
//!
//! - **Bid**: goal `Stand`, the body lying still — a part other than a foot on the ground,
//!   the COM below `max_com_height` and slower than `rest_speed`: 0.5 (above the ragdoll's
//!   0.1; balance and the protective fall do not bid on a lying body).
//! - **Prone or supine** is read at activation from the pelvis's forward axis (the joint
//!   frame's Z on the pelvis, the model's forward at the bind pose) against the world up.
//!   A supine body first rolls over to prone; a body on its side counts as whichever way its
//!   pelvis faces.
//! - **Phases**: a sequence of key poses (joint angles in the limits file's convention, the
//!   right side mirrored), each reached by ramping every joint's target from where it was at
//!   the phase's start (a smoothstep over the phase's `ramp`), held by implicit orientation
//!   drives of absolute stiffness `stiffness_scale * g * max(m l)` over the joint's two
//!   sides (the heavier side's mass times its COM's lever about the joint: the load it may
//!   have to lift when the other side rests on the ground), torque-capped at human strength.
//!   A phase ends when its exit condition is measured (contacts, heights, the COM over the
//!   feet) or fails at its timeout.
//! - **Rise**: in the last phases the COM is kept over the feet by the hips and ankles (the
//!   commanded hip angle leans the trunk forward by the COM's horizontal offset behind the
//!   feet' centre, and explicit ankle torques as the balance controller applies them).
//! - **Succeeds** once standing: both feet on the ground and nothing else, the trunk upright,
//!   the COM over the support polygon and slow for `settle_s`; the supervisor's next round
//!   then finds balance's preconditions met. **Fails** when a phase times out or
//!   `max_time_s` passes.

use glam::{Quat, Vec2, Vec3};
use marionette_physics::{OrientationDrive, Spring};
use serde::{Deserialize, Serialize};

use crate::balance::human_torque_cap;
use crate::controller::{ControlContext, Controller, Goal, Status};
use crate::error::{ControllerError, check_params};

/// The get-up controller's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GetUpParams {
    /// It bids only when the COM is lower than this (m): lying, not crouching or standing.
    pub max_com_height: f32,
    /// It bids only when the COM is slower than this (m/s).
    pub rest_speed: f32,
    /// Drive stiffness in units of `g * m * l` of the heavier side of each joint.
    pub stiffness_scale: f32,
    /// Damping ratio of the drives (about the heavier side's inertia `m l^2`).
    pub damping_ratio: f32,
    /// How long the standing conditions must hold before it succeeds (s).
    pub settle_s: f32,
    /// Longest a get-up may take before it fails (s).
    pub max_time_s: f32,
    /// Natural frequency of the shoulders' explicit hold (Hz).
    pub arm_hertz: f32,
    /// Natural frequency of the aimed limb segments (Hz).
    pub aim_hertz: f32,
    /// Natural frequency of the trunk's orientation hold (Hz).
    pub trunk_hertz: f32,
    /// Radius of gyration of the whole body about the trunk's pivot, for the trunk hold's
    /// inertia `m r^2` (m).
    pub trunk_radius: f32,
}

impl Default for GetUpParams {
    fn default() -> Self {
        GetUpParams {
            max_com_height: 0.4,
            rest_speed: 0.2,
            stiffness_scale: 3.0,
            damping_ratio: 0.3,
            settle_s: 0.3,
            max_time_s: 8.0,
            arm_hertz: 6.0,
            aim_hertz: 8.0,
            trunk_hertz: 1.5,
            trunk_radius: 0.3,
        }
    }
}

impl GetUpParams {
    fn validate(&self) -> Result<(), ControllerError> {
        check_params(
            "get-up",
            &[
                ("max_com_height", self.max_com_height),
                ("stiffness_scale", self.stiffness_scale),
                ("max_time_s", self.max_time_s),
                ("arm_hertz", self.arm_hertz),
                ("aim_hertz", self.aim_hertz),
                ("trunk_hertz", self.trunk_hertz),
                ("trunk_radius", self.trunk_radius),
            ],
            &[
                ("rest_speed", self.rest_speed),
                ("damping_ratio", self.damping_ratio),
                ("settle_s", self.settle_s),
            ],
        )
    }
}

/// Which way the body lies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Lying {
    /// Face down.
    Prone,
    /// Face up.
    Supine,
}

/// The phases of a get-up, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Supine: the higher side's knee drawn up (its foot planted), its arm across the
    /// chest.
    Roll,
    /// The planted foot pushes (hip extension) and the arm reaches across: the body rolls
    /// over its lower side onto the front.
    RollOver,
    /// Supine: curl up and sit (trunk upright, legs straight ahead on the ground).
    SitUp,
    /// Prone: limbs laid out straight (arms out to the sides, legs a little apart), the
    /// trunk turned face down: every fall starts the rest of the sequence from here.
    Flatten,
    /// The arms out to the sides, elbows bent so that the forearms stand on the
    /// ground beside the chest.
    Hands,
    /// The arms push the chest off the ground, legs straight.
    PushUp,
    /// The knees drawn under the hips (the pelvis lifts on them), forearms down beside the
    /// chest.
    Knees,
    /// Hands and knees under the body, the trunk lifted (all fours).
    AllFours,
    /// From all fours the hips sit back towards the heels, the hands still down.
    SitBack,
    /// Sitting on the heels, the trunk rises upright.
    Kneel,
    /// The hips straighten: kneeling upright on the knees.
    TallKneel,
    /// From all fours the left foot steps forward beside the left hand (a kneeling lunge
    /// on the hands).
    StepOne,
    /// The right foot follows: a squat on both feet with the hands still down.
    StepTwo,
    /// Legs and trunk straightened with the COM kept over the feet.
    Rise,
    /// Standing still until the standing conditions hold.
    Stand,
}

/// Joint angles of a key pose (degrees; twist, swing Y, swing Z in the limits file's
/// convention for the left side; the right side mirrors twist and swing Z).
#[derive(Clone, Copy, Debug, Default)]
struct KeyPose {
    spine: [f32; 3],
    chest: [f32; 3],
    neck: [f32; 3],
    shoulder: [f32; 3],
    elbow: [f32; 3],
    hip: [f32; 3],
    knee: [f32; 3],
    ankle: [f32; 3],
}

/// What a phase holds and how long it ramps to it.
struct PhaseSpec {
    pose: KeyPose,
    /// The pose of the side that is higher at the phase's start, when it differs (a roll:
    /// the upper leg and arm cross over the body).
    upper_side: Option<KeyPose>,
    /// The trunk's pitch above the horizontal at the end of the ramp (degrees; 0 face
    /// down, head towards the heading; 90 upright), held by torques across the hips and
    /// shoulders; `None`: the trunk is left to the joints.
    pitch_deg: Option<f32>,
    /// Limb segments aimed in the world instead of held by their joint angle: the bone of
    /// the joint of that role (from its joint to the next one down the limb) points along
    /// `(left, up, heading)` (the body's left at its heading, world up, the heading; the
    /// right side mirrors `left`), turned by an explicit PD torque across the joint.
    aim: &'static [(Role, [f32; 3])],
    /// Aims of the higher side only (it replaces `aim` there).
    upper_aim: &'static [(Role, [f32; 3])],
    ramp_s: f32,
    timeout_s: f32,
}

fn spec(phase: Phase) -> PhaseSpec {
    match phase {
        // The lower side's arm goes overhead out of the way, the upper side's knee and arm
        // cross over the body and pull it round.
        Phase::Roll => PhaseSpec {
            pitch_deg: None,
            aim: &[],
            upper_side: Some(KeyPose {
                hip: [0.0, -45.0, 0.0],
                knee: [0.0, 100.0, 0.0],
                ..Default::default()
            }),
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, 0.0, 80.0],
                ..Default::default()
            },
            ramp_s: 0.6,
            timeout_s: 2.0,
        },
        // The lower side's arm lies overhead out of the way; the higher side pushes off
        // with its planted foot and reaches across.
        // On the side: the higher side's knee and hand go down in front of the body and
        // pull it over onto its front; the lower arm goes overhead out of the way.
        Phase::RollOver => PhaseSpec {
            pitch_deg: None,
            aim: &[],
            upper_side: Some(KeyPose {
                shoulder: [0.0, -90.0, 0.0],
                elbow: [0.0, -30.0, 0.0],
                hip: [0.0, -90.0, 10.0],
                knee: [0.0, 90.0, 0.0],
                ..Default::default()
            }),
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, 0.0, 80.0],
                hip: [0.0, -45.0, 0.0],
                knee: [0.0, 90.0, 0.0],
                ..Default::default()
            },
            ramp_s: 0.8,
            timeout_s: 2.0,
        },
        Phase::SitUp => PhaseSpec {
            pitch_deg: Some(80.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                spine: [0.0, -40.0, 0.0],
                chest: [0.0, -40.0, 0.0],
                neck: [0.0, -25.0, 0.0],
                shoulder: [0.0, -90.0, -30.0],
                hip: [0.0, -80.0, 0.0],
                ..Default::default()
            },
            ramp_s: 1.0,
            timeout_s: 2.5,
        },
        Phase::Flatten => PhaseSpec {
            pitch_deg: Some(0.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                hip: [0.0, 0.0, 10.0],
                ..Default::default()
            },
            ramp_s: 1.0,
            timeout_s: 2.0,
        },
        Phase::Hands => PhaseSpec {
            pitch_deg: Some(10.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, 0.0, 0.0],
                elbow: [0.0, -90.0, 0.0],
                hip: [0.0, -90.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            ramp_s: 0.6,
            timeout_s: 2.0,
        },
        Phase::PushUp => PhaseSpec {
            pitch_deg: Some(30.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, -60.0, 0.0],
                elbow: [0.0, -5.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            ramp_s: 0.8,
            timeout_s: 2.0,
        },
        // Shoulders flexed 90 (the arms point out of the chest, at the ground), hips and
        // knees at 90: a table on hands and knees.
        Phase::Knees => PhaseSpec {
            pitch_deg: Some(-20.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                elbow: [0.0, -90.0, 0.0],
                hip: [0.0, -90.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            ramp_s: 0.8,
            timeout_s: 2.0,
        },
        Phase::AllFours => PhaseSpec {
            pitch_deg: Some(0.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, -80.0, 0.0],
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -90.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            ramp_s: 1.0,
            timeout_s: 2.0,
        },
        Phase::SitBack => PhaseSpec {
            pitch_deg: Some(-5.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, -120.0, 0.0],
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -120.0, 15.0],
                knee: [0.0, 135.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            ramp_s: 1.0,
            timeout_s: 2.0,
        },
        Phase::Kneel => PhaseSpec {
            pitch_deg: Some(80.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, -30.0, -60.0],
                elbow: [0.0, -10.0, 0.0],
                hip: [0.0, -80.0, 15.0],
                knee: [0.0, 135.0, 0.0],
                ..Default::default()
            },
            ramp_s: 1.0,
            timeout_s: 2.0,
        },
        Phase::TallKneel => PhaseSpec {
            pitch_deg: Some(85.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, -30.0, -60.0],
                elbow: [0.0, -10.0, 0.0],
                hip: [0.0, 0.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                ..Default::default()
            },
            ramp_s: 1.0,
            timeout_s: 2.0,
        },
        Phase::StepOne => PhaseSpec {
            pitch_deg: Some(0.0),
            aim: &[],
            upper_side: Some(KeyPose {
                shoulder: [0.0, -80.0, 0.0],
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -115.0, 10.0],
                knee: [0.0, 130.0, 0.0],
                ankle: [0.0, -20.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            }),
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, -80.0, 0.0],
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -90.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            ramp_s: 0.7,
            timeout_s: 2.0,
        },
        Phase::StepTwo => PhaseSpec {
            pitch_deg: Some(10.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, -80.0, 0.0],
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -115.0, 10.0],
                knee: [0.0, 130.0, 0.0],
                ankle: [0.0, -20.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            ramp_s: 0.7,
            timeout_s: 2.0,
        },
        Phase::Rise => PhaseSpec {
            pitch_deg: Some(90.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, 0.0, -75.0],
                elbow: [0.0, -10.0, 0.0],
                ..Default::default()
            },
            ramp_s: 1.2,
            timeout_s: 2.5,
        },
        Phase::Stand => PhaseSpec {
            pitch_deg: Some(90.0),
            aim: &[],
            upper_side: None,
            upper_aim: &[],
            pose: KeyPose {
                shoulder: [0.0, 0.0, -75.0],
                elbow: [0.0, -10.0, 0.0],
                ..Default::default()
            },
            ramp_s: 0.3,
            timeout_s: 2.0,
        },
    }
}

/// The relative rotation with joint angles `a` (rad: twist, swing Y, swing Z), the inverse
/// of [`marionette_rig::animation::joint_angles`]: the swing turns frame X to its direction,
/// after the twist about X.
fn from_angles(a: Vec3) -> Quat {
    let phi = (a.y * a.y + a.z * a.z).sqrt();
    let swing = if phi < 1e-7 {
        Quat::IDENTITY
    } else {
        // joint_angles: swing_y = -phi b.z / s, swing_z = phi b.y / s for the axis b.
        let axis_dir = Vec3::new(0.0, a.z / phi, -a.y / phi);
        let b = Vec3::new(phi.cos(), phi.sin() * axis_dir.y, phi.sin() * axis_dir.z);
        Quat::from_rotation_arc(Vec3::X, b)
    };
    (swing * Quat::from_rotation_x(a.x)).normalize()
}

/// What a joint is in the key poses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Spine,
    Chest,
    Neck,
    Shoulder,
    Elbow,
    Hip,
    Knee,
    Ankle,
    Other,
}

fn role_of(child: &str) -> Role {
    let n = child;
    if n == "spine" {
        Role::Spine
    } else if n == "chest" {
        Role::Chest
    } else if n == "neck" || n == "head" {
        Role::Neck
    } else if n.starts_with("upper_arm") {
        Role::Shoulder
    } else if n.starts_with("forearm") {
        Role::Elbow
    } else if n.starts_with("thigh") {
        Role::Hip
    } else if n.starts_with("shin") {
        Role::Knee
    } else if n.starts_with("foot") {
        Role::Ankle
    } else {
        Role::Other
    }
}

impl KeyPose {
    /// The target relative rotation of a joint of `role` (`right`: the mirrored side).
    fn target(&self, role: Role, right: bool) -> Quat {
        let deg = match role {
            Role::Spine => self.spine,
            Role::Chest => self.chest,
            Role::Neck => self.neck,
            Role::Shoulder => self.shoulder,
            Role::Elbow => self.elbow,
            Role::Hip => self.hip,
            Role::Knee => self.knee,
            Role::Ankle => self.ankle,
            Role::Other => [0.0; 3],
        };
        let sign = if right { -1.0 } else { 1.0 };
        from_angles(Vec3::new(
            sign * deg[0].to_radians(),
            deg[1].to_radians(),
            sign * deg[2].to_radians(),
        ))
    }
}

/// One joint under control: its role, side, drive gains and the ramp's start.
#[derive(Clone, Copy, Debug)]
struct Driven {
    role: Role,
    /// The next joint down the limb (the end of this joint's bone).
    end: Option<usize>,
    right: bool,
    stiffness: f32,
    damping: f32,
    cap: f32,
    from: Quat,
}

/// World position of joint `j`'s anchor on its parent body.
fn anchor(ctx: &ControlContext, j: usize) -> Result<Vec3, ControllerError> {
    let c = ctx.character();
    let frame = ctx.joint(j)?.local_frame_a;
    Ok(ctx.state().body_poses[c.joint_parts[j].0].transform_point(frame.position))
}

/// The rotation whose frame has `up` as X and `forward` as Z (the joint frames' layout).
fn frame_rotation(up: Vec3, forward: Vec3) -> Quat {
    let x = up.normalize();
    let z = (forward - x * forward.dot(x)).normalize();
    Quat::from_mat3(&glam::Mat3::from_cols(x, z.cross(x), z)).normalize()
}

/// Gets a lying body back on its feet; see the module documentation.
///
/// ```
/// use marionette_controllers::{Controller, GetUpController, GetUpParams};
///
/// let get_up = GetUpController::new(GetUpParams::default()).unwrap();
/// assert_eq!(get_up.name(), "get_up");
/// let bad = GetUpParams { max_time_s: 0.0, ..Default::default() };
/// assert!(GetUpController::new(bad).is_err());
/// ```
#[derive(Clone, Debug)]
pub struct GetUpController {
    params: GetUpParams,
    joints: Vec<Driven>,
    /// How the body lay at activation.
    pub lying: Option<Lying>,
    /// The phase now.
    pub phase: Option<Phase>,
    start: f32,
    phase_start: f32,
    /// Horizontal direction from the feet to the head at activation (world XZ).
    heading: Vec2,
    /// Trunk pitch at the phase's start (rad).
    pitch_from: f32,
    /// Trunk roll from face down at the phase's start (rad), signed the way it rolls.
    roll_from: f32,
    /// Whether the right side was the higher at the phase's start.
    right_up: bool,
    standing_since: Option<f32>,
    failed: bool,
}

impl GetUpController {
    /// A get-up controller with `params`. Errors: a parameter that is not finite, negative,
    /// or zero where it must be positive.
    pub fn new(params: GetUpParams) -> Result<Self, ControllerError> {
        params.validate()?;
        Ok(GetUpController {
            params,
            joints: Vec::new(),
            lying: None,
            phase: None,
            start: 0.0,
            phase_start: 0.0,
            heading: Vec2::Y,
            pitch_from: 0.0,
            roll_from: 0.0,
            right_up: false,
            standing_since: None,
            failed: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &GetUpParams {
        &self.params
    }

    fn lying_still(&self, ctx: &ControlContext) -> bool {
        let s = ctx.state();
        !s.non_foot_contacts.is_empty()
            && s.com_height < self.params.max_com_height
            && s.com_velocity.length() < self.params.rest_speed
    }

    /// The pelvis's forward (the model's forward at the bind pose) and up axes in the world.
    fn pelvis_axes(ctx: &ControlContext) -> Result<(Vec3, Vec3), ControllerError> {
        let c = ctx.character();
        let pelvis = c.require_part("pelvis")?;
        let j = (0..c.joints.len())
            .find(|&j| c.joint_parts[j].0 == pelvis && c.part_names[c.joint_parts[j].1] == "spine")
            .ok_or_else(|| ControllerError::MissingBody("spine".into()))?;
        let frame = ctx.joint(j)?.local_frame_a;
        let r = ctx.state().body_poses[pelvis].rotation * frame.rotation;
        Ok((r * Vec3::Z, r * Vec3::X))
    }

    fn enter(&mut self, ctx: &ControlContext, phase: Phase) {
        let s = ctx.state();
        for (j, d) in self.joints.iter_mut().enumerate() {
            d.from = s.joints.get(j).map_or(Quat::IDENTITY, |js| js.relative);
        }
        {
            let c = ctx.character();
            let f = Self::pelvis_axes(ctx).map(|a| a.0.y).unwrap_or(0.0);
            let h = |n: &str| c.part(n).map_or(0.0, |k| s.body_coms[k].y);
            let touch: Vec<&str> = s.non_foot_contacts.iter().map(|&k| c.part_names[k].as_str()).collect();
            eprintln!("PHASE {:?} at {:.2} fwd.y {:.2} pelvis {:.2} chest {:.2} head {:.2} feet {:?} {:?}", phase, s.time, f, h("pelvis"), h("chest"), h("head"), s.feet_on_ground, touch); // PROBE
        }
        self.phase = Some(phase);
        self.phase_start = s.time;
        let axes = Self::pelvis_axes(ctx).unwrap_or((-Vec3::Y, Vec3::X));
        self.pitch_from = axes.1.y.clamp(-1.0, 1.0).asin();
        // How far the front is turned from face down about the heading (signed): a supine
        // body rolls back through the shorter way.
        let h = Vec3::new(self.heading.x, 0.0, self.heading.y);
        let f = axes.0 - h * axes.0.dot(h);
        let a = (-Vec3::Y).cross(f).dot(h).atan2(-f.y);
        // The body's left (up x forward): it rolls towards its lower side; a positive roll
        // turns it to the right.
        let left = axes.1.cross(axes.0);
        // The feet step forward left first (the "upper side" of a step is the stepping one).
        self.right_up = phase != Phase::StepOne && left.y < 0.0;
        let towards_left = self.right_up;
        self.roll_from = match (towards_left, a > 0.0) {
            (true, true) => a - std::f32::consts::TAU,
            (false, false) => a + std::f32::consts::TAU,
            _ => a,
        };
        eprintln!("ROLL right_up {} roll_from {:.2} a {:.2}", self.right_up, self.roll_from, a); // PROBE
        self.standing_since = None;
    }

    /// Turns the trunk towards `pitch` (rad above the horizontal along the heading, no
    /// roll) by a world-frame PD torque on the pelvis, reacted across the hips, and the same
    /// on the chest, reacted across the shoulders: the limbs braced on the ground carry it.
    fn hold_trunk(
        &self,
        ctx: &mut ControlContext,
        pitch: f32,
        roll: f32,
    ) -> Result<(), ControllerError> {
        let c = ctx.character();
        let s = ctx.state();
        let (forward, up) = Self::pelvis_axes(ctx)?;
        let h = Vec3::new(self.heading.x, 0.0, self.heading.y);
        let want_up = h * pitch.cos() + Vec3::Y * pitch.sin();
        let want_forward = Quat::from_axis_angle(want_up, roll)
            * (-Vec3::Y * pitch.cos() + h * pitch.sin());
        let error = (frame_rotation(want_up, want_forward)
            * frame_rotation(up, forward).inverse())
        .to_scaled_axis();
        let pelvis = c.require_part("pelvis")?;
        let inertia = s.mass * self.params.trunk_radius * self.params.trunk_radius;
        let w = std::f32::consts::TAU * self.params.trunk_hertz;
        let torque = inertia * (w * w * error - 2.0 * w * s.body_velocities[pelvis].angular);
        // While rolling only the higher side's limbs push on the ground (the lower side's
        // lie under the body or out of the way).
        let rolling = self.phase == Some(Phase::RollOver);
        let pushes = |j: usize| !rolling || self.joints[j].right == self.right_up;
        let hips: Vec<usize> = (0..self.joints.len())
            .filter(|&j| self.joints[j].role == Role::Hip && pushes(j))
            .collect();
        let shoulders: Vec<usize> = (0..self.joints.len())
            .filter(|&j| self.joints[j].role == Role::Shoulder && pushes(j))
            .collect();
        for (set, share) in [(&hips, 0.5f32), (&shoulders, 0.5)] {
            for &j in set {
                let t = -torque * share / set.len() as f32;
                ctx.add_joint_torque(j, t.clamp_length_max(self.joints[j].cap))?;
            }
        }
        Ok(())
    }

    /// Turns the bone of joint `j` towards `dir` (`(left, up, heading)`, see
    /// [`PhaseSpec::aim`]) by a world-frame PD torque across the joint on the limb below it,
    /// with gravity compensation of that limb.
    fn aim_bone(
        &self,
        ctx: &mut ControlContext,
        j: usize,
        dir: [f32; 3],
    ) -> Result<(), ControllerError> {
        let d = self.joints[j];
        let Some(end) = d.end else {
            return Ok(());
        };
        let c = ctx.character();
        let s = ctx.state();
        let h = Vec3::new(self.heading.x, 0.0, self.heading.y);
        // The body's own left (up x forward of the pelvis) along the ground: a supine body's
        // left is the prone body's right.
        let (forward, up) = Self::pelvis_axes(ctx)?;
        let l = up.cross(forward);
        let left = Vec3::new(l.x, 0.0, l.z)
            .try_normalize()
            .unwrap_or(Vec3::Y.cross(h));
        let side = if d.right { -1.0 } else { 1.0 };
        let want = (left * dir[0] * side + Vec3::Y * dir[1] + h * dir[2]).normalize_or_zero();
        let pivot = anchor(ctx, j)?;
        let tip = anchor(ctx, end)?;
        let bone = (tip - pivot).normalize_or_zero();
        let error = Quat::from_rotation_arc(bone, want).to_scaled_axis();
        let (_, child) = c.joint_parts[j];
        let (m, com) = s.mass_and_com(c, &c.child_subtree[j]);
        let inertia = m * (com - pivot).length_squared().max(0.02 * 0.02);
        let w = std::f32::consts::TAU * self.params.aim_hertz;
        let gravity = ctx.physics().settings.gravity;
        let hold = -(com - pivot).cross(gravity * m);
        let torque = inertia * (w * w * error - 2.0 * w * s.body_velocities[child].angular) + hold;
        let torque = torque.clamp_length_max(d.cap);
        ctx.add_joint_torque(j, torque)?;
        // A light link above (the clavicle) would give way under the reaction (its drive is
        // capped on its own small inertia): the same torque across its joint passes the
        // reaction on to the body above it.
        let parent = c.joint_parts[j].0;
        if c.part_names[parent].starts_with("clavicle")
            && let Some(k) = c.joint_of_child(parent)
        {
            ctx.add_joint_torque(k, torque)?;
        }
        Ok(())
    }

    /// Holds the upper arm of shoulder joint `j` at the relative rotation `target` (with the
    /// clavicle at its bind pose) by an explicit PD torque between the upper arm and the
    /// chest: the clavicle between them is too light for its drive to carry the load of
    /// the arm pushing on the ground.
    fn hold_shoulder(
        &self,
        ctx: &mut ControlContext,
        j: usize,
        target: Quat,
    ) -> Result<(), ControllerError> {
        let c = ctx.character();
        let s = ctx.state();
        let (clavicle, upper) = c.joint_parts[j];
        let Some(k) = c.joint_of_child(clavicle) else {
            return Ok(());
        };
        let chest = c.joint_parts[k].0;
        let (jc, js) = (ctx.joint(k)?, ctx.joint(j)?);
        let want = s.body_poses[chest].rotation
            * jc.local_frame_a.rotation
            * jc.local_frame_b.rotation.inverse()
            * js.local_frame_a.rotation
            * target
            * js.local_frame_b.rotation.inverse();
        let mut error = (want * s.body_poses[upper].rotation.inverse()).normalize();
        if error.w < 0.0 {
            error = -error;
        }
        let error = error.to_scaled_axis();
        let pivot = anchor(ctx, j)?;
        let (m, com) = s.mass_and_com(c, &c.child_subtree[j]);
        let inertia = m * (com - pivot).length_squared().max(0.02 * 0.02);
        let w = std::f32::consts::TAU * self.params.arm_hertz;
        let rate = s.body_velocities[upper].angular - s.body_velocities[chest].angular;
        let gravity = ctx.physics().settings.gravity;
        let hold = -(com - pivot).cross(gravity * m);
        let torque = (inertia * (w * w * error - 2.0 * w * rate) + hold)
            .clamp_length_max(self.joints[j].cap);
        ctx.add_joint_torque(j, torque)?;
        ctx.add_joint_torque(k, torque)
    }

    /// Whether the body stands: both feet down and nothing else, upright, COM over the
    /// polygon and slow.
    fn standing(ctx: &ControlContext) -> bool {
        let s = ctx.state();
        !s.feet_on_ground.is_empty()
            && s.feet_on_ground.iter().all(|&f| f)
            && s.non_foot_contacts.is_empty()
            && s.trunk_tilt < 15f32.to_radians()
            && s.com_to_support_edge > 0.02
            && s.capture_point_to_support_edge > 0.02
            && s.com_velocity.length() < 0.2
    }

    /// Height of a part's centre of mass above the ground under the character (m); 0 for
    /// a part it lacks.
    fn height(&self, ctx: &ControlContext, part: &str) -> f32 {
        let s = ctx.state();
        let ground = s.com.y - s.com_height;
        ctx.character()
            .part(part)
            .map_or(0.0, |k| s.body_coms[k].y - ground)
    }

    /// The measured condition that ends `phase`.
    fn phase_done(&self, ctx: &ControlContext, phase: Phase, elapsed: f32) -> bool {
        let s = ctx.state();
        let ramp = spec(phase).ramp_s;
        match phase {
            Phase::Roll => elapsed >= ramp,
            Phase::SitUp => {
                elapsed >= ramp
                    && Self::pelvis_axes(ctx).is_ok_and(|(forward, _)| forward.y < 0.5)
            }
            Phase::RollOver => {
                elapsed >= ramp
                    && Self::pelvis_axes(ctx).is_ok_and(|(forward, _)| forward.y < -0.3)
            }
            Phase::Flatten | Phase::PushUp => elapsed >= ramp,
            Phase::Knees | Phase::Hands => elapsed >= ramp,
            Phase::AllFours => {
                let c = ctx.character();
                let trunk_free = ["pelvis", "spine", "chest", "head"].iter().all(|n| {
                    c.part(n)
                        .is_none_or(|k| !s.non_foot_contacts.contains(&k))
                });
                elapsed >= ramp && trunk_free && s.com_height > 0.3
            }
            Phase::SitBack | Phase::Kneel => elapsed >= ramp,
            Phase::TallKneel => false,
            Phase::StepOne => elapsed >= ramp,
            Phase::StepTwo => {
                let all_feet = s.feet_on_ground.iter().all(|&f| f);
                all_feet && s.com_to_support_edge > 0.0
            }
            Phase::Rise => elapsed >= ramp,
            Phase::Stand => false,
        }
    }
}

fn next_phase(phase: Phase) -> Option<Phase> {
    match phase {
        Phase::SitUp => Some(Phase::RollOver),
        Phase::Roll => Some(Phase::RollOver),
        Phase::RollOver => Some(Phase::Knees),
        Phase::Flatten => Some(Phase::Knees),
        Phase::Knees => Some(Phase::Hands),
        Phase::Hands => Some(Phase::AllFours),
        Phase::PushUp => Some(Phase::AllFours),
        Phase::AllFours => Some(Phase::SitBack),
        Phase::SitBack => Some(Phase::Kneel),
        Phase::Kneel => Some(Phase::TallKneel),
        Phase::TallKneel => Some(Phase::StepOne),
        Phase::StepOne => Some(Phase::StepTwo),
        Phase::StepTwo => Some(Phase::Rise),
        Phase::Rise => Some(Phase::Stand),
        Phase::Stand => None,
    }
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl Controller for GetUpController {
    fn name(&self) -> &str {
        "get_up"
    }

    fn bid(&self, ctx: &ControlContext, goal: &Goal) -> f32 {
        if *goal == Goal::Stand && self.lying_still(ctx) {
            0.5
        } else {
            0.0
        }
    }

    fn status(&self, ctx: &ControlContext) -> Status {
        let s = ctx.state();
        if self.failed || s.time - self.start > self.params.max_time_s {
            return Status::Failed;
        }
        match (self.phase, self.standing_since) {
            (Some(Phase::Stand), Some(since)) if s.time - since >= self.params.settle_s => {
                Status::Succeeded
            }
            _ => Status::Running,
        }
    }

    fn activate(&mut self, ctx: &mut ControlContext) -> Result<(), ControllerError> {
        let c = ctx.character();
        let s = ctx.state();
        let g = ctx.physics().settings.gravity.length();
        let p = &self.params;
        self.joints.clear();
        let all: Vec<usize> = (0..c.bodies.len()).collect();
        for j in 0..c.joints.len() {
            let (pa, pb) = c.joint_parts[j];
            let pivot = s.body_poses[pa].transform_point(ctx.joint(j)?.local_frame_a.position);
            let sub = &c.child_subtree[j];
            let rest: Vec<usize> = all.iter().copied().filter(|k| !sub.contains(k)).collect();
            let (mc, cc) = s.mass_and_com(c, sub);
            let (mr, cr) = s.mass_and_com(c, &rest);
            let (lc, lr) = ((cc - pivot).length(), (cr - pivot).length());
            let (m, l) = if mc * lc >= mr * lr {
                (mc, lc)
            } else {
                (mr, lr)
            };
            let l = l.max(0.02);
            let stiffness = p.stiffness_scale * g * m * l;
            let damping = 2.0 * p.damping_ratio * (stiffness * m * l * l).sqrt();
            let name = &c.part_names[pb];
            let end = (0..c.joints.len()).find(|&k| c.joint_parts[k].0 == pb);
            self.joints.push(Driven {
                role: role_of(name),
                end,
                right: name.ends_with("_r"),
                stiffness,
                damping,
                cap: human_torque_cap(name),
                from: s.joints.get(j).map_or(Quat::IDENTITY, |js| js.relative),
            });
        }
        let (forward, _) = Self::pelvis_axes(ctx)?;
        let lying = if forward.y <= 0.0 {
            Lying::Prone
        } else {
            Lying::Supine
        };
        self.lying = Some(lying);
        let (_, up) = Self::pelvis_axes(ctx)?;
        self.heading = Vec2::new(up.x, up.z).try_normalize().unwrap_or(Vec2::Y);
        self.start = s.time;
        self.failed = false;
        let first = match lying {
            Lying::Prone => Phase::Flatten,
            Lying::Supine => Phase::SitUp,
        };
        self.enter(ctx, first);
        Ok(())
    }

    fn step(&mut self, ctx: &mut ControlContext, _dt: f32) -> Result<(), ControllerError> {
        let Some(mut phase) = self.phase else {
            return Ok(());
        };
        let now = ctx.state().time;
        let elapsed = now - self.phase_start;
        let face_up = Self::pelvis_axes(ctx).is_ok_and(|(forward, _)| forward.y > 0.3);
        let prone_phase = matches!(
            phase,
            Phase::Flatten | Phase::Knees | Phase::Hands | Phase::AllFours
        );
        if prone_phase && face_up {
            // It turned face up (a limb swung it over): curl onto the side first.
            self.enter(ctx, Phase::SitUp);
            phase = Phase::SitUp;
        } else if self.phase_done(ctx, phase, elapsed) {
            if let Some(next) = next_phase(phase) {
                self.enter(ctx, next);
                phase = next;
            }
        } else if elapsed > spec(phase).timeout_s && phase != Phase::Stand {
            self.failed = true;
            eprintln!("FAILED {:?} timeout", phase); // PROBE
        }
        if phase == Phase::Stand {
            if Self::standing(ctx) {
                self.standing_since.get_or_insert(now);
            } else {
                self.standing_since = None;
            }
        }
        let sp = spec(phase);
        let blend = smoothstep((now - self.phase_start) / sp.ramp_s.max(1e-3));
        for j in 0..self.joints.len() {
            let d = self.joints[j];
            let aims = if sp.upper_side.is_some() && d.right == self.right_up {
                sp.upper_aim
            } else {
                sp.aim
            };
            let aim = aims.iter().find(|(r, _)| *r == d.role).map(|a| a.1);
            let pose = match sp.upper_side {
                Some(upper) if d.right == self.right_up => upper,
                _ => sp.pose,
            };
            let key = pose.target(d.role, d.right);
            let target = d.from.slerp(key, blend).normalize();
            // An aimed joint's drive only damps: the explicit torque sets where it goes.
            let (stiffness, damping) = match aim {
                Some(_) => (0.0, 0.1 * d.damping),
                None => (d.stiffness, d.damping),
            };
            let drive = OrientationDrive {
                target,
                target_angular_velocity: Vec3::ZERO,
                spring: Spring::Stiffness { stiffness, damping },
                max_torque: d.cap,
            };
            ctx.set_orientation_drive(j, Some(drive))?;
            if let Some(dir) = aim {
                self.aim_bone(ctx, j, dir)?;
            } else if d.role == Role::Shoulder {
                self.hold_shoulder(ctx, j, target)?;
            }
        }
        if let Some(pitch) = sp.pitch_deg {
            let pitch = self.pitch_from + (pitch.to_radians() - self.pitch_from) * blend;
            // Every phase turns the trunk from where it was (its roll from face down) to
            // face down along its ramp; sitting up faces the feet instead.
            let roll = if phase == Phase::SitUp {
                std::f32::consts::PI
            } else {
                self.roll_from * (1.0 - blend)
            };
            self.hold_trunk(ctx, pitch, roll)?;
        }
        Ok(())
    }

    fn deactivate(&mut self, ctx: &mut ControlContext) {
        for j in 0..ctx.character().joints.len() {
            // Errors here mean the joint is gone; there is nothing left to remove then.
            let _ = ctx.reset_drives(j);
        }
        self.joints.clear();
        self.phase = None;
        self.standing_since = None;
    }

    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        Some(Box::new(self.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use marionette_rig::animation::joint_angles;

    #[test]
    fn from_angles_inverts_joint_angles() {
        for a in [
            Vec3::new(0.0, -1.2, 0.0),
            Vec3::new(0.3, 0.4, -0.7),
            Vec3::new(-0.2, 0.0, 1.1),
        ] {
            let back = joint_angles(from_angles(a));
            assert!((back - a).length() < 1e-4, "{a} -> {back}");
        }
    }
}
