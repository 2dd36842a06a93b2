//! Benchmarks. `bench ipc`: one-way publish → receive latency between two
//! processes for an 8-byte message, for a full `SonarFrame` written in place,
//! and for the same frame through a copying baseline (a Unix-domain socket),
//! all in one run, with the ratios.

use anyhow::{anyhow, bail, Context, Result};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use netinspect_runtime::{mono_ns, run};
use serde_json::{json, Value};
use shared_types::SonarFrame;
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Command, Stdio};
use std::time::Duration;

/// One benchmark result row.
pub fn row(name: &str, h: &Histogram<u64>) -> Value {
    json!({"name": name, "mean_ns": h.mean().round() as u64,
           "p50_ns": h.value_at_quantile(0.5), "p90_ns": h.value_at_quantile(0.9),
           "p99_ns": h.value_at_quantile(0.99), "max_ns": h.max(), "n": h.len()})
}

fn node(run_name: &str, name: &str) -> Result<Node<ipc::Service>> {
    let cfg = run::iox_config(run_name)?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| anyhow!("{e:?}"))?)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("node: {e:?}"))
}

fn svc_name(run_name: &str, t: &str) -> Result<ServiceName> {
    ServiceName::new(&run::service_name(run_name, t)).map_err(|e| anyhow!("{e:?}"))
}

/// The receiving side, run as a child process (`netinspect bench-peer`).
/// Prints one JSON object with the histogram quantiles on stdout.
pub fn peer(run_name: &str, kind: &str, n: usize, socket: Option<&str>) -> Result<()> {
    let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let spin = kind.ends_with("-spin");
    let kind = kind.trim_end_matches("-spin");
    let label = if spin {
        format!("{kind}_spin")
    } else {
        format!("{kind}_event")
    };
    match kind {
        "small" | "frame" => {
            let node = node(run_name, "bench-peer")?;
            let ev = node
                .service_builder(&svc_name(run_name, &format!("bench/{kind}.event"))?)
                .event()
                .open_or_create()
                .map_err(|e| anyhow!("{e:?}"))?;
            let listener = ev
                .listener_builder()
                .create()
                .map_err(|e| anyhow!("{e:?}"))?;
            let ready = event_service(&node, run_name, "bench/ready")?
                .notifier_builder()
                .create()
                .map_err(|e| anyhow!("{e:?}"))?;
            if kind == "small" {
                let sub = small_service(&node, run_name)?
                    .subscriber_builder()
                    .create()
                    .map_err(|e| anyhow!("{e:?}"))?;
                ready.notify().map_err(|e| anyhow!("{e:?}"))?;
                receive_n(&sub, &listener, spin, n, |x: &u64| *x, &mut h)?;
            } else {
                let sub = frame_service(&node, run_name)?
                    .subscriber_builder()
                    .create()
                    .map_err(|e| anyhow!("{e:?}"))?;
                ready.notify().map_err(|e| anyhow!("{e:?}"))?;
                let mut check = 0u64;
                let sent = |f: &SonarFrame| {
                    check = check
                        .wrapping_add(u64::from(f.data[0]) + u64::from(f.data[f.data.len() - 1]));
                    f.header.sent_mono_ns
                };
                receive_n(&sub, &listener, spin, n, sent, &mut h)?;
                std::hint::black_box(check);
            }
        }
        "socket" => {
            let path = socket.ok_or_else(|| anyhow!("--socket is required"))?;
            let mut s = UnixStream::connect(path).with_context(|| format!("connecting {path}"))?;
            let len = std::mem::size_of::<SonarFrame>();
            let mut buf = vec![0u8; len];
            for _ in 0..n {
                s.read_exact(&mut buf)?;
                // The frame's header.sent_mono_ns, wherever the ABI puts it.
                const AT: usize = std::mem::offset_of!(SonarFrame, header)
                    + std::mem::offset_of!(shared_types::Header, sent_mono_ns);
                let mut stamp = [0u8; 8];
                stamp.copy_from_slice(&buf[AT..AT + 8]);
                let lat = mono_ns().saturating_sub(u64::from_le_bytes(stamp));
                h.record(lat.max(1))?;
            }
        }
        other => bail!("unknown bench peer kind `{other}`"),
    }
    let name = if kind == "socket" {
        "socket_copy".to_string()
    } else {
        label
    };
    println!("{}", row(&name, &h));
    Ok(())
}

