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

use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicU64, Ordering};

use bevy_ecs::prelude::*;

use rayon::prelude::*;

use crate::clock::StepClock;
use crate::components::Phase;
use crate::kernels::in_bulk;
use crate::parallel::any_particle;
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

/// `λ / re_max` of [`CellGrid::choose_skin`]: how much wider than the largest radius
/// the skin would have to grow for the step's pair passes to cost one build more.
const BUILD_COST_IN_LARGEST_RADII: Real = 1.3;

/// List entries per chunk of a query's passes ([`CellGrid::for_each_weighted_neighbor`]):
/// a power of two, so that the slot index's remainder is a mask (48 was a quarter
/// slower; 32, 2 %).
const VISIT_CHUNK: usize = 64;

/// Uniform cell grid over a rectangular domain, rebuilt by counting sort.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CellGrid {
    origin: Vector,
    cell_size: Real,
    max_radius: Real,
    /// The largest skin (m), which the cells fit.
    skin: Real,
    /// The skin (m) of the last build's lists and of the staleness test, up to `skin`
    /// ([`Self::choose_skin`]).
    #[serde(default)]
    list_skin: Real,
    cells_x: usize,
    cells_y: usize,
    /// `cell_start[c]..cell_start[c + 1]` are the (sorted) particles of cell `c`.
    cell_start: Vec<u32>,
    /// Positions at build time (sorted order), for the staleness test. Single
    /// precision: its rounding (1e-7 m in a domain of metres) is a ten-thousandth of a
    /// skin of 0.3 l0 at l0 = 1 mm, and it saves 8 bytes per particle.
    built_at: Vec<glam::Vec2>,
    /// Sort permutation of the last build: sorted slot `k` held old slot `order[k]`.
    order: Vec<u32>,
    /// Names the last build ([`Self::build_id`]); fresh for a grid read back.
    #[serde(skip, default = "fresh_build_id")]
    build_id: u64,
    /// Verlet lists ([`Self::build_lists`]). Void until built for the current order
    /// (and after a checkpoint is read back): queries then scan the cells.
    #[serde(skip)]
    lists: VerletLists,
    /// Radius (m) of the inner lists, 0 for none ([`Self::with_inner_radius`]).
    inner_radius: Real,
    /// Radius (m) of the contact lists, 0 for none ([`Self::with_contact_radius`]).
    contact_radius: Real,
}

/// Particles per block of the Verlet lists, each block a task of the build (a power of
/// two, so that a shift finds the block): long enough that the blocks' own vectors
/// and their trimmed slack stay a few bytes per particle.
const LIST_BLOCK: usize = 512;
const _: () = assert!(LIST_BLOCK.is_power_of_two());

/// Verlet lists of every particle, in blocks of [`LIST_BLOCK`] consecutive slots that
/// each own their storage: one task fills a block in a single scan, with no count
/// pass and no copy, and keeps its allocations from build to build.
#[derive(Clone, Debug, Default)]
struct VerletLists {
    /// Particles the lists were built for; `None`: void.
    particles: Option<usize>,
    blocks: Vec<ListBlock>,
}

/// The lists of one block: particle `k` of the block, in slot `i`, lists the slots
/// `i + offset` for the offsets in `full[full_start[k]..full_start[k + 1]]`, within
/// the lists' radius, ascending; `inner[inner_start[k]..inner_start[k + 1]]` are the
/// positions in that full list of the slots within the inner radius, ascending. The
/// vectors run on past the last particle's end: scratch of the branch-free build.
///
/// An offset takes 2 bytes where a slot took 4: 108 bytes per particle less at 40 k,
/// for no measurable time (decoding is one add per entry). An inner entry takes 1
/// byte where its own offset took 2: 19 bytes per particle less at 40 k, for 1–2 %
/// more time per step (the offset is one more load, from the full list). Where some
/// offset does not fit in 16 bits (neighbours more than 32 767 slots apart, in rows
/// of cells that hold more than about 16 000 particles), or some full list is longer
/// than the 256 positions that an inner entry can name, or the block's lists are
/// longer than its 16-bit starts can name (128 entries per particle, against about 36
/// in a flow), the block keeps no lists, and its particles' queries scan the cells,
/// with the same results.
///
/// With a contact radius, `contact[contact_start[k]..contact_start[k + 1]]` are the
/// positions in the full list of the slots within that radius plus the skin, for the
/// particles that have contact lists (bit `k` of `has_contact`), empty for the others.
#[derive(Clone, Debug, Default)]
struct ListBlock {
    full_start: Vec<u16>,
    full: Vec<i16>,
    inner_start: Vec<u16>,
    inner: Vec<u8>,
    contact_start: Vec<u16>,
    contact: Vec<u8>,
    has_contact: [u64; LIST_BLOCK / 64],
    offsets_fit: bool,
}

