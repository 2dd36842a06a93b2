//! `netinspect-oculus-emu`: an Oculus M-series device emulator for the tests
//! and for trying the driver without a sonar (issue 33 item 3). It listens
//! on the data port of the configured `sonar.producer = "oculus:HOST:PORT"`
//! and answers each Simple Fire with one Simple Ping Result (v2, 8-bit,
//! 512 beams, the bearing table in hundredths of a degree) rendered by the
//! project's simulator from the run's latest GroundTruth (read over
//! iceoryx2, as the simulated sonar does). In lockstep the sonar fires at
//! its ping instant and plant waits for the sonar's answer, so the latest
//! ground truth is the one of that instant: the run is deterministic.
//!
//! One ping per fire is the emulator's own simplification (a real Oculus
//! pings continuously at the fire's rate; the driver's reader thread keeps
//! the newest and the node takes the first after its fire, so it works
//! with both).
//!
//! Link faults, as a real link has them (`sonar.oculus_emu_restart_at_s`):
//! the device "restarts" at that ping instant: it closes the connection and
//! refuses new ones for `sonar.oculus_emu_restart_for_s` of run time. And
//! on every `sonar.oculus_emu_fault_every`-th ping `sonar.oculus_emu_fault`
//! ([`OculusEmuFault`]): a slow link, a truncated message, a header past any
//! size cap, an unknown message id, a wrong message version, noise bytes.
//! What each costs the driver is tested end to end
//! (`tests/integration/hil.rs`): the skipped or resynchronised ones nothing
//! (the same ground truth as without the fault), the truncated and the
//! wrong-version ping that ping only.

use crate::{PingContext, Simulator, SonarError, SonarPose};
use netinspect_config::{Config, OculusEmuFault};
use netinspect_oculus::fire::FireMessage;
use netinspect_oculus::{msg_id, DataSize, PingVersion, Reassembler, SimplePingResult};
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::Sub;
use netinspect_runtime::{shutdown, RunContext, RuntimeError};
use shared_types::*;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::Duration;

/// Errors of the emulator.
#[derive(Debug, thiserror::Error)]
pub enum EmuError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// Simulator set-up failure.
    #[error(transparent)]
    Sonar(#[from] SonarError),
    /// The configured producer is no `oculus:HOST:PORT`.
    #[error("oculus-emu: sonar.producer is `{0}`, not oculus:HOST:PORT")]
    Target(String),
    /// Listening failed.
    #[error("oculus-emu: {what}: {source}")]
    Io {
        /// The step.
        what: String,
        /// Cause.
        source: std::io::Error,
    },
}

struct Emu {
    sim: Simulator,
    seed: u64,
    gt: Sub<GroundTruth>,
    last_gt: Option<GroundTruth>,
    frame: Box<SonarFrame>,
    ping_id: u32,
    restart_at_ns: Option<u64>,
    restart_for_ns: u64,
    down_until_ns: Option<u64>,
    fault: OculusEmuFault,
    fault_every: u32,
    slow: Duration,
    faults_sent: u64,
}

/// How ping `k` (from 0) goes on the wire under `fault` every `every`-th
/// ping: the byte runs to send in order, with the pause before each.
pub fn faulted_ping(
    msg: &[u8],
    k: u32,
    fault: OculusEmuFault,
    every: u32,
    slow: Duration,
) -> Vec<(Duration, Vec<u8>)> {
    use netinspect_oculus::MessageHeader;
    let hit = every > 0 && (k + 1).is_multiple_of(every);
    if !hit {
        return vec![(Duration::ZERO, msg.to_vec())];
    }
    let now = |b: Vec<u8>| (Duration::ZERO, b);
    match fault {
        OculusEmuFault::None => vec![now(msg.to_vec())],
        OculusEmuFault::Slow => {
            let piece = msg.len().div_ceil(8).max(1);
            msg.chunks(piece).map(|c| (slow / 8, c.to_vec())).collect()
        }
        OculusEmuFault::Truncated => vec![now(msg[..msg.len() / 2].to_vec())],
        OculusEmuFault::Oversized => {
            let mut b = MessageHeader::new(0, 0, msg_id::SIMPLE_PING_RESULT, 2, u32::MAX - 7)
                .to_bytes()
                .to_vec();
            b.extend_from_slice(&[0x5a; 64]);
            b.extend_from_slice(msg);
            vec![now(b)]
        }
        OculusEmuFault::WrongId => {
            let mut b = MessageHeader::new(0, 0, 0x77, 1, 12).to_bytes().to_vec();
            b.extend_from_slice(&[0x11; 12]);
            b.extend_from_slice(msg);
            vec![now(b)]
        }
        OculusEmuFault::WrongVersion => {
            let mut b = msg.to_vec();
            if let Ok(mut h) = MessageHeader::parse(msg) {
                h.msg_version = 9;
                b[..MessageHeader::SIZE].copy_from_slice(&h.to_bytes());
            }
            vec![now(b)]
        }
        OculusEmuFault::Garbage => {
            let mut x = 0x9e37_79b9_7f4a_7c15u64 ^ u64::from(k);
            let mut b: Vec<u8> = (0..300)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            b.extend_from_slice(msg);
            vec![now(b)]
        }
    }
}

