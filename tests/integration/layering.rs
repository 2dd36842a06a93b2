//! The layering of the crates (ARCHITECTURE.md §9), checked on the tree:
//!
//! - `shared_types` imports no crate of ours; `config` only `shared_types`;
//! - `libraries/*` import `shared_types`, `config` and other libraries,
//!   never a process crate;
//! - `processes/*` import those, and another process crate only in their
//!   tests (dev-dependencies);
//! - `tools` and the CLI may use the process crates' libraries, never a
//!   `process` module (a process's wiring is its binary's business).

use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The `netinspect-*` / `shared_types` crates a manifest's
/// `[dependencies]` (not dev-dependencies) name.
fn deps(manifest: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(manifest).unwrap();
    let doc: toml::Table = text.parse().unwrap();
    doc.get("dependencies")
        .and_then(|d| d.as_table())
        .map(|t| {
            t.keys()
                .filter(|k| k.starts_with("netinspect-") || *k == "shared_types")
                .cloned()
                .collect()
        })
        .unwrap_or_default()
}

fn crates_in(dir: &str) -> Vec<(String, PathBuf)> {
    let mut v: Vec<(String, PathBuf)> = std::fs::read_dir(Path::new(ROOT).join(dir))
        .unwrap()
        .flatten()
        .map(|e| e.path().join("Cargo.toml"))
        .filter(|p| p.is_file())
        .map(|p| {
            let doc: toml::Table = std::fs::read_to_string(&p).unwrap().parse().unwrap();
            let name = doc["package"]["name"].as_str().unwrap().to_string();
            (name, p)
        })
        .collect();
    v.sort();
    v
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn each_layer_imports_only_the_layers_below_it() {
    let libraries = crates_in("libraries");
    let processes = crates_in("processes");
    assert_eq!(libraries.len(), 10, "{libraries:?}");
    assert_eq!(processes.len(), 7, "{processes:?}");
    let process_names: Vec<&str> = processes.iter().map(|(n, _)| n.as_str()).collect();
    assert!(deps(&Path::new(ROOT).join("shared_types/Cargo.toml")).is_empty());
    assert_eq!(
        deps(&Path::new(ROOT).join("config/Cargo.toml")),
        ["shared_types"]
    );
    for (name, manifest) in &libraries {
        for d in deps(manifest) {
            assert!(
                !process_names.contains(&d.as_str()),
                "library {name} depends on the process crate {d}"
            );
        }
    }
    for (name, manifest) in &processes {
        for d in deps(manifest) {
            assert!(
                !process_names.contains(&d.as_str()),
                "process {name} depends on the process crate {d} (only its tests may)"
            );
        }
    }
}

#[test]
fn tools_and_the_cli_never_import_a_process_module() {
    let crates = [
        "netinspect_plant",
        "netinspect_sonar",
        "netinspect_detector",
        "netinspect_guidance",
        "netinspect_control",
        "netinspect_launcher",
    ];
    let mut files = Vec::new();
    rust_files(&Path::new(ROOT).join("tools/src"), &mut files);
    rust_files(&Path::new(ROOT).join("src/cli"), &mut files);
    assert!(files.len() > 5, "{files:?}");
    let mut found = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for c in crates {
            for pat in [format!("{c}::process::"), format!("{c}::process;")] {
                if text.contains(&pat) {
                    found.push(format!("{}: {pat}", f.display()));
                }
            }
        }
    }
    assert!(found.is_empty(), "{found:#?}");
}
