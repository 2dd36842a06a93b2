//! The recorder: subscribes to every service of a run, writes every message
//! to `recording.mcap` (JSON with JSON schemas; sonar frames as
//! `foxglove.RawImage`), keeps the series the metrics and the report need,
//! and writes `metrics.json`, `series.csv` and `ground_truth.csv` at the end.
//!
//! Parts: `mcap` (one MCAP file and its channels), `live_tap` (the live
//! view fed with every message recorded), `uplink_tap` (the tether to the
//! topside, likewise; both decimated by `decimate`), `rotation` (the recording as
//! segments, the oldest deleted past the disk bound), `truth` (the pen as it
//! is and the true poses: the truth of the metrics), [`csv`] (the CSV
//! files); this module is the recorder itself.
//!
//! Two halves (issue 35): the mission loop's thread only takes every
//! message out of its subscription ([`Recorder::drain`], a copy each: the
//! frames into boxes recycled through a pool) and keeps what the loop
//! needs (the mission's end, the status line); a writer thread behind a
//! bounded channel does the rest in the same order (JSON, MCAP and its
//! zstd, the live view, the CSV files, the truth, the coverage, the
//! latency analysis). So a lockstep tick never waits on the recording, and
//! the recording uses the core the stack leaves idle. When the writer falls
//! behind by [`QUEUED_DRAINS`] drains the loop waits for it (nothing is
//! dropped); its outputs depend only on the order of the drains, so they are
//! the same as when one thread did it all.

pub mod csv;
mod decimate;
mod live_tap;
mod mcap;
mod rotation;
mod truth;
mod uplink_tap;

pub use self::mcap::ZSTD_LEVEL;

use crate::coverage::{CameraPose, Coverage};
use crate::footprint::FootprintSummary;
use crate::json::{self, EventJson};
use crate::metrics::{self, LoopStats, MeasSample, Metrics, Sample};
use crate::overlay::{self, FrameGeometry};
use anyhow::{Context, Result};
use crossbeam_channel::{Receiver, Sender};
use live_tap::LiveTap;
use netinspect_config::Config;
use netinspect_runtime::ports::{Message, Sub};
use netinspect_runtime::RunContext;
use rotation::Recording;
use shared_types::time::{ns_to_s, s_to_ns};
use shared_types::*;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use truth::Truth;

/// Topics of the recording (MCAP channel names).
pub const CHANNELS: &[(&str, &str)] = &[
    (topic::TICK, "netinspect.Tick"),
    (topic::GROUND_TRUTH, "netinspect.GroundTruth"),
    (topic::NAV_STATE, "netinspect.NavState"),
    (topic::FORCE_COMMAND, "netinspect.ForceCommand"),
    (topic::REFERENCES, "netinspect.References"),
    (topic::NET_MEASUREMENT, "netinspect.NetMeasurement"),
    (topic::HEALTH, "netinspect.Health"),
    (topic::DEADLINE_MISS, "netinspect.DeadlineMiss"),
    (topic::EVENTS, "netinspect.MissionEvent"),
];

/// Records one run: the subscriptions and what the mission loop asks of
/// the recording (on the loop's thread), and the writer (on its own).
pub struct Recorder {
    taps: Taps,
    writer: WriterSlot,
    /// Frame boxes the writer is done with, for the next drains.
    free_frames: Receiver<Box<SonarFrame>>,
    /// The operator's commands from the tether (issue 34), for the mission
    /// loop to publish to guidance.
    commands: Receiver<netinspect_tether::uplink::Command>,
    last_refs: Option<References>,
    /// publish_ns of the first `Done` references seen.
    done_publish_ns: Option<u64>,
    /// The instant of the last drain and its mode.
    drained_at_ns: u64,
    drained_lockstep: bool,
    /// Frames, detector outputs and valid ones drained since the start (the
    /// status line, and the metrics at the end).
    frames_recorded: u64,
    meas_total: u64,
    meas_valid: u64,
}

/// The subscriptions of every service of the run.
struct Taps {
    gt: Sub<GroundTruth>,
    nav: Sub<NavState>,
    force: Sub<ForceCommand>,
    refs: Sub<References>,
    meas: Sub<NetMeasurement>,
    health: Sub<Health>,
    miss: Sub<DeadlineMiss>,
    events: Sub<MissionEvent>,
    frames: Sub<SonarFrame>,
    ticks: Sub<Tick>,
}

