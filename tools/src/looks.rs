//! `netinspect looks`: perception on images made another way (issue 36
//! item 1). The simulator renders the same scenes under a family of looks
//! it does not use by default — display law, dynamic range, gain, gamma,
//! TVG, pulse shape, speckle correlation, vertical beam width, noise,
//! volume reverberation and its patchiness, and mixtures of them — and the
//! detector runs on each exactly as in `accuracy` (the map's prior, then
//! its own track; every pose rendered once more without the pen). Per
//! look: the share of frames with the net in view reported valid, the
//! distance bias (median signed error of the corrected distance, Eq. 6.13
//! against Eq. 6.11), the share of the post circle's valid centres more
//! than 0.5 m off, and the share of frames without a net reported valid.
//!
//! The detector's parameters are never changed per look: the point is a
//! method that holds on images it was not tuned to.

use crate::accuracy::{in_parallel, run_row, FrameResult, Prior};
use anyhow::{Context, Result};
use netinspect_config::Config;
use serde::Serialize;
use serde_json::{json, Value};

/// The goals of issue 36 for every look.
pub const GOAL_VALID_PCT: f64 = 95.0;
/// |bias| at most this, m.
pub const GOAL_BIAS_M: f64 = 0.02;
/// Frames without a net reported valid, at most this, %.
pub const GOAL_FALSE_VALID_PCT: f64 = 1.0;
/// Valid frames of a post circle whose centre is more than
/// [`WRONG_CENTRE_M`] off, at most this share of them, % (a wrong valid
/// is worse than none: guidance turns to it).
pub const GOAL_WRONG_VALID_PCT: f64 = 1.0;
/// A post circle's centre this far off is wrong, m (Table 4.3's 0.5 m).
pub const WRONG_CENTRE_M: f64 = 0.5;

/// One look: a name and the `--set` overrides that make it.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// Short name (the table's first column).
    pub name: &'static str,
    /// Config overrides, `key=value`.
    pub set: &'static [&'static str],
}

