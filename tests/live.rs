//! The live connection, `scour run … --live`, against a client that speaks
//! `foxglove.websocket.v1` as the viewer does (`tools/python/live_client.py`, the
//! `websockets` package, Foxglove's official protobuf schemas): what it receives
//! equals what the run records; clients that stall, misbehave or vanish change
//! nothing of the outputs; an address in use is refused before anything is written.

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use common::python::python;
use common::{repo_path, scratch_dir};

/// The run of every test: weir Case 1 (walls, bed, bed profile) for 0.3 s.
const SCENE: &str = "scenes/weir_case1.ron";
const UNTIL: &str = "0.3";
/// The outputs that must not depend on `--live` (summary.json holds wall times).
const OUTPUTS: [&str; 3] = ["metrics.csv", "recording.mcap", "bed_profile.csv"];

fn scour() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scour"))
}

/// `scour run SCENE --until until` with `extra` arguments into `out`, without
/// `--live`.
fn reference(name: &str, until: &str, extra: &[&str]) -> std::path::PathBuf {
    let out = scratch_dir(name).join("run");
    let status = scour()
        .args(["run", "--quiet", "--until", until, "--out"])
        .arg(&out)
        .arg(repo_path(SCENE))
        .args(extra)
        .status()
        .unwrap();
    assert!(status.success());
    out
}

/// The reference of the default settings, run once for the tests that need it.
fn plain_reference() -> &'static Path {
    static OUT: OnceLock<std::path::PathBuf> = OnceLock::new();
    OUT.get_or_init(|| reference("live_reference", UNTIL, &[]))
}

/// A running `scour` with `--live` on a free port, and its address.
struct LiveRun {
    child: Child,
    uri: String,
    stderr: Arc<Mutex<String>>,
}

impl LiveRun {
    /// Starts `scour ARGS --live=127.0.0.1:0 --live-wait 60` and waits for its
    /// address line.
    fn start(args: &[&str]) -> Self {
        let mut child = scour()
            .args(args)
            .args(["--live=127.0.0.1:0", "--live-wait", "60"])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = Arc::new(Mutex::new(String::new()));
        let (address, found) = mpsc::channel();
        let lines = BufReader::new(child.stderr.take().unwrap());
        let log = stderr.clone();
        std::thread::spawn(move || {
            for line in lines.lines().map_while(Result::ok) {
                if let Some(at) = line.find("ws://") {
                    let uri: String = line[at..].split_whitespace().next().unwrap().into();
                    let _ = address.send(uri);
                }
                let mut log = log.lock().unwrap();
                log.push_str(&line);
                log.push('\n');
            }
        });
        let uri = found
            .recv_timeout(Duration::from_secs(60))
            .expect("scour prints the live address");
        Self { child, uri, stderr }
    }

    /// Waits for the run's end; its exit status and stderr.
    fn finish(mut self) -> (std::process::ExitStatus, String) {
        let status = self.child.wait().unwrap();
        std::thread::sleep(Duration::from_millis(100));
        let log = self.stderr.lock().unwrap().clone();
        (status, log)
    }

    /// Waits for the run's end, which must be a success; its stderr.
    fn wait(self) -> String {
        let (status, log) = self.finish();
        assert!(status.success(), "scour --live failed:\n{log}");
        log
    }
}

fn client(mode: &str, uri: &str, out: Option<&Path>) -> Child {
    client_with(&[mode, uri], out)
}

fn client_with(args: &[&str], out: Option<&Path>) -> Child {
    let mut command = Command::new(python());
    command
        .arg(repo_path("tools/python/live_client.py"))
        .args(args);
    if let Some(out) = out {
        command.arg("--out").arg(out);
    }
    command.spawn().unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// metrics.csv as (time in ns, column → value).
fn metrics_rows(run: &Path) -> Vec<(u64, std::collections::BTreeMap<String, f64>)> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|line| {
            let row: std::collections::BTreeMap<String, f64> = header
                .iter()
                .zip(line.split(','))
                .map(|(c, v)| (c.to_string(), v.parse().unwrap()))
                .collect();
            ((row["time_s"] * 1e9).round() as u64, row)
        })
        .collect()
}

/// A fresh directory's run folder and client result file.
fn run_and_client_files(name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = scratch_dir(name);
    (dir.join("run"), dir.join("client.json"))
}

