//! Rolling resistance (model C of Ai, Chen, Rotter & Ooi 2011) against its closed
//! forms, and the angle of repose it gives a pile.
//!
//! - A sphere (`I = 0.4 m r²`) rolling on a floor under the limit torque
//!   `μ_r R* m g` (a wall: `R* = r`) decelerates at `a = μ_r g / 1.4` and stops after
//!   `v0² / (2a)`: both within 2 %. With `μ_r = 0` a sliding sphere ends rolling at
//!   `5/7 v0`, as without the effect (2 %).
//! - On an incline it rests while `tan θ ≤ μ_r` and rolls above: at rest at 0.95 of
//!   the threshold angle, rolling at 1.05 (the threshold within 5 %), and at 15° it
//!   accelerates at `g (sin θ − μ_r cos θ) / 1.4` (2 %).
//! - `scenes/angle_of_repose.ron` settles (kinetic energy below 1e-6 of its peak) with
//!   its flanks between 28° and 38°; without rolling resistance below 12°.
//! - The histories survive re-sorts and rebuilds bit for bit, and a collapsing pile's
//!   mechanical energy never exceeds its start.

mod common;

use common::grains::{
    DIAMETER, assert_histories_survive_resorting, floor_scene, two_grains_on_an_incline, velocities,
};
use common::{repo_path, scene, with_threads};
use scour::prelude::*;
use scour_systems::dem::DemState;
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::Vector;

const G: f64 = 9.81;
const DT: f64 = 2e-5;
const MU_R: f64 = 0.1;

/// [`floor_scene`] with rolling resistance of coefficient `mu_r`.
fn rolling_floor(gravity: Vector, v0: f64, mu_r: f64) -> SceneSource {
    let mut source = floor_scene(gravity, v0);
    source.scene.effects.push("rolling_resistance".into());
    source.scene.parameters.insert(
        "rolling_resistance".into(),
        ron::from_str(&format!("(coefficient: {mu_r}, damping_ratio: 0.3)")).unwrap(),
    );
    source
}

/// Positions and velocities along the floor of grain 0 after every step.
fn trajectory(source: SceneSource, steps: usize) -> Vec<(f64, f64)> {
    let mut simulation = Simulation::new(source, &Registry::default()).unwrap();
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        simulation.step();
        let world = simulation.world();
        let slot = world.resource::<DemState>().slot_of_grain[0] as usize;
        let p = world.resource::<ParticleBuffers>();
        out.push((p.position[slot].x, p.velocity[slot].x));
    }
    out
}

#[test]
fn a_rolling_sphere_decelerates_at_the_limit_torque_and_stops_where_the_closed_form_says() {
    let v0 = 0.3;
    let mut source = rolling_floor(Vector::new(0.0, -G), v0, MU_R);
    // Rolling without slipping from the start: ω = −v/r.
    source.scene.grains[0].angular_velocity_rad_s = -v0 / (0.5 * DIAMETER);
    let expected = MU_R * G / 1.4;
    let stop_time = v0 / expected;
    let path = trajectory(source, (1.3 * stop_time / DT) as usize);
    let at = |t: f64| path[(t / DT).round() as usize - 1];
    let deceleration = (at(0.1).1 - at(0.3).1) / 0.2;
    let stop = path.iter().position(|&(_, v)| v <= 0.0).expect("it stops");
    let distance = path[stop].0 - path[0].0 + v0 * DT;
    let expected_distance = v0 * v0 / (2.0 * expected);
    println!(
        "rolling, mu_r = {MU_R}: deceleration {deceleration:.5} m/s² (closed form {expected:.5}), \
         stopped after {:.4} s and {distance:.5} m (closed form {stop_time:.4} s, {expected_distance:.5} m)",
        (stop + 1) as f64 * DT
    );
    assert!((deceleration / expected - 1.0).abs() < 0.02);
    assert!((distance / expected_distance - 1.0).abs() < 0.02);
    // At rest afterwards: the spring's elastic recovery rocks it back a little, then
    // the dashpot damps it.
    let (x_end, v_end) = *path.last().unwrap();
    assert!(v_end.abs() < 1e-3, "still moving at {v_end} m/s");
    assert!((x_end - path[stop].0).abs() < 0.01 * distance);
}

