//! The get-up controller: from lying on the ground, face down (prone) or face up (supine),
//! onto hands and knees, through a squat on the toes up to standing, and over to balance.
//! This module owns [`GetUpController`], its [`GetUpParams`], and the key poses of its
//! phases.
//!
//! **How far it gets**, measured in `tests/get_up.rs` (ten seeded falls each way): seed 81's
//! forward falls: 9 reach all fours, 7 get onto their feet and 6 stand (balance holding
//! them for a second and more); seed 101's (never tuned on): 8, 6 and 5. Backward falls mostly
//! reach all fours late (the roll over is slow: 2.9-12.5 s after lying still): seed 82's get
//! onto their feet in 3 and stand in 1 (one that landed face down), seed 102's in 2 and 0.
//! Standing comes 7.2-9.9 s after the body lay still, never within the issue's 4 s. The rise,
//! in numbers from seed 81's third forward fall: tucking the toes and rounding the back lifts
//! the knees (hands and toes, the COM 0.29 m ahead of the toes); the arms then push the
//! body back until the COM is over the front edge of the feet (a squat on the toes,
//! knees 135, hips about 112, the heels 12 cm up); from there everything extends in 0.5 s
//! and the heels come down under a standing body (COM 0.9-1.0 m high). Why this way, on this
//! rig (hip flexion 120, knee 135, ankle dorsiflexion 20 degrees): a flat-footed deep squat
//! has its COM at the heels (computed from the rig's masses; the sit-back's kneel-sit is
//! 0.45 m ahead of the toes), so the feet cannot be brought under the COM on the knees; on
//! the toes there is no ankle torque to balance with, so the push back must end with the
//! COM just at the toes' edge (pushed past it, or held there, the body fell on its back; the
//! rise started with the COM 0.1 m ahead ran it 0.2-0.3 m forward onto the face), and the
//! rise must be fast (slower extensions let the body pivot about the toes, either way).
//! Where it fails: the trials that never reach all fours (two forward of seed 81: a
//! sideways topple on all fours, as before), and one that stood and fell forward before
//! the handover margin held. It is fragile: on seeds 91 and 111 (never tuned on) 2 and 1 of
//! ten forward falls stand, and small changes to the push back's stop (the 0.3 s
//! prediction) stood none (see the architecture notes).
//!
//! - **Bid**: goal `Stand`, the body lying still — a part other than a foot on the ground,
//!   the COM below `max_com_height` and slower than `rest_speed`: 0.5 (above the ragdoll's
//!   0.1; balance and the protective fall do not bid on a lying body). A standing body
//!   never draws a bid.
//! - **Prone or supine** is read from the pelvis's forward axis (the spine joint's frame Z
//!   on the pelvis: the model's forward at the bind pose) against the world up: below the
//!   horizontal is prone.
//! - **Phases** (each a key pose in the limits file's joint angles, the right side
//!   mirrored, reached by ramping every joint's target from where it was at the phase's
//!   start with a smoothstep over the phase's ramp): prone: `Flatten` (limbs laid out, the
//!   trunk turned face down) -> `Knees` (knees drawn under the hips: the pelvis lifts) ->
//!   `Hands` (the trunk raised level onto the forearms) -> `AllFours` (straight arms, settled
//!   on both hands) -> `TuckToes` (ankles to their dorsiflexion limit, the chest forward over
//!   the hands) -> `Arch` (back rounded, hips and knees fully flexed: the knees lift onto
//!   hands and toes) -> `PushBack` (the shoulders push the body back, their target fed by
//!   the COM's place over the toes, until the COM 0.3 s ahead is 1 cm behind the toes' edge)
//!   -> `Rise` (all joints towards standing in 0.5 s, balance's ankle strategy on the
//!   ankles) -> `Stand` (held, the ankle drives' targets pressing the toes down as the COM
//!   goes forward of the feet's centre; succeeds once balance's entry conditions hold with the COM
//!   and the capture point 3 cm inside the feet and the COM slower than 0.15 m/s, and the
//!   supervisor's next round gives the body to balance). Supine:
//!   `SitUp` (the body curls up, which tips it onto its side) -> `RollOver` (the higher
//!   side's knee and hand go down in front and pull it over) -> `Knees` ... A body that
//!   turns face up in a prone phase starts again from `SitUp`.
//! - **Joints** are held by implicit orientation drives of absolute stiffness
//!   `stiffness_scale * g * m * l` (m l: mass times COM lever of the heavier side of the
//!   joint, the load it may have to lift when the other side rests on the ground), damped
//!   about `m l^2`, torque-capped at human strength.
//! - **Explicit torques** where a drive cannot: the shoulders by a PD between upper arm and
//!   chest (the clavicle between them is too light: its drive, capped by the solver on the
//!   clavicle's own inertia, gave way under the arm's push); the trunk's orientation (pitch
//!   towards the phase's target along the heading, no roll) by a world-frame PD on the
//!   whole body's inertia `m r^2`, applied to the pelvis across the hips and to the chest
//!   across the shoulders, so the limbs braced on the ground carry it (across the hips
//!   alone once the hands are off the ground; from the arch on it corrects only the roll,
//!   side to side); in the rise the ankle torques of balance's ankle strategy (a
//!   [`BalanceController`] with default parameters, run inside this controller). Internal
//!   torques only: no force from outside the character.
//! - **Fails** when a phase outlasts its timeout or the get-up `max_time_s`, or when
//!   anything but the feet touches the ground while it stands.

