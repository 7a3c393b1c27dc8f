//! Re-deposition of eroded sand: a released grain that comes to rest on the bed joins
//! it again (a plug-in; the paper has no such model and names its absence as the cause
//! of its excessive downstream degradation, Sec. 4.2).
//!
//! A released grain is re-deposited when, for a dwell time `t_dwell` without
//! interruption,
//!
//! ```text
//! |u_s| < u_rest   and   #{bed-bound grains j : |x_j − x_s| < d} + #{walls touched} ≥ k_min
//! ```
//!
//! (with `count_resting_grains`, the released grains at rest that it touches count
//! too). It then becomes bed-bound again: a wall for the water with the eq. 8 factor
//! `n0/ns0` (from the next gather, [`crate::particles::fluid_role`] and
//! [`crate::emps::number_density::contribution_factors`]), and a
//! candidate for release again.
//!
//! Released grains are not seen by the water, so water particles sit where the grain
//! re-joins the bed, as close as a tenth of the spacing. The grain displaces the water
//! that occupies its place: water particles closer than `r_disp` (half a diameter by
//! default: about the grain's own area, `π d²/4 ≈ 0.8 l0²` for `d = l0`) are removed
//! and counted (`n_displaced_total`, a term of the water balance). In a periodic
//! domain, which has no inflow to make the loss good and whose depth sets the bed
//! shear, they are lifted instead to the first free place above, usually the free
//! surface ([`clear_place_above`]), with the velocity of the water there and the
//! momentum that takes given back by all the water ([`local_mean_velocity`]), so
//! that the channel's mass and momentum are kept: otherwise each release and re-deposition of a grain takes
//! about `π d²/(4 l0²)` water particles out of the channel for good, and a mobile bed
//! drains it (half its water in 20 s at `θ = 0.1` without rolling resistance). A wall that appeared there at
//! once would push them with the `1/r` weights of eqs. 8 and 11 and blow the water up.
//! The grain therefore grows into the bed: for a growth time `t_grow` after it
//! re-binds, its wall presence `α = t / t_grow` scales its terms in the number density
//! and the pressure gradient of its fluid neighbours
//! ([`crate::particles::ParticleBuffers::wall_presence`]), and the water moves aside
//! smoothly. Water trapped in a pore of the bed cannot move aside: growth pauses while
//! a water particle near the grain is compressed beyond a limit (`n > (1 + ε) n0`), so
//! the deposit forms only as fast as the water makes room.
//!
//! Hysteresis keeps a grain from flickering between the states: binding needs actual
//! contact (`|x_j − x_s| < d`) with `k_min` partners, slow motion and the dwell, while
//! release ([`super::bed_release`]) needs the loss of every contact within `1.01 d`,
//! or a displacement of a fraction of `d` from the position where it was re-bound.

use bevy_ecs::prelude::*;

use crate::clock::StepClock;
use crate::components::Phase;
use crate::coupling::bed_release::{BedRelease, bed_contacts, count_within};
use crate::dem::{DemState, NO_SLOT};
use crate::emps::number_density::contribution_factors;
use crate::kernels::{NumberDensityWeight, Weight};
use crate::neighbors::{CellGrid, NeighborGrid, PeriodicX, refresh_neighbor_grid};
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::{Real, Vector};

