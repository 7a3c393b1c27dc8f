//! A domain periodic along x (effect `periodic_x`): what crosses the seam behaves as
//! it would away from it, still water over an endless floor stays still, a free block
//! of water keeps its mass and momentum (and, with `fluid_force_reaction`, with the
//! grains it carries), and scenes whose ends cannot join are refused
//! with the file, line and field.

mod common;

use common::grains::{DIAMETER, floor_scene, two_grains_on_an_incline};
use common::{scene, with_threads};
use scour::prelude::*;
use scour::scene::Wall;
use scour_systems::components::Phase;
use scour_systems::dem::DemState;
use scour_systems::neighbors::NeighborGrid;
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::Vector;

/// Period (m) of the seam tests with grains.
const PERIOD: f64 = 0.1;

/// Grain positions, velocities and spins, by grain, and the contact histories.
type GrainState = (
    Vec<(Vector, Vector, f64)>,
    Vec<([u32; 12], [Vector; 12], [f64; 12])>,
);

fn grain_state(simulation: &Simulation) -> GrainState {
    let p = simulation.world().resource::<ParticleBuffers>();
    let dem = simulation.world().resource::<DemState>();
    // Partners by grain index (the two runs number their wall particles apart); wall
    // partners carry their segment's tag.
    let ids: Vec<u32> = dem
        .slot_of_grain
        .iter()
        .map(|&k| p.id[k as usize])
        .collect();
    let partner = |id: u32| ids.iter().position(|&g| g == id).map_or(id, |g| g as u32);
    let grains = dem
        .slot_of_grain
        .iter()
        .map(|&k| {
            let k = k as usize;
            (p.position[k], p.velocity[k], p.angular_velocity[k])
        })
        .collect();
    let histories = dem
        .history
        .iter()
        .map(|h| (h.partner.map(partner), h.displacement, h.rolling))
        .collect();
    (grains, histories)
}

/// Two grains rolling and rubbing down a 20° incline, the second one across the seam
/// of a periodic domain of [`PERIOD`] from the first, against the same pair on an
/// unbounded floor: the same velocities, spins, contact histories and (to whole
/// periods) positions at every step, to round-off (the positions differ by a period,
/// so their last bits do). A history lost at the seam, or a contact seen at the wrong
/// image, would differ at once.
#[test]
fn a_grain_pair_across_the_seam_moves_as_the_same_pair_away_from_it() {
    let angle = 20f64.to_radians();
    let gravity = Vector::new(9.81 * angle.sin(), -9.81 * angle.cos());
    let pair = |periodic: bool| {
        let mut source = floor_scene(gravity, 0.0);
        source.scene.grains[0].at.0 = PERIOD - 0.6 * DIAMETER;
        if periodic {
            source.scene.domain.min_m.0 = 0.0;
            source.scene.domain.max_m.0 = PERIOD;
            source.scene.walls = vec![Wall {
                name: "floor".into(),
                points: vec![(-0.05, 0.0), (PERIOD + 0.05, 0.0)],
            }];
            source.scene.effects.push("periodic_x".into());
        }
        source.scene.effects.push("rolling_resistance".into());
        two_grains_on_an_incline(source)
    };
    let (mut bounded, mut periodic) = (pair(false), pair(true));
    let (mut crossed, mut touched) = (false, false);
    for step in 0..2000 {
        bounded.step();
        periodic.step();
        let ((a, ha), (b, hb)) = (grain_state(&bounded), grain_state(&periodic));
        for (g, (&(xa, ua, wa), &(xb, ub, wb))) in a.iter().zip(&b).enumerate() {
            let periods = ((xa.x - xb.x) / PERIOD).round();
            crossed |= periods != 0.0;
            let at = format!("grain {g}, step {step}");
            assert!((xa.x - xb.x - periods * PERIOD).abs() < 1e-12, "{at}: x");
            assert!((xa.y - xb.y).abs() < 1e-12, "{at}: y");
            assert!(
                (ua - ub).length() < 1e-9,
                "{at}: velocity {ua} against {ub}"
            );
            assert!((wa - wb).abs() < 1e-6 * wa.abs().max(1.0), "{at}: spin");
        }
        touched |= hb.iter().any(|h| h.0.iter().any(|&partner| partner < 2));
        for (g, ((pa, da, ra), (pb, db, rb))) in ha.iter().zip(&hb).enumerate() {
            assert_eq!(pa, pb, "grain {g}, step {step}: partners");
            for k in 0..12 {
                assert!(
                    (da[k] - db[k]).length() < 1e-12,
                    "grain {g}, step {step}: δ_s"
                );
                assert!((ra[k] - rb[k]).abs() < 1e-12, "grain {g}, step {step}: M_r");
            }
        }
    }
    let (grains, _) = grain_state(&periodic);
    assert!(crossed, "no grain crossed the seam");
    assert!(touched, "the grains never touched each other");
    let spread = (grains[0].0.x - grains[1].0.x).abs();
    assert!(
        spread > 0.5 * PERIOD,
        "the pair straddles the seam in the periodic run: {spread} m apart in x"
    );
}

