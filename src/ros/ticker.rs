//! The tick loop: a dedicated thread that owns the [`Simulator`], paces
//! control ticks against absolute deadlines and hands snapshots to the DDS
//! side through channels. Nothing here waits on DDS.
//!
//! One tick advances `steps_per_tick` solver steps (one control period of
//! simulated time). In real-time mode tick k is due at t₀ + k·T/rtf (wall
//! clock, CLOCK_MONOTONIC, absolute sleeps: no drift); rtf = 0 runs ticks
//! back to back; lockstep runs one tick per command received.

use std::sync::atomic::AtomicU64;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::pacer::{lower_priority, raise_priority, Pacer};
use super::params::{NodeConfig, Validity};
use crate::model::strength::{StrainPeak, Strength};
use crate::rig::{Channel, Fault, FaultEvent, Measurement, Origin, Rig, RigConfig};
use crate::sim::{Envelope, Quantity, Simulator, State, StepError};
use crate::stats::percentile;

/// The latest torque command and the counters the DDS side keeps.
#[derive(Debug, Default)]
pub struct Commands {
    latest: Mutex<Option<f64>>,
    /// Commands received (valid or not), from either topic.
    pub received: AtomicU64,
    /// Commands refused (NaN or infinite, or a joint_commands message refused).
    pub rejected: AtomicU64,
    /// Commands clipped to ±max_torque.
    pub saturated: AtomicU64,
    /// Lockstep commands dropped because the queue was full.
    pub dropped: AtomicU64,
    /// joint_commands messages received.
    pub joint_received: AtomicU64,
    /// joint_commands messages refused (no crank_joint effort, mismatched
    /// arrays, a NaN); also counted in `received` and `rejected`.
    pub joint_refused: AtomicU64,
    /// Samples on either topic that are not their type's layout or do not
    /// decode (a peer publishing another type under our type's name);
    /// also counted in `received` and `rejected`.
    pub malformed: AtomicU64,
}

impl Commands {
    /// Records a command (already checked and saturated).
    pub fn set(&self, torque: f64) {
        if let Ok(mut l) = self.latest.lock() {
            *l = Some(torque);
        }
    }

    /// Takes the command received since the last call, if any.
    pub fn take(&self) -> Option<f64> {
        self.latest.lock().ok().and_then(|mut l| l.take())
    }
}

/// The tick loop's answer to a request: done, or why not.
pub type Reply = tokio::sync::oneshot::Sender<Result<(), String>>;

/// Requests to the tick loop.
#[derive(Debug)]
pub enum Control {
    /// Back to the initial state (also clears a trip).
    Reset(Reply),
    /// Pause (true) or resume (false).
    Pause(bool, Reply),
    /// Start a rig fault at the next tick.
    Inject(Fault, Reply),
    /// End the rig's active faults of a channel (all: `None`) at the next tick.
    ClearFaults(Option<Channel>, Reply),
    /// Stop the loop.
    Shutdown,
}

/// Whether the simulation advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Status {
    /// Advancing.
    #[default]
    Running,
    /// Paused by ~/pause.
    Paused,
    /// Stopped at the edge of the model or the rig (overspeed, the
    /// small-strain bound with `node.validity: trip`, yield), or by a
    /// solver error, until ~/reset.
    Tripped,
}

/// What a tick produced.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The state after the tick.
    pub state: State,
    /// Simulation status.
    pub status: Status,
    /// Why, when tripped.
    pub message: String,
    /// When the tick finished (for latency measurements).
    pub produced: Instant,
    /// The link nearest its yield in `state`.
    pub strength: StrainPeak,
    /// The trip's notice: `state` is the last good one (already
    /// published), sent again with the trip's status on mechanism_state
    /// alone; nothing of the tick that tripped goes out.
    pub notice: bool,
    /// What the rig's instruments read at the end of the tick.
    pub measurement: Measurement,
    /// The rig faults that started or ended at the tick's start.
    pub faults: Vec<FaultEvent>,
}

