//! The balance controller: stands still on both feet and recovers from pushes with the
//! ankle strategy.
//!
//! - **Preconditions** (its bid): goal `Stand`, every foot on the ground, the pelvis upright,
//!   the COM projection inside the support polygon and the capture point inside it with a
//!   margin, the COM slow and hardly accelerating.
//! - **Posture**: on activation it records the pose and holds every joint there with an
//!   implicit orientation drive of absolute stiffness `k = stiffness_scale * m g l` (m and l
//!   the mass the joint carries in stance and its lever arm): stiff enough to carry the body,
//!   soft enough to give under a push, torque-capped at what a human joint can produce.
//! - **Ankle strategy**: the linear inverted pendulum `x'' = omega^2 (x - p)` says where the
//!   centre of pressure `p` must be for the COM to follow `x'' = -kp e - kd v` back to the
//!   support centre (e the COM's offset from it, v its velocity). The COP is clamped into the
//!   support polygon (the feet cannot pull on the ground); each foot takes a share of the
//!   weight (lever rule between the feet) at its own COP, the commanded shift projected onto
//!   its sole, and the ankle torque that balances that ground force about the ankle is applied
//!   across the ankle joint, capped at human ankle strength: force proportional to the error
//!   and to the velocity, not a constant push. The torque is explicit, not a drive target,
//!   because the solver caps a drive's stiffness on a light body (the foot) far below what
//!   carrying the body needs; the ankle's own drive only damps.
//! - **Fails** when the capture point leaves the polygon by more than `fail_capture_margin`
//!   (from there no ankle torque can stop the COM), when a body other than a foot touches
//!   the ground, or when the pelvis tilts past `fail_tilt_deg`: the supervisor then hands the
//!   body to the ragdoll. Entry conditions are stricter than exit ones (hysteresis).

use glam::{Vec2, Vec3};
use marionette_physics::{OrientationDrive, Spring};
use serde::{Deserialize, Serialize};

use crate::controller::{ControlContext, Controller, Goal, Status};
use crate::error::ControllerError;

/// The balance controller's parameters (every field has a default; a scene file may set any).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BalanceParams {
    /// Largest COM speed to bid (m/s). The thesis's 0.3 m/s: a quiet stance sways at a few cm/s.
    pub max_com_speed: f32,
    /// Largest low-passed COM acceleration to bid (m/s^2). The thesis's 0.1 m/s^2 is below
    /// the contact chatter of a quiet stance here (measured: up to 0.31 m/s^2 over 60 s), so
    /// 2 m/s^2: a falling body exceeds it within a few frames (g sin 15 deg = 2.5 m/s^2).
    pub max_com_acceleration: f32,
    /// Largest pelvis tilt to bid (degrees).
    pub max_tilt_deg: f32,
    /// Pelvis tilt at which it fails (degrees).
    pub fail_tilt_deg: f32,
    /// The COM projection and the capture point must be this far inside the polygon to bid (m).
    pub entry_margin: f32,
    /// It fails when the capture point is this far outside the polygon (m). Measured with
    /// the push test (`Trial::capture_excursion_m`): no trial that survived ever had its
    /// capture point outside the polygon, and with this margin disabled every trial whose
    /// capture point left it fell anyway, stiffly. So the recoverable region is the polygon;
    /// 2 cm beyond it (a margin for contact noise, and hysteresis against the 1 cm entry
    /// margin) hands the body to the ragdoll before it falls frozen.
    pub fail_capture_margin: f32,
    /// How long the capture point may stay beyond `fail_capture_margin` before it fails (s).
    pub fail_time: f32,
    /// Posture stiffness in units of the joint's gravitational stiffness `m g l` (the least
    /// that holds the carried mass up at all). Measured with the push test: 2 -> 30 % of the
    /// bound at 135 deg, 4 -> 60 %, 6 -> 65 % (and 88-117 % elsewhere); 6 still lets a 10 N s
    /// push visibly bend the body.
    pub stiffness_scale: f32,
    /// Damping ratio of the posture drives (about the carried mass's inertia `m l^2`).
    pub damping_ratio: f32,
    /// Smallest posture stiffness (N m / rad), for joints that carry almost nothing.
    pub min_stiffness: f32,
    /// Natural frequency of the COM's return to the support centre (Hz).
    pub com_hertz: f32,
    /// Damping ratio of that return.
    pub com_damping_ratio: f32,
    /// The commanded COP stays this far inside the polygon (m).
    pub cop_margin: f32,
    /// Largest torque per ankle (N m): about a human's plantar-flexion strength.
    pub max_ankle_torque: f32,
    /// Damping of the ankle drives (N m s / rad).
    pub ankle_damping: f32,
    /// Feet whose sole centres are farther apart than this (m) are a split stance (a quiet
    /// stance's are 0.18 m apart, a recovery step's 0.45-0.8 m): the COM is brought onto the
    /// line between the soles' centres, where it is along it (balance's own target) or where
    /// the caller's centre is along it (stepping's held point), instead of to the contact
    /// polygon's centre. That centre lies off the line when a heel or an edge lifts, and the
    /// COM pulled there left the band over the trailing foot (measured: forward 40 N s after
    /// a step fell at 2 s; with the line it stands). 0.3; infinite or not positive: off.
    /// Push test with every strategy, 0.3 against off: 45 degrees 35 -> 46 N s, 90: 36.5 ->
    /// 39, 180: 40 -> 40.5, 270: 38.5 -> 39, the rest unchanged; 0.3-0.45 give the same.
    pub split_stance_distance: f32,
}

