//! The ground-station port under hostile input, on real sockets on 127.0.0.1 (port 0): with
//! signing on, a keyless spray of 1-byte datagrams from 40 ports at ~1 kHz must not push a signed
//! ground station out (it keeps ≥ 90 % of its heartbeats), and a signer whose clock is a year
//! ahead must be refused without locking correctly clocked signers out.

use std::net::SocketAddr;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use cfbs::daemon::flight::{core_for, plant_for, Baseline, RunOptions};
use cfbs::daemon::gcs::{Gcs, GcsConfig};
use cfbs::daemon::{Daemon, GroundStations, LinkConfig, LinkStats};
use cfbs::link::{signing, EndpointSpec, GcsLink};
use cfbs::scenario::Scenario;
use mavlink_core::MAVLinkV2MessageRaw;
use sim_bridge::airframe::Airframe;
use sim_bridge::wire::dialect::*;
use sim_bridge::wire::{decode_frames, CodecStats, Frame};
use tokio::net::UdpSocket;
use tokio::sync::Notify;

const KEY: [u8; 32] = [7; 32];

/// Now in signing units (10 µs since 2015-01-01).
fn now_10us() -> u64 {
    let us = SystemTime::now().duration_since(UNIX_EPOCH).expect("clock").as_micros() as u64;
    (us - 1_420_070_400_000_000) / 10
}

/// A signed MAVLink 2 frame with the timestamp `ts` (10 µs units).
fn signed(system_id: u8, msg: &MavMessage, ts: u64) -> Vec<u8> {
    let header = MavHeader { system_id: u32::from(system_id), component_id: 190, sequence: 0 };
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header, msg);
    *raw.signature_link_id_mut() = 1;
    raw.signature_timestamp_bytes_mut().copy_from_slice(&ts.to_le_bytes()[..6]);
    let mut sig = [0u8; 6];
    raw.calculate_signature(&KEY, &mut sig);
    raw.signature_value_mut().copy_from_slice(&sig);
    raw.raw_bytes().to_vec()
}

fn heartbeat() -> MavMessage {
    cfbs::link::probe::gcs_heartbeat()
}

