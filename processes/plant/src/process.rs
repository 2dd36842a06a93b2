//! The `plant` process: owns the simulation clock, as a [`ClockNode`] in
//! the runtime's [`Clock`] harness (which owns the barrier: tick, answers,
//! membership, realtime pacing). At each barrier instant t plant publishes
//! ground truth and navigation for t; after every participant answered, it
//! applies the force command control published at t and integrates to the
//! next barrier. A vehicle bridge takes its place the same way.

use crate::{NavDrift, Plant, PlantError};
use netinspect_config::{Config, SonarProducer};
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::time::ns;
use netinspect_runtime::{ClockNode, ClockSpec, LoopMonitor, NodeError, RunContext, RunInstant};
use rand::SeedableRng;
use shared_types::*;

/// Errors of the plant process: the runtime's (a participant that did not
/// answer included) or the model's.
pub type PlantProcessError = NodeError<PlantError>;

netinspect_runtime::node_error_from!(PlantError);

/// The vehicle model as the run clock's node.
pub struct PlantNode {
    cfg: Config,
    plant: Plant,
    gt_pub: Pub<GroundTruth>,
    nav_pub: Pub<NavState>,
    ev_pub: Pub<MissionEvent>,
    force: Latest<ForceCommand>,
    rng: rand_chacha::ChaCha8Rng,
    drift: NavDrift,
    substeps: u64,
    dt_s: f64,
    nav_every_ns: u64,
    force_timeout_ns: u64,
    last_rejected: u32,
}

impl PlantNode {
    /// The model and its ports on `ctx`.
    pub fn new(ctx: &RunContext, cfg: &Config) -> Result<Self, PlantProcessError> {
        let t = &cfg.time;
        let substeps = ((t.control_period_s / t.plant_step_s).round() as u64).max(1);
        let dt_s = t.control_period_s / substeps as f64;
        tracing::info!(
            "plant: {substeps} RK4 steps of {dt_s:.4} s per {:.3} s barrier",
            t.control_period_s
        );
        Ok(Self {
            gt_pub: Pub::<GroundTruth>::open(ctx, topic::GROUND_TRUTH, ProcessId::Plant)?,
            nav_pub: Pub::<NavState>::open(ctx, topic::NAV_STATE, ProcessId::Plant)?,
            ev_pub: Pub::<MissionEvent>::open(ctx, topic::EVENTS, ProcessId::Plant)?,
            force: Latest::new_plant_state(Sub::<ForceCommand>::open(ctx, topic::FORCE_COMMAND)?),
            plant: Plant::new(&cfg.vehicle, &cfg.thrusters, &cfg.environment)?,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(cfg.mission.seed ^ 0x6e61_7673_7461_7465),
            drift: NavDrift::new(&cfg.nav, cfg.mission.seed),
            substeps,
            dt_s,
            nav_every_ns: ns(t.nav_period_s).max(1),
            force_timeout_ns: ns(cfg.thrusters.command_timeout_s),
            last_rejected: 0,
            cfg: cfg.clone(),
        })
    }
}

impl ClockNode for PlantNode {
    type Error = PlantProcessError;

    fn publish_state(&mut self, at: RunInstant) -> Result<(), PlantProcessError> {
        self.gt_pub
            .publish(self.plant.ground_truth(), at.run_ns, at.run_ns)?;
        if at.elapsed_ns.is_multiple_of(self.nav_every_ns) {
            let mut nav = self.plant.nav_state(&self.cfg.nav, &mut self.rng);
            // Drift (off by default: no draw, NavState untouched).
            self.drift.apply(&mut nav);
            self.nav_pub.publish(nav, at.run_ns, at.run_ns)?;
            self.drift.advance(self.cfg.time.nav_period_s);
        }
        Ok(())
    }

    fn step(
        &mut self,
        at: RunInstant,
        _period_ns: u64,
        _monitor: &mut LoopMonitor,
    ) -> Result<(), PlantProcessError> {
        let now = at.elapsed_ns;
        self.force.update(at.run_ns)?;
        if let Some(f) = self.force.get() {
            let age = at.run_ns.saturating_sub(f.header.stamp_ns);
            // A missing controller must not leave the thrusters running on
            // its last command (as a thruster watchdog does on the vehicle).
            let tau = if age > self.force_timeout_ns {
                [0.0; 4]
            } else {
                [f.tau_surge_n, f.tau_sway_n, f.tau_heave_n, f.tau_yaw_nm]
            };
            if let Err(e) = self.plant.set_command(tau) {
                tracing::warn!("plant: force command rejected: {e}");
            }
        }
        if self.plant.rejected_commands() != self.last_rejected {
            self.last_rejected = self.plant.rejected_commands();
            let n = self.last_rejected;
            self.ev_pub.publish_with(now, now, |e| {
                e.code = event_code::REJECTED_COMMAND;
                e.process = ProcessId::Plant as u32;
                e.value = f64::from(n);
                e.text = fixed_str("non-finite force command rejected; holding the last valid one");
            })?;
        }
        for k in 0..self.substeps {
            self.plant.step(self.dt_s)?;
            let t_sub = now + ns((k + 1) as f64 * self.dt_s);
            if k + 1 < self.substeps {
                let stamp = at.run_ns + (t_sub - now);
                self.gt_pub
                    .publish(self.plant.ground_truth(), stamp, stamp)?;
            }
        }
        Ok(())
    }
}

/// The plant's run clock ([`ClockSpec::of_run`]). `--sonar external` in
/// lockstep: while no outside producer takes part in the barrier,
/// simulated time runs no faster than the wall clock, so a producer started
/// by hand finds the stack holding.
pub fn clock_spec(args: &ProcessArgs, cfg: &Config) -> Result<ClockSpec, PlantProcessError> {
    let pace = (cfg.sonar.producer == SonarProducer::External).then_some(ProcessId::Sonar);
    Ok(ClockSpec::of_run(args, cfg, pace)?)
}

/// Runs the plant process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), PlantProcessError> {
    let spec = clock_spec(args, cfg)?;
    netinspect_runtime::run_clock(args, cfg, &spec, |ctx| PlantNode::new(ctx, cfg))
}
