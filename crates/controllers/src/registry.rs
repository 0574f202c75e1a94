//! The controller registry: names to factories, so that a crate implementing
//! [`Controller`] adds controllers without touching this one (the
//! thesis's plug-ins). Scene files and the command line name controllers; the registry
//! builds them from their parameter tables. A controller that needs the character's model
//! (the pose tracker follows one of its clips) registers with
//! [`ControllerRegistry::register_with_model`] and is built by
//! [`ControllerRegistry::create_for_model`].

use std::collections::BTreeMap;

use marionette_rig::{RagdollSettings, SkinnedModel};

use crate::balance::{BalanceController, BalanceParams};
use crate::controller::Controller;
use crate::error::ControllerError;
use crate::get_up::{GetUpController, GetUpParams};
use crate::pose_tracking::{PoseTrackingController, PoseTrackingParams};
use crate::protective::{ProtectiveFallController, ProtectiveFallParams};
use crate::ragdoll::RagdollController;
use crate::stepping::{SteppingController, SteppingParams};

/// Builds a controller from its parameters (a TOML table, empty for the defaults).
pub type Factory =
    Box<dyn Fn(&toml::Table) -> Result<Box<dyn Controller>, ControllerError> + Send + Sync>;

/// What a model-aware factory is given besides its parameters: the character's model and
/// the ragdoll settings built from it.
#[derive(Clone, Copy)]
pub struct ModelContext<'a> {
    /// The skinned model (skeleton, mesh, clips).
    pub model: &'a SkinnedModel,
    /// The ragdoll settings built from it.
    pub settings: &'a RagdollSettings,
}

/// Builds a controller from its parameters and the character's model.
pub type ModelFactory = Box<
    dyn Fn(&toml::Table, ModelContext) -> Result<Box<dyn Controller>, ControllerError>
        + Send
        + Sync,
>;

enum Entry {
    Plain(Factory),
    WithModel(ModelFactory),
}

/// Controller factories by name, in name order.
///
/// ```
/// use marionette_controllers::{ControllerRegistry, RagdollController};
///
/// let mut registry = ControllerRegistry::with_builtins();
/// registry.register("limp", |_params| Ok(Box::new(RagdollController)));
/// assert_eq!(
///     registry.names(),
///     ["balance", "get_up", "limp", "pose_tracking", "protective_fall", "ragdoll", "stepping"]
/// );
/// let balance = registry.create("balance", &toml::Table::new()).unwrap();
/// assert_eq!(balance.name(), "balance");
/// assert!(registry.create("dance", &toml::Table::new()).is_err());
/// ```
#[derive(Default)]
pub struct ControllerRegistry {
    factories: BTreeMap<String, Entry>,
}

impl ControllerRegistry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// The built-in controllers: `ragdoll`, `balance`, `stepping`, `protective_fall`, `get_up`
    /// and `pose_tracking` (model-aware).
    pub fn with_builtins() -> Self {
        let mut r = Self::new();
        r.register("ragdoll", |params| {
            if let Some(key) = params.keys().next() {
                return Err(ControllerError::config(format!(
                    "the ragdoll controller has no parameter '{key}'"
                )));
            }
            Ok(Box::new(RagdollController))
        });
        r.register("balance", |params| {
            let p: BalanceParams = params
                .clone()
                .try_into()
                .map_err(|e| ControllerError::config(format!("balance parameters: {e}")))?;
            Ok(Box::new(BalanceController::new(p)))
        });
        r.register("stepping", |params| {
            let p: SteppingParams = params
                .clone()
                .try_into()
                .map_err(|e| ControllerError::config(format!("stepping parameters: {e}")))?;
            Ok(Box::new(SteppingController::new(p)?))
        });
        r.register("protective_fall", |params| {
            let p: ProtectiveFallParams = params
                .clone()
                .try_into()
                .map_err(|e| ControllerError::config(format!("protective_fall parameters: {e}")))?;
            Ok(Box::new(ProtectiveFallController::new(p)?))
        });
        r.register("get_up", |params| {
            let p: GetUpParams = params
                .clone()
                .try_into()
                .map_err(|e| ControllerError::config(format!("get_up parameters: {e}")))?;
            Ok(Box::new(GetUpController::new(p)?))
        });
        r.register_with_model("pose_tracking", |params, m| {
            let p: PoseTrackingParams = params
                .clone()
                .try_into()
                .map_err(|e| ControllerError::config(format!("pose_tracking parameters: {e}")))?;
            Ok(Box::new(PoseTrackingController::new(
                m.model, m.settings, p,
            )?))
        });
        r
    }

    /// Registers (or replaces) a factory under `name`.
    pub fn register(
        &mut self,
        name: &str,
        factory: impl Fn(&toml::Table) -> Result<Box<dyn Controller>, ControllerError>
        + Send
        + Sync
        + 'static,
    ) {
        self.factories
            .insert(name.to_owned(), Entry::Plain(Box::new(factory)));
    }

    /// Registers (or replaces) a factory under `name` that needs the character's model.
    pub fn register_with_model(
        &mut self,
        name: &str,
        factory: impl Fn(&toml::Table, ModelContext) -> Result<Box<dyn Controller>, ControllerError>
        + Send
        + Sync
        + 'static,
    ) {
        self.factories
            .insert(name.to_owned(), Entry::WithModel(Box::new(factory)));
    }

    /// Whether the controller `name` needs the character's model to be built.
    pub fn needs_model(&self, name: &str) -> bool {
        matches!(self.factories.get(name), Some(Entry::WithModel(_)))
    }

    /// The registered names, sorted.
    pub fn names(&self) -> Vec<String> {
        self.factories.keys().cloned().collect()
    }

    /// Whether `name` is registered.
    pub fn contains(&self, name: &str) -> bool {
        self.factories.contains_key(name)
    }

    /// Builds the controller `name` with `params`. Errors: an unknown name
    /// ([`ControllerError::UnknownController`]), parameters the factory refuses, a
    /// controller that needs the model (use [`Self::create_for_model`]).
    pub fn create(
        &self,
        name: &str,
        params: &toml::Table,
    ) -> Result<Box<dyn Controller>, ControllerError> {
        match self.entry(name)? {
            Entry::Plain(f) => f(params),
            Entry::WithModel(_) => Err(ControllerError::config(format!(
                "the controller '{name}' needs the character's model: build it with \
                 create_for_model"
            ))),
        }
    }

    /// Builds the controller `name` with `params` for a character of `model`. Errors: as
    /// [`Self::create`], and what a model-aware factory refuses (a clip the model lacks).
    pub fn create_for_model(
        &self,
        name: &str,
        params: &toml::Table,
        model: ModelContext,
    ) -> Result<Box<dyn Controller>, ControllerError> {
        match self.entry(name)? {
            Entry::Plain(f) => f(params),
            Entry::WithModel(f) => f(params, model),
        }
    }

    fn entry(&self, name: &str) -> Result<&Entry, ControllerError> {
        self.factories
            .get(name)
            .ok_or_else(|| ControllerError::UnknownController {
                name: name.to_owned(),
                known: self.names().join(", "),
            })
    }
}
