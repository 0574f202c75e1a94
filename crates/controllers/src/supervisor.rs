//! The supervisor: one per character, it decides each frame which controller holds the body.
//!
//! This module owns the bidding rounds, the switch (old controller deactivated, its leftover
//! drives restored to the baseline, new controller activated, all before the same physics
//! step), loop safety, the run-time weights and the timeline of rounds.
//!
//! - **Rounds** are held while the default controller (the ragdoll) is active (every frame),
//!   when the active controller fails or succeeds, when the goal or a weight changes, and
//!   when a controller returns an error. The highest effective bid (`weight * bid`) wins;
//!   ties go to the incumbent, then to the earlier registered.
//! - **Loop safety**: a controller that fails (or errs) may not win for a cooldown that
//!   doubles with each failure within [`SupervisorConfig::failure_window`] (1 s, 2 s, 4 s, ...
//!   up to [`SupervisorConfig::max_cooldown`]); so a controller that bids high and fails at
//!   once wins at most once per second, then ever more rarely.
//! - The [`Supervisor`] is a component: [`run_supervisors`] is the ECS system that updates
//!   every supervised character of a world in entity order.

use std::collections::VecDeque;

use glam::Vec3;
use marionette_physics::{Joint, PhysicsContext, RigidBody, Velocity};
use serde::Serialize;

use crate::character::{Character, JointDrives};
use crate::controller::{ControlContext, Controller, Goal, Status};
use crate::error::ControllerError;
use crate::state::CharacterState;

/// Why a bidding round was held.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "detail")]
pub enum RoundReason {
    /// The default controller is active (a round every frame).
    DefaultActive,
    /// The active controller reported failure.
    Failed,
    /// The active controller reported success.
    Succeeded,
    /// The goal changed.
    GoalChanged,
    /// A weight changed.
    WeightChanged,
    /// The active controller returned an error (its message).
    ControllerError(String),
}

/// One controller's bid in a round.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Bid {
    /// The controller.
    pub controller: String,
    /// Its raw bid.
    pub bid: f32,
    /// Its weight.
    pub weight: f32,
    /// `weight * bid`, or 0 while cooling down after a failure.
    pub effective: f32,
    /// True while it may not win (cooling down after a failure).
    pub cooling_down: bool,
}

/// One bidding round.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BiddingRound {
    /// Simulated time (s).
    pub time: f32,
    /// Why it was held.
    pub reason: RoundReason,
    /// Every controller's bid, in registration order.
    pub bids: Vec<Bid>,
    /// The controller active before.
    pub previous: String,
    /// The winner (active after the round).
    pub winner: String,
    /// Drives the previous controller left behind (restored by the supervisor; 0 for a
    /// well-behaved controller).
    pub leftover_drives: usize,
    /// Length of the hand-over blend started by this round (s; 0 without a switch).
    pub blend_s: f32,
}

impl BiddingRound {
    /// True when the round changed the active controller.
    pub fn switched(&self) -> bool {
        self.previous != self.winner
    }
}

/// The supervisor's tunables.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorConfig {
    /// Cooldown after a first failure (s); doubles with each further failure in the window.
    pub base_cooldown: f32,
    /// Longest cooldown (s).
    pub max_cooldown: f32,
    /// Failures older than this no longer lengthen the cooldown (s).
    pub failure_window: f32,
    /// Most rounds kept in the timeline; older ones are dropped (counted in
    /// [`Timeline::dropped`]).
    pub max_rounds: usize,
    /// Most switches kept in [`Timeline::switches`]; older ones are dropped (counted in
    /// [`Timeline::switches_dropped`]).
    pub max_switches: usize,
    /// Hand-over blend (s): after a switch the old controller's drives and last torques,
    /// held by the supervisor, fade linearly to nothing over this time, so the body does not
    /// go from held to limp in one frame; 0 switches hard. A replayed torque also gives
    /// nothing to a body already turning its way at [`BLEND_MAX_SPIN`] (see there).
    pub blend_s: f32,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            base_cooldown: 1.0,
            max_cooldown: 30.0,
            failure_window: 30.0,
            max_rounds: 10_000,
            max_switches: 10_000,
            blend_s: 0.2,
        }
    }
}