#[test]
fn with_a_zero_coefficient_a_sliding_sphere_rolls_on_at_five_sevenths() {
    let v0 = 0.5;
    let path = trajectory(rolling_floor(Vector::new(0.0, -G), v0, 0.0), 4000);
    let v = path.last().unwrap().1;
    println!(
        "mu_r = 0: final speed {v:.5} m/s (5/7 v0 = {:.5})",
        5.0 / 7.0 * v0
    );
    assert!((v / (5.0 / 7.0 * v0) - 1.0).abs() < 0.02);
    // And exactly as without the effect.
    let plain = velocities(
        &mut Simulation::new(floor_scene(Vector::new(0.0, -G), v0), &Registry::default()).unwrap(),
        4000,
    );
    assert_eq!(plain.last().unwrap().0.x, v);
}

#[test]
fn on_an_incline_it_rests_below_atan_mu_r_and_rolls_above() {
    let threshold = MU_R.atan();
    let incline = |theta: f64| Vector::new(G * theta.sin(), -G * theta.cos());
    let steps = (1.0 / DT) as usize;
    // Below: after the spring's elastic creep, at rest.
    let below = trajectory(rolling_floor(incline(0.95 * threshold), 0.0, MU_R), steps);
    let (x, v) = *below.last().unwrap();
    println!(
        "incline at 0.95 atan(mu_r): moved {:.3e} m, speed {v:.2e} m/s after 1 s",
        x - below[0].0
    );
    assert!(v.abs() < 1e-4 && (x - below[0].0).abs() < 0.05 * DIAMETER);
    // Above: it rolls down and keeps accelerating.
    let above = trajectory(rolling_floor(incline(1.05 * threshold), 0.0, MU_R), steps);
    let (x, v) = *above.last().unwrap();
    println!(
        "incline at 1.05 atan(mu_r): moved {:.3e} m, speed {v:.2e} m/s after 1 s",
        x - above[0].0
    );
    assert!(v > 1e-3 && x - above[0].0 > DIAMETER);
    // Steeper, against the closed form of the rolling acceleration.
    let theta = 15f64.to_radians();
    let path = trajectory(rolling_floor(incline(theta), 0.0, MU_R), steps);
    let at = |t: f64| path[(t / DT).round() as usize - 1].1;
    let acceleration = (at(0.6) - at(0.1)) / 0.5;
    let expected = G * (theta.sin() - MU_R * theta.cos()) / 1.4;
    println!("incline at 15°: a = {acceleration:.5} m/s², closed form {expected:.5}");
    assert!((acceleration / expected - 1.0).abs() < 0.02);
}

/// The rolling springs are keyed by the partner's id: two grains rolling and rubbing
/// down an incline follow the same trajectory, with the same histories, when the
/// buffers are reversed and the grid rebuilt before every step.
#[test]
fn rolling_history_survives_neighbour_rebuilds_and_resorting() {
    let gravity = Vector::new(G * 0.3f64.sin(), -G * 0.3f64.cos());
    let saw_rolling = assert_histories_survive_resorting(
        || two_grains_on_an_incline(rolling_floor(gravity, 0.0, 0.3)),
        3000,
        |histories| {
            histories
                .iter()
                .any(|h| h.rolling.iter().any(|m| m.abs() > 0.0))
        },
    );
    assert!(saw_rolling, "the test never exercised a rolling spring");
}

/// Runs `scenes/angle_of_repose.ron` with `overrides` to its end; returns the angle
/// at the end and the ratio of the final to the peak kinetic energy of the grains.
fn repose(overrides: &[&str]) -> (f64, f64, TimeSeries) {
    let mut source = scene("scenes/angle_of_repose.ron");
    source
        .apply_overrides(&overrides.iter().map(|s| s.to_string()).collect::<Vec<_>>())
        .unwrap();
    let end = source.scene.end_time_s;
    let (_, series) = with_threads(2, || common::simulate(source, end));
    let energy: Vec<f64> = series
        .column("solid_kinetic_energy_j")
        .iter()
        .zip(series.column("solid_rotational_energy_j"))
        .map(|(t, r)| t + r)
        .collect();
    let peak = energy.iter().copied().fold(0.0, f64::max);
    let angle = *series.column("repose_angle_deg").last().unwrap();
    (angle, energy.last().unwrap() / peak, series)
}

