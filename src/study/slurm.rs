//! The Slurm executor: a study's points as one job array on a cluster.
//!
//! `scour study STUDY --executor slurm` writes `DIR/slurm/array.sh`, a batch script
//! whose task `k` runs `scour run DIR/point-k/scene.ron --out DIR/point-k` with the
//! same `scour` binary, and submits the points that have no completed summary as one
//! array (`sbatch --array=…`), so a rerun resubmits only what is missing. The job id
//! goes to `DIR/slurm/job.json`. The study then polls every few seconds — `squeue`
//! for the tasks still queued or running, the points' `summary.json` for the finished
//! ones — prints the counts when they change, and, once the array has left the
//! queue, takes each task's final state from `sacct`, or from `scontrol show job`
//! where the cluster keeps no accounting. Ctrl-C cancels the array (`scancel`).
//!
//! Assumes, as Slurm clusters do, a filesystem shared between the submitting host and
//! the nodes: the study's directory and the `scour` binary must be at the same paths
//! on both. Each task's output goes to `DIR/point-NN/slurm-JOB_NN.log`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};

/// Options of the Slurm executor.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    /// `--partition`, where given (else the cluster's default).
    pub partition: Option<String>,
    /// `--time`, `HH:MM:SS` (else the partition's default).
    pub time_limit: Option<String>,
    /// `--cpus-per-task`; each run takes as many threads.
    pub cpus_per_task: usize,
    /// Seconds between two queries of the scheduler.
    pub poll_interval: Duration,
}

/// A submitted array, as `DIR/slurm/job.json` records it.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Submission {
    /// The array's job id.
    pub job_id: String,
    /// The point indices it runs (its task ids).
    pub points: Vec<usize>,
}

/// A task's state at the end, as Slurm reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskEnd {
    /// `COMPLETED`, `FAILED`, `TIMEOUT`, `CANCELLED`, … (`UNKNOWN` when the cluster
    /// no longer knows the job).
    pub state: String,
    /// `exit:signal`, where known.
    pub exit_code: String,
}

/// Checks that a Slurm client is on `PATH`.
fn require(program: &str) -> Result<()> {
    let found = std::env::var_os("PATH")
        .is_some_and(|path| std::env::split_paths(&path).any(|dir| dir.join(program).is_file()));
    if !found {
        bail!(
            "`{program}` is not on PATH: --executor slurm needs the Slurm client commands (sbatch, squeue, scancel); tools/slurm/local-cluster.sh starts a one-node cluster on this machine"
        );
    }
    Ok(())
}

/// The log of task `index` of job `job_id`.
pub fn log_path(out_dir: &Path, job_id: &str, index: usize) -> PathBuf {
    out_dir
        .join(format!("point-{index:02}"))
        .join(format!("slurm-{job_id}_{index:02}.log"))
}

/// The batch script of the array (`%2a`: the task id, padded to the directory's two
/// digits).
pub fn batch_script(
    study_name: &str,
    out_dir: &Path,
    executable: &Path,
    options: &SlurmOptions,
) -> String {
    let mut script = String::from("#!/bin/bash\n");
    script += &format!("#SBATCH --job-name=scour-{study_name}\n");
    script += &format!(
        "#SBATCH --output={}/point-%2a/slurm-%A_%2a.log\n",
        out_dir.display()
    );
    script += &format!("#SBATCH --cpus-per-task={}\n", options.cpus_per_task);
    script += "#SBATCH --ntasks=1\n";
    if let Some(partition) = &options.partition {
        script += &format!("#SBATCH --partition={partition}\n");
    }
    if let Some(limit) = &options.time_limit {
        script += &format!("#SBATCH --time={limit}\n");
    }
    script += &format!(
        r#"# Written by `scour study --executor slurm`: task k runs point k of the study.
set -euo pipefail
point=$(printf 'point-%02d' "$SLURM_ARRAY_TASK_ID")
dir='{dir}'/"$point"
exec '{exe}' run "$dir/scene.ron" --out "$dir" --quiet --threads "${{SLURM_CPUS_PER_TASK:-1}}"
"#,
        dir = out_dir.display(),
        exe = executable.display()
    );
    script
}

