//! Measurement systems of the observation schedule: the standard metrics and the
//! scene's probes.

use bevy_ecs::prelude::*;

use crate::metrics::Metrics;
use crate::scene::{Probe, vector};
use scour_systems::clock::{Discretisation, StepClock};
use scour_systems::components::Phase;
use scour_systems::coupling::LocalFluidSamples;
use scour_systems::dem::{DemState, NO_SLOT};
use scour_systems::emps::EmpsParameters;
use scour_systems::gravity::Gravity;
use scour_systems::kernels::SmoothWeight;
use scour_systems::neighbors::{NeighborGrid, refresh_neighbor_grid};
use scour_systems::parallel::{arg_max, deterministic_sum};
use scour_systems::particles::{FluidRole, ParticleBuffers};
use scour_systems::probes::{pressure_at, surge_front};
use scour_systems::real::Vector;
use scour_systems::repose::repose_angle;

/// Link radius of the surge-front cluster, in particle spacings: the reference front
/// of physics.md (neighbours within 1.5 `l0`).
pub const SURGE_FRONT_LINK_FACTOR: f64 = 1.5;

/// The scene's probes.
#[derive(Resource, Clone, Debug)]
pub struct ProbeSet(pub Vec<Probe>);

/// System: time, step, particle counts (entities present), kinetic and potential energy of the water (J
/// per metre of width; potential `−m g·x`, zero at the origin) and the largest fluid
/// speed.
pub fn measure_state(
    particles: Res<ParticleBuffers>,
    clock: Res<StepClock>,
    discretisation: Res<Discretisation>,
    gravity: Option<Res<Gravity>>,
    phases: Query<&Phase>,
    mut metrics: ResMut<Metrics>,
) {
    let p = &*particles;
    let mass = discretisation.fluid_particle_mass;
    let g = gravity.map_or(Vector::ZERO, |g| g.0);
    let fluid_height = |i: usize| {
        if p.role[i] == FluidRole::Fluid {
            -g.dot(p.position[i])
        } else {
            0.0
        }
    };
    let potential = mass * deterministic_sum(p.len(), fluid_height);
    let fluid_speed2 = |i: usize| {
        if p.role[i] == FluidRole::Fluid {
            p.velocity[i].length_squared()
        } else {
            0.0
        }
    };
    let kinetic = 0.5 * mass * deterministic_sum(p.len(), fluid_speed2);
    let max_speed = arg_max(p.len(), fluid_speed2).map_or(0.0, |(_, s2)| s2.sqrt());
    metrics.set("time_s", clock.time_s);
    metrics.set("step", clock.step as f64);
    metrics.set("dt_s", clock.dt_s);
    // Counted over the entities: the buffers still hold the particles removed in this
    // step and not yet those spawned, until the next gather.
    let mut counts = [0usize; 4];
    for phase in &phases {
        counts[Phase::ALL.iter().position(|p| p == phase).expect("a phase")] += 1;
    }
    for (phase, count) in Phase::ALL.iter().zip(counts) {
        metrics.set(&format!("n_{}", phase.name()), count as f64);
    }
    metrics.set("kinetic_energy_j", kinetic);
    metrics.set("potential_energy_j", potential);
    metrics.set("max_speed_m_s", max_speed);
}

/// System: the scene's probes.
#[allow(
    clippy::too_many_arguments,
    reason = "a system's parameters are its data access"
)]
pub fn measure_probes(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    emps: Res<EmpsParameters>,
    discretisation: Res<Discretisation>,
    probes: Res<ProbeSet>,
    mut dem: Option<ResMut<DemState>>,
    samples: Option<Res<LocalFluidSamples>>,
    mut metrics: ResMut<Metrics>,
) {
    if probes.0.is_empty() {
        return;
    }
    let p = &mut *particles;
    refresh_neighbor_grid(p, &mut neighbors);
    if let Some(dem) = dem.as_mut() {
        dem.follow_grid(p, &neighbors);
    }
    let grid = &neighbors.grid;
    for probe in &probes.0 {
        let value = match probe {
            Probe::Pressure { at, .. } => pressure_at(
                grid,
                &p.position,
                &p.role,
                &p.pressure,
                vector(*at),
                SmoothWeight {
                    re: emps.density_weight.re,
                },
            ),
            Probe::SurgeFront { .. } => surge_front(
                grid,
                &p.position,
                &p.role,
                SURGE_FRONT_LINK_FACTOR * discretisation.particle_spacing,
            )
            .unwrap_or(f64::NAN),
            Probe::GrainSlip { grain, .. } => dem
                .as_ref()
                .and_then(|dem| dem.slot_of_grain.get(*grain))
                .filter(|&&slot| slot != NO_SLOT)
                .map_or(f64::NAN, |&slot| {
                    let water = samples
                        .as_ref()
                        .and_then(|s| s.0.get(*grain))
                        .map_or(Vector::ZERO, |s| s.velocity);
                    -(p.velocity[slot as usize] - water).y
                }),
            Probe::ReposeAngle { .. } => dem.as_ref().map_or(f64::NAN, |dem| {
                repose_angle(&dem.grain_positions(p), dem.properties.diameter)
            }),
        };
        metrics.set(probe.name(), value);
    }
}
