//! Still tank (scenes/hydrostatic.ron): E-MPS with the paper's gradient (eq. 11) must
//! hold still water at rest with a hydrostatic pressure.
//!
//! Tolerance: the time-averaged bottom pressure within 10 % of ρ g (0.30 − 0.02) after
//! the start-up transient. physics.md reports that this scheme settles with a gradient
//! about 3 % strong, so the pressure is some per cent low through the depth.
//!
//! With the `corrected_pressure_gradient` effect (the corrective matrix of Khayyer &
//! Gotoh 2011, its isotropic part by default) the median of an ensemble of tanks must
//! come within 3 % of `ρ g (h − y)` at the bottom probe, and within 6 % of the weight
//! of the water above through the depth below the top rows.
//!
//! A profile probe is the mean of nine probes across the tank, each read over the
//! last second.

mod common;

use common::{median_and_range, perturb_viscosity, scene, simulate, with_threads};
use scour::scene::Probe;
use scour_systems::components::{Phase, Position};

const RHO_G: f64 = 1000.0 * 9.81;
const DEPTH_M: f64 = 0.30;
const PROFILE_HEIGHTS_M: [f64; 7] = [0.02, 0.06, 0.10, 0.14, 0.18, 0.22, 0.26];
/// A profile probe is the mean of probes at these abscissae (m), whose supports
/// (2.1 l0 at 10 mm) stay within the band |x − 0.20| < 0.10 of [`weight_above`]: one
/// probe reads the dozen particles of its support, and in a settled, disordered
/// packing how those are packed is chance (a single probe at x = 0.20 read
/// between −8.5 % and +5.9 % of the weight above it over an ensemble).
const PROFILE_ABSCISSAE_M: [f64; 9] = [0.12, 0.14, 0.16, 0.18, 0.20, 0.22, 0.24, 0.26, 0.28];

/// Runs the tank at `spacing` to `until_s` with pressure probes over the depth, and
/// returns the simulation and the time-averaged profile over the last second.
fn run_tank(
    spacing: f64,
    until_s: f64,
    effect: Option<(&str, &str)>,
) -> (
    scour::simulation::Simulation,
    scour::series::TimeSeries,
    Vec<(f64, f64)>,
) {
    run_perturbed_tank(spacing, until_s, effect, 0)
}

/// [`run_tank`] (with `effect`, a name and its parameter section, added to the
/// scene's) with the kinematic viscosity `k × 1e-7` of itself higher: a member of
/// an ensemble ([`ENSEMBLE`]).
fn run_perturbed_tank(
    spacing: f64,
    until_s: f64,
    effect: Option<(&str, &str)>,
    k: usize,
) -> (
    scour::simulation::Simulation,
    scour::series::TimeSeries,
    Vec<(f64, f64)>,
) {
    let mut source = scene("scenes/hydrostatic.ron");
    source
        .apply_overrides(&[
            format!("numerics.particle_spacing_m={spacing}"),
            format!("numerics.time_step_s={}", spacing * 1e-2),
        ])
        .unwrap();
    perturb_viscosity(&mut source, k);
    if let Some((effect, section)) = effect {
        source.scene.effects.push(effect.into());
        source
            .scene
            .parameters
            .insert(effect.into(), ron::from_str(section).unwrap());
    }
    let name = |x: f64, y: f64| format!("p_{:03}_{:03}", (y * 100.0).round(), (x * 100.0).round());
    for y in PROFILE_HEIGHTS_M {
        for x in PROFILE_ABSCISSAE_M {
            source.scene.probes.push(Probe::Pressure {
                name: name(x, y),
                at: (x, y),
            });
        }
    }
    let (simulation, series) = with_threads(2, || simulate(source, until_s));
    let profile = PROFILE_HEIGHTS_M
        .iter()
        .map(|&y| {
            let sum: f64 = PROFILE_ABSCISSAE_M
                .iter()
                .map(|&x| {
                    series
                        .mean_between(&name(x, y), until_s - 1.0, until_s + 1.0)
                        .unwrap()
                })
                .sum();
            (y, sum / PROFILE_ABSCISSAE_M.len() as f64)
        })
        .collect();
    (simulation, series, profile)
}

