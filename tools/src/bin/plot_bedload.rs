//! The bedload number against the Shields number from the points of a `Bedload`
//! study (`tools/studies/bedload.ron`), with Wong & Parker's (2006) law: each point's
//! means over `--from` to its end, the bar spanning its one-second means (the spread
//! of a statistically steady window). SVG and PNG, with `plotters`; the table on
//! standard output.
//!
//! ```text
//! scour study tools/studies/bedload.ron --out runs/study-bedload
//! cargo run --release -p scour-tools --bin plot_bedload -- runs/study-bedload --out docs/figures/bedload
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use plotters::coord::Shift;
use plotters::prelude::*;
use scour::series::TimeSeries;
use scour::study::wong_parker;

#[derive(Parser, Debug)]
#[command(about = "Draws q* against theta from the points of a Bedload study")]
struct Args {
    /// The study's output directory (with `point-NN/metrics.csv`).
    study: PathBuf,
    /// Start of the averages (s).
    #[arg(long, default_value_t = 4.0)]
    from: f64,
    /// Output path without extension (`.svg` and `.png` are written).
    #[arg(long, default_value = "runs/study-bedload/bedload")]
    out: PathBuf,
}

/// One point: mean θ, mean q*, and the least and largest one-second mean of q*.
struct Point {
    theta: f64,
    q: f64,
    low: f64,
    high: f64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&args.study)
        .with_context(|| format!("cannot read {}", args.study.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("metrics.csv").is_file())
        .collect();
    dirs.sort();
    anyhow::ensure!(
        !dirs.is_empty(),
        "no point-NN/metrics.csv in {}",
        args.study.display()
    );
    let mut points = Vec::new();
    println!("| point | θ | q* (mean) | q* (1-s means) | Wong & Parker | ratio |");
    println!("|---|---:|---:|---|---:|---:|");
    for dir in &dirs {
        let series = TimeSeries::read_csv(&dir.join("metrics.csv"))?;
        let theta = series
            .mean_between("shields_number", args.from, f64::INFINITY)
            .context("no rows after --from")?;
        let q = series
            .mean_between("bedload_number", args.from, f64::INFINITY)
            .context("no rows after --from")?;
        let end = series.column("time_s").last().copied().unwrap_or(0.0);
        let blocks: Vec<f64> = (args.from as usize..end.floor() as usize)
            .filter_map(|t| series.mean_between("bedload_number", t as f64, t as f64 + 0.999))
            .collect();
        let low = blocks.iter().copied().fold(q, f64::min);
        let high = blocks.iter().copied().fold(q, f64::max);
        let law = wong_parker(theta);
        println!(
            "| {} | {theta:.3} | {q:.4} | {low:.4}–{high:.4} | {law:.3} | {:.2} |",
            dir.file_name().unwrap().to_string_lossy(),
            q / law
        );
        points.push(Point {
            theta,
            q,
            low,
            high,
        });
    }
    if let Some(parent) = args.out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    let svg = args.out.with_extension("svg");
    let png = args.out.with_extension("png");
    draw(
        &SVGBackend::new(&svg, (800, 520)).into_drawing_area(),
        &points,
    )?;
    draw(
        &BitMapBackend::new(&png, (800, 520)).into_drawing_area(),
        &points,
    )?;
    eprintln!("wrote {} and {}", svg.display(), png.display());
    Ok(())
}

fn draw<B: DrawingBackend>(area: &DrawingArea<B, Shift>, points: &[Point]) -> Result<()>
where
    B::ErrorType: 'static,
{
    area.fill(&WHITE)?;
    let theta_max = points.iter().map(|p| p.theta).fold(0.4, f64::max).max(0.4) * 1.1;
    let q_max = wong_parker(theta_max).max(points.iter().map(|p| p.high).fold(0.0, f64::max));
    let mut chart = ChartBuilder::on(area)
        .caption(
            "Bedload over a mobile bed (periodic channel, 5 mm grains, R = 1.65)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..theta_max, 0.0..q_max * 1.05)?;
    chart
        .configure_mesh()
        .x_desc("Shields number θ = τ_b / (ρ R g d)")
        .y_desc("bedload number q* = q_s / √(R g d³)")
        .draw()?;
    let law: Vec<(f64, f64)> = (0..=200)
        .map(|k| {
            let theta = theta_max * k as f64 / 200.0;
            (theta, wong_parker(theta))
        })
        .collect();
    chart
        .draw_series(LineSeries::new(law, BLUE.stroke_width(2)))?
        .label("Wong & Parker (2006): 3.97 (θ − 0.0495)^1.5")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    chart.draw_series(
        points
            .iter()
            .map(|p| PathElement::new([(p.theta, p.low), (p.theta, p.high)], BLACK)),
    )?;
    chart
        .draw_series(
            points
                .iter()
                .map(|p| Circle::new((p.theta, p.q), 5, RED.filled())),
        )?
        .label("scour: mean over 4–10 s, bar: its one-second means")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, RED.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    area.present()?;
    Ok(())
}
