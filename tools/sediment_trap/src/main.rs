//! `scour` with the `sediment_trap` plug-in registered: the same command line
//! (`run`, `check`), one more effect.

use std::process::ExitCode;

fn main() -> ExitCode {
    scour::cli::main(scour_sediment_trap::registry())
}
