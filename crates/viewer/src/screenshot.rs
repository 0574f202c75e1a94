//! The headless screenshot: simulate a model (or the shipped humanoid) under its supervisor
//! for some frames at 60 Hz, render one frame offscreen and write a PNG. Rendering reads the
//! world and changes nothing, so the same frames give the same state with or without it.

use std::path::Path;
use std::time::Instant;

use glam::{Vec2, Vec3};
use marionette_controllers::scene::load_model;
use marionette_controllers::{ControllerRegistry, SceneFile};

use crate::error::ViewerError;
use crate::render::{Camera, FrameSettings, OffscreenRenderer, write_png};

/// What a screenshot run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct ScreenshotReport {
    /// The adapter that rendered.
    pub adapter: String,
    /// Frames simulated.
    pub frames: usize,
    /// Mean simulation time per frame, supervisor and controllers included (ms).
    pub simulate_ms: f32,
    /// Time of the rendered frame, upload to read-back (ms).
    pub render_ms: f32,
    /// The controller holding the character when the frame was taken.
    pub controller: String,
}

/// Simulates `model` (`humanoid` or a `.glb` path) standing on a floor with the ragdoll and
/// balance for `frames` frames, renders the last one at `width x height` from a camera in
/// front of it and to its left, and writes `out` (PNG).
///
/// Errors: the model, the simulation, no adapter, the file.
pub fn screenshot(
    model: &str,
    frames: usize,
    width: u32,
    height: u32,
    out: &Path,
) -> Result<ScreenshotReport, ViewerError> {
    let (skinned, settings) = load_model(model, None, None)?;
    let mut sim = SceneFile::single(model, &["ragdoll", "balance"])
        .build(&ControllerRegistry::with_builtins())?;
    let renderer =
        OffscreenRenderer::new(&skinned.mesh, settings.skeleton.bones.len(), width, height)?;
    let started = Instant::now();
    for _ in 0..frames {
        sim.step()?;
    }
    let simulate_ms = started.elapsed().as_secs_f32() * 1000.0 / frames.max(1) as f32;
    let sup = sim.supervisor(0)?;
    let character = sup.character();
    let mut skinning = Vec::new();
    marionette_rig::ragdoll::skinning_matrices(
        &sim.world,
        &character.ragdoll,
        &settings,
        &mut skinning,
    )?;
    let com = sup.state().com;
    let facing = character.facing();
    let left = Vec3::Y.cross(facing);
    let target = Vec3::new(com.x, 0.85 * com.y, com.z);
    let frame = FrameSettings {
        camera: Camera {
            eye: target + facing * 3.2 + left * 1.6 + Vec3::Y * 0.35,
            target,
            fov_y: 40f32.to_radians(),
        },
        floor_y: 0.0,
        shadow_centre: Vec2::new(com.x, com.z),
        shadow_radius: 0.35,
    };
    let started = Instant::now();
    let rgba = renderer.render(&skinning, &frame)?;
    let render_ms = started.elapsed().as_secs_f32() * 1000.0;
    write_png(out, width, height, &rgba)?;
    Ok(ScreenshotReport {
        adapter: renderer.adapter().to_owned(),
        frames,
        simulate_ms,
        render_ms,
        controller: sup.active_name().to_owned(),
    })
}
