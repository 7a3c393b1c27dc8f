//! The `scour` command line: `scour run`, `scour resume`, `scour study`, `scour check`.
//!
//! A researcher's own binary gets the same command line with their plug-ins
//! registered: `scour::cli::main(registry)`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::effects::dem_timing;
use crate::prelude::*;
use crate::schedule::ScheduleKind;
use crate::setup::{courant_number, diffusion_number};
use scour_systems::components::Phase;
use scour_systems::dem::DemState;
use scour_systems::dem::ai2011_rolling_resistance::RollingResistance;
use scour_systems::emps::EmpsParameters;

/// E-MPS/DEM simulation of local scour below weirs and groundsills.
#[derive(Parser, Debug)]
#[command(name = "scour", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// How a run executes (shared by `run` and `resume`).
#[derive(clap::Args, Debug)]
struct Execution {
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
    /// Time every stage; the table goes to the terminal and summary.json.
    #[arg(long)]
    profile: bool,
    /// Serve the run live to Foxglove (WebSocket, foxglove.websocket.v1) on ADDR,
    /// loopback unless given (default 127.0.0.1:8765; port 0 picks a free one).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = crate::live::DEFAULT_ADDRESS)]
    live: Option<String>,
    /// With --live: wait up to this many seconds for a client to subscribe before the
    /// first step.
    #[arg(long, value_name = "SECONDS", requires = "live")]
    live_wait: Option<f64>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scene; writes DIR/metrics.csv and DIR/summary.json.
    Run {
        /// The scene file (RON).
        scene: PathBuf,
        /// Output directory (default: runs/<scene file stem>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Stop at this simulated time (s) instead of the scene's end time.
        #[arg(long)]
        until: Option<f64>,
        /// Override a scalar scene field by its path, e.g. numerics.particle_spacing_m=0.004.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[command(flatten)]
        execution: Execution,
    },
    /// Continue an interrupted run from DIR/checkpoint.bin; its outputs continue as if
    /// it had never stopped.
    Resume {
        /// The run's output directory.
        dir: PathBuf,
        /// Stop at this simulated time (s) instead of the run's end time (extends a
        /// completed run).
        #[arg(long)]
        until: Option<f64>,
        #[command(flatten)]
        execution: Execution,
    },
    /// Run an accuracy–cost study: every point of a sweep against a reference; writes
    /// study.csv, study.md and figures.
    Study {
        /// The study file (RON), e.g. tools/studies/dam_break_spacing.ron.
        study: PathBuf,
        /// Output directory (default: runs/study-<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Points run at once (default: one per core). Each gets cores / jobs threads.
        #[arg(long)]
        jobs: Option<usize>,
        /// Run only these points (indices from 0, comma-separated); all are checked.
        #[arg(long, value_delimiter = ',')]
        points: Option<Vec<usize>>,
        /// Run nothing: rewrite study.csv, study.md and the figures from the outputs
        /// of the points already in the directory (after `--no-wait`: once the
        /// Slurm array has finished).
        #[arg(long)]
        report_only: bool,
        /// Where the points run: `local` processes, or one `slurm` job array (the
        /// study's directory and the binary on a filesystem the nodes share).
        #[arg(long, value_enum, default_value = "local")]
        executor: ExecutorKind,
        /// Slurm partition (default: the cluster's default partition).
        #[arg(long)]
        partition: Option<String>,
        /// Slurm time limit of each point, HH:MM:SS (default: the partition's).
        #[arg(long, value_name = "HH:MM:SS")]
        time_limit: Option<String>,
        /// CPUs (and threads) of each point under Slurm (default 1).
        #[arg(long)]
        cpus_per_task: Option<usize>,
        /// Under Slurm: return once the array is submitted; collect later with
        /// --report-only.
        #[arg(long)]
        no_wait: bool,
    },
    /// Validate a scene and print what would run, without running it.
    Check {
        /// The scene file (RON).
        scene: PathBuf,
        /// Override a scalar scene field by its path.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
}

/// Where `scour study` runs its points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExecutorKind {
    /// `scour run` processes on this machine.
    Local,
    /// One Slurm job array.
    Slurm,
}

/// `HH:MM:SS`, as `--time-limit` takes it.
fn valid_time_limit(text: &str) -> bool {
    let parts: Vec<&str> = text.split(':').collect();
    parts.len() == 3
        && parts
            .iter()
            .all(|p| !p.is_empty() && p.chars().all(|c| c.is_ascii_digit()))
        && parts[1].parse::<u32>().is_ok_and(|m| m < 60)
        && parts[2].parse::<u32>().is_ok_and(|s| s < 60)
}

