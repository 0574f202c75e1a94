//! The viewer's error type.

/// What went wrong in the viewer.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// No GPU adapter (not even a software one) was found.
    #[error(
        "no graphics adapter found: install a Vulkan or GL driver (on a machine without a GPU, \
         Mesa's software Vulkan: apt-get install mesa-vulkan-drivers)"
    )]
    NoAdapter,
    /// The adapter refused a device.
    #[error("the graphics adapter refused a device: {0}")]
    Device(String),
    /// Reading the rendered picture back failed.
    #[error("reading the frame back failed: {0}")]
    Readback(String),
    /// Writing a file failed.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// The model, scene or simulation failed.
    #[error(transparent)]
    Controllers(#[from] marionette_controllers::ControllerError),
    /// The rig failed.
    #[error(transparent)]
    Rig(#[from] marionette_rig::RigError),
    /// The window or its surface could not be made (no display, for example).
    #[error("cannot open a window: {0} (without a display, use --screenshot, or run under Xvfb)")]
    Window(String),
    /// Bad arguments.
    #[error("{0}")]
    Usage(String),
}
