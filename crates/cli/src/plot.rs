//! The push test's polar plot (plotters; SVG or PNG by the file's extension): the largest
//! impulse survived per direction, the capture-point bound and 60 % of it, on rings of
//! impulse. Seen from above with the character's facing up and its left to the left.

use std::path::Path;

use marionette_controllers::PushTestReport;
use plotters::prelude::*;

pub fn check_extension(path: &Path) -> Result<(), String> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("svg") | Some("png") => Ok(()),
        _ => Err(format!(
            "--plot {}: the file must end in .svg or .png",
            path.display()
        )),
    }
}

/// Registers the bundled font once (plotters' text needs one; no system font is assumed).
pub fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        )
        .map_err(|_| "the bundled font did not load".to_owned())
    })
    .clone()
}

/// A direction (degrees from the facing, counter-clockwise seen from above) as a point on the
/// plot: the facing up, the character's left to the left.
fn at(direction_deg: f32, r: f64) -> (f64, f64) {
    let a = (direction_deg as f64).to_radians();
    (-r * a.sin(), r * a.cos())
}

/// A polar plot of one or more push-test reports (one per controller combination, with its
/// label): the first report's capture-point bound, and each report's largest impulses.
pub fn polar(reports: &[(String, PushTestReport)], path: &Path) -> Result<(), String> {
    check_extension(path)?;
    register_font()?;
    if reports.is_empty() {
        return Err("plot: no report".into());
    }
    let png = path.extension().and_then(|e| e.to_str()) == Some("png");
    if png {
        let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
        draw(reports, root).map_err(|e| format!("plot: {e}"))
    } else {
        let root = SVGBackend::new(path, (800, 800)).into_drawing_area();
        draw(reports, root).map_err(|e| format!("plot: {e}"))
    }
}

fn draw<DB: DrawingBackend>(
    reports: &[(String, PushTestReport)],
    root: DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), Box<dyn std::error::Error + 'static>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let report = &reports[0].1;
    let reach = reports
        .iter()
        .flat_map(|(_, r)| r.directions.iter())
        .map(|d| d.max_impulse_ns.max(d.bound_ns))
        .fold(10.0f32, f32::max) as f64;
    let ring = if reach > 60.0 {
        20.0
    } else if reach > 25.0 {
        10.0
    } else {
        5.0
    };
    let r_max = (reach / ring).ceil() * ring;
    let lim = r_max * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Push test: largest impulse survived (N s), {:.0} kg, push {} s at the {}",
                report.mass_kg, report.options.duration, report.options.body
            ),
            ("sans-serif", 20),
        )
        .margin(20)
        .build_cartesian_2d(-lim..lim, -lim..lim)?;
    // Rings and spokes.
    let grey = RGBColor(200, 200, 200);
    let mut r = ring;
    while r <= r_max + 1e-6 {
        let pts: Vec<(f64, f64)> = (0..=120).map(|k| at(3.0 * k as f32, r)).collect();
        chart.draw_series(LineSeries::new(pts, grey))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("{r:.0}"),
            (2.0, r + 0.5),
            ("sans-serif", 13)
                .into_font()
                .color(&RGBColor(120, 120, 120)),
        )))?;
        r += ring;
    }
    for d in &report.directions {
        chart.draw_series(LineSeries::new(
            vec![(0.0, 0.0), at(d.direction_deg, r_max)],
            grey,
        ))?;
        let (x, y) = at(d.direction_deg, r_max * 1.07);
        chart.draw_series(std::iter::once(Text::new(
            format!("{:.0}°", d.direction_deg),
            (x - lim * 0.03, y),
            ("sans-serif", 14).into_font(),
        )))?;
    }
    let closed_of =
        |report: &PushTestReport,
         f: &dyn Fn(&marionette_controllers::pushtest::DirectionResult) -> f64| {
            let mut pts: Vec<(f64, f64)> = report
                .directions
                .iter()
                .map(|d| at(d.direction_deg, f(d)))
                .collect();
            if let Some(&first) = pts.first() {
                pts.push(first);
            }
            pts
        };
    let closed = |f: &dyn Fn(&marionette_controllers::pushtest::DirectionResult) -> f64| {
        closed_of(report, f)
    };
    let bound = closed(&|d| d.bound_ns as f64);
    chart
        .draw_series(LineSeries::new(bound, BLUE.stroke_width(2)))?
        .label("bound m ω d")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    let sixty = closed(&|d| 0.6 * d.bound_ns as f64);
    chart
        .draw_series(LineSeries::new(sixty, RGBColor(120, 160, 255)))?
        .label("60 % of the bound")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(120, 160, 255)));
    let colours = [
        RED,
        RGBColor(0, 150, 0),
        RGBColor(200, 120, 0),
        MAGENTA,
        BLACK,
    ];
    for (k, (label, r)) in reports.iter().enumerate() {
        let colour = colours[k % colours.len()];
        let measured = closed_of(r, &|d| d.max_impulse_ns as f64);
        let text = if reports.len() == 1 {
            "largest impulse survived".to_owned()
        } else {
            format!("largest survived: {label}")
        };
        chart
            .draw_series(LineSeries::new(measured.clone(), colour.stroke_width(3)))?
            .label(text)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
            });
        chart.draw_series(measured.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
    }
    chart.draw_series(std::iter::once(Text::new(
        "facing up (0°), seen from above: the character's left is left",
        (-lim * 0.95, -lim * 1.0),
        ("sans-serif", 14).into_font(),
    )))?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present()?;
    Ok(())
}
