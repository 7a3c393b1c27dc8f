//! The cell grid: cells of side `(re_max + skin) / CELLS_PER_REACH`, built by a stable
//! counting sort, with the skin each build chooses and the staleness test that says
//! when to rebuild.

use std::sync::atomic::{AtomicU64, Ordering};

use super::verlet_lists::VerletLists;
use super::{BUILD_COST_IN_LARGEST_RADII, CELLS_PER_REACH};
use crate::parallel::any_particle;
use crate::real::{Real, Vector};

/// Uniform cell grid over a rectangular domain, rebuilt by counting sort.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CellGrid {
    pub(super) origin: Vector,
    pub(super) cell_size: Real,
    pub(super) max_radius: Real,
    /// The largest skin (m), which the cells fit.
    pub(super) skin: Real,
    /// The skin (m) of the last build's lists and of the staleness test, up to `skin`
    /// ([`Self::choose_skin`]).
    #[serde(default)]
    pub(super) list_skin: Real,
    pub(super) cells_x: usize,
    pub(super) cells_y: usize,
    /// `cell_start[c]..cell_start[c + 1]` are the (sorted) particles of cell `c`.
    pub(super) cell_start: Vec<u32>,
    /// Positions at build time (sorted order), for the staleness test. Single
    /// precision: its rounding (1e-7 m in a domain of metres) is a ten-thousandth of a
    /// skin of 0.3 l0 at l0 = 1 mm, and it saves 8 bytes per particle.
    pub(super) built_at: Vec<glam::Vec2>,
    /// Sort permutation of the last build: sorted slot `k` held old slot `order[k]`.
    pub(super) order: Vec<u32>,
    /// Names the last build ([`Self::build_id`]); fresh for a grid read back.
    #[serde(skip, default = "fresh_build_id")]
    pub(super) build_id: u64,
    /// Verlet lists ([`Self::build_lists`]). Void until built for the current order
    /// (and after a checkpoint is read back): queries then scan the cells.
    #[serde(skip)]
    pub(super) lists: VerletLists,
    /// Radius (m) of the inner lists, 0 for none ([`Self::with_inner_radius`]).
    pub(super) inner_radius: Real,
    /// Radius (m) of the contact lists, 0 for none ([`Self::with_contact_radius`]).
    pub(super) contact_radius: Real,
    /// Periodicity along x ([`Self::with_periodic_x`]), `None` for a bounded grid.
    #[serde(default)]
    pub(super) periodic: Option<PeriodicX>,
}

/// Periodicity along x: the domain `[min, min + length)` repeats itself, so that a
/// particle near one end sees those near the other across the seam, at the nearest of
/// their images.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PeriodicX {
    /// Upstream end of the period (m).
    pub min: Real,
    /// Length of the period (m).
    pub length: Real,
}

impl PeriodicX {
    /// The nearest image of an offset `x_j − x_i` whose x lies within one and a half
    /// periods (the positions of a grid lie within its period, give or take the skin):
    /// the minimum-image convention. Branch-free: it runs for every pair of a query.
    #[inline(always)]
    pub fn nearest_image(&self, offset: Vector) -> Vector {
        let half = 0.5 * self.length;
        let shift = Real::from(u8::from(offset.x > half)) - Real::from(u8::from(offset.x < -half));
        Vector::new(offset.x - shift * self.length, offset.y)
    }

    /// `p` moved by whole periods into `[min, min + length)`.
    #[inline]
    pub fn wrap(&self, p: Vector) -> Vector {
        let x = self.min + (p.x - self.min).rem_euclid(self.length);
        // `rem_euclid` may round up to the period itself for a tiny negative remainder.
        let x = if x >= self.min + self.length {
            self.min
        } else {
            x
        };
        Vector::new(x, p.y)
    }
}

impl CellGrid {
    /// A grid covering `[min, max]` (m) whose cells fit neighbour queries up to
    /// `max_radius` (m) while particles move less than `skin / 2` (m).
    pub fn new(min: Vector, max: Vector, max_radius: Real, skin: Real) -> Self {
        assert!(
            max_radius > 0.0 && skin >= 0.0,
            "radius and skin must be positive"
        );
        let cell_size = (max_radius + skin) / CELLS_PER_REACH as Real;
        let extent = (max - min).max(Vector::splat(cell_size));
        let cells_x = (extent.x / cell_size).ceil().max(1.0) as usize;
        let cells_y = (extent.y / cell_size).ceil().max(1.0) as usize;
        Self {
            origin: min,
            cell_size,
            max_radius,
            skin,
            list_skin: skin,
            cells_x,
            cells_y,
            cell_start: vec![0; cells_x * cells_y + 1],
            built_at: Vec::new(),
            order: Vec::new(),
            build_id: fresh_build_id(),
            lists: VerletLists::default(),
            inner_radius: 0.0,
            contact_radius: 0.0,
            periodic: None,
        }
    }

