//! The destruction-limit chart of a two-axis matrix study with `WeirScour`: the scour
//! depth `z_d` over the matrix (discharge × tailwater, as Yamamoto et al. 2018
//! organise the failures of groundsills), each cell coloured and labelled with its
//! value, and the contour where the scour at the apron's end reaches
//! `undermining_depth_m`: the points beyond it undermine the apron. Written as
//! `destruction_limit.svg` and `.png`, and as a table in `study.md`.

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Axis, PointResult, Quantity, Study};

/// Index in `PointResult::values` of the `WeirScour` values.
const DEPTH: usize = 0;
const APRON: usize = 3;

/// The matrix' values on its grid, `[row j (second axis)][column i (first axis)]`,
/// NaN where a point has no result.
struct Grid<'a> {
    columns: &'a Axis,
    rows: &'a Axis,
    depth: Vec<Vec<f64>>,
    apron: Vec<Vec<f64>>,
    undermining: Option<f64>,
}

fn grid<'a>(study: &'a Study, results: &[PointResult]) -> Option<Grid<'a>> {
    let Quantity::WeirScour {
        undermining_depth_m,
        ..
    } = study.quantity
    else {
        return None;
    };
    let [columns, rows] = &study.matrix[..] else {
        return None;
    };
    let nan = vec![vec![f64::NAN; columns.values.len()]; rows.values.len()];
    let (mut depth, mut apron) = (nan.clone(), nan);
    for r in results.iter().filter(|r| r.values.len() > APRON) {
        let (Some(i), Some(j)) = (
            columns.values.iter().position(|&v| v == r.coordinates[0]),
            rows.values.iter().position(|&v| v == r.coordinates[1]),
        ) else {
            continue;
        };
        depth[j][i] = r.values[DEPTH];
        apron[j][i] = r.values[APRON];
    }
    Some(Grid {
        columns,
        rows,
        depth,
        apron,
        undermining: undermining_depth_m,
    })
}

/// The segments (in grid coordinates: column `i`, row `j`) where the field
/// `values[j][i]` crosses `level`, by marching squares with linear interpolation along
/// the cell edges; squares with a NaN corner are skipped, and a saddle is split by the
/// mean of its corners.
pub fn contour_segments(values: &[Vec<f64>], level: f64) -> Vec<[(f64, f64); 2]> {
    let mut segments = Vec::new();
    for j in 0..values.len().saturating_sub(1) {
        for i in 0..values[j].len().saturating_sub(1) {
            // Corners counter-clockwise from (i, j).
            let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            let v = corners.map(|(a, b)| values[b][a]);
            if v.iter().any(|x| x.is_nan()) {
                continue;
            }
            // The crossing on the edge from corner a to corner b, where there is one.
            let crossing = |a: usize, b: usize| -> Option<(f64, f64)> {
                let (va, vb) = (v[a], v[b]);
                if (va >= level) == (vb >= level) {
                    return None;
                }
                let t = (level - va) / (vb - va);
                let (pa, pb) = (corners[a], corners[b]);
                Some((
                    pa.0 as f64 + t * (pb.0 as f64 - pa.0 as f64),
                    pa.1 as f64 + t * (pb.1 as f64 - pa.1 as f64),
                ))
            };
            let points: Vec<(f64, f64)> = (0..4).filter_map(|e| crossing(e, (e + 1) % 4)).collect();
            match points[..] {
                [p, q] => segments.push([p, q]),
                [p, q, r, s] => {
                    // A saddle (corners 0 and 2 on one side, 1 and 3 on the other):
                    // the mean decides which pair joins through the centre; the
                    // other two corners are cut off, each by the segment between
                    // the crossings on its own two edges.
                    let centre_above = v.iter().sum::<f64>() / 4.0 >= level;
                    if centre_above == (v[0] >= level) {
                        // 0 and 2 join: cut off corner 1 (edges 0–1, 1–2) and 3.
                        segments.push([p, q]);
                        segments.push([r, s]);
                    } else {
                        // 1 and 3 join: cut off corner 0 (edges 3–0, 0–1) and 2.
                        segments.push([s, p]);
                        segments.push([q, r]);
                    }
                }
                _ => {}
            }
        }
    }
    // A corner exactly at the level gives a segment of no length.
    segments.retain(|[p, q]| p != q);
    segments
}

