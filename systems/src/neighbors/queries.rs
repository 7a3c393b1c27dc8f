//! The neighbour-iteration primitive of every model: a particle's visits read from
//! its Verlet list in chunks, or from a scan of the cells its disc covers.

use std::mem::MaybeUninit;

use super::{CellGrid, MAX_RUNS, VISIT_CHUNK, is_within};
use crate::kernels::in_bulk;
use crate::real::{Real, Vector};

/// A query read from a particle's list.
pub(super) struct ListedQuery<'a> {
    pub(super) positions: &'a [Vector],
    pub(super) i: usize,
    pub(super) radius_squared: Real,
}

impl ListedQuery<'_> {
    /// The visits of [`CellGrid::for_each_weighted_neighbor`] from `entries`, each
    /// the offset `offset_of(entry)` of a slot from `i`.
    ///
    /// Three passes per chunk of the list: the squared distances, which store every
    /// entry and count the kept ones (no branch), then the kept ones' kernels, then
    /// their visits. In a flow, which entries lie within the radius is random, and a
    /// branch per entry mispredicted on many of them: in weir Case 2 the density and
    /// gradient passes took 20 % less this way. On a lattice the branch is predicted,
    /// and this costs a quarter more.
    ///
    /// `image` turns `x_j − x_i` into the offset of the nearest image of `j`: the
    /// identity in a bounded grid, the minimum image across a periodic seam.
    #[inline(always)]
    pub(super) fn visit<E: Copy>(
        &self,
        entries: &[E],
        offset_of: impl Fn(E) -> i16,
        among: impl Fn(usize) -> bool,
        kernel: impl Fn(&mut [Real]),
        image: impl Fn(Vector) -> Vector,
        mut visit: impl FnMut(usize, Vector, Real),
    ) {
        let (positions, i) = (self.positions, self.i);
        let xi = positions[i];
        // Uninitialised: zeroing 768 bytes at every query cost 3 % of the dam
        // break's step, and only the first `count` entries are ever read.
        let mut kept = [MaybeUninit::<u32>::uninit(); VISIT_CHUNK];
        let mut weight = [MaybeUninit::<Real>::uninit(); VISIT_CHUNK];
        for chunk in entries.chunks(VISIT_CHUNK) {
            let mut count = 0;
            let distance_squared = |entry: E| {
                // In 32 bits (slots are): decoded in 64, the entry cost the flow
                // 3–4 % (measured), its positions' loads no longer paired.
                let j = (i as u32).wrapping_add(offset_of(entry) as i32 as u32) as usize;
                debug_assert!(j < positions.len());
                // SAFETY: `j` is in bounds. The lists are only ever written by a build
                // (checkpoints do not hold them), which stores `j − i` only for slots
                // `j` whose position it has read (checked) among its `n`, and keeps a
                // block's lists only where every offset fits in 16 bits
                // (`offsets_fit`); `VerletLists::of` hands them out only to queries
                // over `n` positions. The bounds check was 5 % of the dam break's
                // instructions (callgrind).
                (
                    j,
                    image(unsafe { *positions.get_unchecked(j) } - xi).length_squared(),
                )
            };
            let mut store = |count: &mut usize, (j, distance_squared): (usize, Real)| {
                // SAFETY: `count` is at most the number of entries before this one in
                // the chunk, so below `VISIT_CHUNK`. The mask that spared the bounds
                // check took two instructions per entry.
                unsafe {
                    kept.get_unchecked_mut(*count).write(j as u32);
                    weight.get_unchecked_mut(*count).write(distance_squared);
                }
                *count += usize::from((distance_squared < self.radius_squared) & among(j));
            };
            // Four entries at a time: the loop's own count, test and jump were 3 of
            // the 20 instructions per entry, and unrolled by four the dam break's step
            // took 6 % fewer instructions than one by one (callgrind).
            let mut quads = chunk.chunks_exact(4);
            for quad in &mut quads {
                for entry in [0, 1, 2, 3].map(|k| distance_squared(quad[k])) {
                    store(&mut count, entry);
                }
            }
            for &entry in quads.remainder() {
                store(&mut count, distance_squared(entry));
            }
            // SAFETY: entry `count` is written before `count` grows past it, so
            // the first `count` entries of both arrays are initialised, and
            // `MaybeUninit<T>` has the layout of `T` (the casts are those of the
            // slices' `assume_init_ref`/`_mut`, stable only from Rust 1.93).
            let (kept, weight) = unsafe {
                (
                    &*(&kept[..count] as *const [MaybeUninit<u32>] as *const [u32]),
                    &mut *(&mut weight[..count] as *mut [MaybeUninit<Real>] as *mut [Real]),
                )
            };
            kernel(weight);
            for (&j, &w) in kept.iter().zip(weight.iter()) {
                // SAFETY: as above, `j` is one of the entries' slots.
                visit(
                    j as usize,
                    image(unsafe { *positions.get_unchecked(j as usize) } - xi),
                    w,
                );
            }
        }
    }
}

