//! The simulator's HIL endpoint over UDP, PX4 SITL style: the simulator sends the vehicle
//! state, the controller (cfbs) answers HIL_ACTUATOR_CONTROLS.
//!
//! # Frames
//! Frame k, at sim time t_k, is ONE datagram to [`HilConfig::target`] holding, in order:
//! HIL_STATE_QUATERNION and HIL_SENSOR of the observation the last [`Simulator::step`] returned
//! (the delayed state; at the first frame [`Simulator::observe`]), then CFBS_SIM_TRUTH (the
//! truth now, the derivatives of the sent state, the lockstep flag), and, on the first frame and
//! then once per second of wall time, a HEARTBEAT. Every message is stamped `time_usec` =
//! [`sim_time_usec`]`(t_k)`, the frame time (not the delayed state's time: the truth message
//! carries that as `state_time_usec`). Sequence numbers increase by one per MAVLink frame; a
//! resend repeats the same bytes.
//!
//! # Pacing
//! - [`Pacing::Lockstep`]: after sending frame k the endpoint waits for HIL_ACTUATOR_CONTROLS
//!   whose `time_usec` equals frame k's; others are counted stale and ignored, non-finite
//!   controls are counted refused. Without an answer for [`HilConfig::resend_after`] the same
//!   datagram goes out again (a lost datagram cannot deadlock the pair). The answer flies frame
//!   k; then frame k + 1 goes out. Two runs with the same answers give bit-identical states.
//! - [`Pacing::Realtime`]: frame k goes out at the absolute wall-clock deadline start + k·frame
//!   (no `tokio::time::interval`: a wake-up thread, see `ticker`, wakes the endpoint ~0.5 ms
//!   early; it flies the frame with the latest valid command received (any `time_usec`) and
//!   spins to the deadline). Without a valid command for [`HilConfig::command_timeout`] it flies
//!   the trim command, counting one [`HilStats::trim_fallbacks`] per episode and logging a
//!   warning. A host stall is caught up by sending the overdue frames at once (no frame is
//!   skipped; the lateness shows it).
//!
//! # Robustness
//! Undecodable datagrams are counted in [`HilStats::codec`], never fatal. Socket errors on send
//! and the transient ones on receive (ICMP port unreachable → `ConnectionRefused` on a connected
//! socket when nobody listens, resets, unreachable networks) are counted in
//! [`HilStats::socket_errors`] and logged; lockstep keeps resending. Commands are accepted from
//! any source address.
//!
//! # A controller that moves
//! [`run_named`] is given the controller's host name as well (`--cfbs cfbs:14560` in a container
//! network): while no command has come for [`RENAME_AFTER`] (a restarted container usually
//! comes back on a new address), the name is looked up again, at most once per
//! [`RENAME_AFTER`] and on a helper thread so pacing is not disturbed, and frames go to the
//! new address from then on ([`HilStats::retargets`] counts the moves).

mod lateness;
mod ticker;

use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use serde::Serialize;
use tokio::io::Interest;
use tokio::net::UdpSocket;
use tokio::sync::Notify;

use crate::sim::{Command, Observation, Simulator};
use crate::wire::dialect::{
    MavAutopilot, MavHeader, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA,
};
use crate::wire::{
    decode_datagram, encode, hil_state_and_sensor, sim_time_usec, sim_truth, surfaces_from_actuator_controls,
    CodecStats, GeoOrigin, MAX_FRAME_LEN, SURFACE_SCALE_RAD,
};
use lateness::Lateness;
use ticker::Ticker;

/// How frames are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Pacing {
    /// The next frame only after the answer to this one (deterministic, as fast as possible).
    Lockstep,
    /// Frames on the wall clock; the latest command is held.
    Realtime,
}

