//! The headless screenshot: load a model or scene, simulate some frames at 60 Hz under the
//! supervisors, render one frame offscreen exactly as the window would draw it (same camera
//! placement, overlays and meshes) and write a PNG. Rendering reads the world and changes
//! nothing, so the same frames give the same state with or without it.

use std::path::Path;
use std::time::Instant;

use crate::egui_paint::EguiPainter;
use crate::error::ViewerError;
use crate::frame::SceneMeshes;
use crate::render::{OffscreenRenderer, write_png};
use crate::session::{Source, ViewerSession};
use crate::ui::ViewState;

/// What a screenshot run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct ScreenshotReport {
    /// The adapter that rendered.
    pub adapter: String,
    /// Frames simulated.
    pub frames: usize,
    /// Median physics time per frame (ms).
    pub physics_ms: f32,
    /// Median supervisor and controller time per frame (ms).
    pub controllers_ms: f32,
    /// Median time to render a frame, upload to read-back (ms), over `render_frames`.
    pub render_ms: f32,
    /// Frames rendered (the last one is written).
    pub render_frames: usize,
    /// The controller holding the first character when the frame was taken.
    pub controller: String,
    /// The state hash of the world when the frame was taken
    /// ([`marionette_physics::state_hash`]).
    pub state_hash: u64,
}

/// What a screenshot shows.
#[derive(Clone, Debug, PartialEq)]
pub struct ScreenshotOptions {
    /// Frames to simulate (60 Hz).
    pub frames: usize,
    /// Frames rendered at the end (at least one; the last is written), for a render-time
    /// median.
    pub render_frames: usize,
    /// Picture size (pixels).
    pub size: (u32, u32),
    /// Draw the egui panels as the window does.
    pub panels: bool,
    /// The physics layer.
    pub overlays: crate::overlay::Overlays,
}

impl Default for ScreenshotOptions {
    fn default() -> Self {
        ScreenshotOptions {
            frames: 120,
            render_frames: 1,
            size: (1280, 720),
            panels: false,
            overlays: crate::overlay::Overlays::default(),
        }
    }
}

/// Loads `source`, simulates the frames, renders the last `render_frames` of them with the
/// window's default camera (and its panels if asked), and writes the last picture to `out`.
///
/// Errors: the model or scene, the simulation, no adapter, the file.
pub fn screenshot(
    source: Source,
    options: &ScreenshotOptions,
    out: &Path,
) -> Result<ScreenshotReport, ViewerError> {
    let (frames, render_frames) = (options.frames, options.render_frames);
    let (width, height) = options.size;
    let mut session = ViewerSession::open(source)?;
    let mut renderer = OffscreenRenderer::empty(width, height)?;
    let mut meshes = {
        let (gpu, scene) = renderer.scene_mut();
        SceneMeshes::upload(gpu, scene, &session)?
    };
    let mut view = ViewState::new(&session);
    view.overlays = options.overlays;
    let egui_ctx = egui::Context::default();
    let mut painter = options
        .panels
        .then(|| EguiPainter::new(renderer.gpu(), crate::render::OFFSCREEN_FORMAT));
    // egui animates panels opening: run it over the last frames before the picture.
    const UI_FRAMES: usize = 15;
    let mut ui_output = None;
    let render_frames = render_frames.clamp(1, frames.max(1));
    let mut physics = Vec::with_capacity(frames);
    let mut controllers = Vec::with_capacity(frames);
    let mut render = Vec::with_capacity(render_frames);
    let mut rgba = Vec::new();
    for f in 0..frames.max(1) {
        if f < frames {
            if !session.step_once() {
                let m = session.message.clone().map(|m| m.text).unwrap_or_default();
                return Err(ViewerError::Usage(format!("the simulation stopped: {m}")));
            }
            let t = session.sim.last_timing();
            physics.push(t.physics * 1000.0);
            controllers.push(t.controllers * 1000.0);
        }
        if let Some(p) = view.follow_point(&session) {
            view.camera.follow_point(p, session.sim.dt);
        }
        let last = frames.max(1);
        if painter.is_some() {
            // The timeline plot shows every frame's bids, as in the window.
            view.sample_bids(&mut session);
        }
        if painter.is_some() && f + UI_FRAMES >= last {
            let input = egui::RawInput {
                screen_rect: Some(egui::Rect::from_min_size(
                    egui::Pos2::ZERO,
                    egui::vec2(width as f32, height as f32),
                )),
                time: Some(f64::from(session.sim.time)),
                predicted_dt: session.sim.dt,
                ..Default::default()
            };
            let output =
                egui_ctx.run_ui(input, |ui| crate::ui::panels(ui, &mut session, &mut view));
            // Older outputs' texture changes must reach the painter too: merge them.
            match &mut ui_output {
                None => ui_output = Some(output),
                Some(prev) => {
                    let mut merged: egui::FullOutput = output;
                    let mut older = std::mem::take(prev);
                    older
                        .textures_delta
                        .append(std::mem::take(&mut merged.textures_delta));
                    merged.textures_delta = std::mem::take(&mut older.textures_delta);
                    *prev = merged;
                }
            }
        }
        if f + render_frames >= last {
            let started = Instant::now();
            let frame = meshes.frame(&session, &view)?;
            rgba = match (&mut painter, ui_output.take()) {
                (Some(p), Some(output)) => {
                    renderer.render_frame_with(&frame, |gpu, encoder, target| {
                        let extra =
                            p.paint(gpu, &egui_ctx, output, encoder, target, [width, height]);
                        gpu.queue.submit(extra);
                    })?
                }
                _ => renderer.render_frame(&frame)?,
            };
            render.push(started.elapsed().as_secs_f32() * 1000.0);
        }
    }
    write_png(out, width, height, &rgba)?;
    let sup = session.sim.supervisor(0)?;
    Ok(ScreenshotReport {
        adapter: renderer.adapter().to_owned(),
        frames,
        physics_ms: median(&mut physics),
        controllers_ms: median(&mut controllers),
        render_ms: median(&mut render),
        render_frames: render.len(),
        controller: sup.active_name().to_owned(),
        state_hash: marionette_physics::state_hash(&session.sim.world),
    })
}

fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}
