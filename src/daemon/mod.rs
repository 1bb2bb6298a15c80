//! The daemon: tokio tasks around the pure controller.
//!
//! - [`vehicle`]: the vehicle loop's core (state in, actuator controls out), no I/O, no clock.
//! - [`gcs`]: the ground-station protocol (heartbeat, telemetry, parameters, commands), sans-I/O.
//! - [`run_daemon`]: the vehicle link on a UDP socket and the ground stations on theirs, in one
//!   task. The vehicle link is the hot path: no channel hop, no allocation per datagram —
//!   receive, decode, step, answer, then log. [`run_vehicle_link`] is the same without
//!   ground stations.
//!
//! Per datagram, in order: decode every frame (HIL_STATE_QUATERNION, and the simulator's
//! CFBS_SIM_TRUTH when present); if it held a state, take the setpoint (the scenario's at the
//! state's sim time, when flying one), run [`VehicleCore::on_state`], send the answer to the
//! sender; only then record the latency, write both packets to the tlog and tell the observer.

pub mod gcs;
pub mod vehicle;

use std::future::Future;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use sim_bridge::scenario::Scenario;
use std::net::SocketAddr;

use sim_bridge::wire::dialect::{MavHeader, MavMessage, MavSeverity, CFBS_SIM_TRUTH_DATA, HIL_STATE_QUATERNION_DATA};
use sim_bridge::wire::{
    decode_frames, encode, encode_signed, signature_valid, CodecStats, Frame, SigningData, MAX_FRAME_LEN,
};
use tokio::net::UdpSocket;
use tracing::{info, warn};

use crate::link::{GcsLink, TlogWriter};
use crate::scenario::runner::setpoint_at;
use gcs::{Gcs, Outgoing};
use vehicle::{CoreStats, Event, VehicleCore};

/// Settings of the vehicle link.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// No state for this long: the link is lost (filters reset on resume).
    pub link_timeout: Duration,
    /// Setpoints by sim time from this scenario's program (otherwise the core's setpoint holds).
    pub program: Option<Scenario>,
    /// Our MAVLink system id.
    pub system_id: u8,
    /// Our MAVLink component id.
    pub component_id: u8,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig { link_timeout: Duration::from_millis(200), program: None, system_id: 1, component_id: 1 }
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
    /// The core's counters.
    pub core: CoreStats,
    /// Datagrams received.
    pub datagrams: u64,
    /// HIL_STATE_QUATERNION received.
    pub states: u64,
    /// Answers sent.
    pub answers: u64,
    /// Times the link was declared lost.
    pub link_losses: u64,
    /// Receive or send errors (the loop carried on).
    pub socket_errors: u64,
    /// tlog records written.
    pub tlog_records: u64,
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

/// Serves the vehicle link on `socket` until `shutdown` resolves: every HIL_STATE_QUATERNION
/// is answered with HIL_ACTUATOR_CONTROLS to its sender (see the module docs). Bad datagrams
/// and socket errors are counted and skipped; the loop only ends on `shutdown`, after which
/// the tlog is flushed and synced. No ground stations: see [`run_daemon`].
pub async fn run_vehicle_link(
    socket: &UdpSocket,
    core: &mut VehicleCore,
    config: &LinkConfig,
    tlog: Option<&mut TlogWriter>,
    observer: &mut dyn StepObserver,
    shutdown: impl Future<Output = ()>,
) -> Result<LinkStats, LinkError> {
    run_daemon(socket, None, core, config, tlog, observer, shutdown).await
}

/// The ground-station side given to [`run_daemon`]: the sockets, the protocol service and the
/// signing state (with a key, outgoing frames are signed and incoming signatures checked).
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
}