fn assert_outputs_equal(run: &Path, reference: &Path) {
    for file in OUTPUTS {
        assert!(
            std::fs::read(run.join(file)).unwrap() == std::fs::read(reference.join(file)).unwrap(),
            "{file} differs from the run without --live"
        );
    }
}

/// A client that follows the run receives every channel with its schema, data that
/// decodes with the official schemas and equals the recording's (point counts and
/// metrics as in metrics.csv at those times), the parameters, and the run's end; the
/// outputs are those of a run without `--live`.
#[test]
fn a_live_client_receives_what_the_run_records() {
    let (out, result) = run_and_client_files("live_follow");
    let run = LiveRun::start(&[
        "run",
        "--quiet",
        "--until",
        UNTIL,
        "--out",
        out.to_str().unwrap(),
        repo_path(SCENE).to_str().unwrap(),
    ]);
    let mut follower = client("follow", &run.uri, Some(&result));
    run.wait();
    assert!(follower.wait().unwrap().success(), "the client failed");
    assert_outputs_equal(&out, plain_reference());
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["status"], "completed");
    assert!(summary["live_frames_dropped"].is_u64(), "{summary}");
    assert!(
        json(&plain_reference().join("summary.json"))
            .get("live_frames_dropped")
            .is_none()
    );

    let seen = json(&result);
    let topics: Vec<&str> = seen["channels"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    for topic in [
        "/status",
        "/particles",
        "/geometry",
        "/bed",
        "/metrics",
        "/bed_profile",
    ] {
        assert!(
            topics.contains(&topic),
            "{topic} not advertised: {topics:?}"
        );
    }
    assert_eq!(
        seen["channels"]["/particles"]["schemaName"],
        "foxglove.PointCloud"
    );
    let rows = metrics_rows(&out);
    let row_at = |time_ns: u64| {
        rows.iter()
            .find(|(t, _)| *t == time_ns)
            .unwrap_or_else(|| panic!("no metrics.csv row at {time_ns} ns"))
            .1
            .clone()
    };
    // Particle frames: the points of every particle at that time.
    let frames = seen["particles"].as_array().unwrap();
    assert!(frames.len() >= 3, "{frames:?}");
    for frame in frames {
        let (time_ns, count) = (frame[0].as_u64().unwrap(), frame[1].as_u64().unwrap());
        let row = row_at(time_ns);
        let total = row["n_fluid"] + row["n_wall"] + row["n_dummy_wall"] + row["n_solid"];
        assert_eq!(count as f64, total, "points at {time_ns} ns");
    }
    assert_eq!(
        frames.last().unwrap()[0].as_u64(),
        Some(rows.last().unwrap().0),
        "the last frame is the end's"
    );
    // Metrics: the rows of metrics.csv. To the ulp: serde_json's default parser (of
    // the client's file) may round the last bit the other way.
    let metrics = seen["metrics"].as_array().unwrap();
    assert!(
        metrics.len() + 1 >= rows.len(),
        "{} of {}",
        metrics.len(),
        rows.len()
    );
    for message in metrics {
        let row = row_at(message[0].as_u64().unwrap());
        for (column, value) in message[1].as_object().unwrap() {
            let (got, want) = (value.as_f64().unwrap(), row[column]);
            assert!(
                (got - want).abs() <= 2.0 * f64::EPSILON * want.abs(),
                "{column}: {got} against {want}"
            );
        }
    }
    assert_eq!(seen["geometry"], 1, "the walls, once");
    // Status: running with a rate and an ETA, then the end.
    let status = seen["status"].as_array().unwrap();
    let running = &status[status.len() - 2][1];
    assert_eq!(running["state"], "running");
    assert!(running["steps_per_second"].as_f64().unwrap() > 0.0);
    assert!(running["eta_s"].as_f64().unwrap() >= 0.0);
    let last = &status.last().unwrap()[1];
    assert_eq!(last["state"], "completed");
    assert_eq!(last["steps"], summary["steps"]);
    assert!(last.get("diagnosis").is_none());
    let farewell = &seen["status_ops"].as_array().unwrap().last().unwrap();
    assert_eq!(farewell["level"], 0);
    assert!(farewell["message"].as_str().unwrap().contains("completed"));
    assert!(seen["time_messages"].as_u64().unwrap() >= frames.len() as u64);
    // The parameters: the scene's resolved values.
    let parameters = &seen["parameters"];
    assert_eq!(parameters["name"], "weir_case1");
    assert_eq!(parameters["numerics.time_step_s"], 5e-5);
    assert_eq!(parameters["numerics.particle_spacing_m"], 0.005);
    // What the set-up derived: the particles at t = 0, the Courant number c dt / l0.
    let row = &rows[0].1;
    for phase in ["fluid", "wall", "dummy_wall", "solid"] {
        assert_eq!(
            parameters[format!("resolved.particles.{phase}")].as_f64(),
            Some(row[&format!("n_{phase}")]),
            "{phase}"
        );
    }
    let courant = parameters["resolved.courant_number"].as_f64().unwrap();
    assert!((courant - 15.0 * 5e-5 / 0.005).abs() < 1e-12, "{courant}");
    assert!(parameters["resolved.n0"].as_f64().unwrap() > 0.0);
    assert!(parameters["resolved.dem.substeps"].as_f64().unwrap() >= 1.0);
}

