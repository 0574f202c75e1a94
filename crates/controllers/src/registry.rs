//! The controller registry: names to factories, so that a crate implementing
//! [`Controller`] adds controllers without touching this one (the
//! thesis's plug-ins). Scene files and the command line name controllers; the registry
//! builds them from their parameter tables.

use std::collections::BTreeMap;

use crate::balance::{BalanceController, BalanceParams};
use crate::controller::Controller;
use crate::error::ControllerError;
use crate::ragdoll::RagdollController;

/// Builds a controller from its parameters (a TOML table, empty for the defaults).
pub type Factory =
    Box<dyn Fn(&toml::Table) -> Result<Box<dyn Controller>, ControllerError> + Send + Sync>;

/// Controller factories by name, in name order.
///
/// ```
/// use marionette_controllers::{ControllerRegistry, RagdollController};
///
/// let mut registry = ControllerRegistry::with_builtins();
/// registry.register("limp", |_params| Ok(Box::new(RagdollController)));
/// assert_eq!(registry.names(), ["balance", "limp", "ragdoll"]);
/// let balance = registry.create("balance", &toml::Table::new()).unwrap();
/// assert_eq!(balance.name(), "balance");
/// assert!(registry.create("dance", &toml::Table::new()).is_err());
/// ```
#[derive(Default)]
pub struct ControllerRegistry {
    factories: BTreeMap<String, Factory>,
}

impl ControllerRegistry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// The built-in controllers: `ragdoll` and `balance`.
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
        self.factories.insert(name.to_owned(), Box::new(factory));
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
    /// ([`ControllerError::UnknownController`]), parameters the factory refuses.
    pub fn create(
        &self,
        name: &str,
        params: &toml::Table,
    ) -> Result<Box<dyn Controller>, ControllerError> {
        let f = self
            .factories
            .get(name)
            .ok_or_else(|| ControllerError::UnknownController {
                name: name.to_owned(),
                known: self.names().join(", "),
            })?;
        f(params)
    }
}
