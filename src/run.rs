//! The run loop: steps to the end time, writes `metrics.csv` at every output time and
//! `summary.json` at the end, whatever the end (completed, unstable, interrupted).
//!
//! Each metrics row is flushed as it is written, so an interrupted run keeps every
//! row up to its last output time.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::checkpoint::{self, Checkpoint, RunState};
use crate::live::{Live, LiveServer};
use crate::outputs::TextOutputs;
use crate::plugin::Registry;
use crate::recorder::time_ns;
use crate::run_info::{RunOutcome, SettlingReport};
use crate::simulation::{OutputClock, Simulation};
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
    /// Serve the run live to Foxglove (`--live`).
    pub live: Option<LiveOptions>,
}

/// The live connection of a run (`--live`, [`crate::live`]).
#[derive(Clone, Debug)]
pub struct LiveOptions {
    /// `HOST:PORT` to serve on (port 0: any free one; the address is printed).
    pub address: String,
    /// How long to wait for a client to subscribe before the first step.
    pub wait: Option<Duration>,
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

impl RunStatus {
    /// Its name, as `summary.json`, the recording and `/status` write it.
    pub fn name(self) -> &'static str {
        match self {
            RunStatus::Completed => "completed",
            RunStatus::Unstable => "unstable",
            RunStatus::Interrupted => "interrupted",
        }
    }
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
    /// Peak resident memory of the process (bytes; Linux `VmHWM`, absent elsewhere).
    pub peak_memory_bytes: Option<u64>,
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
    /// Steps that the profile covers: those of this invocation (a resumed run's
    /// profile starts at the resume).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profiled_steps: Option<u64>,
    /// Wall time per stage (`--profile`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profile: Option<Vec<crate::profile::StageProfile>>,
    /// Wall time per system (`--profile`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub system_profile: Option<Vec<crate::profile::SystemProfile>>,
    /// The system for whose sake the particle components were written back and
    /// gathered at every step; `None` when they followed only at outputs
    /// ([`scour_systems::particles::ComponentSync`]).
    pub per_step_sync: Option<String>,
    /// Messages that `--live` dropped for clients that did not keep up (absent
    /// without `--live`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub live_frames_dropped: Option<u64>,
}

/// Appends the current metrics row to `DIR/metrics.csv` (header first).
fn write_metrics_row(simulation: &mut Simulation, directory: &Path) -> Result<()> {
    let metrics = simulation.metrics();
    let header = metrics.columns().join(",");
    let row: Vec<String> = metrics.values().iter().map(|v| format!("{v}")).collect();
    let row = row.join(",") + "\n";
    simulation
        .resource_mut::<TextOutputs>()
        .append(directory, "metrics.csv", &header, &row)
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

/// Peak resident memory of this process (bytes), from `/proc/self/status`.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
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
    let directory = &options.out_dir;
    // Before anything is written: an address in use loses nothing.
    start_live(simulation, options)?;
    std::fs::create_dir_all(directory)
        .with_context(|| format!("cannot create {}", directory.display()))?;
    // A checkpoint of an earlier run in this directory must not be resumed into
    // these outputs.
    let _ = std::fs::remove_file(directory.join(checkpoint::FILE_NAME));
    let end_s = options
        .until_s
        .unwrap_or(simulation.source().scene.end_time_s);
    simulation.set_output_directory(directory.clone());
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
    write_metrics_row(simulation, directory)?;
    let clock = OutputClock::new(simulation, end_s);
    let state = RunState {
        end_s,
        outputs: 1,
        next_output: clock.next_output(),
        first_step: simulation.steps(),
        wall_time_s: 0.0,
        settling,
    };
    run_loop(simulation, options, state, clock)
}

/// Resumes the run whose checkpoint is in `options.out_dir`, to its end time (or
/// `until_s`): the outputs are continued as if the run had never stopped.
pub fn resume(registry: &Registry, options: &RunOptions) -> Result<Summary> {
    let directory = &options.out_dir;
    let checkpoint = Checkpoint::read(directory)?;
    let mut simulation = Simulation::new(checkpoint.scene_source()?, registry)?;
    simulation.restore(&checkpoint.world)?;
    let mut state = checkpoint.run;
    state.end_s = options.until_s.unwrap_or(state.end_s);
    let clock = OutputClock::resumed(&simulation, state.end_s, state.next_output);
    // Nothing to run: refuse before the outputs are touched (the recording would be
    // moved aside and never written again).
    if clock.done(&simulation) {
        bail!(
            "the run in {} has reached t = {} s, its end at {} s: nothing to resume (extend it with --until)",
            directory.display(),
            simulation.time_s(),
            state.end_s
        );
    }
    start_live(&mut simulation, options)?;
    simulation
        .world_mut()
        .resource_mut::<TextOutputs>()
        .reopen(directory)?;
    crate::recorder::prepare_resume(simulation.world_mut(), directory)?;
    simulation.set_output_directory(directory.clone());
    if options.profile {
        simulation.enable_profiling();
    }
    run_loop(&mut simulation, options, state, clock)
}

