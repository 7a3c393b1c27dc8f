//! The periodic open channel (`scenes/open_channel.ron`) and the measurements of
//! effect `uniform_flow_metrics`: what they must satisfy whatever the flow does.
//!
//! The validation against the rough-wall laws (Keulegan's resistance law, the log
//! law) is a documented run, not a test here: at the scene's slope the E-MPS water
//! carries its shear stress elastically and slides over the bed as a plug
//! (docs/validation.md, "Uniform open-channel flow"), so those comparisons fail by
//! a factor, and a test that passed them would have been tuned.

mod common;

use common::{repo_path, scratch_dir};
use scour::prelude::*;
use scour_systems::components::Phase;
use scour_systems::particles::ParticleBuffers;

/// A free band of water under gravity along the channel only, without walls: nothing
/// holds it, so the walls' force that `wall_shear_on_water_pa` infers from the
/// momentum balance is zero to round-off (against the weight's 1 Pa per bed area),
/// and the water accelerates at `g_x` exactly on the mean.
#[test]
fn the_wall_shear_of_a_band_that_nothing_holds_is_zero() {
    let text = r#"Scene(
        name: "free_band",
        domain: Domain(min_m: (0.0, -0.30), max_m: (0.10, 0.35)),
        numerics: Numerics(particle_spacing_m: 0.005, time_step_s: 5.0e-5, sound_speed_m_s: 15.0),
        gravity_m_s2: (0.02, 0.0),
        fluids: [
            FluidRegion(name: "band", polygon: [(0.0, 0.0), (0.10, 0.0), (0.10, 0.05), (0.0, 0.05)],
                velocity_m_s: (0.1, 0.0), position_jitter_factor: 0.05),
        ],
        end_time_s: 0.3,
        output: Output(interval_s: 0.05),
        effects: ["periodic_x", "gravity", "viscosity", "emps_pressure", "uniform_flow_metrics"],
    )"#;
    let source = SceneSource::parse(std::path::Path::new("free_band.ron"), text.into()).unwrap();
    let (_, series) = common::simulate(source, 0.3);
    let shear = series.column("wall_shear_on_water_pa");
    let tau = series.column("bed_shear_stress_pa");
    let velocity = series.column("depth_averaged_velocity_m_s");
    let time = series.column("time_s");
    // ρ g_x h with h the band's area per length, 5 cm.
    assert!((tau[0] - 1000.0 * 0.02 * 0.05).abs() < 1e-9, "{}", tau[0]);
    assert!(shear[0].is_nan(), "no interval before the first output");
    for (k, s) in shear.iter().enumerate().skip(1) {
        assert!(s.abs() < 1e-9, "row {k}: {s} Pa");
        let expected = 0.1 + 0.02 * time[k];
        assert!(
            (velocity[k] - expected).abs() < 1e-12,
            "row {k}: {}",
            velocity[k]
        );
    }
}

