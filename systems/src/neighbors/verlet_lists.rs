//! Verlet lists: every particle's neighbours within the lists' reach, as 16-bit
//! offsets from its own slot, with inner and contact lists as 8-bit positions in it,
//! stored in blocks of consecutive slots that one task each fills.

use rayon::prelude::*;

use super::CellGrid;
use crate::real::Vector;

/// Particles per block of the Verlet lists, each block a task of the build (a power of
/// two, so that a shift finds the block): long enough that the blocks' own vectors
/// and their trimmed slack stay a few bytes per particle.
pub(super) const LIST_BLOCK: usize = 512;
const _: () = assert!(LIST_BLOCK.is_power_of_two());

/// Verlet lists of every particle, in blocks of [`LIST_BLOCK`] consecutive slots that
/// each own their storage: one task fills a block in a single scan, with no count
/// pass and no copy, and keeps its allocations from build to build.
#[derive(Clone, Debug, Default)]
pub(super) struct VerletLists {
    /// Particles the lists were built for; `None`: void.
    pub(super) particles: Option<usize>,
    pub(super) blocks: Vec<ListBlock>,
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
pub(super) struct ListBlock {
    pub(super) full_start: Vec<u16>,
    pub(super) full: Vec<i16>,
    pub(super) inner_start: Vec<u16>,
    pub(super) inner: Vec<u8>,
    pub(super) contact_start: Vec<u16>,
    pub(super) contact: Vec<u8>,
    pub(super) has_contact: [u64; LIST_BLOCK / 64],
    pub(super) offsets_fit: bool,
}

/// A particle's lists: its full list of offsets, and its inner list as positions in
/// the full one; or, for a particle with contact lists, its full list within the
/// inner radius and its contact list, positions in the full one.
#[derive(Clone, Copy)]
pub(super) struct Listed<'a> {
    pub(super) full: &'a [i16],
    pub(super) inner: &'a [u8],
    pub(super) contact: Option<&'a [u8]>,
}

impl VerletLists {
    /// The block of particle `i` of `n`, if the lists hold it.
    #[inline(always)]
    pub(super) fn block_of(&self, n: usize, i: usize) -> Option<&ListBlock> {
        if self.particles != Some(n) {
            return None;
        }
        let block = &self.blocks[i / LIST_BLOCK];
        block.offsets_fit.then_some(block)
    }

    /// The lists of particle `i` of `n`, if the lists hold it (the inner one is empty
    /// where the grid has no inner radius, and for a particle with contact lists).
    #[inline(always)]
    pub(super) fn of(&self, n: usize, i: usize) -> Option<Listed<'_>> {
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

    pub(super) fn clear(&mut self) {
        self.particles = None;
    }
}

impl ListBlock {
    /// Empties the block for a build, with contact lists or without.
    pub(super) fn clear(&mut self, contact_lists: bool) {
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
    pub(super) fn used(&self) -> (usize, usize, usize) {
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
    pub(super) fn append<const CONTACT: bool>(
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
    pub(super) fn trim(&mut self) {
        let (full, inner, contact) = self.used();
        trim_to(&mut self.full, full);
        trim_to(&mut self.inner, inner);
        trim_to(&mut self.contact, contact);
    }
}

/// Lengthens `entries` to at least `len`, by an eighth at least: doubled, a block
/// that the build is filling (one per thread) held twice its lists until trimmed,
/// the heap's peak at 10 k particles.
pub(super) fn grow_to<T: Copy + Default>(entries: &mut Vec<T>, len: usize) {
    if entries.len() < len {
        entries.reserve_exact((len - entries.len()).max(entries.len() / 8));
        entries.resize(len, T::default());
    }
}

/// Trims the slack of `entries` beyond `used` to a few per cent, if it has more.
pub(super) fn trim_to<T>(entries: &mut Vec<T>, used: usize) {
    if entries.capacity() > used + used / 16 {
        entries.truncate(used + used / 32);
        entries.shrink_to_fit();
    }
}

impl CellGrid {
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
        let periodic = self.periodic;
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
                    let image = |o: Vector| periodic.map_or(o, |period| period.nearest_image(o));
                    let classify = |j: usize| {
                        let distance_squared = image(positions[j] - xi).length_squared();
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
}
