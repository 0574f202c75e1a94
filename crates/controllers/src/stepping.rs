//! The stepping controller: this module owns [`SteppingController`] and [`SteppingParams`].
//! When the capture point leaves the support polygon it steps towards it (up to `max_steps`
//! steps), holds the new stance still, and succeeds, so that the balance controller takes
//! the body back.
//!
//! - **Bid**: goal `Stand`, both feet on the ground and nothing else, pelvis below
//!   `max_tilt_deg`, capture point outside the polygon and within `max_step + beyond` of a
//!   foot: 0.9 (above the protective fall's 0.6). With the capture point inside it bids 0.3
//!   only while it already holds the body (after its recovery, until balance, cooling down
//!   after the failure that handed the body over, can take it back), and 0 on a body it does
//!   not hold: it never bids on a quiet stance. Rounds are held only when the active
//!   controller fails, so stepping takes over when balance fails (its capture-point test).
//! - **Where to step** (world XZ): the capture point of the linear inverted pendulum over
//!   the stance foot `p` runs away as `p + (c - p) e^(omega t)`; the swing foot's sole centre
//!   is aimed, every frame, at where it will be at touchdown, `beyond` past it along the
//!   direction the capture point left the polygon in, sideways `lateral_margin` outside it
//!   on the swing side (the body falls towards the swing side while on one foot) and at
//!   least `min_width` beside the stance foot, at most `max_step` from the stance foot.
//! - **Which foot**: the loaded foot farthest along the excursion (for a push straight
//!   ahead, the right one by a tie-break); with `alternate` off, later steps again go to the
//!   foot on the side the capture point leaves towards.
//! - **Swing** (`swing_s`): the foot comes up first (`clearance`), travels, and comes down
//!   over the last third; the hip and knee targets come from a two-link inverse kinematics
//!   (the knee bends forwards). Hip and knee get explicit world-frame PD torques across
//!   their joints on the swing across each bone (inertia of the leg below the joint,
//!   gravity compensation, damping towards the target's own rate), capped at human
//!   strength: implicit drives see only the next body's inertia and the solver caps them far
//!   below what swings a leg. The foot is carried flat (its sole turned parallel to the
//!   ground at lift-off, yaw kept) by a frequency drive of `foot_hertz`. The stance ankle
//!   runs the ankle strategy of an inner [`BalanceController`] (the swing foot excluded,
//!   weight shared by the COM), and the stance hip holds the pelvis upright in the world
//!   (`trunk_hertz`, the torque reacted on the stance thigh: SIMBICON's stance-hip trick).
//! - **Touchdown** (the swing foot loaded late in the swing, or near its target): the inner
//!   balance controller is activated again on the new stance (posture recorded, ankle
//!   strategy on both feet). The COM is then held where it comes to rest
//!   (`hold_where_caught`) rather than brought to the new polygon's centre: a long step's
//!   polygon is a thin slanted band that the COM left sideways on its way to the centre.
//!   That point then slides to the polygon's centre at `slide_speed` before it succeeds, so
//!   that balance finds the COM where it would bring it. Another step is taken when the
//!   capture point leaves the new polygon by more than `restep_margin` (by a foot the COM
//!   has left, off the ground, when `step_unloaded_foot`).
//! - **Closing step** (feet farther apart than `closing_distance`, off by default: measured
//!   worse): once the COM is slow and the capture point inside, the rear foot steps up
//!   beside the front one, level with the predicted capture point.
//! - **Fails** on a body other than a foot touching the ground, the pelvis past
//!   `fail_tilt_deg`, a swing that finds no ground within `2 swing_s`, or a capture point
//!   still outside after `max_steps` steps: the supervisor hands over (the protective fall).
//!   **Succeeds** after `min_hold_s` with both feet down, no swing, the capture point inside
//!   and the COM slower than `settle_speed`.
//! - **Deactivate** resets every drive of the character (its own and the inner balance's).
//!
//! Measured with the push test (0.2 s at the pelvis, `--scan-past 10`), ankle-only balance
//! -> with stepping: 45 deg 35 -> 46 N s, 90 deg 25.5 -> 39, 135 deg 21.5 -> 24, 180 deg
//! 28.5 -> 40.5, 270 deg 25 -> 39; 0, 225 and 315 deg unchanged (27.5, 22, 35.5). The inner
//! balance holds a split stance by the line between the soles
//! (`BalanceParams::split_stance_distance`). Not reached: the issue's 45 N s in every
//! direction. What still fails: a trailing foot the COM has left lifts off by itself (its
//! leg straight, held as a strut by its posture drives), the body on the front foot alone
//! falls over the trailing side, and the closing step sets the COM moving again.

use glam::{Quat, Vec2, Vec3};
use marionette_physics::{Joint, OrientationDrive, Pose, Spring};
use serde::{Deserialize, Serialize};

use crate::balance::{BalanceController, BalanceParams, human_torque_cap};
use crate::controller::{ControlContext, Controller, Goal, Status};
use crate::error::ControllerError;

