//! Detection of a run that has gone numerically wrong.
//!
//! The step stops at the first sign: a diagnosis names the criterion, the particle and
//! where it was, and the engine finishes every output up to that point.
//!
//! | criterion | failed when | system |
//! |---|---|---|
//! | `non_finite_state` | a position or velocity is not finite | [`check_finite_state`] (core) |
//! | `runaway_speed` | `|u| > f_u c` | [`check_speed_bounds`] |
//! | `courant_bound` | `|u| Δt / l0 > C_max` | [`check_speed_bounds`] |
//! | `wall_penetration` | a water particle or grain centre lies deeper than `f_w l0` behind a wall line (within the wall's particle band) | [`check_particle_placement`] |
//! | `clustering` | two particles seen by the water (fluid with fluid, wall or dummy) closer than `f_c l0` | [`check_particle_placement`] |

use bevy_ecs::prelude::*;
use serde::Serialize;

use crate::clock::StepClock;
use crate::components::Phase;
use crate::emps::number_density::Nearest;
use crate::geometry::{
    SegmentCells, cross, distance_to_segment, signed_distance_to_polyline_within,
    signed_distance_to_segments_within,
};
use crate::neighbors::{CellGrid, NeighborGrid, refresh_neighbor_grid};
use crate::parallel::arg_max;
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::{Real, Vector};

/// What went wrong, where, and when.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Diagnosis {
    /// The criterion that failed (e.g. `non_finite_state`).
    pub criterion: String,
    /// Step at which it failed.
    pub step: u64,
    /// Simulated time at the end of that step (s).
    pub time_s: f64,
    /// Id of the offending particle.
    pub particle_id: u32,
    /// Its phase.
    pub phase: Phase,
    /// Its position (m), as far as it is known.
    pub position_m: [f64; 2],
    /// A sentence for the terminal.
    pub detail: String,
}

/// Set by a check system; the run loop stops when it is `Some`.
#[derive(Resource, Clone, Debug, Default)]
pub struct Instability(pub Option<Diagnosis>);

/// System: stops the run at the first particle with a non-finite position or velocity
/// (the lowest slot, which is deterministic).
pub fn check_finite_state(
    particles: Res<ParticleBuffers>,
    clock: Res<StepClock>,
    mut instability: ResMut<Instability>,
) {
    if instability.0.is_some() {
        return;
    }
    let is_bad =
        |i: usize| !(particles.position[i].is_finite() & particles.velocity[i].is_finite());
    // Nothing is wrong at almost every step: a parallel test first, the lowest bad
    // slot (which is deterministic) only when there is one.
    if !crate::parallel::any_particle(particles.len(), is_bad) {
        return;
    }
    if let Some(i) = (0..particles.len()).find(|&i| is_bad(i)) {
        let detail = format!(
            "position {:?} m, velocity {:?} m/s",
            particles.position[i], particles.velocity[i]
        );
        instability.0 = Some(diagnose(&particles, &clock, i, "non_finite_state", detail));
    }
}

/// Bounds checked by the stability monitor.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct StabilityLimits {
    /// Largest particle Courant number `|u| Δt / l0`.
    pub max_particle_courant: f64,
    /// Largest speed (m/s): a runaway particle.
    pub max_speed: f64,
    /// Particle spacing `l0` (m).
    pub spacing: f64,
    /// Deepest a water particle or grain centre may lie behind a wall line (m).
    pub max_wall_penetration: f64,
    /// Thickness of the walls' particle band (m): deeper points are beyond the wall,
    /// not in it.
    pub wall_thickness: f64,
    /// Closest two particles seen by the water may come (m).
    pub min_pair_distance: f64,
}

/// The wall polylines (solid on the right) that particles must stay out of.
#[derive(Resource, Clone, Debug, Default)]
pub struct WallLines {
    /// The polylines (m).
    pub lines: Vec<Vec<Vector>>,
    /// Where particles can lie within the wall thickness of them.
    pub band: WallBand,
}