    /// Makes the grid periodic along x with period `[min, min + length)` (m): its
    /// columns span exactly the period (the last may be narrower than a cell), every
    /// query finds the neighbours across the seam at their nearest image, and a build
    /// sorts a position by its image in the period.
    ///
    /// # Panics
    /// If the period is shorter than three query reaches (`re_max + skin`): a query
    /// disc would then meet its own image.
    pub fn with_periodic_x(mut self, min: Real, length: Real) -> Self {
        assert!(
            length >= Self::shortest_period(self.max_radius, self.skin),
            "a period of {length} m is shorter than three query reaches"
        );
        self.origin.x = min;
        self.cells_x = (length / self.cell_size).ceil().max(1.0) as usize;
        self.cell_start = vec![0; self.cells_x * self.cells_y + 1];
        self.periodic = Some(PeriodicX { min, length });
        self.lists.clear();
        self
    }

    /// The shortest period (m) that a grid of `max_radius` and `skin` takes (three
    /// query reaches: the two ends of a disc's reach, a cell apart at least, never
    /// meet in one row of cells).
    pub fn shortest_period(max_radius: Real, skin: Real) -> Real {
        3.0 * (max_radius + skin)
    }

    /// The grid's periodicity along x, if it has one.
    pub fn periodic_x(&self) -> Option<PeriodicX> {
        self.periodic
    }

    /// Also keeps inner lists at `radius` (m, below the largest) plus the skin, which
    /// queries up to `radius` read instead of the full lists: at the density and
    /// gradient radius of 2.1 l0 (skin 0.3 l0) they hold half the entries of the
    /// Laplacian's 3.4 l0, and every entry of a list costs a load and a distance,
    /// whether it is kept or not. They cost 1 byte per entry, a position in the full
    /// list. (A bit per entry of the full lists that marks the inner ones instead
    /// saved 24 bytes per particle more but cost 5–7 % more time per step, in finding
    /// the marked entries.)
    pub fn with_inner_radius(mut self, radius: Real) -> Self {
        self.inner_radius = if radius < self.max_radius {
            radius
        } else {
            0.0
        };
        // Lists built before have no inner tier.
        self.lists.clear();
        self
    }

    /// Also keeps contact lists at `radius` (m, below the inner radius, or the largest
    /// where there is none) plus the skin, for the particles that a build names
    /// ([`Self::build_lists`]): grains, whose contacts reach one diameter where their
    /// inner lists reach 2.4 l0. A packed grain touches six of the twenty-odd grains
    /// of its inner list, and every entry costs a load and a distance: the contact
    /// search of a sand pile was two thirds list entries. They cost 1 byte per entry,
    /// a position in the full list, and a 16-bit start per particle. The full lists
    /// of those particles end at the inner radius, and their inner lists are their
    /// full ones ([`Self::build_lists_with_contacts`]).
    pub fn with_contact_radius(mut self, radius: Real) -> Self {
        self.contact_radius = if radius > 0.0 && radius < self.contact_list_reach() {
            radius
        } else {
            0.0
        };
        // Lists built before have no contact tier.
        self.lists.clear();
        self
    }

    /// Radius (m) up to which the full list of a particle with contact lists holds
    /// its neighbours: the inner radius, or the largest where there is none.
    #[inline]
    pub(super) fn contact_list_reach(&self) -> Real {
        if self.inner_radius > 0.0 {
            self.inner_radius
        } else {
            self.max_radius
        }
    }

    /// Side of a cell (m).
    pub fn cell_size(&self) -> Real {
        self.cell_size
    }

    /// Largest query radius (m) the grid answers exactly.
    pub fn max_radius(&self) -> Real {
        self.max_radius
    }

    /// Number of particles at the last build.
    pub fn len(&self) -> usize {
        self.built_at.len()
    }

    /// Whether the last build had no particle.
    pub fn is_empty(&self) -> bool {
        self.built_at.is_empty()
    }

    /// Index of the cell that holds `p` (clamped to the grid).
    #[inline]
    pub(super) fn cell_of(&self, p: Vector) -> usize {
        let (cx, cy) = self.cell_coords(p);
        cy * self.cells_x + cx
    }

    #[inline]
    pub(super) fn cell_coords(&self, p: Vector) -> (usize, usize) {
        let mut rel = (p - self.origin) / self.cell_size;
        if let Some(period) = self.periodic {
            rel.x = self.wrapped_column_coordinate(rel.x, period);
        }
        // `as usize` truncates (the floor, for the non-negative) and saturates NaN and
        // negatives to 0; the min clamps the far side.
        let cx = (rel.x as usize).min(self.cells_x - 1);
        let cy = (rel.y as usize).min(self.cells_y - 1);
        (cx, cy)
    }

