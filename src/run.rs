//! The run loop: steps to the end time, writes `metrics.csv` at every output time and
//! `summary.json` at the end, whatever the end (completed, unstable, interrupted).
//!
//! Each metrics row is flushed as it is written, so an interrupted run keeps every
//! row up to its last output time.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use serde::Serialize;

use crate::recorder::RunOutcome;
use crate::simulation::{OutputClock, SettlingReport, Simulation};
use scour_systems::components::Phase;
use scour_systems::health::Diagnosis;

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Makes Ctrl-C (SIGINT) stop the run at the next step boundary with status
/// `interrupted`, outputs finished. Safe to call more than once.
pub fn install_interrupt_handler() {
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    INSTALLED.call_once(|| {
        // A second Ctrl-C while finishing the outputs falls back to the default.
        let _ = ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        });
    });
}

/// How progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// A bar when stderr is a terminal, plain lines otherwise.
    Auto,
    /// Nothing.
    Quiet,
}

/// Options of a run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory.
    pub out_dir: PathBuf,
    /// End time (s), replacing the scene's.
    pub until_s: Option<f64>,
    /// Progress display.
    pub progress: Progress,
    /// Threads of the rayon pool (recorded in the summary).
    pub threads: usize,
    /// Time every stage and report it (summary and terminal).
    pub profile: bool,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Reached the end time.
    Completed,
    /// A stability check stopped it.
    Unstable,
    /// Stopped by SIGINT.
    Interrupted,
}

/// Contents of `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Scene name.
    pub scene: String,
    /// Scene file.
    pub scene_file: String,
    /// Particles per phase at the start.
    pub particles: std::collections::BTreeMap<String, usize>,
    /// Total particles at the start.
    pub particles_total: usize,
    /// Steps run.
    pub steps: u64,
    /// Simulated time reached (s).
    pub simulated_time_s: f64,
    /// Wall-clock time of the step loop (s).
    pub wall_time_s: f64,
    /// Particle-steps per wall-clock second (all particles, walls included).
    pub particle_steps_per_s: f64,
    /// Threads used.
    pub threads: usize,
    /// How the run ended.
    pub status: RunStatus,
    /// Why it did not complete.
    pub diagnosis: Option<Diagnosis>,
    /// Effects enabled.
    pub effects: Vec<String>,
    /// The sand's settling before the run, if the scene asked for it.
    pub settling: Option<SettlingReport>,
    /// Wall time per stage (`--profile`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profile: Option<Vec<crate::profile::StageProfile>>,
}

/// Writes `metrics.csv` rows as they come.
struct MetricsCsv {
    out: BufWriter<File>,
    header_written: bool,
}

impl MetricsCsv {
    fn create(path: &Path) -> Result<Self> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self {
            out: BufWriter::new(file),
            header_written: false,
        })
    }

    fn write(&mut self, simulation: &Simulation) -> Result<()> {
        let metrics = simulation.metrics();
        if !self.header_written {
            writeln!(self.out, "{}", metrics.columns().join(","))?;
            self.header_written = true;
        }
        let row: Vec<String> = metrics.values().iter().map(|v| format!("{v}")).collect();
        writeln!(self.out, "{}", row.join(","))?;
        self.out.flush()?;
        Ok(())
    }
}

/// Shows progress on a terminal bar or as periodic plain lines.
struct ProgressReport {
    bar: Option<indicatif::ProgressBar>,
    plain: bool,
    started: Instant,
    last_line: Instant,
    end_s: f64,
}

