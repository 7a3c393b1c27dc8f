//! Checkpoint and resume: a run that stops — at its end time, by Ctrl-C, or killed
//! outright — and is resumed writes the same outputs as a run that never stopped.
//!
//! The case is weir Case 1 (inflow, outfall, DEM, drag, lift, bed release) with
//! re-deposition added, so that every kind of run state is exercised: the inflow's
//! travelled distance and ids, the DEM contact history, released and re-bound grains,
//! the buffers' cell order and the neighbour grid.
//!
//! `metrics.csv`, `bed_profile.csv` and `recording.mcap` must be byte-identical (the
//! recorder puts the summary's schema and channel records, which `mcap` 0.24 writes in
//! `HashMap` order, in id order).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use common::{repo_path, scene, scratch_dir};
use scour::prelude::*;

const END_S: f64 = 0.3;
const CHECKPOINT_S: f64 = 0.1;

fn weir_with_redeposition() -> SceneSource {
    let mut source = scene("scenes/weir_case1.ron");
    source.scene.effects.push("redeposition".into());
    source.scene.output.checkpoint_interval_s = Some(CHECKPOINT_S);
    source
}

fn options(out_dir: PathBuf, until_s: f64) -> RunOptions {
    RunOptions {
        out_dir,
        until_s: Some(until_s),
        progress: Progress::Quiet,
        threads: 2,
        profile: false,
        live: None,
    }
}

fn run_to(source: SceneSource, out: &Path, until_s: f64) -> Summary {
    let mut simulation =
        Simulation::new(source, &Registry::with_builtin_effects()).expect("valid scene");
    run(&mut simulation, &options(out.to_owned(), until_s)).expect("the run writes its outputs")
}

/// The part of an MCAP file before its summary section (from the footer).
fn data_section(file: &[u8]) -> &[u8] {
    // Footer: opcode (1), length (8), summary_start (8), summary_offset_start (8),
    // crc (4); then the 8-byte magic.
    let footer = file.len() - 8 - 29;
    assert_eq!(file[footer], 0x02, "not a finished MCAP file");
    let start = u64::from_le_bytes(file[footer + 9..footer + 17].try_into().unwrap());
    &file[..start as usize]
}

fn assert_same_outputs(reference: &Path, resumed: &Path) {
    for name in ["metrics.csv", "bed_profile.csv"] {
        let a = std::fs::read(reference.join(name)).unwrap();
        let b = std::fs::read(resumed.join(name)).unwrap();
        assert!(
            a == b,
            "{name} of the resumed run differs from the uninterrupted one ({} vs {} bytes)",
            b.len(),
            a.len()
        );
    }
    let a = std::fs::read(reference.join("recording.mcap")).unwrap();
    let b = std::fs::read(resumed.join("recording.mcap")).unwrap();
    assert!(
        data_section(&a) == data_section(&b),
        "the recording's messages and chunks differ"
    );
    let summary = |file: &[u8]| mcap::Summary::read(file).unwrap().expect("a summary");
    assert!(
        summary(&a) == summary(&b),
        "the recordings' summaries hold different records"
    );
    assert!(
        a == b,
        "the recordings differ in the order of their summary records"
    );
    assert!(
        !resumed.join("recording.mcap.resumed").exists(),
        "the previous recording was not cleaned up"
    );
}

/// The uninterrupted reference run, made once per test binary.
fn reference() -> PathBuf {
    static REFERENCE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    REFERENCE
        .get_or_init(|| {
            let out = scratch_dir("checkpoint_reference");
            let summary = run_to(weir_with_redeposition(), &out, END_S);
            assert_eq!(summary.status, RunStatus::Completed);
            out
        })
        .clone()
}