/// Runs the command line with the plug-ins of `registry`; the exit status is 0 on
/// success, 2 for a scene the user must fix, 3 for an unstable run, 130 for an
/// interrupted one, 1 for anything else.
pub fn main(registry: Registry) -> ExitCode {
    let cli = Cli::parse();
    match execute(cli.command, &registry) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            // Bad input is the user's to fix (exit 2); anything else is ours (exit 1).
            let scene_error = matches!(
                error.downcast_ref::<BuildError>(),
                Some(BuildError::Scene(_))
            ) || error.downcast_ref::<SceneError>().is_some();
            ExitCode::from(if scene_error { 2 } else { 1 })
        }
    }
}

fn load(scene: &Path, set: &[String], registry: &Registry) -> anyhow::Result<Simulation> {
    let mut source = SceneSource::load(scene)?;
    source.apply_overrides(set)?;
    Ok(Simulation::new(source, registry)?)
}

fn execute(command: Command, registry: &Registry) -> anyhow::Result<()> {
    match command {
        Command::Check { scene, set } => {
            let simulation = load(&scene, &set, registry)?;
            print_check(&simulation, registry);
            Ok(())
        }
        Command::Run {
            scene,
            out,
            until,
            set,
            execution,
        } => {
            let out_dir = out.unwrap_or_else(|| {
                let stem = scene
                    .file_stem()
                    .map_or("scene".into(), |s| s.to_string_lossy().into_owned());
                PathBuf::from("runs").join(stem)
            });
            let options = run_options(out_dir, until, execution)?;
            run_and_report(&options, || {
                let mut simulation = load(&scene, &set, registry)?;
                run(&mut simulation, &options)
            })
        }
        Command::Study {
            study,
            out,
            jobs,
            points,
            report_only,
            executor,
            partition,
            time_limit,
            cpus_per_task,
            no_wait,
        } => {
            if executor == ExecutorKind::Local {
                for (given, flag) in [
                    (partition.is_some(), "--partition"),
                    (time_limit.is_some(), "--time-limit"),
                    (cpus_per_task.is_some(), "--cpus-per-task"),
                    (no_wait, "--no-wait"),
                ] {
                    if given {
                        anyhow::bail!("{flag} is an option of --executor slurm");
                    }
                }
            }
            if let Some(limit) = &time_limit
                && !valid_time_limit(limit)
            {
                anyhow::bail!("--time-limit `{limit}`: expected HH:MM:SS");
            }
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let jobs = jobs.unwrap_or(cores).max(1);
            let name = crate::study::load(&study)?.name;
            let options = crate::study::StudyOptions {
                out_dir: out.unwrap_or_else(|| PathBuf::from("runs").join(format!("study-{name}"))),
                jobs,
                threads: (cores / jobs).max(1),
                executable: std::env::current_exe()?,
                only: points,
                report_only,
                executor: match executor {
                    ExecutorKind::Local => crate::study::Executor::Local,
                    ExecutorKind::Slurm => {
                        crate::study::Executor::Slurm(crate::study::slurm::SlurmOptions {
                            partition,
                            time_limit,
                            cpus_per_task: cpus_per_task.unwrap_or(1).max(1),
                            poll_interval: std::time::Duration::from_secs(3),
                        })
                    }
                },
                no_wait,
            };
            let Some(results) = crate::study::run_study(&study, registry, &options)? else {
                return Ok(());
            };
            for r in &results {
                eprintln!(
                    "{:<24} error {:>7.2} %  wall {:>8.1} s  {}",
                    r.label,
                    r.error * 100.0,
                    r.wall_time_s,
                    r.status
                );
            }
            eprintln!(
                "study.csv, study.md and figures in {}",
                options.out_dir.display()
            );
            Ok(())
        }
        Command::Resume {
            dir,
            until,
            execution,
        } => {
            let options = run_options(dir, until, execution)?;
            run_and_report(&options, || crate::run::resume(registry, &options))
        }
    }
}

fn run_options(
    out_dir: PathBuf,
    until_s: Option<f64>,
    execution: Execution,
) -> anyhow::Result<RunOptions> {
    let wait = match execution.live_wait {
        None => None,
        Some(s) if s.is_finite() && s >= 0.0 => Some(std::time::Duration::from_secs_f64(s)),
        Some(s) => anyhow::bail!("--live-wait {s}: expected seconds, at least 0"),
    };
    Ok(RunOptions {
        out_dir,
        until_s,
        progress: if execution.quiet {
            Progress::Quiet
        } else {
            Progress::Auto
        },
        threads: execution
            .threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        profile: execution.profile,
        live: execution
            .live
            .map(|address| crate::run::LiveOptions { address, wait }),
    })
}