/// Settings of [`run`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HilConfig {
    /// Where the frames go (the controller's vehicle port).
    pub target: SocketAddr,
    /// Lockstep or real time.
    pub pacing: Pacing,
    /// Stop after flying this many frames; `None`: until `shutdown`.
    pub frames: Option<u64>,
    /// Lockstep: resend the frame after this long without its answer.
    pub resend_after: Duration,
    /// Real time: fly the trim after this long without a valid command.
    pub command_timeout: Duration,
    /// Geodetic position of the NED origin.
    pub origin: GeoOrigin,
    /// Full scale [aileron, elevator, rudder], rad, of the controls (±1): the wire's
    /// [`SURFACE_SCALE_RAD`] unless a controller on the other end uses another. Deflections
    /// beyond the actuators' limits are clamped by the simulator, not by this scale.
    pub surface_scale: [f64; 3],
    /// MAVLink system id of the simulator.
    pub system_id: u8,
    /// MAVLink component id of the simulator.
    pub component_id: u8,
}

/// The simulator's default MAVLink system id.
pub const DEFAULT_SYSTEM_ID: u8 = 1;
/// The simulator's default MAVLink component id (MAV_COMP_ID_USER1: cfbs is component 1).
pub const DEFAULT_COMPONENT_ID: u8 = 25;

impl HilConfig {
    /// Defaults: until shutdown, resend after 100 ms, trim after 500 ms without commands, PX4's
    /// default home, the wire's surface scale (±1 = ±30°), system 1 / component 25.
    pub fn new(target: SocketAddr, pacing: Pacing) -> Self {
        HilConfig {
            target,
            pacing,
            frames: None,
            resend_after: Duration::from_millis(100),
            command_timeout: Duration::from_millis(500),
            origin: GeoOrigin::default(),
            surface_scale: SURFACE_SCALE_RAD,
            system_id: DEFAULT_SYSTEM_ID,
            component_id: DEFAULT_COMPONENT_ID,
        }
    }

    /// [`HilConfig::new`] for `sim` (the wire's surface scale does not depend on its actuators:
    /// their limits clamp the decoded deflections inside the simulator).
    pub fn for_sim(target: SocketAddr, pacing: Pacing, _sim: &Simulator) -> Self {
        Self::new(target, pacing)
    }

    fn validate(&self) -> Result<(), HilError> {
        if let Some((i, v)) = self.surface_scale.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v > 0.0)) {
            return Err(HilError::Config(format!("surface scale {i} is {v} rad; it must be finite and positive")));
        }
        if self.pacing == Pacing::Lockstep && self.resend_after.is_zero() {
            return Err(HilError::Config("resend_after must be positive".into()));
        }
        Ok(())
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HilStats {
    /// The pacing.
    pub pacing: Pacing,
    /// Frames flown (simulator steps).
    pub frames: u64,
    /// Frames sent (first transmissions; resends not included).
    pub sent: u64,
    /// Valid commands taken (lockstep: the answers flown; real time: every valid command).
    pub commands: u64,
    /// Lockstep: HIL_ACTUATOR_CONTROLS for another frame than the one awaited (ignored).
    pub stale_commands: u64,
    /// HIL_ACTUATOR_CONTROLS with non-finite controls (ignored).
    pub refused_commands: u64,
    /// Lockstep: frames sent again for want of an answer.
    pub resends: u64,
    /// Real time: episodes of flying the trim for want of commands.
    pub trim_fallbacks: u64,
    /// Send and transient receive errors (carried on).
    pub socket_errors: u64,
    /// Times the controller's host name moved to a new address ([`run_named`]).
    pub retargets: u64,
    /// HEARTBEAT frames sent.
    pub heartbeats: u64,
    /// Codec counters of everything received.
    #[serde(serialize_with = "codec_json")]
    pub codec: CodecStats,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// Real time: median send lateness (send instant − deadline), µs; NaN in lockstep.
    pub lateness_us_p50: f64,
    /// Real time: 99th percentile of the send lateness, µs; NaN in lockstep.
    pub lateness_us_p99: f64,
    /// Real time: largest send lateness, µs; NaN in lockstep.
    pub lateness_us_max: f64,
    /// Real time: the last frame's send lateness less the first's, µs (the frame clock's drift
    /// against the wall clock over the run; the deadlines are absolute); NaN in lockstep.
    pub drift_us: f64,
}