#[test]
fn a_run_extended_from_its_end_equals_one_run_to_the_later_end() {
    let out = scratch_dir("checkpoint_extended");
    // 0.15 s is not a checkpoint time: the end writes its own checkpoint.
    run_to(weir_with_redeposition(), &out, 0.15);
    let summary = resume(
        &Registry::with_builtin_effects(),
        &options(out.clone(), END_S),
    )
    .expect("the run resumes");
    assert_eq!(summary.status, RunStatus::Completed);
    assert_eq!(summary.steps, (END_S / 5e-5).round() as u64);
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let redeposited = metrics.lines().last().unwrap();
    println!("last row: {redeposited}");
    assert_same_outputs(&reference(), &out);
}

fn scour_run(out: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_scour"))
        .args([
            "run",
            "--quiet",
            "--threads",
            "2",
            "--until",
            &END_S.to_string(),
        ])
        .args([
            "--set",
            &format!("output.checkpoint_interval_s={CHECKPOINT_S}"),
        ])
        .arg("--out")
        .arg(out)
        .arg(repo_path("scenes/weir_case1.ron"))
        .spawn()
        .expect("scour runs")
}

fn scour_resume(out: &Path) {
    let status = Command::new(env!("CARGO_BIN_EXE_scour"))
        .args(["resume", "--quiet", "--threads", "1"])
        .arg(out)
        .status()
        .unwrap();
    assert!(status.success(), "scour resume failed");
}