impl CellGrid {
    /// Calls `visit(j, x_j − x_i, |x_j − x_i|)` for every particle `j ≠ i` strictly
    /// within `radius` (m) of sorted particle `i`, in a fixed order (cell by cell,
    /// then by slot), so that any sum over neighbours is reproducible. From the lists,
    /// less what their builder left out ([`Self::build_lists`]).
    #[inline]
    pub fn for_each_neighbor(
        &self,
        positions: &[Vector],
        i: usize,
        radius: Real,
        visit: impl FnMut(usize, Vector, Real),
    ) {
        self.for_each_neighbor_among(positions, i, radius, |_| true, visit);
    }

    /// [`Self::for_each_neighbor`] over the slots `j` for which `among(j)` holds: a
    /// pass that wants one kind of particle (a grain's contacts, the water around a
    /// grain) pays a flag's load for each other, not a root and a visit. Where nearly
    /// every neighbour is kept, whether the filter pays depends on the pass, against
    /// the same test in its visits: 1.6 % of the dam break's step for the viscosity's
    /// (the released grains), 2 % more for the gradient's (the dummies).
    #[inline]
    pub fn for_each_neighbor_among(
        &self,
        positions: &[Vector],
        i: usize,
        radius: Real,
        among: impl Fn(usize) -> bool,
        mut visit: impl FnMut(usize, Vector, Real),
    ) {
        // The root of the squared distance is `|offset|` to the bit (`length` is that
        // root), computed in bulk.
        let roots = in_bulk(Real::sqrt);
        self.for_each_weighted_neighbor(positions, i, radius, among, roots, &mut visit);
    }

    /// [`Self::for_each_neighbor_among`] that hands each visit, instead of the
    /// distance, a pair's weight as a function of the squared distance:
    /// `visit(j, x_j − x_i, w)`, where `kernel` turns a block of squared distances
    /// into their weights in place. From the lists, the kernels of a chunk's kept
    /// entries are computed in one call, whose loop the compiler vectorises:
    /// the root and the division of each pair, in one divider, bound the water's
    /// passes where each followed the other pair by pair.
    ///
    /// In a periodic grid ([`Self::with_periodic_x`]) the offset is that of `j`'s
    /// nearest image, so that every model sees across the seam without knowing of it.
    #[inline]
    pub fn for_each_weighted_neighbor(
        &self,
        positions: &[Vector],
        i: usize,
        radius: Real,
        among: impl Fn(usize) -> bool,
        kernel: impl Fn(&mut [Real]),
        visit: impl FnMut(usize, Vector, Real),
    ) {
        // Two instances of the pass: a bounded grid pays nothing for the seam.
        match self.periodic {
            None => self.weighted_neighbors_of(positions, i, radius, among, kernel, |o| o, visit),
            Some(period) => self.weighted_neighbors_of(
                positions,
                i,
                radius,
                among,
                kernel,
                move |o| period.nearest_image(o),
                visit,
            ),
        }
    }

