//! A one-at-a-time sensitivity study (`sensitivity: Sensitivity(baseline: …,
//! ensemble: […])` with `WeirScour`): each point names the `parameter` it varies,
//! and the report gives, per parameter, the change of `z_d` and `L` from the
//! baseline run, sorted by its size: a tornado chart (`tornado.svg` and `.png`), and its table
//! in `study.md`.
//!
//! The flow is chaotic, so a change is read against the ensemble's: runs that differ
//! from the baseline at round-off only (viscosity × (1 + k 10⁻⁷)). A parameter whose
//! changes lie inside the ensemble's range cannot be told from that noise by one run
//! each; the chart draws the range as a grey band, the table says which changes lie
//! beyond it.

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{PointResult, Quantity, Sensitivity, Study};

/// The values the chart compares: `WeirScour`'s `z_d` and `L` (indices in
/// `PointResult::values`), drawn in cm.
const COMPARED: [(usize, &str); 2] = [(0, "z_d"), (1, "L")];
const CM: f64 = 100.0;

/// A change within this of the ensemble's range counts as inside it (m): `z_d` and
/// `L` step by grain layers and bins of millimetres, so that a run on the same layer
/// as the ensemble's extreme differs from it by the grains' positions only.
pub const EDGE_M: f64 = 1e-3;

/// One point's change from the baseline (m), per compared value.
#[derive(Clone, Debug, PartialEq)]
pub struct Change {
    /// The point's label.
    pub label: String,
    /// The change of each compared value (NaN where the point has no result).
    pub delta: [f64; 2],
}

/// The changes that one parameter's points make.
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterEffect {
    /// The parameter's name.
    pub parameter: String,
    /// Its points, in the study's order.
    pub changes: Vec<Change>,
}

impl ParameterEffect {
    /// The largest change of value `k` in size (0 where none has a result).
    pub fn largest(&self, k: usize) -> f64 {
        self.changes
            .iter()
            .map(|c| c.delta[k].abs())
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max)
    }
}

/// The tornado: the baseline's values, the ensemble's range of changes and each
/// parameter's changes.
#[derive(Clone, Debug, PartialEq)]
pub struct Tornado {
    /// The baseline's compared values (m).
    pub baseline: [f64; 2],
    /// Least and largest change of each value over the ensemble, the baseline
    /// included (0, 0 without an ensemble).
    pub ensemble: [(f64, f64); 2],
    /// How many runs the ensemble has with a result, the baseline included.
    pub ensemble_runs: usize,
    /// Each parameter's changes, in the order the parameters first appear.
    pub parameters: Vec<ParameterEffect>,
}

impl Tornado {
    /// The parameters' indices sorted by their largest change of value `k`, largest
    /// first (ties in the study's order).
    pub fn order(&self, k: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.parameters.len()).collect();
        order.sort_by(|&a, &b| {
            self.parameters[b]
                .largest(k)
                .total_cmp(&self.parameters[a].largest(k))
        });
        order
    }

    /// Whether a change of value `k` lies outside the ensemble's range by more than
    /// [`EDGE_M`].
    pub fn beyond_ensemble(&self, k: usize, delta: f64) -> bool {
        let (lo, hi) = self.ensemble[k];
        delta < lo - EDGE_M || delta > hi + EDGE_M
    }
}

/// The tornado of a sensitivity study, from its points' results; `None` for a study
/// without `sensitivity` or whose baseline has no result.
pub fn tornado(study: &Study, results: &[PointResult]) -> Option<Tornado> {
    let sensitivity = study.sensitivity.as_ref()?;
    let values = |r: &PointResult| -> Option<[f64; 2]> {
        (r.values.len() > 1).then(|| COMPARED.map(|(k, _)| r.values[k]))
    };
    let baseline = results
        .iter()
        .find(|r| r.label == sensitivity.baseline)
        .and_then(values)?;
    let delta = |r: &PointResult| -> [f64; 2] {
        values(r).map_or([f64::NAN; 2], |v| [v[0] - baseline[0], v[1] - baseline[1]])
    };
    let members: Vec<[f64; 2]> = results
        .iter()
        .filter(|r| sensitivity.ensemble.contains(&r.label))
        .filter_map(|r| values(r).map(|_| delta(r)))
        .chain([[0.0; 2]])
        .collect();
    let ensemble = [0, 1].map(|k| {
        members.iter().fold((0.0_f64, 0.0_f64), |(lo, hi), d| {
            (lo.min(d[k]), hi.max(d[k]))
        })
    });
    let mut parameters: Vec<ParameterEffect> = Vec::new();
    for r in results {
        let Some(parameter) = &r.parameter else {
            continue;
        };
        let change = Change {
            label: r.label.clone(),
            delta: delta(r),
        };
        match parameters.iter_mut().find(|p| &p.parameter == parameter) {
            Some(effect) => effect.changes.push(change),
            None => parameters.push(ParameterEffect {
                parameter: parameter.clone(),
                changes: vec![change],
            }),
        }
    }
    Some(Tornado {
        baseline,
        ensemble,
        ensemble_runs: members.len(),
        parameters,
    })
}