/// The writer before its thread starts (at the first drain), while it runs,
/// and after it stopped.
enum WriterSlot {
    Idle(Box<Writer>),
    Running {
        tx: Sender<Batch>,
        handle: std::thread::JoinHandle<(Box<Writer>, Option<anyhow::Error>)>,
    },
    Stopped(Box<Writer>),
    Gone,
}

/// How the run ended, for the metrics, with the counts the loop's side
/// keeps of every message drained (the frames, the detector's outputs and
/// the valid ones since the start: the in-memory series may keep only a
/// window, `recording.series_memory_s`).
struct RunEnd {
    sim_time_s: f64,
    wall_time_s: f64,
    interrupted: bool,
    footprint: FootprintSummary,
    frames_recorded: u64,
    meas_total: u64,
    meas_valid: u64,
}

/// Drains the writer may be behind before the loop waits for it.
pub const QUEUED_DRAINS: usize = 32;
/// Frame boxes kept for reuse (a 306 KB allocation each otherwise).
const FRAME_POOL: usize = 16;

/// What one drain took out of the subscriptions.
#[derive(Default)]
struct Batch {
    ticks: Vec<Tick>,
    refs: Vec<References>,
    gts: Vec<GroundTruth>,
    frames: Vec<Box<SonarFrame>>,
    meas: Vec<NetMeasurement>,
    nav: Vec<NavState>,
    force: Vec<ForceCommand>,
    health: Vec<Health>,
    miss: Vec<DeadlineMiss>,
    events: Vec<MissionEvent>,
}

/// Everything the recording writes and computes (the writer thread).
struct Writer {
    out: PathBuf,
    cfg: Config,
    mcap: Recording,
    recycle: Sender<Box<SonarFrame>>,
    last_refs: Option<References>,
    samples: Vec<Sample>,
    meas_samples: Vec<MeasSample>,
    gt_csv: BufWriter<File>,
    /// `series.csv` and `measurements.csv`, written as the samples come.
    series_csv: BufWriter<File>,
    meas_csv: BufWriter<File>,
    track_audit: crate::trackaudit::TrackAudit,
    /// A sample of the series was dropped from memory.
    windowed: bool,
    events_log: Vec<EventJson>,
    health_last: BTreeMap<String, Health>,
    deadline_misses: u64,
    exec_overruns_wall: u64,
    failsafe_entries: u64,
    control_period_ns: u64,
    last_gt: Option<GroundTruth>,
    /// The pen as it is and the recent true poses: the truth of the
    /// distance metrics.
    truth: Truth,
    latency: crate::latency::Analyzer,
    /// Realtime: first ground-truth stamp (CLOCK_MONOTONIC), so series start at 0.
    t0_ns: Option<u64>,
    realtime: bool,
    /// The net the camera saw (issue 17).
    coverage: Coverage,
    /// Next ground-truth stamp at which the camera is sampled, and at which
    /// the coverage is written to the recording.
    coverage_next_ns: u64,
    coverage_rec_next_ns: u64,
    /// Geometry of the last frames, for the annotations of their measurements.
    geoms: std::collections::VecDeque<FrameGeometry>,
    /// Radius of the detector's model and the map's posts (annotations).
    model_radius_m: f64,
    map_posts: Vec<[f64; 2]>,
    /// The vehicle's track for the 3D scene (one point per scene period).
    track: std::collections::VecDeque<[f64; 3]>,
    scene_next_ns: u64,
    /// Recovery from the faults of the run.
    recovery: crate::recovery::RecoveryWatch,
}

/// The `/scene` channel gets a message every this many ns of the run's clock.
const SCENE_RECORD_NS: u64 = 1_000_000_000;
/// Points of the track in the scene (one per `SCENE_RECORD_NS`).
const SCENE_TRACK_POINTS: usize = 600;
/// Frames whose geometry is kept for the annotations of late measurements.
const GEOMETRIES_KEPT: usize = 8;

/// The camera is sampled every this many ns of the run's clock.
const COVERAGE_SAMPLE_NS: u64 = 500_000_000;
/// The `/coverage` channel gets a message every this many ns.
const COVERAGE_RECORD_NS: u64 = 1_000_000_000;
/// Topic of the coverage in the recording.
pub const COVERAGE_TOPIC: &str = "coverage";