/// A client that subscribes and stops reading loses frames (counted), and one that
/// sends garbage, unknown ops, a subscription to a channel that does not exist and
/// setParameters gets error statuses and then vanishes mid-run: the run finishes with
/// the outputs of a run without `--live`.
#[test]
fn stalled_and_rude_clients_change_nothing() {
    // Every output a particle frame, at ten times the outputs, for 1 s: 1000
    // messages, 7 MB, enough to fill the stalled client's queue after the socket's
    // buffers (about 4 MB on loopback).
    let extra = [
        "--set",
        "output.interval_s=0.005",
        "--set",
        "output.recording.particles_interval_s=0.005",
    ];
    let until = "1.0";
    let reference = reference("live_reference_dense", until, &extra);
    let dir = scratch_dir("live_stalled");
    let out = dir.join("run");
    let rude_result = dir.join("rude.json");
    let mut args = vec![
        "run",
        "--quiet",
        "--until",
        until,
        "--out",
        out.to_str().unwrap(),
    ];
    let scene = repo_path(SCENE);
    args.push(scene.to_str().unwrap());
    args.extend(extra);
    let run = LiveRun::start(&args);
    let mut stalled = client("stall", &run.uri, None);
    let mut rude = client("rude", &run.uri, Some(&rude_result));
    run.wait();
    let _ = stalled.kill();
    let _ = stalled.wait();
    assert!(rude.wait().unwrap().success(), "the rude client failed");
    assert_outputs_equal(&out, &reference);
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["status"], "completed");
    let dropped = summary["live_frames_dropped"].as_u64().unwrap();
    assert!(dropped > 0, "the stalled client lost nothing: {summary}");

    let statuses = json(&rude_result)["statuses"].as_array().unwrap().clone();
    let messages: Vec<String> = statuses
        .iter()
        .map(|s| s["message"].as_str().unwrap().to_owned())
        .collect();
    for (status, message) in statuses.iter().zip(&messages) {
        assert!(status["level"].as_u64().unwrap() >= 1, "{message}");
    }
    for needle in [
        "binary client messages are not served",
        "not JSON",
        "`frobnicate` is not served",
        "channel 9999 is not advertised",
        "read-only",
        "`advertise` is not served",
    ] {
        assert!(
            messages.iter().any(|m| m.contains(needle)),
            "no status says {needle:?}: {messages:?}"
        );
    }
}

/// `scour resume DIR --live` serves the rest of the run, whose outputs are those of
/// a run that never stopped. The client subscribes to nothing until the recording's
/// channels are advertised, as the viewer does (it subscribes to what its panels
/// show): `--live-wait` must wait for that, not for a subscription to `/status`.
#[test]
fn a_resumed_run_is_served_live() {
    let (out, result) = run_and_client_files("live_resume");
    let status = scour()
        .args(["run", "--quiet", "--until", "0.15", "--out"])
        .arg(&out)
        .arg(repo_path(SCENE))
        .status()
        .unwrap();
    assert!(status.success());
    let run = LiveRun::start(&["resume", "--quiet", "--until", UNTIL, out.to_str().unwrap()]);
    let mut follower = client_with(&["follow", &run.uri, "--lazy"], Some(&result));
    let log = run.wait();
    assert!(
        !log.contains("no client subscribed"),
        "the wait missed the client:\n{log}"
    );
    assert!(follower.wait().unwrap().success(), "the client failed");
    assert_outputs_equal(&out, plain_reference());
    let seen = json(&result);
    let frames = seen["particles"].as_array().unwrap();
    assert!(
        frames.iter().all(|f| f[0].as_u64().unwrap() >= 150_000_000),
        "frames before the resume: {frames:?}"
    );
    assert_eq!(frames.last().unwrap()[0], 300_000_000);
    let status = seen["status"].as_array().unwrap();
    assert_eq!(status.last().unwrap()[1]["state"], "completed");
}

