//! The shipped humanoid: where its files are and how they are made.
//!
//! `assets/humanoid.glb` (the skinned model, made by `cargo run -p marionette-rig --example
//! make_humanoid`), `assets/humanoid.limits.toml` (joint limits from the clinical ranges of
//! motion, [`crate::limits::humanoid_limits`]) and `assets/humanoid.properties.toml` (densities,
//! friction and a 70 kg target mass, [`humanoid_properties`]). [`load_humanoid`] loads and builds
//! it in one call, which is what the viewer and the tests use by default.

use std::path::PathBuf;

use crate::build::{BuildOptions, build_ragdoll};
use crate::error::RigError;
use crate::gltf_loader::{GltfOptions, load_gltf};
use crate::limits::{LimitsFile, PropertiesFile};
use crate::settings::RagdollSettings;

/// The target mass of the shipped humanoid (kg).
pub const HUMANOID_MASS_KG: f32 = 70.0;

/// The folder of the shipped assets (the workspace's `assets/`).
pub fn assets_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

/// Path of the shipped humanoid model.
pub fn humanoid_model_path() -> PathBuf {
    assets_dir().join("humanoid.glb")
}

/// Path of the shipped humanoid's limits file.
pub fn humanoid_limits_path() -> PathBuf {
    assets_dir().join("humanoid.limits.toml")
}

/// Path of the shipped humanoid's properties file.
pub fn humanoid_properties_path() -> PathBuf {
    assets_dir().join("humanoid.properties.toml")
}

/// The shipped humanoid's body properties: the defaults (density 1000 kg/m^3, friction 0.8,
/// no restitution) scaled to a 70 kg adult.
///
/// The feet's moments of inertia are scaled by [`FOOT_INERTIA_SCALE`]: solver conditioning,
/// since a foot of 1.1 kg carries the body through contact and joint rows whose stiffness
/// follows its own inertia. Measured with the balance controller on 8 substeps: the feet of a
/// quiet stance crept 5 mm/s and twisted 2 degrees in 20 s as built, 1 mm/s with a factor 4.
///
/// The hands' moments of inertia are scaled by [`HAND_INERTIA_SCALE`] for the same reason: a
/// 0.39 kg hand pressed between the ground and the arm in a fall chattered up to the solver's
/// 100 rad/s speed bound (found by the step checks in ten seeded protective falls; with the
/// factor, and the protective fall and the blend mended, the fastest part of those falls turns
/// at 41-76 rad/s, the unprotected ones at 30-59).
pub fn humanoid_properties() -> PropertiesFile {
    let mut p = PropertiesFile::default();
    p.header.push(
        "The shipped humanoid: an adult of 1.75 m scaled to 70 kg. The feet's moments".to_owned(),
    );
    p.header.push(
        "of inertia are raised 4x (solver conditioning: a light body carrying the whole".to_owned(),
    );
    p.header.push(
        "body sinks, rocks and creeps in a sequential-impulse solver). The hands'".to_owned(),
    );
    p.header
        .push("are raised 4x too: a light hand pressed between the ground and the arm".to_owned());
    p.header
        .push("chattered up to the solver's speed bound in falls.".to_owned());
    p.target_mass_kg = Some(HUMANOID_MASS_KG);
    for foot in ["foot_l", "foot_r"] {
        let overrides = crate::build::BoneProperties {
            inertia_scale: Some(FOOT_INERTIA_SCALE),
            ..Default::default()
        };
        p.set(foot, overrides)
            .expect("a positive inertia scale is a valid override");
    }
    for hand in ["hand_l", "hand_r"] {
        let overrides = crate::build::BoneProperties {
            inertia_scale: Some(HAND_INERTIA_SCALE),
            ..Default::default()
        };
        p.set(hand, overrides)
            .expect("a positive inertia scale is a valid override");
    }
    p
}

/// The factor on the shipped humanoid's hands' moments of inertia (see
/// [`humanoid_properties`]).
pub const HAND_INERTIA_SCALE: f32 = 4.0;

/// The factor on the shipped humanoid's feet's moments of inertia (see
/// [`humanoid_properties`]).
pub const FOOT_INERTIA_SCALE: f32 = 4.0;

/// Loads the shipped humanoid and builds its ragdoll with its properties and limits files.
///
/// ```
/// let settings = marionette_rig::humanoid::load_humanoid().unwrap();
/// assert_eq!(settings.parts.len(), 19);
/// assert!((settings.total_mass() - 70.0).abs() < 0.7);
/// ```
pub fn load_humanoid() -> Result<RagdollSettings, RigError> {
    let model = load_gltf(&humanoid_model_path(), &GltfOptions::default())?;
    let properties = PropertiesFile::load(humanoid_properties_path())?;
    let mut options = BuildOptions::default();
    properties.apply_to(&mut options);
    let mut settings = build_ragdoll(&model, &options)?;
    LimitsFile::load(humanoid_limits_path())?.apply(&mut settings)?;
    Ok(settings)
}
