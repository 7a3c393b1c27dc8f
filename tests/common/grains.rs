//! Grains for the DEM tests: the material of `scenes/dem_collision.ron`, a grain on a
//! floor, and the velocity history of a run.

use std::f64::consts::PI;

use scour::prelude::*;
use scour::scene::Grain;
use scour_systems::dem::{ContactHistory, DemState};
use scour_systems::neighbors::NeighborGrid;
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::Vector;

use super::scene;

pub const DIAMETER: f64 = 0.005;
pub const DENSITY: f64 = 2650.0;
pub const CONTACT_DURATION: f64 = 1.0e-3;

pub fn grain_mass() -> f64 {
    DENSITY * PI * DIAMETER.powi(3) / 6.0
}

/// A free grain at `at` (m) moving at `velocity` (m/s).
pub fn moving_grain(at: (f64, f64), velocity: (f64, f64)) -> Grain {
    Grain {
        at,
        velocity_m_s: velocity,
        angular_velocity_rad_s: 0.0,
        bed_bound: false,
    }
}

/// The collision scene with one nominal restitution, resolved finely (1 µs steps).
/// Steps until `done` or `max_steps`, recording the velocity of grain 0 (and of grain
/// 1 when there is one) after every step.
pub fn velocities(simulation: &mut Simulation, steps: usize) -> Vec<(Vector, Vector)> {
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        simulation.step();
        let world = simulation.world();
        let dem = world.resource::<DemState>();
        let p = world.resource::<ParticleBuffers>();
        let v = |g: usize| {
            dem.slot_of_grain
                .get(g)
                .map_or(Vector::ZERO, |&s| p.velocity[s as usize])
        };
        out.push((v(0), v(1)));
    }
    out
}

/// One grain resting on a floor (at its static overlap) under gravity `g` (m/s²,
/// tilted to make an incline), with initial velocity `v0` along the floor.
pub fn floor_scene(gravity: Vector, v0: f64) -> SceneSource {
    let mut source = scene("scenes/dem_collision.ron");
    source.scene.effects = vec!["gravity".into(), "dem_contacts".into()];
    source.scene.gravity_m_s2 = (gravity.x, gravity.y);
    source.scene.walls = vec![scour::scene::Wall {
        name: "floor".into(),
        points: vec![(-1.0, 0.0), (1.0, 0.0)],
    }];
    source.scene.domain.min_m = (-1.0, 0.0);
    source.scene.domain.max_m = (1.0, 0.1);
    source
        .apply_overrides(&[
            "numerics.time_step_s=2e-5".into(),
            "materials.sand.steps_per_contact=50".into(),
        ])
        .unwrap();
    // Static overlap m g_n / k_n of the wall contact (k_n as the library derives it).
    let zeta = -(0.5f64).ln() / (PI * PI + 0.5f64.ln().powi(2)).sqrt();
    let phase = PI - (2.0 * zeta * (1.0 - zeta * zeta).sqrt()).atan2(1.0 - 2.0 * zeta * zeta);
    let omega = phase / (CONTACT_DURATION * (1.0 - zeta * zeta).sqrt());
    let stiffness = 0.5 * grain_mass() * omega * omega;
    let overlap = grain_mass() * -gravity.y / stiffness;
    source.scene.grains = vec![moving_grain((0.0, 0.5 * DIAMETER - overlap), (v0, 0.0))];
    source
}

/// Steps `make()`'s simulation twice, once as it is and once with the buffers reversed
/// and the neighbour grid rebuilt before every step, and requires the same grain
/// trajectories (positions, velocities, spins) and contact histories bit for bit at
/// every step: a history keyed by slot, or reset by a rebuild, would differ. Returns
/// whether `exercised` held for some step's histories (so that the test is not void).
pub fn assert_histories_survive_resorting(
    make: impl Fn() -> Simulation,
    steps: usize,
    exercised: impl Fn(&[ContactHistory]) -> bool,
) -> bool {
    let (mut plain, mut shuffled) = (make(), make());
    let mut saw = false;
    for step in 0..steps {
        {
            let world = shuffled.world_mut();
            let n = world.resource::<ParticleBuffers>().len();
            let reverse: Vec<u32> = (0..n as u32).rev().collect();
            world.resource_mut::<ParticleBuffers>().permute(&reverse);
            world.resource_mut::<NeighborGrid>().force_rebuild = true;
        }
        plain.step();
        shuffled.step();
        let state = |s: &Simulation| {
            let p = s.world().resource::<ParticleBuffers>();
            let dem = s.world().resource::<DemState>();
            let grains: Vec<(Vector, Vector, f64)> = dem
                .slot_of_grain
                .iter()
                .map(|&k| {
                    let k = k as usize;
                    (p.position[k], p.velocity[k], p.angular_velocity[k])
                })
                .collect();
            (grains, dem.history.clone())
        };
        let (a, ha) = state(&plain);
        let (b, hb) = state(&shuffled);
        assert_eq!(a, b, "trajectories differ at step {step}");
        assert_eq!(ha, hb, "contact histories differ at step {step}");
        saw |= exercised(&ha);
    }
    saw
}

/// Two grains rolling and rubbing down an incline of `angle` (rad), the second
/// spinning at 40 rad/s: the set-up of the history tests, on `source`'s floor.
pub fn two_grains_on_an_incline(mut source: SceneSource) -> Simulation {
    let mut second = source.scene.grains[0].clone();
    second.at.0 += DIAMETER * 0.999;
    second.angular_velocity_rad_s = 40.0;
    source.scene.grains.push(second);
    Simulation::new(source, &Registry::default()).unwrap()
}
