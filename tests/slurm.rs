//! `scour study --executor slurm` on a real Slurm cluster: the one-node cluster of
//! `tools/slurm/local-cluster.sh`, which `.ci/run` starts. Without a reachable cluster
//! these tests print a notice and pass, unless `SCOUR_REQUIRE_SLURM` is set (as
//! `.ci/run` sets it), when they fail.
//!
//! - the tiny study as one array gives the local executor's measured values bit for
//!   bit, the scheduler's records show one array job with one task per point, and
//!   `--no-wait` then `--report-only` gives the report of a study that waited;
//! - a point that goes unstable is reported with its Slurm state and log, the others
//!   complete, the report names the missing point, and a rerun resubmits it alone;
//! - a missing `sbatch`, a wrong partition and a bad time limit are refused clearly;
//! - Ctrl-C cancels the array.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use common::{repo_path, scratch_dir};

/// `SLURM_CONF` of the cluster: the environment's, else the local cluster's default
/// folder's; `None` (with a notice) when no cluster answers.
fn cluster() -> Option<String> {
    let conf = std::env::var("SLURM_CONF").ok().or_else(|| {
        let dir = std::env::var("SCOUR_SLURM_DIR").unwrap_or_else(|_| {
            format!(
                "{}/scour-slurm",
                std::env::var("TMPDIR").unwrap_or("/tmp".into())
            )
        });
        let conf = format!("{dir}/slurm.conf");
        Path::new(&conf).exists().then_some(conf)
    });
    let answers = conf.as_ref().is_some_and(|conf| {
        // A controller that does not answer makes sinfo retry for a minute.
        Command::new("timeout")
            .args(["10", "sinfo", "-h", "-o", "%T"])
            .env("SLURM_CONF", conf)
            .output()
            .is_ok_and(|o| o.status.success() && !o.stdout.is_empty())
    });
    if answers {
        return conf;
    }
    let notice = "no Slurm cluster answers (start one with `tools/slurm/local-cluster.sh start`)";
    if std::env::var_os("SCOUR_REQUIRE_SLURM").is_some() {
        panic!("SCOUR_REQUIRE_SLURM is set and {notice}");
    }
    eprintln!("notice: skipping the Slurm test: {notice}");
    None
}

fn study(conf: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scour"))
        .arg("study")
        .args(args)
        .env("SLURM_CONF", conf)
        .output()
        .expect("scour runs")
}

/// `scour study STUDY --out OUT --executor slurm EXTRA…`.
fn under_slurm(conf: &str, study_file: &str, out: &Path, extra: &[&str]) -> Output {
    let out = out.to_str().unwrap();
    let mut args = vec![study_file, "--out", out, "--executor", "slurm"];
    args.extend_from_slice(extra);
    study(conf, &args)
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// `study.csv`'s rows as (label, spacing, error, error to the finest, measured,
/// status): every column but the timings and the memory.
fn measured_columns(dir: &Path) -> Vec<Vec<String>> {
    let csv = std::fs::read_to_string(dir.join("study.csv")).unwrap();
    csv.lines()
        .skip(1)
        .map(|row| {
            // The settings are quoted and hold no comma.
            let cells: Vec<&str> = row.split(',').collect();
            [0, 2, 3, 4, 9, 10]
                .iter()
                .map(|&k| cells[k].to_owned())
                .collect()
        })
        .collect()
}

fn job_id(dir: &Path) -> String {
    let job: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("slurm/job.json")).unwrap())
            .unwrap();
    job["job_id"].as_str().unwrap().to_owned()
}

/// The array's tasks as `scontrol show job` lists them: (task id, state); the tasks
/// that never ran share one record (`ArrayTaskId=0-3`).
fn tasks(conf: &str, job: &str) -> Vec<(usize, String)> {
    let output = Command::new("scontrol")
        .args(["show", "job", "-o", job])
        .env("SLURM_CONF", conf)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&output.stdout);
    let mut tasks: Vec<(usize, String)> = text
        .lines()
        .filter(|l| l.contains(&format!("ArrayJobId={job} ")))
        .flat_map(|l| {
            let field = |name: &str| {
                l.split_whitespace()
                    .find_map(|w| w.strip_prefix(&format!("{name}=")))
                    .unwrap()
                    .to_owned()
            };
            let state = field("JobState");
            scour::study::slurm::task_ids(&field("ArrayTaskId"))
                .into_iter()
                .map(move |task| (task, state.clone()))
        })
        .collect();
    tasks.sort();
    tasks
}