/// The channel's measurements on its first second: the depth is the laid water's
/// (5.08 cm over the grains' tops) less its settling, the bed shear is `ρ g_x h` of
/// that depth, the Shields number `τ_b/(ρ R g d)` about 0.1, the bed stays bound
/// (no bedload), the eddy viscosity is on, and the profile file is complete at every
/// output. The channel then runs with 1 and 2 threads to the same bytes.
#[test]
fn the_channel_measures_its_depth_shear_and_profile_and_is_deterministic() {
    let source = common::scene("scenes/open_channel.ron");
    let gx = source.scene.gravity_m_s2.0;
    let (simulation, series) = common::with_threads(2, || common::simulate(source, 1.0));
    let depth = series.column("flow_depth_m");
    assert!((depth[0] - 0.0507).abs() < 5e-4, "laid depth {}", depth[0]);
    for (k, (&h, &tau)) in depth
        .iter()
        .zip(&series.column("bed_shear_stress_pa"))
        .enumerate()
    {
        assert!((0.045..0.052).contains(&h), "row {k}: depth {h}");
        assert!((tau - 1000.0 * gx * h).abs() < 1e-12, "row {k}");
    }
    let theta = *series.column("shields_number").last().unwrap();
    assert!((0.09..0.11).contains(&theta), "Shields number {theta}");
    assert!(series.column("bedload_number").iter().all(|&q| q == 0.0));
    assert!(*series.column("max_eddy_viscosity_m2_s").last().unwrap() > 0.0);
    let grains = simulation.world().resource::<ParticleBuffers>();
    let bound = (0..grains.len())
        .filter(|&k| grains.phase[k] == Phase::Solid && grains.bed_bound[k])
        .count();
    assert_eq!(bound, 80, "every grain of the bed stays bound");

    // 1 and 2 threads, the profile averaged from 0.1 s (12 s in the scene).
    let run = |threads: usize| {
        let dir = scratch_dir(&format!("open_channel_{threads}"));
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_scour"))
            .args([
                "run",
                "--quiet",
                "--until",
                "0.3",
                "--threads",
                &threads.to_string(),
            ])
            .args([
                "--set",
                "parameters.uniform_flow_metrics.averaging_from_s=0.1",
                "--out",
            ])
            .arg(&dir)
            .arg(repo_path("scenes/open_channel.ron"))
            .status()
            .expect("scour runs");
        assert!(status.success());
        ["metrics.csv", "velocity_profile.csv"].map(|f| std::fs::read(dir.join(f)).unwrap())
    };
    let (one, two) = (run(1), run(2));
    assert!(one == two, "1 and 2 threads differ");
    let profile = String::from_utf8(one[1].clone()).unwrap();
    let mut lines = profile.lines();
    assert_eq!(lines.next(), Some("y_above_bed_m,u_m_s,samples"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    // Ten rows of water over 5 outputs (0.1-0.3 s): every bin sampled, the top one
    // holding what rose past the laid surface.
    assert!(rows.len() >= 9, "{profile}");
    let samples: f64 = rows.iter().map(|r| r[2]).sum();
    assert_eq!(samples, 400.0 * 5.0, "every water particle once per output");
}

/// The bed forcing against the bed shear (`scenes/bedload.ron`: S = 0.04, θ ≈ 0.22,
/// R = 1.65 grains), started near its steady velocity (0.85 m/s) and run 2 s. The
/// scene's loose top layer falls at the start (it is stepped without its settling)
/// and much of it is released, so that the forcing of #31 is the coupling's force on
/// the bed-bound grains (`bed_grain_shear_pa`, with `WallReaction`) and on the
/// released ones near the bed (`released_grain_shear_pa`). Over the last second,
/// with `fluid_force_reaction` (the scene's), the two must add up to `ρ g_x h` within
/// 25 %, and to the walls' force on the water, which its momentum balance measures,
/// within 10 %. Printed beside it: without the reaction (the released grains' force
/// then comes from nowhere: measured, 1.7 τ_b on top of the bed's) and the paper's
/// forcing on the bed (measured: 0.03 τ_b on the bed-bound grains).
#[test]
fn the_wall_reaction_forcing_adds_up_to_the_bed_shear() {
    let run = |forcing: scour_systems::coupling::BedForcing, reaction: bool| {
        let mut source = common::scene("scenes/bedload.ron");
        source.scene.coupling.bed_forcing = forcing;
        source.scene.fluids[0].velocity_m_s = (0.85, 0.0);
        if !reaction {
            source.scene.effects.retain(|e| e != "fluid_force_reaction");
        }
        let (_, series) = common::with_threads(2, || common::simulate(source, 2.0));
        let mean = |name: &str| series.mean_between(name, 1.0, 2.01).unwrap();
        (
            mean("bed_grain_shear_pa"),
            mean("released_grain_shear_pa"),
            mean("bed_shear_stress_pa"),
            mean("wall_shear_on_water_pa"),
        )
    };
    use scour_systems::coupling::BedForcing::{Paper, WallReaction};
    let (reaction, released, tau, water) = run(WallReaction, true);
    let (one_way, one_way_released, _, one_way_water) = run(WallReaction, false);
    let (paper, _, tau_paper, _) = run(Paper, true);
    println!(
        "over 1-2 s, WallReaction: bed grains {reaction:.2} Pa + released grains {released:.2} Pa = {:.2} tau_b ({tau:.2} Pa), the water's loss {water:.2} Pa; one-way: {one_way:.2} + {one_way_released:.2} Pa against the water's loss {one_way_water:.2} Pa; Paper: bed grains {paper:.2} Pa of {tau_paper:.2} Pa ({:.2})",
        (reaction + released) / tau,
        paper / tau_paper
    );
    assert!(
        released > 0.05 * tau,
        "the released grains take a share: {released} Pa"
    );
    let all = reaction + released;
    assert!(
        (all / tau - 1.0).abs() < 0.25,
        "all grains {all} Pa against {tau} Pa"
    );
    assert!(
        (all / water - 1.0).abs() < 0.1,
        "all grains {all} Pa against the water's loss {water} Pa"
    );
}

/// `scour check` names the period, the bed forcing and the closure's parameters.
#[test]
fn scour_check_prints_the_period_the_bed_forcing_and_the_closure() {
    common::assert_check_prints(
        "scenes/bedload.ron",
        &[
            "periodic along x: [0, 0.2) m, period 0.2 m",
            "bed forcing: WallReaction (filtered over 0.02 s)",
            "parameters of turbulence: (model:\"smagorinsky\",karman:0.41,smagorinsky_coefficient:0.173)",
        ],
    );
}

/// Eq. 8's scaling of a bed grain by `n0/ns0` has a floor of spacing: the channel at
/// `l0 = d/2` (where one grain at the water's closest approach weighs 8 n0, and the run
/// threw a water particle off at 20 m/s at its 14th step) is refused, naming the
/// spacing and the finest one admitted; the shipped `l0 = d` weighs 0.16 n0.
#[test]
fn a_spacing_below_the_bed_scaling_s_floor_is_refused() {
    use scour::effects::single_grain_weight;
    assert!((single_grain_weight(0.005, 0.005, 2.1) - 0.156).abs() < 1e-3);
    assert!((single_grain_weight(0.005, 0.0025, 2.1) - 8.0).abs() < 0.01);
    let mut source = common::scene("scenes/open_channel.ron");
    source
        .apply_overrides(&[
            "numerics.particle_spacing_m=0.0025".into(),
            "numerics.time_step_s=2.5e-5".into(),
        ])
        .unwrap();
    let error = match Simulation::new(source, &Registry::with_builtin_effects()) {
        Ok(_) => panic!("the channel at d/2 was accepted"),
        Err(e) => e.to_string(),
    };
    println!("{error}");
    assert!(error.contains("open_channel.ron:"), "{error}");
    assert!(error.contains("numerics.particle_spacing_m"), "{error}");
    assert!(error.contains("8.00 n0"), "{error}");
    assert!(error.contains("at least 0.0028 m"), "{error}");
}

/// The wall-reaction forcing with a turbulence closure (`scenes/bedload.ron`: the eddy
/// viscosity of the water beside the bed computed once per particle, in parallel, the
/// marks set by the grains in any order), spread over 3 d and with the near-bed
/// bursts of `bed_fluctuation` (drawn by grain and step), runs with 1 and 2 threads to
/// the same bytes.
#[test]
fn the_wall_reaction_with_a_closure_and_bursts_is_the_same_on_one_and_two_threads() {
    let text = std::fs::read_to_string(repo_path("scenes/bedload.ron")).unwrap();
    let text = text
        .replace(
            "coupling: Coupling(bed_forcing: WallReaction)",
            "coupling: Coupling(bed_forcing: WallReaction, bed_forcing_smoothing_d: 3.0)",
        )
        .replace(
            "\"redeposition\",",
            "\"redeposition\", \"bed_fluctuation\",",
        );
    assert!(text.contains("bed_forcing_smoothing_d") && text.contains("bed_fluctuation"));
    let scene = scratch_dir("bedload_bursts").join("bedload_bursts.ron");
    std::fs::write(&scene, text).unwrap();
    let run = |threads: usize| {
        let dir = scratch_dir(&format!("bedload_{threads}"));
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_scour"))
            .args(["run", "--quiet", "--until", "0.2", "--threads"])
            .arg(threads.to_string())
            .arg("--out")
            .arg(&dir)
            .arg(&scene)
            .status()
            .expect("scour runs");
        assert!(status.success());
        std::fs::read(dir.join("metrics.csv")).unwrap()
    };
    assert!(run(1) == run(2), "1 and 2 threads differ");
}

/// Exposure weights without a spreading radius would do nothing: refused, naming the
/// field.
#[test]
fn exposure_weights_without_a_spreading_are_refused() {
    let mut source = common::scene("scenes/bedload.ron");
    source
        .apply_overrides(&["coupling.bed_forcing_exposure_weighted=true".into()])
        .unwrap();
    let error = match Simulation::new(source, &Registry::with_builtin_effects()) {
        Ok(_) => panic!("exposure weights without a spreading were accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        error.contains("coupling.bed_forcing_exposure_weighted"),
        "{error}"
    );
    assert!(error.contains("bed_forcing_smoothing_d"), "{error}");
}

/// `bed_fluctuation` modulates the `WallReaction` forcing; with the paper's drag it
/// is refused, naming the effect and the field it needs.
#[test]
fn bed_fluctuation_without_the_wall_reaction_is_refused() {
    let mut source = common::scene("scenes/bed_still_water.ron");
    source.scene.effects.push("bed_fluctuation".into());
    let error = match Simulation::new(source, &Registry::with_builtin_effects()) {
        Ok(_) => panic!("bed_fluctuation was accepted with the paper's drag"),
        Err(e) => e.to_string(),
    };
    assert!(error.contains("bed_fluctuation"), "{error}");
    assert!(
        error.contains("coupling.bed_forcing: WallReaction"),
        "{error}"
    );
}

/// A smoothing radius beyond the Laplacian radius (which the neighbour lists cover)
/// is refused, naming the field and the largest radius admitted.
#[test]
fn a_smoothing_beyond_the_laplacian_radius_is_refused() {
    for value in ["3.2", "-1"] {
        let mut source = common::scene("scenes/bedload.ron");
        source
            .apply_overrides(&[format!("coupling.bed_forcing_smoothing_d={value}")])
            .unwrap();
        let error = match Simulation::new(source, &Registry::with_builtin_effects()) {
            Ok(_) => panic!("a smoothing of {value} d was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(
            error.contains("coupling.bed_forcing_smoothing_d"),
            "{error}"
        );
        assert!(error.contains("[0, 3.100] grain diameters"), "{error}");
    }
}
