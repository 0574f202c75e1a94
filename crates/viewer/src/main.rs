//! Marionette viewer. The window with its egui panels is not built yet (see the viewer
//! issue); until then this binary runs the shipped humanoid headless under its supervisor
//! (ragdoll and balance), pushes it at 3 s and at 6 s, and prints each second what holds it
//! and how high its centre of mass is. `--screenshot out.png [--frames N] [--model M]
//! [--size WxH]` renders a frame offscreen (GPU skinning, works on Mesa's software Vulkan).

use std::path::PathBuf;

use clap::Parser;
use marionette_controllers::{ControllerRegistry, Push, SceneFile};

#[derive(Parser)]
#[command(name = "marionette-viewer", version, about = "Marionette viewer")]
struct Args {
    /// Render one frame offscreen to this PNG file and exit.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Frames to simulate (60 Hz) before the screenshot.
    #[arg(long, default_value_t = 120)]
    frames: usize,
    /// The model: `humanoid` (the shipped one) or a .glb / .gltf path.
    #[arg(long, default_value = "humanoid")]
    model: String,
    /// Picture size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720")]
    size: String,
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

fn main() {
    let args = Args::parse();
    if let Some(out) = &args.screenshot {
        let (width, height) = match parse_size(&args.size) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
        };
        match marionette_viewer::screenshot::screenshot(
            &args.model,
            args.frames,
            width,
            height,
            out,
        ) {
            Ok(r) => {
                println!(
                    "wrote {} ({width}x{height}) after {} frames on '{}': simulate {:.2} ms/frame, render {:.1} ms, adapter {}",
                    out.display(),
                    r.frames,
                    r.controller,
                    r.simulate_ms,
                    r.render_ms,
                    r.adapter
                );
                return;
            }
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        }
    }
    headless_run();
}

fn headless_run() {
    println!(
        "Marionette viewer: the window is not built yet (viewer issue); running the shipped \
         humanoid headless with its supervisor."
    );
    let registry = ControllerRegistry::with_builtins();
    let mut sim = match SceneFile::single("humanoid", &["ragdoll", "balance"]).build(&registry) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("cannot build the scene: {e}");
            std::process::exit(1);
        }
    };
    let pushes = [
        ("3.0:pelvis:0:15:0.2", "a 15 N s push from behind"),
        ("6.0:pelvis:90:60:0.2", "a 60 N s push from its right"),
    ];
    for (push, what) in pushes {
        let push: Push = match push.parse() {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        println!("at {:.0} s: {what}", push.start);
        if let Err(e) = sim.add_push(0, push) {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
    for second in 1..=9 {
        if let Err(e) = sim.run_for(1.0) {
            eprintln!("step failed: {e}");
            std::process::exit(1);
        }
        let Ok(sup) = sim.supervisor(0) else {
            std::process::exit(1);
        };
        let s = sup.state();
        println!(
            "t = {second} s  {:8}  COM {:.3} m high, {:.3} m/s",
            sup.active_name(),
            s.com.y,
            s.com_velocity.length()
        );
    }
    let Ok(sup) = sim.supervisor(0) else {
        std::process::exit(1);
    };
    for r in &sup.timeline().switches {
        println!(
            "switch at {:.3} s: {} -> {} ({:?})",
            r.time, r.previous, r.winner, r.reason
        );
    }
}
