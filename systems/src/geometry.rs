//! Scene geometry on the particle lattice.
//!
//! All particles start on one square lattice of spacing `l0` with points at
//! `origin + l0 (i + ½, j + ½)`: each particle stands for the `l0 × l0` cell around it,
//! so a wall line through lattice-cell edges lies half a spacing from the first wall
//! and the first fluid row alike, and a fluid region of area `A` holds `A / l0²`
//! particles.
//!
//! A wall is a polyline with the solid on its right-hand side (walking from the first
//! point to the last). Lattice points on the solid side within `wall_layers · l0` of the
//! line become wall particles, the next `dummy_layers · l0` dummy particles. Depth is
//! the Euclidean distance to the polyline, so corners are filled without gaps or
//! double particles.

use crate::real::{Real, Vector};

/// 2D cross product `a × b` (z component).
#[inline]
pub fn cross(a: Vector, b: Vector) -> Real {
    a.x * b.y - a.y * b.x
}

/// Depth (m) of `p` inside the solid side of `polyline` (solid on the right), or
/// `None` when `p` is on the open side or beyond the polyline's ends.
pub fn depth_behind_polyline(polyline: &[Vector], p: Vector) -> Option<Real> {
    let mut best: Option<Real> = None;
    let mut keep = |d: Real| best = Some(best.map_or(d, |b: Real| b.min(d)));
    for (k, seg) in polyline.windows(2).enumerate() {
        let (a, b) = (seg[0], seg[1]);
        let ab = b - a;
        let len2 = ab.length_squared();
        if len2 == 0.0 {
            continue;
        }
        let t = (p - a).dot(ab) / len2;
        // Right-hand side: cross(ab, p − a) < 0.
        let side = cross(ab, p - a);
        if (0.0..=1.0).contains(&t) && side < 0.0 {
            keep(-side / len2.sqrt());
        }
        // At an interior vertex where the solid wraps round the outside of the turn
        // (left turn), the two segments' bands leave a wedge: fill it with the disc.
        if k + 1 < polyline.len() - 1 {
            let next = polyline[k + 2] - b;
            let turn = cross(ab, next);
            if turn > 0.0 {
                let to_p = p - b;
                let behind_first = (p - a).dot(ab) > len2; // beyond the end of ab
                let before_second = to_p.dot(next) < 0.0; // before the start of next
                if behind_first && before_second {
                    keep(to_p.length());
                }
            }
        }
    }
    best
}

/// Signed distance (m) from `p` to `polyline` (solid on the right): positive on the
/// open side, negative inside the solid. The side is that of the closest feature; at
/// a vertex it is decided by the sum of the two segments' normals, so that the
/// extension of one segment never claims the open side of the other (the corner of a
/// pit under a slope). Beyond the free ends of the polyline is the open side: a wall
/// has no solid past its ends.
pub fn signed_distance_to_polyline(polyline: &[Vector], p: Vector) -> Real {
    signed_distance_to_polyline_within(polyline, p, Real::INFINITY)
}

/// [`signed_distance_to_polyline`] where it is shorter than `limit` (m), else `limit`:
/// segments that cannot come closer than `limit`, or than the closest one found so
/// far, are skipped on their bounding box alone, before the division and root of the
/// exact distance.
pub fn signed_distance_to_polyline_within(polyline: &[Vector], p: Vector, limit: Real) -> Real {
    signed_distance_to_segments_within(polyline, 0..polyline.len().saturating_sub(1), p, limit)
}

/// [`signed_distance_to_polyline_within`] over the segments `segments` of `polyline`
/// (segment `k` from vertex `k` to `k + 1`), ascending: the same where they hold
/// every segment closer to `p` than `limit` (m).
pub fn signed_distance_to_segments_within(
    polyline: &[Vector],
    segments: impl IntoIterator<Item = usize>,
    p: Vector,
    limit: Real,
) -> Real {
    let left_normal = |a: Vector, b: Vector| {
        let ab = (b - a).normalize_or_zero();
        Vector::new(-ab.y, ab.x)
    };
    let mut best = (limit, 1.0);
    for k in segments {
        let (a, b) = (polyline[k], polyline[k + 1]);
        // The box's distance is a lower bound of the segment's; the margin keeps a
        // rounding of either from skipping a segment that the exact test keeps.
        let below = (a.x.min(b.x) - p.x).max(p.x - a.x.max(b.x)).max(0.0);
        let beside = (a.y.min(b.y) - p.y).max(p.y - a.y.max(b.y)).max(0.0);
        if below * below + beside * beside > best.0 * best.0 * (1.0 + 1e-9) {
            continue;
        }
        let ab = b - a;
        let len2 = ab.length_squared();
        if len2 == 0.0 {
            continue;
        }
        let t = ((p - a).dot(ab) / len2).clamp(0.0, 1.0);
        let closest = a + ab * t;
        let distance = (p - closest).length();
        if distance >= best.0 {
            continue;
        }
        let free_end = (t == 0.0 && k == 0) || (t == 1.0 && k + 2 == polyline.len());
        let mut normal = left_normal(a, b);
        if t == 0.0 && k > 0 {
            normal += left_normal(polyline[k - 1], a);
        } else if t == 1.0 && k + 2 < polyline.len() {
            normal += left_normal(b, polyline[k + 2]);
        }
        let side = if !free_end && (p - closest).dot(normal) < 0.0 {
            -1.0
        } else {
            1.0
        };
        best = (distance, side);
    }
    best.0 * best.1
}

