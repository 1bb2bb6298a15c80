//! The daemon: tokio tasks around the pure controller.
//!
//! - [`vehicle`]: the vehicle loop's core (state in, link guard, actuator controls out), no I/O,
//!   no clock.
//! - [`flight`]: what the core flies (controller choice, trim, setpoint program by sim time).
//! - [`gcs`]: the ground-station protocol (heartbeat, telemetry, parameters, commands), sans-I/O.
//! - [`Daemon`]: the vehicle link on a UDP socket and the ground stations on theirs, in one task.
//!   [`Daemon::run`] waits for the next wake-up and dispatches it to one handler:
//!   `on_vehicle` (a datagram on the vehicle port), `on_gcs` (a datagram from a ground station),
//!   `on_link_timeout` (no state from the locked simulator for the link timeout),
//!   `on_telemetry` (ground-station telemetry due) and `on_flush` (SIGHUP: tlog to disk). The
//!   vehicle link is the hot path: no channel hop, no allocation per datagram — receive, decode,
//!   step, answer, then log.
//!
//! Per vehicle datagram, in order: decode every frame (HIL_STATE_QUATERNION, and the
//! simulator's CFBS_SIM_TRUTH when present); if it held a state, drop it unless it comes from the
//! locked simulator peer ([`vehicle::PeerLock`]: the first sender, or `--vehicle-peer`; another
//! sender takes over only after the locked one has been silent for the link timeout); take the
//! setpoint (the scenario's at the state's sim time, when flying one), run
//! [`VehicleCore::on_state`] (the guard, then the controller), send the answer to the sender;
//! only then record the latency, write the packets to the tlog, send the warnings
//! [`vehicle::Notices`] chose and tell the observer.
//!
//! The link timeout is wall-clock, but it changes nothing in the core's time base: the core
//! judges gaps by sim time, so a lockstep flight whose datagrams are lost resumes exactly where
//! it was (resends are answered as repeats).

pub mod flight;
pub mod gcs;
pub mod vehicle;

use std::future::Future;
use std::net::SocketAddr;
use std::pin::Pin;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use sim_bridge::hil;
use sim_bridge::scenario::Scenario;
use sim_bridge::wire::dialect::{MavHeader, MavMessage, MavSeverity, CFBS_SIM_TRUTH_DATA, HIL_STATE_QUATERNION_DATA};
use sim_bridge::wire::{decode_frames, encode, encode_signed, CodecStats, Frame, SigningData, MAX_FRAME_LEN};
use tokio::net::UdpSocket;
use tokio::sync::Notify;
use tracing::{info, warn};

use crate::link::signing::{check_signature, Signature};
use crate::link::{GcsLink, TlogWriter};
use flight::setpoint_at;
use gcs::{Gcs, Outgoing};
use vehicle::{CoreStats, Event, Notices, PeerLock, VehicleCore, Warning};

/// Settings of the vehicle link.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// No state from the locked simulator for this long (wall clock): the link is lost, another
    /// sender may take over. The core's time base is not touched (sim time decides resets).
    pub link_timeout: Duration,
    /// Setpoints by sim time from this scenario's program (otherwise the core's setpoint holds).
    pub program: Option<Scenario>,
    /// Our MAVLink system id.
    pub system_id: u8,
    /// Our MAVLink component id.
    pub component_id: u8,
    /// Answer only this simulator address (`--vehicle-peer`); `None`: lock to the first sender.
    pub peer: Option<SocketAddr>,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            link_timeout: Duration::from_millis(200),
            program: None,
            system_id: 1,
            component_id: 1,
            peer: None,
        }
    }
}

/// Told about every control step (after its answer left).
pub trait StepObserver {
    /// `truth` is the simulator's truth message of the same datagram, if it sent one.
    fn on_step(&mut self, truth: Option<&CFBS_SIM_TRUTH_DATA>, core: &VehicleCore);
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl StepObserver for NoObserver {
    fn on_step(&mut self, _: Option<&CFBS_SIM_TRUTH_DATA>, _: &VehicleCore) {}
}

/// Time from a state datagram's arrival to its answer leaving, 1 µs bins.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    bins: Box<[u32]>,
    overflow: u64,
    count: u64,
    max_us: u64,
}