fn spawn_peer(
    run_name: &str,
    kind: &str,
    n: usize,
    socket: Option<&str>,
) -> Result<std::process::Child> {
    let exe = std::env::current_exe()?;
    let mut c = Command::new(exe);
    c.arg("bench-peer")
        .arg("--run")
        .arg(run_name)
        .arg("--kind")
        .arg(kind)
        .arg("--n")
        .arg(n.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    if let Some(s) = socket {
        c.arg("--socket").arg(s);
    }
    Ok(c.spawn()?)
}

fn collect(child: std::process::Child) -> Result<Value> {
    let out = child.wait_with_output()?;
    if !out.status.success() {
        bail!("bench peer failed: {}", out.status);
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .last()
        .ok_or_else(|| anyhow!("bench peer printed nothing"))?;
    Ok(serde_json::from_str(line)?)
}

/// `netinspect bench ipc`.
pub fn ipc(n: usize, gap: Duration) -> Result<Value> {
    let run_name = format!("bench-{}", std::process::id());
    run::prepare_run(&run_name)?;
    let result = ipc_inner(&run_name, n, gap);
    let _ = run::scan_nodes(&run_name);
    run::remove_run_files(&run_name);
    result
}

fn wait_ready(
    node: &Node<ipc::Service>,
    run_name: &str,
) -> Result<iceoryx2::port::listener::Listener<ipc::Service>> {
    event_service(node, run_name, "bench/ready")?
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))
}

/// Receives up to `n` samples, waiting on `listener` unless `spin`, and
/// records each one's latency from the send time `sent_ns` gives; stops
/// after 2 s without traffic (samples overwritten in a full queue are lost:
/// safe overflow).
fn receive_n<T: std::fmt::Debug + ZeroCopySend>(
    sub: &iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    listener: &iceoryx2::port::listener::Listener<ipc::Service>,
    spin: bool,
    n: usize,
    mut sent_ns: impl FnMut(&T) -> u64,
    h: &mut Histogram<u64>,
) -> Result<()> {
    let mut got = 0;
    let mut idle_since = mono_ns();
    while got < n && mono_ns() - idle_since < 2_000_000_000 {
        if !spin {
            listener
                .timed_wait(|_| {}, Duration::from_millis(200))
                .map_err(|e| anyhow!("{e:?}"))?;
        }
        while let Some(sample) = sub.receive().map_err(|e| anyhow!("{e:?}"))? {
            idle_since = mono_ns();
            let lat = mono_ns().saturating_sub(sent_ns(sample.payload()));
            h.record(lat.max(1))?;
            got += 1;
        }
    }
    Ok(())
}

type Factory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

/// The event service `name` of the bench run.
fn event_service(
    node: &Node<ipc::Service>,
    run_name: &str,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>> {
    node.service_builder(&svc_name(run_name, name)?)
        .event()
        .open_or_create()
        .map_err(|e| anyhow!("{e:?}"))
}

/// The publish-subscribe service `name` of the bench run: subscribers
/// buffer `buffer` samples; `max_subscribers`, when given, caps them
/// (else iceoryx2's default).
fn pubsub_service<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    run_name: &str,
    name: &str,
    max_subscribers: Option<usize>,
    buffer: usize,
) -> Result<Factory<T>> {
    let builder = node
        .service_builder(&svc_name(run_name, name)?)
        .publish_subscribe::<T>();
    let builder = match max_subscribers {
        Some(n) => builder.max_subscribers(n),
        None => builder,
    };
    builder
        .subscriber_max_buffer_size(buffer)
        .open_or_create()
        .map_err(|e| anyhow!("{e:?}"))
}

/// The 8-byte service of the bench run.
fn small_service(node: &Node<ipc::Service>, run_name: &str) -> Result<Factory<u64>> {
    pubsub_service(node, run_name, "bench/small", None, 4)
}

/// The frame service of the bench run.
fn frame_service(node: &Node<ipc::Service>, run_name: &str) -> Result<Factory<SonarFrame>> {
    pubsub_service(node, run_name, "bench/frame", Some(2), 2)
}

/// A notifier on the event service `<topic>.event` of the bench run.
fn bench_notifier(
    node: &Node<ipc::Service>,
    run_name: &str,
    topic: &str,
) -> Result<iceoryx2::port::notifier::Notifier<ipc::Service>> {
    event_service(node, run_name, &format!("{topic}.event"))?
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))
}

/// Starts the peer process of `kind` and waits until it has subscribed.
fn start_peer(
    ready: &iceoryx2::port::listener::Listener<ipc::Service>,
    run_name: &str,
    kind: &str,
    n: usize,
) -> Result<std::process::Child> {
    let child = spawn_peer(run_name, kind, n, None)?;
    ready
        .timed_wait(|_| {}, Duration::from_secs(20))
        .map_err(|e| anyhow!("{e:?}"))?;
    std::thread::sleep(Duration::from_millis(50));
    Ok(child)
}

/// The main side of one iceoryx2 measurement.
struct Peer<'a> {
    node: &'a Node<ipc::Service>,
    ready: &'a iceoryx2::port::listener::Listener<ipc::Service>,
    run_name: &'a str,
    n: usize,
    gap: Duration,
}

