//! Figures of a weir run (PNG and SVG, with `plotters`):
//!
//! - `DIR/bed_profile.{png,svg}`: the bed surface at chosen times over the initial bed,
//!   from `DIR/bed_profile.csv`;
//! - `DIR/scour.{png,svg}`: scour depth `z_d` and length `L` against time, from
//!   `DIR/metrics.csv`, with the experiment's values (24 s: 2.8 cm / 16.0 cm; 25 s:
//!   2.3 cm / 18.5 cm; 3 min: 8.5 cm / 54.0 cm) at the simulated times they stand
//!   for: the experiment's time over the factor `k` of the run's sand
//!   ([`scour::weir_experiment`]; 6.57 for the paper's grains, so 3.65 s, 3.81 s and
//!   27.4 s). A point beyond the run's end is drawn as a horizontal line, labelled
//!   with its time. The scene is the run's (`summary.json`'s `scene_file`) unless
//!   `--scene` names another; without sand of known `R` every point is a line.
//!
//! - with `--compare OTHER_DIR` (repeatable): `DIR/bed_comparison.{png,svg}`, the last
//!   bed surface of each run over the initial bed (labels from `--labels`, else the
//!   directory names).
//!
//! ```text
//! cargo run --release -p scour-tools --bin plot_scour -- runs/weir_case1 [--times 0,1,2,5]
//! cargo run --release -p scour-tools --bin plot_scour -- runs/a --compare runs/b --labels A,B
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Parser;
use plotters::coord::Shift;
use plotters::prelude::*;

#[derive(Parser, Debug)]
#[command(about = "Plots the bed profile and the scour size of a scour run directory")]
struct Args {
    /// Run directory with metrics.csv and bed_profile.csv.
    run: PathBuf,
    /// Times (s) of the bed profiles to draw; default: five evenly spread.
    #[arg(long, value_delimiter = ',')]
    times: Vec<f64>,
    /// Other run directories whose last bed surface is drawn beside this run's.
    #[arg(long)]
    compare: Vec<PathBuf>,
    /// Labels of the compared runs, this one first.
    #[arg(long, value_delimiter = ',')]
    labels: Vec<String>,
    /// The run's scene, for the experiment's time scale (default: the scene file
    /// that summary.json names).
    #[arg(long)]
    scene: Option<PathBuf>,
}

type Profile = Vec<(f64, f64, f64)>;

/// The bed profiles of a run by time (µs): `(x, bed y, initial bed y)` (m).
fn read_profiles(run: &Path) -> Result<BTreeMap<u64, Profile>> {
    let (header, rows) = read_csv(&run.join("bed_profile.csv"))?;
    let (t, x, y, y0) = (
        column(&header, "time_s")?,
        column(&header, "x_m")?,
        column(&header, "bed_y_m")?,
        column(&header, "initial_bed_y_m")?,
    );
    let mut profiles: BTreeMap<u64, Profile> = BTreeMap::new();
    for r in &rows {
        profiles
            .entry((r[t] * 1e6).round() as u64)
            .or_default()
            .push((r[x], r[y], r[y0]));
    }
    if profiles.is_empty() {
        bail!("{}: bed_profile.csv holds no profile", run.display());
    }
    Ok(profiles)
}

/// The time-scale factor of the run's sand (experiment time per simulated time),
/// from `scene` or the scene that `run/summary.json` names; `None`, with a notice,
/// where there is none.
fn time_scale(run: &Path, scene: Option<&Path>) -> Option<f64> {
    let path = match scene {
        Some(path) => path.to_owned(),
        None => {
            let summary: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).ok()?)
                    .ok()?;
            PathBuf::from(summary["scene_file"].as_str()?)
        }
    };
    let factor = scour::scene::SceneSource::load(&path)
        .ok()
        .and_then(|source| scour::weir_experiment::scene_time_scale_factor(&source.scene));
    if factor.is_none() {
        eprintln!(
            "notice: no sand of known specific gravity in {}: the experiment is drawn as lines",
            path.display()
        );
    }
    factor
}

fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let table = scour::series::TimeSeries::read_csv(path)?;
    Ok((table.columns, table.rows))
}

fn column(header: &[String], name: &str) -> Result<usize> {
    header
        .iter()
        .position(|c| c == name)
        .with_context(|| format!("no column {name}"))
}

fn main() -> Result<()> {
    let args = Args::parse();
    let profiles = read_profiles(&args.run)?;
    let available: Vec<u64> = profiles.keys().copied().collect();
    let wanted: Vec<u64> = if args.times.is_empty() {
        (0..5)
            .map(|k| available[k * (available.len() - 1) / 4])
            .collect()
    } else {
        args.times
            .iter()
            .map(|&s| {
                *available
                    .iter()
                    .min_by_key(|&&a| (a as i64 - (s * 1e6) as i64).abs())
                    .unwrap()
            })
            .collect()
    };
    let curves: Vec<(String, &Profile)> = wanted
        .iter()
        .map(|t| (format!("t = {:.2} s", *t as f64 * 1e-6), &profiles[t]))
        .collect();
    save(&Profiles { curves }, &args.run, "bed_profile")?;
    if !args.compare.is_empty() {
        let mut runs = vec![args.run.clone()];
        runs.extend(args.compare.iter().cloned());
        let all: Vec<BTreeMap<u64, Profile>> = runs
            .iter()
            .map(|r| read_profiles(r))
            .collect::<Result<_>>()?;
        let curves: Vec<(String, &Profile)> = runs
            .iter()
            .zip(&all)
            .enumerate()
            .map(|(k, (run, profiles))| {
                let (time, last) = profiles.last_key_value().expect("not empty");
                let name = args.labels.get(k).cloned().unwrap_or_else(|| {
                    run.file_name()
                        .map_or("run".into(), |n| n.to_string_lossy().into_owned())
                });
                (format!("{name}, t = {:.1} s", *time as f64 * 1e-6), last)
            })
            .collect();
        save(&Profiles { curves }, &args.run, "bed_comparison")?;
    }
    let (header, rows) = read_csv(&args.run.join("metrics.csv"))?;
    let (t, depth, length) = (
        column(&header, "time_s")?,
        column(&header, "scour_depth_m")?,
        column(&header, "scour_length_m")?,
    );
    let series: Vec<(f64, f64, f64)> = rows.iter().map(|r| (r[t], r[depth], r[length])).collect();
    let factor = time_scale(&args.run, args.scene.as_deref());
    if let Some(k) = factor {
        println!("time scale: the experiment's t is the simulation's t / {k:.3}");
    }
    save(
        &ScourSize {
            series: &series,
            factor,
        },
        &args.run,
        "scour",
    )?;
    Ok(())
}

/// A figure drawn the same way on any plotters backend.
trait Figure {
    fn draw<B: DrawingBackend>(&self, area: DrawingArea<B, Shift>) -> Result<()>
    where
        B::ErrorType: 'static;
}

/// Writes `DIR/STEM.png` and `DIR/STEM.svg`.
fn save(figure: &impl Figure, dir: &Path, stem: &str) -> Result<()> {
    let png = dir.join(format!("{stem}.png"));
    figure.draw(BitMapBackend::new(&png, (1200, 500)).into_drawing_area())?;
    let svg = dir.join(format!("{stem}.svg"));
    figure.draw(SVGBackend::new(&svg, (1200, 500)).into_drawing_area())?;
    println!("wrote {} and {}", png.display(), svg.display());
    Ok(())
}

/// Labelled bed profiles over the initial bed (that of the first).
struct Profiles<'a> {
    curves: Vec<(String, &'a Profile)>,
}