use glam::{Quat, Vec2, Vec3};
use marionette_physics::{OrientationDrive, Spring};
use serde::{Deserialize, Serialize};

use crate::balance::{BalanceController, human_torque_cap};
use crate::controller::{ControlContext, Controller, Goal, Status};
use crate::error::{ControllerError, check_params};

/// The get-up controller's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GetUpParams {
    /// It bids only when the COM is lower than this (m): lying, not crouching or standing
    /// (a standing COM is at 1.0 m on the shipped humanoid).
    pub max_com_height: f32,
    /// It bids only when the COM is slower than this (m/s).
    pub rest_speed: f32,
    /// Drive stiffness in units of `g * m * l` of the heavier side of each joint.
    pub stiffness_scale: f32,
    /// Damping ratio of the drives (about the heavier side's inertia `m l^2`).
    pub damping_ratio: f32,
    /// Natural frequency of the shoulders' explicit hold (Hz).
    pub arm_hertz: f32,
    /// Natural frequency of the trunk's orientation hold (Hz).
    pub trunk_hertz: f32,
    /// Radius of gyration of the whole body for the trunk hold's inertia `m r^2` (m).
    pub trunk_radius: f32,
    /// Longest a get-up may take before it fails (s).
    pub max_time_s: f32,
}

impl Default for GetUpParams {
    fn default() -> Self {
        GetUpParams {
            max_com_height: 0.4,
            rest_speed: 0.2,
            stiffness_scale: 3.0,
            damping_ratio: 0.3,
            arm_hertz: 6.0,
            trunk_hertz: 1.5,
            trunk_radius: 0.3,
            max_time_s: 12.0,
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
                ("arm_hertz", self.arm_hertz),
                ("trunk_hertz", self.trunk_hertz),
                ("trunk_radius", self.trunk_radius),
                ("max_time_s", self.max_time_s),
            ],
            &[
                ("rest_speed", self.rest_speed),
                ("damping_ratio", self.damping_ratio),
            ],
        )
    }
}

/// Which way the body lay when the get-up began.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Lying {
    /// Face down.
    Prone,
    /// Face up.
    Supine,
}

/// The phases of a get-up (see the module documentation for their order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Supine: curl up as in a sit-up; the curl tips the body onto its side.
    SitUp,
    /// On the side: the higher side's knee and hand go down in front of the body and pull
    /// it over onto its front; the lower arm goes overhead out of the way.
    RollOver,
    /// Prone: limbs laid out straight (arms out to the sides, legs a little apart), the
    /// trunk turned face down.
    Flatten,
    /// The knees drawn under the hips (the pelvis lifts on them), forearms down beside the
    /// chest.
    Knees,
    /// The same limbs, the trunk raised level onto the forearms, which stand upright beside
    /// the chest (elbows bent 90 degrees, upper arms out).
    Hands,
    /// Straight arms: hands and knees under the body, the trunk off the ground.
    AllFours,
    /// The toes tucked under (ankles dorsiflexed to their limit), still on hands and knees:
    /// each foot stands on its front edge behind the knee.
    TuckToes,
    /// The back rounded (spine and chest flexed), hips and knees fully flexed: the knees
    /// come off the ground, the body rests on hands and toes.
    Arch,
    /// The arms push the body back (the shoulders flex towards the head) until the COM,
    /// predicted 0.3 s ahead, is over the front edge of the feet: a squat on the toes, the
    /// hands on the ground or just off it.
    PushBack,
    /// Fast (0.5 s) up to standing from the squat, the arms swinging down; the ankles are
    /// balance's (its ankle strategy keeps the COM over the feet).
    Rise,
    /// Standing, ankles held at neutral, hips a little flexed; it succeeds once balance's
    /// entry conditions hold with a 3 cm margin and the COM is slower than 0.15 m/s.
    Stand,
}

