//! The weir cases (scenes/weir_case1.ron, weir_case2.ron) and the sand bed under
//! still water, short and at full resolution (5 mm).
//!
//! - water balance: particles emitted = removed + present − initial, exactly, at every
//!   output time;
//! - the jet forms (the water leaves the crest faster than it enters) and the bed under
//!   it erodes (releases grow, a hole appears);
//! - a bed under still water stays bed-bound for 2 s, every coupling effect on;
//! - Case 2, coarse and short: all outputs exist and the hole deepens.

mod common;

use std::process::Command;

use common::{
    assert_water_balance, repo_path, run_outputs, scene, scratch_dir, simulate, with_threads,
};

#[test]
fn weir_case1_balances_the_water_exactly_and_the_jet_erodes_the_bed() {
    let (_, series) = with_threads(2, || simulate(scene("scenes/weir_case1.ron"), 0.6));
    assert_water_balance(&series, "weir Case 1");
    let emitted = series.column("n_inflow_total");
    assert!(*emitted.last().unwrap() > 200.0, "the inflow emits");
    let fastest = series
        .column("max_speed_m_s")
        .into_iter()
        .fold(0.0, f64::max);
    println!("largest water speed {fastest:.3} m/s (inflow 0.48 m/s)");
    assert!(fastest > 1.0, "no jet below the weir");
    let released = series.column("n_released_total");
    let depth = series.column("scour_depth_m");
    println!(
        "after 0.6 s: {} grains released, scour depth {:.4} m",
        released.last().unwrap(),
        depth.last().unwrap()
    );
    assert!(released.windows(2).all(|w| w[1] >= w[0]) && *released.last().unwrap() > 10.0);
    assert!(*depth.last().unwrap() > 0.005);
}

#[test]
fn bed_under_still_water_stays_bed_bound_for_two_seconds() {
    let (_, series) = with_threads(2, || simulate(scene("scenes/bed_still_water.ron"), 2.0));
    let bound = series.column("n_bed_bound");
    assert!(
        bound.iter().all(|&n| n == bound[0]),
        "grains left a bed under still water: {:?}",
        bound.last()
    );
    assert_eq!(*series.column("n_released_total").last().unwrap(), 0.0);
    assert!(series.column("scour_depth_m").iter().all(|&z| z < 0.0025));
}

#[test]
fn weir_case2_short_run_writes_every_output_and_the_hole_deepens() {
    let out = scratch_dir("weir_case2").join("run");
    let status = Command::new(env!("CARGO_BIN_EXE_scour"))
        .args(["run", "--quiet", "--until", "0.5", "--out"])
        .arg(&out)
        .arg(repo_path("scenes/weir_case2.ron"))
        .status()
        .unwrap();
    assert!(status.success());
    for file in [
        "metrics.csv",
        "summary.json",
        "bed_profile.csv",
        "recording.mcap",
    ] {
        assert!(
            out.join(file).metadata().is_ok_and(|m| m.len() > 0),
            "{file} missing"
        );
    }
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let depth_column = header.iter().position(|c| *c == "scour_depth_m").unwrap();
    let depth: Vec<f64> = metrics
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(depth_column).unwrap().parse().unwrap())
        .collect();
    println!(
        "scour depth: {:?}",
        depth.iter().step_by(2).collect::<Vec<_>>()
    );
    assert!(
        depth[0] == 0.0 && *depth.last().unwrap() > 0.005,
        "the hole does not deepen"
    );
    let profile = std::fs::read_to_string(out.join("bed_profile.csv")).unwrap();
    assert_eq!(
        profile.lines().next().unwrap(),
        "time_s,x_m,bed_y_m,initial_bed_y_m"
    );
    // One row per bin (5 mm over the 0.79 m bed) per output time (0, 0.05, ..., 0.5 s).
    assert_eq!(profile.lines().count() - 1, 158 * 11);
}

/// A coupled run with inflow, outflow, DEM and bed release writes the same bytes with
/// one and with two threads (spawning, despawning and re-sorting included).
#[test]
fn weir_case1_outputs_are_byte_identical_with_one_and_two_threads() {
    let dir = scratch_dir("weir_threads");
    let [one, two] = [1, 2].map(|threads| {
        let out = dir.join(format!("threads{threads}"));
        run_outputs(
            "scenes/weir_case1.ron",
            0.3,
            threads,
            &out,
            &["metrics.csv", "bed_profile.csv", "recording.mcap"],
        )
    });
    assert!(
        one[0] == two[0],
        "metrics.csv differs between 1 and 2 threads"
    );
    assert!(
        one[1] == two[1],
        "bed_profile.csv differs between 1 and 2 threads"
    );
    assert!(
        one[2] == two[2],
        "recording.mcap differs between 1 and 2 threads"
    );
}