/// When a released grain counts as at rest on the bed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RestCriterion {
    /// Speed below which a grain is at rest, `u_rest` (m/s).
    pub rest_speed: Real,
    /// Time it must stay at rest on the bed, `t_dwell` (s).
    pub dwell_time: Real,
    /// Bed contacts (bed-bound grains and walls) it must have, `k_min`.
    pub min_bed_contacts: usize,
    /// Time over which a re-bound grain grows into a full wall for the water,
    /// `t_grow` (s).
    pub growth_time: Real,
    /// Growth pauses while a water particle within `fluid_radius` (m) of the grain is
    /// denser than this number density: the grain grows only as fast as the water can
    /// make room, and water trapped in a pore is not crushed.
    pub max_fluid_number_density: Real,
    /// Radius (m) of that check: the number-density radius.
    pub fluid_radius: Real,
    /// Water particles closer than this (m) to a grain that re-joins the bed are
    /// displaced by it: removed, and counted (lifted to the free surface in a
    /// periodic domain).
    pub displacement_radius: Real,
    /// Particle spacing `l0` (m): how far from everything the water sees a displaced
    /// particle is put in a periodic domain ([`clear_place_above`]).
    #[serde(default)]
    pub spacing: Real,
    /// Whether released grains at rest that the grain touches count among its bed
    /// contacts: a grain resting on other resting grains on the bed then re-joins
    /// it, the lowest first ([`resting_grains`]).
    #[serde(default)]
    pub count_resting_grains: bool,
}

/// State of the re-deposition: how long each grain has rested, and how often each has
/// changed state (bound ↔ released), to show that nothing flickers.
#[derive(Resource, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Redeposition {
    /// The criterion.
    pub criterion: RestCriterion,
    /// Time each grain has been at rest on the bed while released (s), by grain index.
    pub resting_time: Vec<Real>,
    /// Time since each grain re-joined the bed while it grows into it (s), by grain
    /// index; infinite when it is not growing.
    pub growing_for: Vec<Real>,
    /// Bed-bound flag of each grain at the previous step, by grain index.
    pub was_bound: Vec<bool>,
    /// State changes of each grain so far, by grain index.
    pub state_changes: Vec<u32>,
    /// Grains re-deposited so far.
    pub redeposited_total: u64,
    /// Water particles displaced by re-deposited grains so far.
    pub displaced_total: u64,
}

impl Redeposition {
    /// No grain has rested or changed state yet.
    pub fn new(criterion: RestCriterion) -> Self {
        Self {
            criterion,
            resting_time: Vec::new(),
            growing_for: Vec::new(),
            was_bound: Vec::new(),
            state_changes: Vec::new(),
            redeposited_total: 0,
            displaced_total: 0,
        }
    }

    /// The most state changes of any grain.
    pub fn max_state_changes(&self) -> u32 {
        self.state_changes.iter().copied().max().unwrap_or(0)
    }
}

/// Advances the resting time of every released grain by `dt` (s), or resets it, and
/// returns the grain indices whose resting time reached the dwell. Decided on the
/// flags before the call, so the outcome does not depend on the grains' order. With
/// [`RestCriterion::count_resting_grains`] the released grains at rest that a grain
/// touches count among its contacts, so that a layer of them resting on one another
/// on the bed re-joins it: by bed contacts alone a grain with one bed-bound
/// neighbour and the rest released never does.
pub fn resting_grains(
    grid: &CellGrid,
    dem: &DemState,
    particles: &ParticleBuffers,
    dt: Real,
    redeposition: &mut Redeposition,
) -> Vec<usize> {
    let criterion = redeposition.criterion;
    let mut settled = Vec::new();
    for (grain, &slot) in dem.slot_of_grain.iter().enumerate() {
        let resting = &mut redeposition.resting_time[grain];
        if slot == NO_SLOT || particles.bed_bound[slot as usize] {
            *resting = 0.0;
            continue;
        }
        let i = slot as usize;
        let d = dem.properties.diameter;
        let slow = |j: usize| particles.velocity[j].length() < criterion.rest_speed;
        let at_rest = slow(i) && {
            let mut contacts = bed_contacts(grid, dem, particles, i, d);
            if criterion.count_resting_grains && contacts < criterion.min_bed_contacts {
                let resting = |j: usize| {
                    particles.phase[j] == Phase::Solid && !particles.bed_bound[j] && slow(j)
                };
                contacts += count_within(grid, &particles.position, i, d, resting);
            }
            contacts >= criterion.min_bed_contacts
        };
        *resting = if at_rest { *resting + dt } else { 0.0 };
        if *resting >= criterion.dwell_time {
            settled.push(grain);
        }
    }
    settled
}