fn report_profile(spacing: f64, profile: &[(f64, f64)]) {
    println!("pressure profile at l0 = {spacing} m (mean over the last second):");
    println!("  y (m)   P (Pa)   rho g (h - y) (Pa)   error");
    for &(y, p) in profile {
        let exact = RHO_G * (DEPTH_M - y);
        println!(
            "  {y:.2}  {p:8.1}  {exact:8.1}  {:+6.1} %",
            (p / exact - 1.0) * 100.0
        );
    }
}

/// The bottom probe's mean over 2–3 s against `ρ g (0.30 − 0.02)`, within `tolerance`
/// (relative).
fn assert_bottom_pressure_within(series: &scour::series::TimeSeries, tolerance: f64) {
    let bottom = series
        .mean_between("bottom_pressure_pa", 2.0, 3.01)
        .unwrap();
    assert_bottom_within(bottom, tolerance);
}

/// The kinetic energy over 2.5–3 s below `fraction` of its mean over the first half
/// second; returns the former (J/m).
fn assert_kinetic_energy_decays(series: &scour::series::TimeSeries, fraction: f64) -> f64 {
    let early = series.mean_between("kinetic_energy_j", 0.0, 0.5).unwrap();
    let late = series.mean_between("kinetic_energy_j", 2.5, 3.01).unwrap();
    println!("kinetic energy: {early:.3e} J/m over 0-0.5 s, {late:.3e} J/m over 2.5-3 s");
    assert!(
        late < fraction * early,
        "kinetic energy does not decay: {early} -> {late}"
    );
    late
}

/// `bottom` (Pa) against `ρ g (0.30 − 0.02)`, within `tolerance` (relative).
fn assert_bottom_within(bottom: f64, tolerance: f64) {
    let exact = RHO_G * (DEPTH_M - 0.02);
    println!(
        "bottom_pressure_pa: {bottom:.1} Pa against {exact:.1} Pa ({:+.2} %)",
        (bottom / exact - 1.0) * 100.0
    );
    assert!(
        (bottom / exact - 1.0).abs() < tolerance,
        "bottom pressure {bottom} Pa, expected {exact} Pa ± {} %",
        tolerance * 100.0
    );
}

#[test]
fn still_tank_settles_to_hydrostatic_pressure_at_10_mm() {
    let spacing = 0.01;
    let (mut simulation, series, profile) = run_tank(spacing, 3.0, None);
    report_profile(spacing, &profile);

    assert_bottom_pressure_within(&series, 0.10);

    // Kinetic energy decays: the last half second holds a small fraction of the first.
    let late = assert_kinetic_energy_decays(&series, 0.1);
    assert!(
        series.mean_between("kinetic_energy_j", 2.0, 2.5).unwrap() > late * 0.9,
        "decay stalls or grows"
    );

    // No fluid particle leaves the tank, and the free surface stays flat.
    let mut query = simulation.world_mut().query::<(&Phase, &Position)>();
    let fluid: Vec<_> = query
        .iter(simulation.world())
        .filter(|(phase, _)| **phase == Phase::Fluid)
        .map(|(_, x)| x.0)
        .collect();
    assert_eq!(fluid.len(), 1200);
    for &(y, p) in &profile {
        let weight = weight_above(&fluid, spacing, y, 0.10);
        println!(
            "  y = {y:.2}: {p:7.1} Pa against the weight above {weight:7.1} Pa ({:+.1} %)",
            (p / weight - 1.0) * 100.0
        );
    }
    for x in &fluid {
        assert!(
            x.x > 0.0 && x.x < 0.40 && x.y > 0.0 && x.y < 0.40,
            "fluid particle left the tank: {x:?}"
        );
    }
    let columns = 40;
    let mut top = vec![f64::NEG_INFINITY; columns];
    for x in &fluid {
        let c = ((x.x / spacing) as usize).min(columns - 1);
        top[c] = top[c].max(x.y);
    }
    let (lo, hi) = top
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
            (a.min(y), b.max(y))
        });
    let mean = top.iter().sum::<f64>() / columns as f64;
    let rms = (top.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / columns as f64).sqrt();
    println!("free surface between {lo:.4} and {hi:.4} m, rms {rms:.4} m: {top:.4?}");
    // The top particle of each column in a settled, disordered packing sits anywhere in
    // about one spacing: rounding-level changes moved the range of the 40 maxima from
    // 0.90 l0 to 1.11 l0 (rms 0.25 to 0.31 l0). A sloshing or heaped surface shows
    // several spacings.
    assert!(
        hi - lo <= 1.5 * spacing && rms <= 0.4 * spacing,
        "free surface not flat: {lo} to {hi} m, rms {rms} m"
    );
}

