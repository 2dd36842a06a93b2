//! A Python virtual environment in the build directory for the Python side
//! of a tool (`bench detector`'s OpenCV) or of the tests, made with
//! `python3 -m venv` and given a requirements file once: no `pip install`
//! into the system Python,
//! which a Debian or Ubuntu refuses (PEP 668). A marker file holds the
//! requirements it was installed with; changed requirements install again.
//! A file lock beside the environment serialises the processes making it
//! (the tests' processes run in parallel; `tests/integration/python.rs`).

use std::path::{Path, PathBuf};
use std::process::Command;

/// Errors of [`ensure`], each naming what to do.
#[derive(Debug, thiserror::Error)]
pub enum PyEnvError {
    /// `python3 -m venv` could not run or failed.
    #[error("{hint}; {venv} is made for tools/python: {said}")]
    Venv {
        hint: &'static str,
        venv: String,
        said: String,
    },
    /// pip could not install the requirements.
    #[error("pip could not install {requirements} into {venv} (the first run needs the package index, or PIP_INDEX_URL / PIP_FIND_LINKS): {said}")]
    Pip {
        requirements: String,
        venv: String,
        said: String,
    },
    /// A file of the environment could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// The build directory of the running binary (`<target>/<profile>/netinspect`
/// → `<target>`), else `target`.
pub fn target_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().and_then(Path::parent).map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("target"))
}

fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
    .trim()
    .to_string()
}

/// The Python of the environment `venv` with `requirements` installed
/// (created and installed on first use).
pub fn ensure(venv: &Path, requirements: &Path) -> Result<PathBuf, PyEnvError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| PyEnvError::Io { path, source }
    };
    let python = venv.join("bin").join("python");
    let marker = venv.join("netinspect-requirements.txt");
    let wanted = std::fs::read_to_string(requirements).map_err(io(requirements))?;
    let ready =
        || python.is_file() && std::fs::read_to_string(&marker).ok().as_deref() == Some(&wanted);
    if ready() {
        return Ok(python);
    }
    // A lock beside it serialises processes (parallel tests) making it.
    let lock_path = venv.with_extension("lock");
    let lock = std::fs::File::create(&lock_path).map_err(io(&lock_path))?;
    lock.lock().map_err(io(&lock_path))?;
    // Another process may have finished it while this one waited.
    if ready() {
        return Ok(python);
    }
    if !python.is_file() {
        let venv_err = |hint, said| PyEnvError::Venv {
            hint,
            venv: venv.display().to_string(),
            said,
        };
        let o = Command::new("python3")
            .args(["-m", "venv"])
            .arg(venv)
            .output()
            .map_err(|e| venv_err("python3 could not be run", e.to_string()))?;
        if !o.status.success() {
            let _ = std::fs::remove_dir_all(venv);
            let said = text(&o);
            let hint = if said.contains("ensurepip") {
                "python3's venv module has no ensurepip: install python3-venv \
                 (Debian/Ubuntu: `apt install python3-venv`)"
            } else {
                "python3 -m venv failed"
            };
            return Err(venv_err(hint, said));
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
        .arg(requirements)
        .output()
        .map_err(io(&python))?;
    if !o.status.success() {
        return Err(PyEnvError::Pip {
            requirements: requirements.display().to_string(),
            venv: venv.display().to_string(),
            said: text(&o),
        });
    }
    std::fs::write(&marker, &wanted).map_err(io(&marker))?;
    Ok(python)
}