/// The record of every bidding round.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Timeline {
    /// Rounds, oldest first (rounds without a switch beyond `max_rounds` are dropped).
    pub rounds: VecDeque<BiddingRound>,
    /// Rounds dropped to keep the timeline bounded.
    pub dropped: usize,
    /// The rounds that switched controllers, oldest first: the latest
    /// [`SupervisorConfig::max_switches`] of them (older ones are counted in
    /// `switches_dropped`, so that an hour of falls and recoveries keeps memory flat).
    pub switches: VecDeque<BiddingRound>,
    /// Switches dropped to keep the timeline bounded.
    pub switches_dropped: usize,
    /// Rounds held in all.
    pub total_rounds: usize,
}

impl Timeline {
    /// Switches in all since the start, dropped ones included: a running count to pass to
    /// [`Self::switches_since`].
    pub fn switch_count(&self) -> usize {
        self.switches_dropped + self.switches.len()
    }

    /// The switches after the first `count` (a [`Self::switch_count`] taken earlier), those
    /// still kept.
    pub fn switches_since(&self, count: usize) -> impl Iterator<Item = &BiddingRound> {
        self.switches
            .iter()
            .skip(count.saturating_sub(self.switches_dropped))
    }

    /// The largest number of switches inside any window of `window` seconds.
    pub fn max_switches_in(&self, window: f32) -> usize {
        let t: Vec<f32> = self.switches.iter().map(|r| r.time).collect();
        max_in_window(&t, window)
    }
}

/// The most of the sorted `times` (s) inside any window of `window` seconds.
pub fn max_in_window(times: &[f32], window: f32) -> usize {
    let mut best = 0;
    let mut lo = 0;
    for hi in 0..times.len() {
        while times[hi] - times[lo] > window {
            lo += 1;
        }
        best = best.max(hi - lo + 1);
    }
    best
}

/// How fast a body may already turn along a torque the hand-over blend replays before the
/// replay gives it nothing (rad/s; linear in between): the replayed torque is feedback
/// computed for the state of its frame, and replayed open loop it went on accelerating a limb
/// that had since lost its contact (a hand whipped to the solver's 100 rad/s bound after a
/// protective fall handed over). The fall-off is Hill's force-velocity relation, with a
/// maximum shortening speed of the order of a human joint's fastest (10-20 rad/s).
pub const BLEND_MAX_SPIN: f32 = 10.0;

/// The old controller's drives and last torques, fading out under the supervisor.
#[derive(Clone)]
struct Blend {
    start: f32,
    /// Per joint: the old controller's drives, `None` where it had none or the new
    /// controller has taken the joint.
    drives: Vec<Option<JointDrives>>,
    /// Per joint: what the blend wrote last (to see whether the new controller took it).
    written: Vec<Option<JointDrives>>,
    /// The old controller's last forces and torques: (body, force, torque).
    forces: Vec<(hecs::Entity, Vec3, Vec3)>,
}

/// `drives` with every spring and force cap scaled by `s` in stiffness terms.
fn scale_drives(drives: &JointDrives, s: f32) -> JointDrives {
    use marionette_physics::Spring;
    let spring = |sp: Spring| match sp {
        Spring::Stiffness { stiffness, damping } => Spring::Stiffness {
            stiffness: stiffness * s,
            damping: damping * s,
        },
        Spring::Frequency {
            hertz,
            damping_ratio,
        } => Spring::Frequency {
            hertz: hertz * s.sqrt(),
            damping_ratio,
        },
    };
    let axis = |d: Option<marionette_physics::Drive>| {
        d.map(|d| marionette_physics::Drive {
            spring: spring(d.spring),
            max_force: d.max_force * s,
            ..d
        })
    };
    JointDrives {
        linear: drives.linear.map(axis),
        angular: drives.angular.map(axis),
        orientation: drives
            .orientation
            .map(|o| marionette_physics::OrientationDrive {
                spring: spring(o.spring),
                max_torque: o.max_torque * s,
                ..o
            }),
    }
}