/// The matrix as a Markdown table of `z_d` and the apron-end scour (cm), rows from the
/// highest value of the second axis down, as the chart draws them; empty for a study
/// without a two-axis matrix of `WeirScour`.
pub fn markdown(study: &Study, results: &[PointResult]) -> String {
    let Some(grid) = grid(study, results) else {
        return String::new();
    };
    let mut md = format!(
        "\n#### Destruction-limit matrix\n\nz_d / scour at the apron's end (cm); rows {}, columns {}.\n\n| {} \\ {} |",
        grid.rows.name(),
        grid.columns.name(),
        grid.rows.name(),
        grid.columns.name()
    );
    for v in &grid.columns.values {
        md += &format!(" {v} |");
    }
    md += "\n|---|";
    md += &"---:|".repeat(grid.columns.values.len());
    md += "\n";
    for j in (0..grid.rows.values.len()).rev() {
        md += &format!("| {} |", grid.rows.values[j]);
        for i in 0..grid.columns.values.len() {
            let (d, a) = (grid.depth[j][i], grid.apron[j][i]);
            md += &if d.is_nan() {
                " no result |".to_owned()
            } else {
                format!(" {:.1} / {:.1} |", d * 100.0, a * 100.0)
            };
        }
        md += "\n";
    }
    if let Some(level) = grid.undermining {
        md += &format!(
            "\nThe apron's end is undermined (scour there ≥ {:.1} cm) at: {}.\n",
            level * 100.0,
            {
                let mut hit = Vec::new();
                for j in 0..grid.rows.values.len() {
                    for i in 0..grid.columns.values.len() {
                        if grid.apron[j][i] >= level {
                            hit.push(format!(
                                "{}={} {}={}",
                                grid.columns.name(),
                                grid.columns.values[i],
                                grid.rows.name(),
                                grid.rows.values[j]
                            ));
                        }
                    }
                }
                if hit.is_empty() {
                    "none of the points".to_owned()
                } else {
                    hit.join(", ")
                }
            }
        );
    }
    md
}

/// Writes `destruction_limit.svg` and `destruction_limit.png` into `directory` for a
/// two-axis matrix of `WeirScour`; nothing otherwise.
pub fn draw(directory: &Path, study: &Study, results: &[PointResult]) -> Result<()> {
    let Some(grid) = grid(study, results) else {
        return Ok(());
    };
    let size = (900, 640);
    chart(
        &grid,
        &study.name,
        SVGBackend::new(&directory.join("destruction_limit.svg"), size).into_drawing_area(),
    )?;
    chart(
        &grid,
        &study.name,
        BitMapBackend::new(&directory.join("destruction_limit.png"), size).into_drawing_area(),
    )
}