impl Recorder {
    /// Opens every subscription and the output files.
    pub fn open(ctx: &RunContext, cfg: &Config, out: &Path) -> Result<Self> {
        let (recycle, free_frames) = crossbeam_channel::bounded(FRAME_POOL);
        let taps = Taps {
            gt: Sub::open(ctx, topic::GROUND_TRUTH)?,
            nav: Sub::open(ctx, topic::NAV_STATE)?,
            force: Sub::open(ctx, topic::FORCE_COMMAND)?,
            refs: Sub::open(ctx, topic::REFERENCES)?,
            meas: Sub::open(ctx, topic::NET_MEASUREMENT)?,
            health: Sub::open(ctx, topic::HEALTH)?,
            miss: Sub::open(ctx, topic::DEADLINE_MISS)?,
            events: Sub::open(ctx, topic::EVENTS)?,
            frames: Sub::open(ctx, topic::SONAR_FRAME)?,
            ticks: Sub::open(ctx, topic::TICK)?,
        };
        let (commands_tx, commands) = crossbeam_channel::bounded(16);
        let writer = Writer::open(ctx, cfg, out, recycle, commands_tx)?;
        Ok(Self {
            taps,
            writer: WriterSlot::Idle(Box::new(writer)),
            free_frames,
            commands,
            last_refs: None,
            done_publish_ns: None,
            drained_at_ns: 0,
            drained_lockstep: false,
            frames_recorded: 0,
            meas_total: 0,
            meas_valid: 0,
        })
    }

    /// Watches the recovery from `faults` (times from the run's origin).
    /// Called before the first drain.
    pub fn watch_faults(&mut self, faults: &[crate::Fault]) {
        if let WriterSlot::Idle(w) = &mut self.writer {
            w.watch_faults(faults);
        }
    }

    /// Drains every subscription (called at every tick; `u64::MAX` at the
    /// end) and hands the messages to the writer thread, in their order.
    pub fn drain(&mut self, now_ns: u64, lockstep: bool) -> Result<()> {
        self.drained_at_ns = now_ns;
        self.drained_lockstep = lockstep;
        let t = &self.taps;
        let mut b = Batch::default();
        t.ticks.drain(&mut b.ticks)?;
        t.refs.drain(&mut b.refs)?;
        t.gt.drain(&mut b.gts)?;
        while let Some(s) = t.frames.receive()? {
            let mut f = match self.free_frames.try_recv() {
                Ok(f) => f,
                Err(_) => SonarFrame::new_boxed(),
            };
            // One copy out of shared memory (the sample goes back to the
            // sonar's pool at once).
            // SAFETY: both are valid, aligned, non-overlapping SonarFrames.
            unsafe { core::ptr::copy_nonoverlapping(s.payload() as *const SonarFrame, &mut *f, 1) };
            b.frames.push(f);
        }
        t.meas.drain(&mut b.meas)?;
        t.nav.drain(&mut b.nav)?;
        t.force.drain(&mut b.force)?;
        t.health.drain(&mut b.health)?;
        t.miss.drain(&mut b.miss)?;
        t.events.drain(&mut b.events)?;
        t.ticks.clear_notifications()?;
        t.gt.clear_notifications()?;
        t.refs.clear_notifications()?;
        t.nav.clear_notifications()?;
        t.force.clear_notifications()?;
        t.meas.clear_notifications()?;
        t.health.clear_notifications()?;
        t.miss.clear_notifications()?;
        t.events.clear_notifications()?;
        t.frames.clear_notifications()?;
        // What the loop needs: the mission's end and the status line.
        if let Some(r) = b.refs.last() {
            self.last_refs = Some(*r);
        }
        if self.done_publish_ns.is_none() {
            self.done_publish_ns = b
                .refs
                .iter()
                .find(|r| r.phase == Phase::Done as u32)
                .map(|r| r.header.publish_ns);
        }
        self.frames_recorded += b.frames.len() as u64;
        self.meas_total += b.meas.len() as u64;
        self.meas_valid += b.meas.iter().filter(|m| m.valid == 1).count() as u64;
        self.send(b)
    }

