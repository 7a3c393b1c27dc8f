//! The bedload number against the Shields number from the points of `Bedload`
//! studies (`tools/studies/bedload.ron`), with Wong & Parker's (2006) law: each
//! point's means over `--from` to its end, the bar spanning its one-second means (the
//! spread of a statistically steady window). Several studies, or the groups of one
//! (points whose labels end alike after a comma, `S = 0.02, mu_r 0`), are drawn as
//! series of their own, on a logarithmic q* axis; a point without transport sits on
//! the axis's floor as an open marker. SVG and PNG, with `plotters`; the table on
//! standard output.
//!
//! ```text
//! scour study tools/studies/bedload.ron --out runs/study-bedload
//! cargo run --release -p scour-tools --bin plot_bedload -- runs/study-bedload=default --out docs/figures/bedload
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use plotters::coord::Shift;
use plotters::prelude::*;
use scour::series::TimeSeries;
use scour::study::wong_parker;

#[derive(Parser, Debug)]
#[command(about = "Draws q* against theta from the points of Bedload studies")]
struct Args {
    /// Study output directories (with `point-NN/metrics.csv`), each `DIR` or
    /// `DIR=NAME` (the series' name; default the directory's).
    #[arg(required = true)]
    studies: Vec<String>,
    /// Start of the averages (s): that of the bedload studies, once the flow is
    /// steady.
    #[arg(long, default_value_t = 10.0)]
    from: f64,
    /// Output path without extension (`.svg` and `.png` are written).
    #[arg(long, default_value = "runs/study-bedload/bedload")]
    out: PathBuf,
}

/// One point: mean θ, mean q*, and the least and largest one-second mean of q*.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Point {
    theta: f64,
    q: f64,
    low: f64,
    high: f64,
}

/// The floor of the q* axis, a tenth of the onset.
const Q_FLOOR: f64 = 1e-4;

/// The bedload number taken as the onset of transport.
const ONSET: f64 = 1e-3;

fn main() -> Result<()> {
    let args = Args::parse();
    let mut series: Vec<(String, Vec<Point>)> = Vec::new();
    println!("| series | point | θ | q* (mean) | q* (1-s means) | Wong & Parker | ratio |");
    println!("|---|---|---:|---:|---|---:|---:|");
    for study in &args.studies {
        let (dir, name) = match study.split_once('=') {
            Some((dir, name)) => (PathBuf::from(dir), name.to_owned()),
            None => {
                let dir = PathBuf::from(study);
                let name = dir.file_name().map_or(study.clone(), |n| {
                    n.to_string_lossy().trim_start_matches("study-").to_owned()
                });
                (dir, name)
            }
        };
        for (label, point) in read_study(&dir, args.from)? {
            let group = match label.split_once(", ") {
                Some((_, rest)) => format!("{name}, {rest}"),
                None => name.clone(),
            };
            let law = wong_parker(point.theta);
            println!(
                "| {group} | {label} | {:.3} | {:.4} | {:.4}–{:.4} | {law:.3} | {:.2} |",
                point.theta,
                point.q,
                point.low,
                point.high,
                point.q / law
            );
            match series.iter_mut().find(|(g, _)| *g == group) {
                Some((_, points)) => points.push(point),
                None => series.push((group, vec![point])),
            }
        }
    }
    if let Some(parent) = args.out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    let svg = args.out.with_extension("svg");
    let png = args.out.with_extension("png");
    draw(
        &SVGBackend::new(&svg, (800, 560)).into_drawing_area(),
        &series,
    )?;
    draw(
        &BitMapBackend::new(&png, (800, 560)).into_drawing_area(),
        &series,
    )?;
    eprintln!("wrote {} and {}", svg.display(), png.display());
    Ok(())
}

/// The points of one study directory, in their order, with the labels of its
/// `study.csv` where it has one (else the directories' names).
fn read_study(study: &std::path::Path, from: f64) -> Result<Vec<(String, Point)>> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(study)
        .with_context(|| format!("cannot read {}", study.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("metrics.csv").is_file())
        .collect();
    dirs.sort();
    anyhow::ensure!(
        !dirs.is_empty(),
        "no point-NN/metrics.csv in {}",
        study.display()
    );
    let labels = std::fs::read_to_string(study.join("study.csv"))
        .map(|csv| csv.lines().skip(1).map(first_field).collect::<Vec<_>>())
        .unwrap_or_default();
    let mut points = Vec::new();
    for (k, dir) in dirs.iter().enumerate() {
        let series = TimeSeries::read_csv(&dir.join("metrics.csv"))?;
        let label = labels.get(k).cloned().unwrap_or_else(|| {
            dir.file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned())
        });
        // A run that stopped before the window (an unstable one) has no point: said,
        // and left out, so that the rest are still drawn.
        let end = series.column("time_s").last().copied().unwrap_or(0.0);
        if end < from {
            eprintln!(
                "{} ({label}) ends at {end} s, before --from {from} s: left out",
                dir.display()
            );
            continue;
        }
        points.push((
            label,
            point_of(&series, from).with_context(|| dir.display().to_string())?,
        ));
    }
    Ok(points)
}