/// The stepping controller's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SteppingParams {
    /// Duration of a swing (s).
    pub swing_s: f32,
    /// Lift of the swing foot's ankle over the middle of the swing (m).
    pub clearance: f32,
    /// Longest step: target distance from the stance foot's centre (m).
    pub max_step: f32,
    /// Narrowest stance: the target stays this far beside the stance foot (m).
    pub min_width: f32,
    /// How far past the predicted capture point, along the push, the sole's centre lands (m).
    pub beyond: f32,
    /// Sideways, the swing foot's sole centre lands this far outside the predicted capture
    /// point, on the swing side (m): while on one foot the body falls towards the swing
    /// side; with 0.0-0.07 the COM came to rest outside the new polygon's outer edge.
    pub lateral_margin: f32,
    /// After a recovery step's touchdown, the rear leg's hip and knee posture drives are
    /// scaled by this (1: as balance holds them).
    pub trail_stiffness_scale: f32,
    /// Whether further recovery steps alternate feet (`true`) or go to the foot on the side
    /// the capture point leaves towards (`false`).
    pub alternate: bool,
    /// The inner ankle strategy shares the weight between the feet by the COM's position
    /// (`true`) or by the commanded centre of pressure's (`false`, as balance does). `true`
    /// keeps a long split stance's rear ankle from pushing with the whole weight's moment,
    /// but measured worse sideways (no sideways push recovered), so it is off.
    pub shares_by_com: bool,
    /// After a recovery step, hold the COM where it came to rest (`true`) rather than bring
    /// it to the new polygon's centre.
    pub hold_where_caught: bool,
    /// After a recovery step, a foot the COM has left (off the ground) steps when the capture
    /// point leaves the other foot's polygon by `restep_margin`, lies on the free foot's side
    /// of the loaded one and outside the hull of both soles. Measured: backward 28.5 ->
    /// 40 N s, 135 deg 20.5 -> 22 N s, sideways unchanged (without the hull test sideways
    /// lost its gain).
    pub step_unloaded_foot: bool,
    /// The point the COM is held at after a step slides to the new polygon's centre at this
    /// speed (m/s) before it succeeds (0: it stays where the COM came to rest). Measured
    /// with the 32 pushes past balance's figures (4 per direction): 0 -> 10 recovered,
    /// 0.05 -> 12, 0.1 -> 13, 0.2 -> 12; the push test's maxima are the same.
    pub slide_speed: f32,
    /// Most steps of one recovery.
    pub max_steps: u32,
    /// After a touchdown, another step is taken only when the capture point is this far
    /// outside the new polygon (m): closer in, the ankles can still bring it back.
    pub restep_margin: f32,
    /// After a touchdown, the next step is decided no sooner than this (s).
    pub touchdown_s: f32,
    /// After the recovery steps, feet farther apart than this (m) are brought together by a
    /// closing step of the rear foot beside the front one. The default, 5 m, never closes:
    /// with 0.3 m no forward push between 30 and 50 N s was recovered (the rear foot's swing
    /// set the COM moving again), without it 30 N s is.
    pub closing_distance: f32,
    /// The COM must be slower than this (m/s) for the closing step to begin shifting it over
    /// the front foot, and again for the rear foot to lift.
    pub close_speed: f32,
    /// A closing step lands at most this far behind the front foot's centre, level with the
    /// COM (m).
    pub close_back: f32,
    /// The rear foot lifts for the closing step once the COM is within this distance of the
    /// front foot's sole (m; it need not be over it: the closing foot lands beside the COM).
    pub close_reach: f32,
    /// Stance width of a closing step: the rear foot lands this far beside the front (m).
    pub stance_width: f32,
    /// Natural frequency of the swing leg's explicit hip and knee PD (Hz).
    pub swing_hertz: f32,
    /// Natural frequency of the swing foot's drive that keeps its sole flat (Hz).
    pub foot_hertz: f32,
    /// Largest angular velocity of a swing segment's target fed forward to its damping
    /// (rad/s): the target is recomputed each frame from the running capture point, and
    /// its finite difference can jump.
    pub max_swing_rate: f32,
    /// Natural frequency of the pelvis's hold upright (Hz): a PD torque on the pelvis about
    /// the body above the hips, reacted on the stance thighs. 1.5 let the pelvis pitch 12-20
    /// degrees during a forward step; 5 holds it within a few.
    pub trunk_hertz: f32,
    /// Largest pelvis tilt to bid (degrees).
    pub max_tilt_deg: f32,
    /// Pelvis tilt at which it fails (degrees).
    pub fail_tilt_deg: f32,
    /// Least time it holds the body after the last touchdown before it succeeds (s).
    pub min_hold_s: f32,
    /// COM speed below which it may succeed (m/s).
    pub settle_speed: f32,
    /// The inner balance controller's parameters (posture and ankle strategy).
    pub balance: BalanceParams,
}

impl Default for SteppingParams {
    /// The defaults, chosen with pushes 1.5-8.5 N s past balance's own figure in each of the
    /// 8 directions and then the push test (scans of `lateral_margin` 0.0-0.13, `beyond`
    /// 0.0-0.15, `close_speed`, `restep_margin`, `shares_by_com`, `hold_where_caught`,
    /// `alternate`, `step_unloaded_foot`, the closing step on and off). `lateral_margin` 0.1
    /// with `shares_by_com` off recovers sideways pushes (0.07: none); forward pushes then
    /// recover nothing past the ankles' 27.5 N s (with 0.07 and `shares_by_com` on, 30 N s
    /// alone of 28-50 N s, and no sideways push).
    fn default() -> Self {
        SteppingParams {
            swing_s: 0.3,
            clearance: 0.06,
            max_step: 0.75,
            min_width: 0.12,
            beyond: 0.05,
            lateral_margin: 0.1,
            trail_stiffness_scale: 1.0,
            alternate: false,
            shares_by_com: false,
            hold_where_caught: true,
            step_unloaded_foot: true,
            slide_speed: 0.1,
            max_steps: 3,
            restep_margin: 0.06,
            touchdown_s: 0.1,
            closing_distance: 5.0,
            close_speed: 0.3,
            close_back: 0.12,
            close_reach: 0.04,
            stance_width: 0.2,
            swing_hertz: 8.0,
            foot_hertz: 10.0,
            max_swing_rate: 15.0,
            trunk_hertz: 5.0,
            max_tilt_deg: 30.0,
            fail_tilt_deg: 45.0,
            min_hold_s: 0.3,
            settle_speed: 0.1,
            balance: BalanceParams::default(),
        }
    }
}