fn chart<B: DrawingBackend>(grid: &Grid, name: &str, area: DrawingArea<B, Shift>) -> Result<()>
where
    B::ErrorType: 'static,
{
    let fail = |e: DrawingAreaErrorKind<B::ErrorType>| anyhow!("{e}");
    area.fill(&WHITE).map_err(fail)?;
    let (nx, ny) = (grid.columns.values.len(), grid.rows.values.len());
    let deepest = grid
        .depth
        .iter()
        .flatten()
        .copied()
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max)
        .max(1e-3);
    let caption = format!(
        "{name}: scour depth z_d (cm){}",
        grid.undermining.map_or(String::new(), |l| format!(
            "; red: apron-end scour {:.1} cm (framed: reached)",
            l * 100.0
        ))
    );
    let mut chart = ChartBuilder::on(&area)
        .caption(caption, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..nx as f64 - 0.5, -0.5..ny as f64 - 0.5)
        .map_err(fail)?;
    let label = |axis: &Axis, k: f64| {
        let k = k.round();
        if (k - k.round()).abs() < 1e-9 && k >= 0.0 && (k as usize) < axis.values.len() {
            format!("{}", axis.values[k as usize])
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nx)
        .y_labels(ny)
        .x_label_formatter(&|k| label(grid.columns, *k))
        .y_label_formatter(&|k| label(grid.rows, *k))
        .x_desc(grid.columns.name())
        .y_desc(grid.rows.name())
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(fail)?;
    for j in 0..ny {
        for i in 0..nx {
            let d = grid.depth[j][i];
            let (x, y) = (i as f64, j as f64);
            let colour = if d.is_finite() {
                ViridisRGB::get_color_normalized(d, 0.0, deepest)
            } else {
                RGBColor(200, 200, 200)
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    colour.filled(),
                )))
                .map_err(fail)?;
            let text = if d.is_finite() {
                format!("{:.1}", d * 100.0)
            } else {
                "no result".to_owned()
            };
            // Dark text on the light end of the scale.
            let ink = if d.is_finite() && d > 0.6 * deepest {
                BLACK
            } else if d.is_finite() {
                WHITE
            } else {
                BLACK
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    text,
                    (x - 0.15, y),
                    ("sans-serif", 18).into_font().color(&ink),
                )))
                .map_err(fail)?;
        }
    }
    if let Some(level) = grid.undermining {
        // The undermined points framed, since on a coarse matrix the contour can
        // shrink to a mark at a point that only just reaches the level.
        for j in 0..ny {
            for i in 0..nx {
                if grid.apron[j][i] >= level {
                    let (x, y) = (i as f64, j as f64);
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x - 0.46, y - 0.46), (x + 0.46, y + 0.46)],
                            RED.stroke_width(2),
                        )))
                        .map_err(fail)?;
                }
            }
        }
        for [p, q] in contour_segments(&grid.apron, level) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![p, q],
                    RED.stroke_width(4),
                )))
                .map_err(fail)?;
        }
    }
    area.present().map_err(fail)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_contour_of_a_plane_is_its_level_line() {
        // v = i + j on a 4 × 4 grid: the level 2.5 runs from (2.5, 0) to (0, 2.5).
        let values: Vec<Vec<f64>> = (0..4)
            .map(|j| (0..4).map(|i| (i + j) as f64).collect())
            .collect();
        let segments = contour_segments(&values, 2.5);
        assert!(!segments.is_empty());
        for [p, q] in &segments {
            for (x, y) in [p, q] {
                assert!((x + y - 2.5).abs() < 1e-12, "({x}, {y}) off the line");
            }
        }
        // The segments join end to end over the grid's diagonal: total length 2.5 √2.
        let length: f64 = segments
            .iter()
            .map(|[p, q]| ((q.0 - p.0).powi(2) + (q.1 - p.1).powi(2)).sqrt())
            .sum();
        assert!((length - 2.5 * 2f64.sqrt()).abs() < 1e-12, "{length}");
        // A saddle whose centre lies below the level: the corners above it are cut
        // off, (0, 0) by the segment from (0.4, 0) to (0, 0.4).
        let saddle = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let cut = contour_segments(&saddle, 0.6);
        assert_eq!(cut.len(), 2, "{cut:?}");
        let near = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() + (a.1 - b.1).abs() < 1e-12;
        assert!(
            cut.iter()
                .any(|[p, q]| near(*p, (0.0, 0.4)) && near(*q, (0.4, 0.0))),
            "{cut:?}"
        );
        // Nothing crosses a level outside the field's range, or a square with a NaN.
        assert!(contour_segments(&values, 10.0).is_empty());
        let mut holed = values.clone();
        holed[1][1] = f64::NAN;
        assert!(contour_segments(&holed, 0.5).is_empty());
    }
}