/// With `--live`: binds the server (an error if the address cannot be had) and puts
/// it where the recorder finds it.
fn start_live(simulation: &mut Simulation, options: &RunOptions) -> Result<()> {
    let Some(live) = &options.live else {
        return Ok(());
    };
    let scene = &simulation.source().scene;
    if !scene.effects.iter().any(|e| e == "recorder") {
        bail!(
            "--live serves the recorder's channels, and the scene `{}` has no `recorder` effect: add it to `effects`",
            scene.name
        );
    }
    if live.address.parse::<std::net::SocketAddr>().is_err()
        && std::net::ToSocketAddrs::to_socket_addrs(live.address.as_str()).is_err()
    {
        bail!(
            "--live `{}`: expected HOST:PORT, e.g. {} (put --live after the scene, or write --live=HOST:PORT)",
            live.address,
            crate::live::DEFAULT_ADDRESS
        );
    }
    let metadata = [
        ("scene".to_owned(), scene.name.clone()),
        (
            "scene_file".to_owned(),
            simulation.source().path.display().to_string(),
        ),
        ("frame_id".to_owned(), crate::recorder::FRAME_ID.to_owned()),
    ]
    .into();
    let server = LiveServer::bind(
        &live.address,
        &format!("scour: {}", scene.name),
        metadata,
        live_parameters(simulation),
    )?;
    eprintln!(
        "live: ws://{} (Foxglove: Open connection, Foxglove WebSocket)",
        server.address()
    );
    simulation.world_mut().insert_resource(Live(server));
    Ok(())
}

/// What `--live` clients can read: every scalar field of the scene by its dotted
/// path (as the recording's `parameters` metadata), and under `resolved.` what the
/// set-up derived from them: the particle counts, the reference densities of the
/// E-MPS weights, the Courant and viscous-diffusion numbers and, with sand, the
/// contact stiffnesses and the DEM's sub-steps.
fn live_parameters(simulation: &Simulation) -> std::collections::BTreeMap<String, String> {
    let source = simulation.source();
    let mut parameters = crate::recorder::flatten_scene(&source.scene);
    let mut put = |name: &str, value: f64| {
        parameters.insert(format!("resolved.{name}"), format!("{value:e}"));
    };
    let counts = simulation.initial_counts();
    for phase in Phase::ALL {
        put(
            &format!("particles.{}", phase.name()),
            counts[phase as usize] as f64,
        );
    }
    put("courant_number", crate::setup::courant_number(source));
    put("diffusion_number", crate::setup::diffusion_number(source));
    let world = simulation.world();
    if let Some(emps) = world.get_resource::<scour_systems::emps::EmpsParameters>() {
        put("n0", emps.reference.n0);
        put("ng0", emps.reference.ng0);
        put("n0_laplacian", emps.reference.n0_laplacian);
        put("lambda0_m2", emps.reference.lambda0);
    }
    if let (Some(sand), Some(dem)) = (
        &source.scene.materials.sand,
        world.get_resource::<scour_systems::dem::DemState>(),
    ) {
        let p = &dem.properties;
        let timing = crate::effects::dem_timing(
            p,
            sand.steps_per_contact,
            source.scene.numerics.time_step_s,
        );
        put("dem.grain_mass_kg", p.mass);
        put("dem.grain_normal_stiffness_n_m", p.grain.normal_stiffness);
        put("dem.wall_normal_stiffness_n_m", p.wall.normal_stiffness);
        put("dem.substeps", timing.substeps as f64);
    }
    parameters
}

/// Saves the run: the recording's messages first (when `flush_recording`: a periodic
/// checkpoint, after which the run goes on), then `checkpoint.bin`.
fn write_checkpoint(
    simulation: &mut Simulation,
    directory: &Path,
    state: &RunState,
    flush_recording: bool,
) -> Result<()> {
    if flush_recording {
        crate::recorder::flush_for_checkpoint(simulation.world_mut());
    }
    let world = simulation.snapshot()?;
    Checkpoint::new(simulation.source(), state.clone(), world)?.write(directory)
}