/// Tick timing and fault statistics over one diagnostics period.
#[derive(Debug, Clone, Default)]
pub struct Diag {
    /// Ticks run in the period.
    pub ticks: u64,
    /// Wall time of the period, s.
    pub wall: f64,
    /// Simulated time advanced in the period, s.
    pub sim: f64,
    /// Lateness of the tick start against its deadline, µs: p50, p99, max.
    pub lateness_us: (f64, f64, f64),
    /// Ticks that started more than one period late, since start.
    pub overruns: u64,
    /// Solver time per tick, µs: mean and max.
    pub solve_us: (f64, f64),
    /// Watchdog: true while the command torque is zeroed for lack of commands.
    pub watchdog: bool,
    /// The midspan deflection left the small-strain range in this period.
    pub large_deflection: bool,
    /// Whether any command has arrived since start or reset.
    pub commanded: bool,
    /// Simulation status.
    pub status: Status,
    /// Status message.
    pub message: String,
    /// Snapshots the DDS side could not take in time (dropped), since start.
    pub dropped_outputs: u64,
    /// Simulation time, s.
    pub sim_time: f64,
    /// Crank speed, rad/s.
    pub omega: f64,
    /// Midspan deflection, m.
    pub mid_defl: f64,
    /// The period's largest outer-fibre strain relative to its link's
    /// yield strain, with where it was.
    pub strain_peak: Option<StrainPeak>,
    /// The rig faults active at the period's end, named.
    pub faults_active: Vec<String>,
    /// The rig faults that started or ended in the period, with when.
    pub fault_events: Vec<String>,
}

/// Output of the tick loop.
#[derive(Debug)]
pub enum Output {
    /// A state to publish.
    Tick(Box<Snapshot>),
    /// Statistics to publish on /diagnostics.
    Diag(Box<Diag>),
}

/// What takes the commands that arrived into [`Commands`].
pub type Poll = Box<dyn FnMut() + Send>;

/// Everything the tick loop needs.
pub struct TickerIo {
    /// Latest command (real-time modes).
    pub commands: Arc<Commands>,
    /// In real time, what takes the commands that arrived since the last
    /// tick into `commands`, called at each tick (the node's: its command
    /// subscriptions; `None` in lockstep, or where something else fills
    /// `commands`).
    pub poll: Option<Poll>,
    /// Lockstep commands, one tick each.
    pub lockstep: Receiver<f64>,
    /// Control requests.
    pub control: Receiver<Control>,
    /// Where snapshots go.
    pub output: tokio::sync::mpsc::Sender<Output>,
}

/// Runs the tick loop on `sim`, measured by a rig of `rig`, until
/// [`Control::Shutdown`] or until the output channel closes.
pub fn run(sim: Simulator, rig: &RigConfig, nc: NodeConfig, io: TickerIo) {
    let mut t = Ticker::new(sim, rig, nc, io);
    // Each turn: the control requests, the wait for the tick, the tick
    // itself, and a report once a second. Any of them returns false when
    // the loop is to stop.
    loop {
        if !t.realtime && !t.serve() {
            return;
        }
        let Some(wake) = t.wait() else { return };
        if wake.tick_due {
            t.period.lateness_us.push(wake.late_ns as f64 * 1e-3);
            if t.drive.status == Status::Running && !t.tick() {
                return;
            }
        }
        if !t.report() {
            return;
        }
    }
}

/// The tick loop's state: the simulator, its pacing, and what it counts.
struct Ticker {
    sim: Simulator,
    /// The instruments between the simulator and the node.
    rig: Rig,
    nc: NodeConfig,
    io: TickerIo,
    drive: Drive,
    /// Paced against the wall clock (not lockstep, not as fast as possible).
    realtime: bool,
    pacer: Option<Pacer>,
    /// The tick thread runs at SCHED_FIFO (raised for the solve and the
    /// sleep, lowered while it takes from channels).
    fifo: bool,
    /// Whether the torque source reads the commands (the watchdog's concern).
    uses_command: bool,
    /// Output sends wait for room (lockstep, as fast as possible) instead
    /// of dropping.
    blocking: bool,
    /// The small-strain bound on the rod's midspan deflection, m.
    limit: f64,
    warned_deflection: bool,
    /// The links' yield check.
    strength: Strength,
    /// The state last published (the one the trip's notice repeats, and
    /// what the reports describe).
    last_good: State,
    watchdog: bool,
    /// Ticks due so far (real time).
    k: u64,
    period: Period,
    overruns: u64,
    dropped: u64,
}

