//! DEM sand (eqs. 3–4, 13–15) against analytic results.
//!
//! - Head-on and wall impacts: restitution and contact duration within 1 % of the
//!   closed form of the no-pull damped oscillator (`m* x'' + η x' + k x = 0`, solved up
//!   to the instant the force `k x + η x'` first reaches zero). The closed form is
//!   re-derived here, independently of the library.
//! - A sphere sliding on a floor decelerates at `μ g` until it rolls at `5/7 v0`; on an
//!   incline steeper than `atan(3.5 μ)` it slides with `a = g (sin θ − μ cos θ)`, on a
//!   gentler one it rolls with `a = 5/7 g sin θ`: each within 2 %.
//! - A collapsing column comes to rest and no grain sinks into the floor by more than
//!   5 % of its diameter.
//! - Contact history survives re-sorts and neighbour rebuilds.

mod common;

use std::f64::consts::PI;

use common::grains::{
    CONTACT_DURATION, DIAMETER, assert_histories_survive_resorting, floor_scene, grain_mass,
    moving_grain, two_grains_on_an_incline, velocities,
};
use common::{scene, with_threads};
use scour::prelude::*;
use scour::scene::Grain;
use scour_systems::dem::DemState;
use scour_systems::neighbors::NeighborGrid;
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::Vector;

/// Closed-form restitution and duration of a no-pull contact of effective mass `m`
/// with the damping ratio of nominal restitution `e`, the stiffness set so that a
/// grain–grain contact (m/2) lasts CONTACT_DURATION.
fn closed_form(nominal_e: f64, effective_mass: f64) -> (f64, f64) {
    let zeta = -nominal_e.ln() / (PI * PI + nominal_e.ln().powi(2)).sqrt();
    let root = (1.0 - zeta * zeta).sqrt();
    // Force zero where tan(ω_d t) = −2ζ√(1−ζ²)/(1−2ζ²), in (0, π].
    let phase = PI - (2.0 * zeta * root).atan2(1.0 - 2.0 * zeta * zeta);
    let omega_grain = phase / (CONTACT_DURATION * root); // ω0 of the m/2 contact
    let stiffness = 0.5 * grain_mass() * omega_grain * omega_grain;
    let omega0 = (stiffness / effective_mass).sqrt();
    let omega_d = omega0 * root;
    // Damping of this contact: the same ζ with its own effective mass.
    let duration = phase / omega_d;
    let t = duration;
    let velocity_ratio =
        (-zeta * omega0 * t).exp() * ((omega_d * t).cos() - zeta / root * (omega_d * t).sin());
    (-velocity_ratio, duration)
}

fn collision_scene(e: f64, grains: Vec<Grain>) -> SceneSource {
    let mut source = scene("scenes/dem_collision.ron");
    source
        .apply_overrides(&[
            format!("materials.sand.contact.restitution_coefficient={e}"),
            "numerics.time_step_s=1e-6".into(),
        ])
        .unwrap();
    source.scene.grains = grains;
    source
}

/// Restitution (−v_out/v_in) and contact duration (steps with a velocity change × dt)
/// of a relative-velocity history.
fn measure(relative: &[f64], dt: f64, before: f64) -> (f64, f64) {
    let changed: Vec<usize> = (1..relative.len())
        .filter(|&k| (relative[k] - relative[k - 1]).abs() > 1e-12)
        .collect();
    let (first, last) = (changed[0], *changed.last().unwrap());
    (-relative[last] / before, (last - first + 1) as f64 * dt)
}

fn assert_within_one_percent(what: &str, measured: f64, expected: f64) {
    assert!(
        (measured / expected - 1.0).abs() < 0.01,
        "{what}: {measured} against {expected}"
    );
}

#[test]
fn head_on_collision_matches_the_no_pull_closed_form() {
    for e in [0.1, 0.5, 0.9] {
        let grains = vec![
            moving_grain((0.05, 0.05), (0.5, 0.0)),
            moving_grain((0.0555, 0.05), (-0.5, 0.0)),
        ];
        let mut simulation =
            Simulation::new(collision_scene(e, grains), &Registry::default()).unwrap();
        let history = velocities(&mut simulation, 3000);
        let relative: Vec<f64> = history.iter().map(|(a, b)| b.x - a.x).collect();
        let (restitution, duration) = measure(&relative, 1e-6, -1.0);
        let (expected_e, expected_t) = closed_form(e, 0.5 * grain_mass());
        println!(
            "e = {e}: restitution {restitution:.4} (closed form {expected_e:.4}, textbook {e}), duration {duration:.4e} s (closed form {expected_t:.4e} s)"
        );
        assert_within_one_percent("restitution", restitution, expected_e);
        assert_within_one_percent("contact duration", duration, expected_t);
        // Momentum is conserved exactly by the antisymmetric pair force.
        let (a, b) = history.last().unwrap();
        assert!((a.x + b.x).abs() < 1e-12);
    }
}