/// Runs `go` in a pool of the options' threads, with Ctrl-C handled, and reports the
/// summary; exits 3 when unstable, 130 when interrupted.
fn run_and_report(
    options: &RunOptions,
    go: impl FnOnce() -> anyhow::Result<Summary> + Send,
) -> anyhow::Result<()> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.threads)
        .build()?;
    crate::run::install_interrupt_handler();
    let summary = scour_systems::parallel::install_polling(&pool, go)?;
    eprintln!(
        "{}: {:?} after {} steps, t = {:.4} s, wall {:.1} s, {:.3e} particle-steps/s; outputs in {}",
        summary.scene,
        summary.status,
        summary.steps,
        summary.simulated_time_s,
        summary.wall_time_s,
        summary.particle_steps_per_s,
        options.out_dir.display()
    );
    if let Some(profile) = &summary.profile {
        let steps = summary.profiled_steps.unwrap_or(summary.steps).max(1) as f64;
        eprintln!("profile (wall time per stage):");
        for line in profile {
            eprintln!(
                "  {:<20} {:>9.3} s {:>6.1} %  {:>9.2} us/step",
                line.stage,
                line.seconds,
                100.0 * line.fraction,
                1e6 * line.seconds / steps
            );
        }
        match &summary.per_step_sync {
            Some(system) => {
                eprintln!("particle components written back and gathered every step, for {system}")
            }
            None => eprintln!("particle components written back at outputs only"),
        }
        eprintln!("profile (wall time per system):");
        for line in summary.system_profile.iter().flatten() {
            eprintln!(
                "  {:<20} {:<40} {:>9.3} s {:>6.1} %  {:>9.2} us/step",
                line.stage,
                line.system,
                line.seconds,
                100.0 * line.fraction,
                1e6 * line.seconds / steps
            );
        }
    }
    if let Some(d) = &summary.diagnosis
        && summary.status == RunStatus::Unstable
    {
        eprintln!(
            "unstable: {} at step {} (t = {:.6} s): particle {} ({:?}) at ({:.5}, {:.5}) m: {}",
            d.criterion,
            d.step,
            d.time_s,
            d.particle_id,
            d.phase,
            d.position_m[0],
            d.position_m[1],
            d.detail
        );
        std::process::exit(3);
    }
    if summary.status == RunStatus::Interrupted {
        eprintln!(
            "interrupted: outputs finished up to t = {:.4} s; continue with `scour resume {}`",
            summary.simulated_time_s,
            options.out_dir.display()
        );
        std::process::exit(130);
    }
    Ok(())
}

