//! `marionette soak`: a long run of pushed, falling and re-stood characters
//! (`marionette_controllers::soak`), with the process's resident memory at the start and the
//! end, a progress bar on stderr and the report on stdout.

use indicatif::{ProgressBar, ProgressStyle};
use marionette_controllers::soak::{SoakOptions, run_soak};

#[derive(clap::Args)]
pub struct SoakArgs {
    /// Simulated minutes.
    #[arg(long, default_value_t = 1.0)]
    minutes: f32,
    /// Characters (on a 2 m grid).
    #[arg(long, default_value_t = 1)]
    characters: usize,
    /// Seed of the pushes.
    #[arg(long, default_value_t = 42)]
    seed: u64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// The process's resident set now and at its peak (kB), from /proc (`None` elsewhere).
fn rss_kb() -> Option<(u64, u64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))?
            .split_whitespace()
            .nth(1)?
            .parse::<u64>()
            .ok()
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

pub fn run(args: &SoakArgs) -> Result<(), String> {
    let options = SoakOptions {
        seconds: 60.0 * args.minutes,
        characters: args.characters,
        seed: args.seed,
        ..SoakOptions::default()
    };
    let bar = ProgressBar::new(options.seconds.ceil() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} s simulated  {elapsed_precise}")
            .map_err(|e| e.to_string())?,
    );
    // Resident memory once the first 10 s have sized the buffers.
    let mut early = None;
    let started = std::time::Instant::now();
    let report = run_soak(&options, |t| {
        bar.set_position(t as u64);
        if early.is_none() && t >= 10.0 {
            early = rss_kb();
        }
    })
    .map_err(|e| e.to_string())?;
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let end = rss_kb();
    if args.json {
        let v = serde_json::json!({
            "options": options,
            "report": report,
            "rss_kb_at_10s": early.map(|r| r.0),
            "rss_kb_at_end": end.map(|r| r.0),
            "peak_rss_kb": end.map(|r| r.1),
            "wall_s": wall,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    println!(
        "{} characters, {:.0} s simulated ({} frames) in {:.0} s: {} pushes, {} falls taken by \
         protective_fall, {} stand-ups ({} balanced within 1 s); no non-finite state, no body \
         escaped",
        options.characters,
        options.seconds,
        report.frames,
        wall,
        report.pushes,
        report.protected_falls,
        report.stand_ups,
        report.stand_ups_balanced
    );
    println!(
        "physics buffers {} -> {} B (peak {} manifolds of {} B)",
        report.buffer_bytes.0,
        report.buffer_bytes.1,
        report.peak_manifolds,
        report.bytes_per_manifold
    );
    if let (Some((rss_early, _)), Some((rss_end, peak))) = (early, end) {
        println!("resident memory {rss_early} kB at 10 s, {rss_end} kB at the end, peak {peak} kB");
    }
    Ok(())
}
