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
    let venv = target_dir().join("py-venv");
    let python = venv.join("bin").join("python");
    let marker = venv.join("netinspect-requirements.txt");
    let wanted = std::fs::read_to_string(REQUIREMENTS)
        .map_err(|e| format!("reading {REQUIREMENTS}: {e}"))?;
    let ready =
        || python.is_file() && std::fs::read_to_string(&marker).ok() == Some(wanted.clone());
    if ready() {
        return Ok(python);
    }
    let lock_path = target_dir().join("py-venv.lock");
    let lock = std::fs::File::create(&lock_path)
        .map_err(|e| format!("creating {}: {e}", lock_path.display()))?;
    lock.lock()
        .map_err(|e| format!("locking {}: {e}", lock_path.display()))?;
    // Another test process may have finished it while this one waited.
    if ready() {
        return Ok(python);
    }
    if !python.is_file() {
        let o = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .output()
            .map_err(|e| format!("running python3 -m venv (the tests need python3): {e}"))?;
        if !o.status.success() {
            // Leave no half-made environment behind for the next run.
            let _ = std::fs::remove_dir_all(&venv);
            // Debian's venv prints the missing-ensurepip notice on stdout.
            let said = super::text(&o);
            let hint = if said.contains("ensurepip") {
                "python3's venv module has no ensurepip: install the package \
                 python3-venv (Debian/Ubuntu: `apt install python3-venv`, or \
                 python3.X-venv for your python3 version)"
            } else {
                "python3 -m venv failed"
            };
            return Err(format!(
                "{hint}; the tests create {} for tools/python: {said}",
                venv.display()
            ));
        }
    }
    let o = Command::new(&python)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-r",
        ])
        .arg(REQUIREMENTS)
        .output()
        .map_err(|e| format!("running {} -m pip: {e}", python.display()))?;
    if !o.status.success() {
        return Err(format!(
            "pip could not install {REQUIREMENTS} into {} (the first run needs \
             the package index, or PIP_INDEX_URL / PIP_FIND_LINKS): {}",
            venv.display(),
            super::text(&o)
        ));
    }
    std::fs::write(&marker, &wanted).map_err(|e| format!("writing {}: {e}", marker.display()))?;
    Ok(python)
}