impl LatencyHistogram {
    /// Bins up to this many µs; slower answers count as overflow (and in the max).
    pub const RANGE_US: usize = 20_000;

    /// An empty histogram (allocates its bins once).
    pub fn new() -> Self {
        LatencyHistogram { bins: vec![0; Self::RANGE_US].into_boxed_slice(), overflow: 0, count: 0, max_us: 0 }
    }

    /// Adds one sample.
    pub fn record(&mut self, d: Duration) {
        let us = d.as_micros().min(u128::from(u64::MAX)) as u64;
        match self.bins.get_mut(us as usize) {
            Some(b) => *b = b.saturating_add(1),
            None => self.overflow += 1,
        }
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (0..1) in µs (bin upper edge); NaN when empty.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (us, n) in self.bins.iter().enumerate() {
            seen += u64::from(*n);
            if seen >= rank {
                return (us + 1) as f64;
            }
        }
        self.max_us as f64
    }

    /// Slowest sample, µs.
    pub fn max_us(&self) -> u64 {
        self.max_us
    }
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Counters of a vehicle link.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LinkStats {
    /// The core's counters (guard counters, link losses and foreign senders included).
    pub core: CoreStats,
    /// Datagrams received on the vehicle port.
    pub datagrams: u64,
    /// HIL_STATE_QUATERNION received from the locked simulator.
    pub states: u64,
    /// Answers sent.
    pub answers: u64,
    /// Receive or send errors (the loop carried on).
    pub socket_errors: u64,
    /// tlog records written.
    pub tlog_records: u64,
    /// Ground-station datagrams dropped by the per-source rate limit.
    pub gcs_rate_limited: u64,
    /// Signed ground-station frames refused (bad signature, replay, or a timestamp more than a
    /// minute ahead of our clock).
    pub gcs_bad_signatures: u64,
    /// Arrival → answer, p50, µs.
    pub latency_us_p50: f64,
    /// Arrival → answer, p99, µs.
    pub latency_us_p99: f64,
    /// Arrival → answer, max, µs.
    pub latency_us_max: u64,
    /// Decoder counters.
    #[serde(skip)]
    pub codec: CodecStats,
}

/// Why the vehicle link stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The tlog could not be finished.
    #[error(transparent)]
    Tlog(#[from] crate::link::TlogError),
}

fn unix_us() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0)
}

/// Serves the vehicle link on `socket` until `shutdown` resolves, without ground stations: a
/// [`Daemon`] with a tlog and an observer.
pub async fn run_vehicle_link(
    socket: &UdpSocket,
    core: &mut VehicleCore,
    config: &LinkConfig,
    tlog: Option<&mut TlogWriter>,
    observer: &mut dyn StepObserver,
    shutdown: impl Future<Output = ()>,
) -> Result<LinkStats, LinkError> {
    let mut d = Daemon::new(socket, core, config).with_observer(observer);
    if let Some(t) = tlog {
        d = d.with_tlog(t);
    }
    d.run(shutdown).await
}

/// The ground-station side of a [`Daemon`]: the sockets, the protocol service and the signing
/// state (with a key, outgoing frames are signed and incoming signatures checked).
pub struct GroundStations<'a> {
    /// The endpoints and their peers.
    pub link: &'a mut GcsLink,
    /// The protocol service.
    pub service: &'a mut Gcs,
    /// MAVLink 2 signing, if a key is configured.
    pub signing: Option<SigningData>,
}

impl std::fmt::Debug for GroundStations<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GroundStations")
            .field("link", &self.link)
            .field("service", &self.service)
            .field("signing", &self.signing.is_some())
            .finish()
    }
}

enum Wake {
    Shutdown,
    Vehicle(std::io::Result<(usize, SocketAddr)>),
    Gcs(usize, std::io::Result<(usize, SocketAddr)>),
    LinkTimeout,
    Telemetry,
    Flush,
}