/// [`run_vehicle_link`] plus ground stations, in one task: the vehicle link stays the hot path
/// (a state is answered as soon as it is read); ground-station messages, telemetry and
/// STATUSTEXT are handled between states.
pub async fn run_daemon(
    socket: &UdpSocket,
    mut gcs: Option<GroundStations<'_>>,
    core: &mut VehicleCore,
    config: &LinkConfig,
    mut tlog: Option<&mut TlogWriter>,
    observer: &mut dyn StepObserver,
    shutdown: impl Future<Output = ()>,
) -> Result<LinkStats, LinkError> {
    let mut stats = LinkStats::default();
    let mut latency = LatencyHistogram::new();
    let mut rx = [0u8; 2048];
    // Where the accepted frames of the current vehicle datagram lie (offset, length), for the
    // tlog; reused, so no allocation per datagram.
    let mut frames: Vec<(usize, usize)> = Vec::with_capacity(16);
    let mut gcs_rx = [0u8; 2048];
    let mut tx = [0u8; MAX_FRAME_LEN];
    let mut sequence: u8 = 0;
    let mut gcs_sequence: u8 = 0;
    let mut last_state: Option<Instant> = None;
    let mut link_alive = false;
    let mut was_clamped = false;
    let mut tlog_failed = false;
    tokio::pin!(shutdown);
    loop {
        let link_deadline = last_state.map_or_else(Instant::now, |t| t + config.link_timeout);
        let telemetry_due = gcs.as_ref().and_then(|g| g.service.next_due());
        let gcs_link = gcs.as_ref().map(|g| &*g.link);
        let wake = tokio::select! {
            biased;
            () = &mut shutdown => Wake::Shutdown,
            r = socket.recv_from(&mut rx) => Wake::Vehicle(r),
            (i, r) = async {
                match gcs_link {
                    Some(l) => l.recv(&mut gcs_rx).await,
                    None => std::future::pending().await,
                }
            } => Wake::Gcs(i, r),
            () = tokio::time::sleep_until(link_deadline.into()), if link_alive => Wake::LinkTimeout,
            () = async {
                match telemetry_due {
                    Some(t) => tokio::time::sleep_until(t.into()).await,
                    None => std::future::pending().await,
                }
            } => Wake::Telemetry,
        };
        let (len, from) = match wake {
            Wake::Shutdown => break,
            Wake::LinkTimeout => {
                link_alive = false;
                stats.link_losses += 1;
                core.link_lost();
                let text = format!("vehicle link lost: no state for {} ms", config.link_timeout.as_millis());
                warn!("{text}");
                if let Some(g) = gcs.as_mut() {
                    g.service.set_link_alive(false);
                    g.service.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, &text);
                    flush_gcs(g, None, &mut gcs_sequence, tlog.as_deref_mut(), &mut tlog_failed).await;
                }
                continue;
            }
            Wake::Telemetry => {
                if let Some(g) = gcs.as_mut() {
                    let now = Instant::now();
                    g.link.expire(now);
                    g.service.due(now, core);
                    flush_gcs(g, None, &mut gcs_sequence, tlog.as_deref_mut(), &mut tlog_failed).await;
                }
                continue;
            }
            Wake::Gcs(i, r) => {
                match r {
                    Ok((n, from)) => {
                        if let Some(g) = gcs.as_mut() {
                            handle_gcs(g, i, &gcs_rx[..n], from, core, tlog.as_deref_mut(), &mut tlog_failed);
                            let reply_to = Some((i, from));
                            flush_gcs(g, reply_to, &mut gcs_sequence, tlog.as_deref_mut(), &mut tlog_failed).await;
                        }
                    }
                    Err(_) => stats.socket_errors += 1,
                }
                continue;
            }
            Wake::Vehicle(Ok(r)) => r,
            Wake::Vehicle(Err(e)) => {
                // ICMP port-unreachable from a simulator that went away shows up here on Linux.
                stats.socket_errors += 1;
                if stats.socket_errors == 1 || stats.socket_errors % 1000 == 0 {
                    warn!("vehicle socket receive: {e} ({} errors)", stats.socket_errors);
                }
                continue;
            }
        };
        let arrived = Instant::now();
        stats.datagrams += 1;
        let datagram = &rx[..len];
        let mut state: Option<HIL_STATE_QUATERNION_DATA> = None;
        let mut truth: Option<CFBS_SIM_TRUTH_DATA> = None;
        frames.clear();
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
            &mut stats.codec,
        );
        let wall_us = unix_us();
        let Some(state) = state else {
            if let Some(t) = tlog.as_deref_mut() {
                log_frames(t, wall_us, datagram, &frames, &mut tlog_failed);
            }
            continue;
        };
        stats.states += 1;
        let mut news: Option<String> = None;
        if !link_alive {
            news = Some(if last_state.is_some() {
                format!("vehicle link back from {from}")
            } else {
                format!("vehicle link up from {from}")
            });
            link_alive = true;
        }
        last_state = Some(arrived);
        if let Some(p) = &config.program {
            core.set_setpoint(setpoint_at(p, state.time_usec));
        }
        // No truth message (a simulator other than ours): PX4 SITL runs lockstep.
        let lockstep = truth.as_ref().is_none_or(|t| t.lockstep != 0);
        let (answer, event) = core.on_state(&state, lockstep);
        let header = MavHeader { system_id: u32::from(config.system_id), component_id: config.component_id, sequence };
        sequence = sequence.wrapping_add(1);
        let n = encode(&header, &MavMessage::HIL_ACTUATOR_CONTROLS(answer), &mut tx);
        match socket.send_to(&tx[..n], from).await {
            Ok(_) => stats.answers += 1,
            Err(e) => {
                stats.socket_errors += 1;
                warn!("vehicle socket send to {from}: {e}");
            }
        }
        latency.record(arrived.elapsed());

        // Everything below runs after the answer left.
        let mut warning: Option<(MavSeverity, String)> = None;
        match event {
            Event::Stepped | Event::Repeated => {}
            Event::TimeReset { dt_s } => {
                let text = format!("vehicle time jumped {dt_s:.3} s: filters reset, adaptation paused");
                warn!("{text} (at {} µs)", state.time_usec);
                warning = Some((MavSeverity::MAV_SEVERITY_WARNING, text));
            }
            Event::BadState(e) => {
                let n = core.stats().bad_states;
                if n == 1 || n % 100 == 0 {
                    warn!("vehicle state refused ({n} so far), trim sent: {e}");
                    warning = Some((MavSeverity::MAV_SEVERITY_ERROR, format!("bad vehicle state ({n}): trim sent")));
                }
            }
        }
        let clamped = core.clamped();
        if clamped && !was_clamped {
            warn!("setpoint outside the envelope: clamped");
            warning = Some((MavSeverity::MAV_SEVERITY_WARNING, "setpoint outside the envelope: clamped".into()));
        }
        was_clamped = clamped;
        if let Some(t) = tlog.as_deref_mut() {
            log_frames(t, wall_us, datagram, &frames, &mut tlog_failed);
            record(t, unix_us(), &tx[..n], &mut tlog_failed);
        }
        if let Some(text) = &news {
            info!("{text}");
        }
        if let Some(g) = gcs.as_mut() {
            if news.is_some() {
                g.service.set_link_alive(true);
            }
            if let Some((sev, text)) = &warning {
                g.service.statustext(*sev, text);
            }
            if news.is_some() || warning.is_some() {
                flush_gcs(g, None, &mut gcs_sequence, tlog.as_deref_mut(), &mut tlog_failed).await;
            }
        }
        observer.on_step(truth.as_ref(), core);
    }
    stats.core = *core.stats();
    stats.latency_us_p50 = latency.quantile_us(0.5);
    stats.latency_us_p99 = latency.quantile_us(0.99);
    stats.latency_us_max = latency.max_us();
    if let Some(t) = tlog {
        t.finish()?;
        stats.tlog_records = t.records();
    }
    Ok(stats)
}

