//! A supervised simulation: the world, the physics context, the supervised characters and
//! scheduled pushes, stepped frame by frame. This module owns the frame loop that scene
//! files, the command line, the push test and the viewer share:
//!
//! 1. [`run_supervisors`] (state, bidding, control),
//! 2. the pushes active in this frame (a horizontal force at a body's centre of mass),
//! 3. [`PhysicsContext::step`].
//!
//! It also owns [`character_settings`], the physics settings a standing character needs.

use std::str::FromStr;

use glam::Vec3;
use marionette_physics::{
    PhysicsContext, PhysicsError, PhysicsSnapshot, Pose, RigidBody, Settings,
};

use crate::controller::add_external_force;
use crate::error::ControllerError;
use crate::supervisor::{Bid, Supervisor, run_supervisors};

/// The frame time step of simulations built here (s): 60 Hz.
pub const DEFAULT_DT: f32 = 1.0 / 60.0;

/// The longest frame a [`Simulation`] takes (s): controllers sense and act once a frame, and
/// a frame longer than a tenth of a second is a slide show, not a control loop (typically a
/// time in milliseconds given as seconds).
pub const MAX_FRAME_DT: f32 = 0.1;

/// Physics settings for articulated characters: the defaults with 12 substeps.
///
/// A standing character puts its whole weight through two light feet, and the soft rows of
/// the sequential-impulse solver are only as stiff as the lighter body allows. Measured with
/// the balance controller on the shipped humanoid (60 s of quiet stance): at 4 substeps it
/// falls within 3 s; at 8 it stands but its feet creep 1.5 mm/s; at 12 they creep less than
/// 0.02 mm/s. A 19-body character costs about 3x the 4-substep step, a fraction of a
/// millisecond per frame.
pub fn character_settings() -> Settings {
    Settings {
        substeps: 12,
        ..Settings::default()
    }
}

/// A push: a horizontal force at a body's centre of mass.
#[derive(Clone, Debug, PartialEq)]
pub struct Push {
    /// Start time (s).
    pub start: f32,
    /// The body pushed (canonical part name, e.g. `pelvis`).
    pub body: String,
    /// Direction in degrees: 0 is the character's facing (+Z), counter-clockwise seen from
    /// above (90 is the character's left).
    pub direction_deg: f32,
    /// Impulse (N s): the force is `impulse / duration`.
    pub impulse_ns: f32,
    /// Duration (s).
    pub duration: f32,
}

impl Push {
    fn validate(&self) -> Result<(), ControllerError> {
        let ok = self.start.is_finite()
            && self.start >= 0.0
            && self.direction_deg.is_finite()
            && self.impulse_ns.is_finite()
            && self.impulse_ns >= 0.0
            && self.duration.is_finite()
            && self.duration > 0.0;
        if ok {
            Ok(())
        } else {
            Err(ControllerError::config(format!(
                "push {self:?}: start >= 0, impulse >= 0 and duration > 0 must be finite"
            )))
        }
    }
}

impl FromStr for Push {
    type Err = ControllerError;

    /// Parses `T:BODY:DEG:NS:DUR`, e.g. `2.0:pelvis:90:20:0.2`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let parts: Vec<&str> = s.split(':').collect();
        let bad = |why: &str| {
            ControllerError::config(format!(
                "push '{s}': {why} (expected T:BODY:DEG:NS:DUR, e.g. 2.0:pelvis:90:20:0.2)"
            ))
        };
        if parts.len() != 5 {
            return Err(bad("five fields separated by ':'"));
        }
        let num = |i: usize, what: &str| {
            parts[i]
                .trim()
                .parse::<f32>()
                .map_err(|_| bad(&format!("{what} '{}' is not a number", parts[i])))
        };
        let push = Push {
            start: num(0, "start time")?,
            body: parts[1].trim().to_owned(),
            direction_deg: num(2, "direction")?,
            impulse_ns: num(3, "impulse")?,
            duration: num(4, "duration")?,
        };
        if push.body.is_empty() {
            return Err(bad("the body name is empty"));
        }
        push.validate()?;
        Ok(push)
    }
}