/// The vehicle side: socket, buffers, the locked peer and the link watch.
struct VehicleSide<'a> {
    socket: &'a UdpSocket,
    rx: [u8; 2048],
    /// Where the accepted frames of the current datagram lie (offset, length), for the tlog;
    /// reused, so no allocation per datagram.
    frames: Vec<(usize, usize)>,
    tx: [u8; MAX_FRAME_LEN],
    sequence: u8,
    peer: PeerLock,
    /// Arrival of the last state from the locked peer.
    last_state: Option<Instant>,
    alive: bool,
}

struct GcsSide<'a> {
    stations: GroundStations<'a>,
    rx: [u8; 2048],
    sequence: u8,
}

/// The tlog, if any; after the first write error it stops (the flight goes on).
struct Tlog<'a> {
    writer: Option<&'a mut TlogWriter>,
    failed: bool,
}

impl Tlog<'_> {
    /// The wall clock for a record (µs since the Unix epoch); 0 without a tlog, nothing to stamp
    /// (the clock is not read on the hot path for nothing).
    fn now_us(&self) -> u64 {
        if self.writer.is_some() {
            unix_us()
        } else {
            0
        }
    }

    fn record(&mut self, unix_us: u64, packet: &[u8]) {
        let Some(t) = self.writer.as_deref_mut() else { return };
        if let Err(e) = t.record(unix_us, packet) {
            if !self.failed {
                warn!("{e}: the telemetry log stops here, the flight goes on");
            }
            self.failed = true;
        }
    }

    /// Writes each accepted frame of `datagram` (given as offset, length) as its own record;
    /// garbage is not logged.
    fn frames(&mut self, unix_us: u64, datagram: &[u8], frames: &[(usize, usize)]) {
        for &(at, len) in frames {
            self.record(unix_us, &datagram[at..at + len]);
        }
    }
}

/// The daemon (see the module docs): build it with [`Daemon::new`] and the `with_*` methods,
/// then [`Daemon::run`] it.
pub struct Daemon<'a> {
    vehicle: VehicleSide<'a>,
    core: &'a mut VehicleCore,
    config: &'a LinkConfig,
    gcs: Option<GcsSide<'a>>,
    tlog: Tlog<'a>,
    observer: Option<&'a mut dyn StepObserver>,
    flush: Option<&'a Notify>,
    notices: Notices,
    latency: LatencyHistogram,
    stats: LinkStats,
    /// The link-timeout timer, armed once and re-armed when it fires early (a state moved the
    /// deadline): no timer registration per datagram. Made in the runtime, at the first wait.
    link_timer: Option<Pin<Box<tokio::time::Sleep>>>,
}

impl std::fmt::Debug for Daemon<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Daemon").field("config", &self.config).field("stats", &self.stats).finish_non_exhaustive()
    }
}

impl<'a> Daemon<'a> {
    /// A daemon answering states on `socket` with `core`.
    pub fn new(socket: &'a UdpSocket, core: &'a mut VehicleCore, config: &'a LinkConfig) -> Self {
        Daemon {
            vehicle: VehicleSide {
                socket,
                rx: [0; 2048],
                frames: Vec::with_capacity(16),
                tx: [0; MAX_FRAME_LEN],
                sequence: 0,
                peer: config.peer.map_or_else(PeerLock::first_sender, PeerLock::pinned),
                last_state: None,
                alive: false,
            },
            core,
            config,
            gcs: None,
            tlog: Tlog { writer: None, failed: false },
            observer: None,
            flush: None,
            notices: Notices::default(),
            latency: LatencyHistogram::new(),
            stats: LinkStats::default(),
            link_timer: None,
        }
    }

    /// Serves ground stations too (between states).
    pub fn with_ground_stations(mut self, stations: GroundStations<'a>) -> Self {
        self.gcs = Some(GcsSide { stations, rx: [0; 2048], sequence: 0 });
        self
    }

    /// Writes every packet in and out to `tlog` (flushed and synced at the end).
    pub fn with_tlog(mut self, tlog: &'a mut TlogWriter) -> Self {
        self.tlog.writer = Some(tlog);
        self
    }

    /// Tells `observer` about every control step.
    pub fn with_observer(mut self, observer: &'a mut dyn StepObserver) -> Self {
        self.observer = Some(observer);
        self
    }