/// How a wait for the tick ended.
struct Wake {
    /// A tick is to run (in lockstep, false when the wait only timed out,
    /// which gives diagnostics a chance to go out).
    tick_due: bool,
    /// How late the tick started against its deadline, ns.
    late_ns: i128,
}

impl Ticker {
    /// Set-up: pacing, priority and the statistics' room.
    fn new(sim: Simulator, rig: &RigConfig, nc: NodeConfig, io: TickerIo) -> Self {
        let period = 1.0 / nc.publish_rate;
        let realtime = nc.real_time_factor > 0.0 && !nc.lockstep;
        let pacer = realtime.then(|| {
            Pacer::with_phase(
                Duration::from_secs_f64(period / nc.real_time_factor),
                Duration::from_secs_f64(nc.busy_wait_us * 1e-6),
                (nc.tick_phase_us >= 0.0).then(|| Duration::from_secs_f64(nc.tick_phase_us * 1e-6)),
            )
        });
        let fifo = realtime
            && match raise_priority() {
                Ok(()) => {
                    log::info!("tick thread runs at SCHED_FIFO priority 50");
                    true
                }
                Err(r) => {
                    log::info!(
                        "tick thread at normal priority (SCHED_FIFO not permitted: error {r})"
                    );
                    false
                }
            };
        let capacity = (nc.publish_rate * nc.real_time_factor.max(1.0) * 2.0) as usize + 16;
        let mut sim = sim;
        let limit = sim.config().deflection_limit();
        // Every step is held within the rig's speed limit and, where the
        // plant must not leave its model, the small-strain bound.
        sim.set_envelope(Envelope {
            max_speed: nc.max_speed,
            max_deflection: match nc.validity {
                Validity::Trip => limit,
                Validity::Warn => f64::INFINITY,
            },
        });
        // The rig measures once per control period of simulated time.
        let tick = nc.steps_per_tick() as f64 * sim.dt();
        log::info!(
            "rig: seed {}{}",
            rig.seed,
            if rig.is_ideal() {
                ", every instrument ideal"
            } else {
                ""
            }
        );
        Ticker {
            rig: Rig::new(rig, &sim, tick),
            strength: Strength::new(sim.config(), sim.node_info()),
            last_good: sim.state().clone(),
            uses_command: sim.config().torque.source.uses_command(),
            limit,
            blocking: nc.lockstep || nc.real_time_factor == 0.0,
            sim,
            nc,
            io,
            drive: Drive::default(),
            realtime,
            pacer,
            fifo,
            warned_deflection: false,
            watchdog: false,
            k: 0,
            period: Period::new(capacity),
            overruns: 0,
            dropped: 0,
        }
    }

    /// The control requests waiting: false when the loop is to stop.
    fn serve(&mut self) -> bool {
        let io = &mut self.io;
        let go_on = self.drive.serve(
            &io.control,
            &mut io.poll,
            &io.commands,
            &mut self.sim,
            &mut self.rig,
        );
        // After a reset the simulator's state is the initial one (its step
        // count back to 0); every other state was kept by `tick`.
        if self.sim.state().step != self.last_good.step && self.drive.status != Status::Tripped {
            self.last_good.clone_from(self.sim.state());
        }
        go_on
    }

    /// Hands `out` to the DDS side: false when no one is left to take it.
    /// In real time a full channel drops it (counted): the tick never waits.
    fn send(&mut self, out: Output) -> bool {
        if self.blocking {
            self.io.output.blocking_send(out).is_ok()
        } else {
            match self.io.output.try_send(out) {
                Ok(()) => true,
                Err(tokio::sync::mpsc::error::TrySendError::Full(_)) => {
                    self.dropped += 1;
                    true
                }
                Err(_) => false,
            }
        }
    }

