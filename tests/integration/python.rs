//! The Python side of the tests. The tools in `tools/python` run in a virtual
//! environment inside the build directory (`target/py-venv`), created with
//! `python3 -m venv` and given `tools/python/requirements.txt` once, so the
//! tests need neither a `pip install` into the system Python (refused on a
//! PEP 668 "externally managed" Debian or Ubuntu) nor a step before
//! `cargo test`. A marker file in the environment holds the requirements it
//! was installed with; a changed requirements file installs again. A file
//! lock next to it serialises test processes (and `OnceLock` the threads of
//! one), so parallel tests create it once.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The requirements of the Python tools.
const REQUIREMENTS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tools/python/requirements.txt");

/// A command running the virtual environment's Python (created on first use).
pub fn python() -> Command {
    static PYTHON: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match PYTHON.get_or_init(prepare) {
        Ok(p) => Command::new(p),
        Err(e) => panic!("{e}"),
    }
}

/// The build directory: `<target>/<profile>/netinspect` → `<target>`.
fn target_dir() -> PathBuf {
    let exe = Path::new(env!("CARGO_BIN_EXE_netinspect"));
    exe.parent()
        .and_then(Path::parent)
        .map_or_else(|| PathBuf::from("target"), Path::to_path_buf)
}

fn prepare() -> Result<PathBuf, String> {
    netinspect_tools::pyenv::ensure(&target_dir().join("py-venv"), Path::new(REQUIREMENTS))
        .map_err(|e| e.to_string())
}