/// The mean velocity of the water (m/s) and its root-mean-square speed (m/s).
fn water_motion(simulation: &Simulation) -> (Vector, f64) {
    let p = simulation.world().resource::<ParticleBuffers>();
    let (mut sum, mut squares, mut count) = (Vector::ZERO, 0.0, 0.0);
    for k in 0..p.len() {
        if p.phase[k] == Phase::Fluid {
            sum += p.velocity[k];
            squares += p.velocity[k].length_squared();
            count += 1.0;
        }
    }
    (sum / count, (squares / count).sqrt())
}

/// Still water 0.30 m deep over a floor that repeats every 0.20 m
/// (`scenes/periodic_still_water.ron`).
///
/// - Every column of the starting lattice is the same, so nothing may move sideways:
///   over the first 0.1 s, while the water settles onto the floor (its particles
///   moving up and down at some cm/s), the mean horizontal velocity stays at
///   round-off (below 1e-9 m/s). A seam that treated its neighbours differently
///   would break the symmetry there at once. (The lattice, compressed, is unstable:
///   round-off grows tenfold per 0.02 s and the particles rearrange after 0.25 s, as
///   in the bounded tank.)
/// - No particle is lost, and the rearrangement leaves the water without net
///   motion: its mean horizontal velocity below a tenth of the root-mean-square speed
///   of the start-up (measured: 0.6 cm/s against 10 cm/s; nothing but the floor's
///   viscous grip would slow it).
/// - The pressure 2 cm above the floor, on the seam and in the middle, is that of the
///   bounded tank (`tests/hydrostatic.rs`: within 10 % of `ρ g (h − y)`, the scheme's
///   gradient being some per cent strong), the seam's within 3 % of the middle's.
#[test]
fn still_water_over_an_endless_floor_stays_still_and_hydrostatic() {
    let source = scene("scenes/periodic_still_water.ron");
    with_threads(2, || {
        let mut simulation = Simulation::new(source, &Registry::with_builtin_effects()).unwrap();
        let mut start_up: f64 = 0.0;
        while simulation.time_s() < 0.1 {
            simulation.step();
            let (mean, rms) = water_motion(&simulation);
            start_up = start_up.max(rms);
            assert!(
                mean.x.abs() < 1e-9,
                "sideways at t = {}: {mean}",
                simulation.time_s()
            );
        }
        assert!(start_up > 0.01, "the water did not settle: {start_up} m/s");
        let series = scour::series::simulate(&mut simulation, 3.0);
        assert!(simulation.instability().is_none());
        assert!(series.column("n_fluid").iter().all(|&n| n == 600.0));
        assert!(series.column("n_escaped_total").iter().all(|&n| n == 0.0));
        let energy = series.column("kinetic_energy_j");
        let peak = energy.iter().copied().fold(0.0, f64::max);
        let last = series.mean_between("kinetic_energy_j", 2.5, 3.01).unwrap();
        println!("kinetic energy: peak {peak:.3e} J, over 2.5-3 s {last:.3e} J");
        assert!(last < 0.25 * peak, "the start-up oscillation did not decay");
        let peak_speed = (2.0 * peak / (600.0 * 0.1)).sqrt();
        let (mean, _) = water_motion(&simulation);
        println!(
            "mean velocity of the water at 3 s: {mean} m/s (start-up rms {peak_speed:.3} m/s)"
        );
        assert!(mean.length() < 0.1 * peak_speed, "the water drifts: {mean}");
        let exact = 1000.0 * 9.81 * (0.30 - 0.02);
        let middle = series
            .mean_between("bottom_pressure_pa", 2.0, 3.01)
            .unwrap();
        let seam = series.mean_between("seam_pressure_pa", 2.0, 3.01).unwrap();
        println!(
            "pressure 2 cm above the floor over 2-3 s: middle {middle:.1} Pa ({:+.2} %), seam {seam:.1} Pa ({:+.2} %), rho g (h - y) = {exact:.1} Pa",
            (middle / exact - 1.0) * 100.0,
            (seam / exact - 1.0) * 100.0
        );
        assert!((middle / exact - 1.0).abs() < 0.10);
        assert!((seam / exact - 1.0).abs() < 0.10);
        assert!((seam / middle - 1.0).abs() < 0.03);
    });
}

