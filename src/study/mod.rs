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
//! - `RoughWallLaws`: a periodic channel's mean depth-averaged velocity against
//!   Keulegan's (1938) resistance law and its velocity profile against the rough-wall
//!   log law over the upper 80 % of the depth; error = the largest relative gap;
//! - `WeirScour`: the scour depth and length at the end against measured values;
//!   error = the larger of the two relative gaps.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::plugin::Registry;
use crate::scene::SceneSource;
use crate::simulation::Simulation;

mod destruction_limit;
mod local;
mod plots;
mod quantity;
mod report;
pub mod sensitivity;
pub mod slurm;

use quantity::check_quantity;
pub use quantity::{
    KARMAN, KOSHIZUKA_OKA_1996, keulegan_velocity, koshizuka_oka, measure, profile_against_log_law,
    relative_gap, rough_wall_log_law, terminal_velocity, wong_parker,
};
pub use report::{cheapest_within, compare_with_finest, convergence_order};
use report::{markdown, write_csv};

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
    #[serde(default)]
    pub points: Vec<StudyPoint>,
    /// Axes whose product adds points after `points`: every combination of their
    /// values, the last axis varying fastest (`[Axis(path: "inflow.unit_discharge_m2_s",
    /// values: [0.01, 0.012]), Axis(path: "tailgate.crest_height_m", values: [0.02,
    /// 0.03])]`: four points). With two axes and `WeirScour`, the report draws the
    /// destruction-limit chart.
    #[serde(default)]
    pub matrix: Vec<Axis>,
    /// The quantity of interest and its reference.
    pub quantity: Quantity,
    /// A one-at-a-time sensitivity study: the report adds the tornado chart
    /// ([`sensitivity`]).
    #[serde(default)]
    pub sensitivity: Option<Sensitivity>,
}

/// The reference runs of a one-at-a-time sensitivity study, by their labels: the
/// other points name the `parameter` they vary.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensitivity {
    /// The run at the scene's values.
    pub baseline: String,
    /// Runs that differ from it at round-off only: their spread is the chaotic flow's,
    /// against which a parameter's effect is read.
    #[serde(default)]
    pub ensemble: Vec<String>,
}

/// One axis of a matrix: a scene parameter and its values.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// The dotted path of the parameter, as `--set` takes it.
    pub path: String,
    /// Its values.
    pub values: Vec<f64>,
    /// Name in labels and figures (default: the path's last component).
    #[serde(default)]
    pub label: Option<String>,
}

impl Axis {
    /// The axis' name in labels and figures.
    pub fn name(&self) -> &str {
        self.label
            .as_deref()
            .unwrap_or_else(|| self.path.rsplit('.').next().unwrap_or(&self.path))
    }
}

impl Study {
    /// Every point: the listed ones, then the matrix' product, each with its
    /// coordinates on the matrix' axes (empty for a listed point).
    pub fn all_points(&self) -> Vec<(StudyPoint, Vec<f64>)> {
        let mut points: Vec<(StudyPoint, Vec<f64>)> = self
            .points
            .iter()
            .map(|p| (p.clone(), Vec::new()))
            .collect();
        if self.matrix.is_empty() {
            return points;
        }
        let count: usize = self.matrix.iter().map(|a| a.values.len()).product();
        for k in 0..count {
            // Mixed radix, the last axis fastest.
            let mut rest = k;
            let mut coordinates = vec![0.0; self.matrix.len()];
            for (a, axis) in self.matrix.iter().enumerate().rev() {
                coordinates[a] = axis.values[rest % axis.values.len()];
                rest /= axis.values.len();
            }
            points.push((
                StudyPoint {
                    label: self
                        .matrix
                        .iter()
                        .zip(&coordinates)
                        .map(|(axis, v)| format!("{}={v}", axis.name()))
                        .collect::<Vec<_>>()
                        .join(" "),
                    set: self
                        .matrix
                        .iter()
                        .zip(&coordinates)
                        .map(|(axis, v)| format!("{}={v}", axis.path))
                        .collect(),
                    effects: Vec::new(),
                    without_effects: Vec::new(),
                    parameters: Default::default(),
                    parameter: None,
                },
                coordinates,
            ));
        }
        points
    }
}

/// One point of a sweep.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyPoint {
    /// Label in tables and figures.
    pub label: String,
    /// In a sensitivity study, the parameter that this point varies (its bar in the
    /// tornado chart).
    #[serde(default)]
    pub parameter: Option<String>,
    /// `KEY=VALUE` overrides, as `--set` takes them.
    #[serde(default)]
    pub set: Vec<String>,
    /// Effects added to the scene's (model variants).
    #[serde(default)]
    pub effects: Vec<String>,
    /// Effects taken out of the scene's, with their parameter sections (an ablation:
    /// the same run without a model); each must be one of the scene's.
    #[serde(default)]
    pub without_effects: Vec<String>,
    /// Parameter sections set in the scene's `parameters` (a variant's settings,
    /// `{"corrected_pressure_gradient": (form: "matrix")}`).
    #[serde(default)]
    pub parameters: std::collections::BTreeMap<String, ron::Value>,
}