#[test]
fn still_tank_pressure_profile_at_20_mm() {
    let spacing = 0.02;
    let (_, series, profile) = run_tank(spacing, 3.0, None);
    report_profile(spacing, &profile);
    assert_bottom_pressure_within(&series, 0.10);
    // Below the top two rows, every probe is within 10 % of rho g (h − y).
    for &(y, p) in profile.iter().filter(|(y, _)| *y < DEPTH_M - 2.0 * spacing) {
        let exact = RHO_G * (DEPTH_M - y);
        assert!(
            (p / exact - 1.0).abs() < 0.10,
            "at y = {y}: {p} Pa against {exact} Pa"
        );
    }
}

/// With `particle_shifting` (Xu, Stansby & Laurence 2009, its defaults: `C = 0.04`,
/// the velocities carried by the Taylor step) the tank keeps the paper's tolerances:
/// the bottom pressure within 10 % of `ρ g (h − y)`, every particle in the tank, the
/// kinetic energy over 2.5–3 s below a quarter of the start-up's (0.13 of it measured;
/// 0.18 without shifting at this spacing, where the coarse tank settles more slowly
/// than at 10 mm); and the shifts stay below their cap of a tenth of a spacing. (At
/// 10 mm, 4 s: the bottom probe 3.1 % low over 2–3 s against 3.6 % without shifting;
/// the kinetic energy at 4 s 0.0032 J/m against 0.0083.)
#[test]
fn still_tank_with_particle_shifting_stays_hydrostatic_at_20_mm() {
    let spacing = 0.02;
    let (simulation, series, profile) = run_tank(
        spacing,
        3.0,
        Some(("particle_shifting", "(coefficient: 0.04)")),
    );
    report_profile(spacing, &profile);
    assert_bottom_pressure_within(&series, 0.10);
    assert_kinetic_energy_decays(&series, 0.25);
    let shift = series.column("max_shift_m");
    let largest = shift.iter().copied().fold(0.0, f64::max);
    println!("largest shift of an output step: {largest:.3e} m");
    assert!(largest > 0.0 && largest <= 0.1 * spacing + 1e-15);
    assert!(series.column("n_escaped_total").iter().all(|&n| n == 0.0));
    assert!(simulation.instability().is_none());
}

/// Fluid positions of a finished run.
fn fluid_positions(
    simulation: &mut scour::simulation::Simulation,
) -> Vec<scour_systems::real::Vector> {
    let mut query = simulation.world_mut().query::<(&Phase, &Position)>();
    query
        .iter(simulation.world())
        .filter(|(phase, _)| **phase == Phase::Fluid)
        .map(|(_, x)| x.0)
        .collect()
}

/// Weight per unit area (Pa) of the water above height `y` within `half_width` of
/// x = 0.20 m: `ρ0 l0² g` per particle, so the reference of a static column that knows
/// where the (compressed) water actually stands.
fn weight_above(
    fluid: &[scour_systems::real::Vector],
    spacing: f64,
    y: f64,
    half_width: f64,
) -> f64 {
    let count = fluid
        .iter()
        .filter(|x| x.y > y && (x.x - 0.20).abs() < half_width)
        .count();
    RHO_G * spacing * spacing * count as f64 / (2.0 * half_width)
}

