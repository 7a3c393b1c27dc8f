//! `scour study STUDY.ron`: what accuracy costs in time.
//!
//! A study names a scene, the points of a sweep — each a list of `--set` overrides
//! and, for model variants, effects to add with their parameter sections — and the
//! quantity of interest with its reference. Every point is checked before anything
//! runs (an unknown parameter path, a wrong type or a quantity the scene cannot
//! measure is refused, naming the point); then each runs as a `scour run` process,
//! several at once with `--jobs`, and the study writes into its directory:
//!
//! - `study.csv`: per point the overrides, the particle spacing, the error against the
//!   reference, wall time, particle-steps, particle-steps per second and peak memory;
//! - `study.md`: the same as a Markdown table, the observed order of convergence (the
//!   least-squares slope of `log error` against `log spacing`, over the points that
//!   differ in spacing) and, for 5 % and 2 %, the cheapest point that meets it;
//! - `error_vs_wall_time.svg` and `error_vs_spacing.svg` (with the fitted line).
//!
//! References (the quantity of interest):
//!
//! - `DamBreakFront`: the surge front `x/L` against Koshizuka & Oka (1996) at their
//!   measured times up to `T = t √(2g/L) = 3`; error = the largest relative gap;
//! - `StillTankPressure`: a pressure probe's mean after `from_s` against `ρ g (h − y)`,
//!   `h` the top of the scene's water;
//! - `SettlingVelocity`: a grain-slip probe's mean after `from_s` against the
//!   Schiller–Naumann terminal velocity of the scene's grain;
//! - `Bedload`: the mean Shields and bedload numbers after `from_s` against Wong &
//!   Parker's (2006) law at that Shields number;
//! - `WeirScour`: the scour depth and length at the end against measured values;
//!   error = the larger of the two relative gaps.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::plugin::Registry;
use crate::scene::{Probe, SceneSource};
use crate::simulation::Simulation;

mod plots;

/// The Koshizuka & Oka (1996) surge front, `(T, x/L)`, shipped with the project.
pub const KOSHIZUKA_OKA_1996: &str = include_str!("../../data/dam_break_koshizuka_oka_1996.csv");

/// A study file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Name (the default output directory is `runs/study-<name>`).
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// The scene, relative to the study file.
    pub scene: PathBuf,
    /// Overrides shared by every point.
    #[serde(default)]
    pub set: Vec<String>,
    /// End time (s) of every run, instead of the scene's.
    #[serde(default)]
    pub until_s: Option<f64>,
    /// The points of the sweep.
    pub points: Vec<StudyPoint>,
    /// The quantity of interest and its reference.
    pub quantity: Quantity,
}

/// One point of a sweep.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyPoint {
    /// Label in tables and figures.
    pub label: String,
    /// `KEY=VALUE` overrides, as `--set` takes them.
    #[serde(default)]
    pub set: Vec<String>,
    /// Effects added to the scene's (model variants).
    #[serde(default)]
    pub effects: Vec<String>,
    /// Parameter sections set in the scene's `parameters` (a variant's settings,
    /// `{"corrected_pressure_gradient": (form: "matrix")}`).
    #[serde(default)]
    pub parameters: std::collections::BTreeMap<String, ron::Value>,
}

/// The quantity of interest and its reference.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Quantity {
    /// Surge front against Koshizuka & Oka (1996).
    DamBreakFront {
        /// The `SurgeFront` probe.
        probe: String,
        /// Initial width `L` of the water column (m).
        column_width_m: f64,
    },
    /// Time-averaged pressure against `ρ g (h − y)`.
    StillTankPressure {
        /// The `Pressure` probe.
        probe: String,
        /// Start of the average (s).
        from_s: f64,
    },
    /// Time-averaged slip velocity against the Schiller–Naumann terminal velocity.
    SettlingVelocity {
        /// The `GrainSlip` probe.
        probe: String,
        /// Start of the average (s).
        from_s: f64,
    },
    /// Time-averaged Shields number and bedload number of a periodic channel
    /// (`uniform_flow_metrics`) against Wong & Parker (2006),
    /// `q* = 3.97 (θ − 0.0495)^1.5` at the measured θ.
    Bedload {
        /// Start of the average (s).
        from_s: f64,
    },
    /// Scour depth and length at the end against measurements.
    WeirScour {
        /// Measured `z_d` (m).
        depth_m: f64,
        /// Measured `L` (m).
        length_m: f64,
    },
}

