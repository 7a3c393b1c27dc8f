//! The local executor: every point as a `scour run` process on this machine.

use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use super::StudyOptions;

/// Runs `scour run DIR/scene.ron --out DIR` for every directory, `jobs` at a time;
/// returns each exit status as text.
pub(super) fn run_processes(dirs: &[PathBuf], options: &StudyOptions) -> Result<Vec<String>> {
    let mut statuses = vec![String::new(); dirs.len()];
    let mut running: Vec<(usize, Child)> = Vec::new();
    let mut next = 0;
    let started = Instant::now();
    while next < dirs.len() || !running.is_empty() {
        while running.len() < options.jobs.max(1) && next < dirs.len() {
            let dir = &dirs[next];
            let log = std::fs::File::create(dir.join("run.log"))?;
            let child = Command::new(&options.executable)
                .arg("run")
                .arg(dir.join("scene.ron"))
                .arg("--out")
                .arg(dir)
                .args(["--quiet", "--threads", &options.threads.to_string()])
                .stdout(log.try_clone()?)
                .stderr(log)
                .spawn()
                .with_context(|| format!("cannot start {}", options.executable.display()))?;
            eprintln!("study: point {next} started ({})", dir.display());
            running.push((next, child));
            next += 1;
        }
        std::thread::sleep(Duration::from_millis(20));
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].1.try_wait()? {
                let (index, _) = running.swap_remove(k);
                statuses[index] =
                    format!("{status}, log {}", dirs[index].join("run.log").display());
                eprintln!(
                    "study: point {index} done ({status}), {:.0} s since the start",
                    started.elapsed().as_secs_f64()
                );
            } else {
                k += 1;
            }
        }
    }
    Ok(statuses)
}