/// Checks a study's sensitivity section against its points: the quantity is
/// `WeirScour`, the baseline and the ensemble name points, and the baseline and
/// ensemble vary no parameter.
pub fn check(study: &Study, sensitivity: &Sensitivity) -> Result<(), String> {
    if !matches!(study.quantity, Quantity::WeirScour { .. }) {
        return Err("`sensitivity` compares z_d and L: it needs the quantity `WeirScour`".into());
    }
    let points = study.all_points();
    let find = |label: &str| points.iter().find(|(p, _)| p.label == label);
    for label in std::iter::once(&sensitivity.baseline).chain(&sensitivity.ensemble) {
        match find(label) {
            None => {
                return Err(format!(
                    "`sensitivity` names the point `{label}`, which the study does not have"
                ));
            }
            Some((point, _)) if point.parameter.is_some() => {
                return Err(format!(
                    "the point `{label}` is the baseline or in the ensemble of `sensitivity`: it cannot also vary a `parameter`"
                ));
            }
            Some(_) => {}
        }
    }
    if !points.iter().any(|(p, _)| p.parameter.is_some()) {
        return Err("`sensitivity`: no point names the `parameter` it varies".into());
    }
    Ok(())
}

/// The tornado's table for `study.md` (empty without one).
pub fn markdown(study: &Study, results: &[PointResult]) -> String {
    let Some(tornado) = tornado(study, results) else {
        return String::new();
    };
    let sensitivity = study.sensitivity.as_ref().expect("a tornado has one");
    let cm = |m: f64| {
        if m.is_finite() {
            format!("{:+.1}", m * CM)
        } else {
            "–".to_owned()
        }
    };
    let mut md = format!(
        "\n### Sensitivity, one parameter at a time\n\n\
         Changes from `{}` (z_d {:.1} cm, L {:.1} cm), sorted by the largest change of z_d. \
         The ensemble ({} runs at round-off, the baseline included) spans z_d {} to {} cm \
         and L {} to {} cm about it: a change inside that range cannot be told from the \
         flow's chaos by one run (beyond it by more than 1 mm: *).\n\n\
         | parameter | point | Δz_d (cm) | ΔL (cm) |\n|---|---|---:|---:|\n",
        sensitivity.baseline,
        tornado.baseline[0] * CM,
        tornado.baseline[1] * CM,
        tornado.ensemble_runs,
        cm(tornado.ensemble[0].0),
        cm(tornado.ensemble[0].1),
        cm(tornado.ensemble[1].0),
        cm(tornado.ensemble[1].1),
    );
    for p in tornado.order(0) {
        let effect = &tornado.parameters[p];
        for change in &effect.changes {
            let mark = |k: usize| {
                let d = change.delta[k];
                let star = if d.is_finite() && tornado.beyond_ensemble(k, d) {
                    " *"
                } else {
                    ""
                };
                format!("{}{star}", cm(d))
            };
            md += &format!(
                "| {} | {} | {} | {} |\n",
                effect.parameter,
                change.label,
                mark(0),
                mark(1)
            );
        }
    }
    md
}

/// Writes `tornado.svg` and `tornado.png` into `directory`: one panel per compared
/// value, the parameters sorted by their largest change, a bar per point from the
/// baseline to its value, and the ensemble's range as a grey band. Nothing without a
/// tornado.
pub fn draw(directory: &Path, study: &Study, results: &[PointResult]) -> Result<()> {
    let Some(tornado) = tornado(study, results) else {
        return Ok(());
    };
    let size = (1200, 110 + 52 * tornado.parameters.len() as u32);
    chart(
        &tornado,
        SVGBackend::new(&directory.join("tornado.svg"), size).into_drawing_area(),
    )?;
    chart(
        &tornado,
        BitMapBackend::new(&directory.join("tornado.png"), size).into_drawing_area(),
    )
}

