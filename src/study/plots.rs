//! Figures of a study: error against wall time, and error against particle spacing
//! with the fitted line of the observed order (both log–log), as SVG.

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::prelude::*;

use super::{PointResult, convergence_order};

/// Range of `values` widened by a factor on each side (for a log axis).
fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return 1e-3..1.0;
    }
    lo / 1.5..hi * 1.5
}

/// Writes `error_vs_wall_time.svg` and `error_vs_spacing.svg` (with the gaps to the
/// finest point and both fitted lines) into `directory`.
pub fn plot(directory: &Path, name: &str, results: &[PointResult]) -> Result<()> {
    let done: Vec<&PointResult> = results
        .iter()
        .filter(|r| r.error.is_finite() && r.error > 0.0)
        .collect();
    let errors = log_range(
        done.iter()
            .flat_map(|r| [r.error * 100.0, r.error_to_finest * 100.0]),
    );
    for (file, x_desc, x_of) in [
        (
            "error_vs_wall_time.svg",
            "wall time (s)",
            (|r: &PointResult| r.wall_time_s) as fn(&PointResult) -> f64,
        ),
        ("error_vs_spacing.svg", "particle spacing (mm)", |r| {
            r.spacing_m * 1e3
        }),
    ] {
        let path = directory.join(file);
        let area = SVGBackend::new(&path, (800, 560)).into_drawing_area();
        area.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let xs = log_range(done.iter().map(|r| x_of(r)));
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!("{name}: error against {x_desc}"),
                ("sans-serif", 22),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xs.clone().log_scale(), errors.clone().log_scale())
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("error (%)")
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series(
                done.iter()
                    .map(|r| Circle::new((x_of(r), r.error * 100.0), 5, BLUE.filled())),
            )
            .map_err(|e| anyhow!("{e}"))?
            .label("points")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLUE.filled()));
        chart
            .draw_series(done.iter().map(|r| {
                Text::new(
                    r.label.clone(),
                    (x_of(r), r.error * 100.0),
                    ("sans-serif", 14),
                )
            }))
            .map_err(|e| anyhow!("{e}"))?;
        if file == "error_vs_spacing.svg" {
            chart
                .draw_series(done.iter().filter(|r| r.error_to_finest > 0.0).map(|r| {
                    TriangleMarker::new((x_of(r), r.error_to_finest * 100.0), 6, GREEN.filled())
                }))
                .map_err(|e| anyhow!("{e}"))?
                .label("gap to the finest point")
                .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, GREEN.filled()));
            for (error, color, what) in [
                ((|r| r.error) as fn(&PointResult) -> f64, RED, "reference"),
                (|r| r.error_to_finest, GREEN, "finest"),
            ] {
                let Some((order, constant)) = convergence_order(results, error) else {
                    continue;
                };
                // error = C h^order, h in m; the axis is in mm.
                let line = (0..=40).map(|k| {
                    let h_mm = xs.start * (xs.end / xs.start).powf(k as f64 / 40.0);
                    (h_mm, constant * (h_mm * 1e-3).powf(order) * 100.0)
                });
                chart
                    .draw_series(LineSeries::new(line, color.stroke_width(2)))
                    .map_err(|e| anyhow!("{e}"))?
                    .label(format!("fit against the {what}: order {order:.2}"))
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE)
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        area.present().map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}