fn codec_json<S: serde::Serializer>(c: &CodecStats, s: S) -> Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct C {
        frames: u64,
        v1_frames: u64,
        signed_frames: u64,
        garbage_bytes: u64,
        bad_crc: u64,
        unknown_id: u64,
        unsupported_command: u64,
        invalid_payload: u64,
        truncated: u64,
        bad_flags: u64,
    }
    C {
        frames: c.frames,
        v1_frames: c.v1_frames,
        signed_frames: c.signed_frames,
        garbage_bytes: c.garbage_bytes,
        bad_crc: c.bad_crc,
        unknown_id: c.unknown_id,
        unsupported_command: c.unsupported_command,
        invalid_payload: c.invalid_payload,
        truncated: c.truncated,
        bad_flags: c.bad_flags,
    }
    .serialize(s)
}

impl HilStats {
    fn new(pacing: Pacing) -> Self {
        HilStats {
            pacing,
            frames: 0,
            sent: 0,
            commands: 0,
            stale_commands: 0,
            refused_commands: 0,
            resends: 0,
            trim_fallbacks: 0,
            socket_errors: 0,
            retargets: 0,
            heartbeats: 0,
            codec: CodecStats::default(),
            wall_s: 0.0,
            lateness_us_p50: f64::NAN,
            lateness_us_p99: f64::NAN,
            lateness_us_max: f64::NAN,
            drift_us: f64::NAN,
        }
    }
}

/// Why [`run`] stopped early.
#[derive(Debug, thiserror::Error)]
pub enum HilError {
    /// A bad setting.
    #[error("HIL endpoint: {0}")]
    Config(String),
    /// A socket error that is not transient (receiving).
    #[error("HIL endpoint socket: {0}")]
    Socket(#[source] io::Error),
}

/// Real time: the endpoint is woken this long before each deadline and spins the rest.
const WAKE_LEAD: Duration = Duration::from_micros(500);
/// Real time: the first frame's deadline is this long after the start (the ticker gets going).
const START_DELAY: Duration = Duration::from_millis(2);
/// Safety net if the ticker thread is late or gone (tokio's timer is ~1–2 ms coarse).
const TIMER_BACKSTOP: Duration = Duration::from_millis(3);
/// HEARTBEAT period, wall time.
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);
/// Room for the four frames of a datagram.
const TX_LEN: usize = 4 * MAX_FRAME_LEN;
/// The largest UDP payload.
const RX_LEN: usize = 65_536;

/// Flies `sim` over `socket`: frames to `config.target`, HIL_ACTUATOR_CONTROLS back, paced as
/// `config.pacing` says, until `config.frames` frames are flown or `shutdown` resolves (then
/// promptly). `trim` is the real-time fallback command. `on_frame(frames_flown, t_s)` is called
/// after every flown frame. The socket is the caller's (bind it, connect it if you want ICMP
/// errors reported).
pub async fn run(
    socket: &UdpSocket,
    sim: &mut Simulator,
    trim: Command,
    config: &HilConfig,
    shutdown: impl Future<Output = ()>,
    on_frame: &mut dyn FnMut(u64, f64),
) -> Result<HilStats, HilError> {
    run_inner(socket, sim, trim, config, None, shutdown, on_frame).await
}

/// [`run`], with the controller's address given as `host:port` too (`config.target` is its
/// first lookup): while the controller is silent the name is looked up again and the frames
/// follow it to a new address (see the module docs).
pub async fn run_named(
    socket: &UdpSocket,
    sim: &mut Simulator,
    trim: Command,
    config: &HilConfig,
    host_port: &str,
    shutdown: impl Future<Output = ()>,
    on_frame: &mut dyn FnMut(u64, f64),
) -> Result<HilStats, HilError> {
    run_inner(socket, sim, trim, config, Some(Rename::new(host_port)), shutdown, on_frame).await
}