/// A particle's lists: its full list of offsets, and its inner list as positions in
/// the full one; or, for a particle with contact lists, its full list within the
/// inner radius and its contact list, positions in the full one.
#[derive(Clone, Copy)]
struct Listed<'a> {
    full: &'a [i16],
    inner: &'a [u8],
    contact: Option<&'a [u8]>,
}

impl VerletLists {
    /// The block of particle `i` of `n`, if the lists hold it.
    #[inline(always)]
    fn block_of(&self, n: usize, i: usize) -> Option<&ListBlock> {
        if self.particles != Some(n) {
            return None;
        }
        let block = &self.blocks[i / LIST_BLOCK];
        block.offsets_fit.then_some(block)
    }

    /// The lists of particle `i` of `n`, if the lists hold it (the inner one is empty
    /// where the grid has no inner radius, and for a particle with contact lists).
    #[inline(always)]
    fn of(&self, n: usize, i: usize) -> Option<Listed<'_>> {
        let block = self.block_of(n, i)?;
        let k = i % LIST_BLOCK;
        let (fs, is) = (&block.full_start, &block.inner_start);
        let contact = (block.has_contact[k / 64] & (1 << (k % 64)) != 0).then(|| {
            let cs = &block.contact_start;
            &block.contact[cs[k] as usize..cs[k + 1] as usize]
        });
        Some(Listed {
            full: &block.full[fs[k] as usize..fs[k + 1] as usize],
            inner: &block.inner[is[k] as usize..is[k + 1] as usize],
            contact,
        })
    }

    fn clear(&mut self) {
        self.particles = None;
    }
}

/// A query read from a particle's list.
struct ListedQuery<'a> {
    positions: &'a [Vector],
    i: usize,
    radius_squared: Real,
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
    #[inline(always)]
    fn visit<E: Copy>(
        &self,
        entries: &[E],
        offset_of: impl Fn(E) -> i16,
        among: impl Fn(usize) -> bool,
        kernel: impl Fn(&mut [Real]),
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
                    (unsafe { *positions.get_unchecked(j) } - xi).length_squared(),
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
                    unsafe { *positions.get_unchecked(j as usize) } - xi,
                    w,
                );
            }
        }
    }
}

impl ListBlock {
    /// Empties the block for a build, with contact lists or without.
    fn clear(&mut self, contact_lists: bool) {
        let starts = [
            &mut self.full_start,
            &mut self.inner_start,
            &mut self.contact_start,
        ];
        let used = if contact_lists { 3 } else { 2 };
        for (tier, starts) in starts.into_iter().enumerate() {
            starts.clear();
            if tier < used {
                // One start per slot and the end: grown by doubling, the 513 starts
                // took 1024 slots, 4 bytes per particle.
                starts.reserve_exact(LIST_BLOCK + 1);
                starts.push(0);
            } else {
                // Without contact lists, empty starts: `append` then pushes none.
                starts.shrink_to_fit();
            }
        }
        self.has_contact = [0; LIST_BLOCK / 64];
        self.offsets_fit = true;
    }

    /// Slots in use: the lists' ends (what lies beyond is scratch of the build), the
    /// full, the inner and the contact lists'.
    fn used(&self) -> (usize, usize, usize) {
        let end = |starts: &[u16]| usize::from(*starts.last().unwrap_or(&0));
        (
            end(&self.full_start),
            end(&self.inner_start),
            end(&self.contact_start),
        )
    }

    /// Appends the lists of the particle in slot `i`: `classify(j)` says whether
    /// candidate slot `j` goes in the full, the inner and (with `CONTACT`: the
    /// particle has a contact list) the contact list. Every candidate is stored at
    /// each list's end and counted only where kept, so that the build does not branch
    /// on the distance: in a flow, which candidates are kept is random, and a branch
    /// mispredicts on many of them.
    #[inline(always)]
    fn append<const CONTACT: bool>(
        &mut self,
        i: usize,
        candidates: &[(u32, u32)],
        classify: impl Fn(usize) -> (bool, bool, bool),
    ) {
        if !self.offsets_fit {
            // The block keeps no lists: its ends are no longer known.
            return;
        }
        let count: usize = candidates.iter().map(|&(s, e)| (e - s) as usize).sum();
        let (mut full_end, mut inner_end, mut contact_end) = self.used();
        grow_to(&mut self.full, full_end + count);
        grow_to(&mut self.inner, inner_end + count);
        if CONTACT {
            grow_to(&mut self.contact, contact_end + count);
            let k = i % LIST_BLOCK;
            self.has_contact[k / 64] |= 1 << (k % 64);
        }
        let (full, inner, contact) = (
            &mut self.full[..],
            &mut self.inner[..],
            &mut self.contact[..],
        );
        let first = full_end;
        let mut too_far = false;
        for &(start, end) in candidates {
            for j in start as usize..end as usize {
                let (in_full, in_inner, in_contact) = classify(j);
                let offset = j as isize - i as isize;
                let position = full_end - first;
                // The inner and contact lists are part of the full one: one test
                // covers all three.
                too_far |= in_full
                    & ((offset != isize::from(offset as i16)) | (position > usize::from(u8::MAX)));
                full[full_end] = offset as i16;
                full_end += usize::from(in_full);
                inner[inner_end] = position as u8;
                inner_end += usize::from(in_inner);
                if CONTACT {
                    contact[contact_end] = position as u8;
                    contact_end += usize::from(in_contact);
                }
            }
        }
        // The inner and contact lists are no longer than the full one.
        self.offsets_fit &= !too_far & (full_end <= usize::from(u16::MAX));
        self.full_start.push(full_end as u16);
        self.inner_start.push(inner_end as u16);
        if !self.contact_start.is_empty() {
            self.contact_start.push(contact_end as u16);
        }
    }

