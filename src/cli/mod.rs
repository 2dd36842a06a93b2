//! The `netinspect` command line. Every subcommand prints a human summary, or
//! with `--json` a single JSON object on stdout; logs go to stderr.

mod offline;
mod run;
mod utility;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use netinspect_config::SonarProducer;
use netinspect_launcher::metrics::Metrics;
use netinspect_launcher::{run_mission, MissionOptions};
use netinspect_tools as tools;
use netinspect_tools::thesis::Metric;
use offline::*;
use run::*;
use serde_json::{json, Value};
use shared_types::ProcessId;
use std::path::{Path, PathBuf};
use std::time::Duration;
use utility::*;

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
    Mission(MissionArgs),
    /// Run the long-lived stack (on the vehicle): supervised, recorded, no
    /// mission end; stops cleanly on SIGTERM/SIGINT (exit 0). See deploy/.
    Up(UpArgs),
    /// Write report.md and SVG plots (plots/) of a mission run folder.
    Report(ReportArgs),
    /// Compare run folders with Tables 6.4-6.7 of the thesis and the beyond-thesis goals.
    Compare(CompareArgs),
    /// Configuration tools.
    Config(ConfigArgs),
    /// Benchmarks.
    Bench(BenchArgs),
    /// Print the C ABI of every message (offsets, sizes, type names).
    Abi,
    /// Render one simulated sonar frame (Cartesian 512x598 canvas or polar).
    Render(RenderArgs),
    /// Offline detection on Cartesian PNG canvases or raw polar frames.
    Detect(DetectArgs),
    /// A sonar log (.oculus, .aris) as an MCAP file for Foxglove: every
    /// ping's frame beside its detection.
    Convert(ConvertArgs),
    /// Centre-estimation accuracy around the cage (Table 4.3).
    Accuracy(AccuracyArgs),
    /// Perception under a family of sonar looks it was not tuned to
    /// (issue 36): valid share, distance bias and false valids per look.
    Looks(LooksArgs),
    /// Per-stage latency of a running stack (attaches as an observer).
    Latency(LatencyArgs),
    /// The vehicle over MAVLink (ArduSub): `vehicle check ENDPOINT`.
    Vehicle(VehicleArgs),
    /// The topside computer (issue 34): receives every vehicle's uplink over
    /// Zenoh, records each (a second copy) and serves one live view of them
    /// all; stops on SIGINT/SIGTERM or after --duration-s.
    Topside(TopsideArgs),
    /// Internal: the receiving side of `bench ipc`.
    #[command(hide = true)]
    BenchPeer(BenchPeerArgs),
}

/// The arguments of `netinspect mission`.
#[derive(Debug, Args)]
struct MissionArgs {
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
    /// Sonar producer: sim (default), external, replay:FILE (recording.mcap or .oculus log), oculus:HOST[:PORT], oculus:auto, oculus:emu.
    #[arg(long)]
    sonar: Option<String>,
    #[command(flatten)]
    vehicle: VehicleFlags,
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
    #[command(flatten)]
    tether: TetherFlags,
}

/// `--tether`, `--tether-name` of `mission` and `up`.
#[derive(Debug, Args)]
struct TetherFlags {
    /// Uplink to a topside over Zenoh: the topside's endpoint
    /// (tcp/HOST:PORT or tls/HOST:PORT); sets tether.connect.
    #[arg(long, value_name = "PROTO/HOST:PORT")]
    tether: Option<String>,
    /// The vehicle's name on the network (default the run name); sets
    /// tether.vehicle.
    #[arg(long, value_name = "NAME")]
    tether_name: Option<String>,
}

/// The arguments of `netinspect topside`.
#[derive(Debug, Args)]
struct TopsideArgs {
    /// Zenoh endpoint to listen on (the vehicles connect to it), repeatable;
    /// without --listen and --connect: tcp/0.0.0.0:7447.
    #[arg(long, value_name = "PROTO/HOST:PORT")]
    listen: Vec<String>,
    /// Zenoh endpoint to connect to (a vehicle that listens), repeatable.
    #[arg(long, value_name = "PROTO/HOST:PORT")]
    connect: Vec<String>,
    /// A Zenoh config file (json5): TLS, access control.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<String>,
    /// Folder of the recordings (<out>/<vehicle>/<stream>.mcap) and topside.json.
    #[arg(long, default_value = "runs/topside")]
    out: PathBuf,
    /// Serve the live view of every vehicle on ADDR:PORT (Foxglove
    /// WebSocket, channels /<vehicle>/<topic>).
    #[arg(long, value_name = "ADDR:PORT")]
    live: Option<String>,
    /// Stop after this many wall seconds (default: at SIGINT/SIGTERM).
    #[arg(long)]
    duration_s: Option<f64>,
}