impl Peer<'_> {
    /// Starts the peer of `topic` (`<topic>[-spin]`), then `n` times: `send`
    /// message `i` on `bench/<topic>`, notify, wait `gap`; the peer's result.
    fn drive(
        &self,
        topic: &str,
        spin: bool,
        mut send: impl FnMut(usize) -> Result<()>,
    ) -> Result<Value> {
        let notifier = bench_notifier(self.node, self.run_name, &format!("bench/{topic}"))?;
        let kind = if spin {
            format!("{topic}-spin")
        } else {
            topic.to_string()
        };
        let child = start_peer(self.ready, self.run_name, &kind, self.n)?;
        for i in 0..self.n {
            send(i)?;
            notifier.notify().map_err(|e| anyhow!("{e:?}"))?;
            std::thread::sleep(self.gap);
        }
        collect(child)
    }
}

fn ipc_inner(run_name: &str, n: usize, gap: Duration) -> Result<Value> {
    let node = node(run_name, "bench-main")?;
    let ready = wait_ready(&node, run_name)?;
    let mut results = Vec::new();
    let peer = Peer {
        node: &node,
        ready: &ready,
        run_name,
        n,
        gap,
    };

    for spin in [false, true] {
        // 8-byte message.
        {
            let publisher = small_service(&node, run_name)?
                .publisher_builder()
                .create()
                .map_err(|e| anyhow!("{e:?}"))?;
            results.push(peer.drive("small", spin, |_| {
                publisher
                    .send_copy(mono_ns())
                    .map_err(|e| anyhow!("{e:?}"))?;
                Ok(())
            })?);
        }
        // Full frame, written in place.
        {
            let publisher = frame_service(&node, run_name)?
                .publisher_builder()
                .max_loaned_samples(1)
                .create()
                .map_err(|e| anyhow!("{e:?}"))?;
            results.push(peer.drive("frame", spin, |i| {
                let mut sample = publisher.loan_uninit().map_err(|e| anyhow!("{e:?}"))?;
                // SAFETY: the pointer is the loaned, aligned chunk of one frame;
                // SonarFrame is plain old data, all-zero is valid.
                unsafe { SonarFrame::zero_in_place(sample.payload_mut().as_mut_ptr()) };
                // SAFETY: initialised just above.
                let mut sample = unsafe { sample.assume_init() };
                let f = sample.payload_mut();
                f.data[0] = (i & 0xff) as u8;
                f.header.sent_mono_ns = mono_ns();
                sample.send().map_err(|e| anyhow!("{e:?}"))?;
                Ok(())
            })?);
        }
    }
    // Copying baseline: the same frame through a Unix-domain socket.
    {
        let path = format!("/tmp/netinspect-bench-{}.sock", std::process::id());
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path)?;
        let child = spawn_peer(run_name, "socket", n, Some(&path))?;
        let (mut stream, _) = listener.accept()?;
        let mut frame = SonarFrame::new_boxed();
        for i in 0..n {
            frame.data[0] = (i & 0xff) as u8;
            frame.header.sent_mono_ns = mono_ns();
            // SAFETY: SonarFrame is repr(C) plain old data without padding
            // bytes left uninitialised (it was zero-allocated), so viewing it
            // as bytes is sound; the slice lives as long as `frame`.
            let bytes = unsafe {
                std::slice::from_raw_parts(
                    (&*frame as *const SonarFrame).cast::<u8>(),
                    std::mem::size_of::<SonarFrame>(),
                )
            };
            stream.write_all(bytes)?;
            std::thread::sleep(gap);
        }
        results.push(collect(child)?);
        let _ = std::fs::remove_file(&path);
    }
    // results: small_event, frame_event, small_spin, frame_spin, socket_copy.
    // The transport ratios use the spinning subscriber (the event wake-up is
    // the same for any payload size and is reported separately).
    let p50 = |i: usize| results[i]["p50_ns"].as_f64().unwrap_or(f64::NAN);
    let ratios = json!({
        "frame_over_small": p50(3) / p50(2),
        "copy_over_frame": p50(4) / p50(3),
        "frame_over_small_event": p50(1) / p50(0),
        "copy_over_frame_event": p50(4) / p50(1),
    });
    Ok(
        json!({"bench": "ipc", "frame_bytes": std::mem::size_of::<SonarFrame>(), "results": results, "ratios": ratios}),
    )
}