/// Handles one datagram from a ground station: every frame is logged; signed frames are
/// checked when signing is on; messages go to the service.
fn handle_gcs(
    g: &mut GroundStations<'_>,
    socket: usize,
    datagram: &[u8],
    from: SocketAddr,
    core: &mut VehicleCore,
    mut tlog: Option<&mut TlogWriter>,
    tlog_failed: &mut bool,
) {
    let now = Instant::now();
    g.link.seen(socket, from, now);
    let wall_us = unix_us();
    let mut codec = CodecStats::default();
    let service = &mut *g.service;
    let signing = g.signing.as_ref();
    decode_frames(
        datagram,
        &mut |f| {
            let raw = f.raw();
            if let Some(t) = tlog.as_deref_mut() {
                record(t, wall_us, raw, tlog_failed);
            }
            let signed = signing.is_some_and(|s| signature_valid(raw, s));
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
}

/// Sends everything the service queued (signed if signing is on) to every ground station; with
/// `reply_to` (the socket and sender of the datagram just handled), addressed replies
/// (COMMAND_ACK, MISSION_*, FILE_TRANSFER_PROTOCOL, TIMESYNC: messages with a target system) only
/// to that sender, as MAVLink routing does, so other ground stations do not take them for theirs.
async fn flush_gcs(
    g: &mut GroundStations<'_>,
    reply_to: Option<(usize, SocketAddr)>,
    sequence: &mut u8,
    mut tlog: Option<&mut TlogWriter>,
    tlog_failed: &mut bool,
) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let (system_id, component_id) = g.service.identity();
    let queued: Vec<Outgoing> = g.service.drain().collect();
    for out in queued {
        let header = MavHeader { system_id: u32::from(system_id), component_id, sequence: *sequence };
        *sequence = sequence.wrapping_add(1);
        let n = match &out {
            Outgoing::Msg(m) => match &g.signing {
                Some(s) => encode_signed(&header, m, s, &mut buf),
                None => encode(&header, m, &mut buf),
            },
            Outgoing::UnsupportedAck { command, target_system, target_component } => gcs::unsupported_ack_frame(
                &header,
                *command,
                *target_system,
                *target_component,
                g.signing.as_ref(),
                &mut buf,
            ),
        };
        let addressed = match &out {
            Outgoing::Msg(m) => mavlink_core::Message::target_system_id(m).is_some_and(|s| s != 0),
            Outgoing::UnsupportedAck { .. } => true,
        };
        match reply_to {
            Some((socket, to)) if addressed => g.link.send_to(socket, to, &buf[..n]).await,
            _ => g.link.broadcast(&buf[..n]).await,
        }
        if let Some(t) = tlog.as_deref_mut() {
            record(t, unix_us(), &buf[..n], tlog_failed);
        }
    }
}

fn record(t: &mut TlogWriter, unix_us: u64, packet: &[u8], failed: &mut bool) {
    if let Err(e) = t.record(unix_us, packet) {
        if !*failed {
            warn!("{e}: the telemetry log stops here, the flight goes on");
        }
        *failed = true;
    }
}

/// Writes each accepted frame of `datagram` (given as offset, length) as its own record; garbage
/// is not logged.
fn log_frames(t: &mut TlogWriter, unix_us: u64, datagram: &[u8], frames: &[(usize, usize)], failed: &mut bool) {
    for &(at, len) in frames {
        record(t, unix_us, &datagram[at..at + len], failed);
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