/// The cells of a coarse grid over the walls that lie within a band of some wall line,
/// each with the wall segments that come within twice the band of it: the
/// penetration check measures the distance only for particles in those cells, since
/// only they can be behind a wall by no more than the band, and only to those
/// segments (in weir Case 2 the bed's grains lie along the floor, and the
/// bounding-box tests of all eight segments cost more than the nearest one's
/// distance). Built once; walls do not move.
///
/// Also the particles that may come within the band after moving a given `travel`
/// ([`Self::may_reach`]): those the check measures while no particle has moved that
/// far since the neighbour grid's last build ([`BandCandidates`]).
#[derive(Clone, Debug, Default)]
pub struct WallBand {
    cells: SegmentCells,
    /// (wall line, segment `k` from its vertex `k` to `k + 1`) of each segment of
    /// `cells`, ascending.
    segments: Vec<(u32, u32)>,
    /// Cells within `band + travel` of a wall line, with the segments within that
    /// distance of them.
    reach_cells: SegmentCells,
    /// Every segment's ends (m), in the order of `segments`.
    ends: Vec<(Vector, Vector)>,
    /// Thickness of the band (m).
    band: Real,
    /// How far (m) a particle may move and still be known to be out of the band
    /// ([`Self::may_reach`]).
    travel: Real,
}

impl WallBand {
    /// Cells of side about `2 band` (m) whose centre lies within `band` plus half a
    /// cell diagonal of a wall line, with the segments within `2 band` of them; and
    /// cells that find the points within `band + travel` (m) of a line.
    pub fn new(walls: &[Vec<Vector>], band: Real, travel: Real) -> Self {
        let mut ends = Vec::new();
        let mut segments = Vec::new();
        for (w, line) in walls.iter().enumerate() {
            for (k, pair) in line.windows(2).enumerate() {
                ends.push((pair[0], pair[1]));
                segments.push((w as u32, k as u32));
            }
        }
        // Cells of twice the band: a 32-bit start per cell then costs what a flag per
        // cell of the band did.
        let cell = 2.0 * band;
        let half_diagonal = cell * std::f64::consts::FRAC_1_SQRT_2;
        let cells = SegmentCells::new(&ends, 2.0 * band, cell, |distance_of| {
            // The distance to a line is its closest segment's.
            (0..ends.len()).any(|k| distance_of(k) <= band + half_diagonal)
        });
        let reach = band + travel;
        let reach_half_diagonal = reach * std::f64::consts::FRAC_1_SQRT_2;
        let reach_cells = SegmentCells::new(&ends, reach, reach, |distance_of| {
            (0..ends.len()).any(|k| distance_of(k) <= reach + reach_half_diagonal)
        });
        Self {
            cells,
            segments,
            reach_cells,
            ends,
            band,
            travel,
        }
    }

    /// The segments that come within twice the band of a particle at `p`, ascending,
    /// as indices for [`Self::segment`]; none where `p` cannot lie within the band of
    /// a wall line.
    #[inline]
    pub fn segments_near(&self, p: Vector) -> &[u32] {
        self.cells.near(p)
    }

    /// (wall line, segment `k` from its vertex `k` to `k + 1`) of a segment of
    /// [`Self::segments_near`].
    #[inline]
    pub fn segment(&self, index: u32) -> (usize, usize) {
        let (line, k) = self.segments[index as usize];
        (line as usize, k as usize)
    }

    /// Whether a particle at `p` may lie within the band of a wall line.
    #[inline]
    pub fn may_contain(&self, p: Vector) -> bool {
        !self.cells.near(p).is_empty()
    }

    /// How far (m) a particle may move from a point where [`Self::may_reach`] is false
    /// and still lie outside the band.
    pub fn travel(&self) -> Real {
        self.travel
    }

    /// Whether a particle at `p` lies within `band + travel` of some wall line: false
    /// where no point within `travel` of `p` lies within the band. The margin covers
    /// the rounding of the distances, here and in the check's own tests.
    pub fn may_reach(&self, p: Vector) -> bool {
        let limit = (self.band + self.travel) * (1.0 + 1e-9);
        self.reach_cells.near(p).iter().any(|&k| {
            let (a, b) = self.ends[k as usize];
            distance_to_segment(p, a, b) <= limit
        })
    }
}