async fn run_inner(
    socket: &UdpSocket,
    sim: &mut Simulator,
    trim: Command,
    config: &HilConfig,
    rename: Option<Rename>,
    shutdown: impl Future<Output = ()>,
    on_frame: &mut dyn FnMut(u64, f64),
) -> Result<HilStats, HilError> {
    config.validate()?;
    let shutdown = std::pin::pin!(shutdown);
    let mut ep = Endpoint {
        socket,
        config,
        target: config.target,
        rename,
        last_answer: Instant::now(),
        stats: HilStats::new(config.pacing),
        tx: Tx::new(config),
        rx: vec![0u8; RX_LEN],
        last_heartbeat: None,
        started: Instant::now(),
    };
    let result = match config.pacing {
        Pacing::Lockstep => ep.lockstep(sim, shutdown, on_frame).await,
        Pacing::Realtime => ep.realtime(sim, trim, shutdown, on_frame).await,
    };
    ep.stats.wall_s = ep.started.elapsed().as_secs_f64();
    result.map(|()| ep.stats)
}

/// The datagram under construction.
struct Tx {
    buf: [u8; TX_LEN],
    len: usize,
    sequence: u8,
    system_id: u8,
    component_id: u8,
}

impl Tx {
    fn new(config: &HilConfig) -> Self {
        Tx { buf: [0; TX_LEN], len: 0, sequence: 0, system_id: config.system_id, component_id: config.component_id }
    }

    fn push(&mut self, msg: &MavMessage) {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        let mut frame = [0u8; MAX_FRAME_LEN];
        let n = encode(&header, msg, &mut frame);
        if let Some(dst) = self.buf.get_mut(self.len..self.len + n) {
            dst.copy_from_slice(&frame[..n]);
            self.len += n;
            self.sequence = self.sequence.wrapping_add(1);
        }
    }

    fn bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GENERIC,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// What a received datagram held.
#[derive(Default)]
struct Received {
    /// Lockstep: the awaited answer; real time: the last valid command.
    command: Option<Command>,
}

fn transient(e: &io::Error) -> bool {
    use io::ErrorKind::*;
    matches!(
        e.kind(),
        ConnectionRefused | ConnectionReset | ConnectionAborted | HostUnreachable | NetworkUnreachable | Interrupted
    )
}

/// Tells tokio that `socket` has nothing to read, without the `recvfrom` that would find it
/// empty: the next receive waits for the next datagram's arrival instead of trying a read first.
///
/// tokio keeps a socket readable after a datagram until a read returns `WouldBlock` (epoll is
/// edge-triggered), so a lockstep pair spends one empty `recvfrom` per side and frame
/// (≈ 0.4–0.7 µs on this kind of machine). Call this only where causality says the queue holds
/// nothing that matters before the peer's next datagram: just before sending a message whose
/// reply is the next thing awaited (a lockstep frame, or the answer to a fresh lockstep state),
/// every datagram already queued predates it. Such leftovers (a duplicate answer to a resend, a
/// stray sender) are not lost: each later arrival re-arms readiness, and they are read first
/// (the queue is FIFO) and handled as before (stale, repeated, foreign), only later. Nothing
/// new can be missed: the reply that needs reading is caused by the send after the call, so its
/// arrival is a new epoll event.
pub fn assume_drained(socket: &UdpSocket) {
    let _ = socket.try_io(Interest::READABLE, || Err::<(), _>(io::ErrorKind::WouldBlock.into()));
}

/// Silence from the controller after which its host name is looked up again.
pub const RENAME_AFTER: Duration = Duration::from_secs(1);

/// Looks the controller's `host:port` up again on a helper thread while it is silent.
struct Rename {
    host_port: String,
    pending: Option<mpsc::Receiver<io::Result<Vec<SocketAddr>>>>,
    last_lookup: Option<Instant>,
}

impl Rename {
    fn new(host_port: &str) -> Self {
        Rename { host_port: host_port.to_string(), pending: None, last_lookup: None }
    }