/// The family: one effect at a time at two strengths or directions, then
/// mixtures ("another sonar"). ASSUMPTION: each stays one a person would
/// still call a usable image (the net's band visible by eye).
pub const LOOKS: &[Look] = &[
    Look {
        name: "default",
        set: &[],
    },
    Look {
        name: "log 40 dB",
        set: &["sonar.dynamic_range_db=40"],
    },
    Look {
        name: "log 80 dB",
        set: &["sonar.dynamic_range_db=80"],
    },
    Look {
        name: "gain -6 dB",
        set: &["sonar.gain_db=4"],
    },
    Look {
        name: "gain +6 dB",
        set: &["sonar.gain_db=16"],
    },
    Look {
        name: "gamma 0.5",
        set: &["sonar.display_gamma=0.5"],
    },
    Look {
        name: "gamma 2",
        set: &["sonar.display_gamma=2"],
    },
    Look {
        name: "linear",
        set: &["sonar.display_law=\"linear\"", "sonar.gain_db=34"],
    },
    Look {
        name: "linear gamma 0.5",
        set: &[
            "sonar.display_law=\"linear\"",
            "sonar.gain_db=22",
            "sonar.display_gamma=0.5",
        ],
    },
    Look {
        name: "TVG +1 dB/m",
        set: &["sonar.tvg_slope_db_per_m=1"],
    },
    Look {
        name: "TVG -1 dB/m",
        set: &["sonar.tvg_slope_db_per_m=-1"],
    },
    Look {
        name: "pulse tail 3 bins",
        set: &["sonar.pulse_tail_bins=3"],
    },
    Look {
        name: "pulse tail 6 bins",
        set: &["sonar.pulse_tail_bins=6", "sonar.pulse_sigma_bins=1"],
    },
    Look {
        name: "long pulse",
        set: &["sonar.pulse_sigma_bins=3"],
    },
    Look {
        name: "speckle 3x3",
        set: &["sonar.noise_corr_bins=3", "sonar.noise_corr_beams=3"],
    },
    Look {
        name: "vertical beam 20 deg",
        set: &["sonar.vertical_fov_deg=20"],
    },
    Look {
        name: "noise x3",
        set: &["sonar.noise_level=0.0045"],
    },
    Look {
        name: "reverb uniform",
        set: &["sonar.volume_reverb_level=0.003"],
    },
    Look {
        name: "reverb patchy",
        set: &[
            "sonar.volume_reverb_level=0.003",
            "sonar.volume_reverb_patchiness=1",
        ],
    },
    // The sonar's geometry (2026-12-25): half the beams over the same
    // fan (each beam, its main lobe and a far post's arc twice as wide),
    // side lobes at -9 dB (the arcs about bright returns), twice the range
    // on the same canvas (everything half the pixels), a 130 deg fan.
    Look {
        name: "256 beams",
        set: &["sonar.n_beams=256"],
    },
    Look {
        name: "side lobes -9 dB",
        set: &["sonar.beam_coupling=0.35"],
    },
    Look {
        name: "range 30 m",
        set: &["sonar.range_max_m=30", "sonar.bandwidth_hz=14.95e3"],
    },
    Look {
        name: "fan 130 deg",
        set: &["sonar.horizontal_fov_deg=130"],
    },
    Look {
        name: "another sonar A",
        set: &[
            "sonar.display_law=\"linear\"",
            "sonar.gain_db=24",
            "sonar.display_gamma=0.6",
            "sonar.pulse_tail_bins=3",
            "sonar.noise_corr_bins=2",
            "sonar.noise_corr_beams=2",
            "sonar.tvg_slope_db_per_m=0.5",
        ],
    },
    Look {
        name: "another sonar B",
        set: &[
            "sonar.dynamic_range_db=50",
            "sonar.gain_db=6",
            "sonar.display_gamma=1.5",
            "sonar.pulse_sigma_bins=2.5",
            "sonar.vertical_fov_deg=14",
            "sonar.volume_reverb_level=0.002",
            "sonar.volume_reverb_patchiness=0.7",
            "sonar.tvg_slope_db_per_m=-0.5",
        ],
    },
];

/// A scene of the sweep: a scenario and its rows (distance to the net,
/// depth).
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Scenario name.
    pub scenario: &'static str,
    /// (distance m, depth m) rows.
    pub rows: &'static [(f64, f64)],
    /// Its valid centres are scored against [`WRONG_CENTRE_M`] (the post
    /// circle's; the net wall's centre is the pen's, 25 m behind it, where
    /// a degree of the wall's normal is 0.44 m).
    pub centre_scored: bool,
}

/// The thesis's cage (posts and net) and the 50 m pen (its net wall).
pub const SCENES: &[Scene] = &[
    Scene {
        scenario: "T1",
        rows: &[(2.5, 2.0), (6.0, 2.5), (10.0, 2.5)],
        centre_scored: true,
    },
    Scene {
        scenario: "pen50",
        rows: &[(1.5, 2.0), (4.0, 8.0)],
        centre_scored: false,
    },
];

/// One look's result over every scene.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LookRow {
    /// The look's name.
    pub look: String,
    /// Its overrides.
    pub set: Vec<String>,
    /// Frames with the net in view.
    pub frames: usize,
    /// Of those, reported valid, %.
    pub valid_pct: f64,
    /// Median signed error of the corrected distance of the valid frames, m.
    pub bias_m: f64,
    /// Median |error|, m.
    pub abs_error_median_m: f64,
    /// Frames without a net reported valid, %.
    pub false_valid_pct: f64,
    /// Valid frames of the scored scenes whose centre is more than
    /// [`WRONG_CENTRE_M`] off, % of those valid frames.
    pub wrong_valid_pct: f64,
    /// Per scene: (scenario, valid %, bias m).
    pub scenes: Vec<(String, f64, f64)>,
    /// Why the frames with the net that were not valid were rejected:
    /// (`invalid_reason` name, frames), most frequent first.
    pub reasons: Vec<(String, usize)>,
    /// All four goals met (the bias in every scene).
    pub pass: bool,
}

