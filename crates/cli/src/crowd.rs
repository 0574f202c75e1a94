//! `marionette crowdplot`: the crowd benches' medians as a table and a plot.
//!
//! The figures are criterion's, read from the estimates it writes under
//! `target/criterion/crowd/<N>/new/estimates.json` (and `crowd_serial/<N>`) after
//! `cargo bench -p marionette --bench step -- crowd`; nothing is timed here.

use std::path::{Path, PathBuf};

use clap::Args;
use plotters::prelude::*;
use serde::Deserialize;

/// Arguments of `marionette crowdplot`.
#[derive(Args)]
pub struct CrowdplotArgs {
    /// Criterion's output folder.
    #[arg(long, default_value = "target/criterion")]
    criterion: PathBuf,
    /// Write the plot here (.svg or .png).
    #[arg(long)]
    plot: Option<PathBuf>,
}

#[derive(Deserialize)]
struct Estimate {
    point_estimate: f64,
}

#[derive(Deserialize)]
struct Estimates {
    median: Estimate,
}

/// One bench group's medians: (characters, median frame time in ms), by size.
fn medians(dir: &Path) -> Result<Vec<(usize, f64)>, String> {
    let mut out = Vec::new();
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(_) => return Ok(out),
    };
    for entry in entries.flatten() {
        let Some(n) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<usize>().ok())
        else {
            continue;
        };
        let path = entry.path().join("new").join("estimates.json");
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let est: Estimates =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        out.push((n, est.median.point_estimate / 1e6));
    }
    out.sort_by_key(|&(n, _)| n);
    Ok(out)
}

pub fn run(args: &CrowdplotArgs) -> Result<(), String> {
    let parallel = medians(&args.criterion.join("crowd"))?;
    if parallel.is_empty() {
        return Err(format!(
            "no crowd estimates under {}: run `cargo bench -p marionette --bench step -- crowd` first",
            args.criterion.join("crowd").display()
        ));
    }
    let serial = medians(&args.criterion.join("crowd_serial"))?;
    println!("characters  median frame  per character  real time (16.7 ms)  one thread");
    for &(n, ms) in &parallel {
        let one = serial
            .iter()
            .find(|&&(m, _)| m == n)
            .map_or("-".to_owned(), |&(_, s)| {
                format!("{s:.1} ms ({:.2}x)", s / ms)
            });
        println!(
            "{n:>10}  {ms:>9.1} ms  {:>10.3} ms  {:>19}  {one}",
            ms / n as f64,
            if ms <= 1000.0 / 60.0 { "yes" } else { "no" }
        );
    }
    if let Some(path) = &args.plot {
        crate::plot::check_extension(path)?;
        crate::plot::register_font()?;
        if path.extension().and_then(|e| e.to_str()) == Some("png") {
            let root = BitMapBackend::new(path, (800, 560)).into_drawing_area();
            draw(&parallel, &serial, root).map_err(|e| format!("plot: {e}"))?;
        } else {
            let root = SVGBackend::new(path, (800, 560)).into_drawing_area();
            draw(&parallel, &serial, root).map_err(|e| format!("plot: {e}"))?;
        }
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    parallel: &[(usize, f64)],
    serial: &[(usize, f64)],
    root: DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), Box<dyn std::error::Error + 'static>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let n_max = parallel.iter().map(|&(n, _)| n).max().unwrap_or(1) as f64 * 1.05;
    let t_max = parallel
        .iter()
        .chain(serial)
        .map(|&(_, t)| t)
        .fold(1000.0 / 60.0, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Crowd: median frame time (criterion), balancing, each pushed once a second, 12 substeps",
            ("sans-serif", 18),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n_max, 0.0..t_max)?;
    chart
        .configure_mesh()
        .x_desc("characters")
        .y_desc("ms per 60 Hz frame")
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            parallel.iter().map(|&(n, t)| (n as f64, t)),
            BLUE.stroke_width(2),
        ))?
        .label("islands in parallel (2 cores)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart.draw_series(
        parallel
            .iter()
            .map(|&(n, t)| Circle::new((n as f64, t), 4, BLUE.filled())),
    )?;
    if !serial.is_empty() {
        chart
            .draw_series(
                serial
                    .iter()
                    .map(|&(n, t)| Circle::new((n as f64, t), 5, RED.filled())),
            )?
            .label("one thread")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, RED.filled()));
    }
    let budget = 1000.0 / 60.0;
    chart
        .draw_series(LineSeries::new(
            [(0.0, budget), (n_max, budget)],
            BLACK.stroke_width(1),
        ))?
        .label("16.7 ms (real time at 60 Hz)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()?;
    Ok(())
}
