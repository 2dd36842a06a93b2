//! `report`, `compare`, `config`, `bench`, `abi`, `latency`: tools on run
//! folders, the configuration and the machine.

use super::*;

/// Human table of a benchmark result.
pub(super) fn bench_summary(v: &Value) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{:<24} {:>10} {:>10} {:>10} {:>8}\n",
        "case", "p50 µs", "p99 µs", "max µs", "n"
    ));
    if let Some(rows) = v["results"].as_array() {
        for r in rows {
            let us = |k: &str| r[k].as_f64().unwrap_or(f64::NAN) / 1000.0;
            s.push_str(&format!(
                "{:<24} {:>10.2} {:>10.2} {:>10.2} {:>8}\n",
                r["name"].as_str().unwrap_or("?"),
                us("p50_ns"),
                us("p99_ns"),
                us("max_ns"),
                r["n"]
            ));
        }
    }
    if let Some(o) = v["ratios"].as_object() {
        for (k, x) in o {
            s.push_str(&format!(
                "ratio {k}: {:.2}\n",
                x.as_f64().unwrap_or(f64::NAN)
            ));
        }
    }
    s
}

/// `netinspect report`.
pub(super) fn report(j: bool, a: ReportArgs) -> Result<()> {
    let ReportArgs { dir } = a;
    let r = tools::report::generate(&dir)?;
    print(j, &r.to_json(), |v| {
        let n = v["plots"].as_array().map_or(0, |a| a.len());
        format!(
            "wrote {} and {n} plots in {}",
            r.report.display(),
            dir.join("plots").display()
        )
    });
    Ok(())
}

/// `netinspect compare`.
pub(super) fn compare(j: bool, a: CompareArgs) -> Result<()> {
    let CompareArgs { runs, run_missing } = a;
    let c = tools::report::compare(&runs, run_missing)?;
    print(j, &c.to_json(), |_| tools::report::compare_summary(&c));
    Ok(())
}

/// `netinspect config`.
pub(super) fn config(j: bool, a: ConfigArgs) -> Result<()> {
    let ConfigArgs { cmd } = a;
    match cmd {
        ConfigCmd::Check { file, set } => {
            let c = netinspect_config::Config::for_scenario(&file, &set)?;
            let v = json!({"file": file, "valid": true, "scenario": c.mission.name});
            print(j, &v, |_| {
                format!("{file}: ok (scenario {})", c.mission.name)
            });
        }
        ConfigCmd::Show { scenario } => {
            let c = netinspect_config::Config::for_scenario(&scenario, &[])?;
            println!("{}", c.to_toml());
        }
    }
    Ok(())
}

/// `netinspect bench`.
pub(super) fn bench(j: bool, a: BenchArgs) -> Result<()> {
    let BenchArgs { cmd } = a;
    match cmd {
        BenchCmd::Ipc { n, gap_us } => {
            let v = tools::bench::ipc(n, Duration::from_micros(gap_us))?;
            print(j, &v, bench_summary);
        }
        BenchCmd::Bridge { n } => {
            let v = tools::bench::bridge(n)?;
            print(j, &v, bench_summary);
        }
        BenchCmd::Detector { n, set } => {
            let v = tools::bench::detector(n, &set)?;
            print(j, &v, bench_summary);
        }
        BenchCmd::Render { n, set } => {
            let v = tools::bench::render(n, &set)?;
            print(j, &v, bench_summary);
        }
        BenchCmd::Tether {
            duration_s,
            scenario,
            pairs,
        } => {
            let v = tools::bench::tether(&scenario, duration_s, pairs)?;
            print(j, &v, bench_summary);
        }
        BenchCmd::Sim {
            duration_s,
            scenario,
            runs,
            set,
            markdown,
        } => {
            let v = tools::bench::sim(&scenario, duration_s, runs, &set)?;
            if markdown && !j {
                print!("{}", sim_markdown(&v));
            } else {
                print(j, &v, bench_summary);
            }
        }
    }
    Ok(())
}