    /// Hands a batch to the writer thread (started at the first one). An
    /// error of the writer is returned here, at the next drain.
    fn send(&mut self, b: Batch) -> Result<()> {
        self.writer = match std::mem::replace(&mut self.writer, WriterSlot::Gone) {
            WriterSlot::Idle(w) => Self::start_writer(w)?,
            other => other,
        };
        let WriterSlot::Running { tx, .. } = &self.writer else {
            return Err(anyhow::anyhow!(
                "recorder: the writer stopped after an error"
            ));
        };
        if tx.send(b).is_ok() {
            return Ok(());
        }
        // The writer stopped on an error: take it back and report the error.
        match self.stop_writer() {
            Some(e) => Err(e),
            None => Err(anyhow::anyhow!("recorder: the writer thread ended")),
        }
    }

    /// Starts the writer's thread, fed by a queue of [`QUEUED_DRAINS`].
    fn start_writer(mut w: Box<Writer>) -> Result<WriterSlot> {
        let (tx, rx) = crossbeam_channel::bounded::<Batch>(QUEUED_DRAINS);
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                // The recording takes a core only where the loops leave one
                // idle; the bounded queue makes the loop wait if it falls
                // behind, so nothing is lost.
                if let Err(e) = netinspect_runtime::rt::background_thread() {
                    tracing::debug!("recorder: writer thread stays in the foreground: {e}");
                }
                for b in rx {
                    if let Err(e) = w.record(b) {
                        return (w, Some(e));
                    }
                }
                (w, None)
            })
            .context("starting the recorder's writer thread")?;
        Ok(WriterSlot::Running { tx, handle })
    }

    /// Closes the queue, waits for the writer to record what it holds, and
    /// returns its error, if any.
    fn stop_writer(&mut self) -> Option<anyhow::Error> {
        match std::mem::replace(&mut self.writer, WriterSlot::Gone) {
            WriterSlot::Running { tx, handle } => {
                drop(tx);
                match handle.join() {
                    Ok((w, err)) => {
                        self.writer = WriterSlot::Stopped(w);
                        err
                    }
                    Err(_) => Some(anyhow::anyhow!("recorder: the writer thread panicked")),
                }
            }
            WriterSlot::Idle(w) => {
                self.writer = WriterSlot::Stopped(w);
                None
            }
            other => {
                self.writer = other;
                None
            }
        }
    }

    /// True once guidance reported the mission done.
    /// In lockstep by the visibility rule (published before this tick), so
    /// the mission ends at the same tick whether guidance's `Done` of this
    /// tick has already arrived or not.
    pub fn mission_done(&self) -> bool {
        self.done_publish_ns
            .is_some_and(|p| !self.drained_lockstep || p < self.drained_at_ns)
    }

    /// One short status line for the progress bar.
    pub fn status_line(&self) -> String {
        let phase = self
            .last_refs
            .and_then(|r| Phase::from_u32(r.phase))
            .map(|p| p.name())
            .unwrap_or("-");
        let laps = self.last_refs.map(|r| r.laps).unwrap_or(0);
        format!(
            "phase {phase:<12} laps {laps} frames {} valid {}/{}",
            self.frames_recorded, self.meas_valid, self.meas_total
        )
    }

    /// Waits for the writer, finishes the MCAP file and writes the metrics
    /// and series.
    /// The operator's commands that arrived over the tether since the last
    /// call, as guidance takes them.
    pub fn take_commands(&mut self) -> Vec<OperatorCommand> {
        let mut v = Vec::new();
        while let Ok(c) = self.commands.try_recv() {
            let mut o = OperatorCommand {
                id: c.id,
                kind: operator_command::parse(&c.kind).unwrap_or(0),
                from: fixed_str(&c.from),
                ..Default::default()
            };
            for (d, x) in o.depths_m.iter_mut().zip(&c.depths_m) {
                *d = *x;
            }
            o.n_depths = c.depths_m.len().min(o.depths_m.len()) as u32;
            v.push(o);
        }
        v
    }

    pub fn finish(
        &mut self,
        sim_time_s: f64,
        wall_time_s: f64,
        interrupted: bool,
        footprint: FootprintSummary,
    ) -> Result<Metrics> {
        let err = self.stop_writer();
        let WriterSlot::Stopped(w) = &mut self.writer else {
            return Err(err.unwrap_or_else(|| anyhow::anyhow!("recorder: no writer")));
        };
        // What was recorded before an error is finished all the same.
        let m = w.finish(RunEnd {
            sim_time_s,
            wall_time_s,
            interrupted,
            footprint,
            frames_recorded: self.frames_recorded,
            meas_total: self.meas_total,
            meas_valid: self.meas_valid,
        })?;
        match err {
            Some(e) => Err(e),
            None => Ok(m),
        }
    }
}

