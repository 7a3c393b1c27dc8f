//! Errors of the engine.

use std::path::PathBuf;

/// A scene that cannot be run. The message names the file, the line and column where
/// they are known, and the field path.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    // The OS error is this error's message, not its `source`: a caller printing the
    // chain (`{:#}`) would show it twice.
    #[error("{file}: cannot read the scene: {error}")]
    Io {
        /// The scene file.
        file: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// RON syntax error, unknown field, wrong type, missing field.
    #[error("{file}:{line}:{column}: {message}")]
    Syntax {
        /// The scene file.
        file: PathBuf,
        /// Line (1-based).
        line: usize,
        /// Column (1-based).
        column: usize,
        /// What the parser said.
        message: String,
    },
    /// A value that parses but cannot be simulated.
    #[error("{file}{}: field `{field}`: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The scene file.
        file: PathBuf,
        /// Line of the field, when it is written in the file.
        line: Option<usize>,
        /// Field path, e.g. `numerics.particle_spacing_m`.
        field: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A `--set KEY=VALUE` override that does not apply.
    #[error("--set {assignment}: {message}")]
    Override {
        /// The override as given.
        assignment: String,
        /// What is wrong.
        message: String,
    },
}