/// `bench sim --markdown`: one row per scenario, the speed-up of the
/// median run and each process's CPU per ping.
fn sim_markdown(v: &Value) -> String {
    const PROCS: [&str; 6] = [
        "detector", "launcher", "sonar", "plant", "guidance", "control",
    ];
    let rows = v["results"].as_array().cloned().unwrap_or_default();
    let ns_of = |name: &str| {
        rows.iter()
            .find(|r| r["name"] == name)
            .and_then(|r| r["p50_ns"].as_f64())
    };
    let show = |ns: Option<f64>| ns.map_or("-".to_string(), |ns| format!("{:.2}", ns / 1e6));
    let ms = |name: &str| show(ns_of(name));
    let mut s = format!(
        "| scenario | simulated | wall (median of {}) | × real time | CPU ms per ping: {} | wall ms per ping (median round): at the ping (render) | the next (detection) | the others |\n|---|---|---|---|{}---|---|---|\n",
        v["runs"],
        PROCS.join(" | "),
        "---|".repeat(PROCS.len())
    );
    for r in rows.iter().filter(|r| {
        r["name"]
            .as_str()
            .is_some_and(|n| n.starts_with("mission_"))
    }) {
        let name = r["name"]
            .as_str()
            .unwrap_or("?")
            .trim_start_matches("mission_");
        let (sim, wall) = (
            r["sim_time_s"].as_f64().unwrap_or(f64::NAN),
            r["wall_time_s"].as_f64().unwrap_or(f64::NAN),
        );
        let lo = r["min_ns"].as_f64().unwrap_or(f64::NAN) / 1e9;
        let hi = r["max_ns"].as_f64().unwrap_or(f64::NAN) / 1e9;
        let round = |k: usize| ns_of(&format!("{name}_round_{k}"));
        let others: Option<f64> = (2..)
            .map_while(round)
            .fold(None, |a, ns| Some(a.unwrap_or(0.0) + ns));
        s.push_str(&format!(
            "| {name} | {sim:.1} s | {wall:.2} s ({lo:.2}–{hi:.2}) | {:.0}× | {} | {} | {} | {} |\n",
            sim / wall,
            PROCS
                .map(|p| ms(&format!("{name}_cpu_per_ping_{p}")))
                .join(" | "),
            show(round(0)),
            show(round(1)),
            show(others)
        ));
    }
    s
}

/// `netinspect abi`.
pub(super) fn abi(j: bool) -> Result<()> {
    let v = json!({"layout": tools::abi::layout(), "type_names": tools::abi::type_names()});
    print(j, &v, |v| {
        serde_json::to_string_pretty(v).unwrap_or_default()
    });
    Ok(())
}

/// `netinspect latency`.
pub(super) fn latency(j: bool, a: LatencyArgs) -> Result<()> {
    let LatencyArgs {
        run,
        duration,
        trace,
    } = a;
    let v = netinspect_launcher::latency::attach(
        run.as_deref(),
        Duration::from_secs_f64(duration),
        trace.as_deref(),
    )?;
    print(j, &v, netinspect_launcher::latency::summary_table);
    Ok(())
}

/// `netinspect bench-peer`.
pub(super) fn bench_peer(a: BenchPeerArgs) -> Result<()> {
    let BenchPeerArgs {
        run,
        kind,
        n,
        socket,
    } = a;
    tools::bench::peer(&run, &kind, n, socket.as_deref())?;
    Ok(())
}

