//! The fluid force on a bed-bound grain as the reaction of the wall forces it exerts
//! on the water: the bed forcing that adds up to the flow's bed shear.
//!
//! A bed-bound grain is a wall for the water (eq. 8): it enters the pressure
//! gradient (eq. 11) and the viscous term (eq. 12) of its water neighbours `i`. By
//! Newton's third law the water pushes back on it with the opposite of those pair
//! forces, per unit width (N/m, the water particles' mass `m = ρ0 l0²` per unit
//! width):
//!
//! ```text
//! F_g = Σ_i m (d/(ρ0 ng0)) φ_g (P_g + P_i) wg(r)/r² (r_g − r_i)              (eq. 11)
//!     + Σ_i m (2d/(λ0 n0)) (ν + ν_t,i) (u_i − u_g) w(r)                       (eq. 12)
//! ```
//!
//! (`φ_g` the grain's wall presence, `ν_t,i` the turbulence closure's eddy viscosity
//! of `i`, zero without one; eq. 11 in the paper's normalisation by `ng0`). Summed
//! over the bed it is the bed's share of the force that the walls exert on the water:
//! in a uniform flow, `τ_b` times the bed's length.
//!
//! The grain model takes the **bed-tangential** part of this reaction, times the
//! slab width `b = d` of the 2D convention, as its drag: the normal part is the
//! overlying water's pressure on a grain of the bed surface, which the pore water
//! (not modelled) carries in a real bed, and the grain's buoyancy is already in its
//! submerged weight (`R` as the specific gravity in water). The normal force is the
//! paper's lift (eq. 18). Grains off the bed, which the water does not see, keep the
//! paper's drag (eqs. 16–21).

use crate::emps::EmpsParameters;
use crate::emps::eddy_viscosity::{self, Turbulence};
use crate::neighbors::CellGrid;
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::{Real, Vector};

/// The reaction (N per metre of width) of the wall forces that the wall particle in
/// slot `g` exerts on its water neighbours, from eqs. 11 and 12 as the solver applies
/// them (the module's formula).
///
/// `eddy` holds the eddy viscosity of every water neighbour of the wall particles
/// where a turbulence closure runs ([`NearWallEddy`]), by slot; `None` without one.
pub fn wall_reaction(
    grid: &CellGrid,
    particles: &ParticleBuffers,
    emps: &EmpsParameters,
    eddy: Option<&[Real]>,
    spacing: Real,
    g: usize,
) -> Vector {
    let (position, velocity) = (&particles.position, &particles.velocity);
    let mass = emps.rest_density * spacing * spacing;
    let gradient = emps.gradient_weight;
    let pressure_factor = mass * crate::emps::DIMENSIONS / (emps.rest_density * emps.reference.ng0)
        * particles.wall_presence[g];
    let pg = particles.pressure[g];
    let mut force = Vector::ZERO;
    // Eq. 11: the offsets are r_i − r_g, so r_g − r_i is their opposite.
    // Only water neighbours react: the filter spares the roots of the grain's many
    // grain and wall neighbours.
    let water = |i: usize| particles.role[i] == FluidRole::Fluid;
    grid.for_each_neighbor_among(position, g, gradient.re, water, |i, offset, r| {
        let w_over_r2 = gradient.weight_over_r_squared(r);
        force -= offset * (pressure_factor * (pg + particles.pressure[i]) * w_over_r2);
    });
    // Eq. 12, with the eddy viscosity of each water neighbour where a closure runs.
    let laplacian = emps.laplacian_weight;
    let viscous_factor = mass * 2.0 * crate::emps::DIMENSIONS
        / (emps.reference.lambda0 * emps.reference.n0_laplacian);
    let ug = velocity[g];
    grid.for_each_neighbor_among(position, g, laplacian.re, water, |i, _, r| {
        let eddy = eddy.map_or(0.0, |e| e[i]);
        let w = crate::kernels::Weight::weight(&laplacian, r);
        force += (velocity[i] - ug) * (viscous_factor * (emps.kinematic_viscosity + eddy) * w);
    });
    force
}

