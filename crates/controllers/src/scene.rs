//! Scene files: a TOML description of a floor, static scenery, characters (model, position,
//! facing, pose, goal, controllers and their weights) and the physics settings, and the
//! [`Simulation`] built from it. The format is documented in the README; every field but a
//! character's model has a default.
//!
//! ```toml
//! dt = 0.016666668              # frame step (s)
//! [physics]                     # any field of the physics settings; defaults: 12 substeps
//! substeps = 12
//! [floor]                       # a static plane, Y up; omit the table for no floor
//! height = 0.0
//! friction = 0.8
//! [[scenery]]                   # static shapes: box, sphere, capsule, or an OBJ mesh
//! shape = "box"
//! half_extents = [0.5, 0.25, 0.5]
//! position = [0.0, 0.25, 1.5]
//! rotation_deg = [0.0, 30.0, 0.0]
//! [[character]]
//! name = "hero"
//! model = "humanoid"            # the shipped humanoid, or a .glb/.gltf path
//! position = [0.0, 0.0]         # x, z on the floor
//! facing_deg = 0.0              # about +Y, counter-clockwise seen from above; 0 faces +Z
//! pose = { animation = "range_of_motion", time = 1.5 }   # optional; default: the bind pose
//! goal = "stand"                # stand | lie_still | follow_animation:CLIP (pose_tracking)
//! gravity_scale = 1.0           # optional: gravity on its bodies
//! time_scale = 1.0              # optional: its time runs this many times the world's
//! mass_conditioning = 4.0       # optional: largest mass ratio its joints see (off if absent)
//! [[character.pushes]]          # optional: a push at a time of the scene
//! at = 2.0                      # start (s)
//! body = "pelvis"               # default pelvis
//! direction_deg = 90.0          # from its facing, counter-clockwise seen from above
//! impulse_ns = 20.0
//! duration = 0.2                # default 0.2 s
//! [[character.controllers]]
//! name = "ragdoll"              # the first listed is the default (the supervisor's fallback)
//! [[character.controllers]]
//! name = "balance"
//! weight = 1.0
//! params = { com_hertz = 0.7 }  # the controller's own parameters
//! ```

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Quat, Vec2, Vec3};
use marionette_physics::{Collider, Pose, RigidBody, Settings, Shape, Velocity};
use marionette_rig::RagdollSettings;
use marionette_rig::gltf_loader::{GltfOptions, load_gltf};
use marionette_rig::limits::{LimitsFile, PropertiesFile};
use serde::Deserialize;

use crate::character::Character;
use crate::controller::Goal;
use crate::error::ControllerError;
use crate::registry::ControllerRegistry;
use crate::sim::{DEFAULT_DT, Push, Simulation, character_settings};
use crate::supervisor::{Supervisor, SupervisorConfig};

/// A parsed scene file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Frame time step (s); 1/60 by default.
    #[serde(default = "default_dt")]
    pub dt: f32,
    /// Physics settings: any field of [`Settings`]; the rest from [`character_settings`].
    #[serde(default)]
    pub physics: PhysicsSection,
    /// The floor; none when absent.
    pub floor: Option<FloorSection>,
    /// Static scenery.
    #[serde(default)]
    pub scenery: Vec<ScenerySection>,
    /// The characters.
    #[serde(default, rename = "character")]
    pub characters: Vec<CharacterSection>,
    /// The folder relative paths are read from (the file's folder; not in the file).
    #[serde(skip)]
    pub base: PathBuf,
}

fn default_dt() -> f32 {
    DEFAULT_DT
}

/// The `[physics]` table.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsSection {
    /// Gravity (m/s^2).
    pub gravity: Option<[f32; 3]>,
    /// Substeps per step.
    pub substeps: Option<u32>,
    /// Biased iterations per substep.
    pub solve_iterations: Option<u32>,
    /// Relax iterations per substep.
    pub relax_iterations: Option<u32>,
    /// Contact stiffness (Hz).
    pub contact_hertz: Option<f32>,
    /// Joint stiffness (Hz).
    pub joint_hertz: Option<f32>,
    /// Whether bodies may sleep.
    pub sleeping: Option<bool>,
}

