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
//! - `DIR/section.{png,svg}`, where the run wrote `water_surface.csv`: the flume in
//!   section at the simulated times of the experiment's 24 s, 3 min and 10 min
//!   (`--section-times`, experiment seconds), as a river engineer draws it: the walls
//!   (weir, apron, floor), the initial bed, the bed and the water surface at each
//!   time (the median over the outputs within ±0.25 s: the jet splashes), and the
//!   experiment's `z_d` and `L` at 24 s and 3 min as a box from the apron's end (the
//!   paper gives their size, not their position). Times after the run's end are left
//!   out, with a notice.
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
    /// The run's scene, for the experiment's time scale and the walls (default: the
    /// scene file that summary.json names).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Experiment times (s) of the section figure, drawn at the simulated times they
    /// stand for.
    #[arg(long, value_delimiter = ',', default_value = "24,180,600")]
    section_times: Vec<f64>,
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

/// The run's scene: `scene`, or the scene file that `run/summary.json` names.
fn run_scene(run: &Path, scene: Option<&Path>) -> Option<(PathBuf, scour::scene::Scene)> {
    let path = match scene {
        Some(path) => path.to_owned(),
        None => {
            let summary: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).ok()?)
                    .ok()?;
            PathBuf::from(summary["scene_file"].as_str()?)
        }
    };
    let scene = scour::scene::SceneSource::load(&path).ok()?.scene;
    Some((path, scene))
}

/// The time-scale factor of the run's sand (experiment time per simulated time);
/// `None`, with a notice, where there is none.
fn time_scale(scene: Option<&(PathBuf, scour::scene::Scene)>) -> Option<f64> {
    let factor =
        scene.and_then(|(_, scene)| scour::weir_experiment::scene_time_scale_factor(scene));
    if factor.is_none() {
        eprintln!(
            "notice: no scene with sand of known specific gravity{}: the experiment is drawn as lines",
            scene.map_or(String::new(), |(path, _)| format!(" ({})", path.display()))
        );
    }
    factor
}

/// The water surface of a run by output time (µs): `(x, y)` (m).
fn read_water_surface(run: &Path) -> Result<BTreeMap<u64, Vec<(f64, f64)>>> {
    let (header, rows) = read_csv(&run.join("water_surface.csv"))?;
    let (t, x, y) = (
        column(&header, "time_s")?,
        column(&header, "x_m")?,
        column(&header, "water_y_m")?,
    );
    let mut surfaces: BTreeMap<u64, Vec<(f64, f64)>> = BTreeMap::new();
    for r in &rows {
        surfaces
            .entry((r[t] * 1e6).round() as u64)
            .or_default()
            .push((r[x], r[y]));
    }
    Ok(surfaces)
}

/// Per bin (by its centre), the median water surface over the outputs within
/// `half_window_s` of `time_s`.
fn median_surface(
    surfaces: &BTreeMap<u64, Vec<(f64, f64)>>,
    time_s: f64,
    half_window_s: f64,
) -> Vec<(f64, f64)> {
    let from = ((time_s - half_window_s).max(0.0) * 1e6).round() as u64;
    let to = ((time_s + half_window_s) * 1e6).round() as u64;
    // Bins by their centre in µm, so that equal centres group exactly.
    let mut bins: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    for rows in surfaces.range(from..=to).map(|(_, r)| r) {
        for &(x, y) in rows {
            bins.entry((x * 1e6).round() as i64).or_default().push(y);
        }
    }
    bins.into_iter()
        .map(|(x, mut ys)| {
            ys.sort_by(f64::total_cmp);
            let n = ys.len();
            let median = if n % 2 == 1 {
                ys[n / 2]
            } else {
                0.5 * (ys[n / 2 - 1] + ys[n / 2])
            };
            (x as f64 * 1e-6, median)
        })
        .collect()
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
    let scene = run_scene(&args.run, args.scene.as_deref());
    let factor = time_scale(scene.as_ref());
    if let Some(k) = factor {
        println!("time scale: the experiment's t is the simulation's t / {k:.3}");
    }
    match (factor, &scene, args.run.join("water_surface.csv").exists()) {
        (Some(k), Some((_, scene)), true) => {
            let surfaces = read_water_surface(&args.run)?;
            let end = *available.last().expect("not empty") as f64 * 1e-6;
            let mut times = Vec::new();
            for &experiment in &args.section_times {
                let at = experiment / k;
                if at > end + 1e-9 {
                    eprintln!(
                        "notice: the experiment's {experiment} s is the simulation's {at:.2} s, after the run's end ({end:.2} s): not drawn"
                    );
                    continue;
                }
                let nearest = *available
                    .iter()
                    .min_by_key(|&&a| (a as i64 - (at * 1e6) as i64).abs())
                    .expect("not empty");
                times.push(SectionTime {
                    experiment_s: experiment,
                    bed: &profiles[&nearest],
                    water: median_surface(&surfaces, nearest as f64 * 1e-6, 0.25),
                    simulated_s: nearest as f64 * 1e-6,
                });
            }
            let figure = Section {
                walls: scene
                    .wall_polylines()
                    .iter()
                    .map(|w| w.iter().map(|p| (p.x, p.y)).collect())
                    .collect(),
                initial: &profiles[&available[0]],
                times,
                factor: k,
            };
            save(&figure, &args.run, "section")?;
        }
        (_, _, false) => eprintln!(
            "notice: {} has no water_surface.csv: no section figure",
            args.run.display()
        ),
        _ => {}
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

/// One time of the section figure.
struct SectionTime<'a> {
    experiment_s: f64,
    simulated_s: f64,
    bed: &'a Profile,
    water: Vec<(f64, f64)>,
}

/// The flume in section: walls, initial bed, bed and water at the chosen times, the
/// experiment's holes.
struct Section<'a> {
    walls: Vec<Vec<(f64, f64)>>,
    initial: &'a Profile,
    times: Vec<SectionTime<'a>>,
    factor: f64,
}

