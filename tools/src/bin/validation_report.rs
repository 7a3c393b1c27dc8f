//! Validation report of the water model, printed as Markdown for the README:
//!
//! - dam break (Koshizuka & Oka 1996): surge front x/L against the data at L/20,
//!   L/40 and L/80, and at L/20 for three time steps;
//! - still tank: time-averaged pressure over the depth at 20 mm and 10 mm.
//!
//! ```text
//! cargo run --release -p scour-tools --bin validation_report > validation.md
//! ```
//! L/80 takes a few minutes on two cores.

use std::path::{Path, PathBuf};

use scour::prelude::*;
use scour::scene::Probe;

const COLUMN_WIDTH_M: f64 = 0.146;
const RHO_G: f64 = 1000.0 * 9.81;

fn repo(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(relative)
}

fn run(
    scene: &str,
    overrides: &[String],
    edit: impl FnOnce(&mut Scene),
    until_s: f64,
) -> anyhow::Result<TimeSeries> {
    let mut source = SceneSource::load(&repo(scene))?;
    source.apply_overrides(overrides)?;
    edit(&mut source.scene);
    let mut simulation = Simulation::new(source, &Registry::with_builtin_effects())?;
    let series = simulate(&mut simulation, until_s);
    anyhow::ensure!(
        simulation.instability().is_none(),
        "unstable: {:?}",
        simulation.instability()
    );
    Ok(series)
}

fn dam_break(
    label: &str,
    divisions: f64,
    courant: f64,
    data: &[(f64, f64)],
) -> anyhow::Result<Vec<String>> {
    let spacing = COLUMN_WIDTH_M / divisions;
    let dt = courant * spacing / 30.0;
    let started = std::time::Instant::now();
    let series = run(
        "scenes/dam_break.ron",
        &[
            format!("numerics.particle_spacing_m={spacing}"),
            format!("numerics.time_step_s={dt}"),
        ],
        |_| {},
        0.26,
    )?;
    let scale = (2.0 * 9.81 / COLUMN_WIDTH_M).sqrt();
    let mut cells = vec![label.to_owned(), format!("{courant}")];
    let mut worst: f64 = 0.0;
    for &(t, z) in data {
        let front = series.at_time("front_x_m", t / scale).unwrap_or(f64::NAN) / COLUMN_WIDTH_M;
        worst = worst.max(((front - z) / z).abs());
        cells.push(format!("{front:.3} ({:+.1} %)", (front - z) / z * 100.0));
    }
    cells.push(format!("{:.1} %", worst * 100.0));
    cells.push(format!("{:.0} s", started.elapsed().as_secs_f64()));
    Ok(cells)
}

fn main() -> anyhow::Result<()> {
    let data = scour::study::koshizuka_oka();
    println!("### Dam break: surge front x/L (gap to Koshizuka & Oka 1996)\n");
    let mut header = vec!["spacing".to_owned(), "Courant c·Δt/l0".to_owned()];
    header.extend(data.iter().map(|(t, z)| format!("T = {t:.2} (exp {z:.3})")));
    header.extend(["worst |gap|".to_owned(), "wall time".to_owned()]);
    println!("| {} |", header.join(" | "));
    println!("|{}|", vec!["---"; header.len()].join("|"));
    for (label, divisions, courant) in [
        ("L/20", 20.0, 0.16),
        ("L/20", 20.0, 0.08),
        ("L/20", 20.0, 0.04),
        ("L/40", 40.0, 0.08),
        ("L/80", 80.0, 0.08),
    ] {
        println!(
            "| {} |",
            dam_break(label, divisions, courant, &data)?.join(" | ")
        );
    }

    println!("\n### Still tank: time-averaged pressure over the depth (2-3 s)\n");
    let heights = [0.02, 0.06, 0.10, 0.14, 0.18, 0.22, 0.26];
    println!("| y (m) | ρ g (h − y) (Pa) | l0 = 20 mm | l0 = 10 mm |");
    println!("|---:|---:|---:|---:|");
    let mut columns = Vec::new();
    for spacing in [0.02, 0.01] {
        let series = run(
            "scenes/hydrostatic.ron",
            &[
                format!("numerics.particle_spacing_m={spacing}"),
                format!("numerics.time_step_s={}", spacing * 1e-2),
            ],
            |scene| {
                scene.probes = heights
                    .iter()
                    .enumerate()
                    .map(|(k, &y)| Probe::Pressure {
                        name: format!("p{k}"),
                        at: (0.20, y),
                    })
                    .collect();
            },
            3.0,
        )?;
        columns.push(
            (0..heights.len())
                .map(|k| {
                    series
                        .mean_between(&format!("p{k}"), 2.0, 3.01)
                        .unwrap_or(f64::NAN)
                })
                .collect::<Vec<_>>(),
        );
    }
    for (k, y) in heights.iter().enumerate() {
        let exact = RHO_G * (0.30 - y);
        let cell = |p: f64| format!("{p:.0} ({:+.1} %)", (p / exact - 1.0) * 100.0);
        println!(
            "| {y:.2} | {exact:.0} | {} | {} |",
            cell(columns[0][k]),
            cell(columns[1][k])
        );
    }
    Ok(())
}