/// Writes the script and submits `points` as one array; records the job id.
pub fn submit(
    study_name: &str,
    out_dir: &Path,
    executable: &Path,
    points: &[usize],
    options: &SlurmOptions,
) -> Result<Submission> {
    require("sbatch")?;
    let slurm_dir = out_dir.join("slurm");
    std::fs::create_dir_all(&slurm_dir)
        .with_context(|| format!("cannot create {}", slurm_dir.display()))?;
    // Absolute paths: the tasks start in the submission's directory on a node.
    let out_dir = std::path::absolute(out_dir)?;
    let script_path = slurm_dir.join("array.sh");
    std::fs::write(
        &script_path,
        batch_script(study_name, &out_dir, executable, options),
    )?;
    let list: Vec<String> = points.iter().map(usize::to_string).collect();
    let output = Command::new("sbatch")
        .arg("--parsable")
        .arg(format!("--array={}", list.join(",")))
        .arg(&script_path)
        .output()
        .context("cannot run sbatch")?;
    if !output.status.success() {
        bail!(
            "sbatch refused the array ({}): {}",
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    // `--parsable`: `id` or `id;cluster`.
    let stdout = String::from_utf8_lossy(&output.stdout);
    let job_id = stdout
        .trim()
        .split(';')
        .next()
        .filter(|id| !id.is_empty() && id.chars().all(|c| c.is_ascii_digit()))
        .with_context(|| format!("sbatch printed no job id: `{}`", stdout.trim()))?
        .to_owned();
    let submission = Submission {
        job_id,
        points: points.to_vec(),
    };
    std::fs::write(
        slurm_dir.join("job.json"),
        serde_json::to_string_pretty(&submission)?,
    )?;
    Ok(submission)
}

/// The last submission recorded in `out_dir`, if any.
pub fn recorded(out_dir: &Path) -> Option<Submission> {
    let text = std::fs::read_to_string(out_dir.join("slurm").join("job.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// The states of a job that has ended.
const FINISHED: [&str; 10] = [
    "COMPLETED",
    "FAILED",
    "CANCELLED",
    "TIMEOUT",
    "OUT_OF_MEMORY",
    "NODE_FAIL",
    "PREEMPTED",
    "BOOT_FAIL",
    "DEADLINE",
    "REVOKED",
];

/// Tasks of the array still in the queue: task id → state (`PENDING`, `RUNNING`, …).
/// A pending array shows as one line `ID_[0,2-5]`; `-r` lists its tasks one by one.
fn queued(job_id: &str) -> Result<BTreeMap<usize, String>> {
    let output = Command::new("squeue")
        .args(["-h", "-r", "-j", job_id, "-o", "%i %T"])
        .output()
        .context("cannot run squeue")?;
    let mut tasks = BTreeMap::new();
    if !output.status.success() {
        // A job that has left the controller's memory: nothing queued.
        let stderr = String::from_utf8_lossy(&output.stderr);
        if stderr.contains("Invalid job id") {
            return Ok(tasks);
        }
        bail!("squeue failed: {}", stderr.trim());
    }
    for line in String::from_utf8_lossy(&output.stdout).lines() {
        let mut words = line.split_whitespace();
        if let (Some(id), Some(state)) = (words.next(), words.next())
            && let Some((_, task)) = id.split_once('_')
            && let Ok(task) = task.parse()
            // Some versions list the finished tasks of a job named with -j too.
            && !FINISHED.contains(&state)
        {
            tasks.insert(task, state.to_owned());
        }
    }
    Ok(tasks)
}

/// The final state of every task of the array: from `sacct`, else from `scontrol show
/// job` (which a cluster without accounting keeps for `MinJobAge`).
pub fn final_states(job_id: &str) -> BTreeMap<usize, TaskEnd> {
    let mut ends = BTreeMap::new();
    if let Ok(output) = Command::new("sacct")
        .args([
            "-n",
            "-P",
            "-X",
            "-j",
            job_id,
            "--format=JobID,State,ExitCode",
        ])
        .output()
        && output.status.success()
    {
        for line in String::from_utf8_lossy(&output.stdout).lines() {
            let fields: Vec<&str> = line.split('|').collect();
            if let [id, state, exit] = fields[..]
                && let Some((_, task)) = id.split_once('_')
                && let Ok(task) = task.parse()
            {
                ends.insert(
                    task,
                    TaskEnd {
                        // `CANCELLED by 0`: the state alone.
                        state: state.split_whitespace().next().unwrap_or("").to_owned(),
                        exit_code: exit.to_owned(),
                    },
                );
            }
        }
    }
    if !ends.is_empty() {
        return ends;
    }
    if let Ok(output) = Command::new("scontrol")
        .args(["show", "job", "-o", job_id])
        .output()
        && output.status.success()
    {
        for line in String::from_utf8_lossy(&output.stdout).lines() {
            let field = |name: &str| {
                line.split_whitespace()
                    .find_map(|w| w.strip_prefix(name)?.strip_prefix('='))
                    .map(str::to_owned)
            };
            // One record per task once it has run; the tasks that never left the
            // queue share one record (`ArrayTaskId=2-5`).
            if let (Some(ids), Some(state)) = (field("ArrayTaskId"), field("JobState")) {
                for task in task_ids(&ids) {
                    ends.insert(
                        task,
                        TaskEnd {
                            state: state.clone(),
                            exit_code: field("ExitCode").unwrap_or_default(),
                        },
                    );
                }
            }
        }
    }
    ends
}

/// The task ids of an array specification as Slurm prints it: `3`, `0,2,5`, `2-5`,
/// `[0-3,7]`, with an optional `%limit` of tasks at once.
pub fn task_ids(spec: &str) -> Vec<usize> {
    let spec = spec.split('%').next().unwrap_or("");
    let spec = spec.trim_matches(|c| c == '[' || c == ']');
    spec.split(',')
        .flat_map(|part| match part.split_once('-') {
            Some((a, b)) => match (a.parse::<usize>(), b.parse::<usize>()) {
                (Ok(a), Ok(b)) => (a..=b).collect(),
                _ => Vec::new(),
            },
            None => part.parse().into_iter().collect(),
        })
        .collect()
}

/// Whether point `index` has a summary whose status is `completed`.
pub fn completed(out_dir: &Path, index: usize) -> bool {
    std::fs::read_to_string(
        out_dir
            .join(format!("point-{index:02}"))
            .join("summary.json"),
    )
    .ok()
    .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    .is_some_and(|s| s["status"] == "completed")
}

/// Cancels the array on Ctrl-C while `wait` runs.
fn cancel_on_interrupt() -> Arc<AtomicBool> {
    let interrupted = Arc::new(AtomicBool::new(false));
    let flag = interrupted.clone();
    // A second handler in one process is refused; the study sets only this one.
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
    interrupted
}

/// Waits for the array to leave the queue, printing the points pending, running, done
/// and failed when they change; returns each task's final state. Ctrl-C cancels the
/// array and returns an error.
pub fn wait(
    submission: &Submission,
    out_dir: &Path,
    options: &SlurmOptions,
) -> Result<BTreeMap<usize, TaskEnd>> {
    require("squeue")?;
    let interrupted = cancel_on_interrupt();
    let mut last = String::new();
    loop {
        // Sleep in short slices so that Ctrl-C is answered at once.
        let mut slept = Duration::ZERO;
        while slept < options.poll_interval && !interrupted.load(Ordering::SeqCst) {
            let slice = Duration::from_millis(100);
            std::thread::sleep(slice);
            slept += slice;
        }
        if interrupted.load(Ordering::SeqCst) {
            let status = Command::new("scancel").arg(&submission.job_id).status();
            bail!(
                "interrupted: cancelled Slurm job {} ({})",
                submission.job_id,
                status.map_or_else(|e| e.to_string(), |s| s.to_string())
            );
        }
        let queue = queued(&submission.job_id)?;
        let (mut pending, mut running, mut done, mut failed) = (0, 0, 0, 0);
        for &point in &submission.points {
            match queue.get(&point).map(String::as_str) {
                Some("PENDING") | Some("CONFIGURING") | Some("REQUEUED") => pending += 1,
                Some(_) => running += 1,
                None if completed(out_dir, point) => done += 1,
                None => failed += 1,
            }
        }
        let line = format!(
            "study: Slurm job {}: {pending} pending, {running} running, {done} done, {failed} failed",
            submission.job_id
        );
        if line != last {
            eprintln!("{line}");
            last = line;
        }
        if queue.is_empty() {
            return Ok(final_states(&submission.job_id));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_batch_script_runs_each_task_s_point_with_the_same_binary() {
        let options = SlurmOptions {
            partition: Some("debug".into()),
            time_limit: Some("01:00:00".into()),
            cpus_per_task: 2,
            poll_interval: Duration::from_secs(3),
        };
        let script = batch_script(
            "weir_matrix",
            Path::new("/shared/runs/study-weir_matrix"),
            Path::new("/opt/scour/bin/scour"),
            &options,
        );
        for line in [
            "#SBATCH --job-name=scour-weir_matrix",
            "#SBATCH --output=/shared/runs/study-weir_matrix/point-%2a/slurm-%A_%2a.log",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --partition=debug",
            "#SBATCH --time=01:00:00",
            "exec '/opt/scour/bin/scour' run \"$dir/scene.ron\" --out \"$dir\" --quiet --threads \"${SLURM_CPUS_PER_TASK:-1}\"",
        ] {
            assert!(
                script.lines().any(|l| l == line),
                "`{line}` missing:\n{script}"
            );
        }
        assert_eq!(task_ids("3"), [3]);
        assert_eq!(task_ids("0,2,5"), [0, 2, 5]);
        assert_eq!(task_ids("[2-4,7]%2"), [2, 3, 4, 7]);
        assert_eq!(
            log_path(Path::new("/r"), "17", 3),
            PathBuf::from("/r/point-03/slurm-17_03.log")
        );
    }
}