#[test]
fn wall_impact_matches_the_no_pull_closed_form() {
    for e in [0.1, 0.5, 0.9] {
        let grains = vec![moving_grain((0.145, 0.05), (0.5, 0.0))];
        let mut simulation =
            Simulation::new(collision_scene(e, grains), &Registry::default()).unwrap();
        let history = velocities(&mut simulation, 8000);
        let velocity: Vec<f64> = history.iter().map(|(a, _)| a.x).collect();
        let (restitution, duration) = measure(&velocity, 1e-6, 0.5);
        let (expected_e, expected_t) = closed_form(e, grain_mass());
        println!(
            "wall, e = {e}: restitution {restitution:.4} ({expected_e:.4}), duration {duration:.4e} s ({expected_t:.4e} s)"
        );
        assert_within_one_percent("restitution", restitution, expected_e);
        assert_within_one_percent("contact duration", duration, expected_t);
    }
}

fn speed_history(source: SceneSource, steps: usize) -> Vec<f64> {
    let mut simulation = Simulation::new(source, &Registry::default()).unwrap();
    velocities(&mut simulation, steps)
        .iter()
        .map(|(v, _)| v.x)
        .collect()
}

#[test]
fn sliding_sphere_decelerates_at_mu_g_then_rolls_at_five_sevenths() {
    let (g, mu, v0, dt) = (9.81, 0.5, 0.5, 2e-5);
    let v = speed_history(floor_scene(Vector::new(0.0, -g), v0), 4000);
    let at = |t: f64| v[(t / dt).round() as usize - 1];
    let deceleration = (at(0.005) - at(0.02)) / 0.015;
    println!(
        "sliding: deceleration {deceleration:.4} m/s² (mu g = {:.4}), final speed {:.5} m/s (5/7 v0 = {:.5})",
        mu * g,
        at(0.08),
        5.0 / 7.0 * v0
    );
    assert!((deceleration / (mu * g) - 1.0).abs() < 0.02);
    assert!((at(0.08) / (5.0 / 7.0 * v0) - 1.0).abs() < 0.02);
}

#[test]
fn incline_slides_when_steep_and_rolls_when_gentle() {
    let (g, mu, dt) = (9.81f64, 0.5f64, 2e-5);
    let critical = (3.5 * mu).atan();
    for (theta_deg, rolls) in [(70.0f64, false), (30.0, true)] {
        let theta = theta_deg.to_radians();
        assert_eq!(theta < critical, rolls);
        let gravity = Vector::new(g * theta.sin(), -g * theta.cos());
        let v = speed_history(floor_scene(gravity, 0.0), 6000);
        let at = |t: f64| v[(t / dt).round() as usize - 1];
        let acceleration = (at(0.11) - at(0.01)) / 0.1;
        let expected = if rolls {
            5.0 / 7.0 * g * theta.sin()
        } else {
            g * (theta.sin() - mu * theta.cos())
        };
        println!(
            "incline {theta_deg}°: a = {acceleration:.4} m/s², expected {expected:.4} ({})",
            if rolls { "rolling" } else { "sliding" }
        );
        assert!((acceleration / expected - 1.0).abs() < 0.02);
    }
}

#[test]
fn sand_pile_comes_to_rest_without_sinking_into_the_floor() {
    let source = scene("scenes/sand_pile.ron");
    let (simulation, series) = with_threads(2, || common::simulate(source, 3.0));
    let time = series.column("time_s");
    let energy = series.column("solid_kinetic_energy_j");
    let peak = energy.iter().copied().fold(0.0, f64::max);
    // Rest: below 1e-6 of the peak from some time on, and for at least the last second.
    let rest_from = (0..energy.len())
        .rev()
        .take_while(|&k| energy[k] < 1e-6 * peak)
        .last()
        .map(|k| time[k]);
    println!(
        "solid kinetic energy: peak {peak:.3e} J, final {:.3e} J, at rest from t = {rest_from:?} s",
        energy.last().unwrap()
    );
    assert!(
        rest_from.is_some_and(|t| t <= 2.0),
        "the pile does not come to rest for 1 s"
    );
    let p = simulation.world().resource::<ParticleBuffers>();
    let dem = simulation.world().resource::<DemState>();
    let grains: Vec<Vector> = dem
        .slot_of_grain
        .iter()
        .map(|&s| p.position[s as usize])
        .collect();
    let lowest = grains.iter().map(|x| x.y).fold(f64::INFINITY, f64::min);
    let sink = (0.5 * DIAMETER - lowest) / DIAMETER;
    println!(
        "deepest grain sinks {:.3} % of its diameter into the floor",
        sink * 100.0
    );
    assert!(sink < 0.05);
    // Slope angle of the pile: the top surface from its peak down to one grain high.
    let bins = 100;
    let mut top = vec![0.0f64; bins];
    for x in &grains {
        let b = ((x.x + 0.25) / DIAMETER) as usize;
        top[b.min(bins - 1)] = top[b.min(bins - 1)].max(x.y + 0.5 * DIAMETER);
    }
    let summit = (0..bins)
        .max_by(|&a, &b| top[a].total_cmp(&top[b]))
        .unwrap();
    let flank = |range: Vec<usize>| -> f64 {
        let toe = range
            .iter()
            .copied()
            .find(|&b| top[b] <= 1.5 * DIAMETER)
            .unwrap_or(*range.last().unwrap());
        ((top[summit] - top[toe]) / ((toe as f64 - summit as f64).abs() * DIAMETER))
            .atan()
            .to_degrees()
    };
    let (left, right) = (
        flank((0..summit).rev().collect()),
        flank((summit + 1..bins).collect()),
    );
    println!(
        "pile: height {:.4} m, slope angle {left:.1}° (left), {right:.1}° (right)",
        top[summit]
    );
    assert!(
        series
            .column("max_overlap_over_diameter")
            .iter()
            .all(|&o| o < 0.05)
    );
}

