//! Placement checks: particles behind a wall line, and pairs seen by the water that
//! come too close; the wall band confines both to where they can fail.

use bevy_ecs::prelude::*;

use super::{Instability, StabilityLimits, diagnose};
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