/// A world with supervised characters, stepped frame by frame.
///
/// ```
/// use marionette_controllers::{ControllerRegistry, SceneFile};
///
/// let mut sim = SceneFile::single("humanoid", &["ragdoll", "balance"])
///     .build(&ControllerRegistry::with_builtins())
///     .unwrap();
/// sim.add_push(0, "0.5:pelvis:180:8:0.2".parse().unwrap()).unwrap(); // 8 N s from the front
/// sim.run_for(1.0).unwrap();
/// let supervisor = sim.supervisor(0).unwrap();
/// assert_eq!(supervisor.active_name(), "balance");
/// assert!(supervisor.state().com.y > 0.9);
/// ```
pub struct Simulation {
    /// The ECS world.
    pub world: hecs::World,
    /// The physics context.
    pub physics: PhysicsContext,
    /// Frame time step (s).
    pub dt: f32,
    /// Simulated time (s).
    pub time: f32,
    /// The entities that carry each character's [`Supervisor`], in scene order.
    pub characters: Vec<hecs::Entity>,
    pushes: Vec<ScheduledPush>,
    last_timing: FrameTiming,
    events: Vec<SimEvent>,
    switches_seen: Vec<usize>,
}

/// A push resolved to a body and a world direction.
#[derive(Clone, Copy, Debug)]
struct ScheduledPush {
    character: usize,
    part: usize,
    start: f32,
    duration: f32,
    /// Unit direction, world frame.
    direction: Vec3,
    /// Impulse (N s).
    impulse_ns: f32,
}

impl ScheduledPush {
    /// The fraction of the frame `[t, t + dt)` the push acts over.
    fn overlap(&self, t: f32, dt: f32) -> f32 {
        let (a, b) = (self.start.max(t), (self.start + self.duration).min(t + dt));
        ((b - a) / dt).clamp(0.0, 1.0)
    }
}

/// Something that happened in a frame of a [`Simulation`].
#[derive(Clone, Debug, PartialEq)]
pub enum SimEvent {
    /// A character's supervisor handed the body to another controller (before the step).
    Switched {
        /// The character's index.
        character: usize,
        /// Simulated time of the round (s).
        time: f32,
        /// The controller active before.
        from: String,
        /// The controller active now.
        to: String,
        /// Why the round was held.
        reason: crate::supervisor::RoundReason,
    },
    /// An event of the frame's physics step.
    Physics(marionette_physics::PhysicsEvent),
}

/// Where the time of one [`Simulation::step`] went (wall clock, s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTiming {
    /// Supervisors and controllers (state, bidding, control) and the pushes.
    pub controllers: f32,
    /// The physics step.
    pub physics: f32,
}

/// A saved [`Simulation`]: physics state, supervisors, time and scheduled pushes.
pub struct SimulationSnapshot {
    physics: PhysicsSnapshot,
    supervisors: Vec<Supervisor>,
    time: f32,
    /// The pushes scheduled and not yet over when it was taken (a scene's own pushes).
    pushes: Vec<ScheduledPush>,
}