impl Writer {
    fn open(
        ctx: &RunContext,
        cfg: &Config,
        out: &Path,
        recycle: Sender<Box<SonarFrame>>,
        commands: Sender<netinspect_tether::uplink::Command>,
    ) -> Result<Self> {
        let live = if cfg.live.bind.is_empty() {
            None
        } else {
            let tap = LiveTap::start(&cfg.live, &ctx.run)?;
            let addr = tap.server.local_addr();
            let info = serde_json::json!({"ws": format!("ws://{addr}/"), "http": format!("http://{addr}/"),
                                          "protocol": netinspect_live::SUBPROTOCOL});
            let p = out.join("live.json");
            std::fs::write(&p, info.to_string())
                .with_context(|| format!("writing {}", p.display()))?;
            eprintln!("live view: http://{addr}/ (web page), ws://{addr}/ (Foxglove WebSocket)");
            Some(tap)
        };
        let uplink = if cfg.tether.enabled() {
            Some(uplink_tap::UplinkTap::start(
                &cfg.tether,
                &ctx.run,
                commands,
            )?)
        } else {
            None
        };
        let mcap = Recording::create(out, &cfg.recording, live, uplink)?;
        let gt_csv = csv::create::<GroundTruth>(&out.join("ground_truth.csv"))?;
        let series_csv = csv::create::<Sample>(&out.join("series.csv"))?;
        let meas_csv = csv::create::<MeasSample>(&out.join("measurements.csv"))?;
        Ok(Self {
            out: out.to_path_buf(),
            series_csv,
            meas_csv,
            track_audit: crate::trackaudit::TrackAudit::new(
                cfg.detector.model.fits_wall(cfg.scene.post_count),
            )
            .with_posts(
                cfg.scene.post_count,
                cfg.scene.map_post_rotation_deg.to_radians(),
                cfg.scene.post_radius_m(),
            ),
            windowed: false,
            cfg: cfg.clone(),
            mcap,
            recycle,
            last_refs: None,
            samples: Vec::new(),
            meas_samples: Vec::new(),
            gt_csv,
            events_log: Vec::new(),
            health_last: BTreeMap::new(),
            deadline_misses: 0,
            exec_overruns_wall: 0,
            failsafe_entries: 0,
            control_period_ns: s_to_ns(cfg.time.control_period_s),
            last_gt: None,
            latency: crate::latency::Analyzer::new(
                ctx.mode == netinspect_runtime::Mode::Lockstep,
                false,
            )?
            .with_rounds(
                s_to_ns(cfg.time.sonar_period_s),
                s_to_ns(cfg.time.control_period_s),
            ),
            t0_ns: None,
            realtime: ctx.mode == netinspect_runtime::Mode::Realtime,
            truth: Truth::new(cfg, s_to_ns(cfg.time.control_period_s)),
            coverage: Coverage::new(netinspect_world::Structure::from_config(cfg), &cfg.camera),
            coverage_next_ns: 0,
            coverage_rec_next_ns: 0,
            geoms: Default::default(),
            model_radius_m: overlay::model_radius_m(cfg),
            map_posts: overlay::map_posts_ned_m(cfg),
            track: Default::default(),
            scene_next_ns: 0,
            recovery: Default::default(),
        })
    }

    fn rec<T: Message + Copy + serde::Serialize>(
        &mut self,
        topic: &str,
        schema: &str,
        m: &T,
    ) -> Result<()> {
        let h = m.header();
        // Serialized directly (fields in their declared order); the value
        // tree only for a channel's first message, whose schema it gives.
        let data = serde_json::to_vec(m)?;
        let log_ns = h.publish_ns.max(h.stamp_ns);
        // (A new segment starts before the check: its channels are new.)
        self.mcap.rotate_if_due(log_ns)?;
        let v = if self.mcap.has_channel(topic) {
            serde_json::Value::Null
        } else {
            json::to_json(m)
        };
        self.mcap
            .write_bytes(topic, schema, &v, &data, h.stamp_ns, log_ns)
    }

