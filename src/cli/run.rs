//! `mission` and `up`: the stack, launched and supervised.

use super::*;

/// What `mission` and `up` share: `--live`, `--sonar` and `--fault` turned
/// into overrides, the processes to start and the parsed faults.
/// `--arm`: the operator confirms (a prompt on a terminal, or `--yes`)
/// that the stack may arm the vehicle; the bridge never arms otherwise.
fn confirm_arm(set: &mut Vec<String>, vehicle: Option<&str>, yes: bool) -> Result<()> {
    let Some(v) = vehicle.filter(|v| *v != "plant") else {
        bail!("--arm needs --vehicle sitl or mavlink:ENDPOINT: only a vehicle bridge can arm");
    };
    if !yes {
        use std::io::{BufRead, IsTerminal, Write};
        if !std::io::stdin().is_terminal() {
            bail!("--arm needs a confirmation: answer the prompt on a terminal, or add --yes");
        }
        eprint!("The stack will ARM the vehicle on {v}: its thrusters can spin. Clear the vehicle, then type ARM: ");
        std::io::stderr().flush()?;
        let mut line = String::new();
        std::io::stdin().lock().read_line(&mut line)?;
        if line.trim() != "ARM" {
            bail!("not confirmed: the vehicle is not armed");
        }
    }
    set.push("autopilot.arm=true".into());
    Ok(())
}

pub(super) fn stack_options(
    set: &mut Vec<String>,
    live: Option<String>,
    sonar: Option<String>,
    vehicle: VehicleFlags,
    tether: TetherFlags,
    fault: &[String],
) -> Result<(Vec<ProcessId>, Vec<netinspect_launcher::Fault>)> {
    let VehicleFlags { vehicle, arm, yes } = vehicle;
    let TetherFlags {
        tether,
        tether_name,
    } = tether;
    if let Some(ep) = tether {
        set.push(format!("tether.connect=[{}]", toml_string(&ep)));
    }
    if let Some(n) = tether_name {
        set.push(format!("tether.vehicle={}", toml_string(&n)));
    }
    if arm {
        confirm_arm(set, vehicle.as_deref(), yes)?;
    }
    if let Some(addr) = live {
        set.push(format!("live.bind={}", toml_string(&addr)));
    }
    match vehicle.as_deref() {
        None => {}
        Some("plant") => set.push("autopilot.vehicle=\"plant\"".into()),
        Some("sitl") => set.push("autopilot.vehicle=\"sitl\"".into()),
        Some(v) => match v.strip_prefix("mavlink:") {
            Some(ep) if !ep.is_empty() => {
                set.push("autopilot.vehicle=\"mavlink\"".into());
                set.push(format!("autopilot.endpoint={}", toml_string(ep)));
            }
            _ => bail!(
                "--vehicle `{v}`: expected plant, sitl or mavlink:ENDPOINT (e.g. mavlink:udpin:0.0.0.0:14770)"
            ),
        },
    }
    let faults = fault
        .iter()
        .map(|f| netinspect_launcher::parse_fault(f))
        .collect::<Result<Vec<_>>>()?;
    let mut processes = ProcessId::STACK.to_vec();
    if let Some(s) = sonar {
        let producer = sonar_producer(&s)?;
        set.push(format!("sonar.producer=\"{producer}\""));
        if producer == SonarProducer::External {
            processes.retain(|p| *p != ProcessId::Sonar);
        }
    }
    Ok((processes, faults))
}

/// Runs a mission (or `up`) and prints its metrics with `run` and `out`
/// (and what `extra` adds) as JSON, or the human summary.
pub(super) fn run_printed(
    j: bool,
    opts: &MissionOptions,
    extra: impl FnOnce(&mut Value, &netinspect_launcher::MissionOutcome),
) -> Result<netinspect_launcher::MissionOutcome> {
    let o = run_mission(opts)?;
    let mut v = o.metrics.to_json();
    v["run"] = json!(o.run);
    v["out"] = json!(o.out.display().to_string());
    extra(&mut v, &o);
    print(j, &v, |_| mission_summary(&o.metrics, &o.out));
    Ok(o)
}

