//! Hard cases that must stay numerically stable (scenes/stability/, and weir Case 1
//! under a doubled discharge), each run long enough to blow up if it would.
//!
//! Invariants, checked at every output (the `stability_monitor` checks finiteness,
//! the Courant bound, runaway speed, wall penetration and clustering at every step,
//! and would stop the run):
//!
//! - the run completes: every value finite, no criterion broken;
//! - energy: kinetic + potential energy of water and sand never exceeds the initial
//!   mechanical and elastic energy plus what the inflow supplies (1 % tolerance); with
//!   an inflow, no water particle is faster than the inflow speed plus the free fall
//!   over the domain height;
//! - no particle deeper than 0.5 l0 behind a wall line;
//! - every particle is accounted for: present + outflow + escaped (+ displaced by
//!   re-deposited grains) = initial + inflow.
//!
//! `SCOUR_STABILITY_REFINE=2 cargo test --release --test stability -- --nocapture`
//! runs every case at half the spacing, half the time step and, with sand, half the
//! grain diameter (the "full resolution" check, minutes rather than seconds).

mod common;

use common::{scene, simulate, with_threads};
use scour::prelude::*;

/// The spacing and time-step refinement asked for by the environment (1: as shipped).
fn refinement() -> f64 {
    std::env::var("SCOUR_STABILITY_REFINE")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(1.0)
}

/// Runs `path` (with `overrides`) to its end, or to `until` (s), and checks every
/// invariant.
fn hard_case(path: &str, overrides: &[&str], until: Option<f64>) -> TimeSeries {
    let mut source = scene(path);
    let refine = refinement();
    let n = &source.scene.numerics;
    let mut assignments: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    if refine != 1.0 {
        assignments.push(format!(
            "numerics.particle_spacing_m={}",
            n.particle_spacing_m / refine
        ));
        assignments.push(format!("numerics.time_step_s={}", n.time_step_s / refine));
        // The grains are refined with the water: eq. 8 makes the bed a wall of one
        // particle per grain, tight only while d ≈ l0 (the paper's d = l0 = 5 mm);
        // at d = 2 l0 the water runs between the bed grains' centres.
        if let Some(sand) = &source.scene.materials.sand {
            assignments.push(format!(
                "materials.sand.diameter_m={}",
                sand.diameter_m / refine
            ));
        }
    }
    source.apply_overrides(&assignments).unwrap();
    let end = until.unwrap_or(source.scene.end_time_s);
    let started = std::time::Instant::now();
    // As `scour run` does: the sand settles first (a bed that settles during the run
    // moves bed-bound grains, walls for the water, into it).
    let series = with_threads(2, || {
        let mut simulation =
            Simulation::new(source.clone(), &Registry::with_builtin_effects()).unwrap();
        simulation.settle(|_, _| {});
        let series = scour::series::simulate(&mut simulation, end);
        assert!(
            simulation.instability().is_none(),
            "{path}: unstable: {:?}",
            simulation.instability()
        );
        series
    });
    println!(
        "{path} {overrides:?} (refinement {refine}): {:.2} s simulated in {:.1} s",
        end,
        started.elapsed().as_secs_f64()
    );
    check_invariants(path, &source.scene, &series);
    series
}

fn column_or_zero(series: &TimeSeries, name: &str) -> Vec<f64> {
    if series.columns.iter().any(|c| c == name) {
        series.column(name)
    } else {
        vec![0.0; series.rows.len()]
    }
}

fn check_invariants(path: &str, scene: &Scene, series: &TimeSeries) {
    let get = |name| column_or_zero(series, name);
    let energy: Vec<f64> = [
        "kinetic_energy_j",
        "potential_energy_j",
        "solid_kinetic_energy_j",
        "solid_rotational_energy_j",
        "solid_potential_energy_j",
    ]
    .iter()
    .map(|c| get(c))
    .fold(vec![0.0; series.rows.len()], |sum, c| {
        sum.iter().zip(&c).map(|(a, b)| a + b).collect()
    });
    let initial = energy[0] + get("elastic_energy_j")[0];
    let inflow = get("n_inflow_total");
    let outflow = get("n_outflow_total");
    let grains_out = get("n_grains_out_total");
    let escaped = get("n_escaped_total");
    let displaced = get("n_displaced_total");
    let present: Vec<f64> = get("n_fluid")
        .iter()
        .zip(get("n_solid"))
        .map(|(f, s)| f + s)
        .collect();
    let penetration = get("max_wall_penetration_over_l0");
    for k in 0..series.rows.len() {
        let time = series.column("time_s")[k];
        assert_eq!(
            present[k] + outflow[k] + grains_out[k] + escaped[k] + displaced[k],
            present[0] + inflow[k],
            "{path}: particles unaccounted for at t = {time}"
        );
        assert!(
            penetration[k] <= 0.5,
            "{path}: a particle {} l0 inside a wall at t = {time}",
            penetration[k]
        );
        if scene.inflow.is_none() {
            assert!(
                energy[k] <= initial + 0.01 * initial.abs(),
                "{path}: energy {} J/m at t = {time} exceeds the initial {initial} J/m",
                energy[k]
            );
        }
    }
    if let Some(inflow) = &scene.inflow {
        let g = scene.gravity_m_s2.1.abs();
        let height = scene.domain.max_m.1 - scene.domain.min_m.1;
        let speed = inflow.unit_discharge_m2_s / inflow.depth(g);
        let bound = (speed * speed + 2.0 * g * height).sqrt();
        let fastest = series
            .column("max_speed_m_s")
            .into_iter()
            .fold(0.0, f64::max);
        assert!(
            fastest <= bound,
            "{path}: a water particle at {fastest} m/s, faster than the inflow and free fall allow ({bound} m/s)"
        );
    }
}

