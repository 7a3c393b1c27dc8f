//! Release of grains from the bed (the paper leaves the criterion open; physics.md).
//!
//! A bed-bound grain is released, and stops being a wall for the water, by one of two
//! criteria (a scene parameter):
//!
//! - [`ReleaseCriterion::ContactLoss`] (default): it touches neither a bed-bound grain
//!   nor a wall any more: it has left the bed;
//! - [`ReleaseCriterion::Displacement`]: it has moved more than `fraction · d` from its
//!   rest position, the position it had when the run started (after any settling).
//!
//! Released stays released, unless the `redeposition` plug-in
//! ([`super::redeposition`]) re-binds the grain.

use bevy_ecs::prelude::*;
use rayon::prelude::*;

use crate::components::Phase;
use crate::dem::{DemState, NO_SLOT, wall_contact};
use crate::neighbors::{CellGrid, NeighborGrid, PeriodicX, refresh_neighbor_grid};
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::ParticleBuffers;
use crate::real::{Real, Vector};

/// When a grain leaves the bed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ReleaseCriterion {
    /// No contact with a bed-bound grain or a wall.
    ContactLoss,
    /// Moved more than this fraction of the diameter from rest.
    Displacement(Real),
}

/// Rest positions of the grains and the release criterion.
#[derive(Resource, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct BedRelease {
    /// The criterion.
    pub criterion: ReleaseCriterion,
    /// Rest position of each grain (empty until the first step), by grain index; a
    /// re-deposited grain's is where it re-joined the bed.
    pub rest_position: Vec<Vector>,
    /// Grains released so far.
    pub released_total: u64,
}

/// Releases every bed-bound grain that has moved more than `limit` (m) from its rest
/// position (to the nearest image of it across a periodic seam, `period`); returns
/// how many it released.
pub fn release_displaced_grains(
    slot_of_grain: &[u32],
    rest_position: &[Vector],
    limit: Real,
    period: Option<PeriodicX>,
    particles: &mut ParticleBuffers,
) -> u64 {
    let mut released = 0;
    for (grain, &slot) in slot_of_grain.iter().enumerate() {
        if slot == NO_SLOT {
            continue;
        }
        let i = slot as usize;
        let moved = particles.position[i] - rest_position[grain];
        let moved = period.map_or(moved, |period| period.nearest_image(moved));
        if particles.bed_bound[i] && moved.length() > limit {
            particles.bed_bound[i] = false;
            released += 1;
        }
    }
    released
}

/// Contact tolerance of [`ReleaseCriterion::ContactLoss`]: grains of a packed bed
/// sit exactly one diameter apart, so touching means closer than `1.01 d`.
pub const TOUCH_TOLERANCE: Real = 1.01;

/// Bed contacts of grain `i`: bed-bound grains closer than `reach` (m) and wall
/// segments within `reach / 2`. Release asks for none within `1.01 d`; re-deposition
/// ([`super::redeposition`]) for several within `d` (overlap): the gap between the two
/// reaches is the hysteresis.
pub fn bed_contacts(
    grid: &CellGrid,
    dem: &DemState,
    particles: &ParticleBuffers,
    i: usize,
    reach: Real,
) -> usize {
    debug_assert!(
        reach <= 2.0 * dem.properties.diameter,
        "beyond the walls' cells"
    );
    let x = particles.position[i];
    let walls = dem
        .walls
        .near(x)
        .filter(|(k, wall)| wall_contact(x, 0.5 * reach, *k, wall).is_some())
        .count();
    let bed_grain = |j: usize| particles.phase[j] == Phase::Solid && particles.bed_bound[j];
    walls + count_within(grid, &particles.position, i, reach, bed_grain)
}

/// How many particles `among(j)` lie strictly within `reach` (m) of slot `i`.
pub fn count_within(
    grid: &CellGrid,
    positions: &[Vector],
    i: usize,
    reach: Real,
    among: impl Fn(usize) -> bool,
) -> usize {
    let mut count = 0;
    // A count: no distances, so no roots (the kernel leaves the squares).
    grid.for_each_weighted_neighbor(positions, i, reach, among, |_| {}, |_, _, _| count += 1);
    count
}