/// Human summary of a mission's metrics.
pub(super) fn mission_summary(m: &Metrics, out: &Path) -> String {
    // As JSON would have it: a value that is not finite prints as none.
    let f = |x: Option<f64>| match x {
        Some(x) if x.is_finite() => format!("{x:.3}"),
        _ => "-".to_string(),
    };
    let scenario = &m.scenario;
    let t = |k: Metric| match k.thesis(scenario) {
        Some(x) => format!("{x:.2}"),
        None => "-".to_string(),
    };
    let mut s = format!(
        "mission {scenario}: {} s simulated in {} s wall ({}x real time), out {}\n",
        f(Some(m.sim_time_s)),
        f(Some(m.wall_time_s)),
        f(Some(m.speedup_over_realtime)),
        out.display()
    );
    s.push_str(&format!(
        "{:<34} {:>10} {:>10}\n",
        "metric", "this run", "thesis"
    ));
    for k in Metric::THESIS {
        s.push_str(&format!(
            "{:<34} {:>10} {:>10}\n",
            k.key(),
            f(k.of(m)),
            t(k)
        ));
    }
    for (k, txt) in [
        ("laps_completed", m.laps_completed.to_string()),
        ("min_post_clearance_m", f(m.min_post_clearance_m)),
        ("detections_total", m.detections_total.to_string()),
        ("detections_valid", m.detections_valid.to_string()),
        ("center_within_0_5m_pct", f(m.center_within_0_5m_pct)),
        ("deadline_misses", m.deadline_misses.to_string()),
        ("exec_overruns_wall", m.exec_overruns_wall.to_string()),
        ("failsafe_entries", m.failsafe_entries.to_string()),
    ] {
        s.push_str(&format!("{k:<34} {txt:>10}\n"));
    }
    let fp = &m.footprint;
    s.push_str(&format!(
        "{:<34} {:>10.2}\n{:<34} {:>10.1}\n",
        "stack_cpu_pct_of_one_core",
        fp.total_cpu_pct_of_one_core,
        "stack_pss_max_mb",
        fp.total_pss_max_mb
    ));
    s
}

/// Checks a `--sonar` choice; a replay file is made absolute (the processes
/// may run elsewhere) and must exist.
pub(super) fn sonar_producer(s: &str) -> Result<SonarProducer> {
    let producer: SonarProducer = s.parse().map_err(|_| {
        anyhow::anyhow!(
            "--sonar `{s}`: expected sim, external, replay:FILE (a run's recording.mcap or an \
             Oculus viewer .oculus log), oculus:HOST[:PORT], oculus:auto or oculus:emu"
        )
    })?;
    let Some(p) = producer.replay_path() else {
        return Ok(producer);
    };
    let file = p.display();
    let abs = p
        .canonicalize()
        .map_err(|e| anyhow::anyhow!("--sonar replay:{file}: cannot open the recording: {e}"))?;
    let abs = abs
        .to_str()
        .ok_or_else(|| anyhow::anyhow!("--sonar replay:{file}: the path is not valid UTF-8"))?;
    netinspect_sonar::replay::ReplayKind::of(Path::new(abs))?;
    if abs.contains('"') || abs.contains('\\') {
        bail!("--sonar replay:{file}: quotes and backslashes are not supported in the path");
    }
    Ok(SonarProducer::Replay(PathBuf::from(abs)))
}

/// A TOML string literal (for `--set key=<value>`).
pub(super) fn toml_string(s: &str) -> String {
    // A JSON string literal is a TOML basic string for every address.
    serde_json::Value::String(s.to_string()).to_string()
}

/// `netinspect mission`.
pub(super) fn mission(j: bool, a: MissionArgs) -> Result<()> {
    let MissionArgs {
        scenario,
        out,
        run,
        seed,
        mut set,
        realtime,
        sonar,
        vehicle,
        quiet,
        fault,
        live,
        tether,
    } = a;
    let (processes, faults) = stack_options(&mut set, live, sonar, vehicle, tether, &fault)?;
    let opts = MissionOptions {
        scenario,
        run,
        out,
        seed,
        set,
        realtime,
        progress: !quiet && !j,
        processes,
        faults,
        report: Some(tools::report::write_report),
    };
    let o = run_printed(j, &opts, |v, o| {
        v["pids"] = json!(o
            .pids
            .iter()
            .map(|(p, pid)| json!({"process": p.name(), "pid": pid}))
            .collect::<Vec<_>>());
    })?;
    if o.interrupted {
        bail!(
            "mission interrupted by a signal; recording kept in {}",
            o.out.display()
        );
    }
    Ok(())
}

/// `netinspect up`.
pub(super) fn up(j: bool, a: UpArgs) -> Result<()> {
    let UpArgs {
        config,
        realtime,
        run,
        out,
        sonar,
        vehicle,
        no_plant,
        mut set,
        fault,
        live,
        tether,
    } = a;
    if no_plant && !realtime {
        bail!("--no-plant needs --realtime: without plant there is no simulated clock");
    }
    set.push("mission.endless=true".to_string());
    let (mut processes, faults) = stack_options(&mut set, live, sonar, vehicle, tether, &fault)?;
    if no_plant {
        processes.retain(|p| *p != ProcessId::Plant);
    }
    let opts = MissionOptions {
        scenario: config,
        run: Some(run),
        out,
        seed: None,
        set,
        realtime,
        progress: false,
        processes,
        faults,
        report: Some(tools::report::write_report),
    };
    run_printed(j, &opts, |v, o| {
        v["stopped_by_signal"] = json!(o.interrupted)
    })?;
    Ok(())
}