/// Even–odd point-in-polygon test (the polygon is closed implicitly).
pub fn polygon_contains(polygon: &[Vector], p: Vector) -> bool {
    let mut inside = false;
    let n = polygon.len();
    for k in 0..n {
        let (a, b) = (polygon[k], polygon[(k + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) {
            let x_cross = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if p.x < x_cross {
                inside = !inside;
            }
        }
    }
    inside
}

/// Signed area (m²) of a polygon: positive when counter-clockwise.
pub fn polygon_area(polygon: &[Vector]) -> Real {
    let n = polygon.len();
    (0..n)
        .map(|k| cross(polygon[k], polygon[(k + 1) % n]))
        .sum::<Real>()
        * 0.5
}

/// Whether two segments properly intersect or touch (excluding shared endpoints of
/// neighbouring edges, which the caller skips).
pub fn segments_intersect(a: Vector, b: Vector, c: Vector, d: Vector) -> bool {
    let d1 = cross(b - a, c - a);
    let d2 = cross(b - a, d - a);
    let d3 = cross(d - c, a - c);
    let d4 = cross(d - c, b - c);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: Vector, q: Vector, r: Vector, o: Real| {
        o == 0.0
            && r.x >= p.x.min(q.x)
            && r.x <= p.x.max(q.x)
            && r.y >= p.y.min(q.y)
            && r.y <= p.y.max(q.y)
    };
    on(a, b, c, d1) || on(a, b, d, d2) || on(c, d, a, d3) || on(c, d, b, d4)
}

/// Whether any two non-adjacent edges of a closed polygon cross.
pub fn polygon_self_intersects(polygon: &[Vector]) -> bool {
    let n = polygon.len();
    for i in 0..n {
        for j in i + 1..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                continue;
            }
            let (a, b) = (polygon[i], polygon[(i + 1) % n]);
            let (c, d) = (polygon[j], polygon[(j + 1) % n]);
            if segments_intersect(a, b, c, d) {
                return true;
            }
        }
    }
    false
}

/// The lattice of a scene: spacing and origin of the cell corners.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice {
    /// Spacing `l0` (m).
    pub spacing: Real,
    /// A cell corner (m); particles sit at `origin + l0 (i + ½, j + ½)`.
    pub origin: Vector,
}

impl Lattice {
    /// Lattice points inside the box `[min, max]`, row by row (ascending y, then x).
    pub fn points_in_box(&self, min: Vector, max: Vector) -> impl Iterator<Item = Vector> + '_ {
        let l0 = self.spacing;
        let i0 = ((min.x - self.origin.x) / l0 - 0.5).ceil() as i64;
        let i1 = ((max.x - self.origin.x) / l0 - 0.5).floor() as i64;
        let j0 = ((min.y - self.origin.y) / l0 - 0.5).ceil() as i64;
        let j1 = ((max.y - self.origin.y) / l0 - 0.5).floor() as i64;
        let origin = self.origin;
        (j0..=j1).flat_map(move |j| {
            (i0..=i1)
                .map(move |i| origin + Vector::new((i as Real + 0.5) * l0, (j as Real + 0.5) * l0))
        })
    }
}

/// Uniform cells over a set of fixed segments, each with the segments that come within
/// `reach` of some point of it: a point's nearby segments in one lookup, instead of a
/// test of every segment. Cells cover the segments' bounding box grown by the reach;
/// a point beyond it, or not finite, has no segment within reach.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SegmentCells {
    origin: Vector,
    /// `1 / cell side` (1/m): a multiplication per query, not two divisions. Its
    /// rounding may put a point on a cell's edge into the cell beside it, which the
    /// half diagonal in the reach covers.
    inverse_cell: Real,
    cells_x: usize,
    cells_y: usize,
    /// `segments[start[c]..start[c + 1]]` are cell `c`'s, ascending.
    start: Vec<u32>,
    segments: Vec<u32>,
}