/// `--vehicle`, `--arm`, `--yes` of `mission` and `up`.
#[derive(Debug, Args)]
struct VehicleFlags {
    /// The vehicle: plant (the embedded simulator, default), sitl (the
    /// ArduSub-like simulator behind a loopback MAVLink link), or
    /// mavlink:ENDPOINT (a real ArduSub: udpin:0.0.0.0:14770,
    /// udpout:HOST:PORT, serial:/dev/ttyACM0:115200; needs --realtime).
    #[arg(long, value_name = "plant|sitl|mavlink:ENDPOINT")]
    vehicle: Option<String>,
    /// Arm the vehicle (with --vehicle mavlink:… or sitl) once the bridge is
    /// connected, in autopilot.engage_mode; asks for a confirmation first.
    #[arg(long)]
    arm: bool,
    /// With --arm: confirmed beforehand (no prompt; for a script run by the
    /// pilot).
    #[arg(long, requires = "arm")]
    yes: bool,
}

/// The arguments of `netinspect up`.
#[derive(Debug, Args)]
struct UpArgs {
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
    /// Sonar producer: sim, external (the sonar driver is another process), replay:FILE (recording.mcap or .oculus log), oculus:HOST[:PORT], oculus:auto, oculus:emu.
    #[arg(long)]
    sonar: Option<String>,
    #[command(flatten)]
    vehicle: VehicleFlags,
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
    #[command(flatten)]
    tether: TetherFlags,
}

/// The arguments of `netinspect report`.
#[derive(Debug, Args)]
struct ReportArgs {
    /// Run folder (holds series.csv, measurements.csv, metrics.json).
    dir: PathBuf,
}

/// The arguments of `netinspect compare`.
#[derive(Debug, Args)]
struct CompareArgs {
    /// Run folders (their metrics.json name the test).
    #[arg(long, num_args = 1..)]
    runs: Vec<PathBuf>,
    /// Run the tests T1..T9 that no given folder covers (default options).
    #[arg(long)]
    run_missing: bool,
}

/// The arguments of `netinspect config`.
#[derive(Debug, Args)]
struct ConfigArgs {
    #[command(subcommand)]
    cmd: ConfigCmd,
}

/// The arguments of `netinspect bench`.
#[derive(Debug, Args)]
struct BenchArgs {
    #[command(subcommand)]
    cmd: BenchCmd,
}

/// The arguments of `netinspect render`.
#[derive(Debug, Args)]
struct RenderArgs {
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
}

/// The arguments of `netinspect detect`.
#[derive(Debug, Args)]
struct DetectArgs {
    /// Input files (.png or .jpg images, raw frames written by `render --raw`,
    /// Oculus `.oculus` logs or ARIS `.aris` recordings: every ping of a log, in order, as one sequence).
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
    /// polar, fan: horizontal field of view, degrees (required: the
    /// image's, not the scenario's sonar).
    #[arg(long)]
    fov_deg: Option<f64>,
    /// polar: START,END, the nearest row's range and the far edge of the
    /// last row, m; fan: the maximum range shown, m (required).
    #[arg(long, allow_hyphen_values = true)]
    range_m: Option<String>,
    /// fan: the sonar's pixel X,Y (x right, y down; required).
    #[arg(long, allow_hyphen_values = true)]
    apex_px: Option<String>,
    /// fan: metres per pixel of the display (required): S, or X,Y for a
    /// display whose pixels are not square (across, down).
    #[arg(long)]
    m_per_px: Option<String>,
    /// polar: the first row is the farthest; fan: range grows down the
    /// image (the apex at the top).
    #[arg(long)]
    flip_range: bool,
    /// polar, fan: starboard on the left (columns starboard to port).
    #[arg(long)]
    mirror: bool,
    /// The files are one sequence of pings, in order: the track and its
    /// gates carry from file to file (default: each file on its own).
    #[arg(long)]
    sequence: bool,
}

/// The arguments of `netinspect convert`.
#[derive(Debug, Args)]
struct ConvertArgs {
    /// A sonar log: an Oculus viewer `.oculus` log or an ARIS `.aris`
    /// recording (told apart by its first bytes).
    file: PathBuf,
    /// Output format (mcap: frames as foxglove.RawImage, their geometry and
    /// each ping's detection, replayable with --sonar replay:FILE).
    #[arg(long, value_enum, default_value_t = ConvertTo::Mcap)]
    to: ConvertTo,
    /// Output file (default: the input with the extension .mcap).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Scenario or config file for the detector parameters.
    #[arg(long, default_value = "T1")]
    config: String,
    /// Override a config key.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// `convert --to`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ConvertTo {
    /// MCAP (Foxglove).
    Mcap,
}

