//! The row of scalar metrics written at every output time.

use bevy_ecs::prelude::*;

/// Named scalar columns of `metrics.csv`; plug-ins register theirs while the
/// simulation is built, systems set the values at output times.
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Metrics {
    columns: Vec<String>,
    values: Vec<f64>,
}

impl Metrics {
    /// Adds a column (no-op if it exists) and returns its index.
    pub fn register(&mut self, name: &str) -> usize {
        if let Some(k) = self.columns.iter().position(|c| c == name) {
            return k;
        }
        self.columns.push(name.to_owned());
        self.values.push(f64::NAN);
        self.columns.len() - 1
    }

    /// Sets a registered column.
    ///
    /// # Panics
    /// If `name` was never registered: a plug-in bug, not a user error.
    pub fn set(&mut self, name: &str, value: f64) {
        let k = self
            .columns
            .iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("metrics column `{name}` was not registered"));
        self.values[k] = value;
    }

    /// Value of a column.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.columns
            .iter()
            .position(|c| c == name)
            .map(|k| self.values[k])
    }

    /// The column names, in order.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// The current values, in column order.
    pub fn values(&self) -> &[f64] {
        &self.values
    }
}