impl PhysicsSection {
    /// The settings: [`character_settings`] with this table's fields.
    pub fn settings(&self) -> Settings {
        let mut s = character_settings();
        if let Some(g) = self.gravity {
            s.gravity = Vec3::from_array(g);
        }
        if let Some(v) = self.substeps {
            s.substeps = v;
        }
        if let Some(v) = self.solve_iterations {
            s.solve_iterations = v;
        }
        if let Some(v) = self.relax_iterations {
            s.relax_iterations = v;
        }
        if let Some(v) = self.contact_hertz {
            s.contact_hertz = v;
        }
        if let Some(v) = self.joint_hertz {
            s.joint_hertz = v;
        }
        if let Some(v) = self.sleeping {
            s.sleeping = v;
        }
        s
    }
}

/// The `[floor]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorSection {
    /// Height of the floor (m).
    #[serde(default)]
    pub height: f32,
    /// Friction coefficient; 0.8 by default.
    #[serde(default = "default_friction")]
    pub friction: f32,
}

fn default_friction() -> f32 {
    0.8
}

/// One `[[scenery]]` entry: a static shape.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenerySection {
    /// `box`, `sphere`, `capsule` or `mesh`.
    pub shape: String,
    /// Box half extents (m).
    pub half_extents: Option<[f32; 3]>,
    /// Sphere or capsule radius (m).
    pub radius: Option<f32>,
    /// Capsule half height (m), along its local Y.
    pub half_height: Option<f32>,
    /// OBJ file of a `mesh` (relative to the scene file).
    pub path: Option<PathBuf>,
    /// Scale of a `mesh`; 1 by default.
    pub scale: Option<f32>,
    /// Position (m).
    #[serde(default)]
    pub position: [f32; 3],
    /// Rotation as X, Y, Z Euler angles in degrees (applied X first).
    #[serde(default)]
    pub rotation_deg: [f32; 3],
    /// Friction coefficient; 0.8 by default.
    #[serde(default = "default_friction")]
    pub friction: f32,
}

/// One `[[character]]` entry.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CharacterSection {
    /// A name for logs; `character<N>` by default.
    pub name: Option<String>,
    /// `humanoid` (the shipped one) or a path to a `.glb` / `.gltf`.
    pub model: String,
    /// A limits file for a model path (relative to the scene file).
    pub limits: Option<PathBuf>,
    /// A properties file for a model path.
    pub properties: Option<PathBuf>,
    /// Position on the floor, x and z (m).
    #[serde(default)]
    pub position: [f32; 2],
    /// Facing, degrees about +Y counter-clockwise seen from above; 0 faces +Z.
    #[serde(default)]
    pub facing_deg: f32,
    /// A frame of one of the model's animations to start in (default: the bind pose).
    pub pose: Option<PoseSection>,
    /// The goal: `stand` (default), `lie_still`, or `follow_animation:CLIP` (a clip of the
    /// model, for the pose tracker).
    #[serde(default = "default_goal")]
    pub goal: String,
    /// The controllers, the default (fallback) first; `ragdoll` then `balance` if omitted.
    #[serde(default)]
    pub controllers: Vec<ControllerSection>,
    /// Supervisor tunables.
    #[serde(default)]
    pub supervisor: SupervisorConfig,
    /// Gravity scale of the character's bodies (1 by default; see
    /// [`Simulation::set_gravity_scale`]).
    #[serde(default = "default_one")]
    pub gravity_scale: f32,
    /// The character's time scale (1 by default; see [`Supervisor::set_time_scale`]).
    #[serde(default = "default_one")]
    pub time_scale: f32,
    /// Mass-ratio conditioning: the largest mass ratio its joints see (off when absent; see
    /// [`Character::set_mass_conditioning`]).
    pub mass_conditioning: Option<f32>,
    /// Pushes scheduled on it, in scene time.
    #[serde(default)]
    pub pushes: Vec<PushSection>,
}

/// One `[[character.pushes]]` entry: a push at a time of the scene (see [`Push`]).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushSection {
    /// Start (s of simulated time from the scene's start).
    pub at: f32,
    /// The body pushed (canonical part name); the pelvis by default.
    #[serde(default = "default_push_body")]
    pub body: String,
    /// Direction (degrees from the character's facing, counter-clockwise seen from above; 90
    /// is its left); 0 by default.
    #[serde(default)]
    pub direction_deg: f32,
    /// Impulse (N s).
    pub impulse_ns: f32,
    /// Duration (s); 0.2 by default, as the push test's.
    #[serde(default = "default_push_duration")]
    pub duration: f32,
}

fn default_push_body() -> String {
    "pelvis".to_owned()
}

fn default_push_duration() -> f32 {
    0.2
}

fn default_one() -> f32 {
    1.0
}

fn default_goal() -> String {
    "stand".to_owned()
}