/// The eddy viscosity of the water beside the wall particles, at the state of the
/// reaction (the closure's own buffer holds the viscous pass's, in the slot order of
/// that pass, which a later re-sort may have changed): each water particle within the
/// Laplacian radius of a wall particle once, however many walls it neighbours (a
/// grain of the bed surface has a dozen water neighbours, each of which neighbours
/// several grains). Scratch, sized to the buffers at each step.
#[derive(Debug, Default)]
pub struct NearWallEddy {
    /// Whether slot `i` is water beside a wall particle (set by the walls in
    /// parallel: a union, whatever the order).
    pub needed: Vec<std::sync::atomic::AtomicBool>,
    /// The eddy viscosity of those slots (m²/s); zero elsewhere.
    pub viscosity: Vec<Real>,
}

impl Clone for NearWallEddy {
    /// Scratch: a clone starts empty, and the next step fills it.
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl NearWallEddy {
    /// Marks the water within the Laplacian radius of every slot that `wall` selects,
    /// then computes the closure's eddy viscosity of each marked slot (each its own
    /// slot), both in parallel.
    pub fn compute(
        &mut self,
        grid: &CellGrid,
        particles: &ParticleBuffers,
        emps: &EmpsParameters,
        turbulence: &Turbulence,
        wall: impl Fn(usize) -> bool + Sync,
    ) {
        use rayon::prelude::*;
        use std::sync::atomic::{AtomicBool, Ordering};
        let n = particles.len();
        self.needed.clear();
        self.needed.resize_with(n, || AtomicBool::new(false));
        self.viscosity.resize(n, 0.0);
        let laplacian = emps.laplacian_weight.re;
        let water = |i: usize| particles.role[i] == FluidRole::Fluid;
        let needed = &self.needed;
        (0..n)
            .into_par_iter()
            .with_min_len(crate::parallel::MIN_PARTICLES_PER_TASK)
            .filter(|&g| wall(g))
            .for_each(|g| {
                grid.for_each_neighbor_among(
                    &particles.position,
                    g,
                    laplacian,
                    water,
                    |i, _, _| {
                        needed[i].store(true, Ordering::Relaxed);
                    },
                );
            });
        self.viscosity
            .par_iter_mut()
            .with_min_len(crate::parallel::MIN_PARTICLES_PER_TASK)
            .enumerate()
            .for_each(|(i, nu)| {
                *nu = if needed[i].load(Ordering::Relaxed) {
                    eddy_viscosity_of(grid, particles, emps, turbulence, i)
                } else {
                    0.0
                };
            });
    }
}

/// The eddy viscosity (m²/s) of water particle `i` from the closure, computed from
/// its neighbours at the current state.
fn eddy_viscosity_of(
    grid: &CellGrid,
    particles: &ParticleBuffers,
    emps: &EmpsParameters,
    turbulence: &Turbulence,
    i: usize,
) -> Real {
    let gradient = eddy_viscosity::velocity_gradient_of(
        grid,
        &particles.position,
        &particles.velocity,
        emps.gradient_weight,
        |j| particles.role[j].counts_in_number_density(),
        i,
    );
    eddy_viscosity::eddy_viscosity_of(
        turbulence.closure,
        turbulence.spacing,
        particles.position[i],
        gradient,
        &turbulence.columns,
    )
}

/// Spreads the per-slot forces `raw` (zero but at the slots `bound` selects) among the
/// bound slots within `radius` (m) of each other, conserving their sum:
///
/// ```text
/// F'_g = e_g Σ_h W(r_gh) F_h / S_h,   S_h = Σ_k W(r_hk) e_k,   W(r) = 1 − r/radius,
/// ```
///
/// over the bound `h` (and `k`) within the radius, `g` and `h` themselves included
/// (`W(0) = 1`); `e` is each slot's `exposure` (1 everywhere without it). `W` is
/// symmetric, so `Σ_g W(r_gh) e_g = S_h` and `Σ_g F'_g = Σ_h F_h`: a bed's total
/// forcing, the bed shear, is what it was, and each grain's share is an average over
/// its neighbourhood, in which the pressure noise of single grains (three times their
/// submerged weight under still water) averages out. With exposures, the share goes
/// to the grains the water reaches in proportion (a force with no exposed slot in
/// reach stays where it is). Gather form in two passes (the sums, then the shares):
/// each slot writes its own.
#[allow(
    clippy::too_many_arguments,
    reason = "the grid, the slots, the radius, the inputs and the scratch of a numeric kernel over slices"
)]
pub fn smooth_conservatively(
    grid: &CellGrid,
    position: &[Vector],
    bound: impl Fn(usize) -> bool + Sync,
    radius: Real,
    raw: &[Vector],
    exposure: Option<&[Real]>,
    sums: &mut Vec<Real>,
    out: &mut [Vector],
) {
    use rayon::prelude::*;
    let weight = |r: Real| (1.0 - r / radius).max(0.0);
    let bound = &bound;
    let e = |i: usize| exposure.map_or(1.0, |e| e[i]);
    sums.resize(raw.len(), 1.0);
    sums.par_iter_mut()
        .with_min_len(crate::parallel::MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(h, sum)| {
            *sum = e(h);
            if bound(h) {
                grid.for_each_neighbor_among(position, h, radius, bound, |k, _, r| {
                    *sum += weight(r) * e(k);
                });
            }
        });
    let sums = &*sums;
    out.par_iter_mut()
        .with_min_len(crate::parallel::MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(g, f)| {
            *f = Vector::ZERO;
            if !bound(g) {
                return;
            }
            let eg = e(g);
            *f = if sums[g] > 0.0 {
                raw[g] * (eg / sums[g])
            } else {
                raw[g]
            };
            grid.for_each_neighbor_among(position, g, radius, bound, |h, _, r| {
                if sums[h] > 0.0 {
                    *f += raw[h] * (weight(r) * eg / sums[h]);
                }
            });
        });
}

