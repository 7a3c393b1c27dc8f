//! Helpers shared by the integration tests.
#![allow(dead_code, reason = "each test binary uses a subset")]

pub mod grains;
pub mod python;

use std::path::PathBuf;

use scour::prelude::*;

/// Path of a file in the repository.
pub fn repo_path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// Loads a shipped scene.
pub fn scene(relative: &str) -> SceneSource {
    SceneSource::load(&repo_path(relative)).expect("shipped scenes load")
}

/// What `scour check SCENE` prints (the scene relative to the repository), after
/// checking that it succeeds; panics naming any of `needles` that it lacks.
pub fn assert_check_prints(scene: &str, needles: &[&str]) {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_scour"))
        .args(["check", scene])
        .current_dir(repo_path(""))
        .output()
        .unwrap();
    assert!(output.status.success(), "scour check {scene} failed");
    let printed = String::from_utf8(output.stdout).unwrap();
    for needle in needles {
        assert!(
            printed.contains(needle),
            "`{needle}` missing from:\n{printed}"
        );
    }
}

/// Runs `f` in a rayon pool of `threads` threads.
pub fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Raises the kinematic viscosity of `source` by `k × 1e-7` of itself: a member of
/// an ensemble whose runs differ in their bits, not in any physics one can see.
pub fn perturb_viscosity(source: &mut SceneSource, k: usize) {
    let viscosity = source.scene.materials.water.kinematic_viscosity_m2_s;
    source
        .apply_overrides(&[format!(
            "materials.water.kinematic_viscosity_m2_s={}",
            viscosity * (1.0 + k as f64 * 1e-7)
        )])
        .unwrap();
}

/// The median (the middle value, for an odd count), the least and the largest of
/// `values`.
pub fn median_and_range(mut values: Vec<f64>) -> (f64, f64, f64) {
    values.sort_by(f64::total_cmp);
    (
        values[values.len() / 2],
        values[0],
        values[values.len() - 1],
    )
}

/// Asserts the water balance of an open channel at every output: particles emitted
/// = removed + present − initial, exactly.
pub fn assert_water_balance(series: &TimeSeries, what: &str) {
    let fluid = series.column("n_fluid");
    let (emitted, removed) = (
        series.column("n_inflow_total"),
        series.column("n_outflow_total"),
    );
    for k in 0..fluid.len() {
        assert_eq!(
            emitted[k],
            removed[k] + fluid[k] - fluid[0],
            "{what}: water balance broken at row {k}"
        );
    }
}

/// Builds the simulation and steps it to `until_s`, failing on instability.
pub fn simulate(source: SceneSource, until_s: f64) -> (Simulation, TimeSeries) {
    let mut simulation =
        Simulation::new(source, &Registry::with_builtin_effects()).expect("valid scene");
    let series = scour::series::simulate(&mut simulation, until_s);
    assert!(
        simulation.instability().is_none(),
        "unstable: {:?}",
        simulation.instability()
    );
    (simulation, series)
}

/// A fresh, empty directory under the target directory.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `scour run` on a shipped scene up to `until_s` with `threads` threads into
/// `out`, and returns the bytes of each of `files` written there.
pub fn run_outputs(
    scene: &str,
    until_s: f64,
    threads: usize,
    out: &std::path::Path,
    files: &[&str],
) -> Vec<Vec<u8>> {
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_scour"))
        .args([
            "run",
            "--quiet",
            "--until",
            &until_s.to_string(),
            "--threads",
            &threads.to_string(),
            "--out",
        ])
        .arg(out)
        .arg(repo_path(scene))
        .status()
        .expect("scour runs");
    assert!(status.success(), "scour run {scene} failed");
    files
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}")))
        .collect()
}

fn fnv1a(hash: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(hash, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// FNV-1a over every particle's id, position and velocity bits, in id order.
pub fn state_hash(simulation: &mut Simulation) -> u64 {
    use scour_systems::components::{ParticleId, Position, Velocity};
    let mut query = simulation
        .world_mut()
        .query::<(&ParticleId, &Position, &Velocity)>();
    let mut state: Vec<(u32, [u64; 4])> = query
        .iter(simulation.world())
        .map(|(id, x, u)| {
            (
                id.0,
                [
                    x.0.x.to_bits(),
                    x.0.y.to_bits(),
                    u.0.x.to_bits(),
                    u.0.y.to_bits(),
                ],
            )
        })
        .collect();
    state.sort_unstable_by_key(|s| s.0);
    state.iter().fold(0xcbf2_9ce4_8422_2325, |h, (id, bits)| {
        bits.iter().fold(fnv1a(h, &id.to_le_bytes()), |h, b| {
            fnv1a(h, &b.to_le_bytes())
        })
    })
}