struct Slot {
    controller: Box<dyn Controller>,
    weight: f32,
    failures: VecDeque<f32>,
    cooldown_until: f32,
}

/// The supervisor of one character (a component of the character's root entity, or a
/// value of its own).
///
/// ```
/// use marionette_controllers::{BalanceController, Character, RagdollController, Supervisor};
/// use marionette_physics::{Collider, PhysicsContext, Pose, RigidBody, Settings, Shape, Velocity};
///
/// let settings = marionette_rig::humanoid::load_humanoid().unwrap();
/// let mut world = hecs::World::new();
/// let mut physics = PhysicsContext::new(Settings::default());
/// world.spawn((RigidBody::fixed(), Pose::IDENTITY, Velocity::default(),
///              Collider::new(Shape::Plane { normal: glam::Vec3::Y })));
/// let character = Character::spawn_standing(
///     "hero", &mut world, &mut physics, &settings, 0.0, glam::Vec2::ZERO, 0.0,
/// ).unwrap();
/// let mut supervisor = Supervisor::new(character, Box::new(RagdollController));
/// supervisor.add(Box::new(BalanceController::default()), 1.0).unwrap();
/// for _ in 0..60 {
///     supervisor.update(&mut world, &physics, 1.0 / 60.0).unwrap();
///     physics.step(&mut world, 1.0 / 60.0).unwrap();
/// }
/// assert_eq!(supervisor.active_name(), "balance");
/// ```
pub struct Supervisor {
    character: Character,
    state: CharacterState,
    slots: Vec<Slot>,
    default: usize,
    active: usize,
    goal: Goal,
    pending: Option<RoundReason>,
    config: SupervisorConfig,
    timeline: Timeline,
    errors: Vec<String>,
    dt_last: f32,
    /// The character's time runs this many times as fast as the world's.
    time_scale: f32,
    started: bool,
    last_applied: Vec<(hecs::Entity, Vec3, Vec3)>,
    blend: Option<Blend>,
}

impl Default for Supervisor {
    /// An empty supervisor (no character, no controllers): a placeholder for
    /// [`run_supervisors`] to swap with while it runs one.
    fn default() -> Self {
        Supervisor {
            character: Character {
                name: String::new(),
                bodies: vec![],
                joints: vec![],
                part_names: vec![],
                joint_parts: vec![],
                part_masses: vec![],
                feet: vec![],
                support_on_child_side: vec![],
                child_subtree: vec![],
                facing_yaw: 0.0,
                baseline_drives: vec![],
                foot_soles: vec![],
                ragdoll: marionette_rig::ragdoll::Ragdoll {
                    bodies: vec![],
                    joints: vec![],
                    bone_parts: vec![],
                },
            },
            state: CharacterState::default(),
            slots: vec![],
            default: 0,
            active: 0,
            goal: Goal::default(),
            pending: None,
            config: SupervisorConfig::default(),
            timeline: Timeline::default(),
            errors: vec![],
            dt_last: 0.0,
            time_scale: 1.0,
            started: false,
            last_applied: vec![],
            blend: None,
        }
    }
}

impl Supervisor {
    /// A supervisor of `character` whose default controller is `default` (the ragdoll), with
    /// weight 1, active from the start.
    pub fn new(character: Character, default: Box<dyn Controller>) -> Self {
        let mut s = Supervisor {
            character,
            ..Default::default()
        };
        s.slots.push(Slot {
            controller: default,
            weight: 1.0,
            failures: VecDeque::new(),
            cooldown_until: f32::NEG_INFINITY,
        });
        s
    }

    /// Adds a controller with a weight. Errors: a name already used, a weight that is not
    /// finite and non-negative.
    pub fn add(
        &mut self,
        controller: Box<dyn Controller>,
        weight: f32,
    ) -> Result<(), ControllerError> {
        check_weight(weight)?;
        if self.index_of(controller.name()).is_some() {
            return Err(ControllerError::config(format!(
                "controller '{}' is added twice",
                controller.name()
            )));
        }
        self.slots.push(Slot {
            controller,
            weight,
            failures: VecDeque::new(),
            cooldown_until: f32::NEG_INFINITY,
        });
        Ok(())
    }

