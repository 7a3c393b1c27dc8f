//! Initial packings of a sand bed: the hexagonal lattice and the loose random heap
//! (random sequential addition), both keeping every disc whole inside its polygon, and
//! the deterministic generator that the random one draws from.

use crate::geometry::distance_to_segment;
use crate::real::{Real, Vector};

/// Centres of a hexagonal packing of grains of `diameter` (m) inside `polygon`: rows
/// `d √3/2` apart, every other row shifted by `d/2`, starting a radius from the
/// polygon's lower-left bounding corner. A grain is kept when its whole disc is inside
/// the polygon (to a relative 1e-9).
pub fn hexagonal_packing(polygon: &[Vector], diameter: Real) -> Vec<Vector> {
    let (lo, hi) = crate::geometry::bounding_box(polygon);
    let row_height = diameter * 3f64.sqrt() / 2.0;
    let mut centres = Vec::new();
    let mut row = 0;
    loop {
        let y = lo.y + 0.5 * diameter + row as Real * row_height;
        if y > hi.y {
            break;
        }
        let shift = if row % 2 == 1 { 0.5 * diameter } else { 0.0 };
        let mut x = lo.x + 0.5 * diameter + shift;
        while x <= hi.x {
            let p = Vector::new(x, y);
            if disc_inside(polygon, p, diameter) {
                centres.push(p);
            }
            x += diameter;
        }
        row += 1;
    }
    centres
}

/// Whether the whole disc of `diameter` (m) centred at `p` lies inside `polygon` (to
/// a relative 1e-9): the test of both packings.
pub fn disc_inside(polygon: &[Vector], p: Vector, diameter: Real) -> bool {
    let clearance = (0..polygon.len())
        .map(|k| distance_to_segment(p, polygon[k], polygon[(k + 1) % polygon.len()]))
        .fold(Real::INFINITY, Real::min);
    crate::geometry::polygon_contains(polygon, p) && clearance >= 0.5 * diameter * (1.0 - 1e-9)
}

/// A deterministic sequence of uniform numbers in [0, 1) from `seed`: xorshift64*,
/// seeded through splitmix64 so that nearby seeds differ at once.
pub fn uniform_sequence(seed: u64) -> impl FnMut() -> Real {
    let mut state = crate::random::splitmix64(seed) | 1;
    move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as Real / (1u64 << 53) as Real
    }
}

/// Centres of a random sequential addition of grains of `diameter` (m) inside
/// `polygon`: uniformly random candidates from a deterministic generator of `seed`,
/// each kept when its whole disc lies inside the polygon (as in
/// [`hexagonal_packing`]) and it overlaps no grain kept before, until
/// `attempts_per_grain` times as many candidates as the hexagonal packing has grains
/// have been tried. A loose, disordered heap (RSA jams at a solid fraction of about
/// 0.55 in 2D), for piles that must not remember a lattice.
pub fn random_packing(
    polygon: &[Vector],
    diameter: Real,
    seed: u64,
    attempts_per_grain: u32,
) -> Vec<Vector> {
    let (lo, hi) = crate::geometry::bounding_box(polygon);
    let lattice = hexagonal_packing(polygon, diameter).len();
    let attempts = lattice.saturating_mul(attempts_per_grain as usize);
    let mut uniform = uniform_sequence(seed);
    // Kept centres in cells of one diameter: a candidate overlaps only grains of the
    // 3 × 3 cells around it.
    let cells_x = (((hi.x - lo.x) / diameter).ceil() as usize).max(1);
    let cells_y = (((hi.y - lo.y) / diameter).ceil() as usize).max(1);
    let mut cells: Vec<Vec<Vector>> = vec![Vec::new(); cells_x * cells_y];
    let cell_of = |p: Vector| {
        let cx = (((p.x - lo.x) / diameter) as usize).min(cells_x - 1);
        let cy = (((p.y - lo.y) / diameter) as usize).min(cells_y - 1);
        (cx, cy)
    };
    let mut centres = Vec::new();
    for _ in 0..attempts {
        let p = Vector::new(
            lo.x + uniform() * (hi.x - lo.x),
            lo.y + uniform() * (hi.y - lo.y),
        );
        let (cx, cy) = cell_of(p);
        let overlaps = (cy.saturating_sub(1)..=(cy + 1).min(cells_y - 1)).any(|y| {
            (cx.saturating_sub(1)..=(cx + 1).min(cells_x - 1)).any(|x| {
                cells[y * cells_x + x]
                    .iter()
                    .any(|q| (*q - p).length_squared() < diameter * diameter)
            })
        });
        if overlaps {
            continue;
        }
        if disc_inside(polygon, p, diameter) {
            cells[cy * cells_x + cx].push(p);
            centres.push(p);
        }
    }
    centres
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_packing_is_loose_disjoint_inside_and_reproducible() {
        let d = 0.005;
        let boxed = [
            Vector::ZERO,
            Vector::new(0.08, 0.0),
            Vector::new(0.08, 0.16),
            Vector::new(0.0, 0.16),
        ];
        let grains = random_packing(&boxed, d, 7, 50);
        assert_eq!(grains, random_packing(&boxed, d, 7, 50));
        assert_ne!(grains, random_packing(&boxed, d, 8, 50));
        for (a, p) in grains.iter().enumerate() {
            assert!(p.x >= 0.5 * d * (1.0 - 1e-9) && p.x <= 0.08 - 0.5 * d * (1.0 - 1e-9));
            assert!(p.y >= 0.5 * d * (1.0 - 1e-9) && p.y <= 0.16 - 0.5 * d * (1.0 - 1e-9));
            for q in &grains[a + 1..] {
                assert!((*p - *q).length() >= d);
            }
        }
        // Solid fraction: RSA in 2D jams near 0.547; the walls and the finite number of
        // attempts leave it somewhat below.
        let fraction = grains.len() as Real * std::f64::consts::PI * d * d / 4.0 / (0.08 * 0.16);
        assert!(
            (0.40..0.56).contains(&fraction),
            "solid fraction {fraction}"
        );
    }

    #[test]
    fn hexagonal_packing_fills_a_box() {
        let d = 0.01;
        let boxed = [
            Vector::ZERO,
            Vector::new(0.1, 0.0),
            Vector::new(0.1, 0.1),
            Vector::new(0.0, 0.1),
        ];
        let grains = hexagonal_packing(&boxed, d);
        // 10 per even row, 9 per odd row (shifted), 11 rows of height d√3/2 ≤ 0.1.
        assert_eq!(grains.len(), 6 * 10 + 5 * 9);
        for a in 0..grains.len() {
            for b in a + 1..grains.len() {
                assert!((grains[a] - grains[b]).length() > d * (1.0 - 1e-9));
            }
        }
    }
}
