//! `cfbs ping`: a one-shot ground-station probe of a running daemon, for container health
//! checks and scripts.
//!
//! It dials the daemon's udpin ground-station endpoint like a ground station does: a GCS
//! HEARTBEAT (system 255, component 190) first, so the daemon admits it as a peer, then
//! MAV_CMD_REQUEST_MESSAGE(HEARTBEAT) so the answer comes at once instead of at the next 1 Hz
//! tick; both are resent every 250 ms until the vehicle's HEARTBEAT (system 1, component 1)
//! arrives or the timeout passes. The daemon keeps such a peer for its udpin peer timeout
//! (10 s of silence) and then drops it.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use sim_bridge::wire::dialect::*;
use sim_bridge::wire::{decode_datagram, encode, encode_signed, CodecStats, SigningData, MAX_FRAME_LEN};
use tokio::net::UdpSocket;

/// What the daemon said.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingReply {
    /// Where the HEARTBEAT came from.
    pub from: SocketAddr,
    /// Its `system_status`: ACTIVE (engaged, vehicle link alive), STANDBY (disengaged),
    /// CRITICAL (engaged, vehicle link lost).
    pub system_status: MavState,
    /// `base_mode` has SAFETY_ARMED (the controller is engaged).
    pub armed: bool,
    /// From the first probe sent to the HEARTBEAT received.
    pub elapsed: Duration,
}

/// Why a ping failed.
#[derive(Debug, thiserror::Error)]
pub enum PingError {
    /// A socket error.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// Nothing came back.
    #[error("no HEARTBEAT from system 1 component 1 at {target} within {timeout_ms} ms")]
    Timeout {
        /// The address probed.
        target: SocketAddr,
        /// The timeout.
        timeout_ms: u128,
    },
}

/// The probing ground station's identity (MAVLink's conventional GCS ids).
const GCS_SYSTEM: u8 = 255;
const GCS_COMPONENT: u8 = 190;
const RESEND: Duration = Duration::from_millis(250);

/// The HEARTBEAT a ground station sends (MAV_TYPE_GCS, no autopilot, active).
pub fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Probes the daemon's ground-station endpoint at `target` until it answers with a HEARTBEAT
/// or `timeout` passes. With `signing`, the probes are signed (a daemon with a signing key
/// admits only signed peers).
pub async fn ping(
    target: SocketAddr,
    timeout: Duration,
    signing: Option<&SigningData>,
) -> Result<PingReply, PingError> {
    let bind: SocketAddr =
        if target.is_ipv6() { (std::net::Ipv6Addr::UNSPECIFIED, 0).into() } else { ([0, 0, 0, 0], 0).into() };
    let socket = UdpSocket::bind(bind).await?;
    let start = Instant::now();
    let deadline = start + timeout;
    let probes = [
        gcs_heartbeat(),
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: HEARTBEAT_DATA::ID as f32,
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    ];
    let mut sequence = 0u8;
    let mut tx = [0u8; MAX_FRAME_LEN];
    let mut rx = [0u8; 2048];
    let mut next_send = start;
    let mut stats = CodecStats::default();
    loop {
        let now = Instant::now();
        if now >= deadline {
            return Err(PingError::Timeout { target, timeout_ms: timeout.as_millis() });
        }
        if now >= next_send {
            for msg in &probes {
                let header = MavHeader { system_id: u32::from(GCS_SYSTEM), component_id: GCS_COMPONENT, sequence };
                sequence = sequence.wrapping_add(1);
                let n = match signing {
                    Some(s) => encode_signed(&header, msg, s, &mut tx),
                    None => encode(&header, msg, &mut tx),
                };
                // A refused send (the daemon's port not bound yet: ICMP unreachable) is retried.
                let _ = socket.send_to(&tx[..n], target).await;
            }
            next_send = now + RESEND;
        }
        let wait = next_send.min(deadline);
        let Ok(received) = tokio::time::timeout_at(wait.into(), socket.recv_from(&mut rx)).await else {
            continue;
        };
        let (len, from) = match received {
            Ok(r) => r,
            // ECONNREFUSED from an earlier send surfaces here on Linux: keep probing.
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
            Err(e) => return Err(e.into()),
        };
        let mut reply = None;
        decode_datagram(
            &rx[..len],
            &mut |header, msg, _| {
                if let MavMessage::HEARTBEAT(h) = msg {
                    if header.system_id == 1 && header.component_id == 1 && reply.is_none() {
                        reply = Some(PingReply {
                            from,
                            system_status: h.system_status,
                            armed: h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                            elapsed: start.elapsed(),
                        });
                    }
                }
            },
            &mut stats,
        );
        if let Some(r) = reply {
            return Ok(r);
        }
    }
}