/// The slots that the penetration check measures: those that lay within the band's
/// travel of the band at the neighbour grid's last build ([`WallBand::may_reach`]),
/// ascending. While no particle has moved farther than the travel since that build,
/// every other particle lies outside the band, where a particle is behind no wall
/// line within the band's depth: in the dam break they are a quarter of the
/// particles, and the check's cost was the band's lookup for every one. Chosen anew
/// after each build; a particle that moved farther makes the check measure every one.
/// Where they are most of the particles (weir Case 2, whose bed lies along the
/// floor: three fifths of them), the test of the travel would cost more than it
/// spares: none are used, and the choice is retried only every
/// [`BUILDS_BEFORE_RETRY`] builds, since choosing them at every build (every eight
/// steps in Case 2's jet) cost the check 8 %.
#[derive(Clone, Debug, Default)]
pub struct BandCandidates {
    /// The build they were chosen at ([`CellGrid::build_id`]); 0 for none.
    build_id: u64,
    slots: Vec<u32>,
    /// Whether they are few enough to be worth their test.
    worth_it: bool,
    /// Builds to pass over before choosing again, where they were not worth it.
    builds_to_pass: u32,
}

/// Builds that [`BandCandidates`] passes over once they were found not worth their
/// test: where most particles lie near the walls, they do for a long while.
pub const BUILDS_BEFORE_RETRY: u32 = 64;

impl BandCandidates {
    /// The candidates at `position` (sorted order, the grid's), chosen anew if the grid
    /// was built since; `None` where some particle moved farther than the band's travel
    /// since that build, where the grid does not hold the current particles, or where
    /// the candidates are most of them.
    pub fn at(&mut self, grid: &CellGrid, position: &[Vector], band: &WallBand) -> Option<&[u32]> {
        let at_build = grid.positions_at_build();
        if at_build.len() != position.len() {
            return None;
        }
        if self.build_id != grid.build_id() {
            self.build_id = grid.build_id();
            if self.builds_to_pass > 0 {
                self.builds_to_pass -= 1;
                self.worth_it = false;
                return None;
            }
            self.slots.clear();
            self.slots.extend(
                (0..at_build.len() as u32)
                    .filter(|&i| band.may_reach(at_build[i as usize].as_dvec2())),
            );
            // The travel's test reads two positions per particle, a candidate's lookup
            // one and a phase.
            self.worth_it = self.slots.len() < at_build.len() / 2;
            if !self.worth_it {
                self.builds_to_pass = BUILDS_BEFORE_RETRY;
            }
        }
        (self.worth_it && !grid.moved_farther_than(position, band.travel()))
            .then_some(&self.slots[..])
    }
}

/// How close the state came to the placement criteria at the last check.
#[derive(Resource, Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlacementMargins {
    /// Depth of the deepest particle behind a wall line (m; 0 when none).
    pub max_wall_penetration: Real,
    /// Distance of the closest pair seen by the water within the search radius (m;
    /// the radius when none is closer).
    pub min_pair_distance: Real,
}

/// Slot and depth (m) of the particle (fluid or grain) deepest behind a wall line,
/// counting depths up to `band` only; `None` when no particle is behind any. With a
/// [`WallBand`] of the same band, only particles that it may contain are measured.
pub fn deepest_wall_penetration(
    position: &[Vector],
    phase: &[Phase],
    walls: &[Vec<Vector>],
    band: Real,
    near_walls: Option<&WallBand>,
) -> Option<(usize, Real)> {
    let depth = |i: usize| penetration_depth(position[i], phase[i], walls, band, near_walls);
    arg_max(position.len(), depth).filter(|&(_, d)| d > 0.0)
}