/// Waits until the job has left the queue.
fn wait_for(conf: &str, job: &str) {
    let start = Instant::now();
    loop {
        let output = Command::new("squeue")
            .args(["-h", "-j", job])
            .env("SLURM_CONF", conf)
            .output()
            .unwrap();
        if output.stdout.is_empty() {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(900),
            "job {job} still queued"
        );
        std::thread::sleep(Duration::from_secs(2));
    }
}

#[test]
fn an_array_gives_the_local_executor_s_values_bit_for_bit_and_no_wait_then_report_only_the_same_report()
 {
    let Some(conf) = cluster() else { return };
    let tiny = repo_path("tools/studies/ci_tiny.ron");
    let tiny = tiny.to_str().unwrap();
    let local = scratch_dir("slurm_tiny_local");
    let output = study(
        &conf,
        &[tiny, "--out", local.to_str().unwrap(), "--jobs", "2"],
    );
    assert!(output.status.success(), "{}", stderr(&output));

    let waited = scratch_dir("slurm_tiny_waited");
    let output = under_slurm(&conf, tiny, &waited, &[]);
    let log = stderr(&output);
    assert!(output.status.success(), "{log}");
    assert!(
        log.contains("submitted 2 points as Slurm job array"),
        "{log}"
    );
    assert!(
        log.contains(": 0 pending, 0 running, 2 done, 0 failed"),
        "{log}"
    );
    assert_eq!(measured_columns(&waited), measured_columns(&local));
    let job = job_id(&waited);
    assert_eq!(
        tasks(&conf, &job),
        vec![(0, "COMPLETED".into()), (1, "COMPLETED".into())],
        "one array job, one task per point"
    );
    for k in 0..2 {
        assert!(
            waited
                .join(format!("point-{k:02}/slurm-{job}_{k:02}.log"))
                .exists()
        );
    }

    let later = scratch_dir("slurm_tiny_no_wait");
    let output = under_slurm(&conf, tiny, &later, &["--no-wait"]);
    let log = stderr(&output);
    assert!(output.status.success(), "{log}");
    assert!(log.contains("--report-only"), "{log}");
    assert!(
        !later.join("study.csv").exists(),
        "no report before the points are done"
    );
    wait_for(&conf, &job_id(&later));
    let output = study(
        &conf,
        &[tiny, "--out", later.to_str().unwrap(), "--report-only"],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(measured_columns(&later), measured_columns(&waited));
    let table = |dir: &Path| -> Vec<String> {
        // The Markdown table less the timing columns.
        std::fs::read_to_string(dir.join("study.md"))
            .unwrap()
            .lines()
            .map(|l| {
                let cells: Vec<&str> = l.split('|').collect();
                if cells.len() > 10 {
                    [1, 2, 3, 4, 5, 6, 11].map(|k| cells[k]).join("|")
                } else {
                    l.to_owned()
                }
            })
            .collect()
    };
    assert_eq!(table(&later), table(&waited));
}

#[test]
fn an_unstable_point_is_reported_with_its_state_and_log_and_a_rerun_resubmits_it_alone() {
    let Some(conf) = cluster() else { return };
    let dir = scratch_dir("slurm_failing");
    let path = dir.join("failing.ron");
    let scene = repo_path("scenes/dam_break.ron");
    std::fs::write(
        &path,
        format!(
            r#"Study(
    name: "failing",
    scene: "{}",
    until_s: Some(0.26),
    points: [
        StudyPoint(label: "coarse", set: ["numerics.particle_spacing_m=0.0146", "numerics.time_step_s=7.78667e-05", "numerics.sound_speed_m_s=30"]),
        StudyPoint(label: "unstable", set: ["numerics.particle_spacing_m=0.0146", "numerics.time_step_s=7.78667e-05", "numerics.sound_speed_m_s=30", "numerics.max_particle_courant_number=1e-6"]),
        StudyPoint(label: "finer", set: ["numerics.particle_spacing_m=0.0104286", "numerics.time_step_s=5.5619e-05", "numerics.sound_speed_m_s=30"]),
    ],
    quantity: DamBreakFront(probe: "front_x_m", column_width_m: 0.146),
)"#,
            scene.display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let run = || under_slurm(&conf, path.to_str().unwrap(), &out, &[]);
    let output = run();
    let log = stderr(&output);
    assert!(output.status.success(), "{log}");
    let job = job_id(&out);
    let states = tasks(&conf, &job);
    assert_eq!(states.len(), 3, "{states:?}");
    assert_eq!(states[1].1, "FAILED", "{states:?}");
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    let task_log = format!("point-01/slurm-{job}_01.log");
    assert!(
        md.contains("Points without a result (1 of 3)")
            && md.contains("- `unstable` (point-01): unstable (Slurm FAILED exit 3:0, log ")
            && md.contains(&task_log),
        "{md}"
    );
    assert!(out.join(&task_log).exists());
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let statuses: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|r| r.rsplit(',').next().unwrap())
        .collect();
    assert_eq!(statuses[0], "completed");
    assert_eq!(statuses[2], "completed");

    // The rerun sends only the point without a completed summary.
    let output = run();
    let log = stderr(&output);
    assert!(
        log.contains("submitted 1 points as Slurm job array"),
        "{log}"
    );
    let rerun: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("slurm/job.json")).unwrap())
            .unwrap();
    assert_eq!(rerun["points"], serde_json::json!([1]));
}

