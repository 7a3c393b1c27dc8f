//! Point measurements of the fluid, as plain functions over the sorted buffers.
//!
//! - pressure at a point: `P(x) = Σ_j P_j ws(|r_j − x|) / Σ_j ws(|r_j − x|)` over fluid
//!   particles, with the smooth weight of eq. 20 (finite at `r = 0`, unlike eq. 5);
//! - surge front: the largest `x` of the largest connected body of fluid, where two
//!   particles are connected when closer than a link radius (1.5 `l0` in the engine),
//!   so that detached droplets ahead of the body do not count.

use crate::kernels::{SmoothWeight, Weight};
use crate::neighbors::CellGrid;
use crate::particles::FluidRole;
use crate::real::{Real, Vector};

/// Kernel-averaged fluid pressure (Pa) at `point`; 0 where no fluid is within reach.
pub fn pressure_at(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    pressure: &[Real],
    point: Vector,
    weight: SmoothWeight,
) -> Real {
    let (mut weighted, mut total) = (0.0, 0.0);
    grid.for_each_near_point(position, point, weight.re, |j, _, r| {
        if role[j] == FluidRole::Fluid {
            let w = weight.weight(r);
            weighted += w * pressure[j];
            total += w;
        }
    });
    if total > 0.0 { weighted / total } else { 0.0 }
}

/// Largest x (m) of the largest connected fluid body, `None` without fluid. Ties in
/// body size go to the body containing the lowest slot (deterministic).
pub fn surge_front(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    link_radius: Real,
) -> Option<Real> {
    let n = position.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn root(parent: &mut [u32], mut i: usize) -> usize {
        while parent[i] as usize != i {
            parent[i] = parent[parent[i] as usize];
            i = parent[i] as usize;
        }
        i
    }
    for i in 0..n {
        if role[i] != FluidRole::Fluid {
            continue;
        }
        grid.for_each_neighbor(position, i, link_radius, |j, _, _| {
            if j > i && role[j] == FluidRole::Fluid {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                if a != b {
                    let (lo, hi) = (a.min(b), a.max(b));
                    parent[hi] = lo as u32;
                }
            }
        });
    }
    let mut size = vec![0u32; n];
    let mut front = vec![Real::NEG_INFINITY; n];
    for i in 0..n {
        if role[i] == FluidRole::Fluid {
            let r = root(&mut parent, i);
            size[r] += 1;
            front[r] = front[r].max(position[i].x);
        }
    }
    let body = (0..n)
        .filter(|&r| size[r] > 0)
        .max_by(|&a, &b| size[a].cmp(&size[b]).then(b.cmp(&a)))?;
    Some(front[body])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted_grid(pos: &[Vector], radius: Real) -> (CellGrid, Vec<Vector>) {
        let mut grid = CellGrid::new(Vector::splat(-0.1), Vector::splat(1.0), radius, 0.0);
        let order = grid.build(pos).to_vec();
        let sorted = order.iter().map(|&k| pos[k as usize]).collect();
        (grid, sorted)
    }

    #[test]
    fn surge_front_ignores_a_detached_droplet() {
        let l0 = 0.01;
        let mut pos: Vec<Vector> = (0..20)
            .flat_map(|i| (0..5).map(move |j| Vector::new(i as Real * l0, j as Real * l0)))
            .collect();
        pos.push(Vector::new(0.5, 0.0)); // a droplet far ahead
        let (grid, pos) = sorted_grid(&pos, 1.5 * l0);
        let role = vec![FluidRole::Fluid; pos.len()];
        let front = surge_front(&grid, &pos, &role, 1.5 * l0).unwrap();
        assert!((front - 0.19).abs() < 1e-12, "{front}");
    }

    #[test]
    fn pressure_probe_recovers_a_uniform_field() {
        let l0 = 0.01;
        let pos: Vec<Vector> = (0..10)
            .flat_map(|i| (0..10).map(move |j| Vector::new(i as Real * l0, j as Real * l0)))
            .collect();
        let (grid, pos) = sorted_grid(&pos, 2.1 * l0);
        let role = vec![FluidRole::Fluid; pos.len()];
        let p = vec![1234.5; pos.len()];
        let at = pressure_at(
            &grid,
            &pos,
            &role,
            &p,
            Vector::new(0.043, 0.051),
            SmoothWeight { re: 2.1 * l0 },
        );
        assert!((at - 1234.5).abs() < 1e-9);
    }
}
