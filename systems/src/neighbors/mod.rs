//! Cell-linked neighbour search by counting sort.
//!
//! The domain is cut into square cells of side `h = (re_max + skin) / 2`. A build sorts
//! the particles by cell (a stable counting sort, O(N)), and the caller permutes its
//! buffers into that order, so that the particles of one cell — and of a whole row of
//! cells — lie contiguously in memory.
//!
//! The grid stays valid while no particle has moved more than `skin / 2` since the
//! build: a particle `j` closer than `re` to a point now lay closer than `re + skin / 2`
//! to it at the build. A query of radius `re` therefore scans, in each row of cells
//! that the disc of radius `re + skin / 2` touches, the contiguous run of cells that
//! the disc covers in that row. At the density radius (2.1 l0, skin 0.3 l0) that is
//! about 2.3 times the disc's area, where the 3 × 3 cells of the full reach were 6.5
//! times; smaller cells fit closer but cost more rows than they save (measured: a
//! third of the reach was slower than a half). [`CellGrid::is_stale`] tells when to
//! rebuild.
//!
//! The skin `skin` of the cells is the largest that the lists may take. Each build
//! chooses the skin of its lists, and of the staleness test, up to it
//! ([`CellGrid::choose_skin`]): wide enough that the next build is some steps away at
//! the particles' present speed, and no wider, since every entry within the skin costs
//! each pair pass a load and a distance.
//!
//! Cell coordinates are clamped to the grid, so particles outside the domain still
//! find their neighbours (clamping never separates two cells by more than one).
//!
//! After each build and re-sort, [`CellGrid::build_lists`] records for every particle
//! its Verlet list: the slots within `re_max + skin`, ascending, as 16-bit offsets
//! from its own, and, where the grid has an inner radius (the density and gradient
//! radius), its inner list within that radius plus the skin, as 8-bit positions in
//! the full list, and, where it has a contact radius, the grains' contact lists within
//! that radius plus the skin, positions in the full list too; a grain's full list then
//! ends at the inner radius, which no query of a grain in the step passes. Particle
//! queries read the shortest list that holds their radius instead of scanning the
//! cells, which was most of the cost of a pair pass.
//! Builds and queries do not branch on each candidate's distance: in a flow, which
//! candidates lie within a radius is random, and such a branch mispredicts often.
//! The lists of water and walls leave out the grains that the water ignores (every
//! query centred on them skips those); otherwise lists and the cell scan visit the
//! same neighbours in the same order, so results do not depend on which one answers.
//!
//! [`CellGrid::for_each_weighted_neighbor`] is the single neighbour-iteration primitive
//! of the engine: every model's pair loop goes through it, most by
//! [`CellGrid::for_each_neighbor`], which hands each visit the distance.
//!
//! | file | what it holds |
//! |---|---|
//! | `mod.rs` | the engine's [`NeighborGrid`] resource and its build system, the pair predicate, the O(N²) reference |
//! | `cell_grid.rs` | [`CellGrid`]: the cells, the counting-sort build, the skin and the staleness test |
//! | `verlet_lists.rs` | the lists' storage in blocks and their branch-free build |
//! | `queries.rs` | the neighbour-iteration primitive and the cell scan behind it |

use bevy_ecs::prelude::*;

use crate::clock::StepClock;
use crate::components::Phase;
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::{Real, Vector};

/// The engine's neighbour grid, in the order of [`ParticleBuffers`].
#[derive(Resource, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct NeighborGrid {
    /// The grid itself.
    pub grid: CellGrid,
    /// Set when the particle set changed: the next refresh rebuilds whatever the
    /// displacements.
    pub force_rebuild: bool,
    /// Number of builds so far (for profiles).
    pub builds: u64,
    /// Whether a build also records the Verlet lists ([`CellGrid::build_lists`]).
    #[serde(default = "lists_by_default")]
    pub lists: bool,
    /// Length of the current step (s), set by [`update_neighbor_grid`]: with the
    /// particles' speed, how far they travel per step, from which a build chooses its
    /// skin.
    #[serde(default)]
    pub step_s: Real,
}

fn lists_by_default() -> bool {
    true
}

impl NeighborGrid {
    /// Wraps a grid that has not been built yet.
    pub fn new(grid: CellGrid) -> Self {
        Self {
            grid,
            force_rebuild: true,
            builds: 0,
            lists: true,
            step_s: 0.0,
        }
    }