/// `netinspect bench render`: render time per frame at the thesis's poses
/// (10 m, 2 m, and 2.5 m at 4 m depth from the net) on the clean scene and
/// at each clutter level (the "heavy" world also has the textured, fouled
/// net deformed in 0.15 m/s current and the collar: the R2 world), with
/// `sonar.render_threads` as configured (`set` overrides keys), against one
/// thread in the same run (frames alternated, both checked to be the same
/// bytes): the ratio is the banded stages' gain. A third simulator draws
/// each ping's speckle ahead (`Simulator::prepare_speckle`, untimed, as the
/// sonar process does between pings) and is timed on the render alone:
/// the part of the render that leaves the ping's critical path.
pub fn render(n: usize, set: &[String]) -> Result<Value> {
    let poses = [
        ("render_10m", 13.6, 2.5),
        ("render_2m", 21.4, 2.0),
        ("render_2.5m_4m_depth", 21.1, 4.0),
    ];
    let worlds: [(&str, &[&str]); 3] = [
        ("", &[]),
        ("_typical", &["clutter.level=typical"]),
        (
            "_heavy",
            &[
                "clutter.level=heavy",
                "pen.mesh_size_m=0.05",
                "pen.mesh_contrast=0.8",
                "pen.fouling_share=0.25",
                "pen.drift_m_per_mps2=10",
                "pen.lift_per_mps2=2",
                "environment.current_ned_mps=[0.0, 0.15]",
                "pen.collar_pipe_diameter_m=0.45",
            ],
        ),
    ];
    let hist = || Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3);
    let mut results = Vec::new();
    let mut p50 = Vec::new();
    let mut p50_one = Vec::new();
    let mut p50_ahead = Vec::new();
    let mut period_ns = 0.8e9;
    let mut threads = 1;
    for (suffix, world) in worlds {
        let mut keys: Vec<String> = world.iter().map(|x| x.to_string()).collect();
        keys.extend(set.iter().cloned());
        let cfg = netinspect_config::Config::for_scenario("T1", &keys)?;
        threads = cfg.sonar.render_threads;
        let mut one_cfg = cfg.clone();
        one_cfg.sonar.render_threads = 1;
        period_ns = shared_types::time::s_to_ns(cfg.time.sonar_period_s) as f64;
        let mut sim = netinspect_sonar::Simulator::new(&cfg)?;
        let mut one = netinspect_sonar::Simulator::new(&one_cfg)?;
        let mut ahead = netinspect_sonar::Simulator::new(&cfg)?;
        let mut frame = SonarFrame::new_boxed();
        let mut frame_one = SonarFrame::new_boxed();
        let mut frame_ahead = SonarFrame::new_boxed();
        let (mut all, mut all_one, mut all_ahead) = (hist()?, hist()?, hist()?);
        for (name, x, z) in poses {
            let mut h = hist()?;
            let pose = netinspect_sonar::SonarPose {
                position_ned_m: [x, 0.0, z],
                yaw_rad: 0.0,
            };
            for i in 0..n.max(1) {
                let ctx = netinspect_sonar::PingContext {
                    time_s: i as f64 * cfg.time.sonar_period_s,
                    velocity_rel_water_body_mps: [0.0, 0.2, 0.0],
                    structure: true,
                };
                let t0 = mono_ns();
                sim.render_at(&pose, &ctx, 1, i as u64, &mut frame)?;
                let dt = (mono_ns() - t0).max(1);
                h.record(dt)?;
                all.record(dt)?;
                let t0 = mono_ns();
                one.render_at(&pose, &ctx, 1, i as u64, &mut frame_one)?;
                all_one.record((mono_ns() - t0).max(1))?;
                ahead.prepare_speckle(1, i as u64);
                let t0 = mono_ns();
                ahead.render_at(&pose, &ctx, 1, i as u64, &mut frame_ahead)?;
                all_ahead.record((mono_ns() - t0).max(1))?;
                if frame.data[..] != frame_one.data[..] || frame.data[..] != frame_ahead.data[..] {
                    anyhow::bail!(
                        "bench render: {name}{suffix} frame {i} differs between {threads} threads, 1 thread and the speckle drawn ahead"
                    );
                }
            }
            results.push(row(&format!("{name}{suffix}"), &h));
        }
        results.push(row(&format!("render_all{suffix}"), &all));
        results.push(row(&format!("render_all{suffix}_1_thread"), &all_one));
        results.push(row(
            &format!("render_all{suffix}_speckle_ahead"),
            &all_ahead,
        ));
        p50.push(all.value_at_quantile(0.5) as f64);
        p50_one.push(all_one.value_at_quantile(0.5) as f64);
        p50_ahead.push(all_ahead.value_at_quantile(0.5) as f64);
    }
    Ok(
        json!({"bench": "render", "render_threads": threads, "results": results,
              "ratios": {"ping_period_over_render_p50": period_ns / p50[0],
                         "typical_over_clean_p50": p50[1] / p50[0],
                         "heavy_over_clean_p50": p50[2] / p50[0],
                         "ping_period_over_heavy_p50": period_ns / p50[2],
                         "threads_over_1_thread_p50_clean": p50[0] / p50_one[0],
                         "threads_over_1_thread_p50_heavy": p50[2] / p50_one[2],
                         "speckle_ahead_over_at_ping_p50_clean": p50_ahead[0] / p50[0],
                         "speckle_ahead_over_at_ping_p50_heavy": p50_ahead[2] / p50[2]}}),
    )
}

