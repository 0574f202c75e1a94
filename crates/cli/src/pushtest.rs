//! `marionette pushtest`: for each direction, the largest impulse the character survives
//! (see `marionette_controllers::pushtest` for the protocol), with a progress bar on stderr,
//! a table or JSON on stdout and an optional polar plot.

use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};
use marionette_controllers::{ControllerRegistry, PushTestOptions, SceneFile, run_push_test};

#[derive(clap::Args)]
pub struct PushtestArgs {
    /// A model: `humanoid` (the shipped one) or a .glb / .gltf path.
    #[arg(long, default_value = "humanoid")]
    model: String,
    /// Controllers to register on the character (default: every registered one); the
    /// ragdoll is always the default (fallback) controller.
    #[arg(long, value_delimiter = ',')]
    controllers: Option<Vec<String>>,
    /// The body pushed.
    #[arg(long, default_value = "pelvis")]
    body: String,
    /// Push duration (s).
    #[arg(long, default_value_t = 0.2)]
    duration: f32,
    /// Number of directions, evenly spaced from the facing.
    #[arg(long, default_value_t = 8)]
    directions: usize,
    /// Write a polar plot here (.svg or .png).
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &PushtestArgs) -> Result<(), String> {
    let registry = ControllerRegistry::with_builtins();
    // By default every controller that needs no parameters of its own (the pose tracker
    // needs a clip).
    let mut names: Vec<String> = args.controllers.clone().unwrap_or_else(|| {
        let mut names = registry.names();
        names.retain(|n| !registry.needs_model(n));
        names
    });
    for n in &names {
        if !registry.contains(n) {
            return Err(format!(
                "unknown controller '{n}' (registered: {})",
                registry.names().join(", ")
            ));
        }
    }
    names.retain(|n| n != "ragdoll");
    names.insert(0, "ragdoll".to_owned());
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let scene = SceneFile::single(&args.model, &refs);
    let options = PushTestOptions {
        body: args.body.clone(),
        duration: args.duration,
        directions: args.directions,
        ..PushTestOptions::default()
    };
    if let Some(p) = &args.plot {
        crate::plot::check_extension(p)?;
    }
    let bar = ProgressBar::new(args.directions as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} directions  {msg}")
            .map_err(|e| e.to_string())?,
    );
    let report = run_push_test(&scene, &registry, &options, |p| {
        bar.set_position(p.direction as u64);
        bar.set_message(format!(
            "trial {} at {:.1} N s: {}",
            p.trials,
            p.impulse_ns,
            if p.survived { "survived" } else { "fell" }
        ));
    })
    .map_err(|e| e.to_string())?;
    bar.finish_and_clear();
    if let Some(p) = &args.plot {
        crate::plot::polar(&report, p)?;
        eprintln!("wrote {}", p.display());
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "mass {:.1} kg, COM {:.3} m high, omega {:.3} 1/s; push at the {} for {} s",
            report.mass_kg, report.com_height_m, report.omega, options.body, options.duration
        );
        println!("direction  max impulse  delta v    bound      of bound");
        for d in &report.directions {
            println!(
                "{:7.0} deg {:8.1} N s {:6.3} m/s {:6.1} N s {:7.0} %{}",
                d.direction_deg,
                d.max_impulse_ns,
                d.delta_v_mps,
                d.bound_ns,
                100.0 * d.fraction_of_bound,
                if d.capped { "  (search capped)" } else { "" }
            );
        }
    }
    Ok(())
}
