//! The weir cases (scenes/weir_case1.ron, weir_case2.ron) and the sand bed under
//! still water, short and at full resolution (5 mm).
//!
//! - water balance: particles emitted = removed + present − initial, exactly, at every
//!   output time;
//! - the jet forms (the water leaves the crest faster than it enters) and the bed under
//!   it erodes (releases grow, a hole appears);
//! - a bed under still water stays bed-bound for 2 s, every coupling effect on;
//! - Case 2 over 2.5 s: all outputs exist, the hole deepens, its flanks stay below
//!   the angle of repose.

mod common;

use std::process::Command;

use common::{
    assert_water_balance, repo_path, run_outputs, scene, scratch_dir, simulate, with_threads,
};
use scour::series::TimeSeries;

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

/// The `WallReaction` bed forcing under the same still water, at its default 0.02 s
/// filter, spread over 3 grain diameters among the bed grains with its sum kept
/// (`coupling.bed_forcing_smoothing_d`), with the near-bed bursts of effect
/// `bed_fluctuation` on it: the bed keeps every grain for 1 s (and for 2 s, by hand,
/// with and without the bursts). Each grain alone carries the pressure's noise, three
/// times its submerged weight, and without the spreading 450 of the 536 leave within
/// 1 s (467 in 2 s; docs/validation.md, bed forcing). The bursts scale with the
/// forcing's mean over 0.5 s, which the noise averages out in; scaled with the
/// filtered forcing itself, noise and all, they took the first grain at 0.25 s and
/// 144 by 2 s. A filter of 0.2 s also keeps this bed, but not the channel's share of
/// its bed shear.
#[test]
fn bed_under_still_water_keeps_its_grains_with_the_spread_wall_reaction_and_its_bursts() {
    let mut source = scene("scenes/bed_still_water.ron");
    source
        .apply_overrides(&[
            "coupling.bed_forcing=WallReaction".into(),
            "coupling.bed_forcing_smoothing_d=3".into(),
        ])
        .unwrap();
    source.scene.effects.push("bed_fluctuation".into());
    let (_, series) = with_threads(2, || simulate(source, 1.0));
    let bound = series.column("n_bed_bound");
    assert!(
        bound.iter().all(|&n| n == bound[0]),
        "grains left a bed under still water: {} of {}",
        bound.last().unwrap(),
        bound[0]
    );
}

/// The angle of repose of the weir's sand with its rolling resistance: 33.4° over
/// three packings of `scenes/angle_of_repose.ron` (tests/rolling_resistance.rs).
const ANGLE_OF_REPOSE_DEG: f64 = 33.4;

/// Case 2 over 2.5 s (16 s of the experiment by the time scale of its sand,
/// docs/weir-cases.md), the scene as shipped: every output written, the water
/// balance exact at every output, the hole deepening, and its flanks no steeper
/// than the sand's angle of repose plus 5° at any output. The upstream flank forms
/// below the apron after about 2 s (24–26°).
#[test]
fn weir_case2_hole_deepens_with_flanks_below_the_angle_of_repose() {
    let out = scratch_dir("weir_case2").join("run");
    let status = Command::new(env!("CARGO_BIN_EXE_scour"))
        .args(["run", "--quiet", "--until", "2.5", "--out"])
        .arg(&out)
        .arg(repo_path("scenes/weir_case2.ron"))
        .status()
        .unwrap();
    assert!(status.success());
    for file in [
        "metrics.csv",
        "summary.json",
        "bed_profile.csv",
        "water_surface.csv",
        "recording.mcap",
    ] {
        assert!(
            out.join(file).metadata().is_ok_and(|m| m.len() > 0),
            "{file} missing"
        );
    }
    let series = TimeSeries::read_csv(&out.join("metrics.csv")).unwrap();
    assert_water_balance(&series, "weir Case 2");
    let depth = series.column("scour_depth_m");
    let time = series.column("time_s");
    let at = |t: f64| depth[time.iter().position(|&s| s >= t - 1e-9).unwrap()];
    println!(
        "scour depth at 0.5, 1, 2, 2.5 s: {:.4} {:.4} {:.4} {:.4} m",
        at(0.5),
        at(1.0),
        at(2.0),
        at(2.5)
    );
    assert!(
        depth[0] == 0.0 && at(0.5) > 0.005 && at(2.5) > at(0.5) + 0.005,
        "the hole does not deepen"
    );
    let limit = ANGLE_OF_REPOSE_DEG + 5.0;
    for name in ["scour_upstream_flank_deg", "scour_downstream_flank_deg"] {
        let flank = series.column(name);
        let steepest = flank
            .iter()
            .filter(|a| a.is_finite())
            .fold(0.0_f64, |m, &a| m.max(a));
        println!(
            "{name}: steepest {steepest:.1}°, at 2.5 s {:.1}°",
            flank.last().unwrap()
        );
        assert!(
            flank.iter().all(|a| !a.is_finite() || *a <= limit),
            "{name} steeper than {limit}°: {steepest:.1}°"
        );
    }
    let profile = std::fs::read_to_string(out.join("bed_profile.csv")).unwrap();
    assert_eq!(
        profile.lines().next().unwrap(),
        "time_s,x_m,bed_y_m,initial_bed_y_m"
    );
    // One row per bin (5 mm over the 0.79 m bed) per output time (0, 0.05, ..., 2.5 s).
    assert_eq!(profile.lines().count() - 1, 158 * 51);
    // The water surface, from the inlet over the weir to the outfall, at every output.
    let surface = std::fs::read_to_string(out.join("water_surface.csv")).unwrap();
    assert_eq!(surface.lines().next().unwrap(), "time_s,x_m,water_y_m");
    let last: Vec<(f64, f64)> = surface
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[1], v[2])
        })
        .filter(|&(t, _, _)| (t - 2.5).abs() < 1e-9)
        .map(|(_, x, y)| (x, y))
        .collect();
    let over = |x0: f64, x1: f64| last.iter().filter(|(x, _)| (x0..x1).contains(x)).count();
    assert!(
        over(-0.1, 0.03) > 20 && over(0.13, 0.92) > 120,
        "the water surface misses the approach or the bed"
    );
    // Over the crest, the water stands above it (y = 0.02 m).
    assert!(
        last.iter()
            .any(|&(x, y)| (0.0..0.03).contains(&x) && y > 0.025)
    );
}

/// A coupled run with inflow, outflow, DEM and bed release writes the same bytes with
/// one and with two threads (spawning, despawning and re-sorting included).
#[test]
fn weir_case1_outputs_are_byte_identical_with_one_and_two_threads() {
    let dir = scratch_dir("weir_threads");
    let files = [
        "metrics.csv",
        "bed_profile.csv",
        "water_surface.csv",
        "recording.mcap",
    ];
    let [one, two] = [1, 2].map(|threads| {
        let out = dir.join(format!("threads{threads}"));
        run_outputs("scenes/weir_case1.ron", 0.3, threads, &out, &files)
    });
    for (k, file) in files.iter().enumerate() {
        assert!(one[k] == two[k], "{file} differs between 1 and 2 threads");
    }
}