/// The median of the finite values of `v` (NaN if none).
fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    crate::accuracy::median(v)
}

fn pct(k: usize, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        100.0 * k as f64 / n as f64
    }
}

/// Summarises a look's frames (per scene, in [`SCENES`] order).
fn summarise(look: &Look, per_scene: &[(String, Vec<FrameResult>)]) -> LookRow {
    let all: Vec<&FrameResult> = per_scene.iter().flat_map(|(_, f)| f).collect();
    let errs = |f: &[&FrameResult]| -> Vec<f64> {
        f.iter()
            .filter_map(|r| r.corrected_distance_error_m)
            .collect()
    };
    let valid = all.iter().filter(|f| f.center_error_m.is_some()).count();
    let e = errs(&all);
    let scenes: Vec<(String, f64, f64)> = per_scene
        .iter()
        .map(|(s, f)| {
            let f: Vec<&FrameResult> = f.iter().collect();
            let v = f.iter().filter(|r| r.center_error_m.is_some()).count();
            (s.clone(), pct(v, f.len()), median(errs(&f)))
        })
        .collect();
    let valid_pct = pct(valid, all.len());
    let bias_m = median(e.clone());
    let false_valid_pct = pct(all.iter().filter(|f| f.no_cage_valid).count(), all.len());
    let worst_bias = scenes
        .iter()
        .map(|s: &(String, f64, f64)| s.2.abs())
        .fold(bias_m.abs(), f64::max);
    let scored: Vec<f64> = per_scene
        .iter()
        .filter(|(s, _)| SCENES.iter().any(|c| c.scenario == s && c.centre_scored))
        .flat_map(|(_, f)| f.iter().filter_map(|r| r.center_error_m))
        .collect();
    let wrong_valid_pct = pct(
        scored.iter().filter(|e| **e > WRONG_CENTRE_M).count(),
        scored.len(),
    );
    let reasons =
        crate::accuracy::reason_counts(all.iter().filter(|f| f.reason != 0).map(|f| f.reason));
    LookRow {
        reasons,
        look: look.name.to_string(),
        set: look.set.iter().map(|s| s.to_string()).collect(),
        frames: all.len(),
        valid_pct,
        bias_m,
        abs_error_median_m: median(e.iter().map(|x| x.abs()).collect()),
        false_valid_pct,
        wrong_valid_pct,
        scenes,
        pass: valid_pct >= GOAL_VALID_PCT
            && worst_bias <= GOAL_BIAS_M
            && false_valid_pct <= GOAL_FALSE_VALID_PCT
            && wrong_valid_pct <= GOAL_WRONG_VALID_PCT,
    }
}

/// The config of `scenario` under `look` (and the caller's overrides after
/// it), one thread per render and detection (the sweep runs its jobs in
/// parallel).
pub fn look_config(scenario: &str, look: &Look, extra: &[String]) -> Result<Config> {
    let mut set: Vec<String> = look.set.iter().map(|s| s.to_string()).collect();
    set.push("sonar.render_threads=1".into());
    set.push("detector.threads=1".into());
    set.extend(extra.iter().cloned());
    Config::for_scenario(scenario, &set)
        .with_context(|| format!("look {:?} on scenario {scenario}", look.name))
}