    /// Records one drain's messages, in the order one thread recorded
    /// them as they were received.
    fn record(&mut self, b: Batch) -> Result<()> {
        for t in &b.ticks {
            self.rec(topic::TICK, "netinspect.Tick", t)?;
            self.latency.on_tick(t);
        }
        // References before ground truth: a sample at tick t uses the
        // references in force at t (published at an earlier tick).
        let (refs, gts) = (&b.refs, &b.gts);
        let mut ri = 0;
        for g in gts {
            while ri < refs.len() && refs[ri].header.publish_ns < g.header.stamp_ns {
                self.last_refs = Some(refs[ri]);
                ri += 1;
            }
            self.on_gt(g)?;
        }
        for r in &refs[ri..] {
            self.last_refs = Some(*r);
        }
        // Latency chain order: frames, measurements, references, forces.
        for f in b.frames {
            let stamp = f.header.stamp_ns;
            let log = f.header.publish_ns.max(stamp);
            self.mcap.write(
                "sonar/frame_meta",
                "netinspect.SonarFrameMeta",
                &json::frame_meta(&f),
                stamp,
                log,
            )?;
            self.mcap.write_bytes(
                topic::SONAR_FRAME,
                "foxglove.RawImage",
                &serde_json::Value::Null,
                &json::frame_raw_image_bytes(&f),
                stamp,
                log,
            )?;
            if self.geoms.len() >= GEOMETRIES_KEPT {
                self.geoms.pop_front();
            }
            self.geoms.push_back(FrameGeometry::of(&f));
            self.latency.on_frame(&f.header);
            // Back to the pool (dropped when the pool is full).
            let _ = self.recycle.try_send(f);
        }
        for m in &b.meas {
            self.rec(topic::NET_MEASUREMENT, "netinspect.NetMeasurement", m)?;
            self.annotate(m)?;
            self.recovery
                .on_measurement(m.header.stamp_ns, m.valid == 1);
            self.on_meas(m);
            self.latency.on_measurement(m);
        }
        for r in refs {
            self.track_audit.on_references(r);
            self.latency.on_references(r);
            self.recovery.on_references(r.header.publish_ns);
            self.rec(topic::REFERENCES, "netinspect.References", r)?;
        }
        for n in &b.nav {
            self.rec(topic::NAV_STATE, "netinspect.NavState", n)?;
        }
        for f in &b.force {
            self.rec(topic::FORCE_COMMAND, "netinspect.ForceCommand", f)?;
            self.latency.on_force(f);
            self.recovery.on_force(f.header.publish_ns);
        }
        for h in &b.health {
            self.rec(topic::HEALTH, "netinspect.Health", h)?;
            self.health_last.insert(crate::latency::loop_key(h), *h);
            self.latency.on_health(h);
        }
        for d in &b.miss {
            self.rec(topic::DEADLINE_MISS, "netinspect.DeadlineMiss", d)?;
            // In lockstep, execution times are wall time: reported (recorded,
            // counted apart), not part of the deterministic miss count.
            if !self.realtime && d.kind == miss_kind::EXECUTION {
                self.exec_overruns_wall += 1;
            } else {
                self.deadline_misses += 1;
            }
        }
        for e in &b.events {
            self.rec(topic::EVENTS, "netinspect.MissionEvent", e)?;
            if e.code == event_code::FAILSAFE_ENTER {
                self.failsafe_entries += 1;
            }
            self.events_log.push(EventJson::from(e));
        }
        for name in std::mem::take(&mut self.mcap.dropped) {
            let t = self.last_gt.map_or(0, |g| g.header.stamp_ns);
            tracing::warn!("recording: {name} deleted (recording.max_total_mb)");
            self.events_log.push(EventJson {
                header: Header {
                    stamp_ns: t,
                    publish_ns: t,
                    source: ProcessId::Launcher as u32,
                    pid: std::process::id(),
                    ..Default::default()
                },
                text: format!("recording: oldest segment {name} deleted to stay within recording.max_total_mb"),
                value: None,
                code: "recording_segment_dropped".into(),
                process: ProcessId::Launcher.name().into(),
            });
        }
        Ok(())
    }

