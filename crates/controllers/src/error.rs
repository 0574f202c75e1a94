//! The crate's error type: every public failure of a controller, the supervisor, a scene file
//! or the push test is a [`ControllerError`].

use marionette_physics::PhysicsError;
use marionette_rig::RigError;

/// What went wrong.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// A controller tried to write a value that is not finite (NaN or infinite).
    #[error("controller '{controller}' wrote a non-finite {what}; nothing was written")]
    NonFinite {
        /// The controller.
        controller: String,
        /// What it wrote (e.g. "joint torque on 'shin_l'").
        what: String,
    },
    /// A joint or part index outside the character.
    #[error(
        "controller '{controller}': {what} index {index} is out of range (the character has {len})"
    )]
    OutOfRange {
        /// The controller.
        controller: String,
        /// "joint" or "part".
        what: &'static str,
        /// The index given.
        index: usize,
        /// How many there are.
        len: usize,
    },
    /// A name that is not registered.
    #[error("unknown controller '{name}' (registered: {known})")]
    UnknownController {
        /// The name asked for.
        name: String,
        /// The registered names, comma separated.
        known: String,
    },
    /// The character lacks a bone a controller or command needs.
    #[error("the character has no body named '{0}'")]
    MissingBody(String),
    /// A controller's parameters or a supervisor setting is invalid.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// A scene file could not be read or parsed.
    #[error("scene '{path}': {message}")]
    Scene {
        /// The file (or a description of where the text came from).
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The rig refused the model.
    #[error(transparent)]
    Rig(#[from] RigError),
    /// The physics engine refused the world.
    #[error(transparent)]
    Physics(#[from] PhysicsError),
    /// The check after a physics step ([`marionette_physics::StepChecks`]) tripped on one of a
    /// character's bodies: the physics error, with the character and part it belongs to.
    #[error("character '{character}', part '{part}': {source}")]
    BodyCheck {
        /// The character's name.
        character: String,
        /// The part (bone) name.
        part: String,
        /// The physics crate's report (a [`PhysicsError::StepCheck`]).
        source: PhysicsError,
    },
    /// An entity of the character is gone from the world.
    #[error("an entity of the character is missing from the world: {0}")]
    MissingEntity(String),
}

impl ControllerError {
    /// An [`ControllerError::InvalidConfig`] from anything printable.
    pub fn config(message: impl Into<String>) -> Self {
        ControllerError::InvalidConfig(message.into())
    }
}

/// Checks a controller's numeric parameters: every `positive` one finite and > 0, every
/// `non_negative` one finite and >= 0; the first that is not names itself and `what`.
pub(crate) fn check_params(
    what: &str,
    positive: &[(&str, f32)],
    non_negative: &[(&str, f32)],
) -> Result<(), ControllerError> {
    let bad = |name: &str, v: f32, rule: &str| {
        Err(ControllerError::config(format!(
            "{what}: {name} = {v} must be finite and {rule}"
        )))
    };
    for &(name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return bad(name, v, "positive");
        }
    }
    for &(name, v) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return bad(name, v, ">= 0");
        }
    }
    Ok(())
}
