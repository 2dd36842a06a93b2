//! The launcher: the stack's sixth participant. It spawns the five process
//! binaries, takes part in the lockstep barrier as the recorder, supervises
//! and restarts the children, injects faults, asks for the mission end and
//! writes the run folder (`netinspect mission` / `netinspect up`).
//!
//! - [`mission`]: the run loop ([`run_mission`]): configuration, spawning,
//!   the wait/record/answer loop, the end of the run.
//! - [`faults`]: `--fault` parsing and injection (kill, stall, drop, corrupt).
//! - `supervise` (private): the children: spawn, reap, restart, rejoin the
//!   barrier, terminate.
//! - [`record`]: the recorder (`recording.mcap`, the series, `metrics.json`)
//!   in parts (one MCAP file, the live tap, rotation, the truth of the
//!   metrics, the CSV rows: [`record::csv`]), with the JSON views of frames
//!   and events ([`json`]; the messages' own views are their serde forms,
//!   `shared_types` feature `serde`) and the metrics computed from the
//!   series ([`metrics`]).
//! - [`overlay`]: the measurement over the sonar image and the pen in 3D
//!   (Foxglove annotations and scene), for the recording and the live view
//!   (`netinspect-live`, fed by the recorder).
//! - [`footprint`]: CPU and memory of every process of the run, from `/proc`.
//! - [`latency`]: per-stage latency from the message headers, fed by the
//!   recorder during a mission or live by `netinspect latency`, an observer
//!   attached to a running stack.

pub mod coverage;
pub mod faults;
pub mod footprint;
pub mod json;
pub mod latency;
pub mod metrics;
pub mod mission;
pub mod overlay;
pub mod record;
pub mod recovery;
pub mod registry;
mod supervise;
pub mod trackaudit;

pub use faults::{parse_fault, Fault, FaultKind};
pub use mission::{resolve_config, run_mission, MissionOptions, MissionOutcome, ReportWriter};
pub use supervise::process_binary;