impl SteppingParams {
    fn validate(&self) -> Result<(), ControllerError> {
        let positive = [
            ("swing_s", self.swing_s),
            ("max_step", self.max_step),
            ("swing_hertz", self.swing_hertz),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ControllerError::config(format!(
                    "stepping: {name} = {v} must be finite and positive"
                )));
            }
        }
        let non_negative = [
            ("clearance", self.clearance),
            ("min_width", self.min_width),
            ("lateral_margin", self.lateral_margin),
            ("trail_stiffness_scale", self.trail_stiffness_scale),
            ("slide_speed", self.slide_speed),
            ("restep_margin", self.restep_margin),
            ("closing_distance", self.closing_distance),
            ("touchdown_s", self.touchdown_s),
            ("stance_width", self.stance_width),
            ("close_back", self.close_back),
            ("close_reach", self.close_reach),
            ("close_speed", self.close_speed),
            ("trunk_hertz", self.trunk_hertz),
            ("max_swing_rate", self.max_swing_rate),
            ("foot_hertz", self.foot_hertz),
            ("beyond", self.beyond),
            ("max_tilt_deg", self.max_tilt_deg),
            ("fail_tilt_deg", self.fail_tilt_deg),
            ("min_hold_s", self.min_hold_s),
            ("settle_speed", self.settle_speed),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControllerError::config(format!(
                    "stepping: {name} = {v} must be finite and >= 0"
                )));
            }
        }
        Ok(())
    }
}

/// One leg's chain: the joints and parts from the pelvis to the foot.
#[derive(Clone, Copy, Debug)]
struct Leg {
    /// Index into `Character::feet` (and the state's per-foot arrays).
    foot_index: usize,
    foot: usize,
    /// Hip, knee and ankle joints.
    joints: [usize; 3],
    /// Thigh and shin lengths: hip to knee, knee to ankle anchors (m).
    lengths: [f32; 2],
}

/// A swing in progress.
#[derive(Clone, Copy, Debug)]
struct Swing {
    leg: usize,
    /// The direction the capture point left the polygon in when the step was decided
    /// (world XZ, unit): the foot lands `beyond` past the predicted capture point along it.
    direction_xz: Vec2,
    start: f32,
    /// Ankle position at lift-off (world).
    from: Vec3,
    /// The foot's rotation at lift-off (world; flat on the ground), kept through the swing.
    foot_rotation: Quat,
    /// From the ankle to the sole's centre at lift-off (world XZ).
    sole_offset: Vec2,
    /// A closing step's fixed landing point (sole centre, world XZ); `None` for a recovery
    /// step, which aims at the running capture point.
    closing: Option<Vec2>,
    /// The ankle's height above its sole's ground at lift-off (m).
    ankle_height: f32,
    /// The wanted bone directions (world) of thigh and shin last frame (for their rate).
    wanted: [Option<Vec3>; 2],
}

/// Steps towards the capture point; see the module documentation.
///
/// ```
/// use marionette_controllers::{Controller, SteppingController, SteppingParams};
///
/// let stepping = SteppingController::new(SteppingParams::default()).unwrap();
/// assert_eq!(stepping.name(), "stepping");
/// assert!(SteppingController::new(SteppingParams { swing_s: 0.0, ..Default::default() }).is_err());
/// ```
#[derive(Clone, Debug)]
pub struct SteppingController {
    params: SteppingParams,
    balance: BalanceController,
    legs: Vec<Leg>,
    swing: Option<Swing>,
    /// Steps taken in this recovery.
    pub steps: u32,
    /// Where the current swing aims the foot (world XZ of the sole's centre).
    pub target: Option<Vec2>,
    /// Time of the last touchdown, or activation.
    settled_since: f32,
    /// Set when a swing found no ground or the steps ran out.
    given_up: bool,
    /// A closing step waiting for the COM to come over the front foot: (rear leg, front
    /// foot's polygon centre, the rear foot's landing point).
    closing: Option<(usize, Vec2, Vec2)>,
    /// The leg that stepped last in this recovery.
    last_leg: Option<usize>,
    /// The direction (world XZ, unit) of the first recovery step: the way the body went.
    recovery_direction: Option<Vec2>,
    /// Whether the closing step has been taken (one per recovery).
    closed: bool,
    /// Where the COM came to rest after a recovery step (world XZ): held there.
    hold_point: Option<Vec2>,
    /// Whether it holds the body (between `activate` and `deactivate`).
    holding: bool,
}

/// World position of a joint's anchor on its parent body.
fn anchor(world: &hecs::World, joint: hecs::Entity) -> Option<Vec3> {
    let j = world.get::<&Joint>(joint).ok()?;
    let pa = *world.get::<&Pose>(j.body_a).ok()?;
    Some(pa.transform_point(j.local_frame_a.position))
}

/// A foot turned flat: `rotation` (the foot's world rotation) with its sole's normal turned
/// onto world up, yaw kept; and the sole's centre from the ankle (world, the foot flat).
/// `sole` is the foot's sole in its body frame, `ankle_on_foot` the ankle joint's anchor on
/// the foot. A sole of fewer than 3 vertices leaves the rotation as it is.
fn flat_foot(sole: &[Vec3], ankle_on_foot: Vec3, rotation: Quat) -> (Quat, Vec3) {
    if sole.len() < 3 {
        return (rotation, Vec3::ZERO);
    }
    let centre = sole.iter().copied().sum::<Vec3>() / sole.len() as f32;
    // The sole's plane: its longest chord and the vertex farthest from that chord's line.
    let mut chord = (sole[0], sole[1], 0.0f32);
    for (i, &a) in sole.iter().enumerate() {
        for &b in &sole[i + 1..] {
            let d = a.distance_squared(b);
            if d > chord.2 {
                chord = (a, b, d);
            }
        }
    }
    let (a, b, _) = chord;
    let axis = (b - a).normalize_or_zero();
    let far = sole
        .iter()
        .copied()
        .max_by(|p, q| {
            let dp = (*p - a).reject_from_normalized(axis).length_squared();
            let dq = (*q - a).reject_from_normalized(axis).length_squared();
            dp.total_cmp(&dq)
        })
        .unwrap_or(centre);
    let mut normal = (b - a).cross(far - a).normalize_or_zero();
    // Up, towards the foot's body (its frame's origin lies above its sole).
    if normal.dot(-centre) < 0.0 {
        normal = -normal;
    }
    if normal == Vec3::ZERO {
        return (rotation, rotation * (centre - ankle_on_foot));
    }
    let flat = (arc(rotation * normal, Vec3::Y) * rotation).normalize();
    (flat, flat * (centre - ankle_on_foot))
}