    /// Flushes and syncs the tlog each time `flush` is notified (SIGHUP), flying on.
    pub fn with_flush_requests(mut self, flush: &'a Notify) -> Self {
        self.flush = Some(flush);
        self
    }

    /// Runs until `shutdown` resolves; then the tlog is flushed and synced. Bad datagrams and
    /// socket errors are counted and skipped.
    pub async fn run(mut self, shutdown: impl Future<Output = ()>) -> Result<LinkStats, LinkError> {
        tokio::pin!(shutdown);
        loop {
            match self.next(shutdown.as_mut()).await {
                Wake::Shutdown => break,
                Wake::Vehicle(Ok((n, from))) => self.on_vehicle(n, from).await,
                Wake::Vehicle(Err(e)) => self.on_vehicle_error(&e),
                Wake::Gcs(i, r) => self.on_gcs(i, r).await,
                Wake::LinkTimeout => self.on_link_timeout().await,
                Wake::Telemetry => self.on_telemetry().await,
                Wake::Flush => self.on_flush(),
            }
        }
        self.finish()
    }

    async fn next(&mut self, shutdown: std::pin::Pin<&mut impl Future<Output = ()>>) -> Wake {
        let timeout = self.config.link_timeout;
        let v = &mut self.vehicle;
        let link_deadline = v.last_state.map_or_else(Instant::now, |t| t + timeout);
        let alive = v.alive;
        let (socket, rx) = (v.socket, &mut v.rx);
        let telemetry_due = self.gcs.as_ref().and_then(|g| g.stations.service.next_due());
        let gcs = self.gcs.as_mut().map(|g| (&*g.stations.link, &mut g.rx));
        let flush = self.flush;
        let timer = self.link_timer.get_or_insert_with(|| Box::pin(tokio::time::sleep_until(link_deadline.into())));
        let mut shutdown = shutdown;
        let mut gcs = gcs;
        loop {
            let gcs = gcs.as_mut().map(|(link, buf)| (&**link, &mut **buf));
            tokio::select! {
                biased;
                () = shutdown.as_mut() => return Wake::Shutdown,
                r = socket.recv_from(rx) => return Wake::Vehicle(r),
                (i, r) = async {
                    match gcs {
                        Some((link, buf)) => link.recv(buf).await,
                        None => std::future::pending().await,
                    }
                } => return Wake::Gcs(i, r),
                () = timer.as_mut(), if alive => {
                    // the timer may be older than the last state: the deadline is the real one
                    if Instant::now() >= link_deadline {
                        return Wake::LinkTimeout;
                    }
                    timer.as_mut().reset(link_deadline.into());
                }
                () = async {
                    match telemetry_due {
                        Some(t) => tokio::time::sleep_until(t.into()).await,
                        None => std::future::pending().await,
                    }
                } => return Wake::Telemetry,
                () = async {
                    match flush {
                        Some(n) => n.notified().await,
                        None => std::future::pending().await,
                    }
                } => return Wake::Flush,
            }
        }
    }

    fn on_vehicle_error(&mut self, e: &std::io::Error) {
        // ICMP port-unreachable from a simulator that went away shows up here on Linux.
        self.stats.socket_errors += 1;
        if self.stats.socket_errors.is_power_of_two() {
            warn!("vehicle socket receive on {}: {e} ({} errors)", self.local_addr(), self.stats.socket_errors);
        }
    }

    fn local_addr(&self) -> String {
        self.vehicle.socket.local_addr().map_or_else(|_| "?".into(), |a| a.to_string())
    }

