//! The study's report: gaps to the finest point, the observed order of convergence,
//! the cheapest point within a tolerance, and `study.csv` and `study.md`.

use std::io::Write as _;
use std::path::Path;

use anyhow::Result;

use super::{PointResult, Study, relative_gap};

/// Sets every point's gap to the completed point of finest spacing (when the
/// spacings differ).
pub fn compare_with_finest(results: &mut [PointResult]) {
    let finest = results
        .iter()
        .filter(|r| !r.values.is_empty())
        .min_by(|a, b| a.spacing_m.total_cmp(&b.spacing_m))
        .map(|r| (r.spacing_m, r.values.clone()));
    let Some((spacing, values)) = finest else {
        return;
    };
    for r in results.iter_mut().filter(|r| !r.values.is_empty()) {
        if r.spacing_m > spacing {
            r.error_to_finest = relative_gap(&r.values, &values);
        }
    }
}

/// Observed order of convergence: the least-squares slope of `ln error` against
/// `ln spacing` over the completed points (`error` picks the error: against the
/// reference, or to the finest point), with the constant of `error = C h^order`;
/// `None` with fewer than two spacings.
pub fn convergence_order(
    results: &[PointResult],
    error: fn(&PointResult) -> f64,
) -> Option<(f64, f64)> {
    let points: Vec<(f64, f64)> = results
        .iter()
        .map(|r| (r.spacing_m, error(r)))
        .filter(|&(_, e)| e.is_finite() && e > 0.0)
        .map(|(h, e)| (h.ln(), e.ln()))
        .collect();
    let n = points.len() as f64;
    let mean_x = points.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_y = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    if points.len() < 2 || sxx < 1e-12 {
        return None;
    }
    let sxy: f64 = points.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    let order = sxy / sxx;
    // ln error = ln C + order ln spacing.
    Some((order, (mean_y - order * mean_x).exp()))
}

/// The cheapest completed point (by wall time) whose error is at most `tolerance`.
pub fn cheapest_within(results: &[PointResult], tolerance: f64) -> Option<&PointResult> {
    results
        .iter()
        .filter(|r| r.error <= tolerance)
        .min_by(|a, b| a.wall_time_s.total_cmp(&b.wall_time_s))
}

/// `text` as one CSV field (RFC 4180): as it is, or in quotes with its quotes doubled
/// where it holds a comma, a quote or a line break (a label such as
/// `S = 0.02, mu_r 0`).
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        quoted(text)
    } else {
        text.to_owned()
    }
}

/// `text` in quotes, its quotes doubled: the settings, always quoted (they hold the
/// JSON of parameter sections).
fn quoted(text: &str) -> String {
    format!("\"{}\"", text.replace('"', "\"\""))
}

pub(super) fn write_csv(path: &Path, results: &[PointResult]) -> Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        out,
        "label,settings,spacing_m,error,error_to_finest,wall_time_s,particle_steps,particle_steps_per_s,peak_memory_bytes,measured,status"
    )?;
    for r in results {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{}",
            csv_field(&r.label),
            quoted(&r.settings),
            r.spacing_m,
            r.error,
            r.error_to_finest,
            r.wall_time_s,
            r.particle_steps,
            r.particle_steps / r.wall_time_s,
            r.peak_memory_bytes.map_or(String::new(), |b| b.to_string()),
            // Shortest round-trip decimals: equal texts are equal numbers.
            r.values
                .iter()
                .map(f64::to_string)
                .collect::<Vec<_>>()
                .join(";"),
            r.status
        )?;
    }
    Ok(())
}

