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
    /// Print the report as JSON (a list of `{controllers, report}` for several combinations).
    #[arg(long)]
    json: bool,
    /// Another controller combination to test, comma separated (repeatable): the reports
    /// come side by side, in a table with a column per combination and one plot.
    #[arg(long = "combination")]
    combinations: Vec<String>,
    /// Keep scanning up until the trials have failed over this many N s in a row: for sets whose
    /// survival is not monotonic in the impulse (stepping).
    #[arg(long, default_value_t = 0.0)]
    scan_past: f32,
}

pub fn run(args: &PushtestArgs) -> Result<(), String> {
    let registry = ControllerRegistry::with_builtins();
    // Each combination is a controller set; --controllers is one, each --combination another.
    let mut combinations: Vec<Vec<String>> = args
        .combinations
        .iter()
        .map(|c| c.split(',').map(|n| n.trim().to_owned()).collect())
        .collect();
    if combinations.is_empty() || args.controllers.is_some() {
        // By default every controller that needs no parameters of its own (the pose tracker
        // needs a clip).
        combinations.insert(
            0,
            args.controllers.clone().unwrap_or_else(|| {
                let mut names = registry.names();
                names.retain(|n| !registry.needs_model(n));
                names
            }),
        );
    }
    for names in &mut combinations {
        for n in names.iter() {
            if !registry.contains(n) {
                return Err(format!(
                    "unknown controller '{n}' (registered: {})",
                    registry.names().join(", ")
                ));
            }
        }
        names.retain(|n| n != "ragdoll");
        names.insert(0, "ragdoll".to_owned());
    }
    let options = PushTestOptions {
        body: args.body.clone(),
        duration: args.duration,
        directions: args.directions,
        scan_past_ns: args.scan_past,
        ..PushTestOptions::default()
    };
    if let Some(p) = &args.plot {
        crate::plot::check_extension(p)?;
    }
    let mut reports = Vec::with_capacity(combinations.len());
    for names in &combinations {
        let label = names[1..].join("+");
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let scene = SceneFile::single(&args.model, &refs);
        let bar = ProgressBar::new(args.directions as u64);
        bar.set_style(
            ProgressStyle::with_template("{bar:30} {pos}/{len} directions  {msg}")
                .map_err(|e| e.to_string())?,
        );
        let report = run_push_test(&scene, &registry, &options, |p| {
            bar.set_position(p.direction as u64);
            bar.set_message(format!(
                "{label}: trial {} at {:.1} N s: {}",
                p.trials,
                p.impulse_ns,
                if p.survived { "survived" } else { "fell" }
            ));
        })
        .map_err(|e| e.to_string())?;
        bar.finish_and_clear();
        reports.push((label, report));
    }
    if let Some(p) = &args.plot {
        crate::plot::polar(&reports, p)?;
        eprintln!("wrote {}", p.display());
    }
    if args.json {
        let out: Vec<serde_json::Value> = reports
            .iter()
            .map(|(label, r)| serde_json::json!({ "controllers": label, "report": r }))
            .collect();
        // One combination prints its report as before; several print a list.
        let text = if out.len() == 1 {
            serde_json::to_string_pretty(&reports[0].1)
        } else {
            serde_json::to_string_pretty(&out)
        };
        println!("{}", text.map_err(|e| e.to_string())?);
        return Ok(());
    }
    let first = &reports[0].1;
    println!(
        "mass {:.1} kg, COM {:.3} m high, omega {:.3} 1/s; push at the {} for {} s",
        first.mass_kg, first.com_height_m, first.omega, options.body, options.duration
    );
    if reports.len() == 1 {
        println!("direction  max impulse  delta v    bound      of bound");
        for d in &first.directions {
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
    } else {
        // Largest impulse survived (N s) per direction and combination.
        let mut header = format!("{:>9}  {:>8}", "direction", "bound");
        for (label, _) in &reports {
            header.push_str(&format!("  {label:>17}"));
        }
        println!("{header}");
        for (k, d) in first.directions.iter().enumerate() {
            let mut line = format!("{:5.0} deg  {:6.1} N s", d.direction_deg, d.bound_ns);
            for (_, r) in &reports {
                let rd = &r.directions[k];
                line.push_str(&format!(
                    "  {:12.1} N s{}",
                    rd.max_impulse_ns,
                    if rd.capped { "+" } else { " " }
                ));
            }
            println!("{line}");
        }
        println!("(N s: largest impulse survived; + : the search was capped)");
    }
    Ok(())
}