/// Runs `looks` over [`SCENES`], `n` frames per row, jobs in parallel on
/// the available cores; rows in `looks` order.
pub fn sweep(looks: &[Look], n: usize, extra: &[String]) -> Result<Vec<LookRow>> {
    let jobs: Vec<(usize, usize, (f64, f64))> = looks
        .iter()
        .enumerate()
        .flat_map(|(l, _)| {
            SCENES
                .iter()
                .enumerate()
                .flat_map(move |(s, sc)| sc.rows.iter().map(move |&r| (l, s, r)))
        })
        .collect();
    let results = in_parallel(&jobs, |&(l, s, (d, z))| {
        look_config(SCENES[s].scenario, &looks[l], extra).and_then(|cfg| {
            run_row(&cfg, d, z, n, Prior::Map([0.0; 2]), None, None)
                .with_context(|| format!("look {:?} at {d} m, {z} m deep", looks[l].name))
        })
    })?;
    let mut frames: Vec<Vec<(String, Vec<FrameResult>)>> = looks
        .iter()
        .map(|_| {
            SCENES
                .iter()
                .map(|s| (s.scenario.to_string(), Vec::new()))
                .collect()
        })
        .collect();
    for ((l, s, _), r) in jobs.into_iter().zip(results) {
        frames[l][s].1.extend(r);
    }
    Ok(looks
        .iter()
        .zip(&frames)
        .map(|(l, f)| summarise(l, f))
        .collect())
}

/// JSON of the sweep.
pub fn sweep_json(rows: &[LookRow], n: usize) -> Value {
    json!({
        "frames_per_row": n,
        "scenes": SCENES.iter().map(|s| json!({"scenario": s.scenario, "rows": s.rows})).collect::<Vec<_>>(),
        "goals": {"valid_pct_min": GOAL_VALID_PCT, "bias_m_max": GOAL_BIAS_M, "false_valid_pct_max": GOAL_FALSE_VALID_PCT, "wrong_valid_pct_max": GOAL_WRONG_VALID_PCT, "wrong_centre_m": WRONG_CENTRE_M},
        "looks": rows,
        "passed": rows.iter().filter(|r| r.pass).count(),
    })
}

fn cm(x: f64) -> String {
    if x.is_finite() {
        format!("{:+.1}", 100.0 * x)
    } else {
        "-".into()
    }
}

/// The sweep as a Markdown table (the README's).
pub fn sweep_markdown(v: &Value) -> String {
    let rows: Vec<LookRow> = serde_json::from_value::<Vec<Value>>(v["looks"].clone())
        .unwrap_or_default()
        .into_iter()
        .filter_map(|r| row_of(&r))
        .collect();
    let scenes: Vec<String> = SCENES.iter().map(|s| s.scenario.to_string()).collect();
    let mut out = String::from("| look | valid % |");
    for s in &scenes {
        out.push_str(&format!(" {s} valid % | {s} bias cm |"));
    }
    out.push_str(&format!(
        " centre > {WRONG_CENTRE_M} m % | no-net valid % | goals | rejected (net in view) |\n|---|---|"
    ));
    for _ in &scenes {
        out.push_str("---|---|");
    }
    out.push_str("---|---|---|---|\n");
    for r in &rows {
        out.push_str(&format!("| {} | {:.1} |", r.look, r.valid_pct));
        for (_, v, b) in &r.scenes {
            out.push_str(&format!(" {v:.1} | {} |", cm(*b)));
        }
        let why: Vec<String> = r.reasons.iter().map(|(n, k)| format!("{n} {k}")).collect();
        let wrong = if r.wrong_valid_pct.is_finite() {
            format!("{:.1}", r.wrong_valid_pct)
        } else {
            "-".into()
        };
        out.push_str(&format!(
            " {wrong} | {:.1} | {} | {} |\n",
            r.false_valid_pct,
            if r.pass { "met" } else { "not met" },
            why.join(", ")
        ));
    }
    out.push_str(&format!(
        "\n{} of {} looks meet all four goals (valid >= {GOAL_VALID_PCT} %, |bias| <= {} cm in every scene, of the post circle's valid centres <= {GOAL_WRONG_VALID_PCT} % more than {WRONG_CENTRE_M} m off, no-net valid <= {GOAL_FALSE_VALID_PCT} %); {} frames with the net per look, as many without.\n",
        rows.iter().filter(|r| r.pass).count(),
        rows.len(),
        100.0 * GOAL_BIAS_M,
        rows.first().map_or(0, |r| r.frames),
    ));
    out
}

