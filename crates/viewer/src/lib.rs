//! The Marionette viewer's library: the window (winit + wgpu + egui panels) on a supervised
//! simulation, the offscreen renderer and headless screenshot mode, and the shaders.
//!
//! - [`session`]: what is loaded, the fixed 60 Hz clock, pushes, messages (no window).
//! - [`ui`]: the egui panels over a session; [`camera`]: the orbit camera; [`tool`]: the
//!   push tool's geometry.
//! - [`overlay`]: the physics layer as lines (the physics crate's `DebugDraw`);
//!   [`shapes`]: hulls and scenery as triangle meshes.
//! - [`render`]: the GPU side; [`frame`]: session to frame; [`app`]: the window;
//!   [`screenshot`]: the headless picture.
#![deny(missing_docs)]

pub mod app;
pub mod camera;
pub mod egui_paint;
pub mod error;
pub mod frame;
pub mod overlay;
pub mod render;
pub mod screenshot;
pub mod session;
pub mod shaders;
pub mod shapes;
pub mod tool;
pub mod ui;

pub use error::ViewerError;
pub use glam;