/// A band of water 5 cm deep, free above and below, moving at 0.4 m/s through a
/// periodic domain 0.10 m long without gravity or walls, its particles jittered (by
/// 5 % of a spacing) so that pressure and viscosity act: its mass (the particle count)
/// is kept exactly, and its momentum to round-off, the pair forces of eqs. 11 and 12
/// being antisymmetric across the seam as anywhere. It crosses the seam twice.
#[test]
fn a_free_block_crossing_the_seam_keeps_its_mass_and_momentum() {
    free_block_keeps_its_mass_and_momentum("", "");
}

/// [`a_free_block_crossing_the_seam_keeps_its_mass_and_momentum`] with
/// `particle_shifting` that leaves the velocities as they are: the shifts move
/// particles, never momentum (their largest shift is printed, and must be nonzero).
#[test]
fn a_free_block_with_particle_shifting_keeps_its_mass_and_momentum() {
    free_block_keeps_its_mass_and_momentum(
        r#", "particle_shifting""#,
        r#"parameters: {"particle_shifting": (coefficient: 0.1, carry_velocity: false)},"#,
    );
}

/// The free band of the tests above, with `effects` added to its effects and
/// `parameters` to its scene.
fn free_block_keeps_its_mass_and_momentum(effects: &str, parameters: &str) {
    let text = free_band_scene(effects, parameters);
    let source = SceneSource::parse(std::path::Path::new("periodic_block.ron"), text).unwrap();
    let momentum = |simulation: &Simulation| {
        let p = simulation.world().resource::<ParticleBuffers>();
        let mut sum = Vector::ZERO;
        let mut magnitude = 0.0;
        for k in 0..p.len() {
            if p.phase[k] == Phase::Fluid {
                sum += p.velocity[k];
                magnitude += p.velocity[k].length();
            }
        }
        (sum, magnitude, p.count(Phase::Fluid))
    };
    let mut simulation = Simulation::new(source, &Registry::with_builtin_effects()).unwrap();
    let (start, _, particles) = momentum(&simulation);
    let mut strayed: f64 = 0.0;
    let mut shifted: f64 = 0.0;
    while simulation.time_s() < 0.5 {
        simulation.step();
        if let Some(shifting) = simulation
            .world()
            .get_resource::<scour_systems::emps::ParticleShifting>()
        {
            shifted = shifted.max(shifting.largest);
        }
        let (sum, magnitude, count) = momentum(&simulation);
        assert_eq!(
            count,
            particles,
            "a particle was lost at t = {}",
            simulation.time_s()
        );
        // Per particle and unit speed: a relative drift of the sum of the speeds.
        strayed = strayed.max((sum - start).length() / magnitude);
    }
    assert!(simulation.instability().is_none());
    let grid = &simulation.world().resource::<NeighborGrid>().grid;
    assert!(grid.periodic_x().is_some());
    let (end, magnitude, _) = momentum(&simulation);
    println!(
        "{particles} particles; sum of the velocities at the start {start} m/s, at the end {end} m/s; largest drift {strayed:.2e} of the sum of the speeds ({magnitude:.1} m/s)"
    );
    assert!(strayed < 1e-12, "momentum drifts by {strayed:.2e}");
    if !effects.is_empty() {
        println!("largest shift of a step: {shifted:.3e} m");
        assert!(shifted > 0.0, "the shifting never moved a particle");
    }
}

