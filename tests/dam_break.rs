//! Dam break of Koshizuka & Oka (1996), scenes/dam_break.ron at its default
//! resolution L/20: the surge front x/L against T = t √(2g/L).
//!
//! Reference data: `data/dam_break_koshizuka_oka_1996.csv`, embedded as
//! `scour::study::KOSHIZUKA_OKA_1996` (Koshizuka, S. and
//! Oka, Y. (1996), Nuclear Science and Engineering 123: 421–434, as digitised in the
//! PySPH examples). Tolerance: the median of an ensemble within 15 % for T ≤ 3
//! ([`ENSEMBLE`]). A nearly inviscid scheme runs
//! ahead of the measured front (gate opening and floor friction slow the experiment):
//! the test prints the gap at every data point.

mod common;

use common::{
    median_and_range, perturb_viscosity, repo_path, run_outputs, scene, scratch_dir, simulate,
    with_threads,
};
use scour::study::{KOSHIZUKA_OKA_1996, koshizuka_oka};

const COLUMN_WIDTH_M: f64 = 0.146;

#[test]
fn the_embedded_reference_data_is_the_repository_file_and_names_its_source() {
    let path = repo_path("data/dam_break_koshizuka_oka_1996.csv");
    let file = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("reference data {} missing: {e}", path.display()));
    assert_eq!(
        KOSHIZUKA_OKA_1996, file,
        "the embedded table differs from data/"
    );
    let source = file.lines().next().unwrap_or_default();
    assert!(
        source.starts_with('#') && source.contains("Koshizuka & Oka (1996)"),
        "the file's first line must name its source, found {source:?}"
    );
    let points = koshizuka_oka();
    assert!(
        points.len() >= 8 && points.windows(2).all(|w| w[0].0 < w[1].0),
        "{} points, times not ascending",
        points.len()
    );
}

/// Runs whose kinematic viscosity differs by `k × 1e-7` of itself, `k = 0..9`.
///
/// Past T ≈ 2 the leading particle of the front is chaotic: a change of the bits
/// alone moves it by several per cent. Measured on scenes/dam_break.ron with the
/// viscosity perturbed so (a change that no physics can see), the front at T = 2.72
/// read between +7.7 % and +17.1 % of the data in nine runs, three of them beyond
/// 15 %, with the same code. One run's gap says more about its bits than about the
/// model; the median of the nine says what the model does.
const ENSEMBLE: usize = 9;

#[test]
fn surge_front_within_15_percent_of_koshizuka_oka_up_to_t_3() {
    let time_scale = (2.0 * 9.81 / COLUMN_WIDTH_M).sqrt();
    let data: Vec<(f64, f64)> = koshizuka_oka()
        .into_iter()
        .filter(|(t, _)| *t <= 3.0)
        .collect();
    let fronts: Vec<Vec<f64>> = (0..ENSEMBLE)
        .map(|k| {
            let mut source = scene("scenes/dam_break.ron");
            perturb_viscosity(&mut source, k);
            let (_, series) = with_threads(2, || simulate(source, 0.3));
            data.iter()
                .map(|(t_dimensionless, _)| {
                    series
                        .at_time("front_x_m", t_dimensionless / time_scale)
                        .unwrap()
                        / COLUMN_WIDTH_M
                })
                .collect()
        })
        .collect();
    println!("   T     Z exp   Z sim (median of {ENSEMBLE}; range)   gap of the median");
    let mut worst: f64 = 0.0;
    for (point, &(t_dimensionless, z_exp)) in data.iter().enumerate() {
        let (median, low, high) = median_and_range(fronts.iter().map(|run| run[point]).collect());
        let gap = (median - z_exp) / z_exp;
        println!(
            "  {t_dimensionless:.3}  {z_exp:.3}  {median:.3} ({low:.3}–{high:.3})  {:+.1} %",
            gap * 100.0
        );
        worst = worst.max(gap.abs());
    }
    assert!(
        worst < 0.15,
        "surge front off the data by {:.1} %",
        worst * 100.0
    );
}

/// The same run with one and with two threads writes the same bytes.
#[test]
fn metrics_are_byte_identical_with_one_and_two_threads() {
    let dir = scratch_dir("dam_break_threads");
    let [one, two] = [1, 2].map(|threads| {
        run_outputs(
            "scenes/dam_break.ron",
            0.1,
            threads,
            &dir.join(format!("threads{threads}")),
            &["metrics.csv"],
        )
    });
    assert!(one[0].len() > 1000);
    assert!(one == two, "metrics.csv differs between 1 and 2 threads");
}