/// A point made ready: its scene, checked.
struct Planned {
    /// Index in the study file (names the point's directory).
    index: usize,
    label: String,
    overrides: Vec<String>,
    source: SceneSource,
    spacing_m: f64,
}

/// The outcome of one point.
#[derive(Clone, Debug)]
pub struct PointResult {
    /// Label.
    pub label: String,
    /// Its overrides and added effects, as one text.
    pub settings: String,
    /// Particle spacing (m).
    pub spacing_m: f64,
    /// Relative error against the reference (NaN when the run did not complete).
    pub error: f64,
    /// The compared values of the quantity (empty when the run did not complete).
    pub values: Vec<f64>,
    /// Relative gap to the point of finest spacing (NaN for that point, and when the
    /// points share one spacing): the discretisation error alone, whatever the
    /// reference's own error.
    pub error_to_finest: f64,
    /// Wall time of the run's step loop (s).
    pub wall_time_s: f64,
    /// Particles × steps.
    pub particle_steps: f64,
    /// Peak resident memory of the run (bytes), where the system reports it.
    pub peak_memory_bytes: Option<u64>,
    /// `completed`, `unstable`, `interrupted` or `failed`.
    pub status: String,
}

/// Reads a study file; errors name the file, line and column.
pub fn load(path: &Path) -> Result<Study> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    ron::Options::default()
        .from_str::<Study>(&text)
        .map_err(|e| {
            anyhow::anyhow!(
                "{}:{}:{}: {}",
                path.display(),
                e.position.line,
                e.position.col,
                e.code
            )
        })
}

/// Resolves and checks every point: its scene builds, and it can measure the quantity.
fn plan(study: &Study, study_path: &Path, registry: &Registry) -> Result<Vec<Planned>> {
    if study.points.is_empty() {
        bail!("{}: the study has no points", study_path.display());
    }
    let scene_path = study_path
        .parent()
        .unwrap_or(Path::new("."))
        .join(&study.scene);
    let mut planned = Vec::new();
    for (index, point) in study.points.iter().enumerate() {
        let context = || format!("{}: point `{}`", study_path.display(), point.label);
        let mut source = SceneSource::load(&scene_path).with_context(context)?;
        let overrides: Vec<String> = study.set.iter().chain(&point.set).cloned().collect();
        source.apply_overrides(&overrides).with_context(context)?;
        source.scene.effects.extend(point.effects.iter().cloned());
        source.scene.parameters.extend(point.parameters.clone());
        if let Some(until) = study.until_s {
            source.scene.end_time_s = until;
        }
        check_quantity(&study.quantity, &source).with_context(context)?;
        let simulation = Simulation::new(source.clone(), registry).with_context(context)?;
        drop(simulation);
        planned.push(Planned {
            index,
            label: point.label.clone(),
            overrides: overrides
                .into_iter()
                .chain(point.effects.iter().map(|e| format!("+{e}")))
                .chain(point.parameters.iter().map(|(effect, section)| {
                    let section = ron::to_string(section).unwrap_or_default();
                    format!("{effect}: {section}")
                }))
                .collect(),
            spacing_m: source.scene.numerics.particle_spacing_m,
            source,
        });
    }
    Ok(planned)
}