    /// A column coordinate (x in cells from the origin) of a periodic grid moved by
    /// whole periods into `[0, length / cell)`: positions lie within a period of it,
    /// give or take the skin, so one shift either way suffices.
    #[inline(always)]
    pub(super) fn wrapped_column_coordinate(&self, x: Real, period: PeriodicX) -> Real {
        let cells = period.length / self.cell_size;
        if x < 0.0 {
            x + cells
        } else if x >= cells {
            x - cells
        } else {
            x
        }
    }

    /// Sorts `positions` by cell and returns the permutation: sorted slot `k` is old
    /// slot `order[k]`. The caller must permute every per-particle buffer with it
    /// before querying. Stable: particles of one cell keep their relative order.
    pub fn build(&mut self, positions: &[Vector]) -> &[u32] {
        let n = positions.len();
        // The slots change: the lists of the previous order are void.
        self.lists.clear();
        let cells = self.cells_x * self.cells_y;
        // Each particle's cell is computed in both passes rather than stored: 4 bytes
        // per particle less, for a few multiplications per particle and build.
        let mut cell_start = std::mem::take(&mut self.cell_start);
        cell_start.clear();
        cell_start.resize(cells + 1, 0);
        for &p in positions {
            cell_start[self.cell_of(p) + 1] += 1;
        }
        self.cell_start = cell_start;
        for c in 0..cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.order.clear();
        self.order.resize(n, 0);
        self.build_id = fresh_build_id();
        self.built_at.clear();
        self.built_at.resize(n, glam::Vec2::ZERO);
        // `cell_start[k]` is cell k's fill cursor (no separate array: the grid has
        // several cells per particle), and ends at the start of cell k + 1 ...
        for (old, &p) in positions.iter().enumerate() {
            let k = self.cell_of(p);
            let slot = self.cell_start[k] as usize;
            self.cell_start[k] += 1;
            self.order[slot] = old as u32;
            self.built_at[slot] = positions[old].as_vec2();
        }
        // ... so one shift restores the starts.
        self.cell_start.copy_within(0..cells, 1);
        self.cell_start[0] = 0;
        &self.order
    }

    /// Sets the skin of the next build from `travel` (m), the farthest a particle
    /// moves in one step at the present speeds: `sqrt(2 λ travel)`, between a sixth of
    /// the largest skin and the largest.
    ///
    /// A skin `s` costs each step's pair passes about `P1 s` more than none, and brings
    /// a build every `s / (2 travel)` steps, each costing `B`: the sum
    /// `P1 s + 2 B travel / s` is least at `s = sqrt(2 λ travel)`, `λ = B / P1`.
    /// On the dam break (40 k, 2 threads) a build cost 1.5 steps, and the step took
    /// 10 % more at a skin of 0.3 l0 than at 0.05 l0 (`P1 ≈ 0.4 P / l0`): `λ ≈ 4 l0`,
    /// 1.3 times the Laplacian radius. In a flow at a particle Courant number of 0.01
    /// that gives 0.28 l0, a build every 14 steps (the dam break's flow: a build every
    /// 15); from rest, the smallest skin, whose pair passes were a tenth faster.
    pub fn choose_skin(&mut self, travel: Real) {
        let balance = (2.0 * BUILD_COST_IN_LARGEST_RADII * self.max_radius * travel).sqrt();
        // `max` then `min`: a NaN travel (a diverging run, which the state check
        // stops) takes the smallest skin, never a NaN one.
        self.list_skin = balance.max(self.skin / 6.0).min(self.skin);
    }

    /// The skin (m) of the last build ([`Self::choose_skin`]).
    pub fn list_skin(&self) -> Real {
        self.list_skin
    }

    /// Whether some particle moved more than half the last build's skin since the
    /// build (positions in sorted order), or the particle count changed.
    pub fn is_stale(&self, positions: &[Vector]) -> bool {
        positions.len() != self.built_at.len()
            || self.moved_farther_than(positions, 0.5 * self.list_skin)
    }

    /// Whether some particle lies farther than `distance` (m) from where the last
    /// build saw it (positions in sorted order, as many as at the build).
    pub fn moved_farther_than(&self, positions: &[Vector], distance: Real) -> bool {
        debug_assert_eq!(positions.len(), self.built_at.len());
        let limit = distance * distance;
        // Several stages ask at every step: in parallel (a yes or no does not depend on
        // the order of the test).
        any_particle(positions.len(), |i| {
            (positions[i] - self.built_at[i].as_dvec2()).length_squared() > limit
        })
    }

    /// Names the last build: two grids with the same id hold the same build-time
    /// positions ([`Self::positions_at_build`]) in the same order. A build takes an id
    /// that no grid of the process had; so does a grid read back from a checkpoint.
    pub fn build_id(&self) -> u64 {
        self.build_id
    }

    /// The positions (m, single precision, sorted order) of the last build.
    pub fn positions_at_build(&self) -> &[glam::Vec2] {
        &self.built_at
    }
}

/// A build id that no grid of the process has had ([`CellGrid::build_id`]).
fn fresh_build_id() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}