/// `bench tether` (issue 34): each loop's period jitter, p99 from its
/// Health, in realtime missions of `scenario` without and with the tether
/// to a topside started in this process (loopback), in `pairs` alternated
/// pairs (without, then with), so a slow spell of the machine falls on
/// both. Rows: per periodic loop and case, the median over the pairs of
/// the run's p99 (`p50_ns`) and the largest (`max_ns`); per loop the ratio
/// with / without of the medians; the deadline misses of each case.
pub fn tether(scenario: &str, duration_s: f64, pairs: usize) -> Result<Value> {
    use netinspect_tether::topside::{Topside, TopsideOptions};
    use std::sync::atomic::{AtomicBool, Ordering};
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let tag = std::process::id();
    let out = std::env::temp_dir().join(format!("netinspect-bench-tether-{tag}"));
    let topside = Topside::start(TopsideOptions {
        endpoints: netinspect_tether::Endpoints {
            listen: vec![endpoint.clone()],
            connect: vec![],
            zenoh_config: String::new(),
        },
        out: out.join("topside"),
        live: None,
        ..TopsideOptions::default()
    })?;
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let stopped = stop.clone();
    let top = std::thread::spawn(move || topside.run(|| stopped.load(Ordering::Relaxed)));
    let mut jitter: BTreeMap<(String, &str), Vec<f64>> = BTreeMap::new();
    let mut misses: BTreeMap<&str, u64> = BTreeMap::new();
    let mut sent = 0u64;
    let mut run_all = || -> Result<()> {
        for k in 0..pairs.max(1) {
            for case in ["without", "with"] {
                let mut set = vec![format!("mission.max_duration_s={duration_s}")];
                if case == "with" {
                    set.push(format!("tether.connect=[\"{endpoint}\"]"));
                    set.push(format!("tether.vehicle=\"bench{k}\""));
                }
                let run_out = out.join(format!("{case}-{k}"));
                let o = netinspect_launcher::run_mission(&netinspect_launcher::MissionOptions {
                    scenario: scenario.to_string(),
                    run: Some(format!("bench-tether-{tag}-{case}-{k}")),
                    out: Some(run_out.clone()),
                    seed: None,
                    set,
                    realtime: true,
                    progress: false,
                    processes: shared_types::ProcessId::STACK.to_vec(),
                    faults: Vec::new(),
                    report: None,
                })?;
                for (name, l) in &o.metrics.loops {
                    jitter
                        .entry((name.clone(), case))
                        .or_default()
                        .push(l.jitter_p99_ns as f64 * 1e-9);
                    *misses.entry(case).or_default() += l.misses;
                }
                if case == "with" {
                    let up: Value = serde_json::from_str(&std::fs::read_to_string(
                        run_out.join("tether.json"),
                    )?)?;
                    if up.get("error").is_some() {
                        bail!("the tether failed: {up}");
                    }
                    sent += up["sent"].as_u64().unwrap_or(0);
                }
            }
        }
        Ok(())
    };
    let ran = run_all();
    stop.store(true, Ordering::Relaxed);
    let received = top
        .join()
        .map_err(|_| anyhow!("the topside's thread panicked"))??;
    let _ = std::fs::remove_dir_all(&out);
    ran?;
    let recorded: u64 = received.vehicles.iter().map(|v| v.recorded).sum();
    let ns = |s: f64| shared_types::time::s_to_ns(s.max(0.0));
    let mut results = Vec::new();
    let mut medians = BTreeMap::new();
    for ((name, case), v) in &jitter {
        // An event-driven loop (the detector's) has no period to miss.
        let periodic = |c: &str| {
            jitter
                .get(&(name.clone(), c))
                .is_some_and(|v| v.iter().any(|x| *x >= 1e-6))
        };
        if !periodic("with") && !periodic("without") {
            continue;
        }
        let m = median(&mut v.clone());
        medians.insert((name.clone(), *case), m);
        results.push(
            json!({"name": format!("jitter_p99 {name} {case}"), "p50_ns": ns(m),
                            "p99_ns": ns(m), "max_ns": ns(v.iter().cloned().fold(0.0, f64::max)),
                            "n": v.len()}),
        );
    }
    let mut ratios = serde_json::Map::new();
    for ((name, case), m) in &medians {
        if *case == "with" {
            if let Some(w) = medians
                .get(&(name.clone(), "without"))
                .filter(|w| **w > 0.0)
            {
                ratios.insert(format!("{name} jitter p99 with / without"), json!(m / w));
            }
        }
    }
    Ok(
        json!({"benchmark": "tether", "scenario": scenario, "duration_s": duration_s,
              "pairs": pairs.max(1), "results": results, "ratios": ratios,
              "deadline_misses": misses, "tether_sent": sent, "topside_recorded": recorded}),
    )
}