    /// Starts a lookup when none is running and the last began [`RENAME_AFTER`] ago; returns
    /// the result of a finished one.
    fn poll(&mut self) -> Option<io::Result<Vec<SocketAddr>>> {
        if let Some(rx) = &self.pending {
            return match rx.try_recv() {
                Ok(r) => {
                    self.pending = None;
                    Some(r)
                }
                Err(mpsc::TryRecvError::Empty) => None,
                Err(mpsc::TryRecvError::Disconnected) => {
                    self.pending = None;
                    None
                }
            };
        }
        if self.last_lookup.is_none_or(|t| t.elapsed() >= RENAME_AFTER) {
            self.last_lookup = Some(Instant::now());
            let (tx, rx) = mpsc::channel();
            let host_port = self.host_port.clone();
            let spawned = std::thread::Builder::new().name("hil-lookup".into()).spawn(move || {
                use std::net::ToSocketAddrs;
                let _ = tx.send(host_port.to_socket_addrs().map(Iterator::collect));
            });
            if spawned.is_ok() {
                self.pending = Some(rx);
            }
        }
        None
    }
}

struct Endpoint<'a> {
    socket: &'a UdpSocket,
    config: &'a HilConfig,
    /// Where frames go now: `config.target`, or where the controller's name moved.
    target: SocketAddr,
    rename: Option<Rename>,
    /// The last valid command (or the start).
    last_answer: Instant,
    stats: HilStats,
    tx: Tx,
    rx: Vec<u8>,
    last_heartbeat: Option<Instant>,
    started: Instant,
}