#[test]
fn a_jet_at_a_tenth_of_the_sound_speed_hits_a_wall() {
    let series = hard_case("scenes/stability/jet_impact.ron", &[], None);
    let fastest = series
        .column("max_speed_m_s")
        .into_iter()
        .fold(0.0, f64::max);
    println!("fastest water {fastest:.2} m/s (thrown at 3 m/s)");
}

#[test]
fn a_dam_break_against_an_obstacle_splashes_and_reenters() {
    hard_case("scenes/stability/dam_break_obstacle.ron", &[], None);
}

#[test]
fn water_from_a_perturbed_lattice_settles() {
    let series = hard_case("scenes/stability/perturbed_lattice.ron", &[], None);
    let kinetic = series.column("kinetic_energy_j");
    let peak = kinetic.iter().copied().fold(0.0, f64::max);
    println!(
        "kinetic energy: peak {peak:.2} J/m (from {:.1} J/m of initial elastic energy), {:.3} J/m at the end",
        series.column("elastic_energy_j")[0],
        kinetic.last().unwrap()
    );
    assert!(
        *kinetic.last().unwrap() < 0.2 * peak,
        "the disordered start does not calm down"
    );
}

#[test]
fn water_that_settling_grains_moved_into_is_displaced() {
    // The water is held still while the pile settles (and slumps) into it: without the
    // displacement, water particles start the run a tenth of a spacing from a grain
    // centre, inside a wall, and are thrown out at 20 m/s at full resolution.
    use scour_systems::components::Phase;
    use scour_systems::dem::SETTLED_WATER_CLEARANCE;
    use scour_systems::particles::ParticleBuffers;
    // Without rolling resistance: with it the packed pile holds its slope and does not
    // slump while it settles, and this test needs grains that move into the water.
    let mut source = scene("scenes/stability/submerged_pile.ron");
    source.scene.effects.retain(|e| e != "rolling_resistance");
    let l0 = source.scene.numerics.particle_spacing_m;
    let d = source.scene.materials.sand.as_ref().unwrap().diameter_m;
    let mut simulation = Simulation::new(source, &Registry::with_builtin_effects()).unwrap();
    let fluid_before = simulation.initial_counts()[Phase::Fluid as usize];
    let report = with_threads(2, || simulation.settle(|_, _| {})).unwrap();
    println!("{report:?}");
    assert!(
        report.displaced_water > 0,
        "the slumping pile displaces water"
    );
    assert_eq!(
        simulation.initial_counts()[Phase::Fluid as usize],
        fluid_before - report.displaced_water
    );
    let p = simulation.world().resource::<ParticleBuffers>();
    let clearance = SETTLED_WATER_CLEARANCE * 0.5 * (d + l0);
    for i in (0..p.len()).filter(|&i| p.phase[i] == Phase::Fluid) {
        for j in (0..p.len()).filter(|&j| p.phase[j] == Phase::Solid) {
            let gap = (p.position[i] - p.position[j]).length();
            assert!(gap >= clearance, "water {gap} m from a grain centre");
        }
    }
    assert_eq!(
        p.count(Phase::Fluid) as f64,
        simulation.observe().get("n_fluid").unwrap()
    );
}

#[test]
fn a_submerged_sand_pile_gains_no_energy() {
    let series = hard_case("scenes/stability/submerged_pile.ron", &[], None);
    let sand = series.column("solid_kinetic_energy_j");
    println!(
        "sand kinetic energy: {:.3e} J/m at the start, {:.3e} at the end, {:.3e} at most",
        sand[0],
        sand.last().unwrap(),
        sand.iter().copied().fold(0.0, f64::max)
    );
    // Without rolling resistance (the paper's contact law) the pile slumps towards a
    // flat layer (tests/dem.rs: a 3–4° slope), and grains that roll clear of the others
    // are released; what matters here is that it gains no energy and comes to rest.
    let bound = series.column("n_bed_bound");
    println!(
        "bed-bound grains: {} at the start, {} at the end",
        bound[0],
        bound.last().unwrap()
    );
    assert!(
        *sand.last().unwrap() < 1e-6,
        "the sand does not come to rest"
    );
}