/// Shortest rotation taking unit `from` to unit `to`.
fn arc(from: Vec3, to: Vec3) -> Quat {
    Quat::from_rotation_arc(from.normalize_or_zero(), to.normalize_or_zero())
}

impl SteppingController {
    /// A stepping controller with `params`. Errors: a parameter out of range.
    pub fn new(params: SteppingParams) -> Result<Self, ControllerError> {
        params.validate()?;
        Ok(SteppingController {
            balance: BalanceController::new(params.balance.clone()),
            params,
            legs: Vec::new(),
            swing: None,
            steps: 0,
            target: None,
            settled_since: 0.0,
            given_up: false,
            last_leg: None,
            closing: None,
            recovery_direction: None,
            closed: false,
            hold_point: None,
            holding: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SteppingParams {
        &self.params
    }

    /// Holds the pelvis upright in the world (a push and a swing's reaction pitch it, and
    /// the posture drives only hold it relative to the thighs): a PD torque on the pelvis
    /// about the body above the hips, applied across the stance hips (`swing_leg` excluded).
    fn hold_upright(
        &self,
        ctx: &mut ControlContext,
        swing_leg: Option<usize>,
    ) -> Result<(), ControllerError> {
        let c = ctx.character().clone();
        let s = ctx.state();
        let Some(pelvis) = self.legs.first().map(|l| c.joint_parts[l.joints[0]].0) else {
            return Ok(());
        };
        let Some(up) = s.pelvis_up(pelvis) else {
            return Ok(());
        };
        let stance: Vec<usize> = self
            .legs
            .iter()
            .enumerate()
            .filter(|(i, _)| Some(*i) != swing_leg)
            .map(|(_, l)| l.joints[0])
            .collect();
        if stance.is_empty() {
            return Ok(());
        }
        let upper: Vec<usize> = (0..c.bodies.len())
            .filter(|k| {
                !self
                    .legs
                    .iter()
                    .any(|l| c.child_subtree[l.joints[0]].contains(k))
            })
            .collect();
        let m: f32 = upper.iter().map(|&k| c.part_masses[k]).sum();
        let com = upper
            .iter()
            .map(|&k| s.body_coms[k] * c.part_masses[k])
            .sum::<Vec3>()
            / m.max(1e-6);
        let hip = s.body_poses[pelvis].position;
        let inertia = m * (com - hip).length_squared().max(0.05 * 0.05);
        let w = std::f32::consts::TAU * self.params.trunk_hertz;
        let (kp, kd) = (w * w * inertia, 2.0 * w * inertia);
        // Tilt only: the yaw is the feet's business.
        let error = Quat::from_rotation_arc(up.normalize_or_zero(), Vec3::Y).to_scaled_axis();
        let mut rate = s.body_velocities[pelvis].angular;
        rate.y = 0.0;
        let torque = kp * error - kd * rate;
        let share = torque / stance.len() as f32;
        for j in stance {
            let cap = human_torque_cap(&c.part_names[c.joint_parts[j].1]);
            // + on the child (the thigh), - on the parent: the pelvis gets `share`.
            ctx.add_joint_torque(j, -share.clamp_length_max(cap))?;
        }
        Ok(())
    }

    /// After recovery steps: with the feet far apart, brings the COM over the front foot,
    /// then swings the rear foot beside it.
    fn plan_closing(&mut self, ctx: &ControlContext) -> Result<(), ControllerError> {
        let s = ctx.state();
        let p = &self.params;
        if self.legs.len() != 2 {
            return Ok(());
        }
        // The COM must first come to rest: shifting it over the front foot while it still
        // moved overshot.
        let slow = s.com_velocity.length() < p.close_speed && s.capture_point_to_support_edge > 0.0;
        if self.closing.is_none() && slow && !self.closed {
            let (a, b) = (self.sole_centre(ctx, 0), self.sole_centre(ctx, 1));
            if a.distance(b) <= p.closing_distance {
                return Ok(());
            }
            // The front foot is the one farther along the COM's way (the facing when it is
            // at rest); the other closes up beside it.
            let facing = ctx.character().facing();
            let forward = Vec2::new(facing.x, facing.z);
            let way = self.recovery_direction.unwrap_or(forward);
            let front = if (a - b).dot(way) >= 0.0 { 0 } else { 1 };
            let rear = 1 - front;
            let (front_centre, rear_centre) = if front == 0 { (a, b) } else { (b, a) };
            let right = Vec2::new(-facing.z, facing.x);
            // Straight up along the facing, level with the front foot (or with the COM when it
            // stayed behind the front foot's centre: the new polygon then holds it); sideways
            // where it is, but at least `stance_width` and at most twice that beside the front
            // foot (a swing across the body overshot).
            let across = (rear_centre - front_centre).dot(right);
            let side = across.signum();
            let width = across.abs().clamp(p.stance_width, 2.0 * p.stance_width);
            // Beside the front foot; how far back is decided during the swing (`landing`).
            let land = front_centre + right * side * width;
            self.closing = Some((rear, front_centre, land));
        }
        let Some((rear, _, land)) = self.closing else {
            return Ok(());
        };
        // Lift once the COM is over (or within `close_reach` of) the front foot's sole.
        let front = &self.legs[1 - rear];
        let over = s
            .foot_supports
            .get(front.foot_index)
            .is_some_and(|f| f.signed_distance(Vec2::new(s.com.x, s.com.z)) > -p.close_reach);
        if over && slow {
            self.start_swing(ctx, rear, Vec2::ZERO)?;
            if let Some(sw) = &mut self.swing {
                sw.closing = Some(land);
            }
            // Not a recovery step: it does not count against `max_steps`.
            self.steps -= 1;
            self.closing = None;
            self.closed = true;
        }
        Ok(())
    }

    /// The convex hull of both soles on the ground (world XZ), whether or not they touch it.
    fn both_soles(&self, ctx: &ControlContext) -> crate::state::SupportPolygon {
        let c = ctx.character();
        let s = ctx.state();
        let points: Vec<Vec2> = self
            .legs
            .iter()
            .flat_map(|l| {
                let pose = s.body_poses[l.foot];
                c.foot_soles[l.foot_index].iter().map(move |&v| {
                    let w = pose.transform_point(v);
                    Vec2::new(w.x, w.z)
                })
            })
            .collect();
        crate::state::SupportPolygon {
            vertices: crate::state::convex_hull_2d(&points),
            ground_height: s.support.ground_height,
        }
    }

    /// The centre of a leg's sole (world XZ), whether or not the foot touches the ground.
    fn sole_centre(&self, ctx: &ControlContext, leg: usize) -> Vec2 {
        let c = ctx.character();
        let l = self.legs[leg];
        let pose = ctx.state().body_poses[l.foot];
        let sole = &c.foot_soles[l.foot_index];
        if sole.is_empty() {
            return Vec2::new(pose.position.x, pose.position.z);
        }
        let mean = sole.iter().map(|&v| pose.transform_point(v)).sum::<Vec3>() / sole.len() as f32;
        Vec2::new(mean.x, mean.z)
    }

    /// Whether a foot is in the air now.
    pub fn swinging(&self) -> bool {
        self.swing.is_some()
    }

    fn standing(ctx: &ControlContext) -> bool {
        let s = ctx.state();
        !s.feet_on_ground.is_empty()
            && s.feet_on_ground.iter().all(|&f| f)
            && s.non_foot_contacts.is_empty()
    }

    /// Capture point excursion outside the polygon (m) and its direction from the centre.
    fn excursion(ctx: &ControlContext) -> Option<(f32, Vec2)> {
        let s = ctx.state();
        let centre = s.support.centre()?;
        let d = s.capture_point - centre;
        (d.length_squared() > 1e-12).then(|| (-s.capture_point_to_support_edge, d.normalize()))
    }

    /// The legs of the character: pelvis -> thigh -> shin -> foot chains.
    fn find_legs(ctx: &ControlContext) -> Result<Vec<Leg>, ControllerError> {
        let c = ctx.character();
        let mut legs = Vec::new();
        for (foot_index, &foot) in c.feet.iter().enumerate() {
            let Some(ankle) = c.joint_of_child(foot) else {
                continue;
            };
            let shin = c.joint_parts[ankle].0;
            let Some(knee) = c.joint_of_child(shin) else {
                continue;
            };
            let thigh = c.joint_parts[knee].0;
            let Some(hip) = c.joint_of_child(thigh) else {
                continue;
            };
            let at = |j: usize| {
                anchor(ctx.world(), c.joints[j])
                    .ok_or_else(|| ControllerError::MissingEntity(format!("joint {j}")))
            };
            let (h, k, a) = (at(hip)?, at(knee)?, at(ankle)?);
            legs.push(Leg {
                foot_index,
                foot,
                joints: [hip, knee, ankle],
                lengths: [(k - h).length(), (a - k).length()],
            });
        }
        Ok(legs)
    }

    /// The leg to swing next: the first step by [`Self::choose_leg`], then the feet in turn
    /// (the trailing foot steps past the one that just landed).
    fn next_leg(&self, ctx: &ControlContext, dir: Vec2) -> Option<usize> {
        // The feet in turn (the trailing foot steps past the one that just landed) unless
        // the capture point leaves sideways past the foot that landed: then that foot steps
        // out again (the other would have to cross over).
        match self.last_leg {
            Some(last) if self.legs.len() == 2 && self.params.alternate => Some(1 - last),
            _ => self.choose_leg(ctx, dir),
        }
    }

    /// The leg to swing for an excursion towards `dir`: the loaded foot farthest that way.
    fn choose_leg(&self, ctx: &ControlContext, dir: Vec2) -> Option<usize> {
        let s = ctx.state();
        let centre = s.support.centre()?;
        let lateral = Vec2::new(-dir.y, dir.x);
        self.legs
            .iter()
            .enumerate()
            .filter(|(_, l)| s.feet_on_ground.get(l.foot_index) == Some(&true))
            .map(|(i, l)| {
                let p = s.body_poses[l.foot].position;
                let offset = Vec2::new(p.x, p.z) - centre;
                // Along the excursion first; ties (a push straight ahead) by side.
                (i, offset.dot(dir) + 1e-3 * offset.dot(lateral).signum())
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }

    fn start_swing(
        &mut self,
        ctx: &ControlContext,
        leg: usize,
        direction_xz: Vec2,
    ) -> Result<(), ControllerError> {
        let s = ctx.state();
        let c = ctx.character();
        let l = self.legs[leg];
        let at = |j: usize| {
            anchor(ctx.world(), c.joints[j])
                .ok_or_else(|| ControllerError::MissingEntity(format!("joint {j}")))
        };
        let a = at(l.joints[2])?;
        // The foot is carried flat (its sole parallel to the ground, its yaw kept) rather than
        // as it left the ground: a rear foot leaves on its toe, and carried so it landed on
        // its toe and slid. The sole's centre and the ankle's height follow from the flat foot.
        let ankle_on_foot = ctx.joint(l.joints[2])?.local_frame_b.position;
        let lifted = s.body_poses[l.foot].rotation;
        let (flat, sole_from_ankle) = flat_foot(&c.foot_soles[l.foot_index], ankle_on_foot, lifted);
        self.swing = Some(Swing {
            leg,
            direction_xz,
            wanted: [None; 2],
            start: s.time,
            from: a,
            foot_rotation: flat,
            sole_offset: Vec2::new(sole_from_ankle.x, sole_from_ankle.z),
            closing: None,
            ankle_height: (-sole_from_ankle.y).max(0.02),
        });
        self.steps += 1;
        self.last_leg = Some(leg);
        Ok(())
    }

    /// Where the swing foot's sole centre should land (world XZ).
    fn landing(&self, ctx: &ControlContext, swing: &Swing, remaining: f32) -> Option<Vec2> {
        let s = ctx.state();
        let p = &self.params;
        let stance = self
            .legs
            .iter()
            .enumerate()
            .find(|(i, l)| *i != swing.leg && s.feet_on_ground.get(l.foot_index) == Some(&true))
            .map(|(_, l)| l);
        let stance_centre = stance
            .and_then(|l| s.foot_supports.get(l.foot_index))
            .and_then(|f| f.centre());
        let cp = s.capture_point;
        let run = (s.omega * remaining.max(0.0)).exp();
        if let Some(base) = swing.closing {
            // A closing step lands beside the front foot (`base`), level along the facing
            // with where the capture point will be at touchdown (the COM, behind the front
            // foot, falls back while the rear foot swings: landed level with the COM, the
            // foot was passed), at most `close_back` behind.
            let facing = ctx.character().facing();
            let forward = Vec2::new(facing.x, facing.z);
            let predicted = stance_centre.map_or(cp, |c| c + (cp - c) * run);
            let along = (predicted - base).dot(forward).clamp(-p.close_back, 0.0);
            return Some(base + forward * along);
        }
        let stance_centre = stance_centre?;
        let predicted = stance_centre + (cp - stance_centre) * run;
        // Past the capture point along the push, not along the line from the stance foot:
        // that made long diagonal steps whose polygon was a thin slanted strip.
        let mut target = predicted + swing.direction_xz * p.beyond;
        // Never cross over: keep the swing foot on its own side of the stance foot.
        let facing = ctx.character().facing();
        let right = Vec2::new(-facing.z, facing.x);
        let swing_pos = s.body_poses[self.legs[swing.leg].foot].position;
        let side = (Vec2::new(swing_pos.x, swing_pos.z) - stance_centre)
            .dot(right)
            .signum();
        // Sideways, the sole's centre lands `lateral_margin` outside the predicted capture
        // point (the body falls towards the swing side while on one foot: a foot placed on
        // the capture point's line left the COM outside the new polygon's outer edge), and
        // at least `min_width` beside the stance foot.
        let across = (target - stance_centre).dot(right) * side;
        let across_capture = (predicted - stance_centre).dot(right) * side;
        let wanted = p.min_width.max(across_capture + p.lateral_margin);
        if across < wanted {
            target += right * side * (wanted - across);
        }
        let reach = target - stance_centre;
        if reach.length() > p.max_step {
            target = stance_centre + reach.normalize() * p.max_step;
        }
        Some(target)
    }

    fn drive_swing(&mut self, ctx: &mut ControlContext, dt: f32) -> Result<(), ControllerError> {
        let Some(sw) = self.swing else {
            return Ok(());
        };
        let p = self.params.clone();
        let s = ctx.state().clone();
        let c = ctx.character().clone();
        let l = self.legs[sw.leg];
        let tau = ((s.time - sw.start) / p.swing_s).clamp(0.0, 1.0);
        let remaining = p.swing_s * (1.0 - tau);
        if let Some(t) = self.landing(ctx, &sw, remaining) {
            self.target = Some(t);
        }
        let Some(target) = self.target else {
            return Ok(());
        };
        let from_xz = Vec2::new(sw.from.x, sw.from.z);
        let smoothstep = |x: f32| {
            let x = x.clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        };
        // The foot first comes up (a loaded foot dragged along the ground when it was asked
        // to lift and travel at once: the lift was a sine, slow at the start), travels once
        // it is up, and comes down over the last `lower` of the swing.
        let (lift, lower) = (0.25, 0.35);
        let travel = smoothstep((tau - 0.5 * lift) / (1.0 - 0.5 * lift - lower));
        // The ankle goes where it puts the sole's centre on the target.
        let dest = target - sw.sole_offset;
        let xz = from_xz + (dest - from_xz) * travel;
        // Up, level, down; pressed a little below the ground at the end so that it lands.
        // Measured from the ankle's height at lift-off (from the ground under the flat foot
        // the swing rose a little less and recovered less: measured, forward 30 N s).
        let ground = sw.from.y - sw.ankle_height;
        let height = p.clearance * smoothstep(tau / lift).min(smoothstep((1.0 - tau) / lower));
        let y = ground + sw.ankle_height + height - 0.02 * tau * tau;
        let ankle_goal = Vec3::new(xz.x, y, xz.y);
        // Two-link IK: knee in the plane of the leg and the facing, bent forwards.
        let hip = anchor(ctx.world(), c.joints[l.joints[0]])
            .ok_or_else(|| ControllerError::MissingEntity("hip".into()))?;
        let [l1, l2] = l.lengths;
        let to_ankle = ankle_goal - hip;
        let dist = to_ankle.length().clamp(0.05, 0.995 * (l1 + l2));
        let u = to_ankle.normalize_or_zero();
        let forward = c.facing();
        let w = (forward - u * forward.dot(u)).normalize_or_zero();
        let a = (l1 * l1 - l2 * l2 + dist * dist) / (2.0 * dist);
        let height = (l1 * l1 - a * a).max(0.0).sqrt();
        let knee = hip + u * a + w * height;
        let ankle = hip + u * dist;
        let pelvis = c.joint_parts[l.joints[0]].0;
        let omega = std::f32::consts::TAU * p.swing_hertz;
        let gravity = ctx.physics().settings.gravity;
        let (thigh, shin) = (c.joint_parts[l.joints[1]].0, c.joint_parts[l.joints[2]].0);
        // Hip and knee: explicit PD torques in the world frame on what each joint swings (the
        // leg below it, inertia from its mass and lever arm) plus gravity compensation. An
        // implicit drive sees only the next body's inertia, and the solver caps its
        // stiffness on that: far too soft for a whole leg. Their implicit drives only damp.
        let at = |j: usize| {
            anchor(ctx.world(), c.joints[j])
                .ok_or_else(|| ControllerError::MissingEntity(format!("joint {j}")))
        };
        let (knee_now, ankle_now) = (at(l.joints[1])?, at(l.joints[2])?);
        let _ = pelvis;
        // (joint, child part, pivot, bone now, bone wanted)
        let world_pd = [
            (l.joints[0], thigh, hip, knee_now - hip, knee - hip),
            (
                l.joints[1],
                shin,
                knee_now,
                ankle_now - knee_now,
                ankle - knee,
            ),
        ];
        for (k_pd, (j, child, pivot, bone_now, bone_wanted)) in world_pd.into_iter().enumerate() {
            let sub = &c.child_subtree[j];
            let m: f32 = sub.iter().map(|&k| c.part_masses[k]).sum();
            let com = sub
                .iter()
                .map(|&k| s.body_coms[k] * c.part_masses[k])
                .sum::<Vec3>()
                / m.max(1e-6);
            let inertia = m * (com - pivot).length_squared().max(0.02 * 0.02);
            // Only the swing across the bone is driven (as the protective fall does for the
            // arms): `inertia` is the swing inertia, and driving the spin about the bone with
            // it asked for many times the hip's strength.
            let (bone_now, bone_wanted) = (
                bone_now.normalize_or_zero(),
                bone_wanted.normalize_or_zero(),
            );
            let error = arc(bone_now, bone_wanted).to_scaled_axis();
            // The target moves: damp towards its own angular velocity (the finite difference
            // of the wanted bone direction), not towards rest, which fought the swing itself.
            let wanted_rate = match sw.wanted[k_pd] {
                Some(prev) if dt > 0.0 => (arc(prev, bone_wanted).to_scaled_axis() / dt)
                    .clamp_length_max(p.max_swing_rate),
                _ => Vec3::ZERO,
            };
            if let Some(sw) = &mut self.swing {
                sw.wanted[k_pd] = Some(bone_wanted);
            }
            let spin = s.body_velocities[child].angular;
            let rate = spin - bone_now * spin.dot(bone_now);
            let hold = -(com - pivot).cross(gravity * m);
            let torque =
                inertia * (omega * omega * error + 2.0 * omega * (wanted_rate - rate)) + hold;
            let cap = human_torque_cap(&c.part_names[child]);
            ctx.add_joint_torque(j, torque.clamp_length_max(cap))?;
            let damper = OrientationDrive {
                target: Quat::IDENTITY,
                target_angular_velocity: Vec3::ZERO,
                spring: Spring::Stiffness {
                    stiffness: 0.0,
                    damping: p.balance.ankle_damping,
                },
                max_torque: cap,
            };
            ctx.set_orientation_drive(j, Some(damper))?;
        }
        // The foot: kept level by its ankle's implicit drive (a light body: the drive's own
        // inertia is the right one), stiff enough for the toe that meets the ground.
        {
            let j = l.joints[2];
            let joint = ctx
                .world()
                .get::<&Joint>(c.joints[j])
                .map(|j| (j.local_frame_a.rotation, j.local_frame_b.rotation))
                .map_err(|_| ControllerError::MissingEntity(format!("joint {j}")))?;
            // Relative to the shin as it is, not as it is wanted: the foot is held flat in the
            // world even while the shin lags its target.
            let qa = s.body_poses[shin].rotation * joint.0;
            let qb = sw.foot_rotation * joint.1;
            let mut target = (qa.conjugate() * qb).normalize();
            if target.w < 0.0 {
                target = -target;
            }
            // A frequency spring: the foot is light, and the solver sizes the drive on its
            // own inertia, which is the right one here (a soft absolute stiffness let the
            // foot land 10 degrees off flat, on an edge).
            let drive = OrientationDrive {
                target,
                target_angular_velocity: Vec3::ZERO,
                spring: Spring::Frequency {
                    hertz: p.foot_hertz,
                    damping_ratio: 1.0,
                },
                max_torque: human_torque_cap(&c.part_names[l.foot]),
            };
            ctx.set_orientation_drive(j, Some(drive))?;
        }
        self.hold_upright(ctx, Some(sw.leg))?;
        Ok(())
    }
}

impl Controller for SteppingController {
    fn name(&self) -> &str {
        "stepping"
    }

    fn bid(&self, ctx: &ControlContext, goal: &Goal) -> f32 {
        if *goal != Goal::Stand || !Self::standing(ctx) {
            return 0.0;
        }
        let s = ctx.state();
        if s.trunk_tilt > self.params.max_tilt_deg.to_radians() {
            return 0.0;
        }
        match Self::excursion(ctx) {
            Some((e, _)) if e > 0.0 => {
                // Within reach of a foot's step.
                let reach = s.foot_supports.iter().filter_map(|f| f.centre()).any(|c| {
                    (s.capture_point - c).length() < self.params.max_step + self.params.beyond
                });
                if reach { 0.9 } else { 0.0 }
            }
            // Inside: only while it holds the body already (after its recovery, until balance,
            // cooling down after the failure that handed the body over, can take it back),
            // never on a body it does not hold.
            Some(_) if self.holding => 0.3,
            _ => 0.0,
        }
    }

    fn status(&self, ctx: &ControlContext) -> Status {
        let s = ctx.state();
        let p = &self.params;
        if self.given_up
            || !s.non_foot_contacts.is_empty()
            || s.trunk_tilt > p.fail_tilt_deg.to_radians()
        {
            return Status::Failed;
        }
        if let Some(sw) = self.swing
            && s.time - sw.start > 2.0 * p.swing_s
        {
            return Status::Failed;
        }
        let centred = match (self.hold_point, s.support.centre()) {
            (Some(h), Some(c)) if p.slide_speed > 0.0 => h.distance(c) < 1e-3,
            _ => true,
        };
        let settled = self.swing.is_none()
            && centred
            && self.closing.is_none()
            && Self::standing(ctx)
            && s.capture_point_to_support_edge > 0.0
            && s.com_velocity.length() < p.settle_speed;
        if settled && s.time - self.settled_since >= p.min_hold_s {
            return Status::Succeeded;
        }
        Status::Running
    }

    fn activate(&mut self, ctx: &mut ControlContext) -> Result<(), ControllerError> {
        self.holding = true;
        self.balance.activate(ctx)?;
        self.legs = Self::find_legs(ctx)?;
        self.swing = None;
        self.steps = 0;
        self.target = None;
        self.given_up = false;
        self.last_leg = None;
        self.closing = None;
        self.recovery_direction = None;
        self.closed = false;
        self.hold_point = None;
        self.settled_since = ctx.state().time;
        Ok(())
    }

    fn step(&mut self, ctx: &mut ControlContext, dt: f32) -> Result<(), ControllerError> {
        let s = ctx.state().clone();
        if let Some(sw) = self.swing {
            let l = self.legs[sw.leg];
            let down = s.feet_on_ground.get(l.foot_index) == Some(&true);
            let tau = (s.time - sw.start) / self.params.swing_s;
            // Landed: loaded late in the swing, or loaded near the target (a toe that never
            // left the ground early in the swing is not a landing).
            let sole = s.foot_supports.get(l.foot_index).and_then(|f| f.centre());
            let near = match (sole, self.target) {
                (Some(a), Some(b)) => a.distance(b) < 0.05,
                _ => false,
            };
            if down && (tau >= 0.9 || (tau > 0.5 && near)) {
                // Touchdown: stand on the new stance.
                self.swing = None;
                self.target = None;
                self.settled_since = s.time;
                self.balance.deactivate(ctx);
                self.balance.activate(ctx)?;
                // After a recovery step the rear leg trails: its hip and knee are held softer,
                // so that the COM can travel on over the front foot instead of being held
                // back by the closed chain of the two legs.
                if sw.closing.is_none() && self.params.trail_stiffness_scale < 1.0 {
                    let rear = self.legs[1 - sw.leg.min(1)];
                    for j in [rear.joints[0], rear.joints[1]] {
                        if let Some(mut d) = ctx.joint(j)?.orientation_drive {
                            if let Spring::Stiffness { stiffness, damping } = d.spring {
                                let k = self.params.trail_stiffness_scale;
                                d.spring = Spring::Stiffness {
                                    stiffness: stiffness * k,
                                    damping: damping * k.sqrt(),
                                };
                            }
                            ctx.set_orientation_drive(j, Some(d))?;
                        }
                    }
                }
            }
        }
        // After a touchdown the new foot's contact patch and the capture point take a few
        // frames to settle: no new step decided before then.
        let settling = self.steps > 0 && s.time - self.settled_since < self.params.touchdown_s;
        // The closing step may begin with the rear foot already unloaded (off the ground).
        let grounded = s.non_foot_contacts.is_empty() && s.feet_on_ground.iter().any(|&f| f);
        if self.swing.is_none() && grounded && !settling {
            match Self::excursion(ctx) {
                Some((e, dir))
                    if e > self.params.restep_margin
                        && (Self::standing(ctx)
                            || (self.steps > 0 && self.params.step_unloaded_foot)) =>
                {
                    self.closing = None;
                    // A trailing foot the COM has left (off the ground, unloaded) steps: it is
                    // free to move, and the polygon of the one loaded foot no longer holds the
                    // capture point (measured: backward-diagonal steps left the COM over the
                    // new foot and the old one in the air, and the body fell waiting).
                    // Only towards its own side of the loaded foot: on the far side it would
                    // have to cross over (a sideways push's trailing foot).
                    let unloaded = self
                        .legs
                        .iter()
                        .position(|l| s.feet_on_ground.get(l.foot_index) == Some(&false))
                        .filter(|&i| {
                            let (free, loaded) =
                                (self.sole_centre(ctx, i), self.sole_centre(ctx, 1 - i));
                            (s.capture_point - loaded).dot(free - loaded) > 0.0
                        })
                        // Not while the capture point lies between the two soles: the free foot
                        // comes down again by itself there, and stepping it (a sideways push's
                        // trailing foot) set the body moving again.
                        .filter(|_| self.both_soles(ctx).signed_distance(s.capture_point) <= 0.0);
                    let leg = if Self::standing(ctx) {
                        self.next_leg(ctx, dir)
                    } else {
                        unloaded
                    };
                    if self.steps >= self.params.max_steps {
                        self.given_up = true;
                    } else if let Some(leg) = leg {
                        self.recovery_direction.get_or_insert(dir);
                        self.closed = false;
                        self.start_swing(ctx, leg, dir)?;
                    }
                }
                _ if self.steps > 0 => self.plan_closing(ctx)?,
                _ => {}
            }
        }
        // Posture and the stance ankle's strategy; the swing leg's targets override.
        let lifted = self.swing.map(|sw| self.legs[sw.leg].foot_index);
        // After a recovery step the COM is held where it came to rest rather than brought to
        // the polygon's centre: the polygon of a long step is a thin slanted band, and on its
        // way to the centre the COM left it sideways.
        if self.steps > 0 && self.swing.is_none() && self.params.hold_where_caught {
            if self.hold_point.is_none() && s.com_velocity.length() < self.params.close_speed {
                self.hold_point = Some(Vec2::new(s.com.x, s.com.z));
            }
            // Then slid slowly to the polygon's centre, so that balance, which brings the COM
            // there at 0.7 Hz once it takes the body back, finds it there already.
            if let (Some(h), Some(c)) = (self.hold_point, s.support.centre())
                && Self::standing(ctx)
            {
                let d = c - h;
                let step = self.params.slide_speed * dt;
                self.hold_point = Some(if d.length() <= step {
                    c
                } else {
                    h + d.normalize() * step
                });
            }
        } else {
            self.hold_point = None;
        }
        let centre = self.hold_point.or(self.closing.map(|(_, c, _)| c));
        self.balance
            .step_on(ctx, dt, lifted, centre, self.params.shares_by_com)?;
        if self.swing.is_some() {
            self.drive_swing(ctx, dt)
        } else {
            self.hold_upright(ctx, None)
        }
    }

    fn deactivate(&mut self, ctx: &mut ControlContext) {
        self.balance.deactivate(ctx);
        for j in 0..ctx.character().joints.len() {
            // Errors here mean the joint is gone; there is nothing left to remove then.
            let _ = ctx.reset_drives(j);
        }
        self.swing = None;
        self.target = None;
        self.steps = 0;
        self.given_up = false;
        self.last_leg = None;
        self.closing = None;
        self.recovery_direction = None;
        self.closed = false;
        self.hold_point = None;
        self.holding = false;
    }

    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        Some(Box::new(self.clone()))
    }
}