/// "24 s", "3 min".
fn experiment_time(seconds: f64) -> String {
    if seconds < 60.0 {
        format!("{seconds} s")
    } else {
        format!("{} min", seconds / 60.0)
    }
}

impl Figure for Section<'_> {
    fn draw<B: DrawingBackend>(&self, area: DrawingArea<B, Shift>) -> Result<()>
    where
        B::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<B::ErrorType>| anyhow::anyhow!("{e}");
        area.fill(&WHITE).map_err(e)?;
        let points = self.walls.iter().flatten();
        let (x0, x1) = points
            .clone()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.0), b.max(p.0))
            });
        let (y0, y1) = points.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
        let water_top = self
            .times
            .iter()
            .flat_map(|t| t.water.iter().map(|p| p.1))
            .fold(y0, f64::max);
        let top = water_top.min(y1) + 0.01;
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!(
                    "bed and water surface at the experiment's times (simulated t = experiment t / {:.2})",
                    self.factor
                ),
                ("sans-serif", 22),
            )
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0 - 0.01..x1 + 0.01, y0 - 0.01..top)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("x (m), from the weir's upstream face")
            .y_desc("y (m), from the apron")
            .draw()
            .map_err(e)?;
        let wall = RGBColor(90, 90, 90);
        for (k, polyline) in self.walls.iter().enumerate() {
            let series = chart
                .draw_series(LineSeries::new(polyline.clone(), wall.stroke_width(4)))
                .map_err(e)?;
            if k == 0 {
                series.label("weir, apron and floor").legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], wall.stroke_width(4))
                });
            }
        }
        chart
            .draw_series(DashedLineSeries::new(
                self.initial.iter().map(|p| (p.0, p.2)),
                6,
                4,
                BLACK.stroke_width(1),
            ))
            .map_err(e)?
            .label("initial bed")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
        // The experiment's hole from the apron's end: the sand's upstream edge.
        let apron_end = self.initial.first().map_or(0.0, |p| {
            p.0 - 0.5 * (self.initial.get(1).map_or(0.0, |q| q.0 - p.0))
        });
        let bed_level = self.initial.first().map_or(0.0, |p| p.2);
        for (k, t) in self.times.iter().enumerate() {
            let color = Palette99::pick(k).to_rgba();
            let when = experiment_time(t.experiment_s);
            chart
                .draw_series(LineSeries::new(
                    t.bed.iter().map(|p| (p.0, p.1)),
                    color.stroke_width(3),
                ))
                .map_err(e)?
                .label(format!(
                    "bed, experiment {when} (simulated {:.2} s)",
                    t.simulated_s
                ))
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], color.stroke_width(3))
                });
            chart
                .draw_series(LineSeries::new(t.water.clone(), color.stroke_width(1)))
                .map_err(e)?
                .label(format!("water surface, {when} (median over ±0.25 s)"))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
            let observed = scour::weir_experiment::OBSERVATIONS
                .iter()
                .find(|o| (o.time_s - t.experiment_s).abs() < 1e-9);
            if let Some(o) = observed {
                let (x_a, x_b) = (apron_end, apron_end + o.scour_length_m);
                let (y_a, y_b) = (bed_level - o.scour_depth_m, bed_level);
                chart
                    .draw_series(DashedLineSeries::new(
                        [(x_a, y_b), (x_a, y_a), (x_b, y_a), (x_b, y_b)],
                        4,
                        3,
                        color.stroke_width(2),
                    ))
                    .map_err(e)?
                    .label(format!(
                        "experiment {when}: z_d {:.1} cm, L {:.1} cm (from the apron's end)",
                        o.scour_depth_m * 100.0,
                        o.scour_length_m * 100.0
                    ))
                    .legend(move |(x, y)| {
                        PathElement::new(
                            [(x, y), (x + 8, y), (x + 12, y), (x + 20, y)],
                            color.stroke_width(2),
                        )
                    });
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE)
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
        area.present().map_err(e)?;
        Ok(())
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