impl Endpoint<'_> {
    /// Builds frame datagram: `sent` is the (delayed) state to send, `now` the truth.
    fn build(&mut self, sent: &Observation, now: &Observation) {
        let time_usec = sim_time_usec(now.t_s);
        let lockstep = self.config.pacing == Pacing::Lockstep;
        self.tx.len = 0;
        let (state, sensor) = hil_state_and_sensor(sent, time_usec, &self.config.origin);
        self.tx.push(&MavMessage::HIL_STATE_QUATERNION(state));
        self.tx.push(&MavMessage::HIL_SENSOR(sensor));
        self.tx.push(&MavMessage::CFBS_SIM_TRUTH(sim_truth(now, time_usec, sent, time_usec_of(sent), lockstep)));
        if self.last_heartbeat.is_none_or(|t| t.elapsed() >= HEARTBEAT_PERIOD) {
            self.tx.push(&heartbeat());
            self.last_heartbeat = Some(Instant::now());
            self.stats.heartbeats += 1;
        }
    }

    async fn send(&mut self) {
        if let Err(e) = self.socket.send_to(self.tx.bytes(), self.target).await {
            self.socket_error("send", &e);
        }
    }

    /// While the controller is silent, follows its host name to a new address.
    fn follow_rename(&mut self) {
        if self.last_answer.elapsed() < RENAME_AFTER {
            return;
        }
        let Some(rename) = self.rename.as_mut() else { return };
        match rename.poll() {
            Some(Ok(addrs)) => {
                // Keep the address family of the socket.
                let family = self.target.is_ipv4();
                if let Some(&addr) = addrs.iter().find(|a| a.is_ipv4() == family) {
                    if addr != self.target {
                        tracing::info!(host = %rename.host_port, from = %self.target, to = %addr, "controller moved: frames follow it");
                        self.target = addr;
                        self.stats.retargets += 1;
                    }
                }
            }
            Some(Err(e)) => tracing::debug!(host = %rename.host_port, error = %e, "controller lookup failed"),
            None => {}
        }
    }

    fn socket_error(&mut self, what: &str, e: &io::Error) {
        self.stats.socket_errors += 1;
        // 1st, 2nd, 4th, 8th, ...: a dead peer does not flood the log
        if self.stats.socket_errors.is_power_of_two() {
            tracing::warn!(target = %self.config.target, error = %e, count = self.stats.socket_errors, "HIL {what} error (carrying on)");
        }
    }

    /// Handles a receive result; `Err` only for a fatal socket error.
    fn on_recv(&mut self, r: io::Result<usize>, awaited: Option<u64>) -> Result<Received, HilError> {
        match r {
            Ok(n) => Ok(self.on_datagram(n, awaited)),
            Err(e) if transient(&e) => {
                self.socket_error("receive", &e);
                Ok(Received::default())
            }
            Err(e) => Err(HilError::Socket(e)),
        }
    }

    /// Decodes `self.rx[..n]`: lockstep (`awaited` = the frame's time) keeps the first valid
    /// answer for that frame, real time (`None`) the last valid command.
    fn on_datagram(&mut self, n: usize, awaited: Option<u64>) -> Received {
        let limits = self.config.surface_scale;
        let mut out = Received::default();
        let (mut commands, mut stale, mut refused) = (0u64, 0u64, 0u64);
        let mut take = |m: &HIL_ACTUATOR_CONTROLS_DATA| {
            if let Some(t) = awaited {
                if m.time_usec != t || out.command.is_some() {
                    stale += 1;
                    return;
                }
            }
            match surfaces_from_actuator_controls(m, limits) {
                Ok((surfaces, throttle)) => {
                    commands += 1;
                    out.command = Some(Command { throttle, surfaces });
                }
                Err(e) => {
                    refused += 1;
                    tracing::warn!(error = %e, time_usec = m.time_usec, "HIL_ACTUATOR_CONTROLS refused");
                }
            }
        };
        let buf = &self.rx[..n.min(RX_LEN)];
        decode_datagram(
            buf,
            &mut |_h, msg, _raw| {
                if let MavMessage::HIL_ACTUATOR_CONTROLS(m) = &msg {
                    take(m);
                }
            },
            &mut self.stats.codec,
        );
        self.stats.commands += commands;
        self.stats.stale_commands += stale;
        self.stats.refused_commands += refused;
        // any answer, stale or refused too, shows the controller is at this address
        if commands + stale + refused > 0 {
            self.last_answer = Instant::now();
        }
        out
    }

    async fn lockstep<S: Future<Output = ()>>(
        &mut self,
        sim: &mut Simulator,
        mut shutdown: std::pin::Pin<&mut S>,
        on_frame: &mut dyn FnMut(u64, f64),
    ) -> Result<(), HilError> {
        let mut seen = sim.observe();
        // One resend timer for the whole run, not one per frame (registering a timer costs about
        // as much as a frame's integration): it fires at or before the frame's resend instant,
        // which only moves later, and is re-armed to it.
        let resend = tokio::time::sleep(self.config.resend_after);
        tokio::pin!(resend);
        loop {
            if self.config.frames.is_some_and(|n| self.stats.frames >= n) {
                return Ok(());
            }
            let now = sim.truth();
            let t_us = sim_time_usec(now.t_s);
            self.build(&seen, &now);
            // what is queued now answers earlier frames: no empty read before the answer
            assume_drained(self.socket);
            self.send().await;
            self.stats.sent += 1;
            let mut resend_at = tokio::time::Instant::now() + self.config.resend_after;
            let command = loop {
                tokio::select! {
                    biased;
                    () = &mut shutdown => return Ok(()),
                    r = self.socket.recv_from(&mut self.rx) => {
                        if let Some(c) = self.on_recv(r.map(|(n, _)| n), Some(t_us))?.command {
                            break c;
                        }
                    }
                    () = resend.as_mut() => {
                        if tokio::time::Instant::now() >= resend_at {
                            self.follow_rename();
                            self.send().await;
                            self.stats.resends += 1;
                            tracing::debug!(time_usec = t_us, resends = self.stats.resends, "no answer: frame sent again");
                            resend_at = tokio::time::Instant::now() + self.config.resend_after;
                        }
                        resend.as_mut().reset(resend_at);
                    }
                }
            };
            seen = sim.step(&command);
            self.stats.frames += 1;
            on_frame(self.stats.frames, sim.time_s());
        }
    }

    async fn realtime<S: Future<Output = ()>>(
        &mut self,
        sim: &mut Simulator,
        trim: Command,
        mut shutdown: std::pin::Pin<&mut S>,
        on_frame: &mut dyn FnMut(u64, f64),
    ) -> Result<(), HilError> {
        let mut lateness = Lateness::new();
        let r = self.realtime_inner(sim, trim, shutdown.as_mut(), on_frame, &mut lateness).await;
        if lateness.count() > 0 {
            self.stats.lateness_us_p50 = lateness.quantile_us(0.5);
            self.stats.lateness_us_p99 = lateness.quantile_us(0.99);
            self.stats.lateness_us_max = lateness.max_us();
            self.stats.drift_us = lateness.drift_us();
        }
        r
    }

    async fn realtime_inner<S: Future<Output = ()>>(
        &mut self,
        sim: &mut Simulator,
        trim: Command,
        mut shutdown: std::pin::Pin<&mut S>,
        on_frame: &mut dyn FnMut(u64, f64),
        lateness: &mut Lateness,
    ) -> Result<(), HilError> {
        if self.config.frames == Some(0) {
            return Ok(());
        }
        let period = Duration::from_secs_f64(sim.config().frame_s);
        let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX);
        let start = Instant::now() + START_DELAY;
        let deadline = |k: u64| start + Duration::from_nanos(period_ns.saturating_mul(k));
        let notify = Arc::new(Notify::new());
        let ticker = Ticker::spawn(start, period, WAKE_LEAD, notify.clone());
        if let Err(e) = &ticker {
            tracing::warn!(error = %e, "no wake-up thread: real-time pacing falls back on tokio's coarse timer");
        }
        let mut seen = sim.observe();
        let mut command = trim;
        let mut last_valid = Instant::now();
        let mut on_trim = false;
        let mut k = 0u64;
        loop {
            let d = deadline(k);
            let wake = d.checked_sub(WAKE_LEAD).unwrap_or(d);
            // wait for the wake-up, taking commands as they come
            while Instant::now() < wake {
                tokio::select! {
                    biased;
                    () = &mut shutdown => return Ok(()),
                    r = self.socket.recv_from(&mut self.rx) => {
                        if let Some(c) = self.on_recv(r.map(|(n, _)| n), None)?.command {
                            command = c;
                            last_valid = Instant::now();
                        }
                    }
                    () = notify.notified() => {}
                    () = tokio::time::sleep_until((wake + TIMER_BACKSTOP).into()) => {}
                }
            }
            // whatever else has arrived
            loop {
                match self.socket.try_recv_from(&mut self.rx) {
                    Ok((n, _)) => {
                        if let Some(c) = self.on_datagram(n, None).command {
                            command = c;
                            last_valid = Instant::now();
                        }
                    }
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                    Err(e) => {
                        self.on_recv(Err(e), None)?;
                    }
                }
            }
            if k > 0 {
                // fly frame k − 1 → k
                let fresh = last_valid.elapsed() <= self.config.command_timeout;
                if fresh && on_trim {
                    on_trim = false;
                    tracing::info!("HIL commands again: trim fallback ended");
                } else if !fresh && !on_trim {
                    on_trim = true;
                    self.stats.trim_fallbacks += 1;
                    tracing::warn!(
                        timeout_ms = self.config.command_timeout.as_millis() as u64,
                        "no valid HIL_ACTUATOR_CONTROLS: flying the trim"
                    );
                }
                seen = sim.step(if on_trim { &trim } else { &command });
                self.stats.frames += 1;
                on_frame(self.stats.frames, sim.time_s());
                if self.config.frames.is_some_and(|n| self.stats.frames >= n) {
                    return Ok(());
                }
            }
            let now = sim.truth();
            self.build(&seen, &now);
            self.follow_rename();
            while Instant::now() < d {
                std::hint::spin_loop();
            }
            let at = Instant::now();
            self.send().await;
            lateness.record(at.saturating_duration_since(d).as_secs_f64() * 1e6);
            self.stats.sent += 1;
            k += 1;
        }
    }
}

fn time_usec_of(o: &Observation) -> u64 {
    sim_time_usec(o.t_s)
}