fn default_roughness_diameters() -> f64 {
    2.5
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
    /// The rough-wall laws of uniform open-channel flow (`uniform_flow_metrics`): the
    /// mean depth-averaged velocity after `from_s` against Keulegan's (1938)
    /// `U = u* (6.25 + 5.75 log10(h/k_s))`, and the run's time-averaged velocity profile
    /// (`velocity_profile.csv`, averaged from the scene's `averaging_from_s`) against
    /// `u = (u*/κ) ln(30 y/k_s)`, κ = 0.41, over the upper 80 % of the depth; `u*` from
    /// the mean `bed_shear_stress_pa`, `k_s` = `roughness_diameters` grain diameters.
    /// Also reported, not compared: the walls' force on the water and the coupling's
    /// force on the grains, each over `τ_b`.
    RoughWallLaws {
        /// Start of the average (s).
        from_s: f64,
        /// `k_s` in grain diameters (2–3 for a bed of packed grains).
        #[serde(default = "default_roughness_diameters")]
        roughness_diameters: f64,
    },
    /// Scour depth `z_d` and length `L` at the end, against measurements where given;
    /// also reported: the tailwater depth (the mean over the last half second, where
    /// the scene has a `tailgate`) and the largest scour depth at the apron's end
    /// (`apron_scour_depth_m`).
    WeirScour {
        /// Measured `z_d` (m).
        #[serde(default)]
        depth_m: Option<f64>,
        /// Measured `L` (m).
        #[serde(default)]
        length_m: Option<f64>,
        /// The scour depth at the apron's end at which it is undermined (m): the
        /// contour of the destruction-limit chart.
        #[serde(default)]
        undermining_depth_m: Option<f64>,
    },
}

/// A point made ready: its scene, checked.
struct Planned {
    /// Index in the study file (names the point's directory).
    index: usize,
    label: String,
    parameter: Option<String>,
    overrides: Vec<String>,
    source: SceneSource,
    spacing_m: f64,
    coordinates: Vec<f64>,
}

/// The outcome of one point.
#[derive(Clone, Debug)]
pub struct PointResult {
    /// Label.
    pub label: String,
    /// The parameter it varies, in a sensitivity study.
    pub parameter: Option<String>,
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
    /// The point's coordinates on the matrix' axes (empty for a listed point).
    pub coordinates: Vec<f64>,
    /// Its directory (`point-NN`), relative to the study's.
    pub directory: String,
}

/// Reads a study file; errors name the file, line and column.
pub fn load(path: &Path) -> Result<Study> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    // `depth_m: 0.085` for an optional value, as well as `Some(0.085)`.
    ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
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
    if let Some(axis) = study.matrix.iter().find(|a| a.values.is_empty()) {
        bail!(
            "{}: the matrix axis `{}` has no values",
            study_path.display(),
            axis.path
        );
    }
    let points = study.all_points();
    if points.is_empty() {
        bail!("{}: the study has no points", study_path.display());
    }
    if let Some(section) = &study.sensitivity {
        sensitivity::check(study, section)
            .map_err(|e| anyhow::anyhow!("{}: {e}", study_path.display()))?;
    }
    let scene_path = study_path
        .parent()
        .unwrap_or(Path::new("."))
        .join(&study.scene);
    let mut planned = Vec::new();
    for (index, (point, coordinates)) in points.into_iter().enumerate() {
        let context = || format!("{}: point `{}`", study_path.display(), point.label);
        let mut source = SceneSource::load(&scene_path).with_context(context)?;
        let overrides: Vec<String> = study.set.iter().chain(&point.set).cloned().collect();
        source.apply_overrides(&overrides).with_context(context)?;
        for effect in &point.without_effects {
            let before = source.scene.effects.len();
            source.scene.effects.retain(|e| e != effect);
            if source.scene.effects.len() == before {
                return Err(anyhow::anyhow!(
                    "without_effects names `{effect}`, which the scene does not have (its effects: {})",
                    source.scene.effects.join(", ")
                ))
                .with_context(context);
            }
            // Its parameter section goes with it (a scene may not set the parameters
            // of an effect it does not run).
            source.scene.parameters.remove(effect);
        }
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
            parameter: point.parameter.clone(),
            overrides: overrides
                .into_iter()
                .chain(point.effects.iter().map(|e| format!("+{e}")))
                .chain(point.without_effects.iter().map(|e| format!("-{e}")))
                .chain(point.parameters.iter().map(|(effect, section)| {
                    let section = ron::to_string(section).unwrap_or_default();
                    format!("{effect}: {section}")
                }))
                .collect(),
            spacing_m: source.scene.numerics.particle_spacing_m,
            source,
            coordinates,
        });
    }
    Ok(planned)
}

/// Loads a study and checks every point (its scene builds and can measure the
/// quantity) without running any; the number of points.
pub fn check(study_path: &Path, registry: &Registry) -> Result<usize> {
    let study = load(study_path)?;
    Ok(plan(&study, study_path, registry)?.len())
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
    /// Where the points run.
    pub executor: Executor,
    /// With Slurm: return once the array is submitted (collect later with
    /// `report_only`).
    pub no_wait: bool,
}