/// Joint angles of a key pose (degrees; twist, swing Y, swing Z in the limits file's
/// convention for the left side; the right side mirrors twist and swing Z). Joints a pose
/// does not name (clavicles, wrists, ankles unless set) are held at the bind pose.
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
#[derive(Default)]
struct PhaseSpec {
    pose: KeyPose,
    /// The pose of the side that was higher at the phase's start, when it differs.
    upper_side: Option<KeyPose>,
    /// The trunk's pitch above the horizontal at the end of the ramp (degrees; 0 face
    /// down, head along the heading; 90 upright); `None`: the trunk is left to the joints.
    pitch_deg: Option<f32>,
    /// Whether the trunk hold is reacted across the hips only (the hands are off the
    /// ground: a torque across the shoulders would only swing the arms).
    hips_only: bool,
    /// Without a pitch: whether the trunk is still held level side to side (its roll about
    /// the heading, towards face down).
    level: bool,
    ramp_s: f32,
    timeout_s: f32,
}

fn spec(phase: Phase) -> PhaseSpec {
    match phase {
        // Curled: spine and chest flexed, hips flexed, arms reaching forward.
        Phase::SitUp => PhaseSpec {
            pose: KeyPose {
                spine: [0.0, -40.0, 0.0],
                chest: [0.0, -40.0, 0.0],
                neck: [0.0, -25.0, 0.0],
                shoulder: [0.0, -90.0, -30.0],
                hip: [0.0, -80.0, 0.0],
                ..Default::default()
            },
            upper_side: None,
            pitch_deg: Some(80.0),
            ramp_s: 0.85,
            timeout_s: 2.0,
            ..Default::default()
        },
        // No trunk hold here: measured, it disturbed the roll (backward falls reaching all
        // fours 4 -> 5 of 10 without it, forward 8 -> 10).
        Phase::RollOver => PhaseSpec {
            pose: KeyPose {
                shoulder: [0.0, 0.0, 80.0],
                hip: [0.0, -45.0, 0.0],
                knee: [0.0, 90.0, 0.0],
                ..Default::default()
            },
            upper_side: Some(KeyPose {
                shoulder: [0.0, -90.0, 0.0],
                elbow: [0.0, -30.0, 0.0],
                hip: [0.0, -90.0, 10.0],
                knee: [0.0, 90.0, 0.0],
                ..Default::default()
            }),
            pitch_deg: None,
            ramp_s: 0.7,
            timeout_s: 2.0,
            ..Default::default()
        },
        Phase::Flatten => PhaseSpec {
            pose: KeyPose {
                hip: [0.0, 0.0, 10.0],
                ..Default::default()
            },
            upper_side: None,
            pitch_deg: Some(0.0),
            ramp_s: 0.85,
            timeout_s: 2.0,
            ..Default::default()
        },
        // Knees apart (abducted 15 degrees) for a wider base: drawn together the body
        // toppled onto its side.
        Phase::Knees => PhaseSpec {
            pose: KeyPose {
                elbow: [0.0, -90.0, 0.0],
                hip: [0.0, -90.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            upper_side: None,
            pitch_deg: Some(-20.0),
            ramp_s: 0.7,
            timeout_s: 2.0,
            ..Default::default()
        },
        Phase::Hands => PhaseSpec {
            pose: KeyPose {
                elbow: [0.0, -90.0, 0.0],
                hip: [0.0, -90.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            upper_side: None,
            pitch_deg: Some(10.0),
            ramp_s: 0.5,
            timeout_s: 2.0,
            ..Default::default()
        },
        // Shoulders flexed 80 and abducted 20 (the arms point out of the chest at the ground,
        // a little towards the head), elbows nearly straight, hips and knees at 90: a table
        // on hands and knees. Without the abduction the shoulders stopped at 45-55 degrees
        // of flexion under the load, the upper arms touching the chest's hull (the pair
        // collides; likely the cause, as the same load with the abduction reaches 75): the
        // arms slanted back, the chest sagged to 0.3 m and the head touched the ground; with
        // it the chest stands at about 0.5 m.
        Phase::AllFours => PhaseSpec {
            pose: KeyPose {
                shoulder: [0.0, -80.0, 20.0],
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -90.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            pitch_deg: Some(0.0),
            ramp_s: 0.85,
            timeout_s: 2.0,
            ..Default::default()
        },
        // From all fours the ankles go to their dorsiflexion limit: the feet stand on their
        // front edges behind the knees. The shoulders lean the chest forward over the hands
        // (60 degrees instead of all fours' 80), unloading the knees.
        Phase::TuckToes => PhaseSpec {
            pose: KeyPose {
                shoulder: [0.0, -60.0, 20.0],
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -90.0, 15.0],
                knee: [0.0, 90.0, 0.0],
                ankle: [0.0, -20.0, 0.0],
                neck: [0.0, 20.0, 0.0],
                ..Default::default()
            },
            pitch_deg: Some(0.0),
            ramp_s: 0.6,
            timeout_s: 2.0,
            ..Default::default()
        },
        // Spine and chest flexed 40 each, hips 120 (abducted 30: the thighs beside the
        // belly), knees 135: with hands and toes on the ground the rounded back draws them
        // together and the knees lift (seed 81's third forward fall: knees 0.24 m up,
        // the COM 0.29 m ahead of the toes, hands 0.67 m ahead, standing still). Only the
        // roll is held.
        Phase::Arch => PhaseSpec {
            pose: KeyPose {
                spine: [0.0, -40.0, 0.0],
                chest: [0.0, -40.0, 0.0],
                shoulder: [0.0, -60.0, 20.0],
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -120.0, 30.0],
                knee: [0.0, 135.0, 0.0],
                ankle: [0.0, -20.0, 0.0],
                neck: [0.0, 20.0, 0.0],
            },
            level: true,
            ramp_s: 1.0,
            timeout_s: 3.0,
            ..Default::default()
        },
        // The legs and back as in the arch; the shoulders' target is set every step from
        // the COM's place over the toes (`push_back_shoulder`), this pose's is a default.
        Phase::PushBack => PhaseSpec {
            pose: KeyPose {
                spine: [0.0, -40.0, 0.0],
                chest: [0.0, -40.0, 0.0],
                shoulder: sagittal_shoulder(PUSH_BACK_BASE_DEG),
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -120.0, 30.0],
                knee: [0.0, 135.0, 0.0],
                ankle: [0.0, -20.0, 0.0],
                neck: [0.0, 20.0, 0.0],
            },
            level: true,
            ramp_s: 1.5,
            timeout_s: 6.0,
            ..Default::default()
        },
        // Everything extends at once, fast, from the squat on the toes: started with the COM
        // over the toes' edge the push goes straight up (started 0.1 m ahead of it, the
        // COM ran forward 0.2-0.3 m and the body fell on its face; pushed back past the
        // toes and held there, it fell on its back). Arms 30 degrees forward of hanging.
        Phase::Rise => PhaseSpec {
            pose: KeyPose {
                shoulder: sagittal_shoulder(30.0),
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, 0.0, 10.0],
                knee: [0.0, 5.0, 0.0],
                ..Default::default()
            },
            level: true,
            hips_only: true,
            ramp_s: 0.5,
            timeout_s: 3.0,
            ..Default::default()
        },
        // Held until balance's entry conditions hold with a margin. The ankles at neutral
        // by their drives, moved by the COM's offset (`stance_ankle`; balance's ankle
        // strategy here left the heels up and the COM at the toes' edge: the handovers that
        // followed failed), hips flexed 10 (0 or 15: fewer standing; measured on seeds
        // 81/82).
        Phase::Stand => PhaseSpec {
            pose: KeyPose {
                shoulder: sagittal_shoulder(60.0),
                elbow: [0.0, -5.0, 0.0],
                hip: [0.0, -10.0, 5.0],
                knee: [0.0, 5.0, 0.0],
                ..Default::default()
            },
            level: true,
            hips_only: true,
            ramp_s: 0.6,
            timeout_s: f32::INFINITY,
            ..Default::default()
        },
    }
}

/// Shoulder flexion of the push back at the start (degrees; see [`sagittal_shoulder`]):
/// all fours' arms.
const PUSH_BACK_BASE_DEG: f32 = 104.0;

/// How far ahead the push back predicts the COM (s).
const PREDICT_S: f32 = 0.3;

/// The push back ends when the predicted COM is this far ahead of the toes' edge (m;
/// negative: behind it). 0: the rise that followed ran the COM to the front edge of the
/// feet; -0.02 and -0.03: fewer stood.
const PUSH_BACK_STOP_M: f32 = -0.01;

/// The shoulder angles (twist, swing Y, swing Z) that point the upper arm `flexion_deg`
/// from hanging along the trunk towards the chest's front (90) and on to overhead (180),
/// in the sagittal plane of the chest (the bind pose's arm is out to the side, so the swing
/// turns it by 90 degrees about an axis in the chest's front-up plane).
fn sagittal_shoulder(flexion_deg: f32) -> [f32; 3] {
    let t = flexion_deg.to_radians();
    [0.0, -90.0 * t.sin(), -90.0 * t.cos()]
}

fn next_phase(phase: Phase) -> Option<Phase> {
    match phase {
        Phase::SitUp => Some(Phase::RollOver),
        Phase::RollOver | Phase::Flatten => Some(Phase::Knees),
        Phase::Knees => Some(Phase::Hands),
        Phase::Hands => Some(Phase::AllFours),
        Phase::AllFours => Some(Phase::TuckToes),
        Phase::TuckToes => Some(Phase::Arch),
        Phase::Arch => Some(Phase::PushBack),
        Phase::PushBack => Some(Phase::Rise),
        Phase::Rise => Some(Phase::Stand),
        Phase::Stand => None,
    }
}

/// The relative rotation with joint angles `a` (rad: twist, swing Y, swing Z), the inverse
/// of [`marionette_rig::animation::joint_angles`]: the swing turns frame X to its
/// direction, after the twist about X.
fn from_angles(a: Vec3) -> Quat {
    let phi = (a.y * a.y + a.z * a.z).sqrt();
    let swing = if phi < 1e-7 {
        Quat::IDENTITY
    } else {
        // joint_angles: swing_y = -phi b.z / s, swing_z = phi b.y / s for the axis b.
        let b = Vec3::new(phi.cos(), phi.sin() * a.z / phi, -phi.sin() * a.y / phi);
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

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Gets a lying body up onto its feet and over to balance; see the module documentation.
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
    lying: Option<Lying>,
    phase: Option<Phase>,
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
    failed: bool,
    /// Explicit torques of this step per joint, summed before they are capped.
    torques: Vec<Vec3>,
    /// Balance's ankle strategy (default parameters), run in the rise; its entry conditions
    /// (with a margin) are when the get-up succeeds.
    balance: BalanceController,
    /// Whether `balance` has been activated for this get-up's time on the feet.
    on_feet: bool,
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
            failed: false,
            torques: Vec::new(),
            balance: BalanceController::default(),
            on_feet: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &GetUpParams {
        &self.params
    }

    /// How the body lay when this get-up began (`None` before it is first activated).
    pub fn lying(&self) -> Option<Lying> {
        self.lying
    }

    /// The phase now (`None` while inactive).
    pub fn phase(&self) -> Option<Phase> {
        self.phase
    }

    fn lying_still(&self, ctx: &ControlContext) -> bool {
        let s = ctx.state();
        !s.non_foot_contacts.is_empty()
            && s.com_height < self.params.max_com_height
            && s.com_velocity.length() < self.params.rest_speed
    }

    /// The pelvis's forward (the model's forward at the bind pose) and up axes in the world,
    /// read from the spine joint's frame on the pelvis.
    fn pelvis_axes(ctx: &ControlContext) -> Result<(Vec3, Vec3), ControllerError> {
        let c = ctx.character();
        let pelvis = c.require_part("pelvis")?;
        let spine = c.require_part("spine")?;
        let j = c
            .joint_of_child(spine)
            .ok_or_else(|| ControllerError::MissingBody("spine".into()))?;
        let frame = ctx.joint(j)?.local_frame_a;
        let r = ctx.state().body_poses[pelvis].rotation * frame.rotation;
        Ok((r * Vec3::Z, r * Vec3::X))
    }

    fn enter(&mut self, ctx: &ControlContext, phase: Phase) -> Result<(), ControllerError> {
        let s = ctx.state();
        for (j, d) in self.joints.iter_mut().enumerate() {
            d.from = s.joints.get(j).map_or(Quat::IDENTITY, |js| js.relative);
        }
        self.phase = Some(phase);
        self.phase_start = s.time;
        let (forward, up) = Self::pelvis_axes(ctx)?;
        self.pitch_from = up.y.clamp(-1.0, 1.0).asin();
        // The body rolls towards its lower side. Its left is up x forward; a rotation by +a
        // about the long axis turns the front towards the left, i.e. rolls it to the left.
        self.right_up = up.cross(forward).y < 0.0;
        let h = Vec3::new(self.heading.x, 0.0, self.heading.y);
        let f = forward - h * forward.dot(h);
        // The front's angle from face down about the heading.
        let a = (-Vec3::Y).cross(f).dot(h).atan2(-f.y);
        // The trunk target turns from `roll_from` to 0: rolling left needs it negative.
        let towards_left = self.right_up;
        self.roll_from = match (towards_left, a > 0.0) {
            (true, true) => a - std::f32::consts::TAU,
            (false, false) => a + std::f32::consts::TAU,
            _ => a,
        };
        Ok(())
    }

    fn add_torque(&mut self, j: usize, torque: Vec3) {
        if let Some(t) = self.torques.get_mut(j) {
            *t += torque;
        }
    }

    /// Turns the trunk towards `pitch` (rad above the horizontal along the heading) and
    /// `roll` (rad about the long axis from face down) by a world-frame PD torque on the
    /// pelvis, reacted across the hips, and on the chest, reacted across the shoulders.
    fn hold_trunk(
        &mut self,
        ctx: &ControlContext,
        pitch: f32,
        roll: f32,
        hips_only: bool,
        roll_only: bool,
    ) -> Result<(), ControllerError> {
        let c = ctx.character();
        let s = ctx.state();
        let (forward, up) = Self::pelvis_axes(ctx)?;
        let h = Vec3::new(self.heading.x, 0.0, self.heading.y);
        let want_up = h * pitch.cos() + Vec3::Y * pitch.sin();
        let want_forward =
            Quat::from_axis_angle(want_up, roll) * (-Vec3::Y * pitch.cos() + h * pitch.sin());
        let error = (frame_rotation(want_up, want_forward) * frame_rotation(up, forward).inverse())
            .to_scaled_axis();
        let pelvis = c.require_part("pelvis")?;
        let inertia = s.mass * self.params.trunk_radius * self.params.trunk_radius;
        let w = std::f32::consts::TAU * self.params.trunk_hertz;
        let torque = inertia * (w * w * error - 2.0 * w * s.body_velocities[pelvis].angular);
        // Only the part about the heading (the roll, side to side), when the pitch is left to
        // the joints.
        let torque = if roll_only { h * torque.dot(h) } else { torque };
        let roles: &[Role] = if hips_only {
            &[Role::Hip]
        } else {
            &[Role::Hip, Role::Shoulder]
        };
        let share = 1.0 / roles.len() as f32;
        for &role in roles {
            let set: Vec<usize> = (0..self.joints.len())
                .filter(|&j| self.joints[j].role == role)
                .collect();
            for &j in &set {
                // Half on the pelvis (across the hips), half on the chest (across the
                // shoulders, whose torque the clavicle passes on): +t on the body above.
                // With the hands off the ground all of it goes across the hips.
                self.add_torque(j, -torque * share / set.len() as f32);
            }
        }
        Ok(())
    }

    /// Holds the upper arm of shoulder joint `j` at the relative rotation `target` (with the
    /// clavicle at its bind pose) by an explicit PD torque between the upper arm and the
    /// chest, with gravity compensation of the arm; the same torque across the clavicle's
    /// joint passes the reaction on to the chest.
    fn hold_shoulder(
        &mut self,
        ctx: &ControlContext,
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
        let pivot = anchor(ctx, j)?;
        let (m, com) = s.mass_and_com(c, &c.child_subtree[j]);
        let inertia = m * (com - pivot).length_squared().max(0.02 * 0.02);
        let w = std::f32::consts::TAU * self.params.arm_hertz;
        let rate = s.body_velocities[upper].angular - s.body_velocities[chest].angular;
        let gravity = ctx.physics().settings.gravity;
        let hold = -(com - pivot).cross(gravity * m);
        let torque = inertia * (w * w * error.to_scaled_axis() - 2.0 * w * rate) + hold;
        self.add_torque(j, torque);
        self.add_torque(k, torque);
        Ok(())
    }

    /// How far the COM is ahead of the feet's front edge along the body's heading now (m),
    /// and its speed that way (m/s). The heading: the pelvis's up and forward axes, level.
    fn com_ahead_of_toes(&self, ctx: &ControlContext) -> Result<(f32, f32), ControllerError> {
        let c = ctx.character();
        let s = ctx.state();
        let (forward, up) = Self::pelvis_axes(ctx)?;
        let h = Vec3::new(forward.x + up.x, 0.0, forward.z + up.z).normalize_or(Vec3::Z);
        let mut front = 0.0;
        for (f, &part) in c.feet.iter().enumerate() {
            let pose = s.body_poses[part];
            let most = c.foot_soles[f]
                .iter()
                .map(|v| pose.transform_point(*v).dot(h))
                .fold(f32::NEG_INFINITY, f32::max);
            front += most / c.feet.len().max(1) as f32;
        }
        Ok((s.com.dot(h) - front, s.com_velocity.dot(h)))
    }

    /// The push back's shoulder flexion (degrees, see [`sagittal_shoulder`]): from all
    /// fours' 104, 150 degrees more per metre that the COM, 0.3 s ahead, is further ahead of
    /// the toes than 6 cm, within 95-140. Pushing at a fixed 130 or more the body went on
    /// backwards over the toes and fell on its back (0.5-1 m/s when the hands came off).
    fn push_back_shoulder(&self, ctx: &ControlContext) -> Result<f32, ControllerError> {
        let (x, v) = self.com_ahead_of_toes(ctx)?;
        Ok((PUSH_BACK_BASE_DEG + 150.0 * (x + PREDICT_S * v - 0.06)).clamp(95.0, 140.0))
    }

    /// The stance's ankle strategy by the ankle drives (degrees of plantarflexion added to
    /// the neutral target): 100 per metre that the COM is ahead of the support polygon's
    /// centre along the heading and 20 per m/s it moves that way, within 15: the toes press
    /// down as the COM goes forward. Measured on seeds 81/82: 6 and 1 stand (without it 6
    /// and 0; with the sign turned, 1 and 0).
    fn stance_ankle(&self, ctx: &ControlContext) -> Result<f32, ControllerError> {
        let s = ctx.state();
        let Some(centre) = s.support.centre() else {
            return Ok(0.0);
        };
        let (forward, up) = Self::pelvis_axes(ctx)?;
        let h = Vec2::new(forward.x + up.x, forward.z + up.z).normalize_or(Vec2::Y);
        let e = (Vec2::new(s.com.x, s.com.z) - centre).dot(h);
        let v = Vec2::new(s.com_velocity.x, s.com_velocity.z).dot(h);
        Ok((100.0 * e + 20.0 * v).clamp(-15.0, 15.0))
    }

    /// Standing still enough to hand over: balance would bid (its default parameters),
    /// with the COM and the capture point 3 cm inside the support polygon, the COM slower
    /// than 0.15 m/s, the stance's ramp done. A handover at balance's own 1 cm margin failed
    /// within 0.6 s (the capture point left the polygon) in three of seven.
    fn standing(&self, ctx: &ControlContext) -> bool {
        let s = ctx.state();
        s.time - self.phase_start >= spec(Phase::Stand).ramp_s
            && s.com_to_support_edge > 0.03
            && s.capture_point_to_support_edge > 0.03
            && s.com_velocity.length() < 0.15
            && self.balance.bid(ctx, &Goal::Stand) > 0.0
    }

    /// The measured condition that ends `phase`.
    fn phase_done(&self, ctx: &ControlContext, phase: Phase, elapsed: f32) -> bool {
        let s = ctx.state();
        let ramp = elapsed >= spec(phase).ramp_s;
        let forward_y = Self::pelvis_axes(ctx).map_or(0.0, |(f, _)| f.y);
        match phase {
            // On its side or further.
            Phase::SitUp => ramp && forward_y < 0.5,
            // Over onto the front.
            Phase::RollOver => ramp && forward_y < -0.3,
            Phase::Flatten | Phase::Knees | Phase::Hands => ramp,
            Phase::AllFours => {
                let c = ctx.character();
                let trunk_free = ["pelvis", "spine", "chest", "head"]
                    .iter()
                    .all(|n| c.part(n).is_none_or(|k| !s.non_foot_contacts.contains(&k)));
                // Settled on both hands before it sits back: a sit-back from one hand tipped
                // the body over sideways.
                let touching = |names: [&str; 2]| {
                    names
                        .iter()
                        .any(|n| c.part(n).is_some_and(|k| s.non_foot_contacts.contains(&k)))
                };
                let settled = touching(["hand_l", "forearm_l"])
                    && touching(["hand_r", "forearm_r"])
                    && s.com_velocity.length() < 0.25;
                ramp && trunk_free && s.com_height > 0.3 && settled
            }
            Phase::TuckToes => ramp,
            // The knees off the ground: on hands and toes.
            Phase::Arch => ramp && self.only_touching(ctx, &["hand", "forearm"]),
            // The COM, 0.3 s ahead, 1 cm behind the toes' edge.
            Phase::PushBack => self
                .com_ahead_of_toes(ctx)
                .is_ok_and(|(x, v)| x + PREDICT_S * v < PUSH_BACK_STOP_M),
            Phase::Rise => ramp,
            Phase::Stand => false,
        }
    }

    /// Whether every part touching the ground other than the feet is named with one of
    /// `prefixes`.
    fn only_touching(&self, ctx: &ControlContext, prefixes: &[&str]) -> bool {
        let c = ctx.character();
        ctx.state()
            .non_foot_contacts
            .iter()
            .all(|&k| prefixes.iter().any(|p| c.part_names[k].starts_with(p)))
    }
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
        if self.failed || ctx.state().time - self.start > self.params.max_time_s {
            Status::Failed
        } else if self.phase == Some(Phase::Stand) && self.standing(ctx) {
            Status::Succeeded
        } else {
            Status::Running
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
            let (_, pb) = c.joint_parts[j];
            let pivot = anchor(ctx, j)?;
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
            self.joints.push(Driven {
                role: role_of(name),
                right: name.ends_with("_r"),
                stiffness,
                damping,
                cap: human_torque_cap(name),
                from: Quat::IDENTITY,
            });
        }
        self.torques = vec![Vec3::ZERO; self.joints.len()];
        let (forward, up) = Self::pelvis_axes(ctx)?;
        let lying = if forward.y <= 0.0 {
            Lying::Prone
        } else {
            Lying::Supine
        };
        self.lying = Some(lying);
        self.heading = Vec2::new(up.x, up.z).try_normalize().unwrap_or(Vec2::Y);
        self.start = s.time;
        self.failed = false;
        self.on_feet = false;
        let first = match lying {
            Lying::Prone => Phase::Flatten,
            Lying::Supine => Phase::SitUp,
        };
        self.enter(ctx, first)
    }

    fn step(&mut self, ctx: &mut ControlContext, dt: f32) -> Result<(), ControllerError> {
        let Some(mut phase) = self.phase else {
            return Ok(());
        };
        let now = ctx.state().time;
        let face_up = Self::pelvis_axes(ctx)?.0.y > 0.3;
        let prone_phase = matches!(
            phase,
            Phase::Flatten | Phase::Knees | Phase::Hands | Phase::AllFours
        );
        if prone_phase && face_up {
            // It turned face up (a limb swung it over): curl onto the side first.
            phase = Phase::SitUp;
            self.enter(ctx, phase)?;
        } else if self.phase_done(ctx, phase, now - self.phase_start) {
            if let Some(next) = next_phase(phase) {
                phase = next;
                self.enter(ctx, phase)?;
            }
        } else if now - self.phase_start > spec(phase).timeout_s {
            self.failed = true;
        } else if phase == Phase::Stand && !ctx.state().non_foot_contacts.is_empty() {
            // Fallen out of the stance: give the body up rather than hold the pose lying.
            self.failed = true;
        }
        let mut sp = spec(phase);
        let blend = smoothstep((now - self.phase_start) / sp.ramp_s.max(1e-3));
        if phase == Phase::PushBack {
            sp.pose.shoulder = sagittal_shoulder(self.push_back_shoulder(ctx)?);
        }
        if phase == Phase::Stand {
            sp.pose.ankle[1] += self.stance_ankle(ctx)?;
        }
        // In the fast rise the ankles are balance's; its ankle strategy keeps the COM over
        // the feet as the heels come down.
        let feet_phase = phase == Phase::Rise;
        if feet_phase && !self.on_feet {
            self.balance.activate(ctx)?;
            self.on_feet = true;
        }
        self.torques.iter_mut().for_each(|t| *t = Vec3::ZERO);
        for j in 0..self.joints.len() {
            let d = self.joints[j];
            if feet_phase && d.role == Role::Ankle {
                // The ankles are balance's: a damping drive and its explicit torque.
                continue;
            }
            let pose = match sp.upper_side {
                Some(upper) if d.right == self.right_up => upper,
                _ => sp.pose,
            };
            let target = d
                .from
                .slerp(pose.target(d.role, d.right), blend)
                .normalize();
            let drive = OrientationDrive {
                target,
                target_angular_velocity: Vec3::ZERO,
                spring: Spring::Stiffness {
                    stiffness: d.stiffness,
                    damping: d.damping,
                },
                max_torque: d.cap,
            };
            ctx.set_orientation_drive(j, Some(drive))?;
            if d.role == Role::Shoulder {
                self.hold_shoulder(ctx, j, target)?;
            }
        }
        if let Some(pitch) = sp.pitch_deg {
            let pitch = self.pitch_from + (pitch.to_radians() - self.pitch_from) * blend;
            // The trunk turns from its roll at the phase's start to face down over the
            // ramp; sitting up faces the feet (half a turn from face down).
            let roll = if phase == Phase::SitUp {
                std::f32::consts::PI
            } else {
                self.roll_from * (1.0 - blend)
            };
            self.hold_trunk(ctx, pitch, roll, sp.hips_only, false)?;
        } else if sp.level {
            // Held at the pitch it has: only the roll is corrected.
            let up = Self::pelvis_axes(ctx)?.1;
            let pitch = up.y.clamp(-1.0, 1.0).asin();
            self.hold_trunk(ctx, pitch, 0.0, sp.hips_only, true)?;
        }
        // Every explicit torque of a joint together stays within the joint's human cap
        // (its drive, capped alike, comes on top).
        for j in 0..self.joints.len() {
            let t = self.torques[j].clamp_length_max(self.joints[j].cap);
            if t != Vec3::ZERO {
                ctx.add_joint_torque(j, t)?;
            }
        }
        if feet_phase {
            self.balance.step_on(ctx, dt, None, None, false)?;
        }
        Ok(())
    }

    fn deactivate(&mut self, ctx: &mut ControlContext) {
        for j in 0..ctx.character().joints.len() {
            // Errors here mean the joint is gone; there is nothing left to remove then.
            let _ = ctx.reset_drives(j);
        }
        self.balance.deactivate(ctx);
        self.on_feet = false;
        self.joints.clear();
        self.torques.clear();
        self.phase = None;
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

    #[test]
    fn mirrored_key_pose_flips_twist_and_swing_z() {
        let pose = KeyPose {
            hip: [10.0, -90.0, 15.0],
            ..Default::default()
        };
        let l = joint_angles(pose.target(Role::Hip, false));
        let r = joint_angles(pose.target(Role::Hip, true));
        assert!((l.x + r.x).abs() < 1e-4 && (l.y - r.y).abs() < 1e-4 && (l.z + r.z).abs() < 1e-4);
    }
}