/// `netinspect bench sim`: whole lockstep missions with all processes,
/// `runs` times each scenario (the machine is shared and noisy: the median
/// run is the figure), each process's CPU time per sonar ping in the
/// mission (`metrics.json` footprint over the frames recorded: the next
/// regression shows as a number) and the median wall time of the barrier
/// rounds at each offset into the ping period (`{scenario}_round_{k}`: 0
/// holds the render, 1 the detection; the recorder's `latency.rounds`). `set` overrides config keys of every run
/// (e.g. `detector.threads=1`, to compare in one session).
pub fn sim(scenarios: &[String], duration_s: f64, runs: usize, set: &[String]) -> Result<Value> {
    let mut results = Vec::new();
    let mut ratios = serde_json::Map::new();
    for scenario in scenarios {
        let mut walls = Vec::new();
        let mut sims = Vec::new();
        let mut per_ping: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        // Median wall time of the rounds at each offset into the ping
        // period, per run.
        let mut rounds: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for k in 0..runs.max(1) {
            let tag = format!("{}-{k}", std::process::id());
            let mut overrides = vec![format!("mission.max_duration_s={duration_s}")];
            overrides.extend(set.iter().cloned());
            let out = std::env::temp_dir().join(format!("netinspect-bench-sim-{tag}"));
            let opts = netinspect_launcher::MissionOptions {
                scenario: scenario.clone(),
                run: Some(format!("bench-sim-{tag}")),
                out: Some(out.clone()),
                seed: None,
                set: overrides,
                realtime: false,
                progress: false,
                processes: shared_types::ProcessId::STACK.to_vec(),
                faults: Vec::new(),
                report: Some(crate::report::write_report),
            };
            let o = netinspect_launcher::run_mission(&opts)?;
            walls.push(o.wall_time_s);
            sims.push(o.sim_time_s);
            let pings = o.metrics.frames_recorded.max(1) as f64;
            for (name, p) in &o.metrics.footprint.processes {
                per_ping
                    .entry(name.clone())
                    .or_default()
                    .push(p.cpu_s / pings);
            }
            for (i, r) in o.metrics.latency.rounds.iter().enumerate() {
                if r.n > 0 {
                    rounds.entry(i).or_default().push(r.p50_ns as f64 * 1e-9);
                }
            }
            let _ = std::fs::remove_dir_all(&out);
        }
        let wall = median(&mut walls.clone());
        let sim_s = median(&mut sims);
        let (lo, hi) = walls
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), w| (a.min(*w), b.max(*w)));
        let ns = |s: f64| shared_types::time::s_to_ns(s.max(0.0));
        results.push(
            json!({"name": format!("mission_{scenario}"), "p50_ns": ns(wall),
                            "min_ns": ns(lo), "max_ns": ns(hi), "p99_ns": ns(hi), "n": walls.len(),
                            "sim_time_s": sim_s, "wall_time_s": wall, "wall_times_s": walls}),
        );
        // One row per series of seconds across the runs: the median, and
        // the largest.
        let mut median_row = |name: String, mut v: Vec<f64>| {
            let m = median(&mut v);
            results.push(json!({"name": name, "p50_ns": ns(m), "p99_ns": ns(m),
                                "max_ns": ns(v.iter().cloned().fold(0.0, f64::max)), "n": v.len()}));
        };
        for (name, v) in per_ping {
            median_row(format!("{scenario}_cpu_per_ping_{name}"), v);
        }
        for (i, v) in rounds {
            median_row(format!("{scenario}_round_{i}"), v);
        }
        ratios.insert(
            format!("speedup_over_realtime_{scenario}"),
            json!(sim_s / wall),
        );
    }
    Ok(
        json!({"bench": "sim", "runs": runs, "duration_s": duration_s, "set": set,
              "results": results, "ratios": ratios}),
    )
}

/// The median of `v` (sorted in place); NaN when empty.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// `n` (at least 1) timed detections of `frame`, also recorded in `total`;
/// `cold` forgets the track before each.
fn time_detections(
    det: &mut netinspect_detector::Detector,
    frame: &SonarFrame,
    prior: Option<[f64; 2]>,
    cold: bool,
    n: usize,
    total: &mut Histogram<u64>,
) -> Result<Histogram<u64>> {
    let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    for _ in 0..n.max(1) {
        if cold {
            det.set_previous_px(None);
        }
        let t0 = mono_ns();
        let d = det.process_frame(frame, prior);
        let dt = (mono_ns() - t0).max(1);
        std::hint::black_box(d.valid);
        h.record(dt)?;
        total.record(dt)?;
    }
    Ok(h)
}

