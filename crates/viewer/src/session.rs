//! The viewer's state apart from any window or GPU: what is loaded (a model or a scene
//! file), the supervised simulation, the fixed 60 Hz clock, pause / single step / time scale,
//! the push tool (pick a body with a ray, push it with an impulse), the frame-time history
//! and the messages shown to the person at the window.
//!
//! The simulation advances in whole frames of the scene's `dt` whatever the render rate:
//! [`ViewerSession::advance`] turns wall-clock time into frames, and nothing the window does
//! (rendering, overlays, picking, the camera) writes to the world. Only explicit actions do:
//! a push, a reset, a reload, a change of settings or weights.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use glam::Vec3;
use marionette_controllers::scene::load_model;
use marionette_controllers::{
    ControllerError, ControllerRegistry, PoseTrackingController, PoseTrackingParams, Push,
    SceneFile, Simulation, SimulationSnapshot,
};
use marionette_physics::query::{QueryFilter, Ray, SceneQuery};
use marionette_rig::{RagdollSettings, SkinnedModel};

use crate::error::ViewerError;

/// What the viewer shows: a model standing on a floor, or a scene file.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// `humanoid` (the shipped one) or a `.glb` / `.gltf` path, standing on a floor with
    /// the ragdoll and balance controllers.
    Model(String),
    /// A scene file (`.toml`): floor, scenery, several characters.
    Scene(PathBuf),
}

impl Source {
    /// A `.toml` path is a scene, anything else a model.
    pub fn from_arg(arg: &str) -> Source {
        if Path::new(arg)
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
        {
            Source::Scene(PathBuf::from(arg))
        } else {
            Source::Model(arg.to_owned())
        }
    }

    /// How it reads in the window.
    pub fn label(&self) -> String {
        match self {
            Source::Model(m) => m.clone(),
            Source::Scene(p) => p.display().to_string(),
        }
    }

    /// The scene it stands for.
    pub fn scene(&self) -> Result<SceneFile, ViewerError> {
        match self {
            Source::Model(m) => {
                if m != "humanoid" && !Path::new(m).is_file() {
                    return Err(ViewerError::Usage(format!("no such model file: {m}")));
                }
                Ok(SceneFile::single(
                    m,
                    &[
                        "ragdoll",
                        "balance",
                        "stepping",
                        "protective_fall",
                        "get_up",
                    ],
                ))
            }
            Source::Scene(p) => Ok(SceneFile::load(p)?),
        }
    }
}

/// One character's model, for drawing its skin.
pub struct CharacterModel {
    /// The skinned model (mesh, skeleton, animations).
    pub model: SkinnedModel,
    /// Its ragdoll settings (the bone-to-body map the skinning matrices need).
    pub settings: RagdollSettings,
}

/// Frame times of one frame (ms).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameSample {
    /// Physics steps of the frame.
    pub physics_ms: f32,
    /// Supervisors and controllers of the frame.
    pub controllers_ms: f32,
    /// Drawing the frame (scene and panels, recorded to presented).
    pub render_ms: f32,
    /// Simulation frames taken in this window frame.
    pub steps: u32,
}

/// A message for the person at the window: an error that did not stop the viewer, or news.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// The text.
    pub text: String,
    /// True for an error.
    pub error: bool,
}

/// The push of the push buttons (as in the push test).
#[derive(Clone, Debug, PartialEq)]
pub struct PushSettings {
    /// The body (canonical part name).
    pub body: String,
    /// Direction (deg): 0 the character's facing, counter-clockwise seen from above.
    pub direction_deg: f32,
    /// Impulse (N s).
    pub impulse_ns: f32,
    /// Duration (s).
    pub duration: f32,
}

impl Default for PushSettings {
    fn default() -> Self {
        PushSettings {
            body: "pelvis".into(),
            direction_deg: 180.0,
            impulse_ns: 20.0,
            duration: 0.2,
        }
    }
}

/// A body of a character.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BodyRef {
    /// Character index.
    pub character: usize,
    /// Part index within the character.
    pub part: usize,
}