impl ProgressReport {
    fn new(mode: Progress, end_s: f64) -> Self {
        let terminal = std::io::stderr().is_terminal();
        let bar = (mode == Progress::Auto && terminal).then(|| {
            let bar = indicatif::ProgressBar::new(1_000_000);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{bar:30} {msg}").expect("valid template"),
            );
            bar
        });
        Self {
            bar,
            plain: mode == Progress::Auto && !terminal,
            started: Instant::now(),
            last_line: Instant::now(),
            end_s,
        }
    }

    fn update(&mut self, time_s: f64, steps: u64) {
        let elapsed = self.started.elapsed().as_secs_f64().max(1e-9);
        let fraction = (time_s / self.end_s).clamp(0.0, 1.0);
        let eta = if fraction > 0.0 {
            elapsed * (1.0 - fraction) / fraction
        } else {
            f64::NAN
        };
        let message = format!(
            "t = {time_s:.4} / {:.4} s | {:.0} steps/s | ETA {}",
            self.end_s,
            steps as f64 / elapsed,
            format_duration(eta)
        );
        if let Some(bar) = &self.bar {
            bar.set_position((fraction * 1e6) as u64);
            bar.set_message(message);
        } else if self.plain && self.last_line.elapsed() >= Duration::from_secs(10) {
            eprintln!("progress: {message}");
            self.last_line = Instant::now();
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

fn format_duration(seconds: f64) -> String {
    if !seconds.is_finite() {
        return "--:--:--".into();
    }
    let s = seconds.round() as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// Runs `simulation` to its end time (or `until_s`), writing the outputs into
/// `options.out_dir`.
pub fn run(simulation: &mut Simulation, options: &RunOptions) -> Result<Summary> {
    std::fs::create_dir_all(&options.out_dir)
        .with_context(|| format!("cannot create {}", options.out_dir.display()))?;
    let scene = simulation.source().scene.clone();
    let end_s = options.until_s.unwrap_or(scene.end_time_s);
    let mut csv = MetricsCsv::create(&options.out_dir.join("metrics.csv"))?;
    simulation.set_output_directory(options.out_dir.clone());
    let mut progress = ProgressReport::new(options.progress, end_s);

    let verbose = options.progress == Progress::Auto;
    let settling = simulation.settle(|time_s, speed| {
        if verbose {
            eprintln!("settling: t = {time_s:.4} s, largest grain speed {speed:.3e} m/s");
        }
    });
    if options.profile {
        simulation.enable_profiling();
    }
    simulation.observe();
    csv.write(simulation)?;
    let started = Instant::now();
    let first_step = simulation.steps();
    let mut status = RunStatus::Completed;
    let mut clock = OutputClock::new(simulation, end_s);
    while !clock.done(simulation) {
        if INTERRUPTED.load(Ordering::SeqCst) {
            status = RunStatus::Interrupted;
            break;
        }
        simulation.step();
        if simulation.instability().is_some() {
            status = RunStatus::Unstable;
            break;
        }
        let steps = simulation.steps();
        if clock.output_due(simulation) {
            simulation.observe();
            csv.write(simulation)?;
        }
        if steps.is_multiple_of(64) {
            progress.update(simulation.time_s(), steps - first_step);
        }
    }
    progress.finish();
    let wall_time_s = started.elapsed().as_secs_f64();
    let steps_run = simulation.steps() - first_step;
    let counts = simulation.initial_counts();
    let total: usize = counts.iter().sum();
    let diagnosis = match status {
        RunStatus::Unstable => simulation.instability().cloned(),
        RunStatus::Interrupted => Some(Diagnosis {
            criterion: "interrupted".into(),
            step: simulation.steps(),
            time_s: simulation.time_s(),
            particle_id: u32::MAX,
            phase: Phase::Fluid,
            position_m: [f64::NAN; 2],
            detail: "stopped by SIGINT at a step boundary".into(),
        }),
        RunStatus::Completed => None,
    };
    let summary = Summary {
        scene: scene.name.clone(),
        scene_file: simulation.source().path.display().to_string(),
        particles: Phase::ALL
            .iter()
            .map(|p| (p.name().to_owned(), counts[*p as usize]))
            .collect(),
        particles_total: total,
        steps: simulation.steps(),
        simulated_time_s: simulation.time_s(),
        wall_time_s,
        particle_steps_per_s: simulation.particle_count() as f64 * steps_run as f64
            / wall_time_s.max(1e-12),
        threads: options.threads,
        status,
        diagnosis,
        effects: scene.effects.clone(),
        settling,
        profile: simulation.profile(),
    };
    simulation.finish(RunOutcome {
        status: serde_json::to_value(status)?
            .as_str()
            .unwrap_or("completed")
            .to_owned(),
        steps: summary.steps,
        time_s: summary.simulated_time_s,
        diagnosis: summary
            .diagnosis
            .as_ref()
            .map(|d| serde_json::to_string(d).unwrap_or_default()),
    });
    let path = options.out_dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(summary)
}
