//! The stepping controller: when the capture point leaves the support polygon, it steps
//! towards it (up to `max_steps` steps), then stands on the new stance until the balance
//! controller can take the body back.
//!
//! - **Where to step**: the capture point of the linear inverted pendulum over the stance
//!   foot `p` runs away as `p + (c - p) e^(omega t)`; the swing foot is aimed at where it
//!   will be at touchdown, `beyond` further along the same line (at or beyond the capture
//!   point, so that the new polygon contains it with room), at most `max_step` from the
//!   stance foot and at least `min_width` beside it (the feet never cross).
//! - **Which foot**: the one on the side the body is going (its offset from the polygon's
//!   centre has the larger component along the excursion); for a push straight ahead, the
//!   left.
//! - **Swing**: the ankle follows a straight line to the target with a sine-shaped lift of
//!   `clearance`, over `swing_s`; the swing leg's hip and knee targets come from a two-link
//!   inverse kinematics of the thigh and shin lengths (the knee bends forward), the foot is
//!   kept level. The swing leg's drives are mass-independent springs of `swing_hertz`; the
//!   stance leg and the trunk keep the balance controller's posture, and the stance ankle
//!   its ankle strategy (an inner [`BalanceController`]).
//! - **Touchdown** (the swing foot loaded after half the swing): the inner balance
//!   controller is activated again on the new stance (it records the posture and runs the
//!   ankle strategy on both feet). If the capture point is still outside, the other foot
//!   steps next.
//! - **Bid**: goal `Stand`, feet on the ground and nothing else, pelvis below
//!   `max_tilt_deg`, capture point outside the polygon but within `max_step` of a foot:
//!   0.9; inside: 0.3 (it can also just stand, so the body is not dropped while the balance
//!   controller cools down after its failure).
//! - **Fails** on a body other than a foot touching the ground, the pelvis past
//!   `fail_tilt_deg`, a swing that finds no ground within `2 swing_s`, or a capture point
//!   still outside after `max_steps` steps. **Succeeds** after `min_hold_s` with both feet
//!   down, the capture point inside and the COM slower than `settle_speed`.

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
    /// Lift of the swing foot at mid-swing (m).
    pub clearance: f32,
    /// Longest step: target distance from the stance foot's centre (m).
    pub max_step: f32,
    /// Narrowest stance: the target stays this far beside the stance foot (m).
    pub min_width: f32,
    /// How far beyond the predicted capture point the foot is put (m).
    pub beyond: f32,
    /// Sideways, the swing foot's sole centre lands this far outside the predicted capture
    /// point, on the swing side (m).
    pub lateral_margin: f32,
    /// Most steps of one recovery.
    pub max_steps: u32,
    /// After a touchdown, another step is taken only when the capture point is this far
    /// outside the new polygon (m): closer in, the ankles can still bring it back.
    pub restep_margin: f32,
    /// After a touchdown, the next step is decided no sooner than this (s).
    pub touchdown_s: f32,
    /// After the recovery steps, feet farther apart than this (m) are brought together by a
    /// closing step of the rear foot beside the front one.
    pub closing_distance: f32,
    /// Stance width of a closing step: the rear foot lands this far beside the front (m).
    pub stance_width: f32,
    /// Natural frequency of the swing leg's drives (Hz).
    pub swing_hertz: f32,
    /// Natural frequency of the pelvis's hold upright during a swing (Hz): the stance hip
    /// turns the pelvis back to its orientation at lift-off, about the body above it.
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
    fn default() -> Self {
        SteppingParams {
            swing_s: 0.35,
            clearance: 0.06,
            max_step: 0.6,
            min_width: 0.12,
            beyond: 0.15,
            lateral_margin: 0.06,
            max_steps: 3,
            restep_margin: 0.02,
            touchdown_s: 0.1,
            closing_distance: 0.3,
            stance_width: 0.2,
            swing_hertz: 8.0,
            trunk_hertz: 1.5,
            max_tilt_deg: 30.0,
            fail_tilt_deg: 45.0,
            min_hold_s: 1.0,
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
            ("restep_margin", self.restep_margin),
            ("closing_distance", self.closing_distance),
            ("touchdown_s", self.touchdown_s),
            ("stance_width", self.stance_width),
            ("trunk_hertz", self.trunk_hertz),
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
    /// The world rotations of thigh and shin at lift-off, and their bone directions.
    thigh: (Quat, Vec3),
    shin: (Quat, Vec3),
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
}

/// World position of a joint's anchor on its parent body.
fn anchor(world: &hecs::World, joint: hecs::Entity) -> Option<Vec3> {
    let j = world.get::<&Joint>(joint).ok()?;
    let pa = *world.get::<&Pose>(j.body_a).ok()?;
    Some(pa.transform_point(j.local_frame_a.position))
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
            .filter(|k| !self.legs.iter().any(|l| c.child_subtree[l.joints[0]].contains(k)))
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
        if self.legs.len() != 2 {
            return Ok(());
        }
        if self.closing.is_none() {
            let centres: Vec<Option<Vec2>> = self
                .legs
                .iter()
                .map(|l| s.foot_supports.get(l.foot_index).and_then(|f| f.centre()))
                .collect();
            let (Some(a), Some(b)) = (centres[0], centres[1]) else {
                return Ok(());
            };
            if a.distance(b) <= self.params.closing_distance {
                return Ok(());
            }
            // The front foot is the one that stepped last; the other closes up beside it.
            let Some(front) = self.last_leg else {
                return Ok(());
            };
            let rear = 1 - front;
            let front_centre = centres[front].unwrap_or(a);
            let rear_centre = centres[rear].unwrap_or(b);
            let facing = ctx.character().facing();
            let right = Vec2::new(-facing.z, facing.x);
            let side = (rear_centre - front_centre).dot(right).signum();
            let land = front_centre + right * side * self.params.stance_width;
            self.closing = Some((rear, front_centre, land));
        }
        let Some((rear, front_centre, land)) = self.closing else {
            return Ok(());
        };
        // Lift once the COM is over the front foot's sole.
        let front = &self.legs[1 - rear];
        let over = s
            .foot_supports
            .get(front.foot_index)
            .is_some_and(|p| p.signed_distance(Vec2::new(s.com.x, s.com.z)) > 0.01);
        let _ = front_centre;
        if over {
            self.start_swing(ctx, rear, Vec2::ZERO)?;
            if let Some(sw) = &mut self.swing {
                sw.closing = Some(land);
            }
            // Not a recovery step: it does not count against `max_steps`.
            self.steps -= 1;
            self.closing = None;
        }
        Ok(())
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
        match self.last_leg {
            Some(last) if self.legs.len() == 2 => Some(1 - last),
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
        let (h, k, a) = (at(l.joints[0])?, at(l.joints[1])?, at(l.joints[2])?);
        let (thigh, shin) = (c.joint_parts[l.joints[1]].0, c.joint_parts[l.joints[2]].0);
        let ground = s
            .foot_supports
            .get(l.foot_index)
            .map_or(0.0, |p| p.ground_height);
        let sole = s
            .foot_supports
            .get(l.foot_index)
            .and_then(|f| f.centre())
            .unwrap_or(Vec2::new(a.x, a.z));
        self.swing = Some(Swing {
            leg,
            direction_xz,
            start: s.time,
            from: a,
            foot_rotation: s.body_poses[l.foot].rotation,
            sole_offset: sole - Vec2::new(a.x, a.z),
            closing: None,
            ankle_height: a.y - ground,
            thigh: (s.body_poses[thigh].rotation, (k - h).normalize_or_zero()),
            shin: (s.body_poses[shin].rotation, (a - k).normalize_or_zero()),
        });
        self.steps += 1;
        self.last_leg = Some(leg);
        if std::env::var("DBG_LEG").is_ok() {
            eprintln!("  t {:.2} swing leg {leg} ({}) steps {}", s.time, c.part_names[l.foot], self.steps);
        }
        Ok(())
    }

    /// Where the swing foot's sole centre should land (world XZ).
    fn landing(&self, ctx: &ControlContext, swing: &Swing, remaining: f32) -> Option<Vec2> {
        if swing.closing.is_some() {
            return swing.closing;
        }
        let s = ctx.state();
        let p = &self.params;
        let stance = self
            .legs
            .iter()
            .enumerate()
            .find(|(i, l)| *i != swing.leg && s.feet_on_ground.get(l.foot_index) == Some(&true))
            .map(|(_, l)| l)?;
        let stance_centre = s.foot_supports.get(stance.foot_index)?.centre()?;
        let cp = s.capture_point;
        let run = (s.omega * remaining.max(0.0)).exp();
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

    fn drive_swing(&mut self, ctx: &mut ControlContext) -> Result<(), ControllerError> {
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
        let smooth = tau * tau * (3.0 - 2.0 * tau);
        // The ankle goes where it puts the sole's centre on the target.
        let dest = target - sw.sole_offset;
        let xz = from_xz + (dest - from_xz) * smooth;
        // Lift as a sine, and press a little below the ground at the end so it lands.
        let ground = sw.from.y - sw.ankle_height;
        let y = ground + sw.ankle_height + p.clearance * (std::f32::consts::PI * tau).sin()
            - 0.02 * tau * tau;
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
        if std::env::var("DBG_STEP").is_ok() {
            let real_ankle = anchor(ctx.world(), c.joints[l.joints[2]]).unwrap();
            let real_knee = anchor(ctx.world(), c.joints[l.joints[1]]).unwrap();
            eprintln!("  tau {tau:.2} goal {ankle_goal:.3} ankle {real_ankle:.3} knee goal {knee:.3} knee {real_knee:.3} hip {hip:.3} target {target:.3}");
        }
        let thigh_rotation = arc(sw.thigh.1, knee - hip) * sw.thigh.0;
        let shin_rotation = arc(sw.shin.1, ankle - knee) * sw.shin.0;
        let pelvis = c.joint_parts[l.joints[0]].0;
        let omega = std::f32::consts::TAU * p.swing_hertz;
        let gravity = ctx.physics().settings.gravity;
        let (thigh, shin) = (c.joint_parts[l.joints[1]].0, c.joint_parts[l.joints[2]].0);
        // Hip and knee: explicit PD torques in the world frame on what each joint swings (the
        // leg below it, inertia from its mass and lever arm) plus gravity compensation. An
        // implicit drive sees only the next body's inertia, and the solver caps its
        // stiffness on that: far too soft for a whole leg. Their implicit drives only damp.
        let world_pd = [
            (l.joints[0], thigh, pelvis, thigh_rotation),
            (l.joints[1], shin, thigh, shin_rotation),
        ];
        for (j, child, parent, wanted) in world_pd {
            let sub = &c.child_subtree[j];
            let m: f32 = sub.iter().map(|&k| c.part_masses[k]).sum();
            let pivot = anchor(ctx.world(), c.joints[j])
                .ok_or_else(|| ControllerError::MissingEntity(format!("joint {j}")))?;
            let com = sub
                .iter()
                .map(|&k| s.body_coms[k] * c.part_masses[k])
                .sum::<Vec3>()
                / m.max(1e-6);
            let inertia = m * (com - pivot).length_squared().max(0.02 * 0.02);
            let mut error = wanted * s.body_poses[child].rotation.conjugate();
            if error.w < 0.0 {
                error = -error;
            }
            let rate = s.body_velocities[child].angular - s.body_velocities[parent].angular;
            let hold = -(com - pivot).cross(gravity * m);
            let torque = inertia * (omega * omega * error.to_scaled_axis() - 2.0 * omega * rate)
                + hold;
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
            let qa = shin_rotation * joint.0;
            let qb = sw.foot_rotation * joint.1;
            let mut target = (qa.conjugate() * qb).normalize();
            if target.w < 0.0 {
                target = -target;
            }
            let stiffness = p.balance.min_stiffness * 3.0;
            let drive = OrientationDrive {
                target,
                target_angular_velocity: Vec3::ZERO,
                spring: Spring::Stiffness {
                    stiffness,
                    damping: p.balance.ankle_damping,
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
            Some(_) => 0.3,
            None => 0.0,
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
        let settled = self.swing.is_none()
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
        self.balance.activate(ctx)?;
        self.legs = Self::find_legs(ctx)?;
        self.swing = None;
        self.steps = 0;
        self.target = None;
        self.given_up = false;
        self.last_leg = None;
        self.closing = None;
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
            }
        }
        // After a touchdown the new foot's contact patch and the capture point take a few
        // frames to settle: no new step decided before then.
        let settling = self.steps > 0 && s.time - self.settled_since < self.params.touchdown_s;
        if self.swing.is_none() && Self::standing(ctx) && !settling {
            match Self::excursion(ctx) {
                Some((e, dir)) if e > self.params.restep_margin => {
                    self.closing = None;
                    if self.steps >= self.params.max_steps {
                        self.given_up = true;
                    } else if let Some(leg) = self.next_leg(ctx, dir) {
                        self.start_swing(ctx, leg, dir)?;
                    }
                }
                _ if self.steps > 0 => self.plan_closing(ctx)?,
                _ => {}
            }
        }
        // Posture and the stance ankle's strategy; the swing leg's targets override.
        let lifted = self.swing.map(|sw| self.legs[sw.leg].foot_index);
        let centre = self.closing.map(|(_, c, _)| c);
        self.balance.step_on(ctx, dt, lifted, centre)?;
        if self.swing.is_some() {
            self.drive_swing(ctx)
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
    }

    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        Some(Box::new(self.clone()))
    }
}
