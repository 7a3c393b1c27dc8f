//! Particle number density, eqs. 5, 6 and 8:
//!
//! `n_i = Σ_{j≠i} s_j w(|r_j − r_i|)`, with `w(r) = re/r + r/re − 2` (eq. 5) and the
//! contribution factor `s_j` = 1 for fluid and wall particles and `n0/ns0` for
//! bed-bound sand (eq. 8), so that a packed bed looks as dense as a lattice wall,
//! times the particle's wall presence (1 but for a re-deposited grain growing into
//! the bed). The factor is computed from the phase at each visit, not stored: 8 bytes
//! per particle less.
//! Computed for the particles that carry pressure (fluid and wall); in the step only
//! for the walls within the gradient radius of some water, the only ones whose
//! pressure a gradient reads ([`DryWalls`]).
//!
//! The same pass finds the closest pair of particles seen by the water, the fluid
//! particle nearest to a neighbour ([`Nearest`]): the stability monitor's clustering
//! criterion then costs no neighbour scan of its own. A reduction, not a distance per
//! particle: 8 bytes per particle less.

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use crate::components::Phase;
use crate::kernels::{NumberDensityWeight, Weight, in_bulk};
use crate::neighbors::CellGrid;
use crate::parallel::{MIN_PARTICLES_PER_TASK, any_of};
use crate::particles::FluidRole;
use crate::real::{Real, Vector};

/// Where the water needs no number density: walls (and bed grains) farther than
/// `gradient_radius` (m) from every fluid particle, whose pressure enters no gradient
/// (eq. 11). `flags` (one per slot, all clear) is the pass's scratch.
#[derive(Clone, Copy)]
pub struct DryWalls<'a> {
    /// Radius of the pressure gradient (m).
    pub gradient_radius: Real,
    /// One flag per slot, clear before and after the pass.
    pub flags: &'a [AtomicBool],
}

/// The fluid particle closest to a neighbour seen by the water at full wall presence.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Nearest {
    /// Its slot.
    pub slot: usize,
    /// The distance to that neighbour (m); `re` when none is closer.
    pub distance: Real,
}

impl Nearest {
    /// The closer of two, the lower slot on ties: a total order, so a reduction in any
    /// order gives the same one.
    fn closer(self, other: Self) -> Self {
        let order = other
            .distance
            .total_cmp(&self.distance)
            .then(other.slot.cmp(&self.slot));
        if order.is_lt() { other } else { self }
    }
}

/// Writes the number density (dimensionless) of every pressure-carrying particle into
/// `number_density` (other slots get 0), and returns the fluid particle closest to
/// its nearest neighbour ([`Nearest`]; `None` without fluid).
///
/// With `skip`, the walls that no gradient reads ([`DryWalls`]) get 0 and so no
/// pressure: most of a bed and of a weir's walls. The fluid particles' pass marks the
/// others in the flags (set only, so the set does not depend on the threads), and the
/// walls' pass clears the marks again. Where the gradient radius exceeds the density
/// radius the marks would miss walls: every wall is then computed.
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn number_density(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    phase: &[Phase],
    bed_density_scale: Real,
    wall_presence: &[Real],
    weight: NumberDensityWeight,
    skip: Option<DryWalls>,
    number_density: &mut [Real],
) -> Option<Nearest> {
    let inputs = Inputs {
        grid,
        position,
        role,
        weight,
    };
    let skip = skip.filter(|dry| dry.gradient_radius <= weight.re);
    // What the water sees of a neighbour, in three forms: where the buffers hold no
    // sand and every presence is 1, every neighbour counts in full (no loads; the
    // products by 1 are exact); where no grain is released none needs the test;
    // otherwise the released grains (in the lists until their next build) are left
    // out.
    let factor = contribution_factors(bed_density_scale);
    if !any_of(phase, |&phase| phase == Phase::Solid) && !any_of(wall_presence, |&w| w != 1.0) {
        densities(&inputs, |_| Seen::FULL, skip, number_density)
    } else if !FluidRole::any_ignored(role) {
        let seen = |j: usize| Seen {
            counts: true,
            factor: factor[phase[j] as usize],
            presence: wall_presence[j],
        };
        densities(&inputs, seen, skip, number_density)
    } else {
        let seen = |j: usize| Seen {
            counts: role[j].counts_in_number_density(),
            factor: factor[phase[j] as usize],
            presence: wall_presence[j],
        };
        densities(&inputs, seen, skip, number_density)
    }
}