fn check_quantity(quantity: &Quantity, source: &SceneSource) -> Result<()> {
    let scene = &source.scene;
    let has_probe = |name: &str, kind: fn(&Probe) -> bool| {
        scene.probes.iter().any(|p| p.name() == name && kind(p))
    };
    match quantity {
        Quantity::DamBreakFront { probe, .. } => {
            if !has_probe(probe, |p| matches!(p, Probe::SurgeFront { .. })) {
                bail!("DamBreakFront needs a SurgeFront probe named `{probe}` in the scene");
            }
        }
        Quantity::StillTankPressure { probe, .. } => {
            if !has_probe(probe, |p| matches!(p, Probe::Pressure { .. })) {
                bail!("StillTankPressure needs a Pressure probe named `{probe}` in the scene");
            }
            if scene.fluids.is_empty() {
                bail!("StillTankPressure needs water in the scene");
            }
        }
        Quantity::SettlingVelocity { probe, .. } => {
            if !has_probe(probe, |p| matches!(p, Probe::GrainSlip { .. })) {
                bail!("SettlingVelocity needs a GrainSlip probe named `{probe}` in the scene");
            }
        }
        Quantity::Bedload { .. } => {
            if !scene.effects.iter().any(|e| e == "uniform_flow_metrics")
                || scene.materials.sand.is_none()
            {
                bail!("Bedload needs the effect `uniform_flow_metrics` and sand");
            }
        }
        Quantity::WeirScour { .. } => {
            if !scene.effects.iter().any(|e| e == "scour_metrics") {
                bail!("WeirScour needs the effect `scour_metrics`");
            }
        }
    }
    Ok(())
}

/// The Koshizuka & Oka data, `(T, x/L)`, up to `T = 3`.
pub fn koshizuka_oka() -> Vec<(f64, f64)> {
    KOSHIZUKA_OKA_1996
        .lines()
        .filter(|l| l.starts_with(|c: char| c.is_ascii_digit()))
        .filter_map(|l| l.split_once(','))
        .filter_map(|(t, z)| Some((t.trim().parse().ok()?, z.trim().parse().ok()?)))
        .filter(|&(t, _): &(f64, f64)| t <= 3.0)
        .collect()
}

/// Wong & Parker's (2006) bedload law, `q* = 3.97 (θ − 0.0495)^1.5` (zero below the
/// threshold).
pub fn wong_parker(theta: f64) -> f64 {
    3.97 * (theta - 0.0495).max(0.0).powf(1.5)
}