    /// A datagram on the vehicle port (the hot path).
    async fn on_vehicle(&mut self, len: usize, from: SocketAddr) {
        let arrived = Instant::now();
        self.stats.datagrams += 1;
        let v = &mut self.vehicle;
        let datagram = &v.rx[..len];
        let mut state: Option<HIL_STATE_QUATERNION_DATA> = None;
        let mut truth: Option<CFBS_SIM_TRUTH_DATA> = None;
        v.frames.clear();
        let frames = &mut v.frames;
        decode_frames(
            datagram,
            &mut |f| {
                let raw = f.raw();
                frames.push((raw.as_ptr() as usize - datagram.as_ptr() as usize, raw.len()));
                if let Frame::Message { msg, .. } = f {
                    match msg {
                        MavMessage::HIL_STATE_QUATERNION(s) => state = Some(s),
                        MavMessage::CFBS_SIM_TRUTH(t) => truth = Some(t),
                        _ => {}
                    }
                }
            },
            &mut self.stats.codec,
        );
        let wall_us = self.tlog.now_us();
        let locked = v.peer.peer();
        let admitted = match &state {
            Some(_) => v.peer.admit(from),
            None => locked.is_none_or(|p| p == from),
        };
        if !admitted {
            self.core.note_foreign();
            let n = self.core.stats().foreign;
            if n.is_power_of_two() {
                warn!("vehicle port: datagram from {from} ignored, locked to {locked:?} ({n} so far)");
            }
            self.tlog.frames(wall_us, &v.rx[..len], &v.frames);
            if let Some(w) = self.notices.foreign(from, locked) {
                self.tell(&[w]).await;
            }
            return;
        }
        let Some(state) = state else {
            self.tlog.frames(wall_us, &v.rx[..len], &v.frames);
            return;
        };
        self.stats.states += 1;
        let mut news: Option<String> = None;
        if !v.alive {
            news = Some(if v.last_state.is_some() {
                format!("vehicle link back from {from}")
            } else {
                format!("vehicle link up from {from}")
            });
            v.alive = true;
            self.notices.rearm();
        }
        v.last_state = Some(arrived);
        if let Some(p) = &self.config.program {
            self.core.set_setpoint(setpoint_at(p, state.time_usec));
        }
        // No truth message (a simulator other than ours): PX4 SITL runs lockstep.
        let lockstep = truth.as_ref().is_none_or(|t| t.lockstep != 0);
        let (answer, event) = self.core.on_state(&state, lockstep);
        let mut sent = 0;
        if let Some(answer) = answer {
            // sim-bridge in lockstep sends its next frame only after this answer, as one
            // datagram: what is queued behind a fresh state is a resend or a stray, so the read
            // that would find the queue empty is skipped (a PX4 simulator, without the truth
            // message, may send several datagrams a frame: read until empty).
            let fresh = !matches!(event, Event::Repeated | Event::Stale { .. });
            if fresh && truth.as_ref().is_some_and(|t| t.lockstep != 0) {
                hil::assume_drained(v.socket);
            }
            let header = MavHeader {
                system_id: u32::from(self.config.system_id),
                component_id: self.config.component_id,
                sequence: v.sequence,
            };
            v.sequence = v.sequence.wrapping_add(1);
            sent = encode(&header, &MavMessage::HIL_ACTUATOR_CONTROLS(answer), &mut v.tx);
            match v.socket.send_to(&v.tx[..sent], from).await {
                Ok(_) => self.stats.answers += 1,
                Err(e) => {
                    self.stats.socket_errors += 1;
                    warn!("vehicle socket send to {from}: {e}");
                }
            }
            self.latency.record(arrived.elapsed());
        }

        // Everything below runs after the answer left.
        log_event(&event, state.time_usec, self.core.stats());
        self.tlog.frames(wall_us, &v.rx[..len], &v.frames);
        if sent > 0 {
            let t = self.tlog.now_us();
            self.tlog.record(t, &v.tx[..sent]);
        }
        if let Some(text) = &news {
            info!("{text}");
            if let Some(g) = self.gcs.as_mut() {
                g.stations.service.set_link_alive(true);
            }
        }
        let mut warnings = [None, None];
        for (slot, w) in warnings.iter_mut().zip(self.notices.after_step(&event, self.core.clamped())) {
            *slot = Some(w);
        }
        let [a, b] = warnings;
        if a.is_some() || news.is_some() {
            let list: Vec<Warning> = a.into_iter().chain(b).collect();
            self.tell(&list).await;
        }
        if !matches!(event, Event::Stale { .. } | Event::Repeated) {
            if let Some(o) = self.observer.as_deref_mut() {
                o.on_step(truth.as_ref(), self.core);
            }
        }
    }