#[test]
fn a_bed_under_a_strong_jet_releases_mass_and_stays_stable() {
    // Weir Case 1 at twice the paper's discharge.
    let series = hard_case(
        "scenes/weir_case1.ron",
        &["inflow.unit_discharge_m2_s=0.024"],
        Some(0.5),
    );
    let released = *series.column("n_released_total").last().unwrap();
    println!("{released} grains released");
    assert!(released > 100.0, "the strong jet releases the bed");
}

#[test]
fn a_thin_film_runs_down_the_slope() {
    let series = hard_case("scenes/stability/thin_film.ron", &[], None);
    let fastest = series
        .column("max_speed_m_s")
        .into_iter()
        .fold(0.0, f64::max);
    assert!(fastest > 0.3, "the film did not run: {fastest} m/s");
}

#[test]
fn particles_leaving_through_every_edge_are_counted() {
    let series = hard_case("scenes/stability/domain_edges.ron", &[], None);
    let escaped = series.column("n_escaped_total");
    let start = series.column("n_fluid")[0] + series.column("n_solid")[0];
    assert_eq!(
        *escaped.last().unwrap(),
        start,
        "every particle left and was counted"
    );
    assert_eq!(*series.column("n_fluid").last().unwrap(), 0.0);
}

#[test]
fn particles_leaving_past_an_outfall_at_the_domain_edge_are_counted_once() {
    // The outfall sits on the domain's east edge: what leaves there is outflow; what
    // leaves through the other edges is taken by the outfall too (it removes anything
    // outside the domain), and must not be counted again as escaped.
    let mut source = scene("scenes/stability/domain_edges.ron");
    source.scene.outflow = Some(scour::scene::OutflowBoundary { x_m: 0.20 });
    source.scene.effects.push("outflow".into());
    let (_, series) = with_threads(2, || simulate(source.clone(), source.scene.end_time_s));
    check_invariants("domain_edges + outflow", &source.scene, &series);
    let start = series.column("n_fluid")[0] + series.column("n_solid")[0];
    let gone = series.column("n_outflow_total").last().unwrap()
        + series.column("n_grains_out_total").last().unwrap()
        + series.column("n_escaped_total").last().unwrap();
    assert_eq!(gone, start, "each particle counted once");
}

/// The jet of `jet_impact.ron` with `adaptive_time_step`, and its parameters.
fn adaptive_jet(section: &str) -> Simulation {
    let mut source = scene("scenes/stability/jet_impact.ron");
    // The scene's step is the cap: at c Δt / l0 = 0.198 the acoustic bound takes over
    // as soon as the water moves.
    source.scene.numerics.time_step_s = 3.3e-5;
    source.scene.effects.push("adaptive_time_step".into());
    source
        .scene
        .parameters
        .insert("adaptive_time_step".into(), ron::from_str(section).unwrap());
    Simulation::new(source, &Registry::with_builtin_effects()).unwrap()
}

#[test]
fn the_adaptive_time_step_follows_the_speed_and_keeps_every_bound() {
    let mut simulation = adaptive_jet("(courant_number: 0.2)");
    let series = with_threads(2, || scour::series::simulate(&mut simulation, 0.4));
    assert!(
        simulation.instability().is_none(),
        "{:?}",
        simulation.instability()
    );
    let scene = &simulation.source().scene;
    let (l0, c) = (
        scene.numerics.particle_spacing_m,
        scene.numerics.sound_speed_m_s,
    );
    let dt = series.column("dt_s");
    let speed = series.column("max_speed_m_s");
    for (k, (&dt, &u)) in dt.iter().zip(&speed).enumerate().skip(1) {
        // dt comes from the previous step's speed: allow 2 % for the change.
        let acoustic = (c + u) * dt / l0;
        assert!(
            acoustic <= 0.2 * 1.02,
            "row {k}: (c + u) dt / l0 = {acoustic}"
        );
        assert!(dt <= scene.numerics.time_step_s);
    }
    let (shortest, longest) = dt
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &d| (a.min(d), b.max(d)));
    println!("adaptive dt from {shortest:.3e} to {longest:.3e} s");
    assert!(
        shortest < 0.9 * longest,
        "the step did not follow the splash"
    );
    check_invariants("jet_impact (adaptive)", scene, &series);
}

#[test]
fn a_time_step_below_the_floor_stops_the_run_with_a_diagnosis() {
    let mut simulation = adaptive_jet("(min_time_step_s: 1.0e-3)");
    with_threads(2, || scour::series::simulate(&mut simulation, 0.01));
    let diagnosis = simulation.instability().expect("stopped at the floor");
    assert_eq!(diagnosis.criterion, "time_step_floor");
    assert_eq!(diagnosis.step, 1);
    assert!(
        diagnosis.detail.contains("below the floor"),
        "{}",
        diagnosis.detail
    );
}