/// A test that fails if the tangential history were reset, or mixed up, when the grid
/// is rebuilt and the buffers re-sorted: two grains rolling and rubbing down an
/// incline, once as they are and once with the buffers reversed and the grid rebuilt
/// before every step, must follow the same trajectory bit for bit.
#[test]
fn tangential_history_survives_neighbour_rebuilds_and_resorting() {
    let gravity = Vector::new(9.81 * 0.4f64.sin(), -9.81 * 0.4f64.cos());
    let saw_history = assert_histories_survive_resorting(
        || two_grains_on_an_incline(floor_scene(gravity, 0.0)),
        3000,
        |histories| {
            histories
                .iter()
                .any(|h| h.displacement.iter().any(|d| d.length() > 1e-9))
        },
    );
    assert!(
        saw_history,
        "the test never exercised a tangential displacement"
    );
}

/// The neighbour grid must cover grains larger than the fluid's effective radii
/// (here d = 8 l0, beyond the 3 × 3 cells of a grid sized for the fluid alone): two
/// such grains collide instead of passing through each other.
#[test]
fn grains_larger_than_the_fluid_radius_still_collide() {
    let grains = vec![
        moving_grain((0.05, 0.05), (0.5, 0.0)),
        moving_grain((0.10, 0.05), (-0.5, 0.0)),
    ];
    let mut source = collision_scene(0.5, grains);
    source
        .apply_overrides(&["materials.sand.diameter_m=0.04".into()])
        .unwrap();
    let mut simulation = Simulation::new(source, &Registry::default()).unwrap();
    let history = velocities(&mut simulation, 40000);
    let (a, b) = history.last().unwrap();
    // A proper rebound: momentum kept, separation at the effective restitution of the
    // nominal 0.5 (0.5503). A grid too small finds the partner only deep in overlap,
    // and the grains fly apart at many times their impact speed.
    assert!(
        (a.x + b.x).abs() < 1e-9,
        "momentum not conserved: {a:?} {b:?}"
    );
    // The restitution depends on the damping ratio alone, not on the grain's mass.
    let (expected, _) = closed_form(0.5, 0.5 * grain_mass());
    assert!(
        ((b.x - a.x) / expected - 1.0).abs() < 0.01,
        "rebound {} against {expected}",
        b.x - a.x
    );
}

/// Grain metrics follow a re-sort made by an earlier measurement (a probe refreshing
/// the grid): the energies of the same state must not change when the buffers are
/// reversed and the grid rebuilt during the observation.
#[test]
fn sand_metrics_after_a_resort_by_a_probe_read_the_right_grains() {
    let mut source = scene("scenes/sand_pile.ron");
    source.scene.probes.push(scour::scene::Probe::SurgeFront {
        name: "front".into(),
    });
    let mut simulation = Simulation::new(source, &Registry::default()).unwrap();
    for _ in 0..2000 {
        simulation.step();
    }
    let energy = |s: &mut Simulation| {
        let m = s.observe();
        (
            m.get("solid_kinetic_energy_j").unwrap(),
            m.get("solid_rotational_energy_j").unwrap(),
        )
    };
    let before = energy(&mut simulation);
    assert!(before.0 > 0.0, "the pile should still be moving");
    {
        let world = simulation.world_mut();
        let n = world.resource::<ParticleBuffers>().len();
        let reverse: Vec<u32> = (0..n as u32).rev().collect();
        world.resource_mut::<ParticleBuffers>().permute(&reverse);
        world.resource_mut::<NeighborGrid>().force_rebuild = true;
    }
    assert_eq!(energy(&mut simulation), before);
}