/// Waits until the run's metrics hold more than `rows` rows (failing after a while).
fn wait_for_rows(out: &Path, rows: usize) {
    let started = Instant::now();
    let count =
        || std::fs::read_to_string(out.join("metrics.csv")).map_or(0, |t| t.lines().count());
    while count() <= rows {
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "the run does not progress"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The reference of the command-line tests: the shipped scene, uninterrupted.
fn cli_reference() -> PathBuf {
    static REFERENCE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    REFERENCE
        .get_or_init(|| {
            let out = scratch_dir("checkpoint_cli_reference");
            assert!(scour_run(&out).wait().unwrap().success());
            out
        })
        .clone()
}

#[test]
fn a_run_killed_after_a_checkpoint_resumes_to_the_same_outputs() {
    let reference = cli_reference();
    let out = scratch_dir("checkpoint_killed");
    let mut child = scour_run(&out);
    // Header, t = 0, …, 0.1 (the first checkpoint), 0.15: rows after the checkpoint
    // that the resumed run must drop and write again.
    wait_for_rows(&out, 5);
    child.kill().unwrap(); // SIGKILL: nothing is finished, the recording has no summary.
    child.wait().unwrap();
    assert!(
        !out.join("summary.json").exists(),
        "the run ended before it was killed; the test proves nothing"
    );
    assert!(out.join("checkpoint.bin").exists());
    scour_resume(&out);
    assert_same_outputs(&reference, &out);
}

#[test]
fn a_run_stopped_by_ctrl_c_resumes_to_the_same_outputs() {
    let reference = cli_reference();
    let out = scratch_dir("checkpoint_sigint");
    let mut child = scour_run(&out);
    wait_for_rows(&out, 3);
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "interrupted");
    // One thread now, two before: the results do not depend on it.
    scour_resume(&out);
    assert_same_outputs(&reference, &out);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed");
}

#[test]
fn resuming_a_finished_run_without_a_later_end_is_refused_and_touches_nothing() {
    let out = scratch_dir("checkpoint_finished");
    run_to(weir_with_redeposition(), &out, 0.05);
    let files = ["metrics.csv", "bed_profile.csv", "recording.mcap"];
    let before: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    let error = resume(
        &Registry::with_builtin_effects(),
        &options(out.clone(), 0.05),
    )
    .expect_err("nothing to run");
    assert!(format!("{error:#}").contains("--until"), "{error:#}");
    for (file, bytes) in files.iter().zip(&before) {
        assert_eq!(
            &std::fs::read(out.join(file)).unwrap(),
            bytes,
            "{file} changed"
        );
    }
}

#[test]
fn resume_refuses_a_directory_without_a_checkpoint_and_a_cut_output() {
    let out = scratch_dir("checkpoint_refused");
    let error = resume(
        &Registry::with_builtin_effects(),
        &options(out.clone(), END_S),
    )
    .expect_err("nothing to resume");
    assert!(format!("{error:#}").contains("checkpoint.bin"), "{error:#}");
    run_to(weir_with_redeposition(), &out, 0.1);
    std::fs::write(out.join("metrics.csv"), "time_s\n").unwrap();
    let error = resume(
        &Registry::with_builtin_effects(),
        &options(out.clone(), END_S),
    )
    .expect_err("metrics.csv was cut");
    let message = format!("{error:#}");
    assert!(
        message.contains("metrics.csv") && message.contains("fewer than"),
        "{message}"
    );
}

/// Regression: a truncated or damaged checkpoint was reported as "not a checkpoint of
/// this version"; it is now told apart by its checksum, and nothing is touched.
#[test]
fn a_truncated_or_corrupt_checkpoint_is_named_so_and_touches_nothing() {
    let out = scratch_dir("checkpoint_corrupt");
    run_to(weir_with_redeposition(), &out, 0.05);
    let path = out.join("checkpoint.bin");
    let intact = std::fs::read(&path).unwrap();
    let metrics = std::fs::read(out.join("metrics.csv")).unwrap();
    let mut flipped = intact.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x40;
    for (what, bytes) in [
        ("truncated", intact[..intact.len() - 100].to_vec()),
        ("one bit flipped", flipped),
    ] {
        std::fs::write(&path, &bytes).unwrap();
        let error = resume(
            &Registry::with_builtin_effects(),
            &options(out.clone(), END_S),
        )
        .expect_err(what);
        let message = format!("{error:#}");
        assert!(
            message.contains("corrupt or truncated (checksum mismatch)"),
            "{what}: {message}"
        );
        assert_eq!(
            std::fs::read(&path).unwrap(),
            bytes,
            "{what}: checkpoint rewritten"
        );
        assert_eq!(
            std::fs::read(out.join("metrics.csv")).unwrap(),
            metrics,
            "{what}: metrics.csv touched"
        );
    }
    std::fs::write(&path, b"not a checkpoint at all").unwrap();
    let error = resume(
        &Registry::with_builtin_effects(),
        &options(out.clone(), END_S),
    )
    .expect_err("another file");
    assert!(
        format!("{error:#}").contains("is not a scour checkpoint"),
        "{error:#}"
    );
}

/// A plug-in whose run state is `S`.
struct Counting<S>(std::marker::PhantomData<S>);

#[derive(bevy_ecs::prelude::Resource, Default, serde::Serialize, serde::Deserialize)]
struct CountV1(u64);

#[derive(bevy_ecs::prelude::Resource, Default, serde::Serialize, serde::Deserialize)]
struct CountV2(u64);

impl<S> Plugin for Counting<S>
where
    S: bevy_ecs::prelude::Resource + Default + serde::Serialize + serde::de::DeserializeOwned,
{
    fn effect(&self) -> &'static str {
        "counting"
    }
    fn summary(&self) -> &'static str {
        "a counter (test)"
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        builder.world.insert_resource(S::default());
        builder.checkpoint::<S>();
    }
}

fn registry_with<S>() -> Registry
where
    S: bevy_ecs::prelude::Resource + Default + serde::Serialize + serde::de::DeserializeOwned,
{
    let mut registry = Registry::with_builtin_effects();
    registry.register(Counting::<S>(std::marker::PhantomData));
    registry
}