/// The first field of a CSV row (RFC 4180: quoted with its quotes doubled, or bare).
fn first_field(row: &str) -> String {
    match row.strip_prefix('"') {
        Some(rest) => {
            let mut field = String::new();
            let mut chars = rest.chars().peekable();
            while let Some(c) = chars.next() {
                if c == '"' {
                    if chars.peek() == Some(&'"') {
                        field.push('"');
                        chars.next();
                    } else {
                        break;
                    }
                } else {
                    field.push(c);
                }
            }
            field
        }
        None => row.split(',').next().unwrap_or("").to_owned(),
    }
}

/// Mean θ and q* from `from` (s) to the end, and the range of q*'s one-second means.
fn point_of(series: &TimeSeries, from: f64) -> Result<Point> {
    let theta = series
        .mean_between("shields_number", from, f64::INFINITY)
        .context("no rows after --from")?;
    let q = series
        .mean_between("bedload_number", from, f64::INFINITY)
        .context("no rows after --from")?;
    let end = series.column("time_s").last().copied().unwrap_or(0.0);
    let blocks: Vec<f64> = (from as usize..end.floor() as usize)
        .filter_map(|t| series.mean_between("bedload_number", t as f64, t as f64 + 0.999))
        .collect();
    Ok(Point {
        theta,
        q,
        low: blocks.iter().copied().fold(q, f64::min),
        high: blocks.iter().copied().fold(q, f64::max),
    })
}

fn draw<B: DrawingBackend>(
    area: &DrawingArea<B, Shift>,
    series: &[(String, Vec<Point>)],
) -> Result<()>
where
    B::ErrorType: 'static,
{
    area.fill(&WHITE)?;
    let all = || series.iter().flat_map(|(_, points)| points.iter());
    let theta_max = all().map(|p| p.theta).fold(0.4, f64::max) * 1.1;
    let q_max = wong_parker(theta_max).max(all().map(|p| p.high).fold(0.0, f64::max)) * 2.0;
    let mut chart = ChartBuilder::on(area)
        .caption(
            "Bedload over a mobile bed (periodic channel, 5 mm grains, R = 1.65)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..theta_max, (Q_FLOOR..q_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("Shields number θ = τ_b / (ρ R g d)")
        .y_desc("bedload number q* = q_s / √(R g d³)")
        .y_label_formatter(&|q| format!("{q:.0e}"))
        .draw()?;
    let law: Vec<(f64, f64)> = (0..=400)
        .map(|k| {
            let theta = theta_max * k as f64 / 400.0;
            (theta, wong_parker(theta))
        })
        .filter(|&(_, q)| q > Q_FLOOR)
        .collect();
    chart
        .draw_series(LineSeries::new(law.clone(), BLUE.stroke_width(2)))?
        .label("Wong & Parker (2006): 3.97 (θ − 0.0495)^1.5")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    let band = |factor: f64| {
        law.iter()
            .map(move |&(t, q)| (t, q * factor))
            .filter(|&(_, q)| q > Q_FLOOR)
    };
    chart
        .draw_series(LineSeries::new(band(0.5), BLUE.mix(0.4)))?
        .label("a factor 2 either side")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.mix(0.4)));
    chart.draw_series(LineSeries::new(band(2.0), BLUE.mix(0.4)))?;
    chart
        .draw_series(LineSeries::new(
            [(0.0, ONSET), (theta_max, ONSET)],
            BLACK.mix(0.5),
        ))?
        .label("onset, q* = 1e-3 (open markers: below 1e-4)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.5)));
    let colours = [RED, BLACK, GREEN, MAGENTA, CYAN];
    for (k, (name, points)) in series.iter().enumerate() {
        let colour = colours[k % colours.len()];
        let floor = |q: f64| q.max(Q_FLOOR);
        chart.draw_series(points.iter().map(|p| {
            PathElement::new([(p.theta, floor(p.low)), (p.theta, floor(p.high))], colour)
        }))?;
        chart
            .draw_series(points.iter().map(|p| {
                let style = if p.q > Q_FLOOR {
                    colour.filled()
                } else {
                    colour.stroke_width(2)
                };
                Circle::new((p.theta, floor(p.q)), 5, style)
            }))?
            .label(name.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    area.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_field_of_a_row_is_read_quoted_or_bare() {
        assert_eq!(first_field("S = 0.02,\"a\",1"), "S = 0.02");
        assert_eq!(
            first_field("\"S = 0.02, mu_r 0\",\"a\",1"),
            "S = 0.02, mu_r 0"
        );
        assert_eq!(first_field("\"say \"\"hi\"\", x\",1"), "say \"hi\", x");
    }
}