#[test]
fn a_missing_sbatch_a_wrong_partition_and_a_bad_time_limit_are_refused_clearly() {
    let Some(conf) = cluster() else { return };
    let tiny = repo_path("tools/studies/ci_tiny.ron");
    let tiny = tiny.to_str().unwrap();
    let out = scratch_dir("slurm_refused");
    let out = out.to_str().unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_scour"))
        .args(["study", tiny, "--out", out, "--executor", "slurm"])
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    let message = stderr(&output);
    assert!(!output.status.success());
    assert!(message.contains("`sbatch` is not on PATH"), "{message}");
    let output = under_slurm(
        &conf,
        tiny,
        Path::new(out),
        &["--partition", "no_such_partition"],
    );
    let message = stderr(&output);
    assert!(!output.status.success());
    assert!(
        message.contains("sbatch refused the array") && message.contains("invalid partition"),
        "{message}"
    );
    let output = under_slurm(&conf, tiny, Path::new(out), &["--time-limit", "90 min"]);
    assert!(stderr(&output).contains("--time-limit `90 min`: expected HH:MM:SS"));
    let output = study(&conf, &[tiny, "--out", out, "--partition", "debug"]);
    assert!(stderr(&output).contains("--partition is an option of --executor slurm"));
}

#[test]
fn ctrl_c_cancels_the_array() {
    let Some(conf) = cluster() else { return };
    let out: PathBuf = scratch_dir("slurm_interrupted");
    let child = Command::new(env!("CARGO_BIN_EXE_scour"))
        .arg("study")
        .arg(repo_path("tools/studies/weir_matrix_tiny.ron"))
        .args(["--out", out.to_str().unwrap(), "--executor", "slurm"])
        .env("SLURM_CONF", &conf)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once submitted, interrupt.
    let start = Instant::now();
    while !out.join("slurm/job.json").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "never submitted"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(1));
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    let message = stderr(&output);
    assert!(!output.status.success(), "{message}");
    let job = job_id(&out);
    assert!(
        message.contains(&format!("interrupted: cancelled Slurm job {job}")),
        "{message}"
    );
    wait_for(&conf, &job);
    let states = tasks(&conf, &job);
    assert!(
        !states.is_empty() && states.iter().all(|(_, s)| s == "CANCELLED"),
        "{states:?}"
    );
}

#[test]
fn a_task_past_its_time_limit_is_reported_as_timed_out_with_its_log() {
    let Some(conf) = cluster() else { return };
    let dir = scratch_dir("slurm_timeout");
    let path = dir.join("timeout.ron");
    // One weir point of 30 s: minutes of work, against a limit of 5 s (the controller
    // checks limits about every 30 s).
    std::fs::write(
        &path,
        format!(
            r#"Study(
    name: "timeout",
    scene: "{}",
    until_s: Some(30.0),
    points: [StudyPoint(label: "long")],
    quantity: WeirScour(),
)"#,
            repo_path("scenes/weir_case2_tailgate.ron").display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let output = under_slurm(
        &conf,
        path.to_str().unwrap(),
        &out,
        &["--time-limit", "00:00:05"],
    );
    let log = stderr(&output);
    assert!(output.status.success(), "{log}");
    let job = job_id(&out);
    assert_eq!(tasks(&conf, &job), vec![(0, "TIMEOUT".into())]);
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(
        md.contains("- `long` (point-00): failed (Slurm TIMEOUT exit ")
            && md.contains(&format!("point-00/slurm-{job}_00.log")),
        "{md}"
    );
    let script = std::fs::read_to_string(out.join("slurm/array.sh")).unwrap();
    assert!(script.contains("#SBATCH --time=00:00:05"), "{script}");
}