#[test]
fn resume_refuses_a_checkpoint_of_other_plug_ins() {
    let out = scratch_dir("checkpoint_other_plugins");
    let mut source = weir_with_redeposition();
    source.scene.effects.push("counting".into());
    let mut simulation = Simulation::new(source, &registry_with::<CountV1>()).unwrap();
    run(&mut simulation, &options(out.clone(), 0.05)).unwrap();
    drop(simulation);
    // The same effect, in a version whose state is another type.
    let error = resume(&registry_with::<CountV2>(), &options(out.clone(), END_S))
        .expect_err("the state does not match");
    let message = format!("{error:#}");
    assert!(
        message.contains("CountV2") && message.contains("plug-ins"),
        "{message}"
    );
    // The plug-in missing altogether: the scene itself is refused.
    let error = resume(&Registry::with_builtin_effects(), &options(out, END_S))
        .expect_err("unknown effect");
    assert!(format!("{error:#}").contains("counting"), "{error:#}");
}

/// The periodic open channel (`scenes/open_channel.ron`: the seam, the turbulence
/// closure, the uniform-flow measurements and their running profile), run to 0.2 s
/// and resumed to 0.4 s, writes the bytes of one run to 0.4 s: `metrics.csv`,
/// `velocity_profile.csv` and the recording.
#[test]
fn a_periodic_channel_resumed_across_its_checkpoint_equals_one_run() {
    let channel = || {
        let mut source = scene("scenes/open_channel.ron");
        source
            .apply_overrides(&[
                "parameters.uniform_flow_metrics.averaging_from_s=0.1".into(),
                "output.recording.particles_interval_s=0.1".into(),
            ])
            .unwrap();
        source.scene.output.checkpoint_interval_s = Some(0.1);
        source
    };
    let reference = scratch_dir("checkpoint_channel_reference");
    run_to(channel(), &reference, 0.4);
    let out = scratch_dir("checkpoint_channel_resumed");
    run_to(channel(), &out, 0.2);
    let summary = resume(
        &Registry::with_builtin_effects(),
        &options(out.clone(), 0.4),
    )
    .expect("the run resumes");
    assert_eq!(summary.status, RunStatus::Completed);
    for name in ["metrics.csv", "velocity_profile.csv", "recording.mcap"] {
        let a = std::fs::read(reference.join(name)).unwrap();
        let b = std::fs::read(out.join(name)).unwrap();
        assert!(a == b, "{name} of the resumed channel differs");
    }
    let profile = std::fs::read_to_string(out.join("velocity_profile.csv")).unwrap();
    assert!(profile.lines().count() > 5, "{profile}");
}

/// The bedload channel with the near-bed bursts of `bed_fluctuation` (each grain's
/// Ornstein–Uhlenbeck state and the forcing's means in the checkpoint; the draws by
/// seed, grain and step), the wall reaction spread over 3 d by exposure, run to
/// 0.05 s and resumed to 0.1 s, writes the `metrics.csv` of one run to 0.1 s.
#[test]
fn a_bedload_channel_with_bursts_resumed_across_its_checkpoint_equals_one_run() {
    let channel = || {
        let mut source = scene("scenes/bedload.ron");
        source
            .apply_overrides(&[
                "coupling.bed_forcing_smoothing_d=3".into(),
                "coupling.bed_forcing_exposure_weighted=true".into(),
                "output.interval_s=0.01".into(),
            ])
            .unwrap();
        source.scene.effects.push("bed_fluctuation".into());
        source.scene.output.checkpoint_interval_s = Some(0.05);
        source
    };
    let reference = scratch_dir("checkpoint_bursts_reference");
    run_to(channel(), &reference, 0.1);
    let out = scratch_dir("checkpoint_bursts_resumed");
    run_to(channel(), &out, 0.05);
    let summary = resume(
        &Registry::with_builtin_effects(),
        &options(out.clone(), 0.1),
    )
    .expect("the run resumes");
    assert_eq!(summary.status, RunStatus::Completed);
    let a = std::fs::read(reference.join("metrics.csv")).unwrap();
    let b = std::fs::read(out.join("metrics.csv")).unwrap();
    assert!(a == b, "metrics.csv of the resumed channel differs");
}