/// The viewer's state (see the module documentation).
///
/// ```
/// use marionette_viewer::session::{Source, ViewerSession};
///
/// let mut session = ViewerSession::open(Source::Model("humanoid".into())).unwrap();
/// // 0.055 s of wall clock at 60 Hz: 3 frames (the remainder waits for the next call).
/// assert_eq!(session.advance(0.055), 3);
/// session.paused = true;
/// assert_eq!(session.advance(1.0), 0);
/// session.step_once();
/// assert_eq!(session.frames(), 4);
/// // A bad file leaves what was loaded running, with a message.
/// assert!(session.load(Source::Model("no/such.glb".into())).is_err());
/// assert_eq!(session.characters.len(), 1);
/// assert!(session.message.as_ref().unwrap().error);
/// ```
pub struct ViewerSession {
    /// What is loaded.
    pub source: Source,
    /// The supervised simulation.
    pub sim: Simulation,
    /// Each character's model, in the simulation's character order.
    pub characters: Vec<CharacterModel>,
    /// Floor height, if the scene has a floor (m).
    pub floor_y: Option<f32>,
    /// Paused: [`advance`](Self::advance) takes no frame.
    pub paused: bool,
    /// Simulated seconds per wall-clock second (the frames stay `dt` long).
    pub time_scale: f32,
    /// The push of the push buttons.
    pub push: PushSettings,
    /// The selected body (the push tool's target).
    pub selected: Option<BodyRef>,
    /// The latest message.
    pub message: Option<Message>,
    /// Frame times, oldest first (the last [`HISTORY`](Self::HISTORY) frames).
    pub history: VecDeque<FrameSample>,
    /// Bumped on every load and reload: the renderer rebuilds its meshes when it changes.
    pub generation: u64,
    initial: Option<SimulationSnapshot>,
    accumulator: f32,
    frames: u64,
    registry: ControllerRegistry,
}

impl ViewerSession {
    /// Frames of history kept for the performance plot.
    pub const HISTORY: usize = 240;
    /// Most simulation frames one window frame may take: a slow frame does not snowball
    /// into ever more catching up (the simulation then runs slower than real time).
    pub const MAX_STEPS_PER_FRAME: u32 = 4;
    /// Duration of a push-tool push (s).
    pub const TOOL_PUSH_S: f32 = 0.1;

    /// Loads `source`. Errors: the model or scene cannot be loaded or built.
    pub fn open(source: Source) -> Result<ViewerSession, ViewerError> {
        let registry = ControllerRegistry::with_builtins();
        let (sim, characters, floor_y) = build(&source, &registry)?;
        let initial = sim.snapshot().ok();
        Ok(ViewerSession {
            source,
            sim,
            characters,
            floor_y,
            paused: false,
            time_scale: 1.0,
            push: PushSettings::default(),
            selected: None,
            message: None,
            history: VecDeque::with_capacity(Self::HISTORY),
            generation: 0,
            initial,
            accumulator: 0.0,
            frames: 0,
            registry,
        })
    }

    /// Replaces what is loaded by `source`. On an error the old simulation keeps running,
    /// the error is also kept as [`message`](Self::message).
    pub fn load(&mut self, source: Source) -> Result<(), ViewerError> {
        match build(&source, &self.registry) {
            Ok((sim, characters, floor_y)) => {
                self.initial = sim.snapshot().ok();
                self.sim = sim;
                self.characters = characters;
                self.floor_y = floor_y;
                self.selected = None;
                self.accumulator = 0.0;
                self.frames = 0;
                self.generation += 1;
                self.message = Some(Message {
                    text: format!("loaded {}", source.label()),
                    error: false,
                });
                self.source = source;
                Ok(())
            }
            Err(e) => {
                self.message = Some(Message {
                    text: format!("cannot load {}: {e}", source.label()),
                    error: true,
                });
                Err(e)
            }
        }
    }

    /// Loads the current source again from its files (model, limits, properties, scene):
    /// after editing the limits file. On an error the old simulation keeps running.
    pub fn reload(&mut self) -> Result<(), ViewerError> {
        self.load(self.source.clone())
    }