/// [`deepest_wall_penetration`] among `slots` (ascending): the same answer where the
/// other particles lie outside the band.
pub fn deepest_wall_penetration_among(
    slots: &[u32],
    position: &[Vector],
    phase: &[Phase],
    walls: &[Vec<Vector>],
    near_walls: &WallBand,
) -> Option<(usize, Real)> {
    let depth = |k: usize| {
        let i = slots[k] as usize;
        penetration_depth(
            position[i],
            phase[i],
            walls,
            near_walls.band,
            Some(near_walls),
        )
    };
    // The lowest of the slots on ties, as over all of them.
    arg_max(slots.len(), depth)
        .filter(|&(_, d)| d > 0.0)
        .map(|(k, d)| (slots[k] as usize, d))
}

/// Depth (m) of a particle at `p` behind the wall lines, up to `band`; 0 for none, and
/// for walls (only water and grains can stray into them).
#[inline]
fn penetration_depth(
    p: Vector,
    phase: Phase,
    walls: &[Vec<Vector>],
    band: Real,
    near_walls: Option<&WallBand>,
) -> Real {
    let depth_behind = |d: Real| if d <= band { d } else { 0.0 };
    if !matches!(phase, Phase::Fluid | Phase::Solid) {
        return 0.0;
    }
    match near_walls {
        // A wall line with no segment within the limit gives the limit, no depth.
        Some(band_cells) => band_cells
            .segments_near(p)
            .chunk_by(|&a, &b| band_cells.segment(a).0 == band_cells.segment(b).0)
            .map(|line| {
                let wall = &walls[band_cells.segment(line[0]).0];
                let segments = line.iter().map(|&k| band_cells.segment(k).1);
                // The side is that of the closest feature, a segment or the vertex
                // of two: in front of every line near it (most of the water, most
                // of the bed), a particle is behind none (no roots or divisions).
                // The margin leaves the points on a line, rounding either way, to
                // the exact test.
                let margin = 1e-9 * band;
                let in_front = |k: usize| {
                    let ab = wall[k + 1] - wall[k];
                    let ahead = cross(ab, p - wall[k]);
                    ahead > 0.0 && ahead * ahead > margin * margin * ab.length_squared()
                };
                if segments.clone().all(in_front) {
                    return 0.0;
                }
                depth_behind(-signed_distance_to_segments_within(
                    wall,
                    segments,
                    p,
                    2.0 * band,
                ))
            })
            .fold(0.0, Real::max),
        None => walls
            .iter()
            .map(|wall| depth_behind(-signed_distance_to_polyline_within(wall, p, 2.0 * band)))
            .fold(0.0, Real::max),
    }
}

/// Slot of the fluid particle with the closest neighbour seen by the water (fluid,
/// wall or dummy, at full wall presence) within `radius` (m), and that distance;
/// `None` when no pair is closer than `radius`.
pub fn closest_fluid_pair(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    wall_presence: &[Real],
    radius: Real,
) -> Option<(usize, Real)> {
    let nearest = |i: usize| {
        let mut nearest = radius;
        if role[i] == FluidRole::Fluid {
            grid.for_each_neighbor(position, i, radius, |j, _, r| {
                // A re-deposited grain still growing into the bed is not yet a
                // wall: the water it displaces is moving aside.
                if role[j] != FluidRole::Ignored && wall_presence[j] == 1.0 {
                    nearest = nearest.min(r);
                }
            });
        }
        nearest
    };
    closest_pair(position.len(), radius, nearest)
}

/// [`closest_fluid_pair`] from the closest pair that the number-density pass found.
pub fn closest_measured_pair(nearest: Nearest, radius: Real) -> Option<(usize, Real)> {
    // The arithmetic of `closest_pair`: the margin is the same to the bit, whichever
    // measured it.
    let closeness = radius - nearest.distance.min(radius);
    (closeness > 0.0).then_some((nearest.slot, radius - closeness))
}

/// The slot whose `nearest(i)` (m, at most `radius`) is smallest, lowest slot on ties,
/// and that distance; `None` when none is closer than `radius`.
fn closest_pair(
    n: usize,
    radius: Real,
    nearest: impl Fn(usize) -> Real + Sync,
) -> Option<(usize, Real)> {
    arg_max(n, |i| radius - nearest(i))
        .filter(|&(_, closeness)| closeness > 0.0)
        .map(|(i, closeness)| (i, radius - closeness))
}

