//! The pile of an angle-of-repose scene, drawn with its fitted flanks (SVG and PNG,
//! with `plotters`): runs the scene to its end, then draws every grain, the surface
//! points of each flank in the 20–80 % band and the least-squares lines whose angles
//! the `ReposeAngle` probe reports ([`scour_systems::repose`]).
//!
//! ```text
//! cargo run --release -p scour-tools --bin plot_repose -- scenes/angle_of_repose.ron --out docs/figures/angle_of_repose
//! cargo run --release -p scour-tools --bin plot_repose -- scenes/angle_of_repose.ron \
//!     --set parameters.rolling_resistance.coefficient=0 --out runs/repose_free
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use plotters::coord::Shift;
use plotters::prelude::*;
use scour::prelude::*;
use scour_systems::dem::DemState;
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::Vector;
use scour_systems::repose::{Flank, flanks};

#[derive(Parser, Debug)]
#[command(about = "Runs an angle-of-repose scene and draws the pile with its fitted flanks")]
struct Args {
    /// The scene.
    scene: PathBuf,
    /// Scene overrides, as `scour run --set`.
    #[arg(long = "set")]
    overrides: Vec<String>,
    /// Output path without extension (`.svg` and `.png` are written).
    #[arg(long, default_value = "runs/angle_of_repose/pile")]
    out: PathBuf,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let mut source = SceneSource::load(&args.scene)?;
    source.apply_overrides(&args.overrides)?;
    let end = source.scene.end_time_s;
    let mut simulation = Simulation::new(source, &Registry::with_builtin_effects())?;
    let series = scour::series::simulate(&mut simulation, end);
    if let Some(diagnosis) = simulation.instability() {
        anyhow::bail!("the run went unstable: {diagnosis:?}");
    }
    let world = simulation.world();
    let dem = world.resource::<DemState>();
    let particles = world.resource::<ParticleBuffers>();
    let grains = dem.grain_positions(particles);
    let diameter = dem.properties.diameter;
    let (left, right) = flanks(&grains, diameter);
    let angle = series.column("repose_angle_deg").last().copied();
    let title = format!(
        "{} grains: left flank {}, right flank {}, angle of repose {}",
        grains.len(),
        degrees(left.as_ref().map(Flank::angle_deg)),
        degrees(right.as_ref().map(Flank::angle_deg)),
        degrees(angle),
    );
    println!("{title}");
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let svg = args.out.with_extension("svg");
    let png = args.out.with_extension("png");
    draw(
        &SVGBackend::new(&svg, (1200, 420)).into_drawing_area(),
        &grains,
        diameter,
        [&left, &right],
        &title,
    )?;
    draw(
        &BitMapBackend::new(&png, (1200, 420)).into_drawing_area(),
        &grains,
        diameter,
        [&left, &right],
        &title,
    )?;
    println!("wrote {} and {}", svg.display(), png.display());
    Ok(())
}

fn degrees(angle: Option<f64>) -> String {
    angle
        .filter(|a| a.is_finite())
        .map_or("–".into(), |a| format!("{a:.1}°"))
}

fn draw<B: DrawingBackend>(
    area: &DrawingArea<B, Shift>,
    grains: &[Vector],
    diameter: f64,
    fitted: [&Option<Flank>; 2],
    title: &str,
) -> Result<()>
where
    B::ErrorType: 'static,
{
    area.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (x_lo, x_hi) = grains
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.x), hi.max(p.x))
        });
    let y_hi = grains.iter().map(|p| p.y).fold(0.0, f64::max);
    let (x_lo, x_hi) = (x_lo - 2.0 * diameter, x_hi + 2.0 * diameter);
    // Equal scales on both axes, so that the angles look what they are.
    let width = x_hi - x_lo;
    let height = (width * 420.0 / 1200.0).max(y_hi + 2.0 * diameter);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(x_lo * 100.0..x_hi * 100.0, 0.0..height * 100.0)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("x (cm)")
        .y_desc("y (cm)")
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let radius_px = (0.5 * diameter / width * 1100.0).max(1.0) as i32;
    chart
        .draw_series(grains.iter().map(|p| {
            Circle::new(
                (p.x * 100.0, p.y * 100.0),
                radius_px,
                RGBColor(194, 160, 96).filled(),
            )
        }))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    for flank in fitted.into_iter().flatten() {
        chart
            .draw_series(
                flank
                    .points
                    .iter()
                    .map(|p| Circle::new((p.x * 100.0, p.y * 100.0), radius_px, BLUE.filled())),
            )
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let (a, b) = (
            flank.points.first().map_or(0.0, |p| p.x),
            flank.points.last().map_or(0.0, |p| p.x),
        );
        let y = |x: f64| (flank.intercept + flank.slope * x) * 100.0;
        chart
            .draw_series(LineSeries::new(
                [(a * 100.0, y(a)), (b * 100.0, y(b))],
                RED.stroke_width(3),
            ))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label(format!("{:.1}°", flank.angle_deg()));
    }
    area.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