    /// Trims the slack of a block that grew (the lists are a third of the memory per
    /// particle) to a few per cent of headroom for the next builds. The slots beyond
    /// the lists' ends stay as scratch, so that a build that fits writes no zeros.
    fn trim(&mut self) {
        let (full, inner, contact) = self.used();
        trim_to(&mut self.full, full);
        trim_to(&mut self.inner, inner);
        trim_to(&mut self.contact, contact);
    }
}

/// Lengthens `entries` to at least `len`, by an eighth at least: doubled, a block
/// that the build is filling (one per thread) held twice its lists until trimmed,
/// the heap's peak at 10 k particles.
fn grow_to<T: Copy + Default>(entries: &mut Vec<T>, len: usize) {
    if entries.len() < len {
        entries.reserve_exact((len - entries.len()).max(entries.len() / 8));
        entries.resize(len, T::default());
    }
}

/// Trims the slack of `entries` beyond `used` to a few per cent, if it has more.
fn trim_to<T>(entries: &mut Vec<T>, used: usize) {
    if entries.capacity() > used + used / 16 {
        entries.truncate(used + used / 32);
        entries.shrink_to_fit();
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
        }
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
    fn contact_list_reach(&self) -> Real {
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
    fn cell_of(&self, p: Vector) -> usize {
        let (cx, cy) = self.cell_coords(p);
        cy * self.cells_x + cx
    }

    #[inline]
    fn cell_coords(&self, p: Vector) -> (usize, usize) {
        let rel = (p - self.origin) / self.cell_size;
        // `as usize` truncates (the floor, for the non-negative) and saturates NaN and
        // negatives to 0; the min clamps the far side.
        let cx = (rel.x as usize).min(self.cells_x - 1);
        let cy = (rel.y as usize).min(self.cells_y - 1);
        (cx, cy)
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

    /// Builds the Verlet lists of the current order from `positions` (sorted order,
    /// as at the last [`Self::build`]): for every particle, the slots within
    /// `max_radius + skin` of it, ascending. While no particle has moved more than
    /// `skin / 2` since, every pair now closer than `max_radius` is in them, so queries
    /// read a particle's list instead of scanning its cells: the scan, not the models'
    /// arithmetic, was most of a pair pass (a density pass on a 40 k lattice: 100 ns
    /// per particle scanning, 37 from a list). With an inner radius, the same scan
    /// also fills each particle's inner list. The lists cost 2 bytes per entry of the
    /// full list and 1 per entry of the inner one (`ListBlock`): about 36 entries
    /// per particle at the Laplacian radius, 18 at the density radius.
    ///
    /// Particle `i`'s lists hold only the slots `j` for which `keeps(i, j)`: the
    /// caller may leave out what every query centred on `i` skips (and must rebuild
    /// when that changes). Queries then see the same neighbours from the lists and
    /// from the cell scan once they skip them.
    pub fn build_lists(
        &mut self,
        positions: &[Vector],
        keeps: impl Fn(usize, usize) -> bool + Sync,
    ) {
        self.build_lists_with_contacts(positions, keeps, |_| false);
    }

    /// [`Self::build_lists`], with contact lists ([`Self::with_contact_radius`]) for
    /// the particles `i` for which `has_contact(i)`.
    pub fn build_lists_with_contacts(
        &mut self,
        positions: &[Vector],
        keeps: impl Fn(usize, usize) -> bool + Sync,
        has_contact: impl Fn(usize) -> bool + Sync,
    ) {
        let n = positions.len();
        debug_assert_eq!(n, self.built_at.len(), "lists follow a build");
        let skin = self.list_skin;
        let radius = self.max_radius + skin;
        let inner = self.inner_radius + skin;
        let contact = self.contact_radius + skin;
        let has_inner = self.inner_radius > 0.0;
        let contact_lists = self.contact_radius > 0.0;
        let (inner_squared, contact_squared) = (inner * inner, contact * contact);
        let contact_list_reach = self.contact_list_reach() + skin;
        let mut lists = std::mem::take(&mut self.lists);
        lists
            .blocks
            .resize_with(n.div_ceil(LIST_BLOCK), ListBlock::default);
        lists
            .blocks
            .par_iter_mut()
            .enumerate()
            .for_each(|(b, block)| {
                block.clear(contact_lists);
                for i in b * LIST_BLOCK..((b + 1) * LIST_BLOCK).min(n) {
                    let xi = positions[i];
                    // A grain's queries (its contacts, the bed release, the fluid
                    // around it) reach the inner radius at most: its lists end there,
                    // with half the candidates, and its inner list is its full one.
                    let grain = contact_lists && has_contact(i);
                    let reach = if grain { contact_list_reach } else { radius };
                    let reach_squared = reach * reach;
                    // The cells were sorted from these very positions: no
                    // displacement margin.
                    let (runs, rows) = self.disc_runs(xi, reach - 0.5 * skin);
                    let classify = |j: usize| {
                        let distance_squared = (positions[j] - xi).length_squared();
                        let kept = (j != i) & (distance_squared < reach_squared) & keeps(i, j);
                        (
                            kept,
                            has_inner & !grain & kept & (distance_squared < inner_squared),
                            kept & (distance_squared < contact_squared),
                        )
                    };
                    if grain {
                        block.append::<true>(i, &runs[..rows], classify);
                    } else {
                        block.append::<false>(i, &runs[..rows], classify);
                    }
                }
                block.trim();
            });
        lists.particles = Some(n);
        self.lists = lists;
    }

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
    #[inline]
    pub fn for_each_weighted_neighbor(
        &self,
        positions: &[Vector],
        i: usize,
        radius: Real,
        among: impl Fn(usize) -> bool,
        kernel: impl Fn(&mut [Real]),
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
                    entries.visit(contact, offset_at, among, kernel, visit);
                }
                None if inner => {
                    entries.visit(listed.inner, offset_at, among, kernel, visit);
                }
                // A grain's full list (it ends at the inner radius), or anyone's.
                _ => entries.visit(full, |offset| offset, among, kernel, visit),
            }
        } else {
            self.scan_disc(xi, radius, |j| {
                let offset = positions[j] - xi;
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
        self.scan_disc(point, radius, |j| {
            let offset = positions[j] - point;
            if is_within(offset, radius) {
                visit(j, offset, offset.length());
            }
        });
    }

    /// Visits, row by row, the slots of the cells that the disc of radius
    /// `radius + skin / 2` around `point` covers: one contiguous range per row. Cells on
    /// the grid's edge hold everything beyond it, so coordinates are clamped, never
    /// dropped (a NaN point scans the first cell and finds nothing).
    #[inline(always)]
    fn scan_disc(&self, point: Vector, radius: Real, mut visit: impl FnMut(usize)) {
        let (runs, rows) = self.disc_runs(point, radius);
        for &(start, end) in &runs[..rows] {
            for j in start as usize..end as usize {
                visit(j);
            }
        }
    }

    /// The slot ranges of [`Self::scan_disc`], one per row: the first `rows` of them.
    #[inline(always)]
    fn disc_runs(&self, point: Vector, radius: Real) -> ([(u32, u32); MAX_ROWS], usize) {
        let reach = radius + 0.5 * self.list_skin;
        let rel = (point - self.origin) / self.cell_size;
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
        let mut runs = [(0u32, 0u32); MAX_ROWS];
        let rows = last_row - first_row + 1;
        debug_assert!(
            rows <= MAX_ROWS,
            "a query reaches past the grid's largest radius"
        );
        let rows = rows.min(MAX_ROWS);
        for (k, run) in runs[..rows].iter_mut().enumerate() {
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
            *run = (
                self.cell_start[base + column(rel.x - half_width)],
                self.cell_start[base + column(rel.x + half_width) + 1],
            );
        }
        (runs, rows)
    }
}

/// A build id that no grid of the process has had ([`CellGrid::build_id`]).
fn fresh_build_id() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// O(N²) reference search: the neighbours of `i` strictly within `radius`, ascending.
pub fn naive_neighbors(positions: &[Vector], i: usize, radius: Real) -> Vec<usize> {
    (0..positions.len())
        .filter(|&j| j != i && is_within(positions[j] - positions[i], radius))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Permutes `positions` into the grid's order, as the solver buffers do.
    fn sorted(grid: &mut CellGrid, positions: &[Vector]) -> Vec<Vector> {
        let order = grid.build(positions).to_vec();
        order.iter().map(|&k| positions[k as usize]).collect()
    }

    fn grid_neighbors(grid: &CellGrid, pos: &[Vector], i: usize, radius: Real) -> Vec<usize> {
        let mut found = Vec::new();
        grid.for_each_neighbor(pos, i, radius, |j, _, _| found.push(j));
        found.sort_unstable();
        found
    }

    /// A deterministic pseudo-random cloud (no RNG crate needed for a test input).
    fn cloud(n: usize, size: Real) -> Vec<Vector> {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as Real / (1u64 << 53) as Real
        };
        (0..n)
            .map(|_| Vector::new(next() * size, next() * size))
            .collect()
    }

    #[test]
    fn grid_matches_naive_search_on_a_random_cloud() {
        let radius = 0.021;
        let pos = cloud(3000, 0.3);
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.3), radius, 0.003);
        let pos = sorted(&mut grid, &pos);
        for i in 0..pos.len() {
            assert_eq!(
                grid_neighbors(&grid, &pos, i, radius),
                naive_neighbors(&pos, i, radius)
            );
        }
    }

    #[test]
    fn pairs_at_exactly_re_are_excluded_and_just_inside_included() {
        let re = 0.0105;
        for (factor, expected) in [(1.0, false), (0.9999, true), (1.0001, false)] {
            for dir in [Vector::X, Vector::Y, Vector::new(0.6, 0.8)] {
                let pos = vec![
                    Vector::new(0.05, 0.05),
                    Vector::new(0.05, 0.05) + dir * re * factor,
                ];
                let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.1), re, 0.0);
                let pos = sorted(&mut grid, &pos);
                let naive = naive_neighbors(&pos, 0, re);
                assert_eq!(grid_neighbors(&grid, &pos, 0, re), naive, "factor {factor}");
                assert_eq!(naive.len() == 1, expected, "factor {factor}, dir {dir}");
            }
        }
    }

    /// A grid over 2 000 random particles in a 25 cm square, and their positions in
    /// its order.
    fn sorted_cloud(radius: Real, skin: Real) -> (CellGrid, Vec<Vector>) {
        let pos = cloud(2000, 0.25);
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.25), radius, skin);
        let pos = sorted(&mut grid, &pos);
        (grid, pos)
    }

    /// Moves every particle by just under `skin / 2` in a pseudo-random direction.
    fn displace_within_half_the_skin(pos: &mut [Vector], skin: Real) {
        for (k, p) in pos.iter_mut().enumerate() {
            let angle = k as Real * 2.399;
            *p += Vector::new(angle.cos(), angle.sin()) * (0.499 * skin);
        }
    }

    #[test]
    fn grid_stays_exact_within_half_the_skin() {
        let (radius, skin) = (0.02, 0.004);
        let (grid, mut pos) = sorted_cloud(radius, skin);
        displace_within_half_the_skin(&mut pos, skin);
        assert!(!grid.is_stale(&pos));
        for i in 0..pos.len() {
            assert_eq!(
                grid_neighbors(&grid, &pos, i, radius),
                naive_neighbors(&pos, i, radius)
            );
        }
        pos[7] += Vector::new(0.6 * skin, 0.0);
        assert!(grid.is_stale(&pos));
    }

    #[test]
    fn the_chosen_skin_balances_builds_against_list_length_within_its_bounds() {
        let (radius, skin) = (0.02, 0.004);
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.25), radius, skin);
        // At rest, and at a NaN speed (a diverging run): the smallest skin.
        grid.choose_skin(0.0);
        assert_eq!(grid.list_skin(), skin / 6.0);
        grid.choose_skin(1.0);
        assert_eq!(grid.list_skin(), skin);
        grid.choose_skin(Real::NAN);
        assert_eq!(grid.list_skin(), skin / 6.0);
        grid.choose_skin(1.0);
        assert_eq!(grid.list_skin(), skin);
        // In between, sqrt(2 λ travel), λ = 1.3 re_max: 2.6e-3 m at 0.13 mm per step.
        let travel = 1.3e-4;
        grid.choose_skin(travel);
        let balance = (2.0 * BUILD_COST_IN_LARGEST_RADII * radius * travel).sqrt();
        assert!((grid.list_skin() - balance).abs() < 1e-15 && balance < skin);
    }

    #[test]
    fn lists_of_a_smaller_skin_stay_exact_within_half_of_it() {
        let (radius, skin) = (0.02, 0.004);
        let (mut grid, _) = sorted_cloud(radius, skin);
        grid.choose_skin(0.0);
        let small = grid.list_skin();
        let mut pos = sorted(&mut grid, &cloud(2000, 0.25));
        grid.build_lists(&pos, |_, _| true);
        displace_within_half_the_skin(&mut pos, small);
        assert!(!grid.is_stale(&pos));
        for i in 0..pos.len() {
            let listed: Vec<usize> = visited(&grid, &pos, i, radius)
                .into_iter()
                .map(|(j, ..)| j)
                .collect();
            assert_eq!(listed, naive_neighbors(&pos, i, radius));
        }
        pos[7] += Vector::new(0.6 * small, 0.0);
        assert!(grid.is_stale(&pos));
    }

    /// Visits in the order they come (the lists' order must be the scan's).
    fn visited(
        grid: &CellGrid,
        pos: &[Vector],
        i: usize,
        radius: Real,
    ) -> Vec<(usize, Vector, Real)> {
        let mut found = Vec::new();
        grid.for_each_neighbor(pos, i, radius, |j, offset, r| found.push((j, offset, r)));
        found
    }

    #[test]
    fn verlet_lists_visit_what_the_cell_scan_visits_in_the_same_order() {
        let (radius, skin) = (0.02, 0.004);
        let inner_radius = 0.6 * radius;
        let (grid, mut pos) = sorted_cloud(radius, skin);
        let scanned = grid.clone();
        let mut grid = grid.with_inner_radius(inner_radius);
        grid.build_lists(&pos, |_, _| true);
        let n = pos.len();
        assert!(grid.lists.particles == Some(n), "lists built");
        // The lists' ends, not their vectors' lengths (which hold the build's scratch).
        let (full, inner) = grid
            .lists
            .blocks
            .iter()
            .map(ListBlock::used)
            .fold((0, 0), |(f, i), (bf, bi, _)| (f + bf, i + bi));
        assert!(inner < full / 2, "the inner lists are the shorter");
        assert!(
            (0..n).any(|i| grid.lists.of(n, i).unwrap().full.len() > VISIT_CHUNK),
            "some lists span several chunks of a query's passes"
        );
        // Within half the skin of the build: at the full radius (full lists), between
        // the radii (full lists), at and below the inner radius (inner lists).
        displace_within_half_the_skin(&mut pos, skin);
        assert!(!grid.is_stale(&pos));
        for query in [radius, 0.8 * radius, inner_radius, 0.4 * radius] {
            for i in 0..n {
                let listed = visited(&grid, &pos, i, query);
                assert_eq!(listed, visited(&scanned, &pos, i, query));
                let slots: Vec<usize> = listed.iter().map(|v| v.0).collect();
                assert_eq!(
                    slots,
                    naive_neighbors(&pos, i, query),
                    "ascending, complete"
                );
            }
        }
        // A new sort voids the lists: queries scan again.
        grid.build(&pos);
        assert!(grid.lists.of(n, 0).is_none());
    }

    /// The contact lists of the particles that have them answer the queries up to
    /// the contact radius with the neighbours of the cell scan, in its order, their
    /// full lists (which end at the inner radius) the queries up to it, and their
    /// longer queries scan the cells; the others' queries read the inner and full
    /// lists.
    #[test]
    fn contact_lists_visit_what_the_cell_scan_visits_in_the_same_order() {
        let (radius, skin) = (0.02, 0.004);
        let (inner_radius, contact_radius) = (0.6 * radius, 0.3 * radius);
        let (grid, mut pos) = sorted_cloud(radius, skin);
        let scanned = grid.clone();
        let mut grid = grid
            .with_inner_radius(inner_radius)
            .with_contact_radius(contact_radius);
        let has_contact = |i: usize| i.is_multiple_of(3);
        grid.build_lists_with_contacts(&pos, |_, _| true, has_contact);
        let n = pos.len();
        fn contact_of(grid: &CellGrid, i: usize) -> Option<&[u8]> {
            grid.lists
                .of(grid.len(), i)
                .and_then(|listed| listed.contact)
        }
        let listed = (0..n).filter(|&i| contact_of(&grid, i).is_some());
        assert!(
            listed.eq((0..n).filter(|&i| has_contact(i))),
            "who has them"
        );
        let entries = |length: &dyn Fn(usize) -> usize, who: &dyn Fn(usize) -> bool| {
            (0..n).filter(|&i| who(i)).map(length).sum::<usize>()
        };
        let others = |i: usize| !has_contact(i);
        let contact = entries(&|i| contact_of(&grid, i).unwrap().len(), &has_contact);
        let short_full = entries(&|i| grid.lists.of(n, i).unwrap().full.len(), &has_contact);
        let others_inner = entries(&|i| grid.lists.of(n, i).unwrap().inner.len(), &others);
        assert!(
            0 < contact && contact < short_full / 2,
            "the contact lists are the shortest: {contact} against {short_full}"
        );
        // A third of the particles have contact lists; their full lists end where the
        // others' inner lists do, so they hold about half as many entries in all.
        assert!(
            short_full.abs_diff(others_inner / 2) < others_inner / 20,
            "full lists of a third {short_full}, inner lists of two thirds {others_inner}"
        );
        displace_within_half_the_skin(&mut pos, skin);
        assert!(!grid.is_stale(&pos));
        for query in [radius, inner_radius, contact_radius, 0.5 * contact_radius] {
            for i in 0..n {
                let listed = visited(&grid, &pos, i, query);
                assert_eq!(
                    listed,
                    visited(&scanned, &pos, i, query),
                    "slot {i}, {query} m"
                );
            }
        }
        // Without the flag, no particle has one.
        grid.build(&pos);
        grid.build_lists(&pos, |_, _| true);
        assert!((0..n).all(|i| contact_of(&grid, i).is_none()));
    }

    #[test]
    fn a_filtered_query_visits_the_kept_slots_in_the_same_order() {
        let (radius, skin) = (0.02, 0.004);
        let (grid, pos) = sorted_cloud(radius, skin);
        let mut listed = grid.clone().with_inner_radius(0.6 * radius);
        listed.build_lists(&pos, |_, _| true);
        let kept = |j: usize| j % 3 != 1;
        for grid in [&grid, &listed] {
            for query in [radius, 0.5 * radius] {
                for i in 0..pos.len() {
                    let mut among = Vec::new();
                    grid.for_each_neighbor_among(&pos, i, query, kept, |j, o, r| {
                        among.push((j, o, r))
                    });
                    let mut all = visited(grid, &pos, i, query);
                    all.retain(|v| kept(v.0));
                    assert_eq!(among, all);
                }
            }
        }
    }

    /// A weighted query hands each visit its kernel of the squared distance, for the
    /// same neighbours in the same order, from the lists (where the kernels are
    /// evaluated in bulk) and by scan; and `r` as the root kernel is `|offset|` to the
    /// bit.
    #[test]
    fn a_weighted_query_hands_each_visit_its_kernel() {
        let (radius, skin) = (0.02, 0.004);
        let (grid, pos) = sorted_cloud(radius, skin);
        let mut listed = grid.clone().with_inner_radius(0.6 * radius);
        listed.build_lists(&pos, |_, _| true);
        let kernel = |r2: Real| radius / r2.sqrt() - 1.0;
        for grid in [&grid, &listed] {
            for query in [radius, 0.5 * radius] {
                for i in 0..pos.len() {
                    let mut weighted = Vec::new();
                    grid.for_each_weighted_neighbor(
                        &pos,
                        i,
                        query,
                        |_| true,
                        in_bulk(kernel),
                        |j, o, w| weighted.push((j, o, w)),
                    );
                    let all = visited(grid, &pos, i, query);
                    assert_eq!(weighted.len(), all.len());
                    for (&(j, o, w), &(k, offset, r)) in weighted.iter().zip(&all) {
                        assert_eq!((j, o), (k, offset));
                        assert_eq!(r, offset.length());
                        assert_eq!(w, kernel(offset.length_squared()));
                    }
                }
            }
        }
    }

    #[test]
    fn particles_outside_the_domain_still_find_their_neighbours() {
        let radius = 0.01;
        let pos = vec![
            Vector::new(-0.5, -0.5),
            Vector::new(-0.505, -0.5),
            Vector::new(1.2, 0.05),
            Vector::new(1.205, 0.052),
            Vector::new(0.05, 0.05),
        ];
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.1), radius, 0.001);
        let pos = sorted(&mut grid, &pos);
        for i in 0..pos.len() {
            assert_eq!(
                grid_neighbors(&grid, &pos, i, radius),
                naive_neighbors(&pos, i, radius)
            );
        }
    }

    #[test]
    fn a_block_whose_offsets_do_not_fit_scans_the_cells() {
        let radius = 0.01;
        // A and B are neighbours a row of cells apart, with 33 000 particles between
        // them in slot order: on the first row (clamped into it from below), a metre
        // apart from each other and from A and B.
        let mut pos = vec![Vector::new(1e-4, 1e-4), Vector::new(1e-4, 0.006)];
        pos.extend((1..=33_000).map(|k| Vector::new(0.5 + k as Real * 1.5e-5, -(k as Real))));
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(1.0), radius, 0.001)
            .with_inner_radius(0.6 * radius);
        let pos = sorted(&mut grid, &pos);
        grid.build_lists(&pos, |_, _| true);
        let n = pos.len();
        let (a, b) = (0, n - 1);
        assert_eq!(
            (pos[a], pos[b]),
            (Vector::new(1e-4, 1e-4), Vector::new(1e-4, 0.006))
        );
        assert!(grid.lists.of(n, a).is_none() && grid.lists.of(n, b).is_none());
        assert!(
            grid.lists.of(n, n / 2).is_some(),
            "the other blocks keep theirs"
        );
        // Through the full and the inner lists' radii (A and B lie 5.9 mm apart).
        for query in [radius, 0.6 * radius] {
            assert_eq!(grid_neighbors(&grid, &pos, a, query), vec![b]);
            assert_eq!(grid_neighbors(&grid, &pos, b, query), vec![a]);
            assert_eq!(
                grid_neighbors(&grid, &pos, n / 2, query),
                Vec::<usize>::new()
            );
        }
    }

    /// Clusters of `size` particles within a radius of each other at `centres`, and a
    /// sparse lattice in other blocks: the clusters' block must keep no lists, the
    /// lattice's must, and every query must find what the naive search finds.
    fn crowded_block_scans_the_cells(size: usize, centres: &[Vector]) {
        let radius = 0.01;
        let mut pos: Vec<Vector> = centres
            .iter()
            .flat_map(|&c| {
                (0..size).map(move |k| c + Vector::new((k % 20) as Real, (k / 20) as Real) * 2e-4)
            })
            .collect();
        // Two blocks of lattice, which sort before the clusters: these start a block.
        pos.extend((0..2 * LIST_BLOCK).map(|k| {
            Vector::new(
                0.02 + (k % 32) as Real * 0.004,
                0.02 + (k / 32) as Real * 0.004,
            )
        }));
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(1.0), radius, 0.001)
            .with_inner_radius(0.6 * radius);
        let pos = sorted(&mut grid, &pos);
        grid.build_lists(&pos, |_, _| true);
        let n = pos.len();
        let crowded = (0..n).find(|&i| pos[i].y > 0.4).unwrap();
        let sparse = (0..n).find(|&i| pos[i].x < 0.1).unwrap();
        assert_eq!(
            grid.lists.of(n, crowded).map(|l| l.full.len()),
            None,
            "the crowded block scans"
        );
        assert!(
            grid.lists.of(n, sparse).is_some(),
            "the other blocks keep theirs"
        );
        for query in [radius, 0.6 * radius] {
            for i in [crowded, sparse] {
                assert_eq!(
                    grid_neighbors(&grid, &pos, i, query),
                    naive_neighbors(&pos, i, query)
                );
            }
        }
    }

    #[test]
    fn a_block_with_a_full_list_too_long_for_the_inner_positions_scans_the_cells() {
        // Full lists of 299 entries, past the 256 positions that an inner entry names.
        crowded_block_scans_the_cells(300, &[Vector::splat(0.5)]);
    }

    #[test]
    fn a_block_with_lists_too_long_for_its_starts_scans_the_cells() {
        // Three clusters in one row of cells, so in one block: lists of 169 entries,
        // 86 000 in all, past the 65 535 that the block's 16-bit starts name.
        let centres = [0.2, 0.5, 0.8].map(|x| Vector::new(x, 0.5));
        crowded_block_scans_the_cells(170, &centres);
    }

    #[test]
    fn point_query_matches_naive_distance_test() {
        let radius = 0.015;
        let pos = cloud(1500, 0.2);
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.2), radius, 0.0);
        let pos = sorted(&mut grid, &pos);
        let point = Vector::new(0.1, 0.07);
        let mut found = Vec::new();
        grid.for_each_near_point(&pos, point, radius, |j, _, _| found.push(j));
        found.sort_unstable();
        let naive: Vec<usize> = (0..pos.len())
            .filter(|&j| is_within(pos[j] - point, radius))
            .collect();
        assert_eq!(found, naive);
    }

    #[test]
    fn list_blocks_hold_their_starts_and_a_little_slack() {
        // Two builds: the second reuses the blocks of the first.
        let radius = 0.01;
        let pos = cloud(3 * LIST_BLOCK, 0.2);
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.2), radius, 0.002)
            .with_inner_radius(0.6 * radius);
        let pos = sorted(&mut grid, &pos);
        for _ in 0..2 {
            grid.build_lists(&pos, |_, _| true);
            for block in &grid.lists.blocks {
                // One start per slot and the end, not the 1024 of doubling.
                assert_eq!(block.full_start.capacity(), LIST_BLOCK + 1);
                assert_eq!(block.inner_start.capacity(), LIST_BLOCK + 1);
                let (full, inner, _) = block.used();
                assert!(full > 0 && inner > 0);
                assert!(block.full.capacity() <= full + full / 16, "{full}");
                assert!(block.inner.capacity() <= inner + inner / 16, "{inner}");
            }
        }
    }

    #[test]
    fn build_is_a_stable_permutation() {
        let pos = cloud(500, 0.1);
        let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.1), 0.01, 0.0);
        let order = grid.build(&pos).to_vec();
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..500).collect::<Vec<u32>>());
        // Within a cell, old slots ascend.
        for w in order.windows(2) {
            let (a, b) = (w[0] as usize, w[1] as usize);
            if grid.cell_coords(pos[a]) == grid.cell_coords(pos[b]) {
                assert!(a < b);
            }
        }
    }
}