/// Releases every bed-bound grain that touches (within [`TOUCH_TOLERANCE`]) neither a
/// bed-bound grain nor a wall; returns how many it released. Decided on the flags
/// before this call, so the outcome does not depend on the grains' order.
pub fn release_detached_grains(
    grid: &CellGrid,
    dem: &DemState,
    particles: &mut ParticleBuffers,
) -> u64 {
    let d = dem.properties.diameter;
    let reach = TOUCH_TOLERANCE * d;
    // In parallel (a neighbour query per bed grain, every step); the collected order
    // is the grains' order whatever the thread count.
    let detached: Vec<usize> = dem
        .slot_of_grain
        .par_iter()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .filter(|&&slot| slot != NO_SLOT && particles.bed_bound[slot as usize])
        .map(|&slot| slot as usize)
        .filter(|&i| bed_contacts(grid, dem, particles, i, reach) == 0)
        .collect();
    for &i in &detached {
        particles.bed_bound[i] = false;
    }
    detached.len() as u64
}

/// System, bed-release stage: records the rest positions at the first step, then
/// releases the grains that meet the criterion.
pub fn release_from_bed(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    mut dem: ResMut<DemState>,
    mut release: ResMut<BedRelease>,
) {
    refresh_neighbor_grid(&mut particles, &mut neighbors);
    dem.follow_grid(&particles, &neighbors);
    let release = &mut *release;
    if release.rest_position.is_empty() {
        release.rest_position = dem
            .slot_of_grain
            .iter()
            .map(|&s| {
                if s == NO_SLOT {
                    Vector::ZERO
                } else {
                    particles.position[s as usize]
                }
            })
            .collect();
    }
    release.released_total += match release.criterion {
        ReleaseCriterion::ContactLoss => {
            release_detached_grains(&neighbors.grid, &dem, &mut particles)
        }
        ReleaseCriterion::Displacement(fraction) => release_displaced_grains(
            &dem.slot_of_grain,
            &release.rest_position,
            fraction * dem.properties.diameter,
            neighbors.grid.periodic_x(),
            &mut particles,
        ),
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grain_moved_past_the_limit_is_released_and_stays_released() {
        let mut p = ParticleBuffers::default();
        p.resize(2);
        p.phase = vec![Phase::Solid; 2];
        p.bed_bound = vec![true, true];
        p.position = vec![Vector::new(0.0, 0.0), Vector::new(0.01, 0.0)];
        let rest = vec![Vector::new(0.0, 0.0), Vector::new(0.01, 0.0)];
        p.position[1].y += 0.003; // 0.6 d of a 5 mm grain
        assert_eq!(
            release_displaced_grains(&[0, 1], &rest, 0.0025, None, &mut p),
            1
        );
        assert_eq!(p.bed_bound, vec![true, false]);
        p.position[1] = rest[1];
        assert_eq!(
            release_displaced_grains(&[0, 1], &rest, 0.0025, None, &mut p),
            0
        );
        assert!(!p.bed_bound[1]);
    }

    #[test]
    fn a_grain_that_crossed_a_periodic_seam_is_displaced_by_its_nearest_image() {
        let mut p = ParticleBuffers::default();
        p.resize(1);
        p.phase = vec![Phase::Solid];
        p.bed_bound = vec![true];
        let period = PeriodicX {
            min: 0.0,
            length: 0.2,
        };
        // At rest just upstream of the seam, now 1 mm past it, wrapped to the start.
        let rest = vec![Vector::new(0.1995, 0.0)];
        p.position = vec![Vector::new(0.0005, 0.0)];
        assert_eq!(
            release_displaced_grains(&[0], &rest, 0.0025, Some(period), &mut p),
            0
        );
        assert!(p.bed_bound[0]);
        assert_eq!(
            release_displaced_grains(&[0], &rest, 0.0025, None, &mut p),
            1
        );
    }
}