impl SegmentCells {
    /// Cells of side `cell` (m; larger where they would be more than about a million)
    /// over `segments`, each with the indices of those within `reach` (m) of it, where
    /// `keep(distance_of)` accepts the cell (`distance_of(k)`: segment `k`'s distance
    /// from the cell's centre, m); other cells hold none.
    pub fn new(
        segments: &[(Vector, Vector)],
        reach: Real,
        cell: Real,
        keep: impl Fn(&dyn Fn(usize) -> Real) -> bool,
    ) -> Self {
        let points: Vec<Vector> = segments.iter().flat_map(|&(a, b)| [a, b]).collect();
        if points.is_empty() {
            return Self::default();
        }
        let (lo, hi) = bounding_box(&points);
        let (min, max) = (lo - Vector::splat(reach), hi + Vector::splat(reach));
        let extent = (max - min).max(Vector::splat(cell));
        let cell = cell.max((extent.x * extent.y / 1.0e6).sqrt());
        let cells_x = (extent.x / cell).ceil() as usize;
        let cells_y = (extent.y / cell).ceil() as usize;
        // With a margin, so that rounding never drops a segment that the exact tests of
        // the callers keep.
        let within = (reach + cell * std::f64::consts::FRAC_1_SQRT_2) * (1.0 + 1e-9);
        let mut start = Vec::with_capacity(cells_x * cells_y + 1);
        let mut near = Vec::new();
        start.push(0);
        for c in 0..cells_x * cells_y {
            let centre =
                min + Vector::new((c % cells_x) as Real + 0.5, (c / cells_x) as Real + 0.5) * cell;
            let distance_of = |k: usize| distance_to_segment(centre, segments[k].0, segments[k].1);
            if keep(&distance_of) {
                near.extend(
                    (0..segments.len() as u32).filter(|&k| distance_of(k as usize) <= within),
                );
            }
            start.push(near.len() as u32);
        }
        Self {
            origin: min,
            inverse_cell: 1.0 / cell,
            cells_x,
            cells_y,
            start,
            segments: near,
        }
    }

    /// The segments that may lie within the reach of `p` (every one that does),
    /// ascending.
    #[inline]
    pub fn near(&self, p: Vector) -> &[u32] {
        let rel = (p - self.origin) * self.inverse_cell;
        // `as usize` saturates negatives and NaN to 0: tested first.
        if !(rel.x >= 0.0 && rel.y >= 0.0) {
            return &[];
        }
        let (cx, cy) = (rel.x as usize, rel.y as usize);
        if cx >= self.cells_x || cy >= self.cells_y {
            return &[];
        }
        let c = cy * self.cells_x + cx;
        &self.segments[self.start[c] as usize..self.start[c + 1] as usize]
    }
}

/// Distance (m) from `p` to the segment from `a` to `b`.
pub fn distance_to_segment(p: Vector, a: Vector, b: Vector) -> Real {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length()
}

/// Bounding box of a set of points.
pub fn bounding_box(points: &[Vector]) -> (Vector, Vector) {
    points.iter().fold(
        (
            Vector::splat(Real::INFINITY),
            Vector::splat(Real::NEG_INFINITY),
        ),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    )
}

/// Least-squares intercept `a` and slope `b` of `y = a + b x` through `points` (at
/// least two distinct x).
pub fn least_squares_line(points: &[Vector]) -> (Real, Real) {
    let n = points.len() as Real;
    let mean = points.iter().fold(Vector::ZERO, |s, p| s + *p) / n;
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(sxy, sxx), p| {
        let d = *p - mean;
        (sxy + d.x * d.y, sxx + d.x * d.x)
    });
    let slope = sxy / sxx;
    (mean.y - slope * mean.x, slope)
}