    /// [`Self::for_each_weighted_neighbor`] with the offsets' `image`.
    #[inline(always)]
    #[allow(
        clippy::too_many_arguments,
        reason = "a pair pass takes its slices one by one"
    )]
    fn weighted_neighbors_of(
        &self,
        positions: &[Vector],
        i: usize,
        radius: Real,
        among: impl Fn(usize) -> bool,
        kernel: impl Fn(&mut [Real]),
        image: impl Fn(Vector) -> Vector + Copy,
        mut visit: impl FnMut(usize, Vector, Real),
    ) {
        debug_assert!(radius <= self.max_radius() * (1.0 + 1e-12));
        let xi = positions[i];
        // Every path visits the same slots in the same (ascending) order.
        let inner = radius <= self.inner_radius;
        let n = positions.len();
        let entries = ListedQuery {
            positions,
            i,
            radius_squared: radius * radius,
        };
        let listed = self.lists.of(n, i).filter(|listed| {
            // A particle with contact lists (a grain) lists its neighbours only out to
            // the inner radius: a query that reaches farther scans the cells.
            listed.contact.is_none() || radius <= self.contact_list_reach()
        });
        if let Some(listed) = listed {
            let full = listed.full;
            let offset_at = |k: u8| {
                debug_assert!(usize::from(k) < full.len());
                // SAFETY: an inner or contact entry is the position of a kept entry in
                // the same particle's full list (`ListBlock::append`), so within it.
                // The check was 2 of the 25 instructions per entry of the density and
                // gradient passes.
                unsafe { *full.get_unchecked(usize::from(k)) }
            };
            match listed.contact {
                Some(contact) if radius <= self.contact_radius => {
                    entries.visit(contact, offset_at, among, kernel, image, visit);
                }
                None if inner => {
                    entries.visit(listed.inner, offset_at, among, kernel, image, visit);
                }
                // A grain's full list (it ends at the inner radius), or anyone's.
                _ => entries.visit(full, |offset| offset, among, kernel, image, visit),
            }
        } else {
            self.scan_disc(xi, radius, |j| {
                let offset = image(positions[j] - xi);
                if j != i && among(j) && is_within(offset, radius) {
                    let mut weight = [offset.length_squared()];
                    kernel(&mut weight);
                    visit(j, offset, weight[0]);
                }
            });
        }
    }

    /// Calls `visit(j, x_j − point, |x_j − point|)` for every particle strictly within
    /// `radius` (m) of an arbitrary `point` (probes, samplers).
    pub fn for_each_near_point(
        &self,
        positions: &[Vector],
        point: Vector,
        radius: Real,
        mut visit: impl FnMut(usize, Vector, Real),
    ) {
        debug_assert!(radius <= self.max_radius() * (1.0 + 1e-12));
        let image = |o: Vector| self.periodic.map_or(o, |period| period.nearest_image(o));
        self.scan_disc(point, radius, |j| {
            let offset = image(positions[j] - point);
            if is_within(offset, radius) {
                visit(j, offset, offset.length());
            }
        });
    }

    /// Visits, row by row, the slots of the cells that the disc of radius
    /// `radius + skin / 2` around `point` covers: one contiguous range per row (two
    /// where a periodic seam cuts the row). Cells on the grid's edge hold everything
    /// beyond it, so coordinates are clamped, never dropped (a NaN point scans the
    /// first cell and finds nothing).
    #[inline(always)]
    pub(super) fn scan_disc(&self, point: Vector, radius: Real, mut visit: impl FnMut(usize)) {
        let (runs, count) = self.disc_runs(point, radius);
        for &(start, end) in &runs[..count] {
            for j in start as usize..end as usize {
                visit(j);
            }
        }
    }

    /// The slot ranges of [`Self::scan_disc`], row by row, ascending within a row:
    /// the first `count` of them.
    #[inline(always)]
    pub(super) fn disc_runs(&self, point: Vector, radius: Real) -> ([(u32, u32); MAX_RUNS], usize) {
        let reach = radius + 0.5 * self.list_skin;
        let mut rel = (point - self.origin) / self.cell_size;
        if let Some(period) = self.periodic {
            rel.x = self.wrapped_column_coordinate(rel.x, period);
        }
        let reach_cells = reach / self.cell_size;
        // `as usize` truncates, which is the floor for the non-negative, and saturates
        // negatives and NaN to 0, which is the clamp (no libm `floor` call).
        let column = |x: Real| (x as usize).min(self.cells_x - 1);
        let row_of = |y: Real| (y as usize).min(self.cells_y - 1);
        let home = row_of(rel.y);
        let (first_row, last_row) = (row_of(rel.y - reach_cells), row_of(rel.y + reach_cells));
        // Every row's range first, then the visits: the ranges' computations (a root
        // and two dependent loads each) then overlap, instead of each waiting for the
        // previous row's visits to end in a mispredicted loop exit (measured: a
        // quarter of a density pass).
        let mut runs = [(0u32, 0u32); MAX_RUNS];
        let rows = last_row - first_row + 1;
        debug_assert!(
            2 * rows <= MAX_RUNS,
            "a query reaches past the grid's largest radius"
        );
        let rows = rows.min(MAX_RUNS / 2);
        let mut count = 0;
        for k in 0..rows {
            let row = first_row + k;
            // Distance (in cells) from the point to the row's band; the home row also
            // holds whatever lies beyond the grid's edge, hence zero.
            let gap = match row.cmp(&home) {
                std::cmp::Ordering::Less => rel.y - (row + 1) as Real,
                std::cmp::Ordering::Equal => 0.0,
                std::cmp::Ordering::Greater => row as Real - rel.y,
            };
            let half_width = (reach_cells * reach_cells - gap * gap).max(0.0).sqrt();
            let base = row * self.cells_x;
            let span = |first: usize, last: usize| {
                (
                    self.cell_start[base + first],
                    self.cell_start[base + last + 1],
                )
            };
            let (low, high) = (rel.x - half_width, rel.x + half_width);
            match self.periodic {
                // A seam cuts the row: the run from the first column, then the one to
                // the last, slots ascending (the period is three reaches at least, so
                // the two never meet).
                Some(period) if low < 0.0 || high >= period.length / self.cell_size => {
                    let cells = period.length / self.cell_size;
                    let (end, start) = if low < 0.0 {
                        (high, low + cells)
                    } else {
                        (high - cells, low)
                    };
                    runs[count] = span(0, column(end));
                    runs[count + 1] = span(column(start), self.cells_x - 1);
                    count += 2;
                }
                _ => {
                    runs[count] = span(column(low), column(high));
                    count += 1;
                }
            }
        }
        (runs, count)
    }
}