/// The free band carrying four grains at rest (R = 1.65, no gravity), which its drag
/// accelerates: with `fluid_force_reaction` the water loses what the grains gain, so
/// the momentum of water and sand together, with the impulse that the grains hold for
/// their next step (the force of step n acts over the DEM sub-steps of step n + 1),
/// is kept to round-off; without it the pair gains the grains' whole impulse. In the
/// 2D convention a water particle is a slab `ρ l0² d` thick.
#[test]
fn with_the_reaction_water_and_grains_keep_their_momentum() {
    let drift = |reaction: &str| {
        let text = free_band_scene(
            &format!(r#", "dem_contacts", "drag", "lift" {reaction}"#),
            r#"materials: Materials(
                water: Water(density_kg_m3: 1000.0, kinematic_viscosity_m2_s: 1.0e-6),
                sand: Some(Sand(diameter_m: 0.005, specific_gravity_in_water: Some(1.65),
                    friction_coefficient: 0.5,
                    contact: Restitution(restitution_coefficient: 0.1, contact_duration_s: 1.0e-3, poisson_ratio: 0.25))),
            ),
            grains: [Grain(at: (0.0125, 0.0225)), Grain(at: (0.0375, 0.0125)),
                Grain(at: (0.0625, 0.0325)), Grain(at: (0.0875, 0.0225))],"#,
        );
        let source = SceneSource::parse(std::path::Path::new("periodic_grains.ron"), text).unwrap();
        let mut simulation = Simulation::new(source, &Registry::with_builtin_effects()).unwrap();
        let total = |simulation: &Simulation| {
            let world = simulation.world();
            let (p, dem) = (
                world.resource::<ParticleBuffers>(),
                world.resource::<DemState>(),
            );
            let water_mass = world
                .resource::<scour_systems::clock::Discretisation>()
                .fluid_particle_mass
                * dem.properties.diameter;
            let dt = world.resource::<scour_systems::clock::StepClock>().dt_s;
            let (mut water, mut sand) = (Vector::ZERO, Vector::ZERO);
            for k in 0..p.len() {
                match p.phase[k] {
                    Phase::Fluid => water += p.velocity[k] * water_mass,
                    Phase::Solid => sand += p.velocity[k] * dem.properties.mass,
                    _ => {}
                }
            }
            let held: Vector = dem.external_force.iter().copied().sum::<Vector>() * dt;
            (water + sand + held, water.length(), sand.x)
        };
        let (start, scale, _) = total(&simulation);
        while simulation.time_s() < 0.1 {
            simulation.step();
        }
        assert!(simulation.instability().is_none());
        let (end, _, sand) = total(&simulation);
        let drift = (end - start).length() / scale;
        println!(
            "{reaction:>25}: grains' momentum {sand:.3e} kg m/s, drift {drift:.2e} of the water's"
        );
        (drift, sand)
    };
    let (kept, sand) = drift(r#", "fluid_force_reaction""#);
    assert!(sand > 0.0, "the drag moved the grains");
    assert!(kept < 1e-12, "momentum drifts by {kept:.2e}");
    let (one_way, _) = drift("");
    assert!(
        one_way > 1e3 * kept.max(1e-15),
        "the one-way coupling drifts only {one_way:.2e}"
    );
}

/// Water thrown out through the top of a periodic domain stops the run with a
/// diagnosis that names it (a periodic channel has no ends; outside one, what leaves
/// is counted: `tests/stability.rs`), and the outputs up to that step are written.
#[test]
fn water_leaving_a_periodic_domain_stops_the_run_with_a_diagnosis() {
    // The free band, thrown upwards under a domain top 3 cm above it.
    let text = free_band_scene("", "")
        .replace("max_m: (0.10, 0.35)", "max_m: (0.10, 0.08)")
        .replace("velocity_m_s: (0.4, 0.0)", "velocity_m_s: (0.4, 1.0)")
        .replace("interval_s: 0.05", "interval_s: 0.01");
    let source = SceneSource::parse(std::path::Path::new("periodic_thrown.ron"), text).unwrap();
    let out = common::scratch_dir("periodic_thrown");
    let mut simulation = Simulation::new(source, &Registry::with_builtin_effects()).unwrap();
    let options = RunOptions {
        out_dir: out.clone(),
        until_s: None,
        progress: Progress::Quiet,
        threads: 1,
        profile: false,
        live: None,
    };
    let summary = run(&mut simulation, &options).expect("the run writes its outputs");
    assert_eq!(summary.status, RunStatus::Unstable);
    let diagnosis = summary.diagnosis.expect("a diagnosis");
    assert_eq!(diagnosis.criterion, "left_periodic_domain");
    assert_eq!(diagnosis.phase, Phase::Fluid);
    // The band's top row, at 0.0475 m, rises at 1 m/s past 0.08 m after about 0.03 s.
    assert!(diagnosis.position_m[1] > 0.08, "{diagnosis:?}");
    assert!(
        (0.02..0.05).contains(&diagnosis.time_s),
        "{}",
        diagnosis.time_s
    );
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(metrics.lines().count() > 2, "{metrics}");
}

/// A band of water 5 cm deep moving at 0.4 m/s along a periodic domain without walls
/// or gravity, with `effects` added to its effects and `parameters` to its scene.
fn free_band_scene(effects: &str, parameters: &str) -> String {
    r#"Scene(
        name: "periodic_block",
        domain: Domain(min_m: (0.0, -0.30), max_m: (0.10, 0.35)),
        numerics: Numerics(particle_spacing_m: 0.005, time_step_s: 5.0e-5, sound_speed_m_s: 15.0),
        gravity_m_s2: (0.0, 0.0),
        fluids: [
            FluidRegion(name: "band", polygon: [(0.0, 0.0), (0.10, 0.0), (0.10, 0.05), (0.0, 0.05)],
                velocity_m_s: (0.4, 0.0), position_jitter_factor: 0.05),
        ],
        end_time_s: 0.5,
        output: Output(interval_s: 0.05),
        PARAMETERS
        effects: ["periodic_x", "viscosity", "emps_pressure", "stability_monitor" EFFECTS],
    )"#
    .replace("PARAMETERS", parameters)
    .replace(" EFFECTS", effects)
}