    /// Logs `warnings` and queues them as STATUSTEXT to the ground stations (then sends).
    async fn tell(&mut self, warnings: &[Warning]) {
        for w in warnings {
            warn!("{}", w.text);
        }
        if let Some(g) = self.gcs.as_mut() {
            for w in warnings {
                g.stations.service.statustext(w.severity, &w.text);
            }
            flush_gcs(g, None, &mut self.tlog).await;
        }
    }

    /// A datagram from a ground station (or an error receiving one).
    async fn on_gcs(&mut self, socket: usize, r: std::io::Result<(usize, SocketAddr)>) {
        let Some(g) = self.gcs.as_mut() else { return };
        match r {
            Ok((n, from)) => {
                let now = Instant::now();
                if !g.stations.link.allow(socket, from, now) {
                    self.stats.gcs_rate_limited += 1;
                    return;
                }
                let datagram = &g.rx[..n];
                let bad = handle_gcs(&mut g.stations, socket, datagram, from, now, self.core, &mut self.tlog);
                self.stats.gcs_bad_signatures += bad;
                flush_gcs(g, Some((socket, from)), &mut self.tlog).await;
            }
            Err(_) => self.stats.socket_errors += 1,
        }
    }

    /// No state from the locked simulator for the link timeout.
    async fn on_link_timeout(&mut self) {
        self.vehicle.alive = false;
        self.vehicle.peer.release();
        self.core.link_lost();
        let text = format!("vehicle link lost: no state for {} ms", self.config.link_timeout.as_millis());
        warn!("{text} on {}", self.local_addr());
        if let Some(g) = self.gcs.as_mut() {
            g.stations.service.set_link_alive(false);
            g.stations.service.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, &text);
            flush_gcs(g, None, &mut self.tlog).await;
        }
    }

    /// Ground-station telemetry is due.
    async fn on_telemetry(&mut self) {
        if let Some(g) = self.gcs.as_mut() {
            let now = Instant::now();
            g.stations.link.expire(now);
            g.stations.service.due(now, self.core);
            flush_gcs(g, None, &mut self.tlog).await;
        }
    }

    /// SIGHUP: the tlog to disk, flying on.
    fn on_flush(&mut self) {
        if let Some(t) = self.tlog.writer.as_deref_mut() {
            match t.finish() {
                Ok(()) => info!("tlog {} flushed ({} records), flying on", t.path().display(), t.records()),
                Err(e) => warn!("{e}"),
            }
        }
    }

    fn finish(mut self) -> Result<LinkStats, LinkError> {
        let mut stats = std::mem::take(&mut self.stats);
        stats.core = *self.core.stats();
        stats.latency_us_p50 = self.latency.quantile_us(0.5);
        stats.latency_us_p99 = self.latency.quantile_us(0.99);
        stats.latency_us_max = self.latency.max_us();
        if let Some(t) = self.tlog.writer {
            t.finish()?;
            stats.tlog_records = t.records();
        }
        Ok(stats)
    }
}

/// Logs what the guard did with a state (rarely: at power-of-two counts).
fn log_event(event: &Event, time_usec: u64, n: &CoreStats) {
    match event {
        Event::Stepped | Event::Repeated => {}
        Event::Stale { behind_s } => {
            if n.stale.is_power_of_two() {
                warn!("late vehicle state dropped ({behind_s:.3} s behind, at {time_usec} µs; {} so far)", n.stale);
            }
        }
        Event::TimeReset { dt_s } => {
            warn!("vehicle time jumped {dt_s:.3} s at {time_usec} µs: filters reset, adaptation paused");
        }
        Event::Held(why) | Event::Trimmed(why) => {
            let refused = n.bad_states + n.implausible;
            if refused.is_power_of_two() {
                let what = if matches!(event, Event::Held(_)) { "last command held" } else { "trim sent" };
                warn!("vehicle state refused at {time_usec} µs ({why}): {what}; {refused} refused so far");
            }
        }
    }
}

