//! Command-line behaviour that needs no running stack.

use crate::{json_lines, netinspect, stderr_of_failed, succeeded, text, tmp_dir};
use std::io::Write;
use std::path::Path;
use std::process::Stdio;

#[test]
fn config_check_accepts_every_scenario() {
    for s in [
        "T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9", "steps",
    ] {
        let o = netinspect().args(["config", "check", s]).output().unwrap();
        assert!(o.status.success(), "{s}: {}", text(&o));
    }
}

#[test]
fn bad_config_fails_before_any_process_starts() {
    let out = tmp_dir("badcfg");
    let cases: [(&[&str], &str); 4] = [
        (&["--set", "control.yaw.kpp=1"], "control.yaw.kpp"),
        (&["--set", "control.yaw.kp=-5"], "control.yaw.kp"),
        (
            &["--set", "guidance.nominal_sway_mps=7"],
            "guidance.nominal_sway_mps",
        ),
        (
            &["--set", "time.sonar_period_s=0.75"],
            "time.sonar_period_s",
        ),
    ];
    for (args, key) in cases {
        let o = netinspect()
            .args(["mission", "T1", "--quiet", "--out"])
            .arg(&out)
            .args(args)
            .output()
            .unwrap();
        let t = text(&o);
        assert!(!o.status.success(), "{t}");
        assert!(t.contains(key), "error must name {key}: {t}");
        assert!(!t.contains("run `"), "no process may start: {t}");
    }
    let o = netinspect()
        .args(["mission", "/nonexistent/scenario.toml", "--quiet"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        text(&o).contains("/nonexistent/scenario.toml"),
        "{}",
        text(&o)
    );
    // A file with an unknown key.
    let f = out.join("bad.toml");
    std::fs::write(&f, "[guidance]\ndesired_distance_m = 2.5\nwobble = 3\n").unwrap();
    let o = netinspect()
        .args(["config", "check"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("guidance.wobble"), "{}", text(&o));
}

#[test]
fn abi_matches_the_python_ctypes_mirror() {
    let o = netinspect().args(["abi", "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tools/python/check_abi.py");
    let mut py = crate::python::python()
        .arg(script)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/tools/python"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the virtual environment's python");
    py.stdin.take().unwrap().write_all(&o.stdout).unwrap();
    let r = py.wait_with_output().unwrap();
    assert!(r.status.success(), "{}", text(&r));
}

#[test]
fn render_and_detect_offline() {
    let d = tmp_dir("render");
    let png = d.join("f.png");
    let raw = d.join("f.bin");
    let o = netinspect()
        .args(["render", "--pose", "16.6,0,2.5,0", "--json", "--out"])
        .arg(&png)
        .arg("--raw")
        .arg(&raw)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["width"], 512);
    assert_eq!(v["height"], 598);
    let dump = d.join("dump");
    let lines = json_lines(&succeeded(
        netinspect()
            .args(["detect", "--json", "--prior-center-m", "13.2,0", "--dump"])
            .arg(&dump)
            .arg(&raw)
            .arg(&png),
    ));
    assert_eq!(lines.len(), 2);
    for l in &lines {
        for k in [
            "file",
            "valid",
            "reason",
            "invalid_reason",
            "center_px",
            "center_m",
            "alpha_rad",
            "distance_m",
            "distance_corrected_m",
            "n_points",
            "mse",
            "params",
            "stage_ns",
        ] {
            assert!(l.get(k).is_some(), "missing {k} in {l}");
        }
        // 7 m from the posts (13.4 m from the centre; the sonar is 0.2 m ahead).
        assert_eq!(l["valid"], true, "{l}");
        let x = l["center_m"][0].as_f64().unwrap();
        let y = l["center_m"][1].as_f64().unwrap();
        assert!((x - 13.2).abs() < 0.5 && y.abs() < 0.5, "{l}");
    }
    for f in ["gray.png", "bilateral.png", "binary.png", "overlay.png"] {
        assert!(dump.join("0000").join(f).is_file(), "{f}");
    }
    // Without --dump, detect takes the stack's fast path (fused bilateral +
    // threshold, frames scan-converted by the detector): the same detections.
    let fast = json_lines(&succeeded(
        netinspect()
            .args(["detect", "--json", "--prior-center-m", "13.2,0"])
            .arg(&raw)
            .arg(&png),
    ));
    assert_eq!(fast.len(), 2);
    for (a, b) in fast.iter().zip(&lines) {
        let (mut a, mut b) = (a.clone(), b.clone());
        a.as_object_mut().unwrap().remove("stage_ns");
        b.as_object_mut().unwrap().remove("stage_ns");
        assert_eq!(a, b, "fast path vs --dump");
    }
    // Unreadable input: clear error, non-zero exit, no panic.
    let bad = d.join("bad.png");
    std::fs::write(&bad, b"not a png").unwrap();
    let o = netinspect().args(["detect"]).arg(&bad).output().unwrap();
    assert!(!o.status.success());
    let t = text(&o);
    assert!(t.contains("bad.png") && !t.contains("panicked"), "{t}");
}

// Another sonar's images (`detect --layout polar|fan`): the frame written
// by `render --polar` comes back bit for bit; the canvas scaled by 1.5 and
// shown apex-up and mirrored (another viewer's display) still gives the
// cage within 0.25 m.
/// The command-line arguments in `line`, split at spaces.
fn words(line: &str) -> Vec<&str> {
    line.split_whitespace().collect()
}

#[test]
fn detect_reads_another_sonars_polar_and_fan_images() {
    let d = tmp_dir("layouts");
    let (png, polar, raw) = (d.join("f.png"), d.join("p.png"), d.join("f.bin"));
    let pose = ["--pose", "22,-1,3,5", "--clutter", "typical"];
    for (out, extra) in [(&png, vec!["--raw"]), (&polar, vec!["--polar"])] {
        let mut c = netinspect();
        c.arg("render").args(pose).arg("--out").arg(out);
        match extra[0] {
            "--raw" => c.arg("--raw").arg(&raw),
            _ => c.arg("--polar"),
        };
        succeeded(&mut c);
    }
    let detect = |file: &Path, args: &[&str]| {
        let mut l = json_lines(&succeeded(
            netinspect().args(["detect", "--json"]).args(args).arg(file),
        ));
        let mut v = l.remove(0);
        let o = v.as_object_mut().unwrap();
        o.remove("stage_ns");
        o.remove("file");
        v
    };
    let direct = detect(&raw, &[]);
    assert_eq!(direct["valid"], true, "{direct}");
    assert_eq!(direct["frame"]["n_beams"], 512, "{direct}");
    assert_eq!(direct["frame"]["range_m"][1], 15.0, "{direct}");
    assert_eq!(
        detect(&polar, &words("--layout polar --fov-deg 60 --range-m 0,15")),
        direct
    );
    // The true centre in {M}: the cage at (30, 0) seen from (22, -1) at 5°,
    // the sonar 0.2 m ahead.
    let (s, c) = 5f64.to_radians().sin_cos();
    let truth = [8.0 * c + 1.0 * s - 0.2, -8.0 * s + 1.0 * c];
    let img = image::open(&png).unwrap().to_luma8();
    // The canvas shown `w` × `h` by another viewer, range growing downward
    // and starboard on the left (apex-up after the turn: the sonar at the
    // top centre, 15 m over the rows), read with `m_per_px`: the cage
    // within 0.25 m.
    // Apex-up, mirrored, 60° to 15 m, the sonar at (384, 0).
    let fan_args = |m_per_px: &'static str| {
        let mut args = words(
            "--layout fan --flip-range --mirror --fov-deg 60 --range-m 15 --apex-px 384,0 --m-per-px",
        );
        args.push(m_per_px);
        args
    };
    let shown_as = |w: u32, h: u32, m_per_px: &'static str, what: &str| {
        let shown = image::imageops::rotate180(&image::imageops::resize(
            &img,
            w,
            h,
            image::imageops::FilterType::Triangle,
        ));
        let file = d.join(format!("{}.png", what.replace(' ', "-")));
        shown.save(&file).unwrap();
        let v = detect(&file, &fan_args(m_per_px));
        let x = v["center_m"][0].as_f64().unwrap();
        let y = v["center_m"][1].as_f64().unwrap();
        assert_eq!(v["valid"], true, "{what}: {v}");
        assert!(
            (x - truth[0]).hypot(y - truth[1]) < 0.25,
            "{what}: {v} vs {truth:?}"
        );
        file
    };
    // 1.5 times the size.
    let other = shown_as(768, 897, "0.016722408", "other");
    // The same display exported as a JPEG (quality 90, as a viewer's
    // export): read with the same geometry, the same answer within 2 cm.
    let jpg = d.join("other.jpg");
    {
        let rgb = image::open(&other).unwrap().to_rgb8();
        let mut f = std::io::BufWriter::new(std::fs::File::create(&jpg).unwrap());
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut f, 90)
            .encode_image(&rgb)
            .unwrap();
    }
    let args = fan_args("0.016722408");
    let (a, b) = (detect(&other, &args), detect(&jpg, &args));
    assert_eq!(
        (a["valid"].clone(), b["valid"].clone()),
        (true.into(), true.into()),
        "{a} {b}"
    );
    let da = a["distance_from_vehicle_m"].as_f64().unwrap();
    let db = b["distance_from_vehicle_m"].as_f64().unwrap();
    assert!((da - db).abs() < 0.02, "PNG {da} m, JPEG {db} m");
    // Pixels not square: 4/3 taller than wide, the scale across and down.
    shown_as(768, 1196, "0.016722408,0.012541806", "non-square pixels");
    // The flags of an image layout without one, and an image of another
    // size read as the canvas: errors that say what to do.
    for (args, says) in [
        ("--fov-deg 130", "--layout"),
        ("", "--layout polar|fan"),
        ("--layout polar --fov-deg 60 --range-m 5,2", "START < END"),
        (
            "--layout fan --fov-deg 60 --range-m 15 --m-per-px 0",
            "--m-per-px",
        ),
        (
            "--layout fan --fov-deg 60 --range-m 15 --apex-px 384,0 --m-per-px 0.02,0",
            "each scale must be > 0",
        ),
        // The image's geometry is required, never the scenario's sonar's.
        ("--layout polar --range-m 0,15", "--fov-deg"),
        ("--layout fan --fov-deg 60", "--range-m"),
        ("--layout fan --fov-deg 60 --range-m 15", "--apex-px"),
    ] {
        for file in [&other, &jpg] {
            let o = netinspect()
                .arg("detect")
                .args(words(args))
                .arg(file)
                .output()
                .unwrap();
            let t = text(&o);
            assert!(
                !o.status.success() && t.contains(says) && !t.contains("panicked"),
                "{args:?}: {t}"
            );
        }
    }
}