/// System, bed-release stage (after the release): re-binds the grains that have
/// rested on the bed for the dwell time, and counts every grain's state changes.
pub fn redeposit_grains(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    mut dem: ResMut<DemState>,
    mut release: ResMut<BedRelease>,
    mut redeposition: ResMut<Redeposition>,
    clock: Res<StepClock>,
) {
    refresh_neighbor_grid(&mut particles, &mut neighbors);
    dem.follow_grid(&particles, &neighbors);
    let grains = dem.slot_of_grain.len();
    let redeposition = &mut *redeposition;
    if redeposition.resting_time.len() != grains {
        redeposition.resting_time.resize(grains, 0.0);
        redeposition.growing_for.resize(grains, Real::INFINITY);
        redeposition.state_changes.resize(grains, 0);
        let bound = |&slot: &u32| slot != NO_SLOT && particles.bed_bound[slot as usize];
        redeposition.was_bound = dem.slot_of_grain.iter().map(bound).collect();
    }
    let criterion = redeposition.criterion;
    let crowded = |i: usize| {
        let mut densest: Real = 0.0;
        neighbors.grid.for_each_neighbor(
            &particles.position,
            i,
            criterion.fluid_radius,
            |j, _, _| {
                if particles.role[j] == FluidRole::Fluid {
                    densest = densest.max(particles.number_density[j]);
                }
            },
        );
        densest > criterion.max_fluid_number_density
    };
    for (grain, growing) in redeposition.growing_for.iter_mut().enumerate() {
        let slot = dem.slot_of_grain[grain];
        if slot == NO_SLOT || !particles.bed_bound[slot as usize] {
            *growing = Real::INFINITY;
        } else if *growing < criterion.growth_time && !crowded(slot as usize) {
            *growing += clock.dt_s;
        }
    }
    let settled = resting_grains(&neighbors.grid, &dem, &particles, clock.dt_s, redeposition);
    let mut displaced: Vec<usize> = Vec::new();
    for &grain in &settled {
        let i = dem.slot_of_grain[grain] as usize;
        neighbors.grid.for_each_neighbor(
            &particles.position,
            i,
            criterion.displacement_radius,
            |j, _, _| {
                if particles.phase[j] == Phase::Fluid && !displaced.contains(&j) {
                    displaced.push(j);
                }
            },
        );
        particles.bed_bound[i] = true;
        redeposition.resting_time[grain] = 0.0;
        redeposition.growing_for[grain] = 0.0;
        // The displacement criterion measures from where the grain re-joined the bed.
        if let Some(rest) = release.rest_position.get_mut(grain) {
            *rest = particles.position[i];
        }
    }
    redeposition.redeposited_total += settled.len() as u64;
    match neighbors.grid.periodic_x() {
        // In the order found (by grain, then by neighbour), each seeing those lifted
        // before it: the same for any thread count.
        Some(period) if !displaced.is_empty() => {
            // The number density as the lifts leave it, each lift adding its own (a
            // copy only in the steps that lift: a few per second).
            let mut number_density = particles.number_density.clone();
            let factor = contribution_factors(particles.bed_density_scale);
            for &j in &displaced {
                let seen = |k: usize| {
                    let seen = particles.role[k] != FluidRole::Ignored
                        || (particles.phase[k] == Phase::Solid && particles.bed_bound[k]);
                    if seen {
                        factor[particles.phase[k] as usize] * particles.wall_presence[k]
                    } else {
                        0.0
                    }
                };
                let to = clear_place_above(
                    &particles.position,
                    seen,
                    &mut number_density,
                    j,
                    &criterion,
                    period,
                );
                particles.position[j] = to;
                let water = |k: usize| k != j && particles.role[k] == FluidRole::Fluid;
                let local = local_mean_velocity(
                    &particles.position,
                    &particles.velocity,
                    water,
                    to,
                    criterion.fluid_radius,
                    period,
                );
                if let Some(u) = local {
                    let gained = u - particles.velocity[j];
                    particles.velocity[j] = u;
                    give_back_momentum(&mut particles, gained);
                }
            }
        }
        Some(_) => {}
        None => {
            for &j in &displaced {
                particles.remove_at_step_end(j);
            }
        }
    }
    redeposition.displaced_total += displaced.len() as u64;
    for (grain, &slot) in dem.slot_of_grain.iter().enumerate() {
        let bound = slot != NO_SLOT && particles.bed_bound[slot as usize];
        if bound != redeposition.was_bound[grain] {
            redeposition.state_changes[grain] += 1;
            redeposition.was_bound[grain] = bound;
        }
    }
}