    /// Back to the start of what is loaded, without reading any file: the pushes made since
    /// are dropped, a scene's own scheduled pushes come again.
    pub fn reset(&mut self) -> Result<(), ViewerError> {
        let result = match &self.initial {
            Some(s) => self.sim.restore(s).map_err(ViewerError::from),
            None => return self.reload(),
        };
        match result {
            Ok(()) => {
                self.accumulator = 0.0;
                self.frames = 0;
                self.message = None;
                Ok(())
            }
            Err(e) => {
                self.fail(format!("reset failed: {e}"));
                Err(e)
            }
        }
    }

    /// Frames simulated since the load or reset.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Advances the simulation by `wall_dt` seconds of wall clock times the time scale, in
    /// whole frames (at most [`MAX_STEPS_PER_FRAME`](Self::MAX_STEPS_PER_FRAME)); returns the
    /// frames taken. Nothing while paused. A failed step pauses with a message.
    pub fn advance(&mut self, wall_dt: f32) -> u32 {
        if self.paused || !(wall_dt.is_finite() && wall_dt > 0.0) {
            self.record(0, 0.0, 0.0);
            return 0;
        }
        let scale = if self.time_scale.is_finite() {
            self.time_scale.clamp(0.0, 8.0)
        } else {
            1.0
        };
        self.accumulator += wall_dt * scale;
        let dt = self.sim.dt;
        let mut steps = 0;
        let (mut physics, mut controllers) = (0.0, 0.0);
        while self.accumulator >= dt && steps < Self::MAX_STEPS_PER_FRAME {
            self.accumulator -= dt;
            if !self.step_frame() {
                break;
            }
            let t = self.sim.last_timing();
            physics += t.physics;
            controllers += t.controllers;
            steps += 1;
        }
        // Behind by more than the cap: drop the backlog rather than run away.
        if steps == Self::MAX_STEPS_PER_FRAME {
            self.accumulator = self.accumulator.min(dt);
        }
        self.record(steps, physics, controllers);
        steps
    }

    /// One frame, while paused or not.
    pub fn step_once(&mut self) -> bool {
        let ok = self.step_frame();
        let t = self.sim.last_timing();
        self.record(u32::from(ok), t.physics, t.controllers);
        ok
    }

    /// Steps `frames` frames now, paused or not (stops at a failed step); returns the
    /// frames taken. For scripts and tests.
    pub fn run_frames(&mut self, frames: usize) -> usize {
        (0..frames).take_while(|_| self.step_once()).count()
    }

    fn step_frame(&mut self) -> bool {
        match self.sim.step() {
            Ok(()) => {
                self.frames += 1;
                if !self.sim.is_finite() {
                    self.paused = true;
                    self.fail("the world is no longer finite: paused (reset or reload)".into());
                    return false;
                }
                true
            }
            Err(e) => {
                self.paused = true;
                self.fail(format!("step failed, paused: {e}"));
                false
            }
        }
    }

    fn record(&mut self, steps: u32, physics: f32, controllers: f32) {
        if self.history.len() == Self::HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(FrameSample {
            physics_ms: physics * 1000.0,
            controllers_ms: controllers * 1000.0,
            render_ms: 0.0,
            steps,
        });
    }

    /// Records the render time of the latest frame (ms).
    pub fn record_render(&mut self, ms: f32) {
        if let Some(last) = self.history.back_mut() {
            last.render_ms = ms;
        }
    }

    /// Medians over the history: physics, controllers, render (ms per window frame).
    pub fn median_times(&self) -> FrameSample {
        let median = |f: &dyn Fn(&FrameSample) -> f32| {
            let mut v: Vec<f32> = self.history.iter().map(f).collect();
            if v.is_empty() {
                return 0.0;
            }
            v.sort_by(f32::total_cmp);
            v[v.len() / 2]
        };
        FrameSample {
            physics_ms: median(&|s| s.physics_ms),
            controllers_ms: median(&|s| s.controllers_ms),
            render_ms: median(&|s| s.render_ms),
            steps: 0,
        }
    }

    fn fail(&mut self, text: String) {
        self.message = Some(Message { text, error: true });
    }

    /// Shows an error that did not stop the viewer.
    pub fn report(&mut self, e: &dyn std::fmt::Display) {
        self.fail(e.to_string());
    }