    /// Waits for the tick: a deadline, a lockstep command, or nothing (as
    /// fast as possible), and takes the command of the tick. `None` when
    /// the loop is to stop.
    fn wait(&mut self) -> Option<Wake> {
        if self.nc.lockstep {
            return match self.io.lockstep.recv_timeout(Duration::from_millis(20)) {
                Ok(c) => {
                    self.drive.command = c;
                    self.drive.last_command_time = Some(self.sim.state().time);
                    Some(Wake {
                        tick_due: true,
                        late_ns: 0,
                    })
                }
                Err(RecvTimeoutError::Timeout) => Some(Wake {
                    tick_due: false,
                    late_ns: 0,
                }),
                Err(RecvTimeoutError::Disconnected) => None,
            };
        }
        self.k += 1;
        let mut late_ns = 0;
        if let Some(p) = &self.pacer {
            late_ns = p.wait(self.k);
            if late_ns > p.period_ns() {
                self.overruns += 1;
            }
        }
        // Woken at SCHED_FIFO; what follows takes from channels that the
        // node's normal threads fill, so at normal priority
        // (pacer::lower_priority says why).
        if self.fifo {
            let _ = lower_priority();
        }
        if self.realtime && !self.serve() {
            return None;
        }
        if let Some(poll) = &mut self.io.poll {
            poll();
        }
        if let Some(c) = self.io.commands.take() {
            self.drive.command = c;
            self.drive.last_command_time = Some(self.sim.state().time);
        }
        if self.fifo {
            if let Err(r) = raise_priority() {
                self.fifo = false;
                log::warn!(
                    "tick thread left at normal priority (SCHED_FIFO refused again: error {r})"
                );
            }
        }
        Some(Wake {
            tick_due: true,
            late_ns,
        })
    }

    /// One control period: the watchdog, the solve, the checks of the
    /// state, and the snapshot out. False when no one takes snapshots. A
    /// tick whose solve fails or whose state fails a check publishes
    /// nothing of its own: it trips ([`Ticker::trip`]).
    fn tick(&mut self) -> bool {
        let nc = &self.nc;
        // Watchdog on simulated time.
        let now = self.sim.state().time;
        self.watchdog = self.uses_command
            && self
                .drive
                .last_command_time
                .is_none_or(|t| now - t > nc.command_timeout);
        let applied = if self.watchdog {
            0.0
        } else {
            self.drive.command
        };
        let t0 = Instant::now();
        let solved = self
            .rig
            .advance(&mut self.sim, nc.steps_per_tick(), applied)
            .map(|_| ());
        let dt_solve = t0.elapsed().as_secs_f64() * 1e6;
        self.period.solve_sum += dt_solve;
        self.period.solve_max = self.period.solve_max.max(dt_solve);
        self.period.ticks += 1;
        let faults = self.fault_events();
        if let Err(e) = solved {
            return self.trip(self.reason(&e), faults);
        }
        let state = self.sim.state();
        let strength = self.strength.peak(state);
        if let Some(why) = self.check(state, &strength) {
            return self.trip(why, faults);
        }
        let state = self.sim.state();
        self.period.strain(strength);
        let defl = state.mid_defl.abs();
        if defl > self.limit {
            self.period.large_deflection = true;
            if !self.warned_deflection {
                self.warned_deflection = true;
                log::warn!(
                    "rod midspan deflection {:.3} mm at t = {:.6} s exceeds {:.3} mm (1 % of the rod), the small-strain range of the model",
                    defl * 1e3,
                    state.time,
                    self.limit * 1e3
                );
            }
        }
        self.last_good.clone_from(state);
        let measurement = *self.rig.measure(state);
        let events = !faults.is_empty();
        let snap = Snapshot {
            state: state.clone(),
            status: self.drive.status,
            message: self.drive.message.clone(),
            produced: Instant::now(),
            strength,
            notice: false,
            measurement,
            faults,
        };
        // A fault's start or end goes to /diagnostics at once.
        self.send(Output::Tick(Box::new(snap))) && (!events || self.report_now())
    }

    /// The rig faults that started or ended at this tick's start, logged
    /// and kept for the period's report (no allocation when there are none).
    fn fault_events(&mut self) -> Vec<FaultEvent> {
        let events = self.rig.events().to_vec();
        for e in &events {
            let what = format!(
                "rig fault {} ({}) {} at t = {:.6} s",
                e.fault.name(),
                match e.origin {
                    Origin::Schedule => "scheduled",
                    Origin::Injected => "injected",
                },
                match (e.started, e.cleared) {
                    (true, _) => "started",
                    (false, true) => "cleared",
                    (false, false) => "ended",
                },
                e.time
            );
            log::warn!("{what}");
            self.period.fault_events.push(what);
        }
        events
    }