/// What the water sees of a neighbour `j`.
#[derive(Clone, Copy)]
struct Seen {
    /// Whether `j` counts in the number density (not a released grain).
    counts: bool,
    /// `s_j` of eq. 8.
    factor: Real,
    /// Its wall presence (1 but for a re-deposited grain growing into the bed).
    presence: Real,
}

impl Seen {
    /// Water or a wall.
    const FULL: Seen = Seen {
        counts: true,
        factor: 1.0,
        presence: 1.0,
    };
}

/// [`number_density`] from its inputs, with `seen(j)` what the water sees of `j`.
#[inline(always)]
fn densities(
    inputs: &Inputs,
    seen: impl Fn(usize) -> Seen + Sync,
    skip: Option<DryWalls>,
    number_density: &mut [Real],
) -> Option<Nearest> {
    let role = inputs.role;
    // The walls to mark wet, and how near (squared, m²): at equal radii (the
    // default) every neighbour is within the gradient radius, so none is tested.
    let marks = skip.map(|dry| dry.flags);
    let mark_within_squared = match skip {
        Some(dry) if dry.gradient_radius < inputs.weight.re => {
            dry.gradient_radius * dry.gradient_radius
        }
        _ => Real::INFINITY,
    };
    // In chunks of fixed slots, each reduced in slot order: as a filter and map of
    // single slots, the pass took 7 % more instructions (callgrind, 10 k dam break).
    let nearest = number_density
        .par_chunks_mut(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .filter_map(|(chunk, densities)| {
            let first = chunk * MIN_PARTICLES_PER_TASK;
            let mut nearest: Option<Nearest> = None;
            for (k, n) in densities.iter_mut().enumerate() {
                let i = first + k;
                if role[i] != FluidRole::Fluid {
                    continue;
                }
                let distance;
                (*n, distance) = inputs.density_and_nearest(i, &seen, |j, distance_squared| {
                    // Read before writing: a wall is the neighbour of many fluid
                    // particles, and stores by both cores to one cache line contend.
                    if let Some(flags) = marks
                        && distance_squared < mark_within_squared
                        && role[j] == FluidRole::Wall
                        && !flags[j].load(Ordering::Relaxed)
                    {
                        flags[j].store(true, Ordering::Relaxed);
                    }
                });
                let here = Nearest { slot: i, distance };
                nearest = Some(nearest.map_or(here, |best| best.closer(here)));
            }
            nearest
        })
        .reduce_with(Nearest::closer);
    for_each_slot(number_density, |i, n| {
        // A load, and a store only where set: most walls are dry.
        let wet = |dry: DryWalls| {
            let wet = dry.flags[i].load(Ordering::Relaxed);
            if wet {
                dry.flags[i].store(false, Ordering::Relaxed);
            }
            wet
        };
        if role[i] == FluidRole::Wall && skip.is_none_or(wet) {
            *n = inputs.density_and_nearest(i, &seen, |_, _| {}).0;
        } else if role[i] != FluidRole::Fluid {
            *n = 0.0;
        }
    });
    nearest
}

/// `s_j` of eq. 8 for each [`Phase`] (by its index): `n0/ns0` for sand, which the
/// water sees only while bed-bound, 1 otherwise.
pub fn contribution_factors(bed_density_scale: Real) -> [Real; 4] {
    let mut factor = [1.0; 4];
    factor[Phase::Solid as usize] = bed_density_scale;
    factor
}

/// What a particle's number density reads.
struct Inputs<'a> {
    grid: &'a CellGrid,
    position: &'a [Vector],
    role: &'a [FluidRole],
    weight: NumberDensityWeight,
}