/// A run that the stability monitor stops tells the viewer so, with the diagnosis,
/// on `/status` and in the server's last status message.
#[test]
fn an_unstable_run_tells_the_viewer_why() {
    let (out, result) = run_and_client_files("live_unstable");
    let scene = repo_path("scenes/dam_break.ron");
    let run = LiveRun::start(&[
        "run",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        scene.to_str().unwrap(),
        "--set",
        "numerics.max_courant_number=50",
        "--set",
        "numerics.time_step_s=2e-3",
        "--set",
        "numerics.sound_speed_m_s=100",
    ]);
    let mut follower = client("follow", &run.uri, Some(&result));
    let (status, log) = run.finish();
    assert_eq!(status.code(), Some(3), "{log}");
    assert!(follower.wait().unwrap().success(), "the client failed");
    let seen = json(&result);
    let last = &seen["status"].as_array().unwrap().last().unwrap()[1];
    assert_eq!(last["state"], "unstable");
    assert!(
        last["diagnosis"]
            .as_str()
            .unwrap()
            .starts_with("courant_bound"),
        "{last}"
    );
    let farewell = seen["status_ops"].as_array().unwrap().last().unwrap();
    assert_eq!(farewell["level"], 2, "an error: {farewell}");
    assert!(farewell["message"].as_str().unwrap().contains("unstable"));
    assert_eq!(json(&out.join("summary.json"))["status"], "unstable");
}

/// Ctrl-C (SIGINT) ends a live run with `interrupted` on `/status`.
#[test]
fn an_interrupted_run_tells_the_viewer() {
    let (out, result) = run_and_client_files("live_interrupted");
    let run = LiveRun::start(&[
        "run",
        "--quiet",
        "--until",
        "20",
        "--out",
        out.to_str().unwrap(),
        repo_path(SCENE).to_str().unwrap(),
    ]);
    let mut follower = client("follow", &run.uri, Some(&result));
    // Once the client has what it subscribed to, the run has started.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while !out.join("metrics.csv").exists()
        || std::fs::read_to_string(out.join("metrics.csv"))
            .unwrap()
            .lines()
            .count()
            < 4
    {
        assert!(
            std::time::Instant::now() < deadline,
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let pid = run.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success()
    );
    let (status, log) = run.finish();
    assert_eq!(status.code(), Some(130), "{log}");
    assert!(follower.wait().unwrap().success(), "the client failed");
    let seen = json(&result);
    let last = &seen["status"].as_array().unwrap().last().unwrap()[1];
    assert_eq!(last["state"], "interrupted");
    assert!(
        last["diagnosis"]
            .as_str()
            .unwrap()
            .starts_with("interrupted"),
        "{last}"
    );
}

/// An address in use is refused, by name, before the run writes anything; so is
/// `--live` on a scene without the recorder, and an address that is none.
#[test]
fn bad_live_requests_are_refused_before_anything_is_written() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let address = taken.local_addr().unwrap().to_string();
    let dir = scratch_dir("live_refused");
    for (scene, live, needle) in [
        ("scenes/weir_case1.ron", address.as_str(), "in use"),
        ("scenes/weir_case1.ron", "nowhere", "expected HOST:PORT"),
        (
            "scenes/sand_pile.ron",
            "127.0.0.1:0",
            "no `recorder` effect",
        ),
    ] {
        let out = dir.join("run");
        let output = scour()
            .args(["run", "--quiet", "--until", "0.01", "--out"])
            .arg(&out)
            .arg(repo_path(scene))
            .arg(format!("--live={live}"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{scene} --live={live} ran");
        assert!(stderr.contains(needle), "{needle:?} not in: {stderr}");
        assert!(!out.exists(), "the refused run wrote {}", out.display());
    }
    drop(taken);
}