#[test]
fn accuracy_row_and_calibration_command() {
    let o = netinspect()
        .args([
            "accuracy",
            "--distance",
            "4.0",
            "--depth",
            "2.5",
            "--n",
            "40",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let row = &v["rows"][0];
    assert_eq!(row["n"], 40);
    assert!(row["accuracy_pct"].as_f64().unwrap() >= 95.0, "{v}");
    let d = tmp_dir("calib");
    let f = d.join("cal.toml");
    std::fs::write(
        &f,
        "[detector]\nthreshold = 90\ndistance_correction = [0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let o = netinspect()
        .args(["accuracy", "--calibrate", "--n", "30", "--json", "--write"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let written = std::fs::read_to_string(&f).unwrap();
    assert!(!written.contains("[0.0, 0.0, 0.0]"), "{written}");
    let o = netinspect()
        .args(["config", "check"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
}

/// `netinspect looks` (issue 36 item 1): the sweep's table for the looks
/// asked for, its JSON with every scene per look, and a look that does
/// not exist named with the ones that do.
#[test]
fn the_looks_sweep_reports_each_look() {
    let d = tmp_dir("looks");
    let out = d.join("looks.json");
    let o = netinspect()
        .args(["looks", "--only", "pulse tail 3", "--n", "4", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let t = String::from_utf8_lossy(&o.stdout);
    assert!(t.contains("| pulse tail 3 bins |"), "{t}");
    assert!(
        t.contains("1 looks meet") || t.contains("of 1 looks"),
        "{t}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let look = &v["looks"][0];
    assert_eq!(look["frames"], 20, "{v}");
    assert_eq!(look["scenes"].as_array().unwrap().len(), 2, "{v}");
    assert!(look["valid_pct"].as_f64().unwrap() > 50.0, "{v}");
    let o = netinspect()
        .args(["looks", "--only", "no such look"])
        .output()
        .unwrap();
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("matches no look") && t.contains("another sonar A"),
        "{t}"
    );
}

/// `--live` with an address that is not ADDR:PORT names the key; a port
/// already taken fails before any process starts, naming the address.
#[test]
fn a_bad_live_address_is_named() {
    let e = stderr_of_failed(&["mission", "smoke", "--live", "localhost:99999"]);
    assert!(e.contains("live.bind") && e.contains("ADDR:PORT"), "{e}");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let out = tmp_dir("live-taken");
    let e = stderr_of_failed(&[
        "mission",
        "smoke",
        "--quiet",
        "--live",
        &addr,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains(&format!("cannot listen on `{addr}`")), "{e}");
}

// `detect` on a user's images (issue 33 item 4): a JPEG is an image, each
// file is a frame on its own unless --sequence, and a closed stdout ends the
// command quietly.
#[test]
fn detect_reads_jpeg_and_takes_each_file_on_its_own() {
    let d = tmp_dir("detect-jpeg");
    let jpg = d.join("f.jpg");
    succeeded(
        netinspect()
            .args(["render", "--pose", "22,-1,3,5", "--out"])
            .arg(&jpg),
    );
    let files: Vec<_> = (0..4)
        .map(|k| {
            let p = d.join(format!("f{k}.jpg"));
            std::fs::copy(&jpg, &p).unwrap();
            p
        })
        .collect();
    let strip = |mut v: serde_json::Value| {
        let o = v.as_object_mut().unwrap();
        o.remove("stage_ns");
        o.remove("file");
        v
    };
    let lines: Vec<_> = json_lines(&succeeded(
        netinspect().args(["detect", "--json"]).args(&files),
    ))
    .into_iter()
    .map(strip)
    .collect();
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0]["valid"], true, "{}", lines[0]);
    // Both distances, named: the vehicle centre's and the sonar's (the
    // mount 0.2 m ahead), and the evidence behind the verdict.
    let (dv, ds) = (
        lines[0]["distance_from_vehicle_m"].as_f64().unwrap(),
        lines[0]["distance_from_sonar_m"].as_f64().unwrap(),
    );
    assert!((dv - ds - 0.2).abs() < 1e-9, "{}", lines[0]);
    for k in ["support_deg", "contrast_grey", "returns", "xi_grey"] {
        assert!(lines[0]["evidence"].get(k).is_some(), "{k}: {}", lines[0]);
    }
    // Each file alone: the same frame gives the same answer every time.
    for l in &lines[1..] {
        assert_eq!(*l, lines[0]);
    }
    // A pen's net wall under the post-circle model: invalid, with a hint
    // naming the wall model.
    let wall = d.join("wall.png");
    succeeded(
        netinspect()
            .args([
                "render",
                "--scenario",
                "pen50",
                "--pose=52.73,26.56,2,-95.5",
            ])
            .args(["--time", "255", "--ping", "319", "--out"])
            .arg(&wall),
    );
    let v = json_lines(&succeeded(
        netinspect().args(["detect", "--json"]).arg(&wall),
    ))
    .remove(0);
    assert_eq!(v["valid"], false, "{v}");
    assert!(
        v["hint"]
            .as_str()
            .is_some_and(|h| h.contains("detector.model=wall")),
        "{v}"
    );
    let v = json_lines(&succeeded(
        netinspect()
            .args(["detect", "--json", "--config", "pen50"])
            .arg(&wall),
    ))
    .remove(0);
    assert_eq!(
        (v["valid"].clone(), v["hint"].clone()),
        (true.into(), serde_json::Value::Null),
        "{v}"
    );
    // A reader that takes one line and goes: status 0, no panic.
    let mut child = netinspect()
        .args(["detect", "--json"])
        .args(std::iter::repeat_n(&files[0], 40))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::BufRead;
        let mut first = String::new();
        std::io::BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut first)
            .unwrap();
        assert!(first.contains("\"valid\""), "{first}");
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(!text(&o).contains("panicked"), "{}", text(&o));
}