impl Simulation {
    /// An empty simulation with `settings` and frame step `dt`.
    pub fn new(settings: Settings, dt: f32) -> Result<Simulation, ControllerError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= MAX_FRAME_DT) {
            return Err(ControllerError::config(format!(
                "the frame time step must be finite, positive and at most {MAX_FRAME_DT} s, got {dt}"
            )));
        }
        Ok(Simulation {
            world: hecs::World::new(),
            physics: PhysicsContext::new(settings),
            dt,
            time: 0.0,
            characters: Vec::new(),
            pushes: Vec::new(),
            last_timing: FrameTiming::default(),
            events: Vec::new(),
            switches_seen: Vec::new(),
        })
    }

    /// Adds a supervised character; returns its index.
    pub fn add_character(&mut self, supervisor: Supervisor) -> usize {
        let e = self.world.spawn((supervisor,));
        self.characters.push(e);
        self.characters.len() - 1
    }

    /// Spawns a character standing on the floor at `floor_y` between steps, at `position`
    /// (x, z) facing `facing` (rad about +Y), supervised by `default` (the fallback, usually
    /// the ragdoll) and `others` with their weights; returns its index. The other
    /// characters' indices and every entity handle stay as they were.
    ///
    /// ```
    /// use marionette_controllers::scene::load_model;
    /// use marionette_controllers::{ControllerRegistry, SceneFile};
    /// use marionette_physics::glam::Vec2;
    ///
    /// let registry = ControllerRegistry::with_builtins();
    /// let mut sim = SceneFile::single("humanoid", &["ragdoll", "balance"]).build(&registry).unwrap();
    /// sim.run_for(0.5).unwrap();
    /// let (_, settings) = load_model("humanoid", None, None).unwrap();
    /// let empty = toml::Table::new();
    /// let i = sim
    ///     .spawn_character(
    ///         "late",
    ///         &settings,
    ///         0.0,
    ///         Vec2::new(2.0, 0.0),
    ///         0.0,
    ///         registry.create("ragdoll", &empty).unwrap(),
    ///         vec![(registry.create("balance", &empty).unwrap(), 1.0)],
    ///     )
    ///     .unwrap();
    /// assert_eq!(i, 1);
    /// sim.run_for(0.5).unwrap();
    /// assert_eq!(sim.supervisor(1).unwrap().active_name(), "balance");
    /// sim.despawn_character(0).unwrap();
    /// assert_eq!(sim.characters.len(), 1);
    /// sim.run_for(0.5).unwrap();
    /// ```
    ///
    /// Errors: the rig refuses the settings, a controller name appears twice.
    #[allow(clippy::too_many_arguments)]
    pub fn spawn_character(
        &mut self,
        name: &str,
        settings: &marionette_rig::RagdollSettings,
        floor_y: f32,
        position: glam::Vec2,
        facing: f32,
        default: Box<dyn crate::Controller>,
        others: Vec<(Box<dyn crate::Controller>, f32)>,
    ) -> Result<usize, ControllerError> {
        let character = crate::Character::spawn_standing(
            name,
            &mut self.world,
            &mut self.physics,
            settings,
            floor_y,
            position,
            facing,
        )?;
        let mut sup = Supervisor::new(character, default);
        for (c, w) in others {
            sup.add(c, w)?;
        }
        Ok(self.add_character(sup))
    }

    /// Sets character `i`'s time scale (see [`Supervisor::set_time_scale`]). Errors: no
    /// character `i`, a bad scale.
    pub fn set_time_scale(&mut self, i: usize, s: f32) -> Result<(), ControllerError> {
        let e = *self
            .characters
            .get(i)
            .ok_or_else(|| ControllerError::config(format!("no character {i}")))?;
        // The supervisor needs the world mutably: take it out and put it back.
        let mut sup = {
            let mut s = self.world.get::<&mut Supervisor>(e).map_err(|_| {
                ControllerError::MissingEntity(format!("supervisor of character {i}"))
            })?;
            std::mem::take(&mut *s)
        };
        let result = sup.set_time_scale(&mut self.world, s);
        if let Ok(mut slot) = self.world.get::<&mut Supervisor>(e) {
            *slot = sup;
        }
        result
    }

    /// Scales gravity on character `i`'s bodies (1: normal, 0: weightless), in the character's
    /// own time: with a time scale s the bodies get `scale * s^2` (see
    /// [`Character::set_gravity_scale`], which sets the bodies' value as given). Errors: no
    /// character `i`, a scale that is not finite.
    pub fn set_gravity_scale(&mut self, i: usize, scale: f32) -> Result<(), ControllerError> {
        let (character, s) = {
            let sup = self.supervisor(i)?;
            (sup.character().clone(), sup.time_scale())
        };
        character.set_gravity_scale(&mut self.world, scale * s * s)
    }

    /// Turns character `i`'s mass-ratio conditioning on (`Some(max_ratio)`) or off (`None`);
    /// see [`Character::set_mass_conditioning`] for what it buys and what it costs. Errors: no
    /// character `i`, a ratio that is not finite or below 1.
    pub fn set_mass_conditioning(
        &mut self,
        i: usize,
        max_ratio: Option<f32>,
    ) -> Result<(), ControllerError> {
        let character = self.supervisor(i)?.character().clone();
        character.set_mass_conditioning(&mut self.world, max_ratio)
    }

    /// Removes character `i` between steps: its supervisor, bodies and joints, and its
    /// scheduled pushes. Later characters move down one index; every other entity handle
    /// stays valid. The contacts of its bodies end (with events) at the next step.
    ///
    /// Errors: no character `i`.
    pub fn despawn_character(&mut self, i: usize) -> Result<(), ControllerError> {
        let e = *self
            .characters
            .get(i)
            .ok_or_else(|| ControllerError::config(format!("no character {i}")))?;
        let (bodies, joints) = {
            let sup = self.supervisor(i)?;
            let ch = sup.character();
            (ch.bodies.clone(), ch.joints.clone())
        };
        for x in joints.into_iter().chain(bodies).chain([e]) {
            // Already gone (the game despawned a part itself): nothing to do.
            let _ = self.world.despawn(x);
        }
        self.characters.remove(i);
        if i < self.switches_seen.len() {
            self.switches_seen.remove(i);
        }
        self.pushes.retain(|p| p.character != i);
        for p in &mut self.pushes {
            if p.character > i {
                p.character -= 1;
            }
        }
        Ok(())
    }

    /// The supervisor of character `i`.
    pub fn supervisor(&self, i: usize) -> Result<hecs::Ref<'_, Supervisor>, ControllerError> {
        let e = *self
            .characters
            .get(i)
            .ok_or_else(|| ControllerError::config(format!("no character {i}")))?;
        self.world
            .get::<&Supervisor>(e)
            .map_err(|_| ControllerError::MissingEntity(format!("supervisor of character {i}")))
    }

    /// The supervisor of character `i`, to change its goal or weights.
    pub fn supervisor_mut(
        &mut self,
        i: usize,
    ) -> Result<hecs::RefMut<'_, Supervisor>, ControllerError> {
        let e = *self
            .characters
            .get(i)
            .ok_or_else(|| ControllerError::config(format!("no character {i}")))?;
        self.world
            .get::<&mut Supervisor>(e)
            .map_err(|_| ControllerError::MissingEntity(format!("supervisor of character {i}")))
    }

    /// Schedules a push on character `i`. Errors: an unknown character or body, a push
    /// that is not finite, negative or of zero duration.
    pub fn add_push(&mut self, character: usize, push: Push) -> Result<(), ControllerError> {
        push.validate()?;
        let (part, direction) = {
            let sup = self.supervisor(character)?;
            let ch = sup.character();
            (
                ch.require_part(&push.body)?,
                ch.direction(push.direction_deg),
            )
        };
        self.pushes.push(ScheduledPush {
            character,
            part,
            start: push.start,
            duration: push.duration,
            direction,
            impulse_ns: push.impulse_ns,
        });
        Ok(())
    }

    /// Schedules a push of `impulse` (N s, world frame, any direction) on body `part` of
    /// character `i`, spread evenly over `duration` seconds from `start`: what the viewer's
    /// push tool applies. Errors: an unknown character or part, a non-finite impulse, a start
    /// before 0, a duration that is not positive.
    ///
    /// ```
    /// use marionette_controllers::{ControllerRegistry, SceneFile};
    /// use marionette_physics::glam::Vec3;
    ///
    /// let mut sim = SceneFile::single("humanoid", &["ragdoll", "balance"])
    ///     .build(&ControllerRegistry::with_builtins())
    ///     .unwrap();
    /// let pelvis = sim.supervisor(0).unwrap().character().require_part("pelvis").unwrap();
    /// sim.add_world_push(0, pelvis, 0.1, Vec3::new(5.0, 0.0, 0.0), 0.1).unwrap();
    /// assert!(sim.add_world_push(0, pelvis, 0.1, Vec3::NAN, 0.1).is_err());
    /// ```
    pub fn add_world_push(
        &mut self,
        character: usize,
        part: usize,
        start: f32,
        impulse: Vec3,
        duration: f32,
    ) -> Result<(), ControllerError> {
        if !(impulse.is_finite()
            && start.is_finite()
            && start >= 0.0
            && duration.is_finite()
            && duration > 0.0)
        {
            return Err(ControllerError::config(format!(
                "push of {impulse} N s at {start} s over {duration} s: the impulse and start \
                 must be finite, the start >= 0 and the duration > 0"
            )));
        }
        {
            let sup = self.supervisor(character)?;
            let parts = sup.character().bodies.len();
            if part >= parts {
                return Err(ControllerError::config(format!(
                    "character {character} has {parts} bodies, not a body {part}"
                )));
            }
        }
        let impulse_ns = impulse.length();
        self.pushes.push(ScheduledPush {
            character,
            part,
            start,
            duration,
            direction: impulse.normalize_or_zero(),
            impulse_ns,
        });
        Ok(())
    }

    /// Removes every scheduled push.
    pub fn clear_pushes(&mut self) {
        self.pushes.clear();
    }

    /// One frame: supervisors, pushes, physics.
    pub fn step(&mut self) -> Result<(), ControllerError> {
        let started = std::time::Instant::now();
        self.events.clear();
        run_supervisors(&mut self.world, &self.physics, self.dt)?;
        self.switches_seen.resize(self.characters.len(), 0);
        for c in 0..self.characters.len() {
            let sup = self
                .world
                .get::<&Supervisor>(self.characters[c])
                .map_err(|_| {
                    ControllerError::MissingEntity(format!("supervisor of character {c}"))
                })?;
            let timeline = sup.timeline();
            for r in timeline.switches_since(self.switches_seen[c]) {
                self.events.push(SimEvent::Switched {
                    character: c,
                    time: r.time,
                    from: r.previous.clone(),
                    to: r.winner.clone(),
                    reason: r.reason.clone(),
                });
            }
            let n = timeline.switch_count();
            drop(sup);
            self.switches_seen[c] = n;
        }
        for i in 0..self.pushes.len() {
            let push = self.pushes[i];
            let fraction = push.overlap(self.time, self.dt);
            if fraction <= 0.0 {
                continue;
            }
            let entity = self.supervisor(push.character)?.character().bodies[push.part];
            // The mean force over the frame gives the push's exact impulse.
            let force = push.direction * (push.impulse_ns / push.duration * fraction);
            add_external_force(&mut self.world, entity, force, Vec3::ZERO)
                .map_err(|_| ControllerError::MissingEntity(format!("pushed body {entity:?}")))?;
        }
        // Finished pushes go, so that a long session of pushes does not grow the list.
        let now = self.time + self.dt;
        self.pushes.retain(|p| p.start + p.duration > now);
        let controlled = std::time::Instant::now();
        if let Err(e) = self.physics.step(&mut self.world, self.dt) {
            return Err(self.name_the_body(e));
        }
        self.events
            .extend(self.physics.drain_events().map(SimEvent::Physics));
        self.last_timing = FrameTiming {
            controllers: (controlled - started).as_secs_f32(),
            physics: controlled.elapsed().as_secs_f32(),
        };
        self.time += self.dt;
        Ok(())
    }

    /// A step check that tripped on a character's body, with the character and part named.
    fn name_the_body(&self, e: PhysicsError) -> ControllerError {
        let PhysicsError::StepCheck { entity, .. } = &e else {
            return e.into();
        };
        for &s in &self.characters {
            let Ok(sup) = self.world.get::<&Supervisor>(s) else {
                continue;
            };
            let c = sup.character();
            if let Some(i) = c.bodies.iter().position(|b| b == entity) {
                return ControllerError::BodyCheck {
                    character: c.name.clone(),
                    part: c.part_names[i].clone(),
                    source: e,
                };
            }
        }
        e.into()
    }

    /// The events of the last frame, in order: controller switches (by character), then the
    /// physics step's events (see [`marionette_physics::events`]), taking them out. Each
    /// frame replaces the list.
    ///
    /// ```
    /// use marionette_controllers::{ControllerRegistry, SceneFile, sim::SimEvent};
    ///
    /// let mut sim = SceneFile::single("humanoid", &["ragdoll", "balance"])
    ///     .build(&ControllerRegistry::with_builtins())
    ///     .unwrap();
    /// sim.step().unwrap();
    /// // The first frame hands the body from the ragdoll to balance.
    /// let switches: Vec<_> = sim
    ///     .drain_events()
    ///     .filter_map(|e| match e {
    ///         SimEvent::Switched { from, to, .. } => Some((from, to)),
    ///         _ => None,
    ///     })
    ///     .collect();
    /// assert_eq!(switches, [("ragdoll".to_owned(), "balance".to_owned())]);
    /// ```
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, SimEvent> {
        self.events.drain(..)
    }

    /// Where the time of the last [`step`](Self::step) went. Wall-clock figures for a
    /// display: they never feed back into the simulation.
    pub fn last_timing(&self) -> FrameTiming {
        self.last_timing
    }

    /// Every controller's bid for character `i` at this moment (see
    /// [`Supervisor::current_bids`]), for a live display; the simulation does not change.
    pub fn current_bids(&mut self, i: usize) -> Result<Vec<Bid>, ControllerError> {
        let e = *self
            .characters
            .get(i)
            .ok_or_else(|| ControllerError::config(format!("no character {i}")))?;
        // The bids read the world through a context that needs it mutably: take the
        // supervisor out while they run and put it back unchanged.
        let sup = {
            let mut s = self.world.get::<&mut Supervisor>(e).map_err(|_| {
                ControllerError::MissingEntity(format!("supervisor of character {i}"))
            })?;
            std::mem::take(&mut *s)
        };
        let bids = sup.current_bids(&mut self.world, &self.physics);
        if let Ok(mut s) = self.world.get::<&mut Supervisor>(e) {
            *s = sup;
        }
        Ok(bids)
    }

    /// Pushes scheduled and not yet over.
    pub fn pending_pushes(&self) -> usize {
        self.pushes.len()
    }

    /// Steps until `seconds` more have passed (whole frames).
    pub fn run_for(&mut self, seconds: f32) -> Result<(), ControllerError> {
        let frames = (seconds / self.dt).round().max(0.0) as usize;
        for _ in 0..frames {
            self.step()?;
        }
        Ok(())
    }

    /// Saves the physics state, every supervisor, the time and the pushes still to come or
    /// under way. Errors: a controller that cannot be copied.
    pub fn snapshot(&self) -> Result<SimulationSnapshot, ControllerError> {
        let mut supervisors = Vec::with_capacity(self.characters.len());
        for i in 0..self.characters.len() {
            supervisors.push(self.supervisor(i)?.try_clone()?);
        }
        Ok(SimulationSnapshot {
            physics: self.physics.snapshot(&self.world),
            supervisors,
            time: self.time,
            pushes: self.pushes.clone(),
        })
    }

    /// Restores a snapshot of this simulation, its pushes included (pushes added since are
    /// dropped): the run continues bit-identically to the one the snapshot was taken from,
    /// scheduled pushes and all.
    pub fn restore(&mut self, snapshot: &SimulationSnapshot) -> Result<(), ControllerError> {
        self.physics.restore(&mut self.world, &snapshot.physics)?;
        for (i, s) in snapshot.supervisors.iter().enumerate() {
            *self.supervisor_mut(i)? = s.try_clone()?;
        }
        self.time = snapshot.time;
        self.pushes.clone_from(&snapshot.pushes);
        self.events.clear();
        self.switches_seen = snapshot
            .supervisors
            .iter()
            .map(|s| s.timeline().switch_count())
            .collect();
        Ok(())
    }

    /// Whether every body of the world has a finite pose and velocity.
    pub fn is_finite(&self) -> bool {
        let mut q = self
            .world
            .query::<(&RigidBody, &Pose, &marionette_physics::Velocity)>();
        q.iter()
            .all(|(_, p, v)| p.is_finite() && v.linear.is_finite() && v.angular.is_finite())
    }
}
