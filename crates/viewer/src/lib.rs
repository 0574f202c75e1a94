//! The Marionette viewer's library: offscreen rendering of a supervised character with wgpu
//! (GPU skinning in WGSL, a floor with a grid and a blob shadow), the headless screenshot
//! mode, and the shaders. The window with its egui panels is not built yet (see
//! `ARCHITECTURE.md`).
#![deny(missing_docs)]

pub mod error;
pub mod render;
pub mod screenshot;
pub mod shaders;

pub use error::ViewerError;