/// The heights (m) at which `polyline` crosses the vertical line at `x`, ascending (a
/// vertical segment on the line is no crossing).
pub fn crossings(polyline: &[Vector], x: Real) -> Vec<Real> {
    let mut heights: Vec<Real> = polyline
        .windows(2)
        .filter_map(|s| {
            let (a, b) = (s[0], s[1]);
            let (lo, hi) = (a.x.min(b.x), a.x.max(b.x));
            (lo <= x && x < hi).then(|| a.y + (b.y - a.y) * (x - a.x) / (b.x - a.x))
        })
        .collect();
    heights.sort_by(Real::total_cmp);
    heights
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limited_distance_is_the_distance_below_its_limit() {
        // A weir-like wall: floor, vertical face, crest, slope down, floor.
        let wall = [
            v(-0.1, 0.0),
            v(0.0, 0.0),
            v(0.0, 0.05),
            v(0.02, 0.05),
            v(0.08, -0.03),
            v(0.2, -0.03),
        ];
        let limit = 0.01;
        let mut near = 0;
        for ix in -130..=230 {
            for iy in -70..=80 {
                let p = v(ix as Real, iy as Real) * 1.0e-3 * 0.9993;
                let exact = signed_distance_to_polyline(&wall, p);
                let limited = signed_distance_to_polyline_within(&wall, p, limit);
                if exact.abs() < limit {
                    assert_eq!(limited, exact, "{p}");
                    near += 1;
                } else {
                    assert_eq!(limited, limit, "{p}");
                }
            }
        }
        assert!(near > 1000, "points near the wall: {near}");
    }

    fn v(x: Real, y: Real) -> Vector {
        Vector::new(x, y)
    }

    #[test]
    fn signed_distance_takes_the_side_of_the_closest_feature() {
        let tank = [v(0.0, 1.0), v(0.0, 0.0), v(1.0, 0.0), v(1.0, 1.0)];
        assert!((signed_distance_to_polyline(&tank, v(0.5, 0.2)) - 0.2).abs() < 1e-12);
        assert!((signed_distance_to_polyline(&tank, v(0.5, -0.15)) + 0.15).abs() < 1e-12);
        // Outside the corner: inside the solid, at the distance to the vertex.
        assert!((signed_distance_to_polyline(&tank, v(-0.03, -0.04)) + 0.05).abs() < 1e-12);
        // Above the top of a wall: open.
        assert!(signed_distance_to_polyline(&tank, v(-0.1, 1.2)) > 0.0);
        // A pit under a slope (Case 1): the slope's extension does not claim the pit.
        let pit = [
            v(0.13, -0.04),
            v(0.42, -0.04),
            v(0.42, -0.01),
            v(0.92, -0.05),
        ];
        let in_pit = signed_distance_to_polyline(&pit, v(0.4185, -0.0289));
        assert!((in_pit - 0.0015).abs() < 1e-12, "{in_pit}");
        let under_slope = signed_distance_to_polyline(&pit, v(0.5, -0.04));
        // 2.36 cm below the slope line at x = 0.5, measured across the 1/12.5 slope.
        let expected = -(0.04 - 0.01 - 0.04 * 0.08 / 0.5) * (0.08f64).atan().cos();
        assert!((under_slope - expected).abs() < 1e-12, "{under_slope}");
    }

    #[test]
    fn tank_corner_is_filled_without_gaps() {
        // Left wall down, floor to the right: solid on the outside of the tank.
        let tank = [v(0.0, 1.0), v(0.0, 0.0), v(1.0, 0.0), v(1.0, 1.0)];
        assert_eq!(depth_behind_polyline(&tank, v(0.5, 0.5)), None); // inside the tank
        let floor = depth_behind_polyline(&tank, v(0.5, -0.15)).unwrap();
        assert!((floor - 0.15).abs() < 1e-12);
        let corner = depth_behind_polyline(&tank, v(-0.03, -0.04)).unwrap();
        assert!((corner - 0.05).abs() < 1e-12);
        // Beyond the free ends of the polyline (above the top of the walls): open.
        assert_eq!(depth_behind_polyline(&tank, v(-0.1, 1.2)), None);
    }

    #[test]
    fn convex_obstacle_corner_takes_the_nearer_face() {
        // A block walked clockwise has its solid on the right, inside.
        let block = [v(0.0, 0.0), v(0.0, 1.0), v(1.0, 1.0), v(1.0, 0.0)];
        let d = depth_behind_polyline(&block, v(0.1, 0.95)).unwrap();
        assert!((d - 0.05).abs() < 1e-12);
    }

    #[test]
    fn point_in_polygon_and_area() {
        let square = [v(0.0, 0.0), v(2.0, 0.0), v(2.0, 1.0), v(0.0, 1.0)];
        assert!(polygon_contains(&square, v(1.0, 0.5)));
        assert!(!polygon_contains(&square, v(2.5, 0.5)));
        assert!((polygon_area(&square) - 2.0).abs() < 1e-12);
        let bow_tie = [v(0.0, 0.0), v(1.0, 1.0), v(1.0, 0.0), v(0.0, 1.0)];
        assert!(polygon_self_intersects(&bow_tie));
        assert!(!polygon_self_intersects(&square));
    }

    #[test]
    fn lattice_fills_a_region_with_area_over_spacing_squared_points() {
        let lattice = Lattice {
            spacing: 0.01,
            origin: Vector::ZERO,
        };
        let n = lattice.points_in_box(v(0.0, 0.0), v(0.4, 0.3)).count();
        assert_eq!(n, 40 * 30);
    }
}
