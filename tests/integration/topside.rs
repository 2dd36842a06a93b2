//! The vehicle beyond its host (issue 34): two vehicles (two stacks, two
//! pens, two run names and so two iceoryx2 domains) uplink to one
//! `netinspect topside` over loopback Zenoh; the topside's recordings hold
//! what each vehicle sent, byte for byte.

use crate::*;
use std::collections::BTreeMap;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// A TCP port free at the time of asking.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Waits until something accepts TCP connections on `port`.
fn wait_listening(port: u16) {
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "nothing listens on {port}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Every message of an MCAP file: (channel topic, log time) → payloads.
fn messages(path: &Path) -> BTreeMap<(String, u64), Vec<Vec<u8>>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut m: BTreeMap<(String, u64), Vec<Vec<u8>>> = BTreeMap::new();
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        m.entry((msg.channel.topic.clone(), msg.log_time))
            .or_default()
            .push(msg.data.into_owned());
    }
    m
}

fn sigterm(c: &std::process::Child) {
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGTERM) };
}

/// Stops a topside (SIGTERM, 30 s at most) and returns its report.
fn stop_topside(mut t: std::process::Child) -> serde_json::Value {
    sigterm(&t);
    let t0 = Instant::now();
    while t.try_wait().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "topside did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = t.wait_with_output().unwrap();
    assert!(o.status.success(), "topside: {}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Waits for the missions; their metrics, folders and names.
fn finished(
    runs: Vec<(std::process::Child, TmpDir, &'static str)>,
) -> Vec<(netinspect_launcher::metrics::Metrics, TmpDir, &'static str)> {
    runs.into_iter()
        .map(|(child, out, name)| {
            let o = child.wait_with_output().unwrap();
            assert!(o.status.success(), "{name}: {}", text(&o));
            (metrics_of(&o), out, name)
        })
        .collect()
}

/// The vehicle's `tether.json` and its entry in the topside's report.
fn uplink_and_topside(
    out: &Path,
    name: &str,
    report: &serde_json::Value,
) -> (serde_json::Value, serde_json::Value) {
    let up: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tether.json")).unwrap()).unwrap();
    let v = report["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["vehicle"] == name)
        .unwrap_or_else(|| panic!("{name} not in the topside's report: {report}"))
        .clone();
    (up, v)
}

/// The topside's recording against the vehicle's, message by message:
/// every one is the vehicle's (a frame: the same ping, reduced to fit the
/// frame budget), `sent` in all. The frames compared.
fn same_messages(theirs: &Path, ours: &Path, sent: u64, name: &str) -> usize {
    let (theirs, ours) = (messages(theirs), messages(ours));
    let mut frames = 0;
    let mut n = 0u64;
    for ((topic, log), payloads) in &theirs {
        let mine = ours
            .get(&(topic.clone(), *log))
            .unwrap_or_else(|| panic!("{name}: {topic}@{log} not in the vehicle's recording"));
        for p in payloads {
            n += 1;
            if topic == "/sonar/frame" {
                frames += 1;
                let a: serde_json::Value = serde_json::from_slice(p).unwrap();
                let b: serde_json::Value = serde_json::from_slice(&mine[0]).unwrap();
                assert_eq!(a["timestamp"], b["timestamp"], "{name}");
            } else {
                assert!(mine.contains(p), "{name}: {topic}@{log} differs");
            }
        }
    }
    assert_eq!(n, sent, "{name}");
    frames
}

#[test]
fn a_topside_records_two_vehicles_over_loopback_byte_for_byte() {
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let top = tmp_dir("topside");
    let topside = spawned(
        netinspect()
            .args(["--json", "topside", "--listen", &ep, "--out"])
            .arg(top.path()),
        Stdio::piped(),
    );
    wait_listening(port);

    // Two vehicles at once: T1 (the thesis's cage) and T4 (its other
    // distance), with a budget that a lockstep mission at 100× real time
    // does not exhaust.
    let vehicles = [("T1", "v1"), ("T4", "v2")];
    let runs: Vec<_> = vehicles
        .iter()
        .map(|(scenario, name)| {
            let (run, out) = run_and_dir(&format!("tether-{name}"));
            let args = [
                "--quiet",
                "--json",
                "--tether",
                &ep,
                "--tether-name",
                name,
                "--set",
                "tether.budget_kb_per_s=200000",
                "--set",
                "tether.frame_max_kb=200",
            ];
            let child = spawned(&mut mission(scenario, &args, &run, &out), Stdio::piped());
            (child, out, *name)
        })
        .collect();
    let done = finished(runs);
    let report = stop_topside(topside);

    for (metrics, out, name) in &done {
        // The control loops did not notice the tether.
        assert_eq!(metrics.deadline_misses, 0, "{name}");
        let (up, v) = uplink_and_topside(out, name, &report);
        let sent = up["sent"].as_u64().unwrap();
        assert!(sent > 500, "{name}: only {sent} messages sent: {up}");
        assert_eq!(up["dropped_queue"], 0, "{name}: {up}");
        assert_eq!(up["dropped_budget"], 0, "{name}: {up}");
        assert_eq!(up["acked"].as_u64(), Some(sent), "{name}: {up}");
        assert_eq!(v["recorded"].as_u64(), Some(sent), "{name}: {v}");
        assert_eq!(v["lost"], 0, "{name}: {v}");
        assert!(v["latency_samples"].as_u64().unwrap() > 100, "{name}: {v}");
        let recs = v["recordings"].as_array().unwrap();
        assert_eq!(recs.len(), 1, "{name}: {v}");
        let rec = top.join(recs[0].as_str().unwrap());
        let frames = same_messages(&rec, &out.join("recording.mcap"), sent, name);
        assert!(frames > 50, "{name}: {frames} frames");
        let theirs = messages(&rec);
        for t in [
            "/detector/measurement",
            "/guidance/references",
            "/monitor/health",
            "/monitor/events",
            "/plant/nav_state",
        ] {
            assert!(theirs.keys().any(|(k, _)| k == t), "{name}: no {t}");
        }
    }
}

/// A TCP relay on loopback standing in for the tether: `cut` makes it a
/// black hole (nothing forwarded, nothing closed: as a severed cable, the
/// peers notice only by their own timeouts); when the cut ends, the
/// connections of before it are closed and new ones go through.
struct Tether {
    port: u16,
    cut: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// Incremented at the end of each cut: connections of an older epoch close.
    epoch: std::sync::Arc<std::sync::atomic::AtomicU64>,
    /// Bytes forwarded, both ways: the wire's count (Zenoh's framing and
    /// TCP payload, not the uplink's own).
    bytes: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl Tether {
    fn to(target: u16) -> Self {
        use std::io::{Read, Write};
        use std::sync::atomic::Ordering::SeqCst;
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = l.local_addr().unwrap().port();
        let cut = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let epoch = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let bytes = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (c, e, n) = (cut.clone(), epoch.clone(), bytes.clone());
        std::thread::spawn(move || {
            for s in l.incoming().flatten() {
                let Ok(t) = std::net::TcpStream::connect(("127.0.0.1", target)) else {
                    continue;
                };
                let mine = e.load(SeqCst);
                for (mut a, mut b) in [(s.try_clone().unwrap(), t.try_clone().unwrap()), (t, s)] {
                    let (c, e, n) = (c.clone(), e.clone(), n.clone());
                    std::thread::spawn(move || {
                        a.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
                        let mut buf = vec![0u8; 64 << 10];
                        loop {
                            if e.load(SeqCst) != mine {
                                let _ = a.shutdown(std::net::Shutdown::Both);
                                let _ = b.shutdown(std::net::Shutdown::Both);
                                return;
                            }
                            if c.load(SeqCst) {
                                std::thread::sleep(Duration::from_millis(20));
                                continue;
                            }
                            match a.read(&mut buf) {
                                Ok(0) => {
                                    let _ = b.shutdown(std::net::Shutdown::Both);
                                    return;
                                }
                                Ok(k) => {
                                    if b.write_all(&buf[..k]).is_err() {
                                        return;
                                    }
                                    n.fetch_add(k as u64, SeqCst);
                                }
                                Err(e)
                                    if matches!(
                                        e.kind(),
                                        std::io::ErrorKind::WouldBlock
                                            | std::io::ErrorKind::TimedOut
                                    ) => {}
                                Err(_) => {
                                    let _ = b.shutdown(std::net::Shutdown::Both);
                                    return;
                                }
                            }
                        }
                    });
                }
            }
        });
        Self {
            port,
            cut,
            epoch,
            bytes,
        }
    }

    fn set_cut(&self, on: bool) {
        use std::sync::atomic::Ordering::SeqCst;
        self.cut.store(on, SeqCst);
        if !on {
            self.epoch.fetch_add(1, SeqCst);
        }
    }
}

/// Waits for `<dir>/live.json` and returns its `http` URL.
fn live_url(dir: &Path) -> String {
    let p = dir.join("live.json");
    let t0 = Instant::now();
    loop {
        if let Ok(v) = std::fs::read_to_string(&p)
            .map_err(|_| ())
            .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).map_err(|_| ()))
        {
            return v["http"].as_str().unwrap().to_string();
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "{} not written",
            p.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A topside listening on a free loopback port with its live view on: the
/// process, its folder, the port and the live view's URL.
fn live_topside(name: &str) -> (std::process::Child, TmpDir, u16, String) {
    let port = free_port();
    let top = tmp_dir(name);
    let topside = spawned(
        netinspect()
            .args([
                "--json",
                "topside",
                "--listen",
                &format!("tcp/127.0.0.1:{port}"),
            ])
            .args(["--live", "127.0.0.1:0", "--out"])
            .arg(top.path()),
        Stdio::piped(),
    );
    wait_listening(port);
    let url = live_url(top.path());
    (topside, top, port, url)
}

#[test]
fn vehicles_cut_for_30_s_carry_on_or_hold_and_the_topsides_copy_has_no_gap() {
    let (topside, top, port, url) = live_topside("topside-cut");
    let tether = Tether::to(port);

    // 70 s of T1, T4 and pen50 (two pens) in real time; the tethers of
    // "cut" (which carries on, the default) and "held" (`tether.on_loss =
    // "hold"`) are cut from 15 s to 45 s, "v2"'s is not.
    let vehicles = [
        ("T1", "cut", tether.port, "carry_on"),
        ("T4", "held", tether.port, "hold"),
        ("pen50", "v2", port, "carry_on"),
    ];
    let t0 = Instant::now();
    let runs: Vec<_> = vehicles
        .iter()
        .map(|(scenario, name, p, on_loss)| {
            let (run, out) = run_and_dir(&format!("tether-rt-{name}"));
            let ep = format!("tcp/127.0.0.1:{p}");
            let on_loss = format!("tether.on_loss=\"{on_loss}\"");
            let args = [
                "--quiet",
                "--json",
                "--realtime",
                "--set",
                "mission.max_duration_s=70",
                "--set",
                &on_loss,
                "--tether",
                &ep,
                "--tether-name",
                name,
            ];
            let child = spawned(&mut mission(scenario, &args, &run, &out), Stdio::piped());
            (child, out, *name)
        })
        .collect();
    let at = |s: u64| {
        while t0.elapsed() < Duration::from_secs(s) {
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    // The farm page with both vehicles on it, before the cut.
    at(4);
    let png = top.join("farm_page.png");
    let shot =
        crate::live::screenshot_page(&url, &png, "JSON.stringify(window.farmStats || {})", |s| {
            s["vehicles"].as_u64().unwrap_or(0) >= 2 && s["messages"].as_u64().unwrap_or(0) >= 60
        });
    match &shot {
        Some(s) => {
            assert!(s["vehicles"].as_u64().unwrap_or(0) >= 3, "farm page: {s}");
            if let Some(d) = std::env::var_os("NETINSPECT_FARM_PNG") {
                std::fs::copy(&png, d).unwrap();
            }
        }
        None => assert!(
            std::env::var_os("NETINSPECT_REQUIRE_BROWSER").is_none(),
            "no headless browser, and NETINSPECT_REQUIRE_BROWSER is set"
        ),
    }
    at(15);
    tether.set_cut(true);
    at(45);
    tether.set_cut(false);
    let done = finished(runs);
    let wall_s = t0.elapsed().as_secs_f64();
    let report = stop_topside(topside);
    // On the wire: the two cut vehicles' tether (the relay), replays
    // included, within their two budgets.
    let wire_bytes_per_s = tether.bytes.load(std::sync::atomic::Ordering::SeqCst) as f64 / wall_s;
    println!(
        "{}",
        serde_json::json!({"relay_bytes_per_s_two_vehicles": wire_bytes_per_s})
    );
    assert!(wire_bytes_per_s <= 2.0 * 250e3, "{wire_bytes_per_s} B/s");
    for (metrics, out, name) in &done {
        let (up, v) = uplink_and_topside(out, name, &report);
        let loops: serde_json::Value = metrics
            .loops
            .iter()
            .map(|(k, l)| (k.clone(), serde_json::json!({"misses": l.misses, "jitter_p99_ms": l.jitter_p99_ns as f64 / 1e6})))
            .collect::<serde_json::Map<_, _>>()
            .into();
        println!(
            "{}",
            serde_json::json!({"vehicle": name, "uplink": up, "topside": v, "loops": loops})
        );
        let sent = up["sent"].as_u64().unwrap();
        // The vehicle carried on: the link's loss cost the loops nothing
        // (a machine shared with other tests: 1 % as in the live test).
        crate::live::loops_kept_their_deadlines(metrics, name);
        // Every message sent is in the topside's recording, once.
        assert_eq!(v["lost"], 0, "{name}: {v}");
        assert_eq!(v["recorded"].as_u64(), Some(sent), "{name}: {v} / {up}");
        assert_eq!(up["acked"].as_u64(), Some(sent), "{name}: {up}");
        assert_eq!(up["dropped_budget"], 0, "{name}: {up}");
        let rec = top.join(v["recordings"][0].as_str().unwrap());
        same_messages(&rec, &out.join("recording.mcap"), sent, name);
        // The budget held on the wire, replays included (averaged over
        // the run; the bucket allows one second's burst).
        let bps = up["bytes_per_s"].as_f64().unwrap();
        assert!(
            bps <= up["budget_bytes_per_s"].as_f64().unwrap(),
            "{name}: {up}"
        );
        let operator: Vec<&str> = crate::event_texts(metrics, "operator");
        if *name == "held" {
            // Paused once the loss was noticed, resumed when it was over.
            assert_eq!(up["loss_holds"], 1, "{up}");
            assert_eq!(up["loss_resumes"], 1, "{up}");
            assert!(
                operator.iter().any(|t| t.starts_with("accepted: pause")),
                "{operator:?}"
            );
            assert!(
                operator.iter().any(|t| t.starts_with("accepted: resume")),
                "{operator:?}"
            );
        } else {
            assert_eq!(up["loss_holds"], 0, "{up}");
            assert!(operator.is_empty(), "{operator:?}");
        }
        if *name != "v2" {
            // The topside saw the vehicle go and come back, asked for the
            // gap and got it.
            assert!(v["detached"].as_u64().unwrap() >= 1, "{v}");
            assert!(v["attached"].as_u64().unwrap() >= 2, "{v}");
            assert!(up["replayed"].as_u64().unwrap() > 100, "{up}");
            assert!(v["repaired"].as_u64().unwrap() > 100, "{v}");
        }
    }
}

/// `POST /command?QUERY` to the topside's live server; the JSON answer.
fn command(url: &str, query: &str) -> serde_json::Value {
    use std::io::{Read, Write};
    let host = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = std::net::TcpStream::connect(host).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    write!(
        s,
        "POST /command?{query} HTTP/1.1\r\nHost: {host}\r\nX-Netinspect-Command: 1\r\nContent-Length: 0\r\n\r\n"
    )
    .unwrap();
    let mut r = String::new();
    s.read_to_string(&mut r).unwrap();
    let body = r.split("\r\n\r\n").nth(1).unwrap_or("");
    serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {r}"))
}

#[test]
fn the_topside_commands_a_vehicle_and_guidance_refuses_what_is_unsafe() {
    let (topside, _top, port, url) = live_topside("topside-cmd");
    // T1 in real time; the frames are blank for the first 12 s (no valid
    // track then).
    let (run, out) = run_and_dir("tether-cmd");
    let ep = format!("tcp/127.0.0.1:{port}");
    let args = [
        "--quiet",
        "--json",
        "--realtime",
        "--set",
        "mission.max_duration_s=90",
        "--fault",
        "blank:frames@0s+12s",
        "--tether",
        &ep,
        "--tether-name",
        "op",
    ];
    let t0 = Instant::now();
    let child = spawned(&mut mission("T1", &args, &run, &out), Stdio::piped());
    let at = |s: u64| {
        while t0.elapsed() < Duration::from_secs(s) {
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    at(4);
    let pause = command(&url, "vehicle=op&kind=pause");
    assert_eq!(pause["accepted"], true, "{pause}");
    let resume = command(&url, "vehicle=op&kind=resume");
    assert_eq!(resume["accepted"], false, "{resume}");
    assert!(
        resume["text"].as_str().unwrap().contains("no valid track"),
        "{resume}"
    );
    let deep = command(&url, "vehicle=op&kind=set_depths&depths=2.5,500");
    assert_eq!(deep["accepted"], false, "{deep}");
    assert!(deep["text"].as_str().unwrap().contains("500"), "{deep}");
    let home = command(&url, "vehicle=op&kind=return");
    assert_eq!(home["accepted"], false, "{home}");
    assert!(
        home["text"].as_str().unwrap().contains("never acquired"),
        "{home}"
    );
    let bad = command(&url, "vehicle=op&kind=dive");
    assert_eq!(bad["accepted"], false, "{bad}");
    let nobody = command(&url, "vehicle=ghost&kind=pause");
    assert_eq!(nobody["accepted"], false, "{nobody}");
    // Frames back: a valid track again, resume is taken; then the depth
    // plan and the abort.
    at(24);
    let resume = command(&url, "vehicle=op&kind=resume");
    assert_eq!(resume["accepted"], true, "{resume}");
    let depths = command(&url, "vehicle=op&kind=set_depths&depths=2.5,3.0");
    assert_eq!(depths["accepted"], true, "{depths}");
    // Some metres into the approach: the way back out to where the cage
    // was acquired takes several seconds, an abort is taken during it.
    at(30);
    let home = command(&url, "vehicle=op&kind=return");
    assert_eq!(home["accepted"], true, "{home}");
    let twice = command(&url, "vehicle=op&kind=return");
    assert!(
        twice["text"]
            .as_str()
            .unwrap()
            .contains("already returning"),
        "{twice}"
    );
    let abort = command(&url, "vehicle=op&kind=abort");
    assert_eq!(abort["accepted"], true, "{abort}");
    let again = command(&url, "vehicle=op&kind=resume");
    assert_eq!(again["accepted"], false, "{again}");
    // The abort ended the mission (phase done) well before its 90 s.
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let m = metrics_of(&o);
    assert!(t0.elapsed() < Duration::from_secs(60), "{:?}", t0.elapsed());
    let answers: Vec<&str> = crate::event_texts(&m, "operator");
    // Guidance answered each command that reached it (the last resume may
    // find the stack already ending).
    assert!(answers.len() >= 9, "{answers:?}");
    assert!(
        answers.iter().any(|t| t.starts_with("accepted: return")),
        "{answers:?}"
    );
    assert!(
        answers.iter().any(|t| t.starts_with("accepted: abort")),
        "{answers:?}"
    );
    let report = stop_topside(topside);
    assert_eq!(report["commands"].as_array().unwrap().len(), 12, "{report}");
}

/// `netinspect topside --connect EP --live 127.0.0.1:0 --out DIR/NAME
/// [--zenoh-config CFG]`: the child and its folder.
fn connecting_topside(
    dir: &Path,
    name: &str,
    ep: &str,
    cfg: Option<PathBuf>,
) -> (std::process::Child, PathBuf) {
    let out = dir.join(name);
    let mut c = netinspect();
    c.args([
        "--json",
        "topside",
        "--connect",
        ep,
        "--live",
        "127.0.0.1:0",
        "--out",
    ])
    .arg(&out);
    if let Some(cfg) = cfg {
        c.arg("--zenoh-config").arg(cfg);
    }
    (spawned(&mut c, Stdio::null()), out)
}

/// A realtime T1 of `duration_s` as vehicle `name`, its tether listening on
/// `ep` with the Zenoh config `cfg`: the child (stdout and stderr piped) and
/// its output folder.
fn listening_vehicle(
    name: &str,
    ep: &str,
    cfg: &Path,
    duration_s: u32,
) -> (std::process::Child, TmpDir) {
    let (run, out) = run_and_dir(&format!("tether-{name}"));
    let args = [
        "--quiet".to_string(),
        "--json".into(),
        "--realtime".into(),
        "--set".into(),
        format!("mission.max_duration_s={duration_s}"),
        "--set".into(),
        format!("tether.listen=[\"{ep}\"]"),
        "--set".into(),
        format!("tether.zenoh_config={:?}", cfg.display().to_string()),
        "--tether-name".into(),
        name.into(),
    ];
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut cmd = mission("T1", &args, &run, &out);
    let child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    (child, out)
}

#[test]
fn only_a_topside_with_the_credentials_gets_anything_from_the_vehicle() {
    // The vehicle runs deploy/tether/vehicle.json5 as shipped (its address
    // and dictionary file put here): a dictionary of two users, `topside`
    // who commands and `viewer` who only watches (Zenoh's access control).
    // Four topsides connect to it: the operator's, the viewer's, one with
    // a wrong password, one with no credentials.
    let dir = tmp_dir("tether-auth-top");
    let port = free_port();
    std::fs::write(dir.join("users.txt"), "topside:s3cret\nviewer:look\n").unwrap();
    let deploy = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/tether");
    let shipped = std::fs::read_to_string(deploy.join("vehicle.json5")).unwrap();
    let vehicle_cfg = dir.join("vehicle.json5");
    let users = dir.join("users.txt").display().to_string();
    let here = shipped
        .replace("tcp/192.168.2.2:7447", &format!("tcp/127.0.0.1:{port}"))
        .replace("/etc/netinspect/tether-users.txt", &users);
    assert!(here != shipped && here.contains(&users));
    std::fs::write(&vehicle_cfg, here).unwrap();
    let topside_shipped = std::fs::read_to_string(deploy.join("topside.json5")).unwrap();
    let cred = |name: &str, user: &str, pwd: &str| {
        let p = dir.join(format!("{name}.json5"));
        let c = topside_shipped
            .replace(r#"user: "topside""#, &format!(r#"user: "{user}""#))
            .replace("change-me", pwd);
        std::fs::write(&p, c).unwrap();
        p
    };
    let ep = format!("tcp/127.0.0.1:{port}");
    let topside = |name: &str, cfg: Option<PathBuf>| connecting_topside(&dir, name, &ep, cfg);
    let (good, good_out) = topside("good", Some(cred("good", "topside", "s3cret")));
    let (viewer, viewer_out) = topside("viewer", Some(cred("viewer", "viewer", "look")));
    let (wrong, wrong_out) = topside("wrong", Some(cred("wrong", "topside", "guess")));
    let (none, none_out) = topside("none", None);
    let (good_url, viewer_url, wrong_url, none_url) = (
        live_url(&good_out),
        live_url(&viewer_out),
        live_url(&wrong_out),
        live_url(&none_out),
    );

    let (child, out) = listening_vehicle("guarded", &ep, &vehicle_cfg, 20);
    std::thread::sleep(Duration::from_secs(8));
    // Only the topside with the credentials can command the vehicle.
    let a = command(&good_url, "vehicle=guarded&kind=pause");
    assert_eq!(a["accepted"], true, "{a}");
    // A viewer's own session asking on a wildcard that covers the command
    // key, with a command's parameters: refused by the access control (and
    // the uplink takes commands on the exact key only).
    let raw = netinspect_tether::Endpoints {
        connect: vec![ep.clone()],
        listen: vec![],
        zenoh_config: cred("raw", "viewer", "look").display().to_string(),
    }
    .open()
    .unwrap();
    let replies = {
        use zenoh::Wait as _;
        raw.get("netinspect/guarded/*?id=99;kind=abort;from=intruder")
            .timeout(Duration::from_secs(3))
            .wait()
            .unwrap()
    };
    let mut answered = vec![];
    while let Ok(r) = replies.recv() {
        if let Ok(s) = r.result() {
            answered.push(String::from_utf8_lossy(&s.payload().to_bytes()).to_string());
        }
    }
    let taken = |a: &String| {
        serde_json::from_str::<serde_json::Value>(a).is_ok_and(|v| v["accepted"] == true)
    };
    assert!(!answered.iter().any(taken), "{answered:?}");
    drop(raw);
    for url in [&viewer_url, &wrong_url, &none_url] {
        let a = command(url, "vehicle=guarded&kind=abort");
        assert_eq!(a["accepted"], false, "{a}");
        assert!(
            a["text"].as_str().unwrap().contains("not on the tether"),
            "{a}"
        );
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let up: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tether.json")).unwrap()).unwrap();
    let reports: Vec<serde_json::Value> = [good, viewer, wrong, none]
        .into_iter()
        .map(stop_topside)
        .collect();
    // The operator's and the viewer's topsides hold everything; the others
    // nothing.
    for r in &reports[..2] {
        let v = &r["vehicles"][0];
        assert_eq!(v["recorded"], up["sent"], "{v} / {up}");
        assert_eq!(v["lost"], 0, "{v}");
    }
    // Guidance saw one command: the operator's pause.
    let m = metrics_of(&o);
    let answers: Vec<&str> = crate::event_texts(&m, "operator");
    assert_eq!(answers, ["accepted: pause: holding"], "{answers:?}");
    for r in &reports[2..] {
        assert_eq!(r["vehicles"].as_array().unwrap().len(), 0, "{r}");
    }
    // The refusals are in the vehicle's log.
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(log.contains("Invalid password"), "{log}");
    assert!(log.contains("Expected extension"), "{log}");
}

#[test]
fn over_tls_only_a_topside_with_a_certificate_of_the_farm_s_ca_gets_anything() {
    // The vehicle runs deploy/tether/vehicle-tls.json5 as shipped (mutual
    // TLS), with tests/data/tls's test-only certificates in place of
    // /etc/netinspect/tls. Four topsides: the farm's (topside-tls.json5 as
    // shipped: a certificate of the farm's CA), a stranger's (a certificate
    // of another CA), one with the CA but no certificate of its own, one in
    // plain TCP.
    let dir = tmp_dir("tether-tls-top");
    let port = free_port();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let certs = root.join("tests/data/tls").display().to_string();
    let ship = |file: &str, as_name: &str, swaps: &[(&str, &str)]| -> PathBuf {
        let shipped = std::fs::read_to_string(root.join("deploy/tether").join(file)).unwrap();
        let mut s = shipped.replace("/etc/netinspect/tls", &certs);
        for (a, b) in swaps {
            assert!(s.contains(a), "{file}: no {a}");
            s = s.replace(a, b);
        }
        assert_ne!(s, shipped);
        let p = dir.join(as_name);
        std::fs::write(&p, s).unwrap();
        p
    };
    let ep = format!("tls/127.0.0.1:{port}");
    let vehicle_cfg = ship(
        "vehicle-tls.json5",
        "vehicle.json5",
        &[("tls/192.168.2.2:7447", &ep)],
    );
    let farm = ship("topside-tls.json5", "farm.json5", &[]);
    let stranger = ship(
        "topside-tls.json5",
        "stranger.json5",
        &[
            ("topside.key", "stranger.key"),
            ("topside.pem", "stranger.pem"),
        ],
    );
    let no_cert = ship(
        "topside-tls.json5",
        "no-cert.json5",
        &[
            (
                &format!(r#"connect_private_key: "{certs}/topside.key","#),
                "",
            ),
            (
                &format!(r#"connect_certificate: "{certs}/topside.pem","#),
                "",
            ),
            ("enable_mtls: true,", ""),
        ],
    );
    let tcp = format!("tcp/127.0.0.1:{port}");
    let tops = [
        connecting_topside(&dir, "farm", &ep, Some(farm)),
        connecting_topside(&dir, "stranger", &ep, Some(stranger)),
        connecting_topside(&dir, "no-cert", &ep, Some(no_cert)),
        connecting_topside(&dir, "plain", &tcp, None),
    ];
    let urls: Vec<String> = tops.iter().map(|(_, out)| live_url(out)).collect();
    let (child, out) = listening_vehicle("sealed", &ep, &vehicle_cfg, 15);
    std::thread::sleep(Duration::from_secs(7));
    let a = command(&urls[0], "vehicle=sealed&kind=pause");
    assert_eq!(a["accepted"], true, "{a}");
    for url in &urls[1..] {
        let a = command(url, "vehicle=sealed&kind=abort");
        assert_eq!(a["accepted"], false, "{a}");
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let up: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tether.json")).unwrap()).unwrap();
    let reports: Vec<serde_json::Value> = tops.into_iter().map(|(c, _)| stop_topside(c)).collect();
    let v = &reports[0]["vehicles"][0];
    assert_eq!(v["recorded"], up["sent"], "{v} / {up}");
    assert_eq!(v["lost"], 0, "{v}");
    for r in &reports[1..] {
        assert_eq!(r["vehicles"].as_array().unwrap().len(), 0, "{r}");
    }
    let m = metrics_of(&o);
    let answers: Vec<&str> = crate::event_texts(&m, "operator");
    assert_eq!(answers, ["accepted: pause: holding"], "{answers:?}");
    // The refusals are in the vehicle's log (rustls's, through Zenoh's).
    let log = String::from_utf8_lossy(&o.stderr);
    for why in [
        "UnknownIssuer",
        "peer sent no certificates",
        "InvalidContentType",
    ] {
        assert!(log.contains(why), "no {why}: {log}");
    }
}