    /// Replaces the tunables.
    pub fn set_config(&mut self, config: SupervisorConfig) {
        self.config = config;
    }

    /// The character supervised.
    pub fn character(&self) -> &Character {
        &self.character
    }

    /// The character's state as of the last update.
    pub fn state(&self) -> &CharacterState {
        &self.state
    }

    /// The timeline of bidding rounds.
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }

    /// Errors controllers returned, oldest first.
    pub fn errors(&self) -> &[String] {
        &self.errors
    }

    /// The current goal.
    pub fn goal(&self) -> &Goal {
        &self.goal
    }

    /// The active controller's name (empty for a supervisor without controllers).
    pub fn active_name(&self) -> &str {
        self.slots
            .get(self.active)
            .map_or("", |s| s.controller.name())
    }

    /// The registered controllers' names, in order (the default first).
    pub fn names(&self) -> Vec<String> {
        self.slots
            .iter()
            .map(|s| s.controller.name().to_owned())
            .collect()
    }

    /// A controller by name, to inspect it.
    pub fn controller(&self, name: &str) -> Option<&dyn Controller> {
        self.index_of(name)
            .map(|i| self.slots[i].controller.as_ref())
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        self.slots.iter().position(|s| s.controller.name() == name)
    }

    /// Sets the goal; a change starts a bidding round at the next update.
    pub fn set_goal(&mut self, goal: Goal) {
        if goal != self.goal {
            self.goal = goal;
            self.pending = Some(RoundReason::GoalChanged);
        }
    }

    /// The weight of a controller.
    pub fn weight(&self, name: &str) -> Option<f32> {
        self.index_of(name).map(|i| self.slots[i].weight)
    }

    /// Changes a controller's weight at run time; a change starts a bidding round.
    /// Errors: an unknown name, a weight that is not finite and non-negative.
    pub fn set_weight(&mut self, name: &str, weight: f32) -> Result<(), ControllerError> {
        check_weight(weight)?;
        let i = self
            .index_of(name)
            .ok_or_else(|| ControllerError::UnknownController {
                name: name.to_owned(),
                known: self.names().join(", "),
            })?;
        if self.slots[i].weight != weight {
            self.slots[i].weight = weight;
            if self.pending.is_none() {
                self.pending = Some(RoundReason::WeightChanged);
            }
        }
        Ok(())
    }

    /// One frame: update the state from the world and the last step's contacts, hold a
    /// bidding round if one is due, switch if the winner changed, and step the active
    /// controller. Call it before each physics step of `dt` seconds.
    ///
    /// Errors only when the character's entities are gone from the world; a controller's
    /// error is recorded (see [`errors`](Self::errors)), counts as its failure, and hands
    /// the body to the default controller within the same frame.
    pub fn update(
        &mut self,
        world: &mut hecs::World,
        physics: &PhysicsContext,
        dt: f32,
    ) -> Result<(), ControllerError> {
        if self.slots.is_empty() {
            return Err(ControllerError::config(
                "the supervisor has no controller (build it with Supervisor::new)",
            ));
        }
        let gravity = physics.settings.gravity;
        // Everything below runs in the character's time.
        let dt = dt * self.time_scale;
        let since = if self.started { self.dt_last } else { 0.0 };
        self.state.set_time_scale(self.time_scale);
        self.state
            .update(&self.character, world, physics, gravity, since)?;
        self.started = true;
        self.dt_last = dt;
        let now = self.state.time;

        // Is a round due?
        let mut reason = self.pending.take();
        if reason.is_none() {
            let status = {
                let ctx = self.context(world, physics, self.active);
                self.slots[self.active].controller.status(&ctx)
            };
            reason = match status {
                Status::Failed => {
                    self.record_failure(self.active, now);
                    Some(RoundReason::Failed)
                }
                Status::Succeeded => Some(RoundReason::Succeeded),
                Status::Running if self.active == self.default => Some(RoundReason::DefaultActive),
                Status::Running => None,
            };
        }
        if let Some(reason) = reason {
            self.round(world, physics, reason)?;
        }

        self.apply_blend(world)?;

        // Step the active controller; an error is its failure.
        let active = self.active;
        if let Err(e) = self.step_controller(world, physics, active, dt) {
            let message = e.to_string();
            self.errors.push(message.clone());
            self.record_failure(active, now);
            self.round(world, physics, RoundReason::ControllerError(message))?;
            if self.active != active {
                let fallback = self.active;
                if let Err(e) = self.step_controller(world, physics, fallback, dt) {
                    self.errors.push(e.to_string());
                }
            }
        }
        Ok(())
    }

    /// How fast this character's time runs against the world's (1: the same).
    pub fn time_scale(&self) -> f32 {
        self.time_scale
    }

    /// Runs this character's time `s` times as fast as the world's (0.5: slow motion), from
    /// now on, while the rest of the world keeps its pace. Its bodies keep their motion in
    /// the character's time: velocities and damping x s / s_old, gravity x (s / s_old)^2;
    /// the drives on its joints (and the baseline the supervisor restores) are rescaled the
    /// same way, and what its controllers write afterwards is too (drive springs s times
    /// faster, forces and torques x s^2, their `dt` x s, the state they read in their time).
    /// Contacts with the rest of the world act in world time: a slowed character hit by a
    /// full-speed one is hit at full speed. The hand-over blend of a switch in progress keeps
    /// the drives it saved.
    ///
    /// ```
    /// use marionette_controllers::{ControllerRegistry, SceneFile};
    ///
    /// let mut sim = SceneFile::single("humanoid", &["ragdoll", "balance"])
    ///     .build(&ControllerRegistry::with_builtins())
    ///     .unwrap();
    /// sim.run_for(0.5).unwrap();
    /// sim.set_time_scale(0, 0.5).unwrap();
    /// sim.run_for(2.0).unwrap();
    /// let sup = sim.supervisor(0).unwrap();
    /// assert_eq!(sup.active_name(), "balance");
    /// assert!(sup.state().com.y > 0.9);
    /// ```
    ///
    /// Errors: a scale that is not finite and positive (or above 100), a missing entity.
    pub fn set_time_scale(
        &mut self,
        world: &mut hecs::World,
        s: f32,
    ) -> Result<(), ControllerError> {
        if !(s.is_finite() && s > 0.0 && s <= 100.0) {
            return Err(ControllerError::config(format!(
                "time scale {s}: must be finite, positive and at most 100"
            )));
        }
        let r = s / self.time_scale;
        for (i, &e) in self.character.bodies.iter().enumerate() {
            let (body, vel) = world
                .query_one_mut::<(&mut RigidBody, &mut Velocity)>(e)
                .map_err(|_| {
                    ControllerError::MissingEntity(self.character.part_names[i].clone())
                })?;
            vel.linear *= r;
            vel.angular *= r;
            body.gravity_scale *= r * r;
            body.linear_damping *= r;
            body.angular_damping *= r;
        }
        for (j, &e) in self.character.joints.iter().enumerate() {
            let mut joint = world
                .get::<&mut Joint>(e)
                .map_err(|_| ControllerError::MissingEntity(format!("joint {j}")))?;
            JointDrives::of(&joint).time_scaled(r).write_to(&mut joint);
        }
        for b in &mut self.character.baseline_drives {
            *b = b.time_scaled(r);
        }
        self.time_scale = s;
        Ok(())
    }

    /// Every controller's bid at this moment, as a round held now would see it (cooldowns
    /// included), in registration order: for a display that shows the bids live, also
    /// between rounds. Reads only; the simulation does not change.
    pub fn current_bids(&self, world: &mut hecs::World, physics: &PhysicsContext) -> Vec<Bid> {
        let now = self.state.time;
        (0..self.slots.len())
            .map(|i| {
                let raw = {
                    let ctx = self.context(world, physics, i);
                    self.slots[i].controller.bid(&ctx, &self.goal)
                };
                let raw = if raw.is_finite() { raw.max(0.0) } else { 0.0 };
                let slot = &self.slots[i];
                let cooling = i != self.default && now < slot.cooldown_until;
                Bid {
                    controller: slot.controller.name().to_owned(),
                    bid: raw,
                    weight: slot.weight,
                    effective: if cooling { 0.0 } else { slot.weight * raw },
                    cooling_down: cooling,
                }
            })
            .collect()
    }

    /// One frame of controller `slot`; keeps what it applied (for the hand-over blend). A
    /// failing step has its forces taken back: nothing it did may act.
    fn step_controller(
        &mut self,
        world: &mut hecs::World,
        physics: &PhysicsContext,
        slot: usize,
        dt: f32,
    ) -> Result<(), ControllerError> {
        let (result, applied) = self.with_controller(world, physics, slot, |c, ctx| {
            let result = c.step(ctx, dt);
            if result.is_err() {
                ctx.undo_forces();
            }
            (result, ctx.take_applied())
        });
        self.last_applied = applied;
        result
    }

    fn context<'a>(
        &'a self,
        world: &'a mut hecs::World,
        physics: &'a PhysicsContext,
        slot: usize,
    ) -> ControlContext<'a> {
        ControlContext::new(
            world,
            physics,
            &self.character,
            &self.state,
            &self.goal,
            self.slots[slot].controller.name(),
        )
        .with_time_scale(self.time_scale)
    }

    /// Runs `f` on controller `slot` with its context (the borrow split the trait's mutable
    /// methods need).
    fn with_controller<R>(
        &mut self,
        world: &mut hecs::World,
        physics: &PhysicsContext,
        slot: usize,
        f: impl FnOnce(&mut dyn Controller, &mut ControlContext) -> R,
    ) -> R {
        let Supervisor {
            slots,
            character,
            state,
            goal,
            time_scale,
            ..
        } = self;
        let controller = slots[slot].controller.as_mut();
        let name = controller.name().to_owned();
        let mut ctx = ControlContext::new(world, physics, character, state, goal, &name)
            .with_time_scale(*time_scale);
        f(controller, &mut ctx)
    }

    fn record_failure(&mut self, slot: usize, now: f32) {
        if slot == self.default {
            return;
        }
        let window = self.config.failure_window;
        let s = &mut self.slots[slot];
        while s.failures.front().is_some_and(|&t| now - t > window) {
            s.failures.pop_front();
        }
        s.failures.push_back(now);
        let doublings = (s.failures.len() - 1).min(16) as i32;
        let cooldown =
            (self.config.base_cooldown * 2f32.powi(doublings)).min(self.config.max_cooldown);
        s.cooldown_until = now + cooldown;
    }

    fn round(
        &mut self,
        world: &mut hecs::World,
        physics: &PhysicsContext,
        reason: RoundReason,
    ) -> Result<(), ControllerError> {
        let now = self.state.time;
        let failed_active = matches!(
            reason,
            RoundReason::Failed | RoundReason::ControllerError(_)
        );
        let mut bids = Vec::with_capacity(self.slots.len());
        let mut winner = self.default;
        let mut best = f32::NEG_INFINITY;
        for i in 0..self.slots.len() {
            let raw = {
                let ctx = self.context(world, physics, i);
                self.slots[i].controller.bid(&ctx, &self.goal)
            };
            let raw = if raw.is_finite() { raw.max(0.0) } else { 0.0 };
            let slot = &self.slots[i];
            let cooling = i != self.default && now < slot.cooldown_until;
            let excluded = cooling || (failed_active && i == self.active && i != self.default);
            let effective = if excluded { 0.0 } else { slot.weight * raw };
            bids.push(Bid {
                controller: slot.controller.name().to_owned(),
                bid: raw,
                weight: slot.weight,
                effective,
                cooling_down: cooling,
            });
            // A positive effective bid can win; the incumbent keeps ties.
            let better = effective > best || (effective == best && i == self.active);
            if (effective > 0.0 || i == self.default) && better {
                best = effective;
                winner = i;
            }
        }
        let previous = self.active;
        let mut leftover = 0;
        if winner != previous {
            leftover = self.switch(world, physics, previous, winner)?;
        }
        let round = BiddingRound {
            time: now,
            reason,
            bids,
            previous: self.slots[previous].controller.name().to_owned(),
            winner: self.slots[self.active].controller.name().to_owned(),
            leftover_drives: leftover,
            blend_s: if winner != previous {
                self.config.blend_s.max(0.0)
            } else {
                0.0
            },
        };
        self.timeline.total_rounds += 1;
        if round.switched() {
            self.timeline.switches.push_back(round.clone());
            while self.timeline.switches.len() > self.config.max_switches.max(1) {
                self.timeline.switches.pop_front();
                self.timeline.switches_dropped += 1;
            }
        }
        self.timeline.rounds.push_back(round);
        while self.timeline.rounds.len() > self.config.max_rounds.max(1) {
            self.timeline.rounds.pop_front();
            self.timeline.dropped += 1;
        }
        Ok(())
    }

    /// Deactivates `from`, restores any drive it left, activates `to`. Returns how many joints
    /// had leftover drives.
    fn switch(
        &mut self,
        world: &mut hecs::World,
        physics: &PhysicsContext,
        from: usize,
        to: usize,
    ) -> Result<usize, ControllerError> {
        // What the old controller holds the body with, to fade out after the switch.
        let mut held = Vec::with_capacity(self.character.joints.len());
        for (j, &e) in self.character.joints.iter().enumerate() {
            let joint = world
                .get::<&Joint>(e)
                .map_err(|_| ControllerError::MissingEntity(format!("joint {j}")))?;
            let drives = JointDrives::of(&joint);
            held.push((drives != self.character.baseline_drives[j]).then_some(drives));
        }
        let forces = std::mem::take(&mut self.last_applied);
        self.with_controller(world, physics, from, |c, ctx| c.deactivate(ctx));
        let leftover = self.restore_baseline(world)?;
        // A previous blend still running ends here: the new one replaces it.
        self.blend = (self.config.blend_s > 0.0).then(|| Blend {
            start: self.state.time,
            written: vec![None; held.len()],
            drives: held,
            forces,
        });
        self.active = to;
        let result = self.with_controller(world, physics, to, |c, ctx| c.activate(ctx));
        if let Err(e) = result {
            // A failed activation: undo what it did and fall back to the default.
            self.errors.push(e.to_string());
            self.record_failure(to, self.state.time);
            self.with_controller(world, physics, to, |c, ctx| c.deactivate(ctx));
            self.restore_baseline(world)?;
            self.active = self.default;
        }
        Ok(leftover)
    }

    /// One frame of the hand-over blend: the old controller's drives, scaled down linearly
    /// with time, on every joint the new controller has not taken; its last torques likewise.
    /// At the end every blended joint is back to its baseline.
    fn apply_blend(&mut self, world: &mut hecs::World) -> Result<(), ControllerError> {
        let Some(mut blend) = self.blend.take() else {
            return Ok(());
        };
        let s = 1.0 - (self.state.time - blend.start) / self.config.blend_s.max(1e-6);
        for (j, &e) in self.character.joints.iter().enumerate() {
            let Some(held) = blend.drives[j] else {
                continue;
            };
            let mut joint = world
                .get::<&mut Joint>(e)
                .map_err(|_| ControllerError::MissingEntity(format!("joint {j}")))?;
            let expected = blend.written[j].unwrap_or(self.character.baseline_drives[j]);
            if JointDrives::of(&joint) != expected {
                // The new controller drives this joint now.
                blend.drives[j] = None;
                continue;
            }
            let drives = if s > 0.0 {
                scale_drives(&held, s)
            } else {
                self.character.baseline_drives[j]
            };
            drives.write_to(&mut joint);
            blend.written[j] = Some(drives);
        }
        if s > 0.0 {
            for &(e, force, torque) in &blend.forces {
                let spin = world.get::<&Velocity>(e).map_or(0.0, |v| {
                    v.angular.dot(torque.normalize_or_zero()) * self.time_scale
                });
                let torque = torque * (1.0 - spin / BLEND_MAX_SPIN).clamp(0.0, 1.0);
                crate::controller::add_external_force(world, e, force * s, torque * s)
                    .map_err(|_| ControllerError::MissingEntity("a blended body".into()))?;
            }
            self.blend = Some(blend);
        }
        Ok(())
    }

    /// Whether a hand-over blend is running.
    pub fn is_blending(&self) -> bool {
        self.blend.is_some()
    }

    /// Puts every joint's drives back to the baseline; returns how many joints differed.
    fn restore_baseline(&mut self, world: &mut hecs::World) -> Result<usize, ControllerError> {
        let mut differed = 0;
        for (j, &e) in self.character.joints.iter().enumerate() {
            let mut joint = world
                .get::<&mut Joint>(e)
                .map_err(|_| ControllerError::MissingEntity(format!("joint {j}")))?;
            let baseline = self.character.baseline_drives[j];
            if JointDrives::of(&joint) != baseline {
                differed += 1;
                baseline.write_to(&mut joint);
            }
        }
        Ok(differed)
    }

    /// A copy of the supervisor with every controller's state (for snapshots). Errors: a
    /// controller that cannot be copied ([`Controller::clone_box`] returns `None`).
    pub fn try_clone(&self) -> Result<Supervisor, ControllerError> {
        let mut slots = Vec::with_capacity(self.slots.len());
        for s in &self.slots {
            let controller = s.controller.clone_box().ok_or_else(|| {
                ControllerError::config(format!(
                    "controller '{}' cannot be copied, so this supervisor cannot be snapshotted",
                    s.controller.name()
                ))
            })?;
            slots.push(Slot {
                controller,
                weight: s.weight,
                failures: s.failures.clone(),
                cooldown_until: s.cooldown_until,
            });
        }
        Ok(Supervisor {
            character: self.character.clone(),
            state: self.state.clone(),
            slots,
            default: self.default,
            active: self.active,
            goal: self.goal.clone(),
            pending: self.pending.clone(),
            config: self.config.clone(),
            timeline: self.timeline.clone(),
            errors: self.errors.clone(),
            dt_last: self.dt_last,
            time_scale: self.time_scale,
            started: self.started,
            last_applied: self.last_applied.clone(),
            blend: self.blend.clone(),
        })
    }

    /// The world-space centre of mass of the character as of the last update.
    pub fn com(&self) -> Vec3 {
        self.state.com
    }
}