/// Where water particle `j`, displaced by a grain that re-joins the bed of a periodic
/// domain, goes: straight up from where it is, to the first height where it lies at
/// least one spacing `l0` from everything the water sees and crowds no one, across
/// the seam at the nearest image. `contribution(k)` is what particle `k` adds to the
/// water's number density per unit weight (`s_k` of eq. 8 times its wall presence; 0
/// for what the water does not see: released grains). Each seen particle within `l0`
/// in x rules out the heights within `√(l0² − Δx_k²)` of its own; a free height
/// passes when its own number density and that of every seen neighbour with the
/// particle added stay within `n_max` (the [`RestCriterion`]'s
/// `max_fluid_number_density` over its `fluid_radius`), and otherwise the search goes
/// on a quarter spacing higher. The first such place is usually at the free surface,
/// so that the water keeps its mass and the free surface rises by the grain's volume
/// as it does over real sand. `number_density` (the water's of this step) loses the
/// particle's weights where it was and gains them where it is put, so that a second
/// lift of the same step sees the first.
///
/// Why both tests: one spacing above its column's top, a particle met a neighbour at
/// 0.56 `l0` and the pair threw water out of the channel; one spacing clear of all,
/// two particles put 5.5 mm apart into a surface already near `n0` (each adding
/// `w(l0) ≈ n0/5` to its neighbours at once) threw six particles at 1 m/s within
/// 0.4 ms, and one out of the domain. The highest water nearby may be a droplet,
/// which the first free place stays below. A scan of all particles and a sort:
/// re-depositions are a few per second.
pub fn clear_place_above(
    position: &[Vector],
    contribution: impl Fn(usize) -> Real,
    number_density: &mut [Real],
    j: usize,
    criterion: &RestCriterion,
    period: PeriodicX,
) -> Vector {
    let spacing = criterion.spacing;
    let weight = NumberDensityWeight {
        re: criterion.fluid_radius,
    };
    let reach = spacing.max(weight.re);
    let x = position[j];
    // What may lie within reach of a place in `j`'s column: (offset in x, y, slot,
    // s_k).
    let column: Vec<(Real, Real, usize, Real)> = position
        .iter()
        .enumerate()
        .filter_map(|(k, &p)| {
            let s = contribution(k);
            let dx = period.nearest_image(p - x).x;
            (k != j && s > 0.0 && dx.abs() < reach).then_some((dx, p.y, k, s))
        })
        .collect();
    let mut ruled_out: Vec<(Real, Real)> = column
        .iter()
        .filter(|&&(dx, ..)| dx.abs() < spacing)
        .map(|&(dx, y, ..)| {
            let half = (spacing * spacing - dx * dx).sqrt();
            (y - half, y + half)
        })
        .collect();
    ruled_out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    // Sorted by their lower ends: once one starts above `y`, none after it holds `y`;
    // `y` only rises, past every interval that holds it.
    let free_from = |mut y: Real| {
        for &(low, high) in &ruled_out {
            if low >= y {
                break;
            }
            y = y.max(high);
        }
        y
    };
    // `j` leaves its place: its neighbours there lose its weights.
    for &(dx, yk, k, _) in &column {
        let r = dx.hypot(yk - x.y);
        if r < weight.re {
            number_density[k] -= weight.weight(r);
        }
    }
    let limit = criterion.max_fluid_number_density;
    let top = column.iter().map(|&(_, y, ..)| y).fold(x.y, Real::max);
    let mut y = free_from(x.y);
    loop {
        let mut own = 0.0;
        let mut crowds = false;
        for &(dx, yk, k, s) in &column {
            let r = dx.hypot(yk - y);
            if r < weight.re {
                let w = weight.weight(r);
                own += s * w;
                crowds |= number_density[k] + w > limit;
            }
        }
        // Above everything within reach it crowds no one: the search ends there.
        if (own <= limit && !crowds) || y > top + weight.re {
            for &(dx, yk, k, _) in &column {
                let r = dx.hypot(yk - y);
                if r < weight.re {
                    number_density[k] += weight.weight(r);
                }
            }
            number_density[j] = own;
            return Vector::new(x.x, y);
        }
        y = free_from(y + 0.25 * spacing);
    }
}

