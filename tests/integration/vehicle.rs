//! The vehicle bridge over MAVLink (issue 32), flown against the ArduSub-like
//! simulator (`netinspect-sitl`) on loopback UDP: the thesis's tests through
//! ArduSub's pilot-input path, an independent codec (pymavlink) on the wire,
//! a real router (MAVProxy) in between, the pilot's takeover, a lossy and
//! slow link, a cut link.

use crate::missions::{check_metrics, run_args};
use crate::python::python;
use crate::{metrics_of, mission, netinspect, run_name, succeeded, text, tmp_dir, TmpDir};
use netinspect_launcher::metrics::Metrics;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `--set` pairs putting something between bridge and simulator: the
/// simulator listens on `vehicle`, the bridge sends to `bridge`.
fn via(vehicle: u16, bridge: u16) -> [String; 4] {
    [
        "--set".into(),
        format!("autopilot.sitl_endpoint=\"udpin:127.0.0.1:{vehicle}\""),
        "--set".into(),
        format!("autopilot.endpoint=\"udpout:127.0.0.1:{bridge}\""),
    ]
}

/// The `vehicle` events of a run: (time s, state value, text).
fn vehicle_events(v: &Metrics) -> Vec<(f64, f64, String)> {
    v.events_of("vehicle", "plant")
        .map(|e| (e.t_s(), e.value.unwrap_or(f64::NAN), e.text.clone()))
        .collect()
}

/// The first of the `vehicle` events `ev` into the state `state`.
fn first_in(ev: &[(f64, f64, String)], state: f64) -> &(f64, f64, String) {
    ev.iter()
        .find(|e| e.1 == state)
        .unwrap_or_else(|| panic!("{ev:?}"))
}

/// `mission` flown against the simulator: `scenario` with `--vehicle sitl`
/// and `flags`, as run `name` into `out`.
fn on_sitl(scenario: &str, flags: &[&str], name: &str, out: &Path) -> Command {
    let args: Vec<&str> = ["--vehicle", "sitl"]
        .into_iter()
        .chain(flags.iter().copied())
        .collect();
    mission(scenario, &args, &run_name(name), out)
}

/// [`on_sitl`] with `--set` for each of `sets`, as run `name` into a fresh
/// folder of that name, which must succeed: its output and the folder.
fn flown(scenario: &str, flags: &[&str], name: &str, sets: &[&str]) -> (Output, TmpDir) {
    let out = tmp_dir(name);
    let mut c = on_sitl(scenario, flags, name, &out);
    for s in sets {
        c.args(["--set", s]);
    }
    (succeeded(&mut c), out)
}

fn stop(mut c: Child) {
    // SAFETY: kill(2) on a child we spawned and have not reaped.
    unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGTERM) };
    let _ = c.wait();
}

/// T1, T4 and T8 through ArduSub's MANUAL-mode pilot input meet every
/// thesis value, each with its recorded ground truth (lockstep,
/// deterministic through the UDP link).
#[test]
fn thesis_tests_through_the_ardusub_simulator() {
    for s in ["T1", "T4", "T8"] {
        let v = run_args(s, &["--vehicle", "sitl"], &format!("{s}@sitl"), "");
        check_metrics(s, &v);
        let ev = vehicle_events(&v);
        assert_eq!(
            ev.first().map(|e| e.1),
            Some(1.0),
            "{s}: engaged at once: {ev:?}"
        );
        assert!(ev.first().is_some_and(|e| e.0 <= 0.1), "{ev:?}");
    }
}