impl Inputs<'_> {
    /// Eq. 8 at slot `i` with `seen_by_water(j)` what the water sees of neighbour `j`,
    /// and its nearest neighbour that counts (the distance, m); `visited(j, |x_j −
    /// x_i|²)` is called with every neighbour.
    #[inline(always)]
    fn density_and_nearest(
        &self,
        i: usize,
        seen_by_water: impl Fn(usize) -> Seen,
        mut visited: impl FnMut(usize, Real),
    ) -> (Real, Real) {
        let weight = self.weight;
        // The nearest by its squared distance, one root at the end: the root is
        // monotonic, so the same distance.
        let (mut n, mut nearest_squared) = (0.0, weight.re * weight.re);
        self.grid.for_each_weighted_neighbor(
            self.position,
            i,
            weight.re,
            |_| true,
            in_bulk(|r2| weight.weight_of_squared(r2)),
            |j, offset, w| {
                let seen = seen_by_water(j);
                let distance_squared = offset.length_squared();
                // Tested on the kept neighbours, not filtered with the distances: in
                // weir Case 2 the filter cost 0.7 % more instructions per step.
                if seen.counts {
                    n += seen.factor * seen.presence * w;
                    // A re-deposited grain still growing into the bed is not yet a
                    // wall: the water it displaces is moving aside. Two selects, not
                    // a branch: in a flow, whether a neighbour is the nearest so far
                    // is a coin toss, and the branch's mispredictions took a quarter
                    // of the water's pass in weir Case 2. A comparison, not `min`,
                    // whose care for a NaN took eight instructions per neighbour: a
                    // NaN distance keeps the nearest in both.
                    let candidate = if seen.presence == 1.0 {
                        distance_squared
                    } else {
                        Real::INFINITY
                    };
                    nearest_squared = if candidate < nearest_squared {
                        candidate
                    } else {
                        nearest_squared
                    };
                }
                visited(j, distance_squared);
            },
        );
        (n, nearest_squared.sqrt())
    }
}

