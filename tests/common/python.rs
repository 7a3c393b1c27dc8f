//! The Python environment of the tests that read our outputs as Foxglove does
//! (`tests/recording.rs`, `tests/live.rs`).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use super::repo_path;

/// The Python of a virtual environment with Foxglove's readers and a WebSocket
/// client (`tools/python/requirements.txt`), made on first use.
pub fn python() -> &'static Path {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| {
        let venv = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("foxglove-venv");
        let python = venv.join("bin/python");
        let ready = |python: &Path| {
            Command::new(python)
                .args([
                    "-c",
                    "import mcap, mcap_protobuf, foxglove_schemas_protobuf, websockets",
                ])
                .status()
                .is_ok_and(|s| s.success())
        };
        if !ready(&python) {
            let status = Command::new("python3")
                .arg("-m")
                .arg("venv")
                .arg(&venv)
                .status()
                .expect("python3 runs");
            assert!(
                status.success(),
                "cannot create a virtual environment at {}",
                venv.display()
            );
            let status = Command::new(&python)
                .args([
                    "-m",
                    "pip",
                    "install",
                    "--quiet",
                    "--disable-pip-version-check",
                    "-r",
                ])
                .arg(repo_path("tools/python/requirements.txt"))
                .status()
                .expect("pip runs");
            assert!(
                status.success(),
                "pip could not install tools/python/requirements.txt"
            );
            assert!(
                ready(&python),
                "the readers do not import after installation"
            );
        }
        python
    })
}