/// System, stability monitor: stops the run when a particle lies inside a wall
/// (`wall_penetration`) or two particles seen by the water cluster (`clustering`),
/// and records the margins for the metrics.
#[allow(
    clippy::too_many_arguments,
    reason = "a system names each resource it reads"
)]
pub fn check_particle_placement(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    mut candidates: Local<BandCandidates>,
    walls: Res<WallLines>,
    clock: Res<StepClock>,
    limits: Res<StabilityLimits>,
    mut margins: ResMut<PlacementMargins>,
    mut instability: ResMut<Instability>,
) {
    if instability.0.is_some() {
        return;
    }
    // The cost is the cell scan, whatever the radius: search out to l0 so that the
    // metrics show the margin.
    let radius = limits
        .spacing
        .max(limits.min_pair_distance)
        .min(neighbors.grid.max_radius());
    let cluster = if let Some(nearest) = particles.nearest_neighbor {
        // The number-density pass of this step measured every fluid particle's
        // nearest neighbour (at r*, where the singular weight acts): no scan needed.
        closest_measured_pair(nearest, radius)
    } else {
        // No density pass this step (a scene without water pressure), or no water,
        // where the scan finds no pair either. Only this path needs the grid: the
        // staleness test is a pass over every particle, which the next step's
        // neighbour build makes anyway.
        refresh_neighbor_grid(&mut particles, &mut neighbors);
        closest_fluid_pair(
            &neighbors.grid,
            &particles.position,
            &particles.role,
            &particles.wall_presence,
            radius,
        )
    };
    let p = &*particles;
    // A particle set that changed since the grid's build has no candidates yet.
    let among = if neighbors.force_rebuild {
        None
    } else {
        candidates.at(&neighbors.grid, &p.position, &walls.band)
    };
    let penetration = match among {
        Some(slots) => {
            deepest_wall_penetration_among(slots, &p.position, &p.phase, &walls.lines, &walls.band)
        }
        None => deepest_wall_penetration(
            &p.position,
            &p.phase,
            &walls.lines,
            limits.wall_thickness,
            Some(&walls.band),
        ),
    };
    *margins = PlacementMargins {
        max_wall_penetration: penetration.map_or(0.0, |(_, d)| d),
        min_pair_distance: cluster.map_or(radius, |(_, r)| r),
    };
    let l0 = limits.spacing;
    let failed = match (penetration, cluster) {
        (Some((i, depth)), _) if depth > limits.max_wall_penetration => Some((
            i,
            "wall_penetration",
            format!(
                "{:.3} l0 behind a wall line (limit {:.3} l0)",
                depth / l0,
                limits.max_wall_penetration / l0
            ),
        )),
        (_, Some((i, r))) if r < limits.min_pair_distance => Some((
            i,
            "clustering",
            format!(
                "a neighbour at {:.4} l0 (limit {:.4} l0)",
                r / l0,
                limits.min_pair_distance / l0
            ),
        )),
        _ => None,
    };
    if let Some((i, criterion, detail)) = failed {
        instability.0 = Some(diagnose(p, &clock, i, criterion, detail));
    }
}

/// The diagnosis of particle slot `i` at the end of the current step.
pub fn diagnose(
    particles: &ParticleBuffers,
    clock: &StepClock,
    i: usize,
    criterion: &str,
    detail: String,
) -> Diagnosis {
    let x = particles.position[i];
    Diagnosis {
        criterion: criterion.into(),
        step: clock.step + 1,
        time_s: clock.time_s + clock.dt_s,
        particle_id: particles.id[i],
        phase: particles.phase[i],
        position_m: [x.x, x.y],
        detail,
    }
}