/// Calls `write(i, n_i)` for every slot, in parallel.
fn for_each_slot(number_density: &mut [Real], write: impl Fn(usize, &mut Real) + Sync) {
    number_density
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, n)| write(i, n));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emps::reference::square_lattice_sum;

    #[test]
    fn near_water_pass_skips_only_the_walls_that_no_gradient_reads() {
        // A wall floor 30 particles long under water over its first 10 only, with
        // dummy layers below it.
        let l0 = 0.01;
        let w = NumberDensityWeight { re: 2.1 * l0 };
        let gradient_radius = 2.1 * l0;
        let (mut pos, mut role) = (Vec::new(), Vec::new());
        for i in 0..30 {
            for j in -3..6 {
                let kind = match j {
                    ..0 => FluidRole::Dummy,
                    0 => FluidRole::Wall,
                    _ if i < 10 => FluidRole::Fluid,
                    _ => continue,
                };
                // Slightly compressed water, so that the pressures are not zero.
                pos.push(Vector::new(i as Real * l0, j as Real * 0.97 * l0));
                role.push(kind);
            }
        }
        let mut grid = CellGrid::new(Vector::splat(-0.05), Vector::splat(0.35), w.re, 0.003);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let role: Vec<FluidRole> = order.iter().map(|&k| role[k as usize]).collect();
        grid.build_lists(&pos, |_, _| true);
        let ones = vec![1.0; pos.len()];
        let pass = |skip: Option<DryWalls>| {
            let mut n = vec![9.0; pos.len()];
            let nearest = number_density(
                &grid,
                &pos,
                &role,
                &vec![Phase::Fluid; pos.len()],
                1.0,
                &ones,
                w,
                skip,
                &mut n,
            );
            (n, nearest)
        };
        let (full, full_nearest) = pass(None);
        let wet: Vec<AtomicBool> = (0..pos.len()).map(|_| AtomicBool::new(false)).collect();
        let (near, near_nearest) = pass(Some(DryWalls {
            gradient_radius,
            flags: &wet,
        }));
        let (mut kept, mut skipped) = (0, 0);
        for i in 0..pos.len() {
            let wetted = role[i] == FluidRole::Wall
                && (0..pos.len()).any(|f| {
                    role[f] == FluidRole::Fluid && (pos[f] - pos[i]).length() < gradient_radius
                });
            if role[i] == FluidRole::Fluid || wetted {
                assert_eq!(near[i], full[i], "slot {i}");
                kept += (role[i] == FluidRole::Wall) as usize;
            } else {
                assert_eq!(near[i], 0.0, "slot {i}");
                skipped += (role[i] == FluidRole::Wall) as usize;
            }
        }
        assert_eq!(near_nearest, full_nearest);
        assert!(full_nearest.is_some());
        assert!(
            kept >= 10 && skipped >= 15,
            "kept {kept}, skipped {skipped}"
        );
        assert!(
            wet.iter().all(|flag| !flag.load(Ordering::Relaxed)),
            "marks cleared"
        );
    }

    /// Eq. 8: a bed grain counts `n0/ns0` times the weight, scaled by its wall
    /// presence while it grows into the bed; fluid and walls count the weight.
    #[test]
    fn a_bed_grain_counts_its_contribution_factor_times_its_presence() {
        let l0 = 0.01;
        let w = NumberDensityWeight { re: 2.1 * l0 };
        let (bed_scale, presence) = (1.3, 0.25);
        // A fluid particle with a grain, a wall and a fluid neighbour at 1, 1.5 and
        // 2 l0, on a line.
        let pos = vec![
            Vector::ZERO,
            Vector::new(l0, 0.0),
            Vector::new(-1.5 * l0, 0.0),
            Vector::new(0.0, 2.0 * l0),
        ];
        let role = [
            FluidRole::Fluid,
            FluidRole::Wall,
            FluidRole::Wall,
            FluidRole::Fluid,
        ];
        let phase = [Phase::Fluid, Phase::Solid, Phase::Wall, Phase::Fluid];
        let wall_presence = [1.0, presence, 1.0, 1.0];
        let mut grid = CellGrid::new(Vector::splat(-0.05), Vector::splat(0.05), w.re, 0.0);
        let order = grid.build(&pos).to_vec();
        let sorted = |k: usize| order[k] as usize;
        let mut n = vec![0.0; 4];
        let nearest = number_density(
            &grid,
            &(0..4).map(|k| pos[sorted(k)]).collect::<Vec<_>>(),
            &(0..4).map(|k| role[sorted(k)]).collect::<Vec<_>>(),
            &(0..4).map(|k| phase[sorted(k)]).collect::<Vec<_>>(),
            bed_scale,
            &(0..4).map(|k| wall_presence[sorted(k)]).collect::<Vec<_>>(),
            w,
            None,
            &mut n,
        );
        let centre = (0..4).position(|k| sorted(k) == 0).unwrap();
        let n = n[centre];
        let expected =
            bed_scale * presence * w.weight(l0) + w.weight(1.5 * l0) + w.weight(2.0 * l0);
        assert!(
            (n - expected).abs() < 1e-12 * expected,
            "{n} against {expected}"
        );
        // The growing grain is not yet a wall for the clustering criterion: the pair
        // closest to the water is the centre and the wall (the other fluid particle's
        // is at 2 l0).
        assert_eq!(
            nearest,
            Some(Nearest {
                slot: centre,
                distance: 1.5 * l0
            })
        );
    }

    #[test]
    fn interior_lattice_particle_has_the_reference_number_density() {
        let l0 = 0.01;
        let w = NumberDensityWeight { re: 2.1 * l0 };
        let mut pos = Vec::new();
        for i in 0..9 {
            for j in 0..9 {
                pos.push(Vector::new(i as Real, j as Real) * l0);
            }
        }
        let mut grid = CellGrid::new(Vector::splat(-0.01), Vector::splat(0.1), w.re, 0.0);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let role = vec![FluidRole::Fluid; pos.len()];
        let presence = vec![1.0; pos.len()];
        let mut n = vec![0.0; pos.len()];
        let nearest = number_density(
            &grid,
            &pos,
            &role,
            &vec![Phase::Fluid; pos.len()],
            1.0,
            &presence,
            w,
            None,
            &mut n,
        );
        let centre = pos
            .iter()
            .position(|p| (*p - Vector::splat(0.04)).length() < 1e-9)
            .unwrap();
        let n0 = square_lattice_sum(l0, w.re, |r| w.weight(r));
        assert!((n[centre] - n0).abs() < 1e-12 * n0);
        // A corner particle sees a quarter of the lattice (plus the two half axes).
        let corner = pos.iter().position(|p| p.length() < 1e-9).unwrap();
        assert!(n[corner] < 0.5 * n0);
        // No pair of the lattice is closer than l0 (to rounding).
        assert!((nearest.unwrap().distance - l0).abs() < 1e-12);
    }

    #[test]
    fn the_closest_pair_is_the_same_in_any_reduction_order() {
        let candidates = [(4, 0.02), (7, 0.01), (2, 0.03), (9, 0.01), (5, 0.01)]
            .map(|(slot, distance)| Nearest { slot, distance });
        let expected = Nearest {
            slot: 5,
            distance: 0.01,
        };
        // Every rotation, folded from either end: the nearest, lowest slot on ties.
        for start in 0..candidates.len() {
            let mut rotated = candidates;
            rotated.rotate_left(start);
            let forward = rotated.into_iter().reduce(Nearest::closer);
            let backward = rotated.into_iter().rev().reduce(Nearest::closer);
            assert_eq!(forward, Some(expected));
            assert_eq!(backward, Some(expected));
        }
    }
}