impl Figure for Profiles<'_> {
    fn draw<B: DrawingBackend>(&self, area: DrawingArea<B, Shift>) -> Result<()>
    where
        B::ErrorType: 'static,
    {
        draw_profiles(area, &self.curves)
    }
}

/// Scour depth and length against time, and the experiment at the simulated times
/// it stands for (`factor`: experiment time per simulated time).
struct ScourSize<'a> {
    series: &'a [(f64, f64, f64)],
    factor: Option<f64>,
}

impl Figure for ScourSize<'_> {
    fn draw<B: DrawingBackend>(&self, area: DrawingArea<B, Shift>) -> Result<()>
    where
        B::ErrorType: 'static,
    {
        draw_scour(area, self.series, self.factor)
    }
}

fn draw_profiles<B: DrawingBackend>(
    area: DrawingArea<B, Shift>,
    curves: &[(String, &Profile)],
) -> Result<()>
where
    B::ErrorType: 'static,
{
    area.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let all = curves.iter().flat_map(|(_, p)| p.iter());
    let (x0, x1) = all
        .clone()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let (y0, y1) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
        (a.min(p.1.min(p.2)), b.max(p.1.max(p.2)))
    });
    let mut chart = ChartBuilder::on(&area)
        .caption(
            "bed surface (top of the bed-bound grains)",
            ("sans-serif", 24),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, (y0 - 0.005)..(y1 + 0.005))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let first = curves[0].1;
    chart
        .draw_series(LineSeries::new(
            first.iter().map(|p| (p.0, p.2)),
            BLACK.stroke_width(2),
        ))
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .label("initial bed")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
    for (k, (label, profile)) in curves.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(
                profile.iter().map(|p| (p.0, p.1)),
                color.stroke_width(2),
            ))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    area.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

fn draw_scour<B: DrawingBackend>(
    area: DrawingArea<B, Shift>,
    series: &[(f64, f64, f64)],
    factor: Option<f64>,
) -> Result<()>
where
    B::ErrorType: 'static,
{
    area.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (left, right) = area.split_horizontally(600);
    let end = series.last().map_or(1.0, |s| s.0).max(1e-3);
    for (panel, name, pick, experiment_index, top) in [
        (left, "scour depth z_d (m)", 1usize, 1usize, 0.1),
        (right, "scour length L (m)", 2, 2, 0.6),
    ] {
        let mut chart = ChartBuilder::on(&panel)
            .caption(name, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..end, 0.0..top)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .draw()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        chart
            .draw_series(LineSeries::new(
                series
                    .iter()
                    .map(|s| (s.0, if pick == 1 { s.1 } else { s.2 })),
                BLUE.stroke_width(2),
            ))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label("simulation")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE));
        for (k, observation) in scour::weir_experiment::OBSERVATIONS.iter().enumerate() {
            let value = if experiment_index == 1 {
                observation.scour_depth_m
            } else {
                observation.scour_length_m
            };
            let color = Palette99::pick(k + 3).to_rgba();
            let when = if observation.time_s < 60.0 {
                format!("{} s", observation.time_s)
            } else {
                format!("{} min", observation.time_s / 60.0)
            };
            match factor.map(|k| observation.time_s / k) {
                Some(at) if at <= end => {
                    chart
                        .draw_series([Circle::new((at, value), 6, color.filled())])
                        .map_err(|e| anyhow::anyhow!("{e}"))?
                        .label(format!("exp. {when} (at {at:.2} s)"))
                        .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
                }
                scaled => {
                    let label = match scaled {
                        Some(at) => format!("exp. {when} (at {at:.1} s, after the run)"),
                        None => format!("exp. {when}"),
                    };
                    chart
                        .draw_series(LineSeries::new(
                            [(0.0, value), (end, value)],
                            color.stroke_width(1),
                        ))
                        .map_err(|e| anyhow::anyhow!("{e}"))?
                        .label(label)
                        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
                }
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE)
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    area.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