/// The bed-tangential part of `force`: without its component along `normal`, the
/// unit vector from the bed towards the water.
#[inline]
pub fn tangential_part(force: Vector, normal: Vector) -> Vector {
    force - normal * force.dot(normal)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The smoothing keeps the sum of the forces to round-off, leaves the slots that
    /// are not bound at zero, spreads a single grain's force over its neighbours
    /// within the radius (and no farther), and changes nothing at a zero radius's
    /// limit (a grain alone keeps its force).
    #[test]
    fn the_smoothing_conserves_the_bed_s_total_and_spreads_within_its_radius() {
        let d = 0.005;
        // A row of 40 grains and, above it, 10 that are not bound.
        let mut pos: Vec<Vector> = (0..40).map(|k| Vector::new(k as Real * d, 0.0)).collect();
        pos.extend((0..10).map(|k| Vector::new(k as Real * d, 2.0 * d)));
        let mut grid = CellGrid::new(Vector::splat(-0.02), Vector::new(0.22, 0.05), 3.1 * d, 0.0);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let bound: Vec<bool> = pos.iter().map(|p| p.y < d).collect();
        let mut next = crate::dem::uniform_sequence(5);
        let raw: Vec<Vector> = (0..pos.len())
            .map(|i| {
                if bound[i] {
                    Vector::new(next() - 0.3, next() - 0.5)
                } else {
                    Vector::ZERO
                }
            })
            .collect();
        let (mut sums, mut out) = (Vec::new(), vec![Vector::splat(9.0); pos.len()]);
        smooth_conservatively(
            &grid,
            &pos,
            |i| bound[i],
            3.0 * d,
            &raw,
            None,
            &mut sums,
            &mut out,
        );
        let total = |f: &[Vector]| f.iter().fold(Vector::ZERO, |a, b| a + *b);
        assert!(
            (total(&out) - total(&raw)).length() < 1e-14,
            "{} vs {}",
            total(&out),
            total(&raw)
        );
        for i in (0..pos.len()).filter(|&i| !bound[i]) {
            assert_eq!(out[i], Vector::ZERO);
        }
        // One grain's force alone, in the middle of the row.
        let middle = pos
            .iter()
            .position(|p| (*p - Vector::new(20.0 * d, 0.0)).length() < 1e-12)
            .unwrap();
        let mut spike = vec![Vector::ZERO; pos.len()];
        spike[middle] = Vector::new(1.0, 0.0);
        smooth_conservatively(
            &grid,
            &pos,
            |i| bound[i],
            3.0 * d,
            &spike,
            None,
            &mut sums,
            &mut out,
        );
        // Its own share and two neighbours either side (W = 2/3, 1/3), none at 3 d.
        let sum_at_middle = 1.0 + 2.0 * (2.0 / 3.0 + 1.0 / 3.0);
        assert!((out[middle].x - 1.0 / sum_at_middle).abs() < 1e-15);
        for (k, w) in [(1.0, 2.0 / 3.0), (2.0, 1.0 / 3.0), (3.0, 0.0)] {
            let at = pos
                .iter()
                .position(|p| (*p - Vector::new((20.0 + k) * d, 0.0)).length() < 1e-12)
                .unwrap();
            assert!(
                (out[at].x - w / sum_at_middle).abs() < 1e-15,
                "{k}: {}",
                out[at].x
            );
        }
        assert!((total(&out).x - 1.0).abs() < 1e-15);
    }

    /// With exposures the spread keeps the sum, gives nothing to a slot of no
    /// exposure, and shares in proportion to the exposure: two exposed grains beside
    /// a buried one that carries the force take all of it, in the ratio of their
    /// exposures times their weights.
    #[test]
    fn the_exposure_weighted_spread_gives_the_force_to_the_exposed_grains() {
        let d = 0.005;
        let pos = vec![
            Vector::new(0.0, 0.0),
            Vector::new(d, 0.0),
            Vector::new(2.0 * d, 0.0),
        ];
        let mut grid = CellGrid::new(Vector::splat(-0.02), Vector::splat(0.04), 3.1 * d, 0.0);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let slot = |x: Real| pos.iter().position(|p| (p.x - x).abs() < 1e-12).unwrap();
        let (left, buried, right) = (slot(0.0), slot(d), slot(2.0 * d));
        let mut exposure = vec![0.0; 3];
        exposure[left] = 1.0;
        exposure[right] = 3.0;
        let mut raw = vec![Vector::ZERO; 3];
        raw[buried] = Vector::new(1.0, 0.0);
        let spread = |exposure: &[Real]| {
            let (mut sums, mut out) = (Vec::new(), vec![Vector::ZERO; 3]);
            let bound = |_: usize| true;
            smooth_conservatively(
                &grid,
                &pos,
                bound,
                3.0 * d,
                &raw,
                Some(exposure),
                &mut sums,
                &mut out,
            );
            out
        };
        let out = spread(&exposure);
        // Both at d from the buried grain: W = 2/3 each, S = (2/3)(1 + 3).
        assert_eq!(out[buried], Vector::ZERO);
        assert!((out[left].x - 0.25).abs() < 1e-15, "{}", out[left].x);
        assert!((out[right].x - 0.75).abs() < 1e-15, "{}", out[right].x);
        // No exposure in reach: the force stays where it is.
        let out = spread(&[0.0; 3]);
        assert_eq!(out[buried], raw[buried]);
        assert_eq!(out[left] + out[right], Vector::ZERO);
    }
    use crate::emps::laplacian_viscosity::add_viscous_acceleration;
    use crate::emps::oochi2010_pressure::{ReferenceNormalisation, pressure_acceleration};
    use crate::emps::reference::ReferenceDensities;
    use crate::kernels::{GradientWeight, NumberDensityWeight};

    /// Newton's third law, as the solver applies eqs. 11 and 12: over a jittered
    /// block of water on a strip of wall particles, with random pressures and a shear
    /// flow, the walls' reactions sum to minus the water's total pressure and viscous
    /// force (the water's internal pairs cancel), to the single precision of the
    /// viscous weights.
    #[test]
    fn the_walls_reactions_are_the_opposite_of_their_forces_on_the_water() {
        let l0 = 0.005;
        let density = NumberDensityWeight { re: 2.1 * l0 };
        let gradient = GradientWeight { re: 2.1 * l0 };
        let laplacian = NumberDensityWeight { re: 3.1 * l0 };
        let emps = EmpsParameters {
            rest_density: 1000.0,
            kinematic_viscosity: 1e-3,
            sound_speed: 15.0,
            density_weight: density,
            gradient_weight: gradient,
            laplacian_weight: laplacian,
            reference: ReferenceDensities::square_lattice(l0, density, gradient, laplacian),
        };
        let mut next = crate::dem::uniform_sequence(17);
        let mut p = ParticleBuffers::default();
        let mut items = Vec::new();
        for i in 0..20 {
            for j in 0..3 {
                items.push((FluidRole::Wall, Vector::new(i as Real, -(j as Real)) * l0));
            }
            for j in 1..8 {
                let jitter = Vector::new(next() - 0.5, next() - 0.5) * (0.2 * l0);
                items.push((
                    FluidRole::Fluid,
                    Vector::new(i as Real, j as Real) * l0 + jitter,
                ));
            }
        }
        p.resize(items.len());
        let mut grid = CellGrid::new(Vector::splat(-0.03), Vector::splat(0.13), laplacian.re, 0.0);
        let positions: Vec<Vector> = items.iter().map(|it| it.1).collect();
        let order = grid.build(&positions).to_vec();
        for (k, &old) in order.iter().enumerate() {
            let (role, x) = items[old as usize];
            p.role[k] = role;
            p.position[k] = x;
            p.pressure[k] = 500.0 + 400.0 * next();
            p.wall_presence[k] = if role == FluidRole::Wall {
                0.5 + 0.5 * next()
            } else {
                1.0
            };
            p.velocity[k] = if role == FluidRole::Fluid {
                Vector::new(0.2 + 30.0 * x.y, 0.01 * (next() - 0.5))
            } else {
                Vector::new(0.01 * next(), 0.0)
            };
        }
        let mass = emps.rest_density * l0 * l0;
        let mut pressure = vec![Vector::ZERO; p.len()];
        let norm = ReferenceNormalisation::new(emps.reference.ng0, emps.rest_density);
        pressure_acceleration(
            &grid,
            &p.position,
            &p.role,
            &p.wall_presence,
            &p.pressure,
            gradient,
            &norm,
            &mut pressure,
        );
        let mut viscous = vec![Vector::ZERO; p.len()];
        add_viscous_acceleration(
            &grid,
            &p.position,
            &p.velocity,
            &p.role,
            laplacian,
            emps.reference.n0_laplacian,
            emps.reference.lambda0,
            emps.kinematic_viscosity,
            &mut viscous,
        );
        let (mut on_water, mut reactions, mut size) = (Vector::ZERO, Vector::ZERO, 0.0);
        for k in 0..p.len() {
            if p.role[k] == FluidRole::Fluid {
                on_water += (pressure[k] + viscous[k]) * mass;
                size += (pressure[k].length() + viscous[k].length()) * mass;
            } else {
                reactions += wall_reaction(&grid, &p, &emps, None, l0, k);
            }
        }
        assert!(on_water.x.abs() > 1e-3 * size, "the shear acts: {on_water}");
        let error = (on_water + reactions).length();
        assert!(error < 1e-6 * size, "{on_water} against {reactions}");
    }

    #[test]
    fn the_bed_normal_follows_the_columns_slope() {
        use crate::coupling::bed_normal;
        use crate::emps::eddy_viscosity::Columns;
        let mut columns = Columns {
            x_min: 0.0,
            width: 0.01,
            periodic: false,
            // A 1/12.5 slope falling downstream.
            bed: (0..10).map(|k| 0.1 - 0.08 * k as Real * 0.01).collect(),
            surface: vec![0.2; 10],
        };
        let n = bed_normal(&columns, 0.045);
        let expected = Vector::new(0.08, 1.0).normalize();
        assert!((n - expected).length() < 1e-12, "{n}");
        // A column without a bed: vertical.
        columns.bed[6] = Real::NEG_INFINITY;
        assert_eq!(bed_normal(&columns, 0.045), Vector::Y);
        // Too few columns to tell.
        columns.bed.truncate(3);
        assert_eq!(bed_normal(&columns, 0.015), Vector::Y);
    }

    #[test]
    fn the_tangential_part_drops_the_normal_one() {
        let t = tangential_part(Vector::new(0.3, -2.0), Vector::Y);
        assert_eq!(t, Vector::new(0.3, 0.0));
        let n = Vector::new(0.6, 0.8);
        assert!(tangential_part(Vector::new(3.0, 4.0), n).length() < 1e-15);
    }
}