impl Default for BalanceParams {
    fn default() -> Self {
        BalanceParams {
            max_com_speed: 0.3,
            max_com_acceleration: 2.0,
            max_tilt_deg: 20.0,
            fail_tilt_deg: 45.0,
            entry_margin: 0.01,
            fail_capture_margin: 0.02,
            fail_time: 0.05,
            stiffness_scale: 6.0,
            damping_ratio: 1.0,
            min_stiffness: 20.0,
            com_hertz: 0.7,
            com_damping_ratio: 1.0,
            cop_margin: 0.01,
            max_ankle_torque: 150.0,
            ankle_damping: 20.0,
            split_stance_distance: 0.3,
        }
    }
}

/// A foot's sole (body-frame vertices) on the ground, world XZ, at `pose`.
fn sole_polygon(
    sole: &[Vec3],
    pose: &marionette_physics::Pose,
) -> Option<crate::state::SupportPolygon> {
    if sole.len() < 3 {
        return None;
    }
    let world: Vec<Vec3> = sole.iter().map(|&v| pose.transform_point(v)).collect();
    let flat: Vec<Vec2> = world.iter().map(|v| Vec2::new(v.x, v.z)).collect();
    let vertices = crate::state::convex_hull_2d(&flat);
    (vertices.len() >= 3).then(|| crate::state::SupportPolygon {
        vertices,
        ground_height: world.iter().map(|v| v.y).sum::<f32>() / world.len() as f32,
    })
}

/// Human joint strength caps (N m) by canonical part name of the joint's child; a rough
/// adult's isometric maxima, rounded down.
pub(crate) fn human_torque_cap(child_name: &str) -> f32 {
    let n = child_name;
    if n.starts_with("thigh") || n.starts_with("shin") || n == "spine" || n == "chest" {
        200.0
    } else if n.starts_with("foot") || n.starts_with("toe") {
        150.0
    } else if n == "neck" || n == "head" {
        40.0
    } else if n.starts_with("clavicle") || n.starts_with("upper_arm") {
        80.0
    } else if n.starts_with("forearm") {
        60.0
    } else if n.starts_with("hand") {
        15.0
    } else {
        60.0
    }
}

/// Balance by posture drives and the ankle strategy. See the module documentation.
#[derive(Clone, Debug, Default)]
pub struct BalanceController {
    /// Its parameters.
    pub params: BalanceParams,
    ankles: Vec<usize>,
    beyond_since: Option<f32>,
    active: bool,
    /// The commanded centre of pressure of the last step (world XZ), for drawing.
    pub commanded_cop: Option<Vec2>,
}

impl BalanceController {
    /// A balance controller with `params`.
    pub fn new(params: BalanceParams) -> Self {
        BalanceController {
            params,
            ..Default::default()
        }
    }

    fn preconditions(&self, ctx: &ControlContext) -> Option<f32> {
        let s = ctx.state();
        let p = &self.params;
        let all_feet = !s.feet_on_ground.is_empty() && s.feet_on_ground.iter().all(|&f| f);
        let ok = all_feet
            && s.non_foot_contacts.is_empty()
            && s.trunk_tilt < p.max_tilt_deg.to_radians()
            && s.com_to_support_edge > p.entry_margin
            && s.capture_point_to_support_edge > p.entry_margin
            && s.com_velocity.length() < p.max_com_speed
            && s.com_acceleration_filtered.length() < p.max_com_acceleration;
        // The deeper the COM sits inside the polygon, the more confident the bid.
        ok.then(|| 0.5 + 0.5 * (s.com_to_support_edge / 0.05).clamp(0.0, 1.0))
    }
}