/// Schiller–Naumann terminal velocity (m/s) of a grain of diameter `d` (m) and
/// specific gravity in water `r`, in water of viscosity `nu` (m²/s), under `g`
/// (m/s²): `(4/3) R g d = C_D(Re) v²`, solved by bisection.
pub fn terminal_velocity(d: f64, r: f64, nu: f64, g: f64) -> f64 {
    let cd = |re: f64| scour_systems::coupling::schiller_naumann_drag::drag_coefficient(re);
    let excess = |v: f64| 4.0 / 3.0 * r * g * d - cd(v * d / nu) * v * v;
    let (mut lo, mut hi) = (1e-9, 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if excess(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The quantity of interest of a completed run, as the values that are compared
/// (the front `x/L` at each data time; a mean pressure or slip velocity; `z_d` and
/// `L`), and the reference's values for them.
pub fn measure(
    quantity: &Quantity,
    source: &SceneSource,
    metrics: &crate::series::TimeSeries,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let scene = &source.scene;
    let g = scene.gravity_m_s2.1.abs();
    let mean_after = |probe: &str, from_s: f64| {
        metrics
            .mean_between(probe, from_s, f64::INFINITY)
            .with_context(|| format!("no rows after {from_s} s"))
    };
    let last = |name: &str| -> Result<f64> {
        metrics
            .column(name)
            .last()
            .copied()
            .with_context(|| format!("no rows of `{name}`"))
    };
    Ok(match quantity {
        Quantity::DamBreakFront {
            probe,
            column_width_m,
        } => {
            let scale = (2.0 * g / column_width_m).sqrt();
            let mut measured = Vec::new();
            let mut data = Vec::new();
            for (t, z) in koshizuka_oka() {
                let front = metrics.at_time(probe, t / scale).with_context(|| {
                    format!("the run ends before T = {t} (t = {:.4} s)", t / scale)
                })?;
                measured.push(front / column_width_m);
                data.push(z);
            }
            (measured, data)
        }
        Quantity::StillTankPressure { probe, from_s } => {
            let at = scene
                .probes
                .iter()
                .find_map(|p| match p {
                    Probe::Pressure { name, at } if name == probe => Some(*at),
                    _ => None,
                })
                .context("checked")?;
            let surface = scene
                .fluids
                .iter()
                .flat_map(|f| f.polygon.iter().map(|p| p.1))
                .fold(f64::NEG_INFINITY, f64::max);
            let exact = scene.materials.water.density_kg_m3 * g * (surface - at.1);
            (vec![mean_after(probe, *from_s)?], vec![exact])
        }
        Quantity::SettlingVelocity { probe, from_s } => {
            let sand = scene.materials.sand.as_ref().context("no sand")?;
            let exact = terminal_velocity(
                sand.diameter_m,
                sand.specific_gravity_in_water.unwrap_or(1.65),
                scene.materials.water.kinematic_viscosity_m2_s,
                g,
            );
            (vec![mean_after(probe, *from_s)?], vec![exact])
        }
        Quantity::Bedload { from_s } => {
            let theta = mean_after("shields_number", *from_s)?;
            (
                vec![theta, mean_after("bedload_number", *from_s)?],
                vec![theta, wong_parker(theta)],
            )
        }
        Quantity::WeirScour { depth_m, length_m } => (
            vec![last("scour_depth_m")?, last("scour_length_m")?],
            vec![*depth_m, *length_m],
        ),
    })
}

/// The largest relative gap between `values` and `reference`, value by value.
pub fn relative_gap(values: &[f64], reference: &[f64]) -> f64 {
    values
        .iter()
        .zip(reference)
        .map(|(v, r)| ((v - r) / r).abs())
        .fold(0.0, |worst, gap| {
            if gap.is_nan() {
                f64::NAN
            } else {
                worst.max(gap)
            }
        })
}

/// Options of a study run.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// Output directory.
    pub out_dir: PathBuf,
    /// Runs at once.
    pub jobs: usize,
    /// Threads of each run.
    pub threads: usize,
    /// The `scour` binary that runs the points.
    pub executable: PathBuf,
    /// Indices of the points to run (all when `None`); every point is checked.
    pub only: Option<Vec<usize>>,
    /// Run nothing: rewrite the tables and figures from the points' outputs already
    /// in the directory (after a change to the report, or to add a point).
    pub report_only: bool,
}

/// Runs the study in `study_path`: checks every point, runs them, writes the outputs.
pub fn run_study(
    study_path: &Path,
    registry: &Registry,
    options: &StudyOptions,
) -> Result<Vec<PointResult>> {
    let study = load(study_path)?;
    let mut planned = plan(&study, study_path, registry)?;
    if let Some(only) = &options.only {
        if let Some(&k) = only.iter().find(|&&k| k >= planned.len()) {
            bail!(
                "point {k} does not exist: the study has {} points",
                planned.len()
            );
        }
        planned.retain(|p| only.contains(&p.index));
    }
    std::fs::create_dir_all(&options.out_dir)
        .with_context(|| format!("cannot create {}", options.out_dir.display()))?;
    let dirs: Vec<PathBuf> = planned
        .iter()
        .map(|p| options.out_dir.join(format!("point-{:02}", p.index)))
        .collect();
    for (point, dir) in planned.iter().zip(&dirs) {
        if options.report_only {
            continue;
        }
        std::fs::create_dir_all(dir)?;
        let text = ron::ser::to_string_pretty(&point.source.scene, Default::default())
            .context("cannot write a point's scene")?;
        std::fs::write(dir.join("scene.ron"), text)?;
    }
    let statuses = if options.report_only {
        vec!["not run".to_owned(); dirs.len()]
    } else {
        run_processes(&dirs, options)?
    };
    let mut results = Vec::new();
    for ((point, dir), status) in planned.iter().zip(&dirs).zip(statuses) {
        let summary: Option<serde_json::Value> = std::fs::read_to_string(dir.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        let field = |name: &str| summary.as_ref().and_then(|s| s[name].as_f64());
        let status = summary
            .as_ref()
            .and_then(|s| s["status"].as_str().map(str::to_owned))
            .unwrap_or_else(|| format!("failed ({status})"));
        let values = if status == "completed" {
            let metrics = crate::series::TimeSeries::read_csv(&dir.join("metrics.csv"))?;
            let (values, reference) = measure(&study.quantity, &point.source, &metrics)
                .with_context(|| format!("point `{}`", point.label))?;
            Some((values, reference))
        } else {
            None
        };
        results.push(PointResult {
            label: point.label.clone(),
            settings: point.overrides.join(" "),
            spacing_m: point.spacing_m,
            error: values
                .as_ref()
                .map_or(f64::NAN, |(v, reference)| relative_gap(v, reference)),
            values: values.map(|(v, _)| v).unwrap_or_default(),
            error_to_finest: f64::NAN,
            wall_time_s: field("wall_time_s").unwrap_or(f64::NAN),
            particle_steps: field("particles_total").unwrap_or(f64::NAN)
                * field("steps").unwrap_or(f64::NAN),
            peak_memory_bytes: field("peak_memory_bytes").map(|b| b as u64),
            status,
        });
    }
    compare_with_finest(&mut results);
    write_csv(&options.out_dir.join("study.csv"), &results)?;
    let markdown = markdown(&study, &results);
    std::fs::write(options.out_dir.join("study.md"), &markdown)?;
    plots::plot(&options.out_dir, &study.name, &results)?;
    Ok(results)
}

/// Runs `scour run DIR/scene.ron --out DIR` for every directory, `jobs` at a time;
/// returns each exit status as text.
fn run_processes(dirs: &[PathBuf], options: &StudyOptions) -> Result<Vec<String>> {
    let mut statuses = vec![String::new(); dirs.len()];
    let mut running: Vec<(usize, Child)> = Vec::new();
    let mut next = 0;
    let started = Instant::now();
    while next < dirs.len() || !running.is_empty() {
        while running.len() < options.jobs.max(1) && next < dirs.len() {
            let dir = &dirs[next];
            let log = std::fs::File::create(dir.join("run.log"))?;
            let child = Command::new(&options.executable)
                .arg("run")
                .arg(dir.join("scene.ron"))
                .arg("--out")
                .arg(dir)
                .args(["--quiet", "--threads", &options.threads.to_string()])
                .stdout(log.try_clone()?)
                .stderr(log)
                .spawn()
                .with_context(|| format!("cannot start {}", options.executable.display()))?;
            eprintln!("study: point {next} started ({})", dir.display());
            running.push((next, child));
            next += 1;
        }
        std::thread::sleep(Duration::from_millis(20));
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].1.try_wait()? {
                let (index, _) = running.swap_remove(k);
                statuses[index] = status.to_string();
                eprintln!(
                    "study: point {index} done ({status}), {:.0} s since the start",
                    started.elapsed().as_secs_f64()
                );
            } else {
                k += 1;
            }
        }
    }
    Ok(statuses)
}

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

fn write_csv(path: &Path, results: &[PointResult]) -> Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        out,
        "label,settings,spacing_m,error,error_to_finest,wall_time_s,particle_steps,particle_steps_per_s,peak_memory_bytes,status"
    )?;
    for r in results {
        writeln!(
            out,
            "{},\"{}\",{},{},{},{},{},{},{},{}",
            r.label,
            r.settings,
            r.spacing_m,
            r.error,
            r.error_to_finest,
            r.wall_time_s,
            r.particle_steps,
            r.particle_steps / r.wall_time_s,
            r.peak_memory_bytes.map_or(String::new(), |b| b.to_string()),
            r.status
        )?;
    }
    Ok(())
}

fn markdown(study: &Study, results: &[PointResult]) -> String {
    let mut md = format!("### {}\n\n{}\n\n", study.name, study.description);
    md += "| point | settings | spacing (mm) | measured | error | to the finest | wall time (s) | particle-steps | M particle-steps/s | peak memory (MB) | status |\n";
    md += "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|\n";
    let percent = |e: f64| {
        if e.is_nan() {
            "–".to_owned()
        } else {
            format!("{:.1} %", e * 100.0)
        }
    };
    // The compared values, where there are one or two (a probe's mean, z_d and L); a
    // front history is in the figures.
    let measured = |values: &[f64]| {
        if values.is_empty() || values.len() > 2 {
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
    md
}