impl Emu {
    fn latest_gt(&mut self) -> Result<Option<GroundTruth>, EmuError> {
        while let Some(g) = self.gt.take()? {
            self.last_gt = Some(g);
        }
        Ok(self.last_gt)
    }

    /// One ping for `fire`, rendered at the latest ground truth.
    fn ping(&mut self, fire: FireMessage) -> Result<Option<Vec<u8>>, EmuError> {
        let Some(g) = self.latest_gt()? else {
            return Ok(None);
        };
        let pose = SonarPose {
            position_ned_m: g.position_ned_m,
            yaw_rad: g.yaw_rad(),
        };
        let ctx = PingContext {
            time_s: shared_types::time::ns_to_s(g.header.stamp_ns),
            velocity_rel_water_body_mps: g.body_velocity_rel_water_mps,
            structure: true,
        };
        let seq = u64::from(self.ping_id);
        if let Err(e) = self
            .sim
            .render_at(&pose, &ctx, self.seed, seq, &mut self.frame)
        {
            tracing::warn!("oculus-emu: no ping: {e}");
            return Ok(None);
        }
        let msg = frame_to_ping_message(
            &self.frame,
            fire,
            self.ping_id,
            g.position_ned_m[2],
            g.yaw_rad().to_degrees(),
            shared_types::time::ns_to_s(g.header.stamp_ns),
        );
        self.ping_id = self.ping_id.wrapping_add(1);
        Ok(Some(msg))
    }

    /// Serves one client until it leaves, the device restarts or the run
    /// ends. Returns whether a restart closed it.
    fn serve(&mut self, mut s: TcpStream) -> Result<bool, EmuError> {
        let _ = s.set_read_timeout(Some(Duration::from_millis(100)));
        let _ = s.set_nodelay(true);
        let mut rx = Reassembler::new();
        let mut buf = vec![0u8; 1 << 14];
        while !shutdown::requested() {
            match s.read(&mut buf) {
                Ok(0) => return Ok(false),
                Ok(n) => rx.push(&buf[..n]),
                Err(e) if crate::oculus::no_data_yet(&e) => continue,
                Err(_) => return Ok(false),
            }
            while let Some(m) = rx.next_message() {
                let Ok((h, payload)) = m else { continue };
                if h.msg_id != msg_id::SIMPLE_FIRE {
                    continue;
                }
                let Ok(fire) = FireMessage::decode(&h, &payload) else {
                    continue;
                };
                // A restart at this ping: the connection drops.
                let now = self.latest_gt()?.map_or(0, |g| g.header.stamp_ns);
                if let Some(t) = self.restart_at_ns {
                    if now >= t {
                        self.restart_at_ns = None;
                        self.down_until_ns = Some(now + self.restart_for_ns);
                        tracing::info!(
                            "oculus-emu: restarting at {:.1} s (down {:.1} s)",
                            now as f64 * 1e-9,
                            self.restart_for_ns as f64 * 1e-9
                        );
                        return Ok(true);
                    }
                }
                let k = self.ping_id;
                if let Some(msg) = self.ping(fire)? {
                    let runs = faulted_ping(&msg, k, self.fault, self.fault_every, self.slow);
                    if runs.len() != 1 || runs[0].1 != msg {
                        self.faults_sent += 1;
                        tracing::info!("oculus-emu: ping {k} sent {}", self.fault);
                    }
                    for (pause, bytes) in runs {
                        std::thread::sleep(pause);
                        if s.write_all(&bytes).is_err() {
                            return Ok(false);
                        }
                    }
                }
            }
        }
        Ok(false)
    }
}