fn print_check(simulation: &Simulation, registry: &Registry) {
    // Written whole at the end: a reader that closes the pipe early (`| head`) ends
    // the output, not the program with a panic.
    let mut out = String::new();
    macro_rules! println {
        ($($arg:tt)*) => {{
            use std::fmt::Write as _;
            let _ = writeln!(out, $($arg)*);
        }};
    }
    let source = simulation.source();
    let scene = &source.scene;
    let n = &scene.numerics;
    let counts = simulation.initial_counts();
    println!("scene: {} ({})", scene.name, source.path.display());
    let per_phase: Vec<String> = Phase::ALL
        .iter()
        .map(|p| format!("{} {}", p.name(), counts[*p as usize]))
        .collect();
    println!(
        "particles: {} (total {})",
        per_phase.join(", "),
        counts.iter().sum::<usize>()
    );
    let emps = simulation.world().resource::<EmpsParameters>();
    println!(
        "particle spacing: {} m; effective radii: number density {} l0, gradient {} l0, Laplacian {} l0",
        n.particle_spacing_m,
        n.number_density_radius_factor,
        n.gradient_radius_factor,
        n.laplacian_radius_factor
    );
    println!(
        "reference densities: n0 = {:.6}, ng0 = {:.6}, n0 (Laplacian) = {:.6}, lambda0 = {:.6e} m^2",
        emps.reference.n0, emps.reference.ng0, emps.reference.n0_laplacian, emps.reference.lambda0
    );
    println!(
        "time step: {:e} s; Courant number c*dt/l0 = {:.4} (bound {}); viscous diffusion number nu*dt/l0^2 = {:.3e} (bound {})",
        n.time_step_s,
        courant_number(source),
        n.max_courant_number,
        diffusion_number(source),
        n.max_diffusion_number
    );
    println!(
        "sound speed: {} m/s; end time: {} s ({} steps); output every {} s",
        n.sound_speed_m_s,
        scene.end_time_s,
        (scene.end_time_s / n.time_step_s).round(),
        scene.output.interval_s
    );
    if let (Some(sand), Some(dem)) = (
        &scene.materials.sand,
        simulation.world().get_resource::<DemState>(),
    ) {
        let p = &dem.properties;
        let timing = dem_timing(p, sand.steps_per_contact, n.time_step_s);
        println!(
            "sand: d = {} m, m = {:.4e} kg, I = {:.4e} kg m^2, mu = {}",
            p.diameter, p.mass, p.inertia, p.grain.friction
        );
        for (label, c, (zeta, e)) in [
            ("grain-grain", &p.grain, timing.grain_zeta_restitution),
            ("grain-wall", &p.wall, timing.wall_zeta_restitution),
        ] {
            println!(
                "contact {label}: kn = {:.4e} N/m, ks = {:.4e} N/m, eta_n = {:.4e} N s/m, eta_s = {:.4e} N s/m, damping ratio {:.4}, effective restitution {:.4}",
                c.normal_stiffness,
                c.tangential_stiffness,
                c.normal_damping,
                c.tangential_damping,
                zeta,
                e
            );
        }
        println!(
            "DEM: contact duration {:.4e} s (grain-grain), {:.4e} s (grain-wall); DEM step {:.4e} s; {} sub-steps per step",
            timing.grain_contact_s, timing.wall_contact_s, timing.dem_step_s, timing.substeps
        );
        if let Some(rolling) = simulation.world().get_resource::<RollingResistance>() {
            // The limit torque at a grain's own weight (submerged, with R < 1) shows
            // its scale; in a pile the normal forces are larger.
            let weight = p.mass * scene.gravity_m_s2.1.abs();
            for (label, c) in [
                ("grain-grain", &rolling.grain),
                ("grain-wall", &rolling.wall),
            ] {
                println!(
                    "rolling {label}: k_r = {:.4e} N m/rad, C_r = {:.4e} N m s/rad, limit torque mu_r R* |F_n| = {:.4e} m x |F_n| ({:.4e} N m at the grain's weight)",
                    c.stiffness,
                    c.damping,
                    c.limit_arm,
                    c.limit_arm * weight
                );
            }
        }
    }
    if let Some((min, length)) = crate::periodic::period_of(scene) {
        println!(
            "periodic along x: [{min}, {}) m, period {length} m",
            min + length
        );
    }
    if let Some(inflow) = simulation
        .world()
        .get_resource::<scour_systems::boundaries::inflow::Inflow>()
    {
        let given = scene
            .inflow
            .as_ref()
            .expect("an inflow resource has its section");
        let source = if given.depth_m.is_some() {
            "given".to_owned()
        } else {
            format!(
                "the critical depth of q, (q^2/g)^(1/3) = {:.5} m",
                given.depth(crate::scene::vector(scene.gravity_m_s2).length())
            )
        };
        println!(
            "inlet: q = {} m^2/s in {} rows ({} m deep, {source}) at {:.5} m/s",
            given.unit_discharge_m2_s,
            inflow.rows.len(),
            inflow.rows.len() as f64 * n.particle_spacing_m,
            inflow.velocity
        );
    }
    if let (Some(gate), Some(wall)) = (&scene.tailgate, crate::scene::gate::gate_wall(scene)) {
        println!(
            "tail gate: x = {} to {:.4} m, crest {} m above the floor at y = {:.4} m (crest at y = {:.4} m); tailwater probe at x = {:.4} m",
            gate.x_m,
            wall.points[2].0,
            gate.crest_height_m,
            wall.points[0].1,
            wall.points[1].1,
            crate::channel_ends::probe_x(scene, gate)
        );
    }
    if scene.effects.iter().any(|e| e == "drag") {
        println!(
            "bed forcing: {:?}{}",
            scene.coupling.bed_forcing,
            match scene.coupling.bed_forcing {
                scour_systems::coupling::BedForcing::WallReaction =>
                    format!(" (filtered over {} s)", scene.coupling.bed_forcing_filter_s),
                scour_systems::coupling::BedForcing::Paper => String::new(),
            }
        );
    }
    println!("effects: {}", scene.effects.join(", "));
    for effect in &scene.effects {
        if let Some(section) = registry.get(effect).and_then(|p| p.parameters()) {
            let parameters = section
                .resolve(scene.parameters.get(effect))
                .expect("checked when the simulation was built");
            println!("parameters of {effect}: {parameters}");
        }
    }
    println!("systems:");
    for (kind, names) in simulation.system_names() {
        let label = match kind {
            ScheduleKind::Prepare => "prepare (once)",
            ScheduleKind::Step => "step",
            ScheduleKind::Observe => "observe (output times)",
            ScheduleKind::Settle => "settle (before the run)",
            ScheduleKind::Finish => "finish (at the end)",
        };
        for name in names {
            println!("  {label}: {name}");
        }
    }
    use std::io::Write as _;
    let _ = std::io::stdout().lock().write_all(out.as_bytes());
}