fn row_of(v: &Value) -> Option<LookRow> {
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    Some(LookRow {
        look: v["look"].as_str()?.to_string(),
        set: Vec::new(),
        frames: v["frames"].as_u64()? as usize,
        valid_pct: f("valid_pct"),
        bias_m: f("bias_m"),
        abs_error_median_m: f("abs_error_median_m"),
        false_valid_pct: f("false_valid_pct"),
        wrong_valid_pct: f("wrong_valid_pct"),
        scenes: v["scenes"]
            .as_array()?
            .iter()
            .map(|s| {
                (
                    s[0].as_str().unwrap_or("").to_string(),
                    s[1].as_f64().unwrap_or(f64::NAN),
                    s[2].as_f64().unwrap_or(f64::NAN),
                )
            })
            .collect(),
        reasons: v["reasons"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|p| {
                        let n = p[0].as_str().unwrap_or("").to_string();
                        (n, p[1].as_u64().unwrap_or(0) as usize)
                    })
                    .collect()
            })
            .unwrap_or_default(),
        pass: v["pass"].as_bool()?,
    })
}

/// The looks whose name contains `filter` (all for None).
pub fn select(filter: Option<&str>) -> Vec<Look> {
    LOOKS
        .iter()
        .filter(|l| filter.is_none_or(|f| l.name.contains(f)))
        .cloned()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_look_is_a_valid_config_on_every_scene() {
        for l in LOOKS {
            for s in SCENES {
                look_config(s.scenario, l, &[]).unwrap();
            }
        }
    }

    #[test]
    fn the_family_covers_the_issue_s_axes() {
        let keys: Vec<&str> = LOOKS
            .iter()
            .flat_map(|l| l.set.iter().map(|s| s.split('=').next().unwrap_or("")))
            .collect();
        for k in [
            "sonar.display_law",
            "sonar.dynamic_range_db",
            "sonar.display_gamma",
            "sonar.gain_db",
            "sonar.tvg_slope_db_per_m",
            "sonar.pulse_tail_bins",
            "sonar.noise_corr_bins",
            "sonar.vertical_fov_deg",
            "sonar.volume_reverb_level",
            "sonar.volume_reverb_patchiness",
        ] {
            assert!(keys.contains(&k), "no look varies {k}");
        }
    }

    #[test]
    fn a_summary_counts_misses_bias_and_false_valids() {
        let f = |err: Option<f64>, fv: bool| FrameResult {
            center_error_m: err.map(|_| 0.1),
            gamma_rad: 0.0,
            distance_m: 2.5,
            distance_error_m: 0.0,
            corrected_distance_error_m: err,
            reason: u32::from(err.is_none()),
            no_cage_valid: fv,
            no_cage_reason: 0,
            fish_in_view: false,
            fish_outside_in_view: false,
        };
        let frames = vec![(
            "T1".to_string(),
            vec![
                f(Some(0.01), false),
                f(Some(0.03), false),
                f(Some(0.05), true),
                f(None, false),
            ],
        )];
        let r = summarise(&LOOKS[0], &frames);
        assert_eq!(r.valid_pct, 75.0);
        assert!((r.bias_m - 0.03).abs() < 1e-12);
        assert_eq!(r.false_valid_pct, 25.0);
        assert!(!r.pass);
        let md = sweep_markdown(&sweep_json(&[r], 4));
        assert!(md.contains("| default | 75.0 |"), "{md}");
        assert!(md.contains("0 of 1 looks"), "{md}");
        // A valid centre 0.7 m off on the post circle is a wrong valid; on
        // the net wall (the pen's centre) it is not scored.
        let off = FrameResult {
            center_error_m: Some(0.7),
            ..f(Some(0.0), false)
        };
        let good = f(Some(0.0), false);
        let mut frames = vec![("T1".to_string(), vec![off, good])];
        let r = summarise(&LOOKS[0], &frames);
        assert_eq!(r.wrong_valid_pct, 50.0);
        assert!(!r.pass);
        frames[0].0 = "pen50".to_string();
        let r = summarise(&LOOKS[0], &frames);
        assert_eq!(r.wrong_valid_pct, 0.0);
        assert!(r.pass, "{r:?}");
    }
}