impl Controller for BalanceController {
    fn name(&self) -> &str {
        "balance"
    }

    fn bid(&self, ctx: &ControlContext, goal: &Goal) -> f32 {
        if *goal != Goal::Stand {
            return 0.0;
        }
        self.preconditions(ctx).unwrap_or(0.0)
    }

    fn status(&self, ctx: &ControlContext) -> Status {
        let s = ctx.state();
        let p = &self.params;
        if !s.non_foot_contacts.is_empty()
            || s.trunk_tilt > p.fail_tilt_deg.to_radians()
            || s.support.is_empty()
        {
            return Status::Failed;
        }
        if let Some(since) = self.beyond_since
            && s.time - since >= p.fail_time
        {
            return Status::Failed;
        }
        Status::Running
    }

    fn activate(&mut self, ctx: &mut ControlContext) -> Result<(), ControllerError> {
        let p = self.params.clone();
        let character = ctx.character();
        let state = ctx.state();
        let g = ctx.physics().settings.gravity.length();
        self.ankles.clear();
        self.beyond_since = None;
        for j in 0..character.joints.len() {
            let (pa, pb) = character.joint_parts[j];
            let joint = ctx.joint(j)?;
            let pivot = state.body_poses[pa].transform_point(joint.local_frame_a.position);
            // The load: the side away from the feet.
            let sub = &character.child_subtree[j];
            let load_parts: Vec<usize> = if character.support_on_child_side[j] {
                (0..character.bodies.len())
                    .filter(|k| !sub.contains(k))
                    .collect()
            } else {
                sub.clone()
            };
            let (m, com) = state.mass_and_com(character, &load_parts);
            let l = (com - pivot).length().max(0.02);
            let is_ankle = character.feet.contains(&pb);
            let name = character.part_names[pb].clone();
            let (stiffness, damping) = if is_ankle {
                self.ankles.push(j);
                (0.0, p.ankle_damping)
            } else {
                let k = (p.stiffness_scale * m * g * l).max(p.min_stiffness);
                let inertia = m * l * l;
                (k, 2.0 * p.damping_ratio * (k * inertia).sqrt())
            };
            let drive = OrientationDrive {
                target: state.joints[j].relative,
                target_angular_velocity: Vec3::ZERO,
                spring: Spring::Stiffness { stiffness, damping },
                max_torque: human_torque_cap(&name),
            };
            ctx.set_orientation_drive(j, Some(drive))?;
        }
        self.active = true;
        Ok(())
    }

    fn step(&mut self, ctx: &mut ControlContext, dt: f32) -> Result<(), ControllerError> {
        self.step_on(ctx, dt, None, None, false)
    }

    fn deactivate(&mut self, ctx: &mut ControlContext) {
        for j in 0..ctx.character().joints.len() {
            // Errors here mean the joint is gone; there is nothing left to remove then.
            let _ = ctx.reset_drives(j);
        }
        self.ankles.clear();
        self.beyond_since = None;
        self.commanded_cop = None;
        self.active = false;
    }

    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        Some(Box::new(self.clone()))
    }
}

