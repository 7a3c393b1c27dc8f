//! The `scour` command line with the built-in effects (see [`scour::cli`]).

use std::process::ExitCode;

fn main() -> ExitCode {
    scour::cli::main(scour::plugin::Registry::with_builtin_effects())
}