/// Parses `scene` as the file `periodic.ron` and validates it into a simulation.
fn build(text: &str) -> Result<Simulation, SceneError> {
    let source = SceneSource::parse(std::path::Path::new("periodic.ron"), text.into())?;
    Simulation::new(source, &Registry::with_builtin_effects()).map_err(|e| match e {
        scour::simulation::BuildError::Scene(e) => e,
        other => panic!("{other}"),
    })
}

/// A periodic scene of still water over a floor `floor`, with `extra` fields.
fn periodic_scene(floor: &str, max_x: f64, extra: &str) -> String {
    format!(
        r#"Scene(
    name: "periodic",
    domain: Domain(min_m: (0.0, 0.0), max_m: ({max_x}, 0.20)),
    numerics: Numerics(particle_spacing_m: 0.01, time_step_s: 1.0e-4, sound_speed_m_s: 17.0),
    walls: [
        Wall(name: "floor", points: {floor}),
    ],
    fluids: [FluidRegion(name: "water", polygon: [(0.0, 0.0), (0.2, 0.0), (0.2, 0.1), (0.0, 0.1)])],
    end_time_s: 1.0,
    output: Output(interval_s: 0.1),
    effects: ["periodic_x", "gravity", "emps_pressure"],
{extra}
)"#
    )
}

/// The line and field of a refused scene, and its message.
fn refusal(text: &str) -> (usize, String, String) {
    match build(text) {
        Err(SceneError::Invalid {
            line,
            field,
            message,
            file,
        }) => {
            assert_eq!(file, std::path::Path::new("periodic.ron"));
            (line.expect("a line"), field, message)
        }
        Err(other) => panic!("not a field error: {other}"),
        Ok(_) => panic!("accepted"),
    }
}

