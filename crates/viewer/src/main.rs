//! Marionette viewer: opens a window on the shipped humanoid (or the model or scene file
//! given) standing on a floor under its supervisor, ready to be pushed.
//!
//! `marionette-viewer [MODEL_OR_SCENE]` opens the window; `--screenshot out.png [--frames N]
//! [--size WxH]` renders one frame offscreen instead (no window; works on Mesa's software
//! Vulkan).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use marionette_viewer::app::{WindowOptions, run_window};
use marionette_viewer::overlay::Overlays;
use marionette_viewer::screenshot::ScreenshotOptions;
use marionette_viewer::session::{Source, ViewerSession};

#[derive(Parser)]
#[command(name = "marionette-viewer", version, about = "Marionette viewer")]
struct Args {
    /// What to show: `humanoid` (the shipped one), a .glb / .gltf model, or a .toml scene.
    #[arg(default_value = "humanoid")]
    path: String,
    /// The same as the positional path (kept for scripts).
    #[arg(long)]
    model: Option<String>,
    /// Render one frame offscreen to this PNG file and exit (no window).
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Frames to simulate (60 Hz) before the screenshot.
    #[arg(long, default_value_t = 120)]
    frames: usize,
    /// Frames rendered for the screenshot's render-time median (the last is written).
    #[arg(long, default_value_t = 1)]
    render_frames: usize,
    /// Draw the egui panels in the screenshot, as the window shows them.
    #[arg(long)]
    panels: bool,
    /// Show the translucent collision hulls and the skeleton (window and screenshot).
    #[arg(long)]
    hulls: bool,
    /// Picture or window size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720")]
    size: String,
    /// Close the window after this many drawn frames and print the frame times.
    #[arg(long)]
    exit_after: Option<u64>,
    /// With --exit-after: resize the window half-way (checks the surface's recovery).
    #[arg(long)]
    exercise_resize: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("--size {s}: expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| format!("--size {s}: '{v}' is not a positive whole number"))
    };
    Ok((parse(w)?, parse(h)?))
}

fn main() -> ExitCode {
    let args = Args::parse();
    let (width, height) = match parse_size(&args.size) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let source = Source::from_arg(args.model.as_deref().unwrap_or(&args.path));
    if let Some(out) = &args.screenshot {
        let mut overlays = Overlays::default();
        if args.hulls {
            overlays.hull_solids = true;
            overlays.skeleton = true;
        }
        let options = ScreenshotOptions {
            frames: args.frames,
            render_frames: args.render_frames,
            size: (width, height),
            panels: args.panels,
            overlays,
        };
        return match marionette_viewer::screenshot::screenshot(source, &options, out) {
            Ok(r) => {
                println!(
                    "wrote {} ({width}x{height}) after {} frames, '{}' active; per frame (median): \
                     physics {:.2} ms, controllers {:.2} ms, render {:.1} ms over {} frames; \
                     adapter {}; state hash {:016x}",
                    out.display(),
                    r.frames,
                    r.controller,
                    r.physics_ms,
                    r.controllers_ms,
                    r.render_ms,
                    r.render_frames,
                    r.adapter,
                    r.state_hash
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let session = match ViewerSession::open(source.clone()) {
        Ok(s) => s,
        Err(e) => {
            // The window shows load errors once it runs; with nothing loaded yet, fall back
            // to the shipped humanoid so the window still opens.
            eprintln!("error: cannot load {}: {e}", source.label());
            match ViewerSession::open(Source::Model("humanoid".into())) {
                Ok(mut s) => {
                    s.report(&format!("cannot load {}: {e}", source.label()));
                    s
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::FAILURE;
                }
            }
        }
    };
    let options = WindowOptions {
        exit_after_frames: args.exit_after,
        size: Some((width, height)),
        exercise_resize: args.exercise_resize,
        hulls: args.hulls,
    };
    match run_window(session, options) {
        Ok(r) => {
            if args.exit_after.is_some() {
                println!(
                    "drew {} frames ({} simulation frames) on {}; median per frame: physics \
                     {:.2} ms, controllers {:.2} ms, render {:.2} ms; surface reconfigured {} times",
                    r.frames_drawn,
                    r.sim_frames,
                    r.adapter,
                    r.median.physics_ms,
                    r.median.controllers_ms,
                    r.median.render_ms,
                    r.reconfigurations
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
