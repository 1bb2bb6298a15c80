//! The vehicle answer latency while a ground station writes parameters into a 10 MB parameter
//! file during a lockstep flight (the issue's target: p99 ≤ 5 ms). Prints the figures:
//!
//! ```text
//! cargo run --release --example params_under_load
//! ```
//!
//! One process, one current-thread runtime: the daemon (vehicle link + a udpin ground-station
//! endpoint on 127.0.0.1), sim-bridge's HIL endpoint flying the paper scenario in lockstep, and
//! a client sending 25 PARAM_SETs (one every 10 ms; the flight is cut to 40 s of sim time so that
//! they all land during it). Saves go through the daemon's writer
//! thread; the vehicle loop only queues them.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use cfbs::daemon::flight::{core_for, plant_for, Baseline, RunOptions};
use cfbs::daemon::gcs::{Gcs, GcsConfig};
use cfbs::daemon::{Daemon, GroundStations, LinkConfig};
use cfbs::link::{EndpointSpec, GcsLink};
use cfbs::scenario::Scenario;
use sim_bridge::airframe::Airframe;
use sim_bridge::hil::{self, HilConfig, Pacing};
use sim_bridge::sim::Command;
use sim_bridge::wire::dialect::{MavHeader, MavMessage, MavParamType, PARAM_SET_DATA};
use sim_bridge::wire::{decode_frames, encode, CodecStats, Frame, MAX_FRAME_LEN};
use tokio::net::UdpSocket;
use tokio::sync::Notify;

const SETS: usize = 25;

fn main() -> anyhow::Result<()> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir()?;
    let params = dir.path().join("big.toml");
    let mut text = std::fs::read_to_string(root.join("params/default.toml"))?;
    let filler = "# padding: a parameter file with a long history of comments, 64 bytes...\n";
    while text.len() < 10_000_000 {
        text.push_str(filler);
    }
    std::fs::write(&params, &text)?;
    let size = text.len();
    drop(text);

    let mut scenario = Scenario::load(&root.join("params/scenarios/paper.toml"))?;
    scenario.duration_s = 40.0;
    let airframe = Airframe::f16();
    let (mut sim, trim) = plant_for(&scenario, &airframe)?;
    let opts = RunOptions { settings: cfbs::params::load(&params)?, pid: Default::default(), baseline: Baseline::None };
    let mut core = core_for(&scenario, &airframe, &opts, trim)?;
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let (stats, echoes, wall) = rt.block_on(async {
        let vehicle = UdpSocket::bind("127.0.0.1:0").await?;
        let vehicle_addr = vehicle.local_addr()?;
        let t0 = Instant::now();
        let mut link = GcsLink::bind(&[EndpointSpec::UdpIn("127.0.0.1:0".parse()?)], t0).await?;
        let gcs_addr: SocketAddr = link.local_addrs()[0].1.as_ref().map_err(|e| anyhow::anyhow!("{e}"))?.to_owned();
        let mut service = Gcs::new(GcsConfig { params_file: Some(params.clone()), ..GcsConfig::default() }, t0);
        let config = LinkConfig { program: Some(scenario.clone()), ..LinkConfig::default() };
        let stop = Notify::new();
        let stations = GroundStations { link: &mut link, service: &mut service, signing: None };
        let daemon = Daemon::new(&vehicle, &mut core, &config).with_ground_stations(stations).run(stop.notified());
        let sim_socket = UdpSocket::bind("127.0.0.1:0").await?;
        let frames = (scenario.duration_s / scenario.plant.sample_time_s).round() as u64;
        let hil_config = HilConfig { frames: Some(frames), ..HilConfig::for_sim(vehicle_addr, Pacing::Lockstep, &sim) };
        let trim_cmd = Command { throttle: trim.throttle, surfaces: trim.surfaces };
        let flight = async {
            let started = Instant::now();
            let r =
                hil::run(&sim_socket, &mut sim, trim_cmd, &hil_config, std::future::pending(), &mut |_, _| {}).await;
            (r, started.elapsed(), Instant::now())
        };
        let client = async {
            let sock = UdpSocket::bind("127.0.0.1:0").await.expect("client socket");
            let mut echoes = 0usize;
            let mut buf = [0u8; 2048];
            let mut tx = [0u8; MAX_FRAME_LEN];
            for i in 0..SETS {
                let msg = MavMessage::PARAM_SET(PARAM_SET_DATA {
                    param_value: 8.0 + 0.01 * i as f32,
                    target_system: 1,
                    target_component: 1,
                    param_id: "CFBS_K1_B".into(),
                    param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                });
                let header = MavHeader { system_id: 255, component_id: 190, sequence: i as u8 };
                let n = encode(&header, &msg, &mut tx);
                let _ = sock.send_to(&tx[..n], gcs_addr).await;
                let until = Instant::now() + Duration::from_millis(10);
                while let Ok(Ok(k)) = tokio::time::timeout_at(until.into(), sock.recv(&mut buf)).await {
                    decode_frames(
                        &buf[..k],
                        &mut |f| {
                            if let Frame::Message { msg: MavMessage::PARAM_VALUE(p), .. } = f {
                                if p.param_id.to_str() == Ok("CFBS_K1_B") {
                                    echoes += 1;
                                }
                            }
                        },
                        &mut CodecStats::default(),
                    );
                }
            }
            (echoes, Instant::now())
        };
        let driver = async {
            let (flight, echoes) = tokio::join!(flight, client);
            stop.notify_one();
            (flight, echoes)
        };
        let (stats, ((flown, wall, landed), (echoes, sets_done))) = tokio::join!(daemon, driver);
        flown?;
        if sets_done > landed {
            anyhow::bail!("the PARAM_SETs outlasted the flight: make it longer");
        }
        drop(service); // the writer thread writes what is queued and stops
        Ok::<_, anyhow::Error>((stats?, echoes, wall))
    })?;
    let saved = cfbs::params::load(&params)?;
    println!(
        "parameter file {:.1} MB, {SETS} PARAM_SETs during a lockstep flight of {:.2} s",
        size as f64 / 1e6,
        wall.as_secs_f64()
    );
    println!(
        "vehicle answer latency: p50 {:.0} µs, p99 {:.0} µs, max {} µs over {} answers",
        stats.latency_us_p50, stats.latency_us_p99, stats.latency_us_max, stats.answers
    );
    println!(
        "PARAM_VALUE echoes {echoes}/{SETS}; file holds CFBS_K1_B = {} (last sent {})",
        saved.k1[1],
        8.0 + 0.01 * (SETS - 1) as f32
    );
    Ok(())
}
