//! The live operator view (issue 18): a Foxglove WebSocket client sees the
//! channels of a running realtime mission and receives messages on each; a
//! headless Chromium (when installed) renders the web page with a frame and
//! its overlay.

use crate::*;
use netinspect_live::probe::Probe;
use std::io::{BufRead, Read, Write};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Waits for the run folder's `live.json` and returns the server's `host:port`.
fn live_addr(out: &Path) -> String {
    let p = out.join("live.json");
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(30) {
        if let Ok(s) = std::fs::read_to_string(&p) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&s) {
                let ws = v["ws"].as_str().unwrap();
                return ws
                    .trim_start_matches("ws://")
                    .trim_end_matches('/')
                    .to_string();
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("{} not written", p.display());
}

const TOPICS: [&str; 6] = [
    "/sonar/frame",
    "/sonar/annotations",
    "/detector/measurement",
    "/guidance/references",
    "/monitor/health",
    "/scene",
];

#[test]
fn a_foxglove_client_and_the_web_page_follow_a_realtime_mission_live() {
    let (run, out) = run_and_dir("live");
    // 30 s of T1 in real time, served on a free port (live.json names it).
    let realtime_30s = ["--realtime", "--set", "mission.max_duration_s=30"];
    let args: Vec<&str> = ["--quiet", "--json", "--live", "127.0.0.1:0"]
        .into_iter()
        .chain(realtime_30s)
        .collect();
    let mission = spawned(&mut mission("T1", &args, &run, &out), Stdio::null());
    let addr = live_addr(&out);
    let browser = std::thread::spawn({
        let addr = addr.clone();
        let png = out.join("live_page.png");
        move || screenshot(&addr, &png)
    });

    let mut p = Probe::connect(&addr).unwrap();
    assert_eq!(p.server_info["op"], "serverInfo");
    // Channels are advertised as the recorder first sees them.
    p.run_for(
        Duration::from_secs(20),
        |_| {},
        |p| TOPICS.iter().all(|t| p.channels.contains_key(*t)),
    )
    .unwrap();
    for t in TOPICS {
        let c = p
            .channels
            .get(t)
            .unwrap_or_else(|| panic!("{t} not advertised: {:?}", p.channels.keys()));
        assert_eq!(c.encoding, "json", "{t}");
        let schema: serde_json::Value = serde_json::from_str(&c.schema).unwrap();
        assert!(schema.is_object(), "{t}: schema {}", c.schema);
    }
    assert_eq!(p.channels["/sonar/frame"].schema_name, "foxglove.RawImage");
    assert_eq!(
        p.channels["/sonar/annotations"].schema_name,
        "foxglove.ImageAnnotations"
    );
    assert_eq!(p.channels["/scene"].schema_name, "foxglove.SceneUpdate");
    assert_eq!(p.subscribe(&TOPICS).unwrap().len(), TOPICS.len());
    let mut got: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
    p.run_for(
        Duration::from_secs(20),
        |r| {
            let v: serde_json::Value = serde_json::from_slice(&r.payload).unwrap();
            got.entry(r.topic.clone()).or_default().push(v);
        },
        |_| false,
    )
    .unwrap();
    for t in TOPICS {
        assert!(
            got.get(t).is_some_and(|v| !v.is_empty()),
            "nothing on {t}: {:?}",
            got.keys()
        );
    }
    // Frames are decimated to live.max_frame_hz (2 per second) and each
    // decodes to width × height pixels.
    let frames = &got["/sonar/frame"];
    assert!(
        frames.len() <= 2 * 20 + 2,
        "{} frames in 20 s",
        frames.len()
    );
    use base64::Engine;
    let f = &frames[0];
    let data = base64::engine::general_purpose::STANDARD
        .decode(f["data"].as_str().unwrap())
        .unwrap();
    assert_eq!(
        data.len() as u64,
        f["width"].as_u64().unwrap() * f["height"].as_u64().unwrap()
    );
    // The annotations of a valid measurement draw the fitted circle.
    let ann = &got["/sonar/annotations"];
    assert!(
        ann.iter()
            .any(|a| !a["points"].as_array().unwrap().is_empty()),
        "no fitted circle drawn in {} annotations",
        ann.len()
    );
    drop(p);

    let m = mission.wait_with_output().unwrap();
    assert!(m.status.success(), "{}", text(&m));
    let r = metrics_of(&m);
    // The loops kept their deadlines while two clients were served.
    loops_kept_their_deadlines(&r, "live");
    match browser.join().unwrap() {
        Some(stats) => {
            for k in [
                "frames",
                "annotations",
                "measurements",
                "references",
                "health",
            ] {
                assert!(
                    stats[k].as_u64().unwrap_or(0) > 0,
                    "page got no {k}: {stats}"
                );
            }
            let png = std::fs::read(out.join("live_page.png")).unwrap();
            assert!(
                png.starts_with(b"\x89PNG") && png.len() > 20_000,
                "{} bytes",
                png.len()
            );
        }
        None => {
            // .ci/run installs Chromium where it can and then requires it.
            assert!(
                std::env::var_os("NETINSPECT_REQUIRE_BROWSER").is_none(),
                "NETINSPECT_REQUIRE_BROWSER is set but no chromium was found"
            );
            eprintln!("chromium not installed: the web page was not rendered");
        }
    }
}

/// The browser on this machine, if any.
/// Every loop of a realtime run kept its deadlines: misses caused by a
/// machine shared with other tests are allowed up to 1 %, or one for a loop
/// with under 100 activations (the detector's 37 in 30 s).
pub fn loops_kept_their_deadlines(m: &netinspect_launcher::metrics::Metrics, run: &str) {
    for (name, l) in &m.loops {
        assert!(
            l.misses as f64 <= (0.01 * l.activations.max(1) as f64).max(1.0),
            "{run} {name}: {} misses of {} activations",
            l.misses,
            l.activations
        );
    }
}

fn chromium() -> Option<&'static str> {
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            Command::new(b)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
}