/// Handles one datagram from a ground station: every frame is logged; signed frames are
/// checked when signing is on (a timestamp more than a minute ahead of our clock is refused and
/// never adopted); messages go to the service. The sender becomes a peer only after a frame with
/// a valid CRC (and, with signing on, a valid signature — or, with unsigned reads allowed, as an
/// untrusted peer that can never push a signed one out of the table). Returns the number of
/// refused signatures.
fn handle_gcs(
    g: &mut GroundStations<'_>,
    socket: usize,
    datagram: &[u8],
    from: SocketAddr,
    now: Instant,
    core: &mut VehicleCore,
    tlog: &mut Tlog<'_>,
) -> u64 {
    let wall_us = unix_us();
    let mut codec = CodecStats::default();
    let service = &mut *g.service;
    let signing = g.signing.as_ref();
    let allow_unsigned = service.allows_unsigned_reads();
    let (mut admit, mut trusted, mut bad) = (false, false, 0u64);
    decode_frames(
        datagram,
        &mut |f| {
            let raw = f.raw();
            tlog.record(wall_us, raw);
            let crc_ok = !matches!(f, Frame::Unknown { .. });
            let signed = match signing {
                Some(s) => match check_signature(raw, s, wall_us) {
                    Signature::Valid => true,
                    Signature::Unsigned => false,
                    Signature::Refused(_) => {
                        bad += 1;
                        false
                    }
                },
                None => false,
            };
            if crc_ok && (signing.is_none() || signed || allow_unsigned) {
                admit = true;
                trusted |= signed || signing.is_none();
            }
            match f {
                Frame::Message { header, msg, .. } => service.handle(now, &header, &msg, signed, core),
                Frame::UnsupportedCommand { header, command, target_system, target_component, .. } => {
                    service.unsupported_command(command, target_system, target_component, &header, signed)
                }
                Frame::Invalid { header, raw, .. } => service.handle_undecodable(&header, raw, signed, core),
                Frame::Unknown { .. } => {}
            }
        },
        &mut codec,
    );
    if admit {
        g.link.seen(socket, from, now, trusted);
    }
    bad
}

/// Sends everything the service queued (signed if signing is on) to every ground station; with
/// `reply_to` (the socket and sender of the datagram just handled), addressed replies
/// (COMMAND_ACK, MISSION_*, FILE_TRANSFER_PROTOCOL, TIMESYNC: messages with a target system) only
/// to that sender, as MAVLink routing does, so other ground stations do not take them for theirs.
async fn flush_gcs(g: &mut GcsSide<'_>, reply_to: Option<(usize, SocketAddr)>, tlog: &mut Tlog<'_>) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let s = &mut g.stations;
    let (system_id, component_id) = s.service.identity();
    let queued: Vec<Outgoing> = s.service.drain().collect();
    for out in queued {
        let header = MavHeader { system_id: u32::from(system_id), component_id, sequence: g.sequence };
        g.sequence = g.sequence.wrapping_add(1);
        let n = match &out {
            Outgoing::Msg(m) => match &s.signing {
                Some(k) => encode_signed(&header, m, k, &mut buf),
                None => encode(&header, m, &mut buf),
            },
            Outgoing::UnsupportedAck { command, target_system, target_component } => gcs::unsupported_ack_frame(
                &header,
                *command,
                *target_system,
                *target_component,
                s.signing.as_ref(),
                &mut buf,
            ),
        };
        let addressed = match &out {
            Outgoing::Msg(m) => mavlink_core::Message::target_system_id(m).is_some_and(|s| s != 0),
            Outgoing::UnsupportedAck { .. } => true,
        };
        match reply_to {
            Some((socket, to)) if addressed => s.link.send_to(socket, to, &buf[..n]).await,
            _ => s.link.broadcast(&buf[..n]).await,
        }
        tlog.record(unix_us(), &buf[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_quantiles_come_from_the_bins() {
        let mut h = LatencyHistogram::new();
        assert!(h.quantile_us(0.5).is_nan());
        for us in 1..=100u64 {
            h.record(Duration::from_micros(us));
        }
        h.record(Duration::from_millis(50));
        assert_eq!(h.count(), 101);
        assert_eq!(h.quantile_us(0.5), 52.0);
        assert_eq!(h.quantile_us(0.99), 101.0);
        assert_eq!(h.max_us(), 50_000);
    }
}
