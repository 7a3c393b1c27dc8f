//! The grid and its lists against the O(N²) reference, at and around the radius.

use super::verlet_lists::{LIST_BLOCK, ListBlock};
use super::*;
use crate::kernels::in_bulk;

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
fn visited(grid: &CellGrid, pos: &[Vector], i: usize, radius: Real) -> Vec<(usize, Vector, Real)> {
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
                grid.for_each_neighbor_among(&pos, i, query, kept, |j, o, r| among.push((j, o, r)));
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

/// O(N²) reference across a periodic seam: the neighbours of `i` whose nearest
/// image lies strictly within `radius`, ascending.
fn naive_periodic_neighbors(
    period: PeriodicX,
    positions: &[Vector],
    i: usize,
    radius: Real,
) -> Vec<usize> {
    (0..positions.len())
        .filter(|&j| {
            let dx = positions[j].x - positions[i].x;
            // Every image within one period either way, not the grid's own rule.
            let nearest = [dx - period.length, dx, dx + period.length]
                .into_iter()
                .map(|x| Vector::new(x, positions[j].y - positions[i].y))
                .min_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))
                .unwrap();
            j != i && is_within(nearest, radius)
        })
        .collect()
}

/// A periodic grid over a random cloud, from cell scans and from lists, within half
/// the skin of the build (particles then stray past the seam), finds exactly the
/// neighbours that the O(N²) search of every image finds, each at the offset of its
/// nearest image, and the lists visit them in the scan's order.
#[test]
fn a_periodic_grid_finds_the_neighbours_across_the_seam_at_their_nearest_image() {
    let (radius, skin) = (0.02, 0.004);
    let period = PeriodicX {
        min: 0.0,
        // Not a whole number of cells: the last column is narrower.
        length: 0.2513,
    };
    let pos: Vec<Vector> = cloud(2000, 0.25)
        .into_iter()
        .map(|p| Vector::new(p.x * period.length / 0.25, p.y))
        .collect();
    let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.25), radius, skin)
        .with_periodic_x(period.min, period.length)
        .with_inner_radius(0.6 * radius);
    let mut pos = sorted(&mut grid, &pos);
    let scanned = grid.clone();
    grid.build_lists(&pos, |_, _| true);
    displace_within_half_the_skin(&mut pos, skin);
    assert!(!grid.is_stale(&pos));
    assert!(
        pos.iter().any(|p| p.x < period.min) && pos.iter().any(|p| p.x >= period.length),
        "some particles lie past the seam"
    );
    let mut across = 0;
    for query in [radius, 0.5 * radius] {
        for i in 0..pos.len() {
            let listed = visited(&grid, &pos, i, query);
            assert_eq!(listed, visited(&scanned, &pos, i, query), "lists = scan");
            let mut slots: Vec<usize> = listed.iter().map(|v| v.0).collect();
            slots.sort_unstable();
            assert_eq!(slots, naive_periodic_neighbors(period, &pos, i, query));
            for &(j, offset, r) in &listed {
                assert!(offset.x.abs() <= 0.5 * period.length);
                assert_eq!(offset.y, pos[j].y - pos[i].y);
                assert_eq!(r, offset.length());
                across += usize::from((pos[j].x - pos[i].x).abs() > 0.5 * period.length);
            }
        }
    }
    assert!(across > 100, "pairs across the seam: {across}");
    // A point query near the seam finds across it too.
    let point = Vector::new(period.length - 0.002, 0.1);
    let mut found = Vec::new();
    grid.for_each_near_point(&pos, point, radius, |j, offset, _| {
        assert!(offset.x.abs() <= 0.5 * period.length);
        found.push(j);
    });
    found.sort_unstable();
    let expected: Vec<usize> = (0..pos.len())
        .filter(|&j| is_within(period.nearest_image(pos[j] - point), radius))
        .collect();
    assert!(expected.iter().any(|&j| pos[j].x < 0.5 * period.length));
    assert_eq!(found, expected);
}

#[test]
fn a_wrapped_position_lies_in_the_period_and_the_nearest_image_is_the_shortest() {
    let period = PeriodicX {
        min: -0.1,
        length: 0.3,
    };
    for x in [-0.4, -0.1, -1e-17 - 0.1, 0.0, 0.199_999, 0.2, 0.5, 1.3] {
        let wrapped = period.wrap(Vector::new(x, 0.7));
        assert!((-0.1..0.2).contains(&wrapped.x), "{x} → {}", wrapped.x);
        let whole_periods = (wrapped.x - x) / period.length;
        assert!((whole_periods - whole_periods.round()).abs() < 1e-9);
        assert_eq!(wrapped.y, 0.7);
    }
    for dx in [-0.44, -0.16, -0.14, 0.0, 0.14, 0.16, 0.44] {
        let image = period.nearest_image(Vector::new(dx, 0.01));
        assert!(image.x.abs() <= 0.15 + 1e-15, "{dx} → {}", image.x);
    }
}

#[test]
#[should_panic(expected = "shorter than three query reaches")]
fn a_period_shorter_than_three_reaches_is_refused() {
    let _ = CellGrid::new(Vector::ZERO, Vector::splat(0.1), 0.01, 0.002).with_periodic_x(0.0, 0.03);
}
