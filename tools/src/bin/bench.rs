//! Benchmarks, with 1 and 2 threads:
//!
//! - `dam_break` (water only): the Koshizuka–Oka dam break at about 10 k, 40 k and
//!   160 k fluid particles; particle-steps per second (all particles, walls included,
//!   and fluid only), time per step, peak heap per particle (a counting allocator over
//!   the build and the steps);
//! - `sand_pile` (DEM only): the collapsing column at about 10 k and 50 k grains (the
//!   grain diameter scaled down); grain-steps per second counted per DEM sub-step, and
//!   contact evaluations per second (each pair is evaluated by both its grains);
//! - `weir` (coupled): weir Case 1 at its shipped 5 mm, from the start (inflow, DEM,
//!   drag, lift, bed release, re-deposition off), with the share of each stage.
//!
//! ```text
//! cargo run --release -p scour-tools --bin bench -- [--case dam_break|sand_pile|weir|recording|all] [--steps 200]
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use clap::Parser;
use scour::prelude::*;
use scour_systems::dem::DemState;

/// Counts live and peak heap bytes.
struct CountingAllocator;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator and only adds bookkeeping.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: same contract as System::alloc.
        let ptr = unsafe { System.alloc(layout) };
        if !ptr.is_null() {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        ptr
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as System::dealloc.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[derive(Parser, Debug)]
#[command(about = "Benchmarks of scour: particle-steps per second and bytes per particle")]
struct Args {
    /// Which benchmark: dam_break, sand_pile, weir, recording or all.
    #[arg(long, default_value = "all")]
    case: String,
    /// Timed steps per case (after the warm-up).
    #[arg(long, default_value_t = 200)]
    steps: u64,
    /// Target fluid particle counts of the dam break.
    #[arg(long, value_delimiter = ',', default_value = "10000,40000,160000")]
    sizes: Vec<usize>,
    /// Target grain counts of the sand pile.
    #[arg(long, value_delimiter = ',', default_value = "10000,50000")]
    grains: Vec<usize>,
    /// Thread counts.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Dam break with the Verlet lists (`numerics.neighbor_lists`) on, off, or both.
    #[arg(long, value_delimiter = ',', default_value = "true")]
    neighbor_lists: Vec<bool>,
    /// Simulated time (s) that the dam break runs before the timed steps (at least ten
    /// steps). From the initial lattice, which neighbours lie within a radius repeats
    /// from particle to particle and the pair loops' branches are predicted; after the
    /// collapse (0.1 s) the water is disordered, as in a real run.
    #[arg(long, default_value_t = 0.0)]
    warm_up_s: f64,
    /// Sand pile with the `rolling_resistance` effect (its default parameters) off,
    /// on, or both.
    #[arg(long, value_delimiter = ',', default_value = "false")]
    rolling_resistance: Vec<bool>,
    /// Dam break with the `turbulence` effect: `none`, `mixing_length`,
    /// `smagorinsky`, or several.
    #[arg(long, value_delimiter = ',', default_value = "none")]
    turbulence: Vec<String>,
    /// Dam break with the `particle_shifting` effect: `none`, `keep` (the velocities
    /// kept), `carry` (carried by the Taylor step), or several.
    #[arg(long, value_delimiter = ',', default_value = "none")]
    shifting: Vec<String>,
}

const COLUMN_WIDTH_M: f64 = 0.146;
const SOUND_SPEED_M_S: f64 = 30.0;
const COURANT: f64 = 0.08;

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if args.case == "dam_break" || args.case == "all" {
        dam_break(&args)?;
    }
    if args.case == "sand_pile" || args.case == "all" {
        sand_pile(&args)?;
    }
    if args.case == "weir" || args.case == "all" {
        weir(&args)?;
    }
    if args.case == "recording" || args.case == "all" {
        recording(&args)?;
    }
    Ok(())
}