/// pymavlink decodes every frame the bridge sends: MAVLink 2, one source
/// (255/191), no CRC error, MANUAL_CONTROL at the control rate and the
/// companion heartbeat at 1 Hz. Garbage, a wrong CRC, a NaN attitude and a
/// second autopilot's heartbeat sent to the bridge are dropped and counted
/// (the second autopilot's "disarmed" is not taken); the pilot's MANUAL_CONTROL
/// (QGroundControl's component) makes the stack yield within one control
/// period: no input of the bridge after it, a `vehicle` event.
#[test]
fn pymavlink_checks_the_wire_and_the_pilots_takeover_wins() {
    let out = tmp_dir("tap");
    let (a, b) = (free_udp_port(), free_udp_port());
    let report = out.join("tap.json");
    let mut tap = python()
        .arg(PathBuf::from(ROOT).join("tools/python/mavlink_tap.py"))
        .args(["--listen", &b.to_string(), "--vehicle", &a.to_string()])
        .arg("--report")
        .arg(&report)
        .args(["--garbage-at-s", "20", "--pilot-at-s", "40"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(tap.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    assert_eq!(line.trim(), "ready");
    let mission_out = out.join("run");
    let o = on_sitl("T1", &["--json"], "tap", &mission_out)
        .args(via(a, b))
        .args(["--set", "mission.max_duration_s=60"])
        .output()
        .unwrap();
    stop(tap);
    assert!(o.status.success(), "{}", text(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let fb = &r["from_bridge"];
    assert_eq!(fb["bad"], 0, "{r}");
    assert_eq!(fb["v1"], 0, "{r}");
    assert_eq!(fb["sources"], serde_json::json!([[255, 191]]), "{r}");
    for id in [
        "HEARTBEAT",
        "MANUAL_CONTROL",
        "COMMAND_LONG",
        "PARAM_REQUEST_READ",
    ] {
        assert!(fb["counts"][id].as_u64().unwrap_or(0) > 0, "{id}: {r}");
    }
    // The inspection in the pilot's GCS.
    assert_eq!(
        fb["named_values"],
        serde_json::json!(["NI_ALPHA", "NI_DIST", "NI_LAP", "NI_PHASE"]),
        "{r}"
    );
    let texts = fb["statustexts"].to_string();
    assert!(texts.contains("approach -> encircle"), "{r}");
    let hz = r["manual_control_hz"].as_f64().unwrap();
    assert!((hz - 10.0).abs() < 0.5, "MANUAL_CONTROL at {hz} Hz: {r}");
    let hb = r["heartbeat_hz"].as_f64().unwrap();
    assert!((hb - 1.0).abs() < 0.2, "heartbeat at {hb} Hz: {r}");
    assert_eq!(
        r["manual_control_after_pilot_ms"],
        serde_json::json!([]),
        "{r}"
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("(1 bad CRC"), "{stderr}");
    assert!(stderr.contains("1 telemetry values refused"), "{stderr}");
    let v = metrics_of(&o);
    let ev = vehicle_events(&v);
    assert!(
        stderr.contains(" skipped, 1 from other systems"),
        "{stderr}"
    );
    // The second autopilot's "disarmed" did not make the bridge yield.
    assert_eq!(ev.iter().filter(|e| e.1 == 2.0).count(), 1, "{ev:?}");
    let yielded = first_in(&ev, 2.0);
    assert!((39.85..=40.05).contains(&yielded.0), "{ev:?}");
    assert!(yielded.2.contains("another source"), "{ev:?}");
}

/// The same T1 through MAVProxy (`--master` to the simulator, `--out` to
/// the bridge, as BlueOS's mavlink-router stands): the very same run, its
/// recorded ground truth.
#[test]
fn t1_through_mavproxy_is_the_same_run() {
    let (a, b) = (free_udp_port(), free_udp_port());
    let py = python();
    let mavproxy = PathBuf::from(py.get_program())
        .parent()
        .unwrap()
        .join("mavproxy.py");
    let logs = tmp_dir("mavproxy");
    let proxy = std::process::Command::new(&mavproxy)
        .args([
            &format!("--master=udpout:127.0.0.1:{a}"),
            &format!("--out=udpin:127.0.0.1:{b}"),
            "--daemon",
            "--non-interactive",
            "--streamrate=-1",
            "--default-modules=",
        ])
        .current_dir(&logs)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("{}: {e}", mavproxy.display()));
    let args: Vec<String> = ["--vehicle".to_string(), "sitl".to_string()]
        .into_iter()
        .chain(via(a, b))
        .collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let v = run_args("T1", &args, "T1@sitl", "-mavproxy");
    stop(proxy);
    check_metrics("T1", &v);
}

/// 10 % of the frames lost each way and 50 ms of latency: a full lap, the
/// steady-state distance error within 0.05 m, more than 1 m from every post.
#[test]
fn a_lossy_slow_link_still_flies_the_lap() {
    let (o, _out) = flown(
        "T1",
        &["--json"],
        "lossy",
        &[
            "autopilot.sitl_loss_share=0.1",
            "autopilot.sitl_latency_s=0.05",
        ],
    );
    let v = metrics_of(&o);
    assert!(v.laps_completed >= 1, "{v:?}");
    let ss = v.d_actual_steady_state_m.unwrap();
    assert!(ss <= 0.05, "steady-state error {ss} m");
    assert!(v.min_post_clearance_m.unwrap() > 1.0, "{v:?}");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("link faults dropped"), "{stderr}");
}

/// A 3 s cut of the link both ways at 60 s: the motors are neutral within
/// 0.5 s of the cut (measured by the simulator, with FS_PILOT_TIMEOUT =
/// 0.5 s and FS_PILOT_INPUT = 1, as `vehicle check` advises), the bridge
/// reports the lost link and holds, then flies on: the lap is completed.
#[test]
fn a_cut_link_goes_neutral_holds_and_resumes() {
    let (o, _out) = flown(
        "T1",
        &["--json"],
        "cut",
        &[
            "autopilot.sitl_cut_at_s=60",
            "autopilot.sitl_cut_for_s=3",
            "autopilot.sitl_params=[\"JS_GAIN_DEFAULT=1\",\"FS_PILOT_TIMEOUT=0.5\",\"FS_PILOT_INPUT=1\"]",
        ],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    let neutral_s: f64 = stderr
        .lines()
        .find_map(|l| l.split("motors neutral after ").nth(1))
        .and_then(|r| r.trim_end_matches(" s").trim().parse().ok())
        .unwrap_or_else(|| panic!("no neutral time: {stderr}"));
    assert!(neutral_s <= 0.5, "neutral {neutral_s} s after the cut");
    let v = metrics_of(&o);
    let ev = vehicle_events(&v);
    let lost = first_in(&ev, 3.0);
    assert!((60.0..=60.7).contains(&lost.0), "{ev:?}");
    let back = ev
        .iter()
        .find(|e| e.1 == 1.0 && e.0 > lost.0)
        .unwrap_or_else(|| panic!("never engaged again: {ev:?}"));
    assert!(back.0 < 65.0, "{ev:?}");
    assert!(v.laps_completed >= 1, "{v:?}");
    assert!(v.min_post_clearance_m.unwrap() > 1.0, "{v:?}");
}

/// Starts the ArduSub-like simulator by hand in realtime on `port` with
/// `sitl_params`, as a user without a vehicle would (`netinspect-sitl`).
fn standalone_sitl(name: &str, port: u16, sitl_params: &str) -> (Child, crate::TmpDir) {
    let dir = tmp_dir(name);
    let o = netinspect()
        .args(["config", "show", "T1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let cfg = String::from_utf8_lossy(&o.stdout)
        .replace(
            "sitl_endpoint = \"auto\"",
            &format!("sitl_endpoint = \"udpin:127.0.0.1:{port}\""),
        )
        .lines()
        .map(|l| {
            if l.starts_with("sitl_params") {
                format!("sitl_params = {sitl_params}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let path = dir.join("sitl.toml");
    std::fs::write(&path, cfg).unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_netinspect-sitl"))
        .args(["--run", &run_name(name), "--realtime", "--config"])
        .arg(&path)
        .env("RUST_BACKTRACE", "0")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    (child, dir)
}

/// `netinspect vehicle check` on the simulator: what it found, and a
/// refusal naming the parameter when ArduSub would ignore the bridge.
#[test]
fn vehicle_check_reports_and_refuses_with_the_reason() {
    let port = free_udp_port();
    let (sitl, _dir) = standalone_sitl("vcheck", port, "[\"JS_GAIN_DEFAULT=1.0\"]");
    let o = netinspect()
        .args([
            "--json",
            "vehicle",
            "check",
            &format!("udpout:127.0.0.1:{port}"),
        ])
        .output()
        .unwrap();
    stop(sitl);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["autopilot"], "ArduSub", "{v}");
    assert_eq!(v["firmware"], "4.5.0", "{v}");
    assert_eq!(v["mode"], "MANUAL", "{v}");
    assert_eq!(v["velocity_source"], "LOCAL_POSITION_NED", "{v}");
    assert_eq!(v["ok"], true, "{v}");
    assert!(v["battery_v"].as_f64().is_some(), "{v}");

    let port = free_udp_port();
    let (sitl, _dir) = standalone_sitl("vcheck-bad", port, "[\"SYSID_MYGCS=254\"]");
    let o = netinspect()
        .args(["vehicle", "check", &format!("udpout:127.0.0.1:{port}")])
        .output()
        .unwrap();
    stop(sitl);
    assert!(!o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("SYSID_MYGCS = 254"), "{err}");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("pilot gain    50 %"), "{out}");
    // Nobody there: the reason, not a hang.
    let o = netinspect()
        .args([
            "vehicle",
            "check",
            &format!("udpout:127.0.0.1:{}", free_udp_port()),
            "--timeout-s",
            "1",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no heartbeat"),
        "{}",
        text(&o)
    );
}

/// The same path on the wall clock: simulator and bridge in realtime, the
/// 20 s smoke mission engaged from the start, every ping a valid detection,
/// MANUAL_CONTROL all along (no lost link).
#[test]
fn realtime_through_the_simulator() {
    let (o, _out) = flown("smoke", &["--realtime", "--json"], "rt-sitl", &[]);
    let v = metrics_of(&o);
    assert!(v.detections_total >= 20, "{v:?}");
    assert_eq!(v.detections_total, v.detections_valid, "{v:?}");
    let ev = vehicle_events(&v);
    assert_eq!(ev.len(), 1, "engaged once, never lost: {ev:?}");
    let stderr = String::from_utf8_lossy(&o.stderr);
    let sent: u64 = stderr
        .lines()
        .find_map(|l| {
            l.split("bridge: ")
                .nth(1)?
                .split(" pilot inputs sent")
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(sent >= 150, "{sent} pilot inputs in 20 s");
}

/// A leak at 60 s with `abort_action = "surface"`: the bridge aborts at
/// once (a `vehicle` event naming the leak and SURFACE), asks ArduSub for
/// SURFACE, sends no more input, and the vehicle is at the surface 20 s
/// later.
#[test]
fn a_leak_ends_the_flight_at_the_surface() {
    let (o, out) = flown(
        "T1",
        &["--json"],
        "leak",
        &[
            "autopilot.sitl_leak_at_s=60",
            "autopilot.abort_action=\"surface\"",
            "mission.max_duration_s=80",
        ],
    );
    let v = metrics_of(&o);
    let ev = vehicle_events(&v);
    let abort = first_in(&ev, 4.0);
    assert!((60.0..=60.2).contains(&abort.0), "{ev:?}");
    assert!(
        abort.2.contains("leak") && abort.2.contains("SURFACE"),
        "{ev:?}"
    );
    let gt = std::fs::read_to_string(out.join("ground_truth.csv")).unwrap();
    let last = gt.lines().last().unwrap();
    let depth: f64 = last.split(',').nth(3).unwrap().parse().unwrap();
    assert!(
        depth.abs() < 0.2,
        "at {depth} m 20 s after the leak: {last}"
    );
}

/// The bridge never arms by itself: with the simulated pilot away, the stack
/// waits disarmed; `--arm` needs a confirmation (refused without a terminal
/// or --yes); with `--arm --yes` the bridge arms in MANUAL and the stack
/// engages at the next heartbeat.
#[test]
fn the_bridge_arms_only_when_told_and_confirmed() {
    let (o, out) = flown(
        "smoke",
        &["--json"],
        "noarm",
        &[
            "autopilot.sitl_pilot_arms=false",
            "mission.max_duration_s=5",
        ],
    );
    let ev = vehicle_events(&metrics_of(&o));
    assert!(ev.is_empty(), "nobody armed, nothing engaged: {ev:?}");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains(" 0 pilot inputs sent"), "{stderr}");

    let o = on_sitl("smoke", &["--arm"], "arm-no", &out)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("needs a confirmation"),
        "{}",
        text(&o)
    );

    let (o, _out) = flown(
        "smoke",
        &["--arm", "--yes", "--json"],
        "arm",
        &["autopilot.sitl_pilot_arms=false"],
    );
    let ev = vehicle_events(&metrics_of(&o));
    assert!(ev.first().is_some_and(|e| e.2.contains("--arm")), "{ev:?}");
    let engaged = first_in(&ev, 1.0);
    assert!(engaged.0 <= 1.1, "{ev:?}");
}