/// Mean velocity (m/s) of the particles `water(k)` within `radius` of `at`, across
/// the seam; `None` when there are none. A lifted particle takes it: kept at the slow
/// velocity of the bed, it would sit in the surface's fast flow as an obstacle, and
/// the water running into it threw particles a few centimetres into the air.
pub fn local_mean_velocity(
    position: &[Vector],
    velocity: &[Vector],
    water: impl Fn(usize) -> bool,
    at: Vector,
    radius: Real,
    period: PeriodicX,
) -> Option<Vector> {
    let mut sum = Vector::ZERO;
    let mut count = 0_usize;
    for (k, (&p, &u)) in position.iter().zip(velocity).enumerate() {
        if water(k) && period.nearest_image(p - at).length() < radius {
            sum += u;
            count += 1;
        }
    }
    (count > 0).then(|| sum / count as Real)
}

/// Takes the momentum `gained` by one water particle (per unit mass, m/s) back from
/// all the water, evenly, so that the channel's momentum is the same before and after
/// a lift: its balance is what `wall_shear_on_water_pa` measures. Each share is
/// `gained / N`, a millimetre per second for one lift in a channel of 400 particles.
fn give_back_momentum(particles: &mut ParticleBuffers, gained: Vector) {
    let water = particles
        .phase
        .iter()
        .filter(|&&p| p == Phase::Fluid)
        .count();
    if water == 0 {
        return;
    }
    let share = gained / water as Real;
    for (u, &phase) in particles.velocity.iter_mut().zip(&particles.phase) {
        if phase == Phase::Fluid {
            *u -= share;
        }
    }
}

/// Wall presence `α = t / t_grow` of a grain that re-joined the bed `t` (s) ago.
#[inline]
pub fn wall_presence(growing_for: Real, growth_time: Real) -> Real {
    if growing_for >= growth_time {
        1.0
    } else {
        growing_for / growth_time
    }
}