    /// Why a solve failed, in the node's words.
    fn reason(&self, e: &StepError) -> String {
        match *e {
            StepError::OutOfRange {
                time,
                quantity: Quantity::CrankSpeed,
                value,
                bound,
            } => format!(
                "overspeed: |crank speed| {:.1} rad/s > max_speed {bound} rad/s at t = {time:.6} s",
                value.abs()
            ),
            StepError::OutOfRange {
                time,
                quantity: Quantity::MidDeflection,
                value,
                bound,
            } => format!(
                "the rod left the model: midspan deflection {:.3} mm > {:.3} mm (1 % of the rod, the small-strain bound; node.validity: trip) at t = {time:.6} s",
                value.abs() * 1e3,
                bound * 1e3
            ),
            _ => format!("solver error: {}", crate::error_chain(e)),
        }
    }

    /// What a solved state fails of the checks before it may go out:
    /// every value finite, and the links short of their yield strain.
    fn check(&self, state: &State, strength: &StrainPeak) -> Option<String> {
        if !state.is_finite() {
            return Some(format!(
                "solver error: the state at t = {:.6} s is not finite",
                state.time
            ));
        }
        if strength.yields() {
            let cfg = self.sim.config();
            let (name, link) = match strength.link {
                crate::fem::mesh::Link::Crank => ("crank", &cfg.crank),
                crate::fem::mesh::Link::Rod => ("rod", &cfg.rod),
            };
            return Some(format!(
                "the {name} would yield: outer-fibre strain {:.0} µε at {:.3} m from its first node reaches the yield strain {:.0} µε ({name}.yield_strength {} MPa) at t = {:.6} s",
                strength.strain * 1e6,
                strength.s,
                strength.yield_strain * 1e6,
                link.yield_strength * 1e-6,
                state.time
            ));
        }
        None
    }

    /// Trips: the last good state goes out again on mechanism_state with
    /// the trip's status and reason, and /diagnostics reports at once.
    fn trip(&mut self, why: String, faults: Vec<FaultEvent>) -> bool {
        log::error!("simulation tripped: {why}; call ~/reset");
        self.drive.status = Status::Tripped;
        self.drive.message = why;
        let snap = Snapshot {
            state: self.last_good.clone(),
            status: Status::Tripped,
            message: self.drive.message.clone(),
            produced: Instant::now(),
            strength: self.strength.peak(&self.last_good),
            notice: true,
            measurement: *self.rig.measurement(),
            faults,
        };
        self.send(Output::Tick(Box::new(snap))) && self.report_now()
    }

    /// The period's report, once a second: false when no one takes it.
    fn report(&mut self) -> bool {
        self.report_at(false)
    }

    /// The period's report now, whatever its length.
    fn report_now(&mut self) -> bool {
        self.report_at(true)
    }

    fn report_at(&mut self, now: bool) -> bool {
        let h = Health {
            rig: &self.rig,
            overruns: self.overruns,
            watchdog: self.watchdog,
            commanded: self.drive.last_command_time.is_some(),
            status: self.drive.status,
            message: &self.drive.message,
            dropped: self.dropped,
        };
        match self.period.report(&self.last_good, h, now) {
            Some(d) => self.send(Output::Diag(Box::new(d))),
            None => true,
        }
    }
}

/// What the tick loop drives the simulation with.
#[derive(Debug, Default)]
struct Drive {
    /// Whether the simulation advances.
    status: Status,
    /// Why, when tripped.
    message: String,
    /// The torque command held.
    command: f64,
    /// Simulation time of the last command since start or reset.
    last_command_time: Option<f64>,
}