#[test]
fn scenes_whose_ends_cannot_join_are_refused_with_file_line_and_field() {
    let floor = "[(-0.05, 0.0), (0.25, 0.0)]";
    assert!(build(&periodic_scene(floor, 0.2, "")).is_ok());
    // A floor that steps down between the ends.
    let (line, field, message) = refusal(&periodic_scene(
        "[(-0.05, 0.0), (0.1, 0.0), (0.1, -0.01), (0.25, -0.01)]",
        0.2,
        "",
    ));
    assert_eq!((line, field.as_str()), (6, "walls.0.points"));
    assert!(message.contains("does not join"), "{message}");
    // A floor that stops short of the seam's wall layers.
    let (line, field, message) = refusal(&periodic_scene("[(-0.01, 0.0), (0.25, 0.0)]", 0.2, ""));
    assert_eq!((line, field.as_str()), (6, "walls.0.points"));
    assert!(message.contains("past both ends"), "{message}");
    // A period that is not a whole number of spacings.
    let (_, field, message) = refusal(&periodic_scene(floor, 0.205, ""));
    assert_eq!(field, "domain.max_m");
    assert!(
        message.contains("whole number of particle spacings"),
        "{message}"
    );
    // A period shorter than three neighbour reaches.
    let (_, field, message) = refusal(&periodic_scene("[(-0.05, 0.0), (0.15, 0.0)]", 0.1, ""));
    assert_eq!(field, "domain.max_m");
    assert!(message.contains("three neighbour reaches"), "{message}");
    // Ends through which water would enter or leave.
    let (line, field, _) = refusal(&periodic_scene(
        floor,
        0.2,
        "    outflow: Some(OutflowBoundary(x_m: 0.15)),",
    ));
    assert_eq!((line, field.as_str()), (12, "outflow"));
    let (_, field, _) = refusal(&periodic_scene(
        floor,
        0.2,
        "    inflow: Some(InflowBoundary(x_m: 0.0, bottom_m: 0.0, depth_m: 0.02, unit_discharge_m2_s: 0.01)),",
    ));
    assert_eq!(field, "inflow");
    // A hexagonal bed that would not join: a period not a whole number of grains.
    let sand = r#"    materials: Materials(sand: Some(Sand(diameter_m: 0.006, specific_gravity_in_water: Some(0.25),
        friction_coefficient: 0.5,
        contact: Restitution(restitution_coefficient: 0.1, contact_duration_s: 1.0e-3, poisson_ratio: 0.25)))),"#;
    let bed = |packing: &str| {
        format!(
            "{sand}\n    sand_beds: [SandBed(name: \"bed\", polygon: [(-0.01, 0.0), (0.21, 0.0), (0.21, 0.02), (-0.01, 0.02)]{packing})],"
        )
    };
    let (_, field, message) = refusal(&periodic_scene(floor, 0.2, &bed("")));
    assert_eq!(field, "domain.max_m");
    assert!(
        message.contains("whole number of grain diameters"),
        "{message}"
    );
}

/// A bed polygon 2 cm deep across both ends of the period, by two diameters.
fn bed_across_the_seam() -> [Vector; 4] {
    [
        Vector::new(-0.01, 0.0),
        Vector::new(PERIOD + 0.01, 0.0),
        Vector::new(PERIOD + 0.01, 0.02),
        Vector::new(-0.01, 0.02),
    ]
}

/// A periodic bed packs one period: as many grains in every row, none past the seam,
/// and the last of each row a diameter from the first one's image.
#[test]
fn a_periodic_bed_packs_one_period_that_joins_at_the_seam() {
    let (d, polygon) = (0.005, bed_across_the_seam());
    let centres = scour::periodic::hexagonal_packing(&polygon, d, (0.0, PERIOD));
    let mut rows: std::collections::BTreeMap<i64, Vec<f64>> = Default::default();
    for p in &centres {
        assert!((0.0..PERIOD).contains(&p.x), "{p} lies outside the period");
        rows.entry((p.y * 1e6).round() as i64)
            .or_default()
            .push(p.x);
    }
    assert!(rows.len() >= 4);
    for xs in rows.values_mut() {
        xs.sort_by(f64::total_cmp);
        assert_eq!(xs.len(), 20, "grains per row");
        for pair in xs.windows(2) {
            assert!((pair[1] - pair[0] - d).abs() < 1e-12);
        }
        let across = xs[0] + PERIOD - xs[xs.len() - 1];
        assert!((across - d).abs() < 1e-12, "gap across the seam {across}");
    }
}

/// A random packing in a periodic domain: every grain in the period, inside the
/// polygon, and no two overlapping at their nearest image, across the seam too; the
/// same seed gives the same grains.
#[test]
fn a_periodic_random_bed_overlaps_nowhere_across_the_seam() {
    let (d, polygon) = (0.005, bed_across_the_seam());
    let centres = scour::periodic::random_packing(&polygon, d, 7, 50, (0.0, PERIOD));
    assert_eq!(
        centres,
        scour::periodic::random_packing(&polygon, d, 7, 50, (0.0, PERIOD))
    );
    assert!(centres.len() > 40, "{} grains", centres.len());
    let image = scour_systems::neighbors::PeriodicX {
        min: 0.0,
        length: PERIOD,
    };
    let mut across = 0;
    for (a, p) in centres.iter().enumerate() {
        assert!((0.0..PERIOD).contains(&p.x) && (0.5 * d..=0.02 - 0.5 * d).contains(&p.y));
        for q in &centres[a + 1..] {
            let gap = image.nearest_image(*q - *p).length();
            assert!(gap >= d, "{p} and {q} overlap across the seam: {gap}");
            across += usize::from((q.x - p.x).abs() > 0.5 * PERIOD && gap < 1.5 * d);
        }
    }
    assert!(across > 0, "no pair of neighbours across the seam");
}