    /// The dynamic body of a character hit first by `ray`, and where.
    pub fn pick(&self, ray: &Ray) -> Option<(BodyRef, Vec3)> {
        let query = SceneQuery::new(&self.sim.world);
        let filter = QueryFilter::new().only_dynamic();
        // A ray the query refuses (a degenerate camera) picks nothing.
        let hit = query
            .ray_cast(&self.sim.world, ray, 1000.0, &filter)
            .ok()
            .flatten()?;
        for (c, &e) in self.sim.characters.iter().enumerate() {
            let sup = self
                .sim
                .world
                .get::<&marionette_controllers::Supervisor>(e)
                .ok()?;
            if let Some(part) = sup.character().bodies.iter().position(|&b| b == hit.entity) {
                return Some((BodyRef { character: c, part }, hit.point));
            }
        }
        None
    }

    /// The entity and part name of a body, if it still exists.
    pub fn body(&self, body: BodyRef) -> Option<(hecs::Entity, String)> {
        let e = *self.sim.characters.get(body.character)?;
        let sup = self
            .sim
            .world
            .get::<&marionette_controllers::Supervisor>(e)
            .ok()?;
        let ch = sup.character();
        Some((
            *ch.bodies.get(body.part)?,
            ch.part_names.get(body.part)?.clone(),
        ))
    }

    /// Pushes `body` with `impulse` (N s, world frame) over
    /// [`TOOL_PUSH_S`](Self::TOOL_PUSH_S), from the next frame: the push tool's release.
    pub fn push_body(&mut self, body: BodyRef, impulse: Vec3) -> Result<(), ViewerError> {
        let start = self.sim.time;
        let r =
            self.sim
                .add_world_push(body.character, body.part, start, impulse, Self::TOOL_PUSH_S);
        self.note(r)
    }

    /// The push of [`push`](Self::push) on character `character`, from the next frame.
    pub fn push_button(&mut self, character: usize) -> Result<(), ViewerError> {
        let p = Push {
            start: self.sim.time,
            body: self.push.body.clone(),
            direction_deg: self.push.direction_deg,
            impulse_ns: self.push.impulse_ns,
            duration: self.push.duration,
        };
        let r = self.sim.add_push(character, p);
        self.note(r)
    }

    fn note(&mut self, r: Result<(), ControllerError>) -> Result<(), ViewerError> {
        r.map_err(|e| {
            self.fail(e.to_string());
            ViewerError::from(e)
        })
    }

    /// Physics sub-steps per frame (1 to 64).
    pub fn set_substeps(&mut self, substeps: u32) {
        self.sim.physics.settings.substeps = substeps.clamp(1, 64);
    }

    /// Gravity (m/s^2, world frame); a non-finite one is refused with a message.
    pub fn set_gravity(&mut self, gravity: Vec3) {
        if gravity.is_finite() {
            self.sim.physics.settings.gravity = gravity;
        } else {
            self.fail(format!("gravity {gravity} is not finite"));
        }
    }
}

type Built = (Simulation, Vec<CharacterModel>, Option<f32>);

fn build(source: &Source, registry: &ControllerRegistry) -> Result<Built, ViewerError> {
    let scene = source.scene()?;
    let (mut sim, models) = scene.build_with_models(registry)?;
    if let Source::Model(_) = source {
        // A model with a clip also gets a pose tracker for it (goal "follow" in the
        // supervisor panel): the upper body follows the clip at half speed, the legs balance.
        for (i, (model, settings)) in models.iter().enumerate() {
            let Some(clip) = model.animations.first() else {
                continue;
            };
            let params = PoseTrackingParams {
                clip: clip.name.clone(),
                playback_speed: 0.5,
                ..Default::default()
            };
            let tracker = PoseTrackingController::new(model, settings, params)?;
            sim.supervisor_mut(i)?.add(Box::new(tracker), 1.0)?;
        }
    }
    let characters = models
        .into_iter()
        .map(|(model, settings)| CharacterModel { model, settings })
        .collect();
    Ok((sim, characters, scene.floor.as_ref().map(|f| f.height)))
}

/// Loads a model alone (no simulation), as the screenshot and tests need.
pub fn load_character(model: &str) -> Result<CharacterModel, ViewerError> {
    let (model, settings) = load_model(model, None, None)?;
    Ok(CharacterModel { model, settings })
}