/// `netinspect vehicle check ENDPOINT`.
pub(super) fn vehicle(j: bool, a: VehicleArgs) -> Result<()> {
    let VehicleCmd::Check {
        endpoint,
        timeout_s,
        mut set,
    } = a.cmd;
    set.push("autopilot.vehicle=\"mavlink\"".into());
    set.push(format!(
        "autopilot.endpoint={}",
        super::run::toml_string(&endpoint)
    ));
    set.push(format!("autopilot.connect_timeout_s={timeout_s}"));
    let cfg = netinspect_config::Config::for_scenario("T1", &set)?;
    let (info, verdict) = netinspect_bridge::vehicle::vehicle_check(&cfg)?;
    let advisories = netinspect_bridge::vehicle::advisories(&info, &cfg);
    let mode = netinspect_ardusub::mode::name(info.mode);
    let battery = info
        .battery
        .map(|(v, pct)| format!("{v:.2} V, {pct} %"))
        .unwrap_or_else(|| "not reported".into());
    let verdict_text = match &verdict {
        Ok(()) => "the stack can fly this vehicle".to_string(),
        Err(e) => format!("the stack cannot fly this vehicle: {e}"),
    };
    if j {
        println!(
            "{}",
            json!({
                "endpoint": endpoint,
                "autopilot": "ArduSub",
                "sysid": info.sysid,
                "firmware": info.firmware,
                "mode": mode,
                "armed": info.armed,
                "battery_v": info.battery.map(|b| b.0),
                "battery_pct": info.battery.map(|b| b.1),
                "leak": info.leak,
                "position_estimate": info.has_position,
                "velocity_source": if info.has_position { "LOCAL_POSITION_NED" } else { "none" },
                "pilot_gain": info.gain,
                "sonar": "not visible over MAVLink",
                "advisories": advisories,
                "ok": verdict.is_ok(),
                "verdict": verdict_text,
            })
        );
    } else {
        println!("vehicle on {endpoint}");
        println!("  autopilot     ArduSub, system {}", info.sysid);
        println!(
            "  firmware      {}",
            info.firmware.as_deref().unwrap_or("not reported")
        );
        println!(
            "  mode          {mode}, {}",
            if info.armed { "armed" } else { "disarmed" }
        );
        println!("  battery       {battery}");
        println!(
            "  leak          {}",
            if info.leak {
                "LEAK REPORTED"
            } else {
                "none reported"
            }
        );
        println!(
            "  navigation    {}",
            if info.has_position {
                "LOCAL_POSITION_NED (position and velocity estimate)"
            } else {
                "attitude only: no position or velocity estimate"
            }
        );
        println!("  pilot gain    {:.0} %", info.gain * 100.0);
        println!("  sonar         not visible over MAVLink (check the sonar driver)");
        for a in &advisories {
            println!("  advisory      {a}");
        }
        println!("{verdict_text}");
    }
    match verdict {
        Ok(()) => Ok(()),
        Err(e) => bail!("vehicle check: {e}"),
    }
}

/// `netinspect topside`.
pub(super) fn topside(j: bool, a: TopsideArgs) -> Result<()> {
    use netinspect_tether::topside::{Topside, TopsideOptions};
    let TopsideArgs {
        listen,
        connect,
        zenoh_config,
        out,
        live,
        duration_s,
    } = a;
    netinspect_runtime::shutdown::install();
    let listen = if listen.is_empty() && connect.is_empty() {
        vec!["tcp/0.0.0.0:7447".to_string()]
    } else {
        listen
    };
    let connect_shown = connect.join(", ");
    let opts = TopsideOptions {
        endpoints: netinspect_tether::Endpoints {
            connect,
            listen: listen.clone(),
            zenoh_config: zenoh_config.unwrap_or_default(),
        },
        out: out.clone(),
        live: live.map(|bind| netinspect_live::Options {
            bind,
            max_clients: 8,
            client_queue: 256,
            name: "netinspect topside".into(),
            farm: true,
        }),
        ..TopsideOptions::default()
    };
    let t = Topside::start(opts)?;
    if let Some(addr) = t.live_addr() {
        let info = json!({"http": format!("http://{addr}/"), "ws": format!("ws://{addr}/"),
                          "protocol": netinspect_live::SUBPROTOCOL});
        let p = out.join("live.json");
        std::fs::write(&p, info.to_string()).with_context(|| format!("writing {}", p.display()))?;
        eprintln!("topside live view: http://{addr}/ (every vehicle), ws://{addr}/ (Foxglove WebSocket, channels /<vehicle>/<topic>)");
    }
    eprintln!(
        "topside: listening on [{}], connecting to [{}]; recording into {}",
        listen.join(", "),
        connect_shown,
        out.display()
    );
    let until = duration_s.map(|d| std::time::Instant::now() + Duration::from_secs_f64(d));
    let r = t.run(|| {
        netinspect_runtime::shutdown::requested()
            || until.is_some_and(|u| std::time::Instant::now() >= u)
    })?;
    let v = serde_json::to_value(&r)?;
    print(j, &v, |v| {
        let mut s = String::new();
        for x in v["vehicles"].as_array().into_iter().flatten() {
            s += &format!(
                "{}: {} messages recorded ({} repaired, {} lost), {:.0} B/s, measurement latency p50 {:.1} ms p99 {:.1} ms\n",
                x["vehicle"].as_str().unwrap_or("?"),
                x["recorded"],
                x["repaired"],
                x["lost"],
                x["bytes_per_s"].as_f64().unwrap_or(0.0),
                x["measurement_latency_ms_p50"].as_f64().unwrap_or(0.0),
                x["measurement_latency_ms_p99"].as_f64().unwrap_or(0.0),
            );
        }
        s
    });
    Ok(())
}