/// `netinspect bench detector`: the whole per-frame pipeline (scan
/// conversion → measurement) on rendered frames, against OpenCV's
/// `cv2.bilateralFilter` alone on the same canvases and parameters, both
/// single-threaded, in one run (`tools/python/check_bilateral.py` drives
/// OpenCV; it also reports the filter's mean absolute difference). `set`
/// overrides config keys of both scenarios benchmarked (T1, pen50).
pub fn detector(n: usize, set: &[String]) -> Result<Value> {
    // One thread, as OpenCV is given (a `--set detector.threads=N` after it
    // wins).
    let set: Vec<String> = std::iter::once("detector.threads=1".to_string())
        .chain(set.iter().cloned())
        .collect();
    let set = &set[..];
    let cfg = netinspect_config::Config::for_scenario("T1", set)?;
    let dir = std::env::temp_dir().join(format!("netinspect-bench-det-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut sim = netinspect_sonar::Simulator::new(&cfg)?;
    let mut det = netinspect_detector::Detector::new(&cfg.detector, &cfg.scene, &cfg.sonar)?;
    let mut frame = SonarFrame::new_boxed();
    let dc = &cfg.detector;
    let mut results = Vec::new();
    let mut all = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let mut cold = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    for (name, x, z) in [
        ("d10m", 13.6, 2.5),
        ("d4m", 19.6, 2.5),
        ("d2_5m", 21.1, 2.0),
    ] {
        let pose = netinspect_sonar::SonarPose {
            position_ned_m: [x, 0.0, z],
            yaw_rad: 0.0,
        };
        sim.render(&pose, 1, 0, &mut frame)?;
        let canvas = crate::offline::canvas_of(&cfg, &frame)?;
        canvas.to_png(&dir.join(format!("{name}_input.png")))?;
        netinspect_detector::bilateral_filter(
            &canvas,
            dc.bilateral_d,
            dc.bilateral_sigma_color,
            dc.bilateral_sigma_space,
        )?
        .to_png(&dir.join(format!("{name}_ours_fma.png")))?;
        let prior = Some(netinspect_detector::prior_from_pose(
            cfg.scene.cage_center_ned_m,
            [x, 0.0],
            0.0,
            det.mount(),
            det.m_per_px(),
        ));
        // Tracking from the prior; then the acquisition alone (no prior, no
        // track, every frame).
        let h = time_detections(&mut det, &frame, prior, false, n, &mut all)?;
        results.push(row(&format!("pipeline_{name}"), &h));
        let h = time_detections(&mut det, &frame, None, true, n, &mut cold)?;
        results.push(row(&format!("acquisition_{name}"), &h));
    }
    results.push(row("pipeline_all", &all));
    results.push(row("acquisition_all", &cold));
    // Net following (issue 17): pen50's wall model on its own frames (fish,
    // clutter), 1.5, 3 and 10 m outside the net, facing it; no prior (the
    // RANSAC needs none).
    let pen = netinspect_config::Config::for_scenario("pen50", set)?;
    let mut psim = netinspect_sonar::Simulator::new(&pen)?;
    let mut wdet = netinspect_detector::Detector::new(&pen.detector, &pen.scene, &pen.sonar)?;
    let mut wall = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let c = pen.scene.true_cage_center_ned_m();
    let r = pen.scene.net_equator_radius_m;
    for (name, d) in [("d1_5m", 1.5), ("d3m", 3.0), ("d10m", 10.0)] {
        let pose = netinspect_sonar::SonarPose {
            position_ned_m: [c[0] - r - d, c[1], 4.0],
            yaw_rad: 0.0,
        };
        let ctx = netinspect_sonar::PingContext {
            time_s: 60.0,
            ..netinspect_sonar::PingContext::default()
        };
        psim.render_at(&pose, &ctx, 1, 0, &mut frame)?;
        let h = time_detections(&mut wdet, &frame, None, true, n, &mut wall)?;
        results.push(row(&format!("wall_{name}"), &h));
    }
    results.push(row("wall_all", &wall));
    let tools_py = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("python");
    let script = tools_py.join("check_bilateral.py");
    // OpenCV in a virtual environment of the build directory, made once
    // (never a `pip install` into the system Python).
    let venv = crate::pyenv::target_dir().join("py-venv-bench");
    let python = crate::pyenv::ensure(&venv, &tools_py.join("requirements-bench.txt"))
        .context("preparing OpenCV for bench detector")?;
    let out = Command::new(&python)
        .arg(&script)
        .arg(&dir)
        .args(["--d", &dc.bilateral_d.to_string()])
        .args(["--sigma-color", &dc.bilateral_sigma_color.to_string()])
        .args(["--sigma-space", &dc.bilateral_sigma_space.to_string()])
        .args([
            "--threshold",
            &dc.threshold.to_string(),
            "--runs",
            &n.max(5).to_string(),
        ])
        .output()
        .with_context(|| format!("running {} {}", python.display(), script.display()))?;
    if !out.status.success() {
        bail!(
            "OpenCV side failed ({} {}): {}",
            python.display(),
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let cv: Value = serde_json::from_slice(&out.stdout)?;
    let mut cv_ms = Vec::new();
    let mut mads = Vec::new();
    if let Some(imgs) = cv["images"].as_array() {
        for im in imgs {
            if let Some(ms) = im["ms_ipp_1thread"]["median_ms"].as_f64() {
                cv_ms.push(ms);
            }
            if let Some(m) = im["ipp_vs_fma"]["mad"].as_f64() {
                mads.push(m);
            }
        }
    }
    let cv_med = if cv_ms.is_empty() {
        f64::NAN
    } else {
        cv_ms.iter().sum::<f64>() / cv_ms.len() as f64
    };
    let mad_max = mads.iter().cloned().fold(0.0, f64::max);
    let ours_ms = all.value_at_quantile(0.5) as f64 / 1e6;
    // As a mission runs it: tracked frames and, every
    // `detector.acquire_check_every` of them, the search's check: the mean.
    let ours_mean_ms = all.mean() / 1e6;
    let cold_ms = cold.value_at_quantile(0.5) as f64 / 1e6;
    let wall_ms = wall.value_at_quantile(0.5) as f64 / 1e6;
    results.push(
        json!({"name": "opencv_bilateral_1thread", "p50_ns": (cv_med * 1e6) as u64,
                        "p99_ns": (cv_med * 1e6) as u64, "n": n, "per_image": cv["images"]}),
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(
        json!({"bench": "detector", "opencv": cv["opencv"], "results": results,
              "bilateral_mad_max_grey_levels": mad_max,
              "ratios": {"pipeline_over_opencv_bilateral": ours_ms / cv_med,
                         "pipeline_mean_over_opencv_bilateral": ours_mean_ms / cv_med,
                         "acquisition_over_opencv_bilateral": cold_ms / cv_med,
                         "wall_over_opencv_bilateral": wall_ms / cv_med}}),
    )
}

/// `netinspect bench bridge`: from control's force to the pilot input on
/// the wire. Each of `n` forces (a sweep over the reachable range, T1's
/// thrusters) is inverted into a MANUAL_CONTROL (`force_to_pilot_input`),
/// framed as MAVLink 2, sent over loopback UDP and decoded by the receiving
/// link (`pilot_input_to_wire`), and both in one (`force_to_wire`). The
/// baseline, in the same run, is a MANUAL_CONTROL frame encoded beforehand,
/// sent and decoded the same way (`udp_loopback_baseline`): the ratio says
/// what the bridge's inverse and framing add to the link.
pub fn bridge(n: usize) -> Result<Value> {
    use netinspect_ardusub::inverse::Model;
    use netinspect_ardusub::params::Params;
    use netinspect_ardusub::t200::Curve;
    use netinspect_mavlink::Link;
    let cfg = netinspect_config::Config::for_scenario("T1", &[])?;
    let model = Model::new(
        &Params::default(),
        1.0,
        Curve::t200(cfg.thrusters.max_forward_n, cfg.thrusters.max_reverse_n),
        cfg.thrusters.horizontal_arm_m,
    );
    let mut rx = Link::open(&"udpin:127.0.0.1:0".parse()?, 1, 1)?;
    let port = rx
        .local_addr()
        .ok_or_else(|| anyhow!("no local address"))?
        .port();
    let mut tx = Link::open(&format!("udpout:127.0.0.1:{port}").parse()?, 255, 191)?;
    let hist = || Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3);
    let (mut inv, mut wire, mut both, mut base) = (hist()?, hist()?, hist()?, hist()?);
    let n = n.max(1);
    let ready = netinspect_mavlink::encode(
        0,
        255,
        191,
        &netinspect_mavlink::manual_control(1, 0, 0, 500, 0),
    );
    for i in 0..n {
        // A deterministic sweep: surge, sway, heave, yaw within ±60 % of
        // what the thrusters give each alone.
        let f = |k: usize, full: f64| {
            let x = ((i * (2 * k + 3)) % 97) as f64 / 96.0 * 2.0 - 1.0;
            0.6 * full * x
        };
        let tau = [f(0, 140.0), f(1, 140.0), f(2, 160.0), f(3, 20.0)];
        let t0 = mono_ns();
        let p = model.pilot_for(tau);
        let t1 = mono_ns();
        tx.send(&netinspect_mavlink::manual_control(1, p.x, p.y, p.z, p.r))?;
        let got = rx.recv(Duration::from_secs(1))?;
        let t2 = mono_ns();
        if got.is_none() {
            bail!("a MANUAL_CONTROL did not arrive over loopback within 1 s");
        }
        inv.record((t1 - t0).max(1))?;
        wire.record((t2 - t1).max(1))?;
        both.record((t2 - t0).max(1))?;
        // Baseline: the same sockets and receiving call, a frame encoded
        // beforehand (what the link costs without the bridge's work).
        let t3 = mono_ns();
        tx.send_bytes(&ready)?;
        if rx.recv(Duration::from_secs(1))?.is_none() {
            bail!("the baseline frame did not arrive over loopback within 1 s");
        }
        base.record((mono_ns() - t3).max(1))?;
    }
    let p50 = |h: &Histogram<u64>| h.value_at_quantile(0.5) as f64;
    let p99 = |h: &Histogram<u64>| h.value_at_quantile(0.99) as f64;
    Ok(json!({"bench": "bridge", "results": [
        row("force_to_pilot_input", &inv),
        row("pilot_input_to_wire", &wire),
        row("force_to_wire", &both),
        row("udp_loopback_baseline", &base),
    ], "ratios": {
        "force_to_wire_over_baseline_p50": p50(&both) / p50(&base),
        "force_to_wire_over_baseline_p99": p99(&both) / p99(&base),
        "control_period_over_force_to_wire_p99": 1e8 / p99(&both),
    }}))
}