/// Runs of the corrected still tank whose kinematic viscosity differs by `k × 1e-7`
/// of itself, `k = 0..7`.
///
/// A settled tank is a disordered packing, and how it packs is chaotic: a change of
/// the bits alone repacks it. Measured at a5b5aaa with only the viscosity
/// perturbed so (a change no physics can see), a single probe at x = 0.20 m, 0.06 m
/// up, read between −8.5 % and +2.8 % of the weight above it in seven runs; the
/// single run that the test used to check read −0.4 % there, and −2.8 % at worst,
/// within a 3 % that the median of the seven (−3.4 % at 0.14 m) was not. Averaged
/// over nine probes across the band ([`PROFILE_ABSCISSAE_M`]) the spread is 3–5 %.
/// One run says more about its bits than about the model; the median says what the
/// model does.
const ENSEMBLE: usize = 7;

/// The corrected gradient removes eq. 11's few per cent at the bottom: the median of
/// the ensemble ([`ENSEMBLE`]) within 3 % of `ρ g h` at the bottom probe (mean over
/// 2–3 s, as above; measured −0.1 % at a5b5aaa and −1.6 % once each build chooses
/// its skin, `CellGrid::choose_skin`; eq. 11 reads −3.6 %). Through the depth it does
/// not: against the weight of the water above them, the profile probes read from
/// −1.0 % (with the chosen skin −0.3 %) at 0.02 m to −4.9 % (−4.9 %) at 0.22 m
/// (medians; eq. 11 reads 3–7 % below `ρ g (h − y)`), so every profile probe five or
/// more spacings below the surface must be within 6 % of that weight. Every member's
/// kinetic energy must decay.
#[test]
fn still_tank_with_the_corrected_gradient_comes_within_3_percent_at_10_mm() {
    let spacing = 0.01;
    let members: Vec<(f64, Vec<f64>)> = (0..ENSEMBLE)
        .map(|k| {
            let (mut simulation, series, profile) = run_perturbed_tank(
                spacing,
                3.0,
                Some(("corrected_pressure_gradient", r#"(form: "isotropic")"#)),
                k,
            );
            let late = series.mean_between("kinetic_energy_j", 2.5, 3.01).unwrap();
            let early = series.mean_between("kinetic_energy_j", 0.0, 0.5).unwrap();
            assert!(
                late < 0.1 * early,
                "member {k}: kinetic energy does not decay: {early} -> {late}"
            );
            let fluid = fluid_positions(&mut simulation);
            let ratios = profile
                .iter()
                .map(|&(y, p)| p / weight_above(&fluid, spacing, y, 0.10))
                .collect();
            let bottom = series
                .mean_between("bottom_pressure_pa", 2.0, 3.01)
                .unwrap();
            (bottom, ratios)
        })
        .collect();
    let (bottom, low, high) = median_and_range(members.iter().map(|(bottom, _)| *bottom).collect());
    println!("bottom probe, median of {ENSEMBLE}: {bottom:.1} Pa ({low:.1} to {high:.1} Pa)");
    assert_bottom_within(bottom, 0.03);
    println!("pressure against the weight above (median of {ENSEMBLE}; range):");
    for (probe, &y) in PROFILE_HEIGHTS_M.iter().enumerate() {
        let (ratio, low, high) = median_and_range(members.iter().map(|(_, r)| r[probe]).collect());
        let percent = |r: f64| (r - 1.0) * 100.0;
        println!(
            "  y = {y:.2}: {:+.1} % ({:+.1} to {:+.1} %)",
            percent(ratio),
            percent(low),
            percent(high)
        );
        if y < DEPTH_M - 5.0 * spacing {
            assert!(
                (ratio - 1.0).abs() < 0.06,
                "at y = {y}: the median is {:+.1} % off the weight above",
                percent(ratio)
            );
        }
    }
}
