//! The recording, read as Foxglove reads it: `tools/python/check_recording.py` decodes
//! `recording.mcap` with the official readers and schemas (Python `mcap`,
//! `mcap-protobuf-support`, `foxglove-schemas-protobuf`, installed by this test into a
//! virtual environment under the target directory) and compares it with
//! `metrics.csv` and `summary.json`. A completed run, a run stopped by SIGINT half-way
//! and a run stopped by the stability monitor must all give valid, indexed files.

mod common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use common::python::python;
use common::{repo_path, scratch_dir};

fn check_recording(run_dir: &Path, status: &str) -> String {
    let output = Command::new(python())
        .arg(repo_path("tools/python/check_recording.py"))
        .arg(run_dir)
        .args(["--status", status])
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&output.stdout);
    println!("{report}");
    assert!(
        output.status.success(),
        "the recording does not read back:\n{report}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    report.into_owned()
}

/// The viewer-subset check can fail: it refuses a `["number", "null"]` union (what
/// the viewer rejected in `/metrics`), a `null` type and a nested `anyOf`, and accepts
/// one type per field.
#[test]
fn the_schema_check_refuses_what_the_viewer_cannot_parse() {
    let output = Command::new(python())
        .arg(repo_path("tools/python/check_recording.py"))
        .arg("--self-test")
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&output.stdout);
    println!("{report}");
    assert!(output.status.success(), "{report}");
    assert_eq!(report.matches("refused, ").count(), 3, "{report}");
}

fn scour() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scour"))
}

#[test]
fn completed_run_reads_back_with_foxglove_readers() {
    let out = scratch_dir("recording_completed").join("run");
    let status = scour()
        .args(["run", "--quiet", "--until", "0.1", "--out"])
        .arg(&out)
        .arg(repo_path("scenes/dam_break.ron"))
        .status()
        .unwrap();
    assert!(status.success());
    check_recording(&out, "completed");
    assert_layout_frames_the_domain(&out, "scenes/dam_break.ron", false);
}

#[test]
fn weir_recording_carries_the_bed_surface() {
    let out = scratch_dir("recording_weir").join("run");
    let status = scour()
        .args(["run", "--quiet", "--until", "0.2", "--out"])
        .arg(&out)
        .arg(repo_path("scenes/weir_case1.ron"))
        .status()
        .unwrap();
    assert!(status.success());
    let report = check_recording(&out, "completed");
    assert!(
        report.contains("ok: /bed: 5 foxglove.SceneUpdate messages"),
        "{report}"
    );
    assert!(
        report.contains("ok: /bed_profile: 5 JSON messages valid against their schema"),
        "{report}"
    );
    assert_layout_frames_the_domain(&out, "scenes/weir_case1.ron", true);
}