/// System, neighbour-build stage (after the build): scales the fluid-side terms of
/// the grains still growing into the bed by their wall presence.
pub fn grow_redeposited_grains(
    mut particles: ResMut<ParticleBuffers>,
    neighbors: Res<NeighborGrid>,
    mut dem: ResMut<DemState>,
    redeposition: Res<Redeposition>,
) {
    dem.follow_grid(&particles, &neighbors);
    let growth_time = redeposition.criterion.growth_time;
    for (grain, &growing) in redeposition.growing_for.iter().enumerate() {
        let slot = dem.slot_of_grain[grain];
        if growing >= growth_time || slot == NO_SLOT {
            continue;
        }
        let i = slot as usize;
        let presence = wall_presence(growing, growth_time);
        particles.wall_presence[i] = presence;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tests' periodic channel, 0.2 m long from x = 0.
    const CHANNEL: PeriodicX = PeriodicX {
        min: 0.0,
        length: 0.2,
    };

    /// A criterion at spacing `l0` with `re = 2.1 l0` and the number-density limit
    /// `n_max`.
    fn room(l0: Real, max_fluid_number_density: Real) -> RestCriterion {
        RestCriterion {
            rest_speed: 0.0,
            dwell_time: 0.0,
            min_bed_contacts: 0,
            growth_time: 0.0,
            max_fluid_number_density,
            fluid_radius: 2.1 * l0,
            displacement_radius: 0.0,
            spacing: l0,
            count_resting_grains: false,
        }
    }

    /// The displaced particle goes up to the first height a spacing clear of all it
    /// sees, across the seam: past the grain and the water packed above it, below a
    /// droplet, not minding what the water does not see. (No one is crowded here:
    /// the number-density limit is infinite.)
    #[test]
    fn a_displaced_particle_goes_up_to_the_first_free_place() {
        let l0 = 0.005;
        let period = CHANNEL;
        let position = vec![
            Vector::new(0.1990, 0.010),  // displaced, next to the seam
            Vector::new(0.1990, 0.0075), // the grain re-joining the bed
            Vector::new(0.0010, 0.014),  // water across the seam, 2 mm off in x
            Vector::new(0.1990, 0.020),  // water right above
            Vector::new(0.1930, 0.030),  // more than a spacing off in x
            Vector::new(0.1995, 0.027),  // a released grain: not seen
            Vector::new(0.1992, 0.050),  // a droplet far above
        ];
        let seen = |k: usize| if k == 5 { 0.0 } else { 1.0 };
        let criterion = room(l0, Real::INFINITY);
        let mut density = vec![0.0; position.len()];
        let place = clear_place_above(&position, seen, &mut density, 0, &criterion, period);
        // The water right above rules out up to 20 + 5 mm, and nothing after it
        // starts below 25 mm but the droplet, whose exclusion starts at 45 mm.
        assert_eq!(place.x, 0.1990);
        assert!((place.y - 0.025).abs() < 1e-15, "{place}");
        for (k, &p) in position.iter().enumerate().skip(1) {
            if seen(k) > 0.0 {
                let distance = period.nearest_image(p - place).length();
                assert!(distance >= l0 * (1.0 - 1e-12), "{k}: {distance}");
            }
        }
        // Alone in its column it stays.
        let alone = [Vector::new(0.1, 0.01), Vector::new(0.15, 0.01)];
        let mut density = [0.0; 2];
        let place = clear_place_above(&alone, |_| 1.0, &mut density, 0, &criterion, period);
        assert_eq!(place, alone[0]);
    }

    /// Two particles lifted in one step from under a grain, below a surface row
    /// already at 0.9 `n0` (`n_max = 1.05 n0`): a spacing above the row the first
    /// would add `w(l0) = 0.58 ≈ n0/5` to the particle below it, so it goes a quarter
    /// spacing higher, where that particle gains `w(1.25 l0) = 0.27`; the second sees
    /// the first and goes above it. Afterwards no particle is denser than `n_max`, and
    /// the number densities kept by the lifts are those recomputed from the places.
    #[test]
    fn a_lifted_particle_crowds_no_one_and_the_next_lift_sees_it() {
        let l0 = 0.005;
        let period = CHANNEL;
        let weight = NumberDensityWeight { re: 2.1 * l0 };
        let n0 = crate::emps::reference::square_lattice_sum(l0, weight.re, |r| weight.weight(r));
        let criterion = room(l0, 1.05 * n0);
        let (x0, y0) = (0.1, 0.05);
        let mut position: Vec<Vector> = (-2..=2)
            .map(|i| Vector::new(x0 + i as Real * l0, y0))
            .collect();
        position.push(Vector::new(x0, y0 - 1.6 * l0)); // the grain, dry
        let lifted = position.len();
        position.push(Vector::new(x0, y0 - 2.5 * l0)); // lifted first
        position.push(Vector::new(x0 + 0.3 * l0, y0 - 2.5 * l0)); // lifted second
        let old = [position[lifted], position[lifted + 1]];
        let w = |a: Vector, b: Vector| {
            let r = (a - b).length();
            if r < weight.re { weight.weight(r) } else { 0.0 }
        };
        // Without the lifted particles, 0.9 n0 in the row and nothing at the grain.
        let base = |k: usize| if k < 5 { 0.9 * n0 } else { 0.0 };
        let mut density: Vec<Real> = (0..position.len())
            .map(|k| match k {
                k if k < lifted => base(k) + w(old[0], position[k]) + w(old[1], position[k]),
                _ => 0.0,
            })
            .collect();
        let first = clear_place_above(&position, |_| 1.0, &mut density, lifted, &criterion, period);
        assert!(0.9 * n0 + weight.weight(l0) > criterion.max_fluid_number_density);
        assert!(
            (first - Vector::new(x0, y0 + 1.25 * l0)).length() < 1e-15,
            "{first}"
        );
        position[lifted] = first;
        let second = clear_place_above(
            &position,
            |_| 1.0,
            &mut density,
            lifted + 1,
            &criterion,
            period,
        );
        assert!(second.y > first.y, "{second} below {first}");
        position[lifted + 1] = second;
        for (k, &p) in position.iter().enumerate() {
            let recomputed = if k < lifted {
                base(k) + w(first, p) + w(second, p)
            } else {
                let others = position.iter().enumerate().filter(|&(m, _)| m != k);
                others.map(|(_, &q)| w(q, p)).sum()
            };
            assert!(
                (density[k] - recomputed).abs() < 1e-12,
                "{k}: {} {recomputed}",
                density[k]
            );
            assert!(density[k] <= criterion.max_fluid_number_density, "{k}");
            for (m, &q) in position.iter().enumerate() {
                assert!(m == k || (q - p).length() >= l0 * (1.0 - 1e-12), "{k} {m}");
            }
        }
    }

    /// The lifted particle takes the mean velocity of the water around its new place
    /// (across the seam), and the water's total momentum is what it was.
    #[test]
    fn a_lifted_particle_takes_the_local_velocity_and_the_water_keeps_its_momentum() {
        let period = CHANNEL;
        let mut p = ParticleBuffers::default();
        p.resize(4);
        let spots = [
            (Vector::new(0.199, 0.07), Vector::new(0.1, 0.0)), // the lifted one
            (Vector::new(0.003, 0.07), Vector::new(1.0, 0.1)), // across the seam
            (Vector::new(0.195, 0.065), Vector::new(0.8, -0.1)),
            (Vector::new(0.100, 0.065), Vector::new(0.5, 0.0)), // far away
        ];
        for (k, (x, u)) in spots.into_iter().enumerate() {
            p.phase[k] = Phase::Fluid;
            p.position[k] = x;
            p.velocity[k] = u;
        }
        let others = |k: usize| k != 0;
        let u = local_mean_velocity(
            &p.position,
            &p.velocity,
            others,
            p.position[0],
            0.0105,
            period,
        )
        .expect("neighbours");
        assert!((u - Vector::new(0.9, 0.0)).length() < 1e-12, "{u}");
        let before: Vector = p.velocity.iter().copied().sum();
        let gained = u - p.velocity[0];
        p.velocity[0] = u;
        give_back_momentum(&mut p, gained);
        let after: Vector = p.velocity.iter().copied().sum();
        assert!((after - before).length() < 1e-15, "{before} {after}");
        assert!(
            local_mean_velocity(
                &p.position,
                &p.velocity,
                |_| false,
                p.position[0],
                0.01,
                period
            )
            .is_none()
        );
    }
}