impl Drive {
    /// Serves the control requests waiting in `rx`: false when the loop is
    /// to stop (a shutdown, or no one left to ask). A reset also drops the
    /// commands that came before it (`poll` takes them into `commands`).
    fn serve(
        &mut self,
        rx: &Receiver<Control>,
        poll: &mut Option<Poll>,
        commands: &Commands,
        sim: &mut Simulator,
        rig: &mut Rig,
    ) -> bool {
        loop {
            match rx.try_recv() {
                Ok(Control::Shutdown) => return false,
                Ok(Control::Reset(reply)) => {
                    let r = sim.reset().map_err(|e| crate::error_chain(&e));
                    if r.is_ok() {
                        rig.reset(sim.state());
                        self.status = Status::Running;
                        self.message.clear();
                        self.last_command_time = None;
                        self.command = 0.0;
                        // Commands sent before the reset do not outlive it.
                        if let Some(poll) = poll {
                            poll();
                        }
                        let _ = commands.take();
                        log::info!("reset to the initial state");
                    }
                    let _ = reply.send(r);
                }
                Ok(Control::Inject(fault, reply)) => {
                    let r = rig.inject(fault).map_err(|e| e.to_string());
                    if r.is_ok() {
                        log::info!("rig fault {} injected, from the next tick", fault.name());
                    }
                    let _ = reply.send(r);
                }
                Ok(Control::ClearFaults(channel, reply)) => {
                    rig.clear(channel);
                    let _ = reply.send(Ok(()));
                }
                Ok(Control::Pause(p, reply)) => {
                    let r = match (p, self.status) {
                        (_, Status::Tripped) => {
                            Err("the simulation is tripped; call ~/reset".to_string())
                        }
                        (true, _) => {
                            self.status = Status::Paused;
                            Ok(())
                        }
                        (false, _) => {
                            self.status = Status::Running;
                            Ok(())
                        }
                    };
                    let _ = reply.send(r);
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => return false,
            }
        }
        true
    }
}

/// Timing statistics of the current diagnostics period.
struct Period {
    start: Instant,
    ticks: u64,
    sim_start: f64,
    lateness_us: Vec<f64>,
    solve_sum: f64,
    solve_max: f64,
    large_deflection: bool,
    strain_peak: Option<StrainPeak>,
    fault_events: Vec<String>,
}

/// What the loop knows beyond timing, for a report.
struct Health<'a> {
    rig: &'a Rig,
    overruns: u64,
    watchdog: bool,
    commanded: bool,
    status: Status,
    message: &'a str,
    dropped: u64,
}

impl Period {
    fn new(capacity: usize) -> Self {
        Period {
            start: Instant::now(),
            ticks: 0,
            sim_start: 0.0,
            lateness_us: Vec::with_capacity(capacity),
            solve_sum: 0.0,
            solve_max: 0.0,
            large_deflection: false,
            strain_peak: None,
            fault_events: Vec::new(),
        }
    }

    /// Keeps the period's strain peak nearest its yield.
    fn strain(&mut self, p: StrainPeak) {
        let ratio = |q: &StrainPeak| q.strain / q.yield_strain;
        if self.strain_peak.is_none_or(|w| ratio(&p) > ratio(&w)) {
            self.strain_peak = Some(p);
        }
    }

    /// After a second of wall time (or `now`): the period's report, and a
    /// new period.
    fn report(&mut self, state: &State, h: Health, now: bool) -> Option<Diag> {
        let wall = self.start.elapsed().as_secs_f64();
        if wall < 1.0 && !now {
            return None;
        }
        let l = &mut self.lateness_us;
        l.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            if l.is_empty() {
                0.0
            } else {
                percentile(l, p)
            }
        };
        let ticks = self.ticks;
        let d = Diag {
            ticks,
            wall,
            sim: state.time - self.sim_start,
            lateness_us: (pct(50.0), pct(99.0), l.last().copied().unwrap_or(0.0)),
            overruns: h.overruns,
            solve_us: (
                if ticks > 0 {
                    self.solve_sum / ticks as f64
                } else {
                    0.0
                },
                self.solve_max,
            ),
            watchdog: h.watchdog,
            large_deflection: self.large_deflection,
            commanded: h.commanded,
            status: h.status,
            message: h.message.to_string(),
            dropped_outputs: h.dropped,
            sim_time: state.time,
            omega: state.omega,
            mid_defl: state.mid_defl,
            strain_peak: self.strain_peak.take(),
            faults_active: h.rig.active().map(|(f, _)| f.name()).collect(),
            fault_events: std::mem::take(&mut self.fault_events),
        };
        l.clear();
        self.solve_sum = 0.0;
        self.solve_max = 0.0;
        self.large_deflection = false;
        self.ticks = 0;
        self.sim_start = state.time;
        self.start = Instant::now();
        Some(d)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    use std::sync::Arc;