    /// With (`true`, the default) or without Verlet lists: the same results, lists are
    /// faster and cost memory.
    pub fn with_lists(mut self, lists: bool) -> Self {
        self.lists = lists;
        self
    }
}

/// Rebuilds the grid and re-sorts the buffers when some particle has moved more than
/// half the skin since the last build (or a rebuild was forced). Returns whether it
/// rebuilt. Any stage may call it; the buffers record the re-sort for the scatter.
pub fn refresh_neighbor_grid(
    particles: &mut ParticleBuffers,
    neighbors: &mut NeighborGrid,
) -> bool {
    if !neighbors.force_rebuild && !neighbors.grid.is_stale(&particles.position) {
        return false;
    }
    let speed =
        crate::parallel::arg_max(particles.len(), |i| particles.velocity[i].length_squared())
            .map_or(0.0, |(_, speed_squared)| speed_squared.sqrt());
    neighbors.grid.choose_skin(speed * neighbors.step_s);
    if let Some(period) = neighbors.grid.periodic_x() {
        // Across a periodic seam a particle takes its image in the period, at a build
        // only: between builds the staleness test compares unwrapped positions, and
        // the queries take the nearest image of every offset.
        use rayon::prelude::*;
        particles
            .position
            .par_chunks_mut(crate::parallel::SCAN_CHUNK)
            .for_each(|chunk| chunk.iter_mut().for_each(|p| *p = period.wrap(*p)));
    }
    let order = neighbors.grid.build(&particles.position);
    particles.permute(order);
    if neighbors.lists {
        let (phase, role) = (&particles.phase, &particles.role);
        // Every query centred on water or a wall skips the grains that the water
        // ignores (off the bed): their lists leave them out (in weir Case 2 they
        // were 16 of a water particle's 41 neighbours within the Laplacian radius).
        // A grain that the water comes to see again forces a rebuild (the gather).
        // Only grains search for contacts.
        neighbors.grid.build_lists_with_contacts(
            &particles.position,
            |i, j| phase[i] == Phase::Solid || role[j] != FluidRole::Ignored,
            |i| phase[i] == Phase::Solid,
        );
    }
    neighbors.force_rebuild = false;
    neighbors.builds += 1;
    true
}

/// System: the neighbour-build stage of the step.
pub fn update_neighbor_grid(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    clock: Res<StepClock>,
) {
    neighbors.step_s = clock.dt_s;
    refresh_neighbor_grid(&mut particles, &mut neighbors);
}

/// Pair predicate shared by the grid and the naive reference: strictly inside `radius`
/// (weights vanish at `re`, so a pair at exactly `re` is not a neighbour).
#[inline(always)]
pub fn is_within(offset: Vector, radius: Real) -> bool {
    offset.length_squared() < radius * radius
}

/// Cells per largest query reach (`re_max + skin`): more cells fit the scanned runs
/// closer to the query disc, at the cost of more rows to visit.
pub const CELLS_PER_REACH: usize = 2;

/// Rows that a scan spans: `2 CELLS_PER_REACH + 1` at the lists' reach of exactly
/// `CELLS_PER_REACH` cells, one more for its rounding.
const MAX_ROWS: usize = 2 * CELLS_PER_REACH + 2;

/// Runs of cells that a scan visits: one per row, two in a row that a periodic seam
/// cuts.
const MAX_RUNS: usize = 2 * MAX_ROWS;

/// `λ / re_max` of [`CellGrid::choose_skin`]: how much wider than the largest radius
/// the skin would have to grow for the step's pair passes to cost one build more.
const BUILD_COST_IN_LARGEST_RADII: Real = 1.3;

/// List entries per chunk of a query's passes ([`CellGrid::for_each_weighted_neighbor`]):
/// a power of two, so that the slot index's remainder is a mask (48 was a quarter
/// slower; 32, 2 %).
const VISIT_CHUNK: usize = 64;

/// O(N²) reference search: the neighbours of `i` strictly within `radius`, ascending.
pub fn naive_neighbors(positions: &[Vector], i: usize, radius: Real) -> Vec<usize> {
    (0..positions.len())
        .filter(|&j| j != i && is_within(positions[j] - positions[i], radius))
        .collect()
}

mod cell_grid;
mod queries;
mod verlet_lists;

pub use cell_grid::{CellGrid, PeriodicX};

#[cfg(test)]
mod tests;