/// The dam break at about 40 k fluid particles, observed every 10 steps with a
/// particle frame every 20, with and without the recorder: the recorder's share of
/// the step time and the bytes of `recording.mcap` per particle per frame.
fn recording(args: &Args) -> anyhow::Result<()> {
    let spacing = COLUMN_WIDTH_M / 141.0;
    let dt = COURANT * spacing / SOUND_SPEED_M_S;
    let directory = std::env::temp_dir().join("scour-bench-recording");
    std::fs::create_dir_all(&directory)?;
    println!(
        "\n| threads | steps | without recorder (s) | with recorder (s) | recording share | bytes/particle/frame |"
    );
    println!("|---:|---:|---:|---:|---:|---:|");
    for &threads in &args.threads {
        let mut timings = Vec::new();
        for with_recorder in [false, true] {
            let overrides = vec![
                format!("numerics.particle_spacing_m={spacing}"),
                format!("numerics.time_step_s={dt}"),
                format!("output.interval_s={}", 10.0 * dt),
                format!("output.recording.particles_interval_s={}", 20.0 * dt),
            ];
            let steps = args.steps;
            let dir = directory.clone();
            let drop_recorder = move |scene: &mut Scene| {
                if !with_recorder {
                    scene.effects.retain(|e| e != "recorder");
                }
            };
            let ((seconds, frames, particles), _) = measured(
                threads,
                "dam_break.ron",
                overrides,
                drop_recorder,
                move |simulation| {
                    simulation.set_output_directory(dir);
                    simulation.observe();
                    let started = Instant::now();
                    for step in 1..=steps {
                        simulation.step();
                        if step % 10 == 0 {
                            simulation.observe();
                        }
                    }
                    simulation.finish(scour::run_info::RunOutcome {
                        status: "completed".into(),
                        ..Default::default()
                    });
                    (
                        started.elapsed().as_secs_f64(),
                        1 + steps / 20,
                        simulation.particle_count(),
                    )
                },
            )?;
            timings.push((seconds, frames, particles));
        }
        let bytes = std::fs::metadata(directory.join("recording.mcap"))?.len() as f64;
        let (without, with) = (timings[0].0, timings[1].0);
        println!(
            "| {threads} | {} | {without:.3} | {with:.3} | {:.1} % | {:.2} |",
            args.steps,
            (with - without) / without * 100.0,
            bytes / (timings[1].1 as f64 * timings[1].2 as f64)
        );
    }
    Ok(())
}

fn scene(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes")
        .join(name)
}

/// Heap of one benchmark (bytes): the peak over build and run, and what is live at
/// the end of the run (the simulation's working set).
struct Heap {
    peak: usize,
    live: usize,
}

/// Builds a scene with `overrides` inside a pool of `threads`, runs `run` on it, and
/// returns its result with its heap.
fn measured<T: Send>(
    threads: usize,
    scene_name: &str,
    overrides: Vec<String>,
    edit: impl FnOnce(&mut Scene) + Send,
    run: impl FnOnce(&mut Simulation) -> T + Send,
) -> anyhow::Result<(T, Heap)> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    scour_systems::parallel::install_polling(&pool, || {
        let base = LIVE.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let mut source = SceneSource::load(&scene(scene_name))?;
        source.apply_overrides(&overrides)?;
        edit(&mut source.scene);
        let mut simulation = Simulation::new(source, &Registry::with_builtin_effects())?;
        let result = run(&mut simulation);
        let heap = Heap {
            peak: PEAK.load(Ordering::Relaxed).saturating_sub(base),
            live: LIVE.load(Ordering::Relaxed).saturating_sub(base),
        };
        Ok((result, heap))
    })
}