    use super::*;
    use crate::model::config::ModelConfig;
    use crate::ros::pacer::{allowed_cpus, pin_to};
    use crate::ros::params::RawNode;

    /// Yields the poll below gives up after: far more than a normal thread
    /// needs to finish, far fewer than the ~10⁶ a second a real-time
    /// thread spins through while it starves one.
    const YIELD_CAP: u64 = 20_000_000;

    /// The tick thread at SCHED_FIFO, its poll waiting on a normal thread
    /// that it preempted on its own CPU (as RustDDS's take waits on
    /// RustDDS's event loop, pacer::lower_priority): the normal thread
    /// runs at the poll's first yields. At real-time priority it could not
    /// run until the kernel's real-time throttling let it, ~950 ms later,
    /// a million yields or more.
    #[test]
    fn poll_does_not_starve_a_normal_thread_on_its_cpu() {
        if !std::thread::spawn(|| raise_priority().is_ok())
            .join()
            .unwrap()
        {
            eprintln!(
                "SCHED_FIFO is not permitted here, so no inversion can occur; nothing to check"
            );
            return;
        }
        let cpu = *allowed_cpus().last().unwrap();
        let most = std::thread::spawn(move || {
            // This thread and every thread it starts share one CPU.
            pin_to(&[cpu]).unwrap();
            let progress = Arc::new(AtomicU64::new(0));
            let stop = Arc::new(AtomicBool::new(false));
            // Always runnable, at normal priority: every tick preempts it.
            let busy = {
                let (progress, stop) = (progress.clone(), stop.clone());
                std::thread::spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        progress.fetch_add(1, Ordering::Relaxed);
                    }
                })
            };
            // Each poll waits until the busy thread has moved on, counting
            // its yields; the most of any tick is kept.
            let most = Arc::new(AtomicU64::new(0));
            let polls = Arc::new(AtomicU64::new(0));
            let poll: Poll = {
                let (progress, most, polls) = (progress.clone(), most.clone(), polls.clone());
                Box::new(move || {
                    let p0 = progress.load(Ordering::Relaxed);
                    let mut yields = 0;
                    while progress.load(Ordering::Relaxed) == p0 && yields < YIELD_CAP {
                        std::thread::yield_now();
                        yields += 1;
                    }
                    most.fetch_max(yields, Ordering::Relaxed);
                    polls.fetch_add(1, Ordering::Relaxed);
                })
            };
            let (out_tx, mut out_rx) = tokio::sync::mpsc::channel(64);
            let (control_tx, control_rx) = std::sync::mpsc::channel();
            let (_lockstep_tx, lockstep_rx) = std::sync::mpsc::channel();
            let io = TickerIo {
                commands: Arc::new(Commands::default()),
                poll: Some(poll),
                lockstep: lockstep_rx,
                control: control_rx,
                output: out_tx,
            };
            let sim = Simulator::new(&ModelConfig::paper_max_stiffness()).unwrap();
            let nc = NodeConfig::new(RawNode::default(), sim.config().dt).unwrap();
            let ticker = std::thread::spawn(move || run(sim, &RigConfig::default(), nc, io));
            // Twenty ticks, each one a preemption of the busy thread.
            let mut ticks = 0;
            while ticks < 20 {
                match out_rx.blocking_recv() {
                    Some(Output::Tick(_)) => ticks += 1,
                    Some(Output::Diag(_)) => {}
                    None => panic!("the tick loop stopped after {ticks} ticks"),
                }
            }
            control_tx.send(Control::Shutdown).unwrap();
            ticker.join().unwrap();
            stop.store(true, Ordering::Relaxed);
            busy.join().unwrap();
            assert!(polls.load(Ordering::Relaxed) >= 20);
            most.load(Ordering::Relaxed)
        })
        .join()
        .unwrap();
        assert!(
            most < 1000,
            "a poll yielded {most} times before the normal thread on its CPU ran"
        );
    }
}