    fn on_gt(&mut self, g: &GroundTruth) -> Result<()> {
        self.rec(topic::GROUND_TRUTH, "netinspect.GroundTruth", g)?;
        csv::write_row(&mut self.gt_csv, g)?;
        self.last_gt = Some(*g);
        self.truth.remember(g);
        self.observe_coverage(g)?;
        self.record_scene(g)?;
        if !self.realtime
            && self.control_period_ns > 0
            && !g.header.stamp_ns.is_multiple_of(self.control_period_ns)
        {
            return Ok(());
        }
        let t0 = if self.realtime {
            *self.t0_ns.get_or_insert(g.header.stamp_ns)
        } else {
            0
        };
        let mut s = self
            .truth
            .sample(g, ns_to_s(g.header.stamp_ns.saturating_sub(t0)));
        if let Some(r) = &self.last_refs {
            s.has_refs = true;
            s.surge_ref_mps = r.surge_mps;
            s.sway_ref_mps = r.sway_mps;
            s.yaw_d_rad = r.yaw_rad;
            s.depth_ref_m = r.depth_m;
            s.phase = r.phase;
            s.laps = r.laps;
        }
        self.track_audit
            .on_truth(self.last_refs.as_ref(), g.header.stamp_ns, s.d_actual_m);
        csv::write_row(&mut self.series_csv, &s)?;
        self.samples.push(s);
        let (mem_s, period_s) = (
            self.cfg.recording.series_memory_s,
            self.cfg.time.control_period_s,
        );
        self.windowed |= keep_window(&mut self.samples, mem_s, period_s);
        Ok(())
    }

    /// Watches the recovery from `faults` (times from the run's origin).
    fn watch_faults(&mut self, faults: &[crate::Fault]) {
        let origin = if self.realtime {
            self.cfg.faults.origin_mono_ns
        } else {
            0
        };
        self.recovery = crate::recovery::RecoveryWatch::new(faults, origin);
    }

    /// The measurement drawn over its frame (`/sonar/annotations`).
    fn annotate(&mut self, m: &NetMeasurement) -> Result<()> {
        let Some(g) = self.geoms.iter().find(|g| g.seq == m.frame_seq) else {
            return Ok(());
        };
        let v = overlay::annotations(
            g,
            m,
            self.model_radius_m,
            &self.map_posts,
            self.cfg.scene.post_diameter_m,
        );
        let (stamp, log) = (g.stamp_ns, m.header.publish_ns.max(g.stamp_ns));
        self.mcap.write(
            overlay::ANNOTATIONS_TOPIC,
            "foxglove.ImageAnnotations",
            &v,
            stamp,
            log,
        )
    }

    /// The pen, the vehicle and its track in 3D (`/scene`), once a second.
    fn record_scene(&mut self, g: &GroundTruth) -> Result<()> {
        let t = g.header.stamp_ns;
        if t < self.scene_next_ns {
            return Ok(());
        }
        self.scene_next_ns = (t / SCENE_RECORD_NS + 1) * SCENE_RECORD_NS;
        let p = g.position_ned_m;
        if self.track.len() >= SCENE_TRACK_POINTS {
            self.track.pop_front();
        }
        self.track.push_back(p);
        let at = overlay::ScenePose {
            position_ned_m: p,
            yaw_rad: g.yaw_rad(),
        };
        let v = overlay::scene(&self.cfg, t, at, &self.track);
        self.mcap.write(
            overlay::SCENE_TOPIC,
            "foxglove.SceneUpdate",
            &v,
            t,
            g.header.publish_ns.max(t),
        )
    }

    /// Samples the camera on the true pose every [`COVERAGE_SAMPLE_NS`] and
    /// records the coverage every [`COVERAGE_RECORD_NS`].
    fn observe_coverage(&mut self, g: &GroundTruth) -> Result<()> {
        let t = g.header.stamp_ns;
        if t < self.coverage_next_ns {
            return Ok(());
        }
        self.coverage_next_ns = (t / COVERAGE_SAMPLE_NS + 1) * COVERAGE_SAMPLE_NS;
        self.coverage.observe(&CameraPose {
            position_ned_m: g.position_ned_m,
            yaw_rad: g.yaw_rad(),
        });
        if t >= self.coverage_rec_next_ns {
            self.coverage_rec_next_ns = (t / COVERAGE_RECORD_NS + 1) * COVERAGE_RECORD_NS;
            let (a, d) = self.coverage.dims();
            let v = serde_json::json!({
                "stamp_ns": t,
                "coverage_pct": self.coverage.coverage_pct(),
                "cells_seen": self.coverage.cells_seen(),
                "cells": (a * d) as u64,
            });
            self.mcap
                .write(COVERAGE_TOPIC, "netinspect.Coverage", &v, t, t)?;
        }
        Ok(())
    }

