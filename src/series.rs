//! In-memory metrics time series, for tests and studies that drive a simulation
//! without writing files.

use crate::simulation::Simulation;

/// The metrics rows of a run, by column.
#[derive(Clone, Debug, Default)]
pub struct TimeSeries {
    /// Column names (those of `metrics.csv`).
    pub columns: Vec<String>,
    /// One row per output time.
    pub rows: Vec<Vec<f64>>,
}

impl TimeSeries {
    /// Reads a CSV table of numbers with a header line (`metrics.csv`,
    /// `bed_profile.csv`); a cell that is not a number reads as NaN.
    pub fn read_csv(path: &std::path::Path) -> anyhow::Result<Self> {
        use anyhow::Context;
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let mut lines = text.lines();
        let columns = lines
            .next()
            .with_context(|| format!("{} is empty", path.display()))?
            .split(',')
            .map(str::to_owned)
            .collect();
        let rows = lines
            .map(|l| {
                l.split(',')
                    .map(|v| v.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Ok(Self { columns, rows })
    }

    /// Whether the table has the column `name`.
    pub fn has_column(&self, name: &str) -> bool {
        self.columns.iter().any(|c| c == name)
    }

    /// A column's values.
    ///
    /// # Panics
    /// If there is no such column.
    pub fn column(&self, name: &str) -> Vec<f64> {
        let k = self
            .columns
            .iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("no metrics column `{name}`"));
        self.rows.iter().map(|r| r[k]).collect()
    }

    /// Mean of a column over the rows with `from <= time_s < to`, `None` if there are
    /// none.
    pub fn mean_between(&self, name: &str, from: f64, to: f64) -> Option<f64> {
        let picked: Vec<f64> = self
            .column("time_s")
            .into_iter()
            .zip(self.column(name))
            .filter(|(t, _)| *t >= from && *t < to)
            .map(|(_, v)| v)
            .collect();
        (!picked.is_empty()).then(|| picked.iter().sum::<f64>() / picked.len() as f64)
    }

    /// A column linearly interpolated at time `t` (s), `None` outside the run.
    pub fn at_time(&self, name: &str, t: f64) -> Option<f64> {
        let time = self.column("time_s");
        let v = self.column(name);
        let k = time.windows(2).position(|w| w[0] <= t && t <= w[1])?;
        Some(v[k] + (v[k + 1] - v[k]) * (t - time[k]) / (time[k + 1] - time[k]))
    }
}

/// Steps `simulation` to `until_s`, observing at t = 0 and every output interval;
/// stops early (returning what it has) if the run becomes unstable.
pub fn simulate(simulation: &mut Simulation, until_s: f64) -> TimeSeries {
    let mut clock = crate::simulation::OutputClock::new(simulation, until_s);
    let columns = simulation.observe().columns().to_vec();
    let mut rows = vec![simulation.metrics().values().to_vec()];
    while !clock.done(simulation) && simulation.instability().is_none() {
        simulation.step();
        if clock.output_due(simulation) {
            rows.push(simulation.observe().values().to_vec());
        }
    }
    TimeSeries { columns, rows }
}