/// The stages that took at least 1 % of the profiled steps, with their shares.
fn stage_shares(simulation: &Simulation) -> String {
    simulation
        .profile()
        .unwrap_or_default()
        .iter()
        .filter(|line| line.fraction >= 0.01)
        .map(|line| format!("{} {:.0} %", line.stage, 100.0 * line.fraction))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Wall time (s) of one neighbour-grid build with its re-sort and Verlet lists,
/// forced at the current state.
fn timed_neighbor_build(simulation: &mut Simulation) -> f64 {
    use scour_systems::neighbors::{NeighborGrid, refresh_neighbor_grid};
    use scour_systems::particles::ParticleBuffers;
    let world = simulation.world_mut();
    let mut neighbors = world
        .remove_resource::<NeighborGrid>()
        .expect("the engine's grid");
    neighbors.force_rebuild = true;
    let started = Instant::now();
    refresh_neighbor_grid(&mut world.resource_mut::<ParticleBuffers>(), &mut neighbors);
    let seconds = started.elapsed().as_secs_f64();
    world.insert_resource(neighbors);
    seconds
}

/// Neighbour-grid (and Verlet-list) builds so far.
fn neighbor_builds(simulation: &Simulation) -> u64 {
    simulation
        .world()
        .resource::<scour_systems::neighbors::NeighborGrid>()
        .builds
}

fn dam_break(args: &Args) -> anyhow::Result<()> {
    if let Some(bad) = args
        .shifting
        .iter()
        .find(|s| !matches!(s.as_str(), "none" | "keep" | "carry"))
    {
        anyhow::bail!("--shifting: `{bad}` is none of none, keep, carry");
    }
    println!(
        "| fluid particles | all particles | lists | turbulence | shifting | threads | steps | ms/step | particle-steps/s (all) | fluid particle-steps/s | peak bytes/particle | live bytes/particle | neighbour builds in the steps | ms/build | stages (share of the step) | timed from t (s) |"
    );
    println!("|---:|---:|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|");
    for &target in &args.sizes {
        // The column holds (L/l0) × (2L/l0) particles.
        let per_width = (target as f64 / 2.0).sqrt().round();
        let spacing = COLUMN_WIDTH_M / per_width;
        let dt = COURANT * spacing / SOUND_SPEED_M_S;
        for (((&lists, &threads), turbulence), shifting) in args
            .neighbor_lists
            .iter()
            .flat_map(|lists| args.threads.iter().map(move |threads| (lists, threads)))
            .flat_map(|pair| args.turbulence.iter().map(move |t| (pair, t)))
            .flat_map(|triple| args.shifting.iter().map(move |s| (triple, s)))
        {
            let overrides = vec![
                format!("numerics.particle_spacing_m={spacing}"),
                format!("numerics.time_step_s={dt}"),
                format!("numerics.neighbor_lists={lists}"),
            ];
            let steps = args.steps;
            let (measurement, heap) = measured(
                threads,
                "dam_break.ron",
                overrides,
                |scene: &mut Scene| {
                    if turbulence != "none" {
                        scene.effects.push("turbulence".into());
                        scene.parameters.insert(
                            "turbulence".into(),
                            ron::from_str(&format!("(model: {turbulence:?})"))
                                .expect("a model name"),
                        );
                    }
                    if shifting != "none" {
                        scene.effects.push("particle_shifting".into());
                        scene.parameters.insert(
                            "particle_shifting".into(),
                            ron::from_str(&format!("(carry_velocity: {})", shifting == "carry"))
                                .expect("a section"),
                        );
                    }
                },
                |simulation| {
                    let warm_up_steps = ((args.warm_up_s / dt).ceil() as u64).max(10);
                    for _ in 0..warm_up_steps {
                        simulation.step();
                    }
                    simulation.enable_profiling();
                    let builds = neighbor_builds(simulation);
                    let from_s = simulation.time_s();
                    let started = Instant::now();
                    for _ in 0..steps {
                        simulation.step();
                    }
                    (
                        started.elapsed().as_secs_f64(),
                        simulation.particle_count(),
                        simulation.initial_counts()[0],
                        neighbor_builds(simulation) - builds,
                        stage_shares(simulation),
                        timed_neighbor_build(simulation),
                        from_s,
                    )
                },
            )?;
            let (seconds, all, fluid, builds, stages, build_seconds, from_s) = measurement;
            let lists = if lists { "on" } else { "off" };
            println!(
                "| {fluid} | {all} | {} | {turbulence} | {shifting} | {threads} | {steps} | {:.3} | {:.3e} | {:.3e} | {:.0} | {:.0} | {builds} | {:.3} | {stages} | {from_s:.3} |",
                lists,
                seconds * 1e3 / steps as f64,
                all as f64 * steps as f64 / seconds,
                fluid as f64 * steps as f64 / seconds,
                heap.peak as f64 / all as f64,
                heap.live as f64 / all as f64,
                build_seconds * 1e3
            );
        }
    }
    Ok(())
}

/// Weir Case 1, coupled, with the profile's share per stage.
fn weir(args: &Args) -> anyhow::Result<()> {
    println!(
        "\n| particles | threads | steps | ms/step | particle-steps/s | peak bytes/particle | stages (share of the step) |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---|");
    for &threads in &args.threads {
        let steps = args.steps;
        let ((seconds, particles, stages), heap) = measured(
            threads,
            "weir_case1.ron",
            Vec::new(),
            |_| {},
            |simulation| {
                for _ in 0..10 {
                    simulation.step();
                }
                simulation.enable_profiling();
                let started = Instant::now();
                let mut particle_steps = 0usize;
                for _ in 0..steps {
                    simulation.step();
                    particle_steps += simulation.particle_count();
                }
                let seconds = started.elapsed().as_secs_f64();
                let stages = stage_shares(simulation);
                (seconds, particle_steps as f64 / steps as f64, stages)
            },
        )?;
        println!(
            "| {particles:.0} | {threads} | {steps} | {:.3} | {:.3e} | {:.0} | {stages} |",
            seconds * 1e3 / steps as f64,
            particles * steps as f64 / seconds,
            heap.peak as f64 / particles
        );
    }
    Ok(())
}

fn sand_pile(args: &Args) -> anyhow::Result<()> {
    // The shipped pile holds 323 grains of 5 mm; the diameter sets the count.
    const PILE_GRAINS: f64 = 323.0;
    println!(
        "\n| grains | all particles | rolling resistance | threads | DEM sub-steps | ms/step | grain-steps/s | contact evaluations/s | peak bytes/particle |"
    );
    println!("|---:|---:|---|---:|---:|---:|---:|---:|---:|");
    for &target in &args.grains {
        let diameter = 0.005 * (PILE_GRAINS / target as f64).sqrt();
        for (&threads, &rolling) in args
            .threads
            .iter()
            .flat_map(|t| args.rolling_resistance.iter().map(move |r| (t, r)))
        {
            let overrides = vec![
                format!("materials.sand.diameter_m={diameter}"),
                format!("numerics.particle_spacing_m={diameter}"),
                format!("numerics.time_step_s={}", 2.0 * diameter * 1e-2),
            ];
            let steps = args.steps;
            let ((seconds, grains, substeps, evaluations, all), heap) = measured(
                threads,
                "sand_pile.ron",
                overrides,
                |scene| {
                    if rolling {
                        scene.effects.push("rolling_resistance".into());
                    }
                },
                |simulation| {
                    // Warm up into the collapse, when grains press on each other.
                    for _ in 0..200 {
                        simulation.step();
                    }
                    let dem = simulation.world().resource::<DemState>();
                    let (grains, substeps) = (dem.grains() as u64, dem.substeps as u64);
                    let mut evaluations = 0u64;
                    let mut seconds = 0.0;
                    for _ in 0..steps {
                        let started = Instant::now();
                        simulation.step();
                        seconds += started.elapsed().as_secs_f64();
                        let dem = simulation.world().resource::<DemState>();
                        evaluations +=
                            dem.history.iter().map(|h| h.len() as u64).sum::<u64>() * substeps;
                    }
                    (
                        seconds,
                        grains,
                        substeps,
                        evaluations,
                        simulation.particle_count(),
                    )
                },
            )?;
            println!(
                "| {grains} | {all} | {} | {threads} | {substeps} | {:.3} | {:.3e} | {:.3e} | {:.0} |",
                if rolling { "on" } else { "off" },
                seconds * 1e3 / steps as f64,
                (grains * steps * substeps) as f64 / seconds,
                evaluations as f64 / seconds,
                heap.peak as f64 / all as f64
            );
        }
    }
    Ok(())
}