pub(super) fn markdown(study: &Study, results: &[PointResult]) -> String {
    let mut md = format!("### {}\n\n{}\n\n", study.name, study.description);
    if let super::Quantity::WeirScour { .. } = study.quantity {
        md += "Measured: z_d (m), L (m), the tailwater depth (m, mean over the last 0.5 s; NaN without a tail gate), the largest scour depth at the apron's end (m).\n\n";
    }
    if let super::Quantity::RoughWallLaws {
        roughness_diameters,
        ..
    } = study.quantity
    {
        md += &format!(
            "Measured: θ; U against Keulegan's law; the least and the largest ratio of the velocity profile to the log law over the upper 80 % of the depth (k_s = {roughness_diameters} d, κ = 0.41); not in the error: the walls' force on the water and the coupling's force on the grains (bed-bound and released), each over τ_b.\n\n"
        );
    }
    md += "| point | settings | spacing (mm) | measured | error | to the finest | wall time (s) | particle-steps | M particle-steps/s | peak memory (MB) | status |\n";
    md += "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|\n";
    let percent = |e: f64| {
        if e.is_nan() {
            "–".to_owned()
        } else {
            format!("{:.1} %", e * 100.0)
        }
    };
    // The compared values, where there are up to six (a probe's mean; z_d, L, the
    // tailwater and the scour at the apron's end; the rough-wall ratios); a front
    // history is in the figures.
    let measured = |values: &[f64]| {
        if values.is_empty() || values.len() > 6 {
            return "–".to_owned();
        }
        let text: Vec<String> = values
            .iter()
            .map(|v| {
                if v.abs() >= 100.0 {
                    format!("{v:.1}")
                } else {
                    format!("{v:.4}")
                }
            })
            .collect();
        text.join(", ")
    };
    for r in results {
        let settings = if r.settings.is_empty() {
            "(the scene as written)".to_owned()
        } else {
            format!("`{}`", r.settings)
        };
        md += &format!(
            "| {} | {} | {:.2} | {} | {} | {} | {:.1} | {:.3e} | {:.2} | {} | {} |\n",
            r.label,
            settings,
            r.spacing_m * 1e3,
            measured(&r.values),
            percent(r.error),
            percent(r.error_to_finest),
            r.wall_time_s,
            r.particle_steps,
            r.particle_steps / r.wall_time_s / 1e6,
            r.peak_memory_bytes
                .map_or("–".into(), |b| format!("{:.0}", b as f64 / 1e6)),
            r.status
        );
    }
    md += "\n";
    for (against, error) in [
        ("the reference", (|r| r.error) as fn(&PointResult) -> f64),
        ("the finest point (self-convergence)", |r| r.error_to_finest),
    ] {
        md += &match convergence_order(results, error) {
            Some((order, _)) => {
                format!("Observed order of convergence against {against}: {order:.2}.\n")
            }
            None => format!(
                "Observed order of convergence against {against}: – (fewer than two spacings).\n"
            ),
        };
    }
    for tolerance in [0.05, 0.02] {
        md += &match cheapest_within(results, tolerance) {
            Some(r) => format!(
                "Cheapest within {:.0} %: {} ({:.1} %, {:.1} s).\n",
                tolerance * 100.0,
                r.label,
                r.error * 100.0,
                r.wall_time_s
            ),
            None => format!(
                "Cheapest within {:.0} %: none of these points.\n",
                tolerance * 100.0
            ),
        };
    }
    let missing: Vec<String> = results
        .iter()
        .filter(|r| r.status != "completed")
        .map(|r| format!("- `{}` ({}): {}\n", r.label, r.directory, r.status))
        .collect();
    if !missing.is_empty() {
        md += &format!(
            "\nPoints without a result ({} of {}):\n\n{}",
            missing.len(),
            results.len(),
            missing.concat()
        );
    }
    md += &super::destruction_limit::markdown(study, results);
    md += &super::sensitivity::markdown(study, results);
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A label with a comma and settings with the JSON of a parameter section stay
    /// one field each (RFC 4180: quoted, quotes doubled).
    #[test]
    fn labels_and_settings_are_single_csv_fields() {
        assert_eq!(csv_field("S = 0.02"), "S = 0.02");
        assert_eq!(csv_field("S = 0.02, mu_r 0"), "\"S = 0.02, mu_r 0\"");
        assert_eq!(
            quoted(r#"rolling_resistance: {"coefficient":0.0}"#),
            r#""rolling_resistance: {""coefficient"":0.0}""#
        );
        assert_eq!(quoted("a=1 b=2"), "\"a=1 b=2\"");
    }
}
