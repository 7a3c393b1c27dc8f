//! Benchmark of the water model: the Koshizuka–Oka dam break at about 10 k, 40 k and
//! 160 k fluid particles, with 1 and 2 threads.
//!
//! Reports particle-steps per second (all particles, walls included, and fluid only),
//! the time per step, and the peak heap per particle measured by a counting allocator
//! over the build and the steps.
//!
//! ```text
//! cargo run --release -p scour-tools --bin bench -- [--steps 200] [--sizes 10000,40000,160000]
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use clap::Parser;
use scour::prelude::*;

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
#[command(about = "Dam-break benchmark of scour: particle-steps per second and bytes per particle")]
struct Args {
    /// Timed steps per case (after 10 warm-up steps).
    #[arg(long, default_value_t = 200)]
    steps: u64,
    /// Target fluid particle counts.
    #[arg(long, value_delimiter = ',', default_value = "10000,40000,160000")]
    sizes: Vec<usize>,
    /// Thread counts.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
}

const COLUMN_WIDTH_M: f64 = 0.146;
const SOUND_SPEED_M_S: f64 = 30.0;
const COURANT: f64 = 0.08;

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let scene_path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/dam_break.ron");
    println!(
        "| fluid particles | all particles | threads | steps | ms/step | particle-steps/s (all) | fluid particle-steps/s | peak bytes/particle |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &target in &args.sizes {
        // The column holds (L/l0) × (2L/l0) particles.
        let per_width = ((target as f64 / 2.0).sqrt()).round();
        let spacing = COLUMN_WIDTH_M / per_width;
        let dt = COURANT * spacing / SOUND_SPEED_M_S;
        for &threads in &args.threads {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()?;
            let row = pool.install(|| -> anyhow::Result<String> {
                let base = LIVE.load(Ordering::Relaxed);
                PEAK.store(base, Ordering::Relaxed);
                let mut source = SceneSource::load(&scene_path)?;
                source.apply_overrides(&[
                    format!("numerics.particle_spacing_m={spacing}"),
                    format!("numerics.time_step_s={dt}"),
                ])?;
                let mut simulation = Simulation::new(source, &Registry::with_builtin_effects())?;
                for _ in 0..10 {
                    simulation.step();
                }
                let started = Instant::now();
                for _ in 0..args.steps {
                    simulation.step();
                }
                let seconds = started.elapsed().as_secs_f64();
                let peak = PEAK.load(Ordering::Relaxed) - base;
                let all = simulation.particle_count();
                let fluid = simulation.initial_counts()[0];
                Ok(format!(
                    "| {fluid} | {all} | {threads} | {} | {:.3} | {:.3e} | {:.3e} | {:.0} |",
                    args.steps,
                    seconds * 1e3 / args.steps as f64,
                    all as f64 * args.steps as f64 / seconds,
                    fluid as f64 * args.steps as f64 / seconds,
                    peak as f64 / all as f64
                ))
            })?;
            println!("{row}");
        }
    }
    Ok(())
}