fn check_weight(weight: f32) -> Result<(), ControllerError> {
    if weight.is_finite() && weight >= 0.0 {
        Ok(())
    } else {
        Err(ControllerError::config(format!(
            "a controller weight must be finite and non-negative, got {weight}"
        )))
    }
}

/// The supervisor system: updates every [`Supervisor`] component of `world`, in entity order
/// (deterministic), before the physics step of `dt` seconds.
///
/// Errors: the first supervisor whose character's entities are gone.
pub fn run_supervisors(
    world: &mut hecs::World,
    physics: &PhysicsContext,
    dt: f32,
) -> Result<(), ControllerError> {
    let mut owners: Vec<hecs::Entity> = world
        .query_mut::<(hecs::Entity, &Supervisor)>()
        .into_iter()
        .map(|(e, _)| e)
        .collect();
    owners.sort_by_key(|e| e.to_bits());
    for e in owners {
        // Take the supervisor out while it runs, since it needs the world mutably.
        let mut sup = match world.get::<&mut Supervisor>(e) {
            Ok(mut s) => std::mem::take(&mut *s),
            Err(_) => continue,
        };
        let result = sup.update(world, physics, dt);
        if let Ok(mut s) = world.get::<&mut Supervisor>(e) {
            *s = sup;
        }
        result?;
    }
    Ok(())
}