impl BalanceController {
    /// One frame of the ankle strategy (what [`Controller::step`] runs with `None, None`).
    /// `lifted` (an index into `Character::feet`) is a foot in the air by intent — a
    /// stepping controller's swing foot — whose ankle gets no torque even while its toe
    /// still touches; `centre` (world XZ) replaces the support polygon's centre as where
    /// the COM is brought.
    ///
    /// `shares_by_com`: each foot's share of the weight by the lever rule of the COM's
    /// projection between the feet (where the weight is) instead of the commanded COP's
    /// (where it should go). In a long split stance after a step the COP's rule gave the rear
    /// foot the whole weight's moment while it carried a third of it: the torque the ground
    /// could not react turned the body backwards.
    pub(crate) fn step_on(
        &mut self,
        ctx: &mut ControlContext,
        _dt: f32,
        lifted: Option<usize>,
        centre: Option<Vec2>,
        shares_by_com: bool,
    ) -> Result<(), ControllerError> {
        let p = self.params.clone();
        let s = ctx.state();
        let character = ctx.character();
        let g = ctx.physics().settings.gravity.length();
        // Failure bookkeeping: how long the capture point has been beyond the fail margin.
        if s.capture_point_to_support_edge < -p.fail_capture_margin {
            self.beyond_since.get_or_insert(s.time);
        } else {
            self.beyond_since = None;
        }
        let own_centre = centre.is_none();
        let Some(mut centre) = centre.or_else(|| s.support.centre()) else {
            self.commanded_cop = None;
            return Ok(());
        };
        let com = Vec2::new(s.com.x, s.com.z);
        // The loaded feet and their soles (world XZ).
        let mut feet: Vec<(usize, usize, Vec2, crate::state::SupportPolygon)> = Vec::new();
        for &j in &self.ankles {
            let foot = character.joint_parts[j].1;
            let Some(i) = character.feet.iter().position(|&f| f == foot) else {
                continue;
            };
            if !s.feet_on_ground[i] || lifted == Some(i) {
                continue;
            }
            let sole = sole_polygon(&character.foot_soles[i], &s.body_poses[foot])
                .unwrap_or_else(|| s.foot_supports[i].clone());
            if let Some(c) = sole.centre() {
                feet.push((j, i, c, sole));
            }
        }
        // A split stance: the COM is brought onto the line between the soles' centres (see
        // `BalanceParams::split_stance_distance`). Balance's own target keeps the COM where it
        // is along the line; a caller's (stepping's held point) keeps its own place along it.
        if let [(_, _, c0, _), (_, _, c1, _)] = feet[..]
            && p.split_stance_distance.is_finite()
            && p.split_stance_distance > 0.0
            && c0.distance(c1) > p.split_stance_distance
        {
            let axis = c1 - c0;
            let along = if own_centre { com } else { centre };
            let t = ((along - c0).dot(axis) / axis.length_squared()).clamp(0.2, 0.8);
            centre = c0 + axis * t;
        }
        let vel = Vec2::new(s.com_velocity.x, s.com_velocity.z);
        let w_c = std::f32::consts::TAU * p.com_hertz;
        let (kp, kd) = (w_c * w_c, 2.0 * p.com_damping_ratio * w_c);
        let omega2 = s.omega * s.omega;
        let error = com - centre;
        let cop = com + (kp * error + kd * vel) / omega2;
        let cop = s.support.clamp_inside(cop, p.cop_margin);
        self.commanded_cop = Some(cop);
        if feet.is_empty() {
            return Ok(());
        }
        // Each loaded foot carries a share of the weight (the lever rule along the line
        // between the feet, at the commanded COP) at its own COP: its sole centre shifted as
        // the commanded COP is from the centre (below), kept on its sole. The torque across
        // its ankle (on the foot, the joint's child) balances that ground force about the
        // ankle, as the foot's static equilibrium asks.
        let weight = s.mass * g;
        // The lever rule along the line between the feet, at `at`.
        let lever = |at: Vec2| -> Vec<f32> {
            if feet.len() == 2 {
                let (c0, c1) = (feet[0].2, feet[1].2);
                let axis = c1 - c0;
                let t = if axis.length_squared() > 1e-8 {
                    ((at - c0).dot(axis) / axis.length_squared()).clamp(0.0, 1.0)
                } else {
                    0.5
                };
                vec![1.0 - t, t]
            } else {
                vec![1.0 / feet.len() as f32; feet.len()]
            }
        };
        let shares = lever(if shares_by_com { com } else { cop });
        let shift = cop - centre;
        let shift = if feet.len() == 2 {
            // Along the line between the feet the weight split already carries the COP's
            // offset: there the shift is taken from the sole centres weighted where the
            // weight is (the lever rule at the COM), not from the polygon's centre, which
            // counted it twice. Across that line it stays relative to the polygon's centre:
            // when a heel lifts off for a frame the polygon shrinks to the toes, and the
            // relative shift puts the feet's COPs back towards their heels (an absolute COP
            // there held the heels up, and a pose-tracked clip's inner balance failed on it).
            let axis = (feet[1].2 - feet[0].2).normalize_or(Vec2::X);
            let weighted: Vec2 = feet.iter().zip(lever(com)).map(|(f, w)| f.2 * w).sum();
            axis * (cop - weighted).dot(axis) + axis.perp() * shift.dot(axis.perp())
        } else {
            shift
        };
        for ((j, _, c, sole), share) in feet.into_iter().zip(shares) {
            let foot_cop = sole.clamp_inside(c + shift, p.cop_margin);
            let (pa, _) = character.joint_parts[j];
            let frame_a = ctx.joint(j)?.local_frame_a;
            let world_frame_a = s.body_poses[pa].mul_pose(&frame_a);
            let ankle = world_frame_a.position;
            let cop3 = Vec3::new(foot_cop.x, sole.ground_height, foot_cop.y);
            let torque_on_foot = (ankle - cop3).cross(Vec3::Y * (weight * share));
            let torque = torque_on_foot.clamp_length_max(p.max_ankle_torque);
            ctx.add_joint_torque(j, torque)?;
        }
        Ok(())
    }
}