/// A character's `pose`: a frame of one of its model's animations.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSection {
    /// The animation's name.
    pub animation: String,
    /// Time in the animation (s).
    #[serde(default)]
    pub time: f32,
}

/// One `[[character.controllers]]` entry.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// Registered name.
    pub name: String,
    /// Weight (the effective bid is weight times bid); 1 by default.
    #[serde(default = "default_weight")]
    pub weight: f32,
    /// The controller's parameters.
    #[serde(default)]
    pub params: toml::Table,
}

fn default_weight() -> f32 {
    1.0
}

fn scene_error(path: &Path, message: impl Into<String>) -> ControllerError {
    ControllerError::Scene {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// Parses a goal name.
pub fn parse_goal(name: &str) -> Result<Goal, ControllerError> {
    if let Some(clip) = name.strip_prefix("follow_animation:") {
        return Ok(Goal::FollowAnimation {
            name: clip.to_owned(),
        });
    }
    match name {
        "stand" => Ok(Goal::Stand),
        "lie_still" => Ok(Goal::LieStill),
        other => Err(ControllerError::config(format!(
            "unknown goal '{other}' (the goals are stand, lie_still, follow_animation:CLIP)"
        ))),
    }
}

/// Loads a model by name: `humanoid` for the shipped one (with its limits and properties
/// files), or a `.glb` / `.gltf` path with optional limits and properties files. Returns the
/// skinned model (for its animations) and its ragdoll.
pub fn load_model(
    model: &str,
    limits: Option<&Path>,
    properties: Option<&Path>,
) -> Result<(marionette_rig::SkinnedModel, RagdollSettings), ControllerError> {
    use marionette_rig::humanoid;
    let (path, limits, properties) = if model == "humanoid" {
        (
            humanoid::humanoid_model_path(),
            Some(humanoid::humanoid_limits_path()),
            Some(humanoid::humanoid_properties_path()),
        )
    } else {
        (
            PathBuf::from(model),
            limits.map(Path::to_path_buf),
            properties.map(Path::to_path_buf),
        )
    };
    let skinned = load_gltf(&path, &GltfOptions::default())?;
    let mut options = marionette_rig::build::BuildOptions::default();
    if let Some(p) = &properties {
        PropertiesFile::load(p)?.apply_to(&mut options);
    }
    let mut settings = marionette_rig::build::build_ragdoll(&skinned, &options)?;
    if let Some(l) = &limits {
        LimitsFile::load(l)?.apply(&mut settings)?;
    }
    Ok((skinned, settings))
}

impl SceneFile {
    /// Parses scene text; `path` names it in errors and relative paths start at its folder.
    ///
    /// ```
    /// use marionette_controllers::{ControllerRegistry, SceneFile};
    ///
    /// let text = r#"
    /// [floor]
    /// [[character]]
    /// model = "humanoid"
    /// facing_deg = 90.0
    /// "#;
    /// let scene = SceneFile::from_toml_str(text, "scene.toml".as_ref()).unwrap();
    /// let sim = scene.build(&ControllerRegistry::with_builtins()).unwrap();
    /// assert_eq!(sim.supervisor(0).unwrap().names(), ["ragdoll", "balance"]);
    /// ```
    pub fn from_toml_str(text: &str, path: &Path) -> Result<SceneFile, ControllerError> {
        let mut scene: SceneFile =
            toml::from_str(text).map_err(|e| scene_error(path, e.to_string()))?;
        scene.base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(scene)
    }

    /// Reads and parses a scene file.
    pub fn load(path: impl AsRef<Path>) -> Result<SceneFile, ControllerError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| scene_error(path, format!("cannot read: {e}")))?;
        SceneFile::from_toml_str(&text, path)
    }

    /// A scene of one character on a floor with the given controllers (for `--model`).
    pub fn single(model: &str, controllers: &[&str]) -> SceneFile {
        SceneFile {
            dt: DEFAULT_DT,
            physics: PhysicsSection::default(),
            floor: Some(FloorSection {
                height: 0.0,
                friction: default_friction(),
            }),
            scenery: Vec::new(),
            characters: vec![CharacterSection {
                name: Some("character0".to_owned()),
                model: model.to_owned(),
                limits: None,
                properties: None,
                position: [0.0, 0.0],
                facing_deg: 0.0,
                pose: None,
                goal: default_goal(),
                controllers: controllers
                    .iter()
                    .map(|&name| ControllerSection {
                        name: name.to_owned(),
                        weight: 1.0,
                        params: toml::Table::new(),
                    })
                    .collect(),
                supervisor: SupervisorConfig::default(),
                gravity_scale: 1.0,
                time_scale: 1.0,
                mass_conditioning: None,
                pushes: Vec::new(),
            }],
            base: PathBuf::new(),
        }
    }

    fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_owned()
        } else {
            self.base.join(p)
        }
    }

    /// Builds the simulation: physics settings, floor, scenery, then each character standing
    /// on the floor with its supervisor. Errors: an unknown controller or goal, a model the
    /// rig refuses, a bad shape, a duplicated controller.
    pub fn build(&self, registry: &ControllerRegistry) -> Result<Simulation, ControllerError> {
        Ok(self.build_with_models(registry)?.0)
    }

    /// Like [`build`](Self::build), and also returns each character's skinned model and
    /// ragdoll settings, in character order: what a renderer needs to draw the skinned mesh.
    ///
    /// ```
    /// use marionette_controllers::{ControllerRegistry, SceneFile};
    ///
    /// let scene = SceneFile::single("humanoid", &["ragdoll", "balance"]);
    /// let (sim, models) = scene.build_with_models(&ControllerRegistry::with_builtins()).unwrap();
    /// assert_eq!(models.len(), sim.characters.len());
    /// assert_eq!(models[0].1.skeleton.bones.len(), models[0].0.skeleton.bones.len());
    /// ```
    pub fn build_with_models(
        &self,
        registry: &ControllerRegistry,
    ) -> Result<
        (
            Simulation,
            Vec<(marionette_rig::SkinnedModel, RagdollSettings)>,
        ),
        ControllerError,
    > {
        let mut models = Vec::with_capacity(self.characters.len());
        type ModelKey = (String, Option<PathBuf>, Option<PathBuf>);
        let mut loaded: Vec<(ModelKey, (marionette_rig::SkinnedModel, RagdollSettings))> =
            Vec::new();
        let settings = self.physics.settings();
        // Refused here, where the file can be named, rather than at the first step.
        settings
            .validate()
            .map_err(|e| ControllerError::config(format!("[physics]: {e}")))?;
        let mut sim = Simulation::new(settings, self.dt)?;
        let floor_y = self.floor.as_ref().map_or(0.0, |f| f.height);
        if let Some(f) = &self.floor {
            sim.world.spawn((
                RigidBody::fixed(),
                Pose::from_translation(Vec3::new(0.0, f.height, 0.0)),
                Velocity::default(),
                Collider::new(Shape::plane(Vec3::Y)).with_friction(f.friction),
            ));
        }
        if let Some(f) = &self.floor
            && !(f.height.is_finite() && f.friction.is_finite() && f.friction >= 0.0)
        {
            return Err(ControllerError::config(format!(
                "floor: height {} and friction {} must be finite (friction >= 0)",
                f.height, f.friction
            )));
        }
        for (i, s) in self.scenery.iter().enumerate() {
            let shape = self.scenery_shape(i, s)?;
            let numbers = s.position.iter().chain(&s.rotation_deg);
            if !(numbers.copied().all(f32::is_finite)
                && s.friction.is_finite()
                && s.friction >= 0.0)
            {
                return Err(ControllerError::config(format!(
                    "scenery {i} ({}): position {:?}, rotation {:?} deg and friction {} must be \
                     finite (friction >= 0)",
                    s.shape, s.position, s.rotation_deg, s.friction
                )));
            }
            let r = s.rotation_deg.map(f32::to_radians);
            let rotation = Quat::from_euler(glam::EulerRot::ZYX, r[2], r[1], r[0]);
            sim.world.spawn((
                RigidBody::fixed(),
                Pose::new(Vec3::from_array(s.position), rotation),
                Velocity::default(),
                Collider::new(shape).with_friction(s.friction),
            ));
        }
        for (i, c) in self.characters.iter().enumerate() {
            let name = c.name.clone().unwrap_or_else(|| format!("character{i}"));
            let goal = parse_goal(&c.goal)?;
            let mut controllers = c.controllers.clone();
            if controllers.is_empty() {
                for n in ["ragdoll", "balance"] {
                    controllers.push(ControllerSection {
                        name: n.to_owned(),
                        weight: 1.0,
                        params: toml::Table::new(),
                    });
                }
            }
            // An unknown name fails before the model is loaded.
            for cs in &controllers {
                if !registry.contains(&cs.name) {
                    registry.create(&cs.name, &cs.params)?;
                }
            }
            let limits = c.limits.as_ref().map(|p| self.resolve(p));
            let properties = c.properties.as_ref().map(|p| self.resolve(p));
            let model = if c.model == "humanoid" {
                c.model.clone()
            } else {
                self.resolve(Path::new(&c.model)).display().to_string()
            };
            // Characters of the same model share one load (a crowd builds its rig once).
            let key = (model.clone(), limits.clone(), properties.clone());
            let (skinned, settings) = match loaded.iter().find(|(k, _)| *k == key) {
                Some((_, pair)) => pair.clone(),
                None => {
                    let pair = load_model(&model, limits.as_deref(), properties.as_deref())?;
                    loaded.push((key, pair.clone()));
                    pair
                }
            };
            // Build every controller before spawning anything.
            let mut built = Vec::with_capacity(controllers.len());
            let model_context = crate::registry::ModelContext {
                model: &skinned,
                settings: &settings,
            };
            for cs in &controllers {
                let controller = registry.create_for_model(&cs.name, &cs.params, model_context)?;
                built.push((controller, cs.weight));
            }
            let character = Character::spawn_standing(
                &name,
                &mut sim.world,
                &mut sim.physics,
                &settings,
                floor_y,
                Vec2::from_array(c.position),
                c.facing_deg.to_radians(),
            )?;
            if let Some(pose) = &c.pose {
                character.place_in_animation(
                    &mut sim.world,
                    &mut sim.physics,
                    &settings,
                    &skinned,
                    (&pose.animation, pose.time),
                    floor_y,
                )?;
            }
            let mut iter = built.into_iter();
            let (default, default_weight) = iter.next().ok_or_else(|| {
                ControllerError::config(format!("character '{name}' has no controller"))
            })?;
            let mut sup = Supervisor::new(character, default);
            sup.set_weight(&controllers[0].name, default_weight)?;
            for (ctrl, w) in iter {
                sup.add(ctrl, w)?;
            }
            sup.set_config(c.supervisor.clone());
            sup.set_goal(goal);
            let i = sim.add_character(sup);
            let context =
                |e: ControllerError| ControllerError::config(format!("character '{name}': {e}"));
            // Gravity before the time scale, which rescales it.
            sim.set_gravity_scale(i, c.gravity_scale).map_err(context)?;
            sim.set_time_scale(i, c.time_scale).map_err(context)?;
            sim.set_mass_conditioning(i, c.mass_conditioning)
                .map_err(context)?;
            for (k, p) in c.pushes.iter().enumerate() {
                let push = Push {
                    start: p.at,
                    body: p.body.clone(),
                    direction_deg: p.direction_deg,
                    impulse_ns: p.impulse_ns,
                    duration: p.duration,
                };
                sim.add_push(i, push)
                    .map_err(|e| context(ControllerError::config(format!("push {k}: {e}"))))?;
            }
            models.push((skinned, settings));
        }
        Ok((sim, models))
    }

    fn scenery_shape(&self, i: usize, s: &ScenerySection) -> Result<Shape, ControllerError> {
        let bad =
            |what: &str| ControllerError::config(format!("scenery {i} ({}): {what}", s.shape));
        let positive = |v: Option<f32>, what: &str| match v {
            Some(x) if x.is_finite() && x > 0.0 => Ok(x),
            _ => Err(bad(&format!("{what} must be given, finite and positive"))),
        };
        match s.shape.as_str() {
            "box" => {
                let h = s.half_extents.ok_or_else(|| bad("half_extents missing"))?;
                if !h.iter().all(|x| x.is_finite() && *x > 0.0) {
                    return Err(bad("half_extents must be finite and positive"));
                }
                Ok(Shape::cuboid(Vec3::from_array(h)))
            }
            "sphere" => Ok(Shape::sphere(positive(s.radius, "radius")?)),
            "capsule" => Ok(Shape::capsule(
                positive(s.half_height, "half_height")?,
                positive(s.radius, "radius")?,
            )),
            "mesh" => {
                let path = s.path.as_ref().ok_or_else(|| bad("path missing"))?;
                let mesh = marionette_rig::obj_loader::load_obj_static(
                    &self.resolve(path),
                    s.scale.unwrap_or(1.0),
                )?;
                Ok(Shape::TriMesh(Arc::new(mesh)))
            }
            other => Err(bad(&format!(
                "unknown shape '{other}' (box, sphere, capsule, mesh)"
            ))),
        }
    }
}