    fn on_meas(&mut self, m: &NetMeasurement) {
        let t_s = ns_to_s(m.header.stamp_ns.saturating_sub(self.t0_ns.unwrap_or(0)));
        let depth_m = self.last_gt.map_or(0.0, |g| g.position_ned_m[2]);
        let x = self.truth.measurement(m, t_s, depth_m);
        self.track_audit.on_measurement(
            m.frame_seq,
            x.valid,
            x.center_err_m,
            x.d_corr_m - x.d_actual_m,
        );
        if let Err(e) = csv::write_row(&mut self.meas_csv, &x) {
            tracing::warn!("measurements.csv: {e}");
        }
        self.meas_samples.push(x);
        let (mem_s, period_s) = (
            self.cfg.recording.series_memory_s,
            self.cfg.time.sonar_period_s,
        );
        self.windowed |= keep_window(&mut self.meas_samples, mem_s, period_s);
    }

    /// Finishes the MCAP file and writes the metrics and series.
    fn finish(&mut self, end: RunEnd) -> Result<Metrics> {
        let RunEnd {
            sim_time_s,
            wall_time_s,
            interrupted,
            footprint,
            ..
        } = end;
        self.mcap.finish()?;
        self.gt_csv.flush()?;
        let mut m: Metrics = metrics::compute(
            &self.cfg.mission.name,
            &self.samples,
            &self.meas_samples,
            self.cfg.guidance.desired_distance_m,
        );
        m.detections_total = end.meas_total;
        m.detections_valid = end.meas_valid;
        m.track = self.track_audit.summary();
        if self.windowed {
            m.series_window_s = Some(self.cfg.recording.series_memory_s);
        }
        m.deadline_misses = self.deadline_misses;
        m.exec_overruns_wall = self.exec_overruns_wall;
        m.failsafe_entries = self.failsafe_entries;
        m.sim_time_s = sim_time_s;
        m.wall_time_s = wall_time_s;
        m.speedup_over_realtime = if wall_time_s > 0.0 {
            sim_time_s / wall_time_s
        } else {
            0.0
        };
        m.interrupted = interrupted;
        m.loops = self
            .health_last
            .iter()
            .map(|(k, h)| {
                let stats = LoopStats {
                    activations: h.activations,
                    misses: h.misses,
                    jitter_p99_ns: h.jitter_p99_ns,
                    exec_p99_ns: h.exec_p99_ns,
                    exec_max_ns: h.exec_max_ns,
                };
                (k.clone(), stats)
            })
            .collect();
        m.frames_recorded = end.frames_recorded;
        m.latency = self.latency.summary();
        m.events = self.events_log.clone();
        m.footprint = footprint;
        m.faults = self.recovery.summary();
        m.coverage = self.coverage.summary();
        write_coverage_png(&self.out.join("coverage.png"), &self.coverage)?;
        m.write(&self.out.join("metrics.json"))?;
        self.series_csv.flush()?;
        self.meas_csv.flush()?;
        Ok(m)
    }
}

/// The coverage map (azimuth × depth; 3 × 8 px per 1° × 0.25 m cell).
fn write_coverage_png(path: &Path, c: &Coverage) -> Result<()> {
    let (w, h, px) = c.image(3, 8);
    image::save_buffer(path, &px, w, h, image::ExtendedColorType::Rgb8)
        .with_context(|| format!("writing {}", path.display()))
}

/// Keeps the last `memory_s` of a series sampled every `period_s` (none
/// dropped when `memory_s` is 0); trims only past twice that, so the cost is
/// amortised. True when samples were dropped.
fn keep_window<T>(v: &mut Vec<T>, memory_s: f64, period_s: f64) -> bool {
    let keep = memory_s / period_s;
    if keep >= 1.0 && v.len() as f64 > 2.0 * keep {
        let cut = v.len() - keep as usize;
        v.drain(..cut);
        return true;
    }
    false
}