#[test]
fn the_pile_stands_at_the_angle_of_repose_of_sand_and_spreads_without_rolling_resistance() {
    let (angle, rest, series) = repose(&[]);
    println!("angle of repose {angle:.2}° (kinetic energy at the end {rest:.1e} of its peak)");
    assert!(rest < 1e-6, "not settled: {rest:.2e} of the peak");
    assert!(
        (28.0..=38.0).contains(&angle),
        "angle of repose {angle:.2}°"
    );
    // Mechanical energy never above the start (1 % of the potential energy released).
    let potential = series.column("solid_potential_energy_j");
    let total: Vec<f64> = potential
        .iter()
        .zip(series.column("solid_kinetic_energy_j"))
        .zip(series.column("solid_rotational_energy_j"))
        .map(|((p, t), r)| p + t + r)
        .collect();
    let released = total[0] - total.last().unwrap();
    assert!(released > 0.0);
    for (k, e) in total.iter().enumerate() {
        assert!(
            *e <= total[0] + 0.01 * released,
            "energy rose at row {k}: {e} > {}",
            total[0]
        );
    }
    let (free, rest, _) = repose(&["parameters.rolling_resistance.coefficient=0"]);
    println!("without rolling resistance: {free:.2}° ({rest:.1e} of the peak)");
    assert!(free < 12.0, "angle without rolling resistance {free:.2}°");
}

/// The scene `angle_of_repose.ron` with its `rolling_resistance` section replaced.
fn with_section(section: &str) -> Result<Simulation, BuildError> {
    let text = std::fs::read_to_string(repo_path("scenes/angle_of_repose.ron"))
        .unwrap()
        .replacen("(coefficient: 1.0, damping_ratio: 0.3)", section, 1);
    let source = SceneSource::parse(std::path::Path::new("edited_pile.ron"), text)?;
    Simulation::new(source, &Registry::with_builtin_effects())
}

#[test]
fn out_of_range_parameters_are_refused_with_file_line_and_field() {
    let line = std::fs::read_to_string(repo_path("scenes/angle_of_repose.ron"))
        .unwrap()
        .lines()
        .position(|l| l.contains("\"rolling_resistance\": ("))
        .expect("the scene writes the section")
        + 1;
    for (section, field) in [
        (
            "(coefficient: 1.5)",
            "parameters.rolling_resistance.coefficient",
        ),
        (
            "(coefficient: -0.1)",
            "parameters.rolling_resistance.coefficient",
        ),
        (
            "(damping_ratio: 2.0)",
            "parameters.rolling_resistance.damping_ratio",
        ),
        (
            "(coefficent: 0.5)",
            "parameters.rolling_resistance.coefficent",
        ),
    ] {
        let message = match with_section(section) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("`{section}` was accepted"),
        };
        assert!(
            message.contains(&format!("edited_pile.ron:{line}")) && message.contains(field),
            "{section}: {message}"
        );
    }
    // Without dem_contacts the effect is refused, naming what it needs.
    let text = std::fs::read_to_string(repo_path("scenes/angle_of_repose.ron"))
        .unwrap()
        .replacen("\"dem_contacts\", ", "", 1);
    let source = SceneSource::parse(std::path::Path::new("edited_pile.ron"), text).unwrap();
    let message = Simulation::new(source, &Registry::with_builtin_effects())
        .err()
        .expect("refused")
        .to_string();
    assert!(message.contains("dem_contacts"), "{message}");
    // The defaults, and what `scour check` derives from them.
    let simulation = with_section("(damping_ratio: 0.3)").unwrap();
    let rolling = simulation
        .world()
        .resource::<scour_systems::dem::ai2011_rolling_resistance::RollingResistance>();
    let dem = simulation.world().resource::<DemState>();
    let r = 0.5 * DIAMETER;
    let kn = dem.properties.grain.normal_stiffness;
    assert_eq!(rolling.grain.limit_arm, 1.0 * 0.5 * r);
    assert!((rolling.grain.stiffness - 2.25 * kn * (0.5 * r).powi(2)).abs() < 1e-15);
    assert_eq!(rolling.wall.limit_arm, 1.0 * r);
}

#[test]
fn scour_check_prints_the_rolling_constants_per_contact_type() {
    common::assert_check_prints(
        "scenes/angle_of_repose.ron",
        &[
            "rolling grain-grain: k_r = ",
            "rolling grain-wall: k_r = ",
            "limit torque mu_r R* |F_n| = 1.2500e-3 m x |F_n|",
            "limit torque mu_r R* |F_n| = 2.5000e-3 m x |F_n|",
            "parameters of rolling_resistance: (coefficient:1.0,damping_ratio:0.3)",
        ],
    );
}