fn chart<B: DrawingBackend>(tornado: &Tornado, area: DrawingArea<B, Shift>) -> Result<()>
where
    B::ErrorType: 'static,
{
    let rows = tornado.parameters.len();
    area.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let panels = area.split_evenly((1, COMPARED.len()));
    let colors = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
    ];
    for (k, panel) in panels.iter().enumerate() {
        let (_, name) = COMPARED[k];
        let order = tornado.order(k);
        let reach = tornado.parameters.iter().map(|p| p.largest(k)).fold(
            tornado.ensemble[k].0.abs().max(tornado.ensemble[k].1.abs()),
            f64::max,
        ) * CM;
        // Room beside the longest bar for its label.
        let reach = if reach > 0.0 { reach * 1.8 } else { 1.0 };
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "{name}: change from the default ({:.1} cm)",
                    tornado.baseline[k] * CM
                ),
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(10)
            .build_cartesian_2d(-reach..reach, -0.5..rows as f64 - 0.5)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .light_line_style(WHITE)
            .disable_y_mesh()
            .y_labels(0)
            .x_desc(format!("Δ{name} (cm)"))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        let (lo, hi) = tornado.ensemble[k];
        chart
            .draw_series([Rectangle::new(
                [(lo * CM, -0.5), (hi * CM, rows as f64 - 0.5)],
                RGBColor(210, 210, 210).filled(),
            )])
            .map_err(|e| anyhow!("{e}"))?
            .label(format!("ensemble, {} runs", tornado.ensemble_runs))
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 16, y + 5)],
                    RGBColor(210, 210, 210).filled(),
                )
            });
        for (row, &p) in order.iter().enumerate() {
            let effect = &tornado.parameters[p];
            // The largest change at the top.
            let y = (rows - 1 - row) as f64;
            chart
                .draw_series([Text::new(
                    effect.parameter.clone(),
                    (-reach * 0.97, y + 0.48),
                    ("sans-serif", 14),
                )])
                .map_err(|e| anyhow!("{e}"))?;
            let n = effect.changes.len().max(1) as f64;
            for (j, change) in effect.changes.iter().enumerate() {
                let d = change.delta[k] * CM;
                if !d.is_finite() {
                    continue;
                }
                // Below the parameter's name, which takes the row's top quarter.
                let top = y + 0.15 - 0.55 * j as f64 / n;
                let bottom = top - 0.45 / n;
                let color = colors[j % colors.len()];
                chart
                    .draw_series([Rectangle::new([(0.0, bottom), (d, top)], color.filled())])
                    .map_err(|e| anyhow!("{e}"))?;
                let at = if d >= 0.0 {
                    d + reach * 0.02
                } else {
                    -reach * 0.02
                };
                let label = format!("{} ({d:+.1})", change.label);
                // Labels of a negative bar sit left of zero, right-aligned by eye:
                // shifted by their length in characters.
                let x = if d >= 0.0 {
                    at
                } else {
                    d - reach * 0.02 - label.chars().count() as f64 * reach * 0.021
                };
                chart
                    .draw_series([Text::new(label, (x, top + 0.02), ("sans-serif", 12))])
                    .map_err(|e| anyhow!("{e}"))?;
            }
        }
        chart
            .draw_series([PathElement::new(
                [(0.0, -0.5), (0.0, rows as f64 - 0.5)],
                BLACK.stroke_width(1),
            )])
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE)
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    area.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(label: &str, parameter: Option<&str>, z: f64, l: f64) -> PointResult {
        PointResult {
            label: label.into(),
            parameter: parameter.map(str::to_owned),
            settings: String::new(),
            spacing_m: 0.005,
            error: 0.0,
            values: if z.is_nan() {
                vec![]
            } else {
                vec![z, l, f64::NAN, 0.0]
            },
            error_to_finest: f64::NAN,
            wall_time_s: 1.0,
            particle_steps: 1.0,
            peak_memory_bytes: None,
            status: "completed".into(),
            coordinates: vec![],
            directory: String::new(),
        }
    }

    fn study() -> Study {
        ron::from_str(
            r#"Study(name: "s", scene: "x.ron", quantity: WeirScour(),
                sensitivity: Some(Sensitivity(baseline: "base", ensemble: ["e1", "e2"])),
                points: [StudyPoint(label: "base"), StudyPoint(label: "e1"), StudyPoint(label: "e2"),
                    StudyPoint(label: "a-", parameter: Some("a")), StudyPoint(label: "a+", parameter: Some("a")),
                    StudyPoint(label: "b+", parameter: Some("b"))])"#,
        )
        .unwrap()
    }

    #[test]
    fn changes_are_taken_from_the_baseline_grouped_and_sorted() {
        let results = [
            result("base", None, 0.06, 0.50),
            result("e1", None, 0.062, 0.48),
            result("e2", None, 0.059, 0.51),
            result("a-", Some("a"), 0.05, 0.50),
            result("a+", Some("a"), f64::NAN, f64::NAN),
            result("b+", Some("b"), 0.09, 0.45),
        ];
        let t = tornado(&study(), &results).unwrap();
        assert_eq!(t.baseline, [0.06, 0.50]);
        assert_eq!(t.ensemble_runs, 3);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(t.ensemble[0].0, -0.001) && close(t.ensemble[0].1, 0.002));
        assert!(close(t.ensemble[1].0, -0.02) && close(t.ensemble[1].1, 0.01));
        assert_eq!(t.parameters.len(), 2);
        assert_eq!(t.parameters[0].parameter, "a");
        assert!(close(t.parameters[0].changes[0].delta[0], -0.01));
        assert!(
            t.parameters[0].changes[1].delta[0].is_nan(),
            "no result: no change"
        );
        // z_d: b (+3 cm) before a (−1 cm); L: b (−5 cm) before a (0).
        assert_eq!(t.order(0), [1, 0]);
        assert_eq!(t.order(1), [1, 0]);
        assert!(t.beyond_ensemble(0, 0.03) && !t.beyond_ensemble(0, 0.0015));
        // On the edge of the range, within a millimetre: inside.
        assert!(!t.beyond_ensemble(0, 0.0029) && t.beyond_ensemble(0, 0.0031));
        let md = markdown(&study(), &results);
        let b = md
            .find("| b | b+ | +3.0 * | -5.0 * |")
            .expect("b's row, beyond the ensemble");
        let a = md.find("| a | a- | -1.0 * | +0.0 |").expect("a's row");
        assert!(b < a, "sorted by the change of z_d:\n{md}");
        assert!(md.contains("| a | a+ | – | – |"));
    }

    #[test]
    fn no_tornado_without_a_baseline_result() {
        let results = [result("base", None, f64::NAN, f64::NAN)];
        assert!(tornado(&study(), &results).is_none());
        assert!(markdown(&study(), &results).is_empty());
    }

    #[test]
    fn a_sensitivity_section_must_name_points_and_a_parameter() {
        let mut s = study();
        assert!(check(&s, s.sensitivity.as_ref().unwrap()).is_ok());
        s.sensitivity.as_mut().unwrap().baseline = "nothing".into();
        let e = check(&s, s.sensitivity.as_ref().unwrap()).unwrap_err();
        assert!(e.contains("`nothing`"), "{e}");
        let mut s = study();
        s.sensitivity.as_mut().unwrap().ensemble.push("a-".into());
        let e = check(&s, s.sensitivity.as_ref().unwrap()).unwrap_err();
        assert!(e.contains("cannot also vary"), "{e}");
    }

    #[test]
    fn the_tornado_chart_draws_every_parameter_and_point() {
        let results = [
            result("base", None, 0.06, 0.50),
            result("e1", None, 0.062, 0.48),
            result("a-", Some("a"), 0.05, 0.50),
            result("b+", Some("b"), 0.09, 0.45),
        ];
        let dir = std::env::temp_dir().join(format!("scour-tornado-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        draw(&dir, &study(), &results).unwrap();
        let svg = std::fs::read_to_string(dir.join("tornado.svg")).unwrap();
        for text in [
            "z_d: change from the default (6.0 cm)",
            "L: change",
            "a- (-1.0)",
            "b+ (+3.0)",
            "b+ (-5.0)",
            "ensemble, 2 runs",
        ] {
            assert!(svg.contains(text), "`{text}` missing from the chart");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