/// The emulator process: listens on the configured Oculus address.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), EmuError> {
    let target = cfg
        .sonar
        .producer
        .oculus_target()
        .filter(|t| t.contains(':'))
        .ok_or_else(|| EmuError::Target(cfg.sonar.producer.to_string()))?;
    let ctx = RunContext::new(&args.run, "oculus-emu", args.mode)?;
    let listener = TcpListener::bind(target).map_err(|source| EmuError::Io {
        what: format!("listening on {target}"),
        source,
    })?;
    listener
        .set_nonblocking(true)
        .map_err(|source| EmuError::Io {
            what: "a non-blocking listener".into(),
            source,
        })?;
    let ns = |s: f64| shared_types::time::s_to_ns(s);
    let mut emu = Emu {
        sim: Simulator::new(cfg)?,
        seed: cfg.mission.seed,
        gt: Sub::<GroundTruth>::open(&ctx, topic::GROUND_TRUTH)?,
        last_gt: None,
        frame: SonarFrame::new_boxed(),
        ping_id: 0,
        restart_at_ns: (cfg.sonar.oculus_emu_restart_at_s > 0.0)
            .then(|| ns(cfg.sonar.oculus_emu_restart_at_s)),
        restart_for_ns: ns(cfg.sonar.oculus_emu_restart_for_s),
        down_until_ns: None,
        fault: cfg.sonar.oculus_emu_fault,
        fault_every: cfg.sonar.oculus_emu_fault_every,
        slow: Duration::from_secs_f64(cfg.sonar.oculus_emu_slow_s),
        faults_sent: 0,
    };
    tracing::info!("oculus-emu: an Oculus M-series on {target}");
    let mut served = 0u32;
    // The launcher that started it: when it is gone (this process was
    // re-parented), so is the mission; the emulator is outside the barrier
    // and would otherwise serve nobody for ever, holding the launcher's
    // output pipes open.
    let parent = std::os::unix::process::parent_id();
    while !shutdown::requested() {
        if std::os::unix::process::parent_id() != parent {
            tracing::warn!("oculus-emu: the launcher is gone; exiting");
            break;
        }
        match listener.accept() {
            Ok((s, peer)) => {
                let now = emu.latest_gt()?.map_or(0, |g| g.header.stamp_ns);
                if emu.down_until_ns.is_some_and(|t| now < t) {
                    // Still restarting: refused.
                    drop(s);
                    continue;
                }
                emu.down_until_ns = None;
                served += 1;
                tracing::info!("oculus-emu: client {peer} (connection {served})");
                let _ = s.set_nonblocking(false);
                emu.serve(s)?;
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(source) => {
                return Err(EmuError::Io {
                    what: "accepting a client".into(),
                    source,
                })
            }
        }
    }
    tracing::info!(
        "oculus-emu: {} pings served, {} of them faulted",
        emu.ping_id,
        emu.faults_sent
    );
    Ok(())
}

/// A frame as an Oculus Simple Ping Result v2 message (header included):
/// 8-bit samples, the frame's beam table in centidegrees, its range step,
/// the answer to `fire`, the sonar at `depth_m` heading `heading_deg` at
/// `time_s`. What the emulator sends, and what a `.oculus` log holds.
pub fn frame_to_ping_message(
    f: &SonarFrame,
    fire: FireMessage,
    ping_id: u32,
    depth_m: f64,
    heading_deg: f64,
    time_s: f64,
) -> Vec<u8> {
    let nb = f.n_beams as usize;
    let nr = f.n_bins as usize;
    let bearings: Vec<i16> = f.beam_azimuth_rad[..nb]
        .iter()
        .map(|a| (f64::from(*a).to_degrees() * 100.0).round() as i16)
        .collect();
    let p = SimplePingResult {
        version: PingVersion::V2,
        fire,
        ping_id,
        frequency_hz: f.frequency_hz,
        temperature_c: 12.0,
        pressure_bar: 1.0 + depth_m / 10.0,
        heading_deg: Some(heading_deg),
        pitch_deg: Some(0.0),
        roll_deg: Some(0.0),
        speed_of_sound_used_mps: f.sound_speed_mps,
        ping_start_time_s: Some(time_s),
        data_size: DataSize::Bits8,
        range_resolution_m: f.range_step_m,
        n_ranges: nr as u16,
        n_beams: nb as u16,
        bearings_centideg: bearings,
        image: &f.data[..nb * nr],
        ..Default::default()
    };
    p.encode_v2(0, 0)
}