/// The run's `foxglove_layout.json`: its 2D camera, in a 6:5 panel (fitted) and a
/// 16:9 one, shows the whole domain; the view does not flip on zoom (phi away from 0), x is right; the frame's
/// axes and label are hidden; the plots are those of the scene.
fn assert_layout_frames_the_domain(run: &Path, scene: &str, scour: bool) {
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("foxglove_layout.json")).unwrap())
            .unwrap();
    let source = scour::scene::SceneSource::load(&repo_path(scene)).unwrap();
    let domain = &source.scene.domain;
    let panel = &layout["configById"]["3D!scour"];
    let camera = &panel["cameraState"];
    assert_eq!(camera["perspective"], false, "{camera}");
    // The aspect it is fitted to (a 1080p window's 3D panel, live) and 16:9.
    for aspect in [scour::foxglove_layout::ASPECT, 16.0 / 9.0] {
        let ((x0, y0), (x1, y1)) =
            scour::foxglove_layout::visible_box(camera, aspect).expect("a 2D camera");
        assert!(
            x0 <= domain.min_m.0
                && y0 <= domain.min_m.1
                && x1 >= domain.max_m.0
                && y1 >= domain.max_m.1,
            "at {aspect}, the camera shows ({x0}, {y0})–({x1}, {y1}), the domain is {:?}–{:?}",
            domain.min_m,
            domain.max_m
        );
        // Fitted, not merely large: the domain fills the panel's width or height.
        let fill = ((domain.max_m.0 - domain.min_m.0) / (x1 - x0))
            .max((domain.max_m.1 - domain.min_m.1) / (y1 - y0));
        if aspect == scour::foxglove_layout::ASPECT {
            assert!(fill > 0.9, "the domain fills {fill} of the view");
        }
    }
    let phi = camera["phi"].as_f64().unwrap();
    assert!(
        phi > 0.1 && phi < 90.0,
        "phi {phi}: 0 flips the view on zoom"
    );
    assert_eq!(camera["thetaOffset"], 0, "x to the right");
    assert_eq!(panel["scene"]["transforms"]["showLabel"], false);
    assert_eq!(panel["transforms"]["frame:scour"]["visible"], false);
    // Particles of one spacing at 1200 px across the view touch.
    let size = panel["topics"]["/particles"]["pointSize"].as_f64().unwrap();
    let ((x0, _), (x1, _)) =
        scour::foxglove_layout::visible_box(camera, scour::foxglove_layout::ASPECT).unwrap();
    let touching = source.scene.numerics.particle_spacing_m * 1200.0 / (x1 - x0);
    assert!(
        (size / touching - 1.0).abs() < 0.1,
        "point size {size}, {touching} px touch"
    );
    let paths: Vec<String> = layout["configById"]
        .as_object()
        .unwrap()
        .values()
        .flat_map(|p| p["paths"].as_array().cloned().unwrap_or_default())
        .map(|p| p["value"].as_str().unwrap().to_owned())
        .collect();
    assert!(
        paths.contains(&"/metrics.kinetic_energy_j".to_owned()),
        "{paths:?}"
    );
    assert_eq!(
        paths.contains(&"/metrics.scour_depth_m".to_owned()),
        scour,
        "{paths:?}"
    );
    if scour {
        let bed = &layout["configById"]["Plot!bed_profile"];
        assert_eq!(bed["xAxisVal"], "currentCustom");
        assert_eq!(bed["xAxisPath"]["value"], "/bed_profile.x_m[:]");
        // Depth and length on axes of their own.
        let depth = &layout["configById"]["Plot!scour_depth"]["paths"];
        assert!(!depth.to_string().contains("scour_length_m"), "{depth}");
    }
}

#[test]
fn the_shipped_layout_is_the_one_of_the_default_scene() {
    // tools/foxglove_layout.json is the generic layout: weir Case 1's, with every fix
    // of the per-run layouts. SCOUR_BLESS=1 rewrites it.
    let source = scour::scene::SceneSource::load(&repo_path("scenes/weir_case1.ron")).unwrap();
    let expected = scour::foxglove_layout::layout_text(&source.scene);
    let path = repo_path("tools/foxglove_layout.json");
    if std::env::var_os("SCOUR_BLESS").is_some() {
        std::fs::write(&path, &expected).unwrap();
    }
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        expected,
        "tools/foxglove_layout.json differs from weir Case 1's layout (SCOUR_BLESS=1 cargo test --release --test recording rewrites it)"
    );
}

#[test]
fn run_stopped_by_sigint_half_way_leaves_a_valid_recording_and_resumes() {
    let out = scratch_dir("recording_sigint").join("run");
    let mut child = scour()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .arg(repo_path("scenes/hydrostatic.ron"))
        .spawn()
        .unwrap();
    // Wait until the run is well under way (a few metrics rows), then interrupt.
    let started = Instant::now();
    let rows = |path: &Path| std::fs::read_to_string(path).map_or(0, |t| t.lines().count());
    while rows(&out.join("metrics.csv")) < 30 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the run does not progress"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    assert_eq!(
        status.code(),
        Some(130),
        "an interrupted run exits with 130"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "interrupted");
    assert!(
        summary["simulated_time_s"].as_f64().unwrap() < 4.0,
        "the run was not stopped half-way"
    );
    check_recording(&out, "interrupted");
    // Resumed from the Ctrl-C checkpoint: one file again, read as Foxglove reads it.
    let until = summary["simulated_time_s"].as_f64().unwrap() + 0.2;
    let status = scour()
        .args(["resume", "--quiet", "--until", &until.to_string()])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    check_recording(&out, "completed");
}

#[test]
fn run_stopped_by_the_stability_monitor_leaves_a_valid_recording() {
    let out = scratch_dir("recording_unstable").join("run");
    let output = scour()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .arg(repo_path("scenes/dam_break.ron"))
        .args([
            "--set",
            "numerics.max_courant_number=50",
            "--set",
            "numerics.time_step_s=2e-3",
        ])
        .args(["--set", "numerics.sound_speed_m_s=100"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("unstable: courant_bound") && stderr.contains("particle"),
        "{stderr}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "unstable");
    assert_eq!(summary["diagnosis"]["criterion"], "courant_bound");
    assert!(summary["diagnosis"]["position_m"][0].as_f64().is_some());
    check_recording(&out, "unstable");
}