/// System, stability monitor: stops the run at the fastest particle when it breaks the
/// particle Courant bound or runs away (only fluid and grains move).
pub fn check_speed_bounds(
    particles: Res<ParticleBuffers>,
    clock: Res<StepClock>,
    limits: Res<StabilityLimits>,
    mut instability: ResMut<Instability>,
) {
    if instability.0.is_some() {
        return;
    }
    let speed2 = |i: usize| match particles.phase[i] {
        Phase::Fluid | Phase::Solid => particles.velocity[i].length_squared(),
        Phase::Wall | Phase::DummyWall => 0.0,
    };
    // Nothing is too fast at almost every step: a test of every particle against the
    // smaller bound first, which vectorises where the search for the fastest does
    // not; the search only when it fails. Just under the bound, so that its rounding
    // can only send a particle to the search, never spare one the criteria. (A NaN
    // speed never gets here: the finiteness check runs first and stops the run.)
    let bound = limits
        .max_speed
        .min(limits.max_particle_courant * limits.spacing / clock.dt_s);
    let screen = bound * bound * (1.0 - 1e-9);
    if !crate::parallel::any_particle(particles.len(), |i| speed2(i) > screen) {
        return;
    }
    let Some((i, s2)) = crate::parallel::arg_max(particles.len(), speed2) else {
        return;
    };
    let speed = s2.sqrt();
    let courant = speed * clock.dt_s / limits.spacing;
    let criterion = if speed > limits.max_speed {
        Some((
            "runaway_speed",
            format!("speed {speed:.4e} m/s exceeds {} m/s", limits.max_speed),
        ))
    } else if courant > limits.max_particle_courant {
        Some((
            "courant_bound",
            format!(
                "particle Courant number |u|·dt/l0 = {courant:.3} exceeds {}",
                limits.max_particle_courant
            ),
        ))
    } else {
        None
    };
    if let Some((criterion, detail)) = criterion {
        instability.0 = Some(diagnose(&particles, &clock, i, criterion, detail));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emps::number_density::number_density;
    use crate::geometry::signed_distance_to_polyline;
    use crate::kernels::NumberDensityWeight;

    #[test]
    fn clustering_from_the_density_pass_matches_the_dedicated_scan() {
        let (l0, radius) = (0.01, 0.012);
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as Real / (1u64 << 53) as Real
        };
        let cloud: Vec<Vector> = (0..2500)
            .map(|_| Vector::new(next(), next()) * 0.5)
            .collect();
        let weight = NumberDensityWeight { re: 2.1 * l0 };
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.5), weight.re, 0.3 * l0);
        let order = grid.build(&cloud).to_vec();
        let position: Vec<Vector> = order.iter().map(|&k| cloud[k as usize]).collect();
        let roles = [
            FluidRole::Fluid,
            FluidRole::Fluid,
            FluidRole::Wall,
            FluidRole::Dummy,
            FluidRole::Ignored,
        ];
        let role: Vec<FluidRole> = (0..position.len()).map(|i| roles[i % 5]).collect();
        let presence: Vec<Real> = (0..position.len())
            .map(|i| if i % 7 == 0 { 0.5 } else { 1.0 })
            .collect();
        let mut n = vec![0.0; position.len()];
        let nearest = number_density(
            &grid,
            &position,
            &role,
            &vec![Phase::Fluid; position.len()],
            1.0,
            &presence,
            weight,
            None,
            &mut n,
        );
        let scanned = closest_fluid_pair(&grid, &position, &role, &presence, radius);
        let measured = closest_measured_pair(nearest.expect("fluid in the cloud"), radius);
        assert!(scanned.is_some());
        assert_eq!(measured, scanned);
    }

    /// A weir-like polyline: floor, step down, slope, floor.
    fn weir_like_wall() -> Vec<Vector> {
        vec![
            Vector::new(0.0, 0.1),
            Vector::new(0.3, 0.1),
            Vector::new(0.3, 0.0),
            Vector::new(0.5, 0.04),
            Vector::new(1.0, 0.04),
        ]
    }

    /// 48 000 points over and around [`weir_like_wall`].
    fn points_around_the_weir() -> impl Iterator<Item = Vector> {
        (0..400).flat_map(|i| {
            (0..120).map(move |j| Vector::new(-0.1 + i as Real * 0.003, -0.1 + j as Real * 0.0035))
        })
    }

    #[test]
    fn wall_band_holds_every_point_within_the_band_of_a_wall() {
        let wall = weir_like_wall();
        let band = 0.02;
        let mask = WallBand::new(std::slice::from_ref(&wall), band, 0.0);
        let (mut inside, mut skipped) = (0, 0);
        for p in points_around_the_weir() {
            let d = signed_distance_to_polyline(&wall, p).abs();
            if d <= band {
                inside += 1;
                assert!(mask.may_contain(p), "{p:?} at {d} m from the wall");
            } else if !mask.may_contain(p) {
                skipped += 1;
            }
        }
        assert!(inside > 1000, "the sample crosses the band");
        // The mask must also spare most of the open water, or it saves nothing.
        assert!(skipped > 20_000, "only {skipped} points skipped");
        // Nothing far from every wall, or not finite, can be behind one.
        assert!(!mask.may_contain(Vector::new(Real::NAN, 0.0)));
        assert!(!mask.may_contain(Vector::new(5.0, 5.0)));
    }

    /// With the band's segments, every particle's depth behind the walls is the one
    /// from every segment of every line, to the bit; and the segments are few.
    #[test]
    fn wall_band_segments_give_the_depths_of_every_segment() {
        // With a kink of two short segments.
        let mut floor = weir_like_wall();
        floor.splice(4..4, [Vector::new(0.7, 0.04), Vector::new(0.71, 0.041)]);
        // A second line: a block standing on the floor.
        let block = vec![
            Vector::new(0.8, 0.04),
            Vector::new(0.8, 0.08),
            Vector::new(0.85, 0.08),
            Vector::new(0.85, 0.04),
        ];
        let walls = vec![floor, block];
        let band = 0.02;
        let mask = WallBand::new(&walls, band, 0.0);
        let (mut behind, mut segments, mut near) = (0, 0, 0);
        for point in points_around_the_weir() {
            let (p, phase) = ([point], [Phase::Fluid]);
            let indexed = deepest_wall_penetration(&p, &phase, &walls, band, Some(&mask));
            let full = deepest_wall_penetration(&p, &phase, &walls, band, None);
            assert_eq!(indexed, full, "{point:?}");
            behind += usize::from(full.is_some());
            let s = mask.segments_near(point);
            if !s.is_empty() {
                segments += s.len();
                near += 1;
            }
        }
        assert!(behind > 1000, "points behind a wall: {behind}");
        assert!(
            segments < 3 * near,
            "{segments} segments for {near} points near a wall, of 9"
        );
    }

    /// After any moves of at most the band's travel since the grid's build, every
    /// particle behind a wall within the band is a candidate, so the deepest among
    /// them is the deepest of all, to the bit; a particle that moved farther sends the
    /// check back to every particle, and a new build chooses anew.
    #[test]
    fn band_candidates_hold_every_particle_that_can_be_behind_a_wall() {
        let walls = vec![weir_like_wall()];
        let (band, travel) = (0.02, 0.004);
        let near_walls = WallBand::new(&walls, band, travel);
        let cloud: Vec<Vector> = points_around_the_weir().collect();
        let (lo, hi) = crate::geometry::bounding_box(&cloud);
        let mut grid = CellGrid::new(lo, hi, 0.01, 0.003);
        let order = grid.build(&cloud).to_vec();
        let built: Vec<Vector> = order.iter().map(|&k| cloud[k as usize]).collect();
        let phase = vec![Phase::Fluid; built.len()];
        let mut candidates = BandCandidates::default();
        // Every particle moved by the full travel, in a direction of its own.
        let moved: Vec<Vector> = built
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let angle = i as Real * 2.399_963;
                x + Vector::new(angle.cos(), angle.sin()) * travel * 0.999
            })
            .collect();
        let slots = candidates
            .at(&grid, &moved, &near_walls)
            .expect("no particle moved farther than the travel")
            .to_vec();
        assert!(
            slots.len() < built.len() / 4,
            "{} candidates of {}",
            slots.len(),
            built.len()
        );
        let mut behind = 0;
        for (i, &x) in moved.iter().enumerate() {
            if deepest_wall_penetration(&[x], &[Phase::Fluid], &walls, band, None).is_some() {
                behind += 1;
                assert!(
                    slots.binary_search(&(i as u32)).is_ok(),
                    "{x:?} is no candidate"
                );
            }
        }
        assert!(behind > 1000, "particles behind the wall: {behind}");
        let full = deepest_wall_penetration(&moved, &phase, &walls, band, Some(&near_walls));
        let among = deepest_wall_penetration_among(&slots, &moved, &phase, &walls, &near_walls);
        assert!(full.is_some());
        assert_eq!(among, full);
        // One particle too far: no candidates.
        let mut strayed = moved.clone();
        strayed[17] += Vector::new(0.0, 2.0 * travel);
        assert!(candidates.at(&grid, &strayed, &near_walls).is_none());
        // A new build: the candidates follow its order.
        let order = grid.build(&moved).to_vec();
        let rebuilt: Vec<Vector> = order.iter().map(|&k| moved[k as usize]).collect();
        let slots = candidates.at(&grid, &rebuilt, &near_walls).unwrap();
        assert!(
            slots
                .iter()
                .all(|&i| near_walls.may_reach(rebuilt[i as usize]))
        );
        // Where most particles are candidates, the check measures every one instead.
        let everywhere = WallBand::new(&walls, band, 1.0);
        assert!(
            BandCandidates::default()
                .at(&grid, &rebuilt, &everywhere)
                .is_none()
        );
    }

    /// The fastest particle breaks a bound only past it: at the bound itself the run
    /// goes on, a relative 1e-12 past it stops at that particle, whichever bound is
    /// the smaller; walls never count.
    #[test]
    fn the_speed_bounds_stop_the_fastest_particle_just_past_either_bound() {
        use bevy_ecs::system::RunSystemOnce;
        let check = |max_speed: Real, speeds: &[(Phase, Real)]| {
            let mut world = World::new();
            let mut p = ParticleBuffers::default();
            p.resize(speeds.len());
            for (i, &(phase, speed)) in speeds.iter().enumerate() {
                p.phase[i] = phase;
                p.id[i] = i as u32;
                p.velocity[i] = Vector::new(0.6, -0.8) * speed;
            }
            world.insert_resource(p);
            world.insert_resource(StepClock {
                step: 0,
                time_s: 0.0,
                dt_s: 1e-4,
            });
            // Courant 0.2 at l0 = 1 mm, dt = 0.1 ms: 2 m/s.
            world.insert_resource(StabilityLimits {
                max_particle_courant: 0.2,
                max_speed,
                spacing: 1e-3,
                max_wall_penetration: 0.0,
                wall_thickness: 0.0,
                min_pair_distance: 0.0,
            });
            world.insert_resource(Instability::default());
            world.run_system_once(check_speed_bounds).unwrap();
            let found = world.resource::<Instability>().0.clone();
            found.map(|d| (d.criterion, d.particle_id))
        };
        let courant_speed = 0.2 * 1e-3 / 1e-4;
        let just_past = |bound: Real| bound * (1.0 + 1e-12);
        for (max_speed, bound, criterion) in [
            (10.0, courant_speed, "courant_bound"),
            (1.5, 1.5, "runaway_speed"),
        ] {
            let mut speeds = vec![(Phase::Fluid, 0.1 * bound); 3000];
            speeds[1200] = (Phase::Solid, 0.999 * bound);
            speeds[2100] = (Phase::Wall, 100.0);
            speeds[2900] = (Phase::Fluid, bound);
            assert_eq!(check(max_speed, &speeds), None, "{criterion} at the bound");
            speeds[2900].1 = just_past(bound);
            assert_eq!(
                check(max_speed, &speeds),
                Some((criterion.to_string(), 2900)),
                "{criterion} just past the bound"
            );
        }
    }
}
