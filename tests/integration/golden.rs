//! Ground truth is the stack's behaviour: the same scenario and seed give
//! byte-identical `ground_truth.csv` on any machine load (lockstep). The
//! SHA-256 of each scenario's ground truth is kept in
//! `tests/golden/ground_truth.sha256`; a restructuring that is meant to
//! change no behaviour must leave every line of it as it is, and a
//! deliberate behaviour change updates it in the same commit (say so).

use std::path::Path;

const GOLDEN: &str = include_str!("../golden/ground_truth.sha256");

/// The recorded hash of `scenario`.
fn golden(scenario: &str) -> Option<&'static str> {
    GOLDEN.lines().find_map(|l| {
        let (hash, name) = l.split_once("  ")?;
        (name.trim() == scenario).then_some(hash)
    })
}

/// SHA-256 of a file (coreutils' `sha256sum`, as a user would check it).
fn sha256(path: &Path) -> String {
    let o = std::process::Command::new("sha256sum")
        .arg(path)
        .output()
        .expect("sha256sum (coreutils)");
    assert!(o.status.success(), "sha256sum {}", path.display());
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .next()
        .unwrap_or_default()
        .to_string()
}

/// Asserts that the run in `out` has the recorded ground truth of `scenario`.
pub fn assert_ground_truth(scenario: &str, out: &Path) {
    let want = golden(scenario)
        .unwrap_or_else(|| panic!("{scenario}: no line in tests/golden/ground_truth.sha256"));
    let got = sha256(&out.join("ground_truth.csv"));
    assert_eq!(
        got,
        want,
        "{scenario}: ground truth changed ({}). If the change is meant to \
         change behaviour, put `{got}  {scenario}` into \
         tests/golden/ground_truth.sha256 and say so in the commit",
        out.display()
    );
}

#[test]
fn every_scenario_has_a_golden_hash() {
    for s in [
        "T1",
        "T2",
        "T3",
        "T4",
        "T5",
        "T6",
        "T7",
        "T8",
        "T9",
        "steps",
        "smoke",
        "R1",
        "R2",
        "R3@150s",
        "pen50@150s",
        "T1@sitl",
        "T4@sitl",
        "T8@sitl",
    ] {
        let h = golden(s).unwrap_or_else(|| panic!("{s} missing"));
        assert_eq!(h.len(), 64, "{s}: {h}");
        assert!(h.bytes().all(|b| b.is_ascii_hexdigit()));
    }
}