fn param_set(name: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// What the signed client saw.
#[derive(Debug, Default)]
struct Seen {
    heartbeats: u32,
    k1_a: Vec<f32>,
    k1_b: Vec<f32>,
}

fn note(datagram: &[u8], seen: &mut Seen) {
    decode_frames(
        datagram,
        &mut |f| {
            if let Frame::Message { header, msg, .. } = f {
                match msg {
                    MavMessage::HEARTBEAT(_) if header.component_id == 1 => seen.heartbeats += 1,
                    MavMessage::PARAM_VALUE(p) => match p.param_id.to_str() {
                        Ok("CFBS_K1_A") => seen.k1_a.push(p.param_value),
                        Ok("CFBS_K1_B") => seen.k1_b.push(p.param_value),
                        _ => {}
                    },
                    _ => {}
                }
            }
        },
        &mut CodecStats::default(),
    );
}

#[tokio::test(flavor = "current_thread")]
async fn a_keyless_spray_does_not_cut_a_signed_ground_station_and_a_future_clock_locks_nobody_out() {
    let scenario =
        Scenario::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/scenarios/paper.toml"))
            .expect("paper");
    let airframe = Airframe::f16();
    let (_, trim) = plant_for(&scenario, &airframe).expect("plant");
    let opts = RunOptions { settings: Default::default(), pid: Default::default(), baseline: Baseline::None };
    let mut core = core_for(&scenario, &airframe, &opts, trim).expect("core");
    let vehicle = UdpSocket::bind("127.0.0.1:0").await.expect("vehicle socket");
    let t0 = Instant::now();
    let mut link =
        GcsLink::bind(&[EndpointSpec::UdpIn("127.0.0.1:0".parse().expect("addr"))], t0).await.expect("gcs bind");
    let gcs_addr: SocketAddr = link.local_addrs()[0].1.as_ref().copied().expect("gcs addr");
    let mut service = Gcs::new(GcsConfig { signing: true, allow_unsigned_reads: false, ..GcsConfig::default() }, t0);
    let config = LinkConfig::default();
    let stop = Notify::new();
    let stations = GroundStations { link: &mut link, service: &mut service, signing: Some(signing::signing_data(KEY)) };
    let daemon = Daemon::new(&vehicle, &mut core, &config).with_ground_stations(stations).run(stop.notified());

    const WINDOW: Duration = Duration::from_secs(10);
    let spray = async {
        let mut sockets = Vec::new();
        for _ in 0..40 {
            sockets.push(UdpSocket::bind("127.0.0.1:0").await.expect("spray socket"));
        }
        let mut tick = tokio::time::interval(Duration::from_millis(1));
        let mut sent = 0u64;
        while t0.elapsed() < WINDOW + Duration::from_secs(1) {
            tick.tick().await;
            let _ = sockets[(sent % 40) as usize].send_to(&[0xFD], gcs_addr).await;
            sent += 1;
        }
        sent
    };
    let client = async {
        let sock = UdpSocket::bind("127.0.0.1:0").await.expect("client");
        let future = UdpSocket::bind("127.0.0.1:0").await.expect("future signer");
        let mut seen = Seen::default();
        let mut buf = [0u8; 2048];
        let mut next_hb = Instant::now();
        let (mut future_sent, mut fresh_sent) = (false, false);
        let mut n = 0u64;
        while t0.elapsed() < WINDOW + Duration::from_millis(500) {
            if Instant::now() >= next_hb {
                n += 1;
                let _ = sock.send_to(&signed(255, &heartbeat(), now_10us() + n), gcs_addr).await;
                next_hb += Duration::from_secs(1);
            }
            if !future_sent && t0.elapsed() > Duration::from_secs(3) {
                // a year ahead, correctly keyed: refused, never adopted
                let year = 365 * 86_400 * 100_000;
                let _ = future.send_to(&signed(200, &param_set("CFBS_K1_A", 11.0), now_10us() + year), gcs_addr).await;
                future_sent = true;
            }
            if !fresh_sent && t0.elapsed() > Duration::from_secs(5) {
                // a new, correctly clocked signed stream (system 254) must still be accepted
                let _ = sock.send_to(&signed(254, &param_set("CFBS_K1_B", 13.0), now_10us()), gcs_addr).await;
                fresh_sent = true;
            }
            if let Ok(Ok(k)) = tokio::time::timeout(Duration::from_millis(20), sock.recv(&mut buf)).await {
                note(&buf[..k], &mut seen);
            }
        }
        seen
    };
    let driver = async {
        let (sent, seen) = tokio::join!(spray, client);
        stop.notify_one();
        (sent, seen)
    };
    let (stats, (sent, seen)) = tokio::join!(daemon, driver);
    let stats: LinkStats = stats.expect("daemon");
    println!("spray {sent} datagrams; the signed client saw {seen:?}");
    println!(
        "daemon: {} rate-limited, {} bad signatures; {:?}",
        stats.gcs_rate_limited,
        stats.gcs_bad_signatures,
        service.stats()
    );
    assert!(sent > 9_000, "the spray ran at ~1 kHz: {sent}");
    // ~11 heartbeats at 1 Hz in the 10.5 s window
    assert!(seen.heartbeats >= 9, "the signed client kept {} heartbeats", seen.heartbeats);
    assert_eq!(link.peer_count(), 1, "only the signed client is a peer");
    assert!(stats.gcs_bad_signatures >= 1, "the future-clocked frame was refused");
    assert!(seen.k1_a.iter().all(|v| *v != 11.0), "the future-clocked write was not applied: {:?}", seen.k1_a);
    assert_eq!(seen.k1_b, [13.0], "a new correctly clocked signer is not locked out");
}