/// Where a study's points run.
#[derive(Clone, Debug)]
pub enum Executor {
    /// As `scour run` processes on this machine, `jobs` at a time.
    Local,
    /// As one Slurm job array ([`slurm`]).
    Slurm(slurm::SlurmOptions),
}

/// Runs the study in `study_path`: checks every point, runs them, writes the outputs;
/// `None` when the points were submitted to Slurm without waiting for them.
pub fn run_study(
    study_path: &Path,
    registry: &Registry,
    options: &StudyOptions,
) -> Result<Option<Vec<PointResult>>> {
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
    let statuses = match (&options.executor, options.report_only) {
        (Executor::Slurm(slurm_options), false) => {
            // Only the points without a completed summary go (again) to the queue.
            let missing: Vec<usize> = planned
                .iter()
                .map(|p| p.index)
                .filter(|&k| !slurm::completed(&options.out_dir, k))
                .collect();
            if missing.is_empty() {
                eprintln!("study: every point has a completed summary; nothing to submit");
                slurm_statuses(&planned, options, None)
            } else {
                let submission = slurm::submit(
                    &study.name,
                    &options.out_dir,
                    &options.executable,
                    &missing,
                    slurm_options,
                )?;
                eprintln!(
                    "study: submitted {} points as Slurm job array {} (script {})",
                    missing.len(),
                    submission.job_id,
                    options.out_dir.join("slurm").join("array.sh").display()
                );
                if options.no_wait {
                    eprintln!(
                        "study: not waiting; when `squeue -j {}` is empty, collect with `scour study {} --out {} --report-only`",
                        submission.job_id,
                        study_path.display(),
                        options.out_dir.display()
                    );
                    return Ok(None);
                }
                let ends = slurm::wait(&submission, &options.out_dir, slurm_options)?;
                slurm_statuses(&planned, options, Some((&submission, &ends)))
            }
        }
        (_, true) => match slurm::recorded(&options.out_dir) {
            // Collecting a submitted array: the scheduler says what became of the
            // points that have no result.
            Some(submission) => {
                let ends = slurm::final_states(&submission.job_id);
                slurm_statuses(&planned, options, Some((&submission, &ends)))
            }
            None => vec!["not run".to_owned(); dirs.len()],
        },
        (Executor::Local, false) => local::run_processes(&dirs, options)?,
    };
    let mut results = Vec::new();
    for ((point, dir), status) in planned.iter().zip(&dirs).zip(statuses) {
        let summary: Option<serde_json::Value> = std::fs::read_to_string(dir.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        let field = |name: &str| summary.as_ref().and_then(|s| s[name].as_f64());
        // A run that did not complete says how (`unstable`, …) in its summary; what
        // the executor saw of it (exit status, Slurm state and log) goes beside.
        let status = match summary
            .as_ref()
            .and_then(|s| s["status"].as_str().map(str::to_owned))
        {
            Some(completed) if completed == "completed" => completed,
            Some(other) => format!("{other} ({status})"),
            None => format!("failed ({status})"),
        };
        let values = if status == "completed" {
            let metrics = crate::series::TimeSeries::read_csv(&dir.join("metrics.csv"))?;
            let (values, reference) = measure(&study.quantity, &point.source, &metrics, dir)
                .with_context(|| format!("point `{}`", point.label))?;
            Some((values, reference))
        } else {
            None
        };
        results.push(PointResult {
            label: point.label.clone(),
            parameter: point.parameter.clone(),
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
            coordinates: point.coordinates.clone(),
            directory: format!("point-{:02}", point.index),
        });
    }
    compare_with_finest(&mut results);
    write_csv(&options.out_dir.join("study.csv"), &results)?;
    let markdown = markdown(&study, &results);
    std::fs::write(options.out_dir.join("study.md"), &markdown)?;
    plots::plot(&options.out_dir, &study.name, &results)?;
    destruction_limit::draw(&options.out_dir, &study, &results)?;
    sensitivity::draw(&options.out_dir, &study, &results)?;
    Ok(Some(results))
}

/// What the scheduler says of each planned point: its task's final state and log, or
/// that it was not in the array.
fn slurm_statuses(
    planned: &[Planned],
    options: &StudyOptions,
    array: Option<(
        &slurm::Submission,
        &std::collections::BTreeMap<usize, slurm::TaskEnd>,
    )>,
) -> Vec<String> {
    planned
        .iter()
        .map(|p| match array {
            Some((submission, ends)) if submission.points.contains(&p.index) => {
                let log = slurm::log_path(&options.out_dir, &submission.job_id, p.index);
                match ends.get(&p.index) {
                    Some(end) => format!(
                        "Slurm {} exit {}, log {}",
                        end.state,
                        end.exit_code,
                        log.display()
                    ),
                    None => format!(
                        "Slurm job {} no longer known to the scheduler, log {}",
                        submission.job_id,
                        log.display()
                    ),
                }
            }
            _ => "not in the Slurm array".to_owned(),
        })
        .collect()
}