/// The arguments of `netinspect looks`.
#[derive(Debug, Args)]
struct LooksArgs {
    /// Frames per row (each row is rendered with and without the pen).
    #[arg(long, default_value_t = 30)]
    n: usize,
    /// Only the looks whose name contains this.
    #[arg(long)]
    only: Option<String>,
    /// Also write the sweep's JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override a config key after each look's own (e.g. a detector
    /// parameter under test).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// The arguments of `netinspect accuracy`.
#[derive(Debug, Args)]
struct AccuracyArgs {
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
}

/// The arguments of `netinspect latency`.
#[derive(Debug, Args)]
struct LatencyArgs {
    /// Run name (default: the only active run).
    #[arg(long)]
    run: Option<String>,
    /// Seconds (wall) to observe.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Write a Chrome/Perfetto trace JSON.
    #[arg(long)]
    trace: Option<PathBuf>,
}

/// The arguments of `netinspect bench-peer`.
#[derive(Debug, Args)]
struct BenchPeerArgs {
    #[arg(long)]
    run: String,
    #[arg(long)]
    kind: String,
    #[arg(long)]
    n: usize,
    #[arg(long)]
    socket: Option<String>,
}

/// The arguments of `netinspect vehicle`.
#[derive(Debug, Args)]
struct VehicleArgs {
    #[command(subcommand)]
    cmd: VehicleCmd,
}

#[derive(Debug, Subcommand)]
enum VehicleCmd {
    /// Connect to an ArduSub vehicle and say whether the stack can fly it:
    /// autopilot, firmware, mode, armed, battery, leak, navigation and
    /// velocity source, the parameters the force mapping needs. Exits
    /// non-zero with the reason when it cannot.
    Check {
        /// The link: udpin:0.0.0.0:14770, udpout:HOST:PORT, serial:/dev/ttyACM0:115200.
        endpoint: String,
        /// Seconds to wait for the vehicle.
        #[arg(long, default_value_t = 10.0)]
        timeout_s: f64,
        /// Override a config key (autopilot.sysid, …).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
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
    /// ForceCommand → MANUAL_CONTROL on the wire (inverse, MAVLink 2 framing,
    /// loopback UDP, decode), against a bare datagram on the same sockets.
    Bridge {
        /// Forces.
        #[arg(long, default_value_t = 5000)]
        n: usize,
    },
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
        /// Override a config key of the rendered scenes (T1's):
        /// --set sonar.render_threads=4
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// The loops' period jitter (p99) in realtime missions without and with
    /// the tether to a topside (in this process, loopback), in alternated
    /// pairs
    Tether {
        /// Seconds of each mission (real time).
        #[arg(long, default_value_t = 60.0)]
        duration_s: f64,
        /// Scenario.
        #[arg(long, default_value = "T1")]
        scenario: String,
        /// Pairs of missions (without, with).
        #[arg(long, default_value_t = 2)]
        pairs: usize,
    },
    /// Speed-up over real time of lockstep missions with all processes, and
    /// each process's CPU time per sonar ping
    Sim {
        /// Simulated seconds (at most; a mission that ends sooner ends).
        #[arg(long, default_value_t = 300.0)]
        duration_s: f64,
        /// Scenarios, comma-separated (T1,T4,pen50).
        #[arg(long, default_value = "T1", value_delimiter = ',')]
        scenario: Vec<String>,
        /// Missions per scenario; the median is the figure.
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Override a config key of every run: --set detector.threads=1
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the README's table (Markdown) instead of the summary
        #[arg(long)]
        markdown: bool,
    },
}

fn print(json_out: bool, v: &Value, human: impl FnOnce(&Value) -> String) {
    let written = if json_out {
        out_line(v)
    } else {
        out_line(human(v))
    };
    if let Err(e) = written {
        eprintln!("netinspect: writing the result: {e}");
    }
}

/// Writes one line to stdout. A closed stdout (`netinspect detect … | head`)
/// ends the command quietly with status 0: the reader has what it wanted.
pub(crate) fn out_line(line: impl std::fmt::Display) -> Result<()> {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    match writeln!(o, "{line}") {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
        r => Ok(r?),
    }
}

/// Entry point of the `netinspect` binary: one function per subcommand.
pub fn main() -> Result<()> {
    netinspect_runtime::init_logging("netinspect");
    let cli = Cli::parse();
    let j = cli.json;
    match cli.command {
        Cmd::Mission(a) => mission(j, a),
        Cmd::Up(a) => up(j, a),
        Cmd::Report(a) => report(j, a),
        Cmd::Compare(a) => compare(j, a),
        Cmd::Config(a) => config(j, a),
        Cmd::Bench(a) => {
            // In-process benchmarks (the detector's, the render's) take
            // their memory as the processes do (issue 35); the launcher's
            // recorder keeps glibc's defaults (its memory is bounded by the
            // soak test).
            let _ = netinspect_runtime::rt::retain_freed_heap();
            bench(j, a)
        }
        Cmd::Abi => abi(j),
        Cmd::Render(a) => render(j, a),
        Cmd::Detect(a) => detect(j, a),
        Cmd::Convert(a) => convert(j, a),
        Cmd::Accuracy(a) => accuracy(j, a),
        Cmd::Looks(a) => looks(j, a),
        Cmd::Latency(a) => latency(j, a),
        Cmd::Vehicle(a) => vehicle(j, a),
        Cmd::Topside(a) => topside(j, a),
        Cmd::BenchPeer(a) => bench_peer(a),
    }
}