/// Steps from the current state to `state.end_s`, writing outputs and checkpoints,
/// then the summary.
fn run_loop(
    simulation: &mut Simulation,
    options: &RunOptions,
    mut state: RunState,
    mut clock: OutputClock,
) -> Result<Summary> {
    let directory = &options.out_dir;
    let scene = simulation.source().scene.clone();
    let checkpoint_every = scene
        .output
        .checkpoint_interval_s
        .map(|c| (c / scene.output.interval_s).round().max(1.0) as u64);
    let mut progress = ProgressReport::new(options.progress, state.end_s);
    let live = simulation
        .world()
        .get_resource::<Live>()
        .map(|l| l.0.clone());
    let start_time_s = simulation.time_s();
    // Shifted by `--live-wait`'s wait, which the wall time does not count.
    let started = std::cell::Cell::new(Instant::now());
    let session_first_step = simulation.steps();
    let mut live_wait = options.live.as_ref().and_then(|l| l.wait);
    // Where the run starts (t = 0 or the checkpoint), then at every output.
    let publish_running = |live: &LiveServer, simulation: &Simulation| {
        let (time_s, steps) = (simulation.time_s(), simulation.steps());
        let status = LiveServer::running_status(
            time_s,
            start_time_s,
            state.end_s,
            steps,
            steps - session_first_step,
            started.get().elapsed().as_secs_f64(),
        );
        live.publish_status(time_ns(time_s), &status);
    };
    if let Some(live) = &live {
        publish_running(live, simulation);
    }
    let mut status = RunStatus::Completed;
    let mut checkpointed_at = None;
    let wall_before = state.wall_time_s;
    while !clock.done(simulation) {
        // `--live-wait`: once the recording's channels are advertised (at the first
        // output the recorder writes: t = 0, or a resumed run's next output), so
        // that a viewer has something to subscribe to.
        if let (Some(timeout), Some(live)) = (live_wait, &live)
            && live.serves_the_recording()
        {
            live_wait = None;
            let waiting = Instant::now();
            eprintln!(
                "live: waiting up to {:.0} s for a client to subscribe",
                timeout.as_secs_f64()
            );
            if !live.wait_for_subscriber(timeout) {
                eprintln!("live: no client subscribed; running without one");
            }
            started.set(started.get() + waiting.elapsed());
        }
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
            write_metrics_row(simulation, directory)?;
            state.outputs += 1;
            if let Some(live) = &live {
                publish_running(live, simulation);
            }
            if let Some(every) = checkpoint_every
                && (state.outputs - 1).is_multiple_of(every)
            {
                state.next_output = clock.next_output();
                state.wall_time_s = wall_before + started.get().elapsed().as_secs_f64();
                write_checkpoint(simulation, directory, &state, true)?;
                checkpointed_at = Some(steps);
            }
        }
        if steps.is_multiple_of(64) {
            progress.update(simulation.time_s(), steps - session_first_step);
        }
    }
    progress.finish();
    state.wall_time_s = wall_before + started.get().elapsed().as_secs_f64();
    state.next_output = clock.next_output();
    // Interrupted: to resume. Completed, with checkpoints on: to extend the run later
    // (`scour resume DIR --until T`). The recording is finished right after, so no
    // flush: a chunk break here would be one that an uninterrupted run lacks.
    let wanted = status == RunStatus::Interrupted
        || (status == RunStatus::Completed && checkpoint_every.is_some());
    if wanted && checkpointed_at != Some(simulation.steps()) {
        write_checkpoint(simulation, directory, &state, false)?;
    }
    let wall_time_s = state.wall_time_s;
    let steps_run = simulation.steps() - state.first_step;
    let settling = state.settling;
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
    let mut summary = Summary {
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
        peak_memory_bytes: peak_memory_bytes(),
        threads: options.threads,
        status,
        diagnosis,
        effects: scene.effects.clone(),
        settling,
        profiled_steps: options
            .profile
            .then_some(simulation.steps() - session_first_step),
        profile: simulation.profile(),
        system_profile: simulation.system_profile(),
        per_step_sync: simulation.per_step_sync().map(str::to_owned),
        live_frames_dropped: None,
    };
    simulation.finish(RunOutcome {
        status: status.name().to_owned(),
        steps: summary.steps,
        time_s: summary.simulated_time_s,
        diagnosis: summary
            .diagnosis
            .as_ref()
            .map(|d| serde_json::to_string(d).unwrap_or_default()),
    });
    // After the recording has finished: every message has gone to the server.
    if let Some(live) = &live {
        let mut status_message = LiveServer::running_status(
            summary.simulated_time_s,
            start_time_s,
            state.end_s,
            summary.steps,
            summary.steps - session_first_step,
            started.get().elapsed().as_secs_f64(),
        );
        status_message.state = status.name().to_owned();
        status_message.eta_s = None;
        status_message.diagnosis = summary
            .diagnosis
            .as_ref()
            .map(|d| format!("{}: {}", d.criterion, d.detail));
        live.finish(time_ns(summary.simulated_time_s), &status_message);
        summary.live_frames_dropped = Some(live.dropped());
    }
    let path = options.out_dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(summary)
}
