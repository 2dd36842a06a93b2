//! The `netinspect` command line. Every subcommand prints a human summary, or
//! with `--json` a single JSON object on stdout; logs go to stderr.

use anyhow::{bail, Result};
use clap::{Parser, Subcommand};
use netinspect_config::SonarProducer;
use netinspect_launcher::metrics::Metrics;
use netinspect_launcher::{run_mission, MissionOptions};
use netinspect_tools as tools;
use netinspect_tools::thesis::Metric;
use serde_json::{json, Value};
use shared_types::ProcessId;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Sonar-guided autonomous net-cage inspection: a zero-copy multi-process stack.
#[derive(Debug, Parser)]
#[command(name = "netinspect", version, about)]
pub struct Cli {
    /// Print one JSON object on stdout instead of the human summary.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Run a whole mission (scenario T1..T9, steps, smoke, or a TOML file).
    Mission {
        /// Scenario name or file.
        scenario: String,
        /// Output folder (default runs/<run>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run name: isolates the run's services (default <scenario>-<pid>).
        #[arg(long)]
        run: Option<String>,
        /// Seed of every random generator.
        #[arg(long)]
        seed: Option<u64>,
        /// Override a config key: --set guidance.nominal_sway_mps=0.3
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Wall-clock time instead of lockstep simulated time.
        #[arg(long)]
        realtime: bool,
        /// Sonar producer: sim (default), external, replay:FILE.
        #[arg(long)]
        sonar: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Inject a fault: kill:PROCESS@Ts, stall:PROCESS@Ts+Ds, drop:TOPIC@Ts+Ds,
        /// corrupt:frames@Ts, slow:PROCESS@Ts+Ds, saturate|blank|beams|interference:frames@Ts+Ds
        /// (e.g. kill:detector@120s, stall:sonar@60s+5s, blank:frames@50s+2s).
        #[arg(long = "fault", value_name = "KIND:TARGET@TIME")]
        fault: Vec<String>,
        /// Serve the live view on ADDR:PORT (Foxglove WebSocket and a web
        /// page at http://ADDR:PORT/); sets live.bind.
        #[arg(long, value_name = "ADDR:PORT")]
        live: Option<String>,
    },
    /// Run the long-lived stack (on the vehicle): supervised, recorded, no
    /// mission end; stops cleanly on SIGTERM/SIGINT (exit 0). See deploy/.
    Up {
        /// Configuration: a TOML file (e.g. /etc/netinspect/vehicle.toml) or a scenario name.
        #[arg(long)]
        config: String,
        /// Wall-clock time (the vehicle); without it, lockstep simulated time.
        #[arg(long)]
        realtime: bool,
        /// Run name: the services are netinspect/<run>/... (default `vehicle`).
        #[arg(long, default_value = "vehicle")]
        run: String,
        /// Output folder (default runs/<run>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Sonar producer: sim, external (the sonar driver is another process), replay:FILE.
        #[arg(long)]
        sonar: Option<String>,
        /// Do not start plant: a vehicle bridge publishes NavState and
        /// GroundTruth and consumes ForceCommand on the run's services (needs --realtime).
        #[arg(long)]
        no_plant: bool,
        /// Override a config key.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Inject a fault (as `mission --fault`; times from the start), e.g.
        /// a soak schedule: --fault kill:detector@600s --fault stall:sonar@1200s+5s.
        #[arg(long = "fault", value_name = "KIND:TARGET@TIME")]
        fault: Vec<String>,
        /// Serve the live view on ADDR:PORT (default off; the tether
        /// address to reach it topside); sets live.bind.
        #[arg(long, value_name = "ADDR:PORT")]
        live: Option<String>,
    },
    /// Write report.md and SVG plots (plots/) of a mission run folder.
    Report {
        /// Run folder (holds series.csv, measurements.csv, metrics.json).
        dir: PathBuf,
    },
    /// Compare run folders with Tables 6.4-6.7 of the thesis and the beyond-thesis goals.
    Compare {
        /// Run folders (their metrics.json name the test).
        #[arg(long, num_args = 1..)]
        runs: Vec<PathBuf>,
        /// Run the tests T1..T9 that no given folder covers (default options).
        #[arg(long)]
        run_missing: bool,
    },
    /// Configuration tools.
    Config {
        #[command(subcommand)]
        cmd: ConfigCmd,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        cmd: BenchCmd,
    },
    /// Print the C ABI of every message (offsets, sizes, type names).
    Abi,
    /// Render one simulated sonar frame (Cartesian 512x598 canvas or polar).
    Render {
        /// Vehicle pose X,Y,Z,YAW_DEG (NED metres, degrees).
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        /// Scenario whose scene/sonar config to use.
        #[arg(long, default_value = "T1")]
        scenario: String,
        /// Output PNG.
        #[arg(long, default_value = "frame.png")]
        out: PathBuf,
        /// Write the raw polar frame (beams x bins) instead of the fan.
        #[arg(long)]
        polar: bool,
        /// Also write the raw SonarFrame bytes (input of `detect`).
        #[arg(long)]
        raw: Option<PathBuf>,
        /// Ping number (speckle seed).
        #[arg(long, default_value_t = 0)]
        ping: u64,
        /// Instant, s since the mission's start (where the fish are, the
        /// tether's meander).
        #[arg(long, default_value_t = 0.0)]
        time: f64,
        /// Vehicle velocity through the water in {B}, U,V,W m/s (the tether
        /// streams with it).
        #[arg(long, allow_hyphen_values = true)]
        velocity: Option<String>,
        /// Clutter level: none, typical or heavy (same as --set clutter.level=LEVEL).
        #[arg(long)]
        clutter: Option<String>,
        /// Leave the pen's structure out: only fish and clutter (a frame with
        /// no cage in view).
        #[arg(long)]
        no_structure: bool,
        /// Apply a sensor fault to the frame: saturate, blank, beams or
        /// interference (as `--fault KIND:frames@…` does in a mission).
        #[arg(long)]
        sensor_fault: Option<String>,
        /// Override a config key.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Offline detection on Cartesian PNG canvases or raw polar frames.
    Detect {
        /// Input files (.png canvases, or raw frames written by `render --raw`).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Initial condition: centre in the sonar frame {M}, X,Y metres (x forward, y starboard).
        #[arg(long, allow_hyphen_values = true)]
        prior_center_m: Option<String>,
        /// Initial condition: centre on the canvas, A,B pixels.
        #[arg(long, allow_hyphen_values = true)]
        prior_center_px: Option<String>,
        /// Scenario or config file for the detector parameters.
        #[arg(long, default_value = "T1")]
        config: String,
        /// Write gray/bilateral/binary/overlay PNGs here.
        #[arg(long)]
        dump: Option<PathBuf>,
        /// Override a config key.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// How the PNG inputs are laid out: `canvas` (this project's 512x598
        /// fan), `polar` (another sonar's image: columns = beams over the
        /// field of view, port to starboard; rows = range, nearest first) or
        /// `fan` (another sonar's Cartesian display: the sonar at --apex-px,
        /// --m-per-px, forward up). Images of any size; the detector's canvas
        /// is then built for --range-m and --fov-deg.
        #[arg(long, value_enum, default_value_t = LayoutArg::Canvas)]
        layout: LayoutArg,
        /// polar, fan: horizontal field of view, degrees [default: the
        /// config's sonar.horizontal_fov_deg].
        #[arg(long)]
        fov_deg: Option<f64>,
        /// polar: START,END, the nearest row's range and the far edge of the
        /// last row, m; fan: the maximum range shown, m [default: 0 and the
        /// config's sonar.range_max_m].
        #[arg(long, allow_hyphen_values = true)]
        range_m: Option<String>,
        /// fan: the sonar's pixel X,Y (x right, y down) [default: the middle
        /// of the bottom edge, or of the top edge with --flip-range].
        #[arg(long, allow_hyphen_values = true)]
        apex_px: Option<String>,
        /// fan: metres per pixel [default: the range over the apex's
        /// distance to the image's far edge].
        #[arg(long)]
        m_per_px: Option<f64>,
        /// polar: the first row is the farthest; fan: range grows down the
        /// image (the apex at the top).
        #[arg(long)]
        flip_range: bool,
        /// polar, fan: starboard on the left (columns starboard to port).
        #[arg(long)]
        mirror: bool,
    },
    /// Centre-estimation accuracy around the cage (Table 4.3).
    Accuracy {
        /// Distance to the circle of posts (Eq. 6.11), m.
        #[arg(long, default_value_t = 2.5)]
        distance: f64,
        /// Depth, m.
        #[arg(long, default_value_t = 2.0)]
        depth: f64,
        /// Frames per row.
        #[arg(long, default_value_t = tools::accuracy::DEFAULT_N)]
        n: usize,
        /// All 7 rows of Table 4.3 (ignores --distance/--depth).
        #[arg(long)]
        table: bool,
        /// Offset DN,DE (m) of the cage position the first prior is computed
        /// from (robustness to a wrong initial condition).
        #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["cold", "no_map"])]
        prior_offset: Option<String>,
        /// Every frame on its own: no prior and no track, so each frame is
        /// acquired from the image alone (`detector.acquisition`).
        #[arg(long, conflicts_with = "no_map")]
        cold: bool,
        /// No map: no prior until the detector finds the cage in the image
        /// alone, then the track (acquisition without a prior).
        #[arg(long)]
        no_map: bool,
        /// Instead: fit detector.distance_correction (Eq. 6.13) from the
        /// frames of the row (or of the table) and print the coefficients.
        #[arg(long)]
        calibrate: bool,
        /// With --calibrate: write the fitted coefficients into this TOML
        /// file (e.g. config/default.toml or a scenario), replacing its
        /// `distance_correction` line or adding a [detector] section.
        #[arg(long)]
        write: Option<PathBuf>,
        /// Write an overlay PNG of every miss here: each cage frame not
        /// within 0.5 m, each accurate one whose distance is off by more
        /// than 0.2 m, each frame without the cage reported valid (the true
        /// centre and post circle in magenta).
        #[arg(long)]
        dump_misses: Option<PathBuf>,
        /// Hand every frame to the detector as another viewer's display:
        /// scan-converted, resized by this factor (0.25-4) and read back as
        /// a fan image (`detect --layout fan`).
        #[arg(long)]
        display_scale: Option<f64>,
        /// Scenario or config file.
        #[arg(long, default_value = "T1")]
        config: String,
        /// Clutter level: none, typical or heavy (same as --set clutter.level=LEVEL).
        #[arg(long)]
        clutter: Option<String>,
        /// Override a config key.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Per-stage latency of a running stack (attaches as an observer).
    Latency {
        /// Run name (default: the only active run).
        #[arg(long)]
        run: Option<String>,
        /// Seconds (wall) to observe.
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        /// Write a Chrome/Perfetto trace JSON.
        #[arg(long)]
        trace: Option<PathBuf>,
    },
    /// Internal: the receiving side of `bench ipc`.
    #[command(hide = true)]
    BenchPeer {
        #[arg(long)]
        run: String,
        #[arg(long)]
        kind: String,
        #[arg(long)]
        n: usize,
        #[arg(long)]
        socket: Option<String>,
    },
}

#[derive(Debug, Subcommand)]
enum ConfigCmd {
    /// Validate a config or scenario file (merged over the defaults).
    Check {
        /// TOML file or shipped scenario name.
        file: String,
        /// Extra overrides.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Print the resolved configuration of a scenario.
    Show {
        /// Scenario name or file.
        scenario: String,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCmd {
    /// Publish → receive latency: 8-byte message, SonarFrame zero-copy, SonarFrame over a socket.
    Ipc {
        /// Messages per case.
        #[arg(long, default_value_t = 2000)]
        n: usize,
        /// Gap between messages, µs.
        #[arg(long, default_value_t = 200)]
        gap_us: u64,
    },
    /// Whole detection pipeline vs OpenCV's bilateral filter alone (python3 + opencv).
    Detector {
        /// Runs per canvas.
        #[arg(long, default_value_t = 30)]
        n: usize,
        /// Override a config key of the benchmarked detector (T1's and
        /// pen50's): --set detector.threshold_false_alarm=0
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Per-frame render time of the sonar simulator at thesis poses.
    Render {
        /// Frames per pose.
        #[arg(long, default_value_t = 100)]
        n: usize,
    },
    /// Speed-up over real time of a lockstep mission with all processes.
    Sim {
        /// Simulated seconds.
        #[arg(long, default_value_t = 300.0)]
        duration_s: f64,
        /// Scenario.
        #[arg(long, default_value = "T1")]
        scenario: String,
    },
}

/// The scenario's config with `--clutter LEVEL` (an override that comes
/// before the `--set` ones, so that those win) and the `--set` overrides.
fn config_with_clutter(
    scenario: &str,
    clutter: Option<String>,
    mut set: Vec<String>,
) -> Result<netinspect_config::Config> {
    if let Some(level) = clutter {
        set.insert(0, format!("clutter.level={level}"));
    }
    Ok(netinspect_config::Config::for_scenario(scenario, &set)?)
}

/// A TOML string literal (for `--set key=<value>`).
fn toml_string(s: &str) -> String {
    // A JSON string literal is a TOML basic string for every address.
    serde_json::Value::String(s.to_string()).to_string()
}

/// What `mission` and `up` share: `--live`, `--sonar` and `--fault` turned
/// into overrides, the processes to start and the parsed faults.
fn stack_options(
    set: &mut Vec<String>,
    live: Option<String>,
    sonar: Option<String>,
    fault: &[String],
) -> Result<(Vec<ProcessId>, Vec<netinspect_launcher::Fault>)> {
    if let Some(addr) = live {
        set.push(format!("live.bind={}", toml_string(&addr)));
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
fn run_printed(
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

fn print(json_out: bool, v: &Value, human: impl FnOnce(&Value) -> String) {
    if json_out {
        println!("{v}");
    } else {
        println!("{}", human(v));
    }
}

/// Entry point of the `netinspect` binary.
pub fn main() -> Result<()> {
    netinspect_runtime::init_logging("netinspect");
    let cli = Cli::parse();
    let j = cli.json;
    match cli.command {
        Cmd::Mission {
            scenario,
            out,
            run,
            seed,
            mut set,
            realtime,
            sonar,
            quiet,
            fault,
            live,
        } => {
            let (processes, faults) = stack_options(&mut set, live, sonar, &fault)?;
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
        }
        Cmd::Up {
            config,
            realtime,
            run,
            out,
            sonar,
            no_plant,
            mut set,
            fault,
            live,
        } => {
            if no_plant && !realtime {
                bail!("--no-plant needs --realtime: without plant there is no simulated clock");
            }
            set.push("mission.endless=true".to_string());
            let (mut processes, faults) = stack_options(&mut set, live, sonar, &fault)?;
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
        }
        Cmd::Report { dir } => {
            let r = tools::report::generate(&dir)?;
            print(j, &r.to_json(), |v| {
                let n = v["plots"].as_array().map_or(0, |a| a.len());
                format!(
                    "wrote {} and {n} plots in {}",
                    r.report.display(),
                    dir.join("plots").display()
                )
            });
        }
        Cmd::Compare { runs, run_missing } => {
            let c = tools::report::compare(&runs, run_missing)?;
            print(j, &c.to_json(), |_| tools::report::compare_summary(&c));
        }
        Cmd::Config { cmd } => match cmd {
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
        },
        Cmd::Bench { cmd } => match cmd {
            BenchCmd::Ipc { n, gap_us } => {
                let v = tools::bench::ipc(n, Duration::from_micros(gap_us))?;
                print(j, &v, bench_summary);
            }
            BenchCmd::Detector { n, set } => {
                let v = tools::bench::detector(n, &set)?;
                print(j, &v, bench_summary);
            }
            BenchCmd::Render { n } => {
                let v = tools::bench::render(n)?;
                print(j, &v, bench_summary);
            }
            BenchCmd::Sim {
                duration_s,
                scenario,
            } => {
                let v = tools::bench::sim(&scenario, duration_s)?;
                print(j, &v, bench_summary);
            }
        },
        Cmd::Abi => {
            let v = json!({"layout": tools::abi::layout(), "type_names": tools::abi::type_names()});
            print(j, &v, |v| {
                serde_json::to_string_pretty(v).unwrap_or_default()
            });
        }
        Cmd::Render {
            pose,
            scenario,
            out,
            polar,
            raw,
            ping,
            time,
            velocity,
            clutter,
            no_structure,
            sensor_fault,
            set,
        } => {
            let cfg = config_with_clutter(&scenario, clutter, set)?;
            let p = tools::offline::parse_floats(&pose, 4, "--pose")?;
            let mut req = tools::offline::RenderRequest::at([p[0], p[1], p[2], p[3]]);
            req.ping = ping;
            req.time_s = time;
            req.structure = !no_structure;
            req.sensor_fault = sensor_fault
                .map(|k| {
                    k.parse::<netinspect_config::SensorFaultKind>()
                        .map_err(|e| anyhow::anyhow!("--sensor-fault: {e}"))
                })
                .transpose()?;
            if let Some(v) = velocity {
                let v = tools::offline::parse_floats(&v, 3, "--velocity")?;
                req.velocity_body_mps = [v[0], v[1], v[2]];
            }
            let v = tools::offline::render(&cfg, &req, &out, polar, raw.as_deref())?;
            print(j, &v, |v| {
                format!(
                    "wrote {} ({}x{}), render {:.2} ms",
                    v["out"].as_str().unwrap_or("?"),
                    v["width"],
                    v["height"],
                    v["render_ms"].as_f64().unwrap_or(f64::NAN)
                )
            });
        }
        Cmd::Detect {
            files,
            prior_center_m,
            prior_center_px,
            config,
            dump,
            set,
            layout,
            fov_deg,
            range_m,
            apex_px,
            m_per_px,
            flip_range,
            mirror,
        } => {
            let mut cfg = netinspect_config::Config::for_scenario(&config, &set)?;
            let layout = image_layout(
                &cfg,
                layout,
                fov_deg,
                range_m.as_deref(),
                apex_px.as_deref(),
                m_per_px,
                flip_range,
                mirror,
            )?;
            layout.apply_to(&mut cfg);
            let pm = prior_center_m
                .map(|s| {
                    tools::offline::parse_floats(&s, 2, "--prior-center-m").map(|v| [v[0], v[1]])
                })
                .transpose()?;
            let pp = prior_center_px
                .map(|s| {
                    tools::offline::parse_floats(&s, 2, "--prior-center-px").map(|v| [v[0], v[1]])
                })
                .transpose()?;
            let rows = tools::offline::detect(&cfg, &files, pm, pp, dump.as_deref(), layout)?;
            for r in rows {
                if j {
                    println!("{r}");
                } else {
                    println!(
                        "{}: {} centre_m {} distance {:.3} m ({} points, {} blobs, pole {}, xi {}-{})",
                        r["file"].as_str().unwrap_or("?"),
                        if r["valid"].as_bool() == Some(true) {
                            "valid"
                        } else {
                            r["reason"].as_str().unwrap_or("invalid")
                        },
                        r["center_m"],
                        r["distance_corrected_m"].as_f64().unwrap_or(f64::NAN),
                        r["n_points"],
                        r["n_blobs"],
                        r["pole_detected"],
                        r["xi_grey"][0],
                        r["xi_grey"][1]
                    );
                    let g = &r["frame"];
                    if let (Some(b), Some(n), Some(r1), Some(fov)) = (
                        g["n_beams"].as_u64(),
                        g["n_bins"].as_u64(),
                        g["range_m"][1].as_f64(),
                        g["fov_deg"].as_f64(),
                    ) {
                        println!("  frame: {b} beams x {n} bins to {r1:.2} m over {fov:.1} deg");
                    }
                }
            }
        }
        Cmd::Accuracy {
            distance,
            depth,
            n,
            table,
            prior_offset,
            cold,
            no_map,
            calibrate,
            write,
            dump_misses,
            display_scale,
            config,
            clutter,
            set,
        } => {
            let cfg = config_with_clutter(&config, clutter, set)?;
            if let Some(s) = display_scale {
                if !(0.25..=4.0).contains(&s) {
                    bail!("--display-scale {s}: allowed 0.25 to 4");
                }
            }
            use tools::accuracy::Prior;
            let off = match prior_offset {
                Some(s) => {
                    let v = tools::offline::parse_floats(&s, 2, "--prior-offset")?;
                    Prior::Map([v[0], v[1]])
                }
                None if cold => Prior::Cold,
                None if no_map => Prior::NoMap,
                None => Prior::Map([0.0; 2]),
            };
            let cases: Vec<(f64, f64)> = if table {
                tools::accuracy::TABLE_4_3
                    .iter()
                    .map(|r| (r.0, r.1))
                    .collect()
            } else {
                vec![(distance, depth)]
            };
            if calibrate {
                let mut v = tools::accuracy::calibrate_distance(&cfg, &cases, n)?;
                if let Some(path) = write {
                    let c = &v["distance_correction"];
                    tools::accuracy::write_distance_correction(&path, c)?;
                    v["written_to"] = json!(path.display().to_string());
                }
                print(j, &v, |v| v.to_string());
                return Ok(());
            }
            let rows =
                tools::accuracy::rows(&cfg, &cases, n, off, dump_misses.as_deref(), display_scale)?;
            let v = tools::accuracy::rows_json(&rows);
            print(j, &v, tools::accuracy::rows_summary);
        }
        Cmd::Latency {
            run,
            duration,
            trace,
        } => {
            let v = netinspect_launcher::latency::attach(
                run.as_deref(),
                Duration::from_secs_f64(duration),
                trace.as_deref(),
            )?;
            print(j, &v, netinspect_launcher::latency::summary_table);
        }
        Cmd::BenchPeer {
            run,
            kind,
            n,
            socket,
        } => {
            tools::bench::peer(&run, &kind, n, socket.as_deref())?;
        }
    }
    Ok(())
}

/// Human table of a benchmark result.
pub fn bench_summary(v: &Value) -> String {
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

/// Checks a `--sonar` choice; a replay file is made absolute (the processes
/// may run elsewhere) and must exist.
fn sonar_producer(s: &str) -> Result<SonarProducer> {
    let producer: SonarProducer = s.parse().map_err(|_| {
        anyhow::anyhow!("--sonar `{s}`: expected sim, external or replay:RUN_DIR/recording.mcap")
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
    if abs.contains('"') || abs.contains('\\') {
        bail!("--sonar replay:{file}: quotes and backslashes are not supported in the path");
    }
    Ok(SonarProducer::Replay(PathBuf::from(abs)))
}

/// Human summary of a mission's metrics.
fn mission_summary(m: &Metrics, out: &Path) -> String {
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

/// `detect --layout`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LayoutArg {
    Canvas,
    Polar,
    Fan,
}

/// The image layout of `detect`'s flags, each checked (the flag named in
/// the error), with the config's sonar geometry for what is not given.
#[allow(clippy::too_many_arguments)]
fn image_layout(
    cfg: &netinspect_config::Config,
    layout: LayoutArg,
    fov_deg: Option<f64>,
    range_m: Option<&str>,
    apex_px: Option<&str>,
    m_per_px: Option<f64>,
    flip: bool,
    mirror: bool,
) -> Result<tools::offline::ImageLayout> {
    use tools::offline::{parse_floats, ImageLayout};
    if layout == LayoutArg::Canvas {
        let given = [
            ("--fov-deg", fov_deg.is_some()),
            ("--range-m", range_m.is_some()),
            ("--apex-px", apex_px.is_some()),
            ("--m-per-px", m_per_px.is_some()),
            ("--flip-range", flip),
            ("--mirror", mirror),
        ];
        if let Some((flag, _)) = given.iter().find(|(_, g)| *g) {
            bail!("{flag} describes a polar or fan image: add --layout polar or --layout fan");
        }
        return Ok(ImageLayout::Canvas);
    }
    let fov = fov_deg.unwrap_or(cfg.sonar.horizontal_fov_deg);
    if !(fov.is_finite() && fov > 0.0 && fov < 180.0) {
        bail!("--fov-deg {fov}: the field of view must be in (0, 180) degrees");
    }
    let fov_rad = fov.to_radians();
    if layout == LayoutArg::Polar {
        if apex_px.is_some() || m_per_px.is_some() {
            bail!("--apex-px and --m-per-px describe a fan image (--layout fan)");
        }
        let range = match range_m {
            Some(s) => {
                let v = parse_floats(s, 2, "--range-m (polar: START,END)")?;
                [v[0], v[1]]
            }
            None => [0.0, cfg.sonar.range_max_m],
        };
        if !(range[0] >= 0.0 && range[1] > range[0]) {
            bail!(
                "--range-m {},{}: need 0 <= START < END (m)",
                range[0],
                range[1]
            );
        }
        return Ok(ImageLayout::Polar {
            fov_rad,
            range_m: range,
            flip,
            mirror,
        });
    }
    let range_max_m = match range_m {
        Some(s) => parse_floats(s, 1, "--range-m (fan: the maximum range)")?[0],
        None => cfg.sonar.range_max_m,
    };
    if range_max_m <= 0.0 {
        bail!("--range-m {range_max_m}: the maximum range must be > 0 m");
    }
    let apex = apex_px
        .map(|s| parse_floats(s, 2, "--apex-px").map(|v| [v[0], v[1]]))
        .transpose()?;
    if let Some(s) = m_per_px {
        if !(s.is_finite() && s > 0.0) {
            bail!("--m-per-px {s}: the scale must be > 0");
        }
    }
    Ok(ImageLayout::Fan {
        fov_rad,
        range_max_m,
        apex_px: apex,
        m_per_px,
        flip,
        mirror,
    })
}