/// Opens the live page in headless Chromium, waits until it has drawn
/// every panel, saves a screenshot; the page's counters (None: no browser).
fn screenshot(addr: &str, png: &Path) -> Option<serde_json::Value> {
    let ready = |stats: &serde_json::Value| {
        [
            "frames",
            "annotations",
            "measurements",
            "references",
            "health",
        ]
        .iter()
        .all(|k| stats[*k].as_u64().unwrap_or(0) >= 3)
    };
    screenshot_page(
        &format!("http://{addr}/"),
        png,
        "JSON.stringify(window.liveStats || {})",
        ready,
    )
}

/// Opens `url` in headless Chromium (`None` where it is not installed),
/// evaluates `stats_js` (a JSON string) until `ready` says so or 25 s
/// pass, writes a screenshot to `png` and returns the last stats.
pub fn screenshot_page(
    url: &str,
    png: &Path,
    stats_js: &str,
    ready: impl Fn(&serde_json::Value) -> bool,
) -> Option<serde_json::Value> {
    let bin = chromium()?;
    let profile = tmp_dir("live-chromium");
    let mut child = Command::new(bin)
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--remote-debugging-port=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(["--window-size=1320,820", "about:blank"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let mut lines = std::io::BufReader::new(stderr).lines();
    let devtools = lines
        .by_ref()
        .map_while(Result::ok)
        .find_map(|l| l.split("DevTools listening on ").nth(1).map(str::to_string))
        .expect("chromium printed no DevTools address");
    // Keep reading its stderr so that it never blocks on a full pipe.
    std::thread::spawn(move || lines.for_each(drop));
    let host = devtools
        .trim_start_matches("ws://")
        .split('/')
        .next()
        .unwrap()
        .to_string();
    let mut http = std::net::TcpStream::connect(&host).unwrap();
    http.set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    // HTTP/1.1 (the DevTools server answers nothing to 1.0) on a kept-alive
    // connection: read the head, then Content-Length bytes.
    write!(http, "GET /json/list HTTP/1.1\r\nHost: {host}\r\n\r\n").unwrap();
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    let body = loop {
        let n = http.read(&mut chunk).unwrap();
        assert!(n > 0, "DevTools closed the connection");
        buf.extend_from_slice(&chunk[..n]);
        let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") else {
            continue;
        };
        let head = String::from_utf8_lossy(&buf[..end]).to_ascii_lowercase();
        let len: usize = head
            .lines()
            .find_map(|l| l.strip_prefix("content-length:"))
            .map(|v| v.trim().parse().unwrap())
            .unwrap();
        if buf.len() >= end + 4 + len {
            break buf[end + 4..end + 4 + len].to_vec();
        }
    };
    let list: serde_json::Value = serde_json::from_slice(&body).unwrap();
    let page = list
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["type"] == "page")
        .unwrap()["webSocketDebuggerUrl"]
        .as_str()
        .unwrap()
        .to_string();
    let (mut cdp, _) = tungstenite::connect(page.as_str()).unwrap();
    if let tungstenite::stream::MaybeTlsStream::Plain(t) = cdp.get_mut() {
        // A browser that stops answering fails the test instead of hanging it.
        t.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    }
    let mut id = 0;
    let mut call = |cdp: &mut tungstenite::WebSocket<_>,
                    method: &str,
                    params: serde_json::Value| {
        id += 1;
        let req = serde_json::json!({"id": id, "method": method, "params": params});
        cdp.send(tungstenite::Message::text(req.to_string()))
            .unwrap();
        loop {
            let m = cdp.read().unwrap();
            let Ok(v) = serde_json::from_str::<serde_json::Value>(m.to_text().unwrap_or("")) else {
                continue;
            };
            if v["id"] == id {
                return v["result"].clone();
            }
        }
    };
    call(&mut cdp, "Page.navigate", serde_json::json!({"url": url}));
    let t0 = Instant::now();
    let mut stats = serde_json::Value::Null;
    while t0.elapsed() < Duration::from_secs(25) {
        let r = call(
            &mut cdp,
            "Runtime.evaluate",
            serde_json::json!({"expression": stats_js, "returnByValue": true}),
        );
        stats =
            serde_json::from_str(r["result"]["value"].as_str().unwrap_or("{}")).unwrap_or_default();
        if ready(&stats) {
            break;
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    let shot = call(
        &mut cdp,
        "Page.captureScreenshot",
        serde_json::json!({"format": "png"}),
    );
    use base64::Engine;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(shot["data"].as_str().unwrap())
        .unwrap();
    std::fs::write(png, bytes).unwrap();
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&profile);
    Some(stats)
}
