//! MAVLink wire layer: codec robustness, dialect round trips, HIL encoding against the simulator.

use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use sim_bridge::airframe::{Airframe, Surfaces};
use sim_bridge::dynamics::euler_angles;
use sim_bridge::sim::{Observation, SimConfig, Simulator};
use sim_bridge::trim::{trim, Manoeuvre, TrimRequest};
use sim_bridge::wire::dialect::*;
use sim_bridge::wire::{
    decode_datagram, decode_frames, encode, encode_signed, frame_is_signed, hil_actuator_controls, hil_sensor,
    hil_state_quaternion, raw_command_long, signature_valid, sim_time_usec, sim_truth, surfaces_from_actuator_controls,
    vehicle_state, CodecStats, Frame, GeoOrigin, SigningConfig, SigningData, WireError, MAX_FRAME_LEN,
};

const HDR: MavHeader = MavHeader { system_id: 1, component_id: 1, sequence: 7 };

fn frame_bytes(header: &MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode(header, msg, &mut buf);
    buf[..n].to_vec()
}

fn decode_all(buf: &[u8]) -> (Vec<(MavHeader, MavMessage, Vec<u8>)>, CodecStats) {
    let mut stats = CodecStats::default();
    let mut out = Vec::new();
    decode_datagram(buf, &mut |h, m, raw| out.push((h, m, raw.to_vec())), &mut stats);
    (out, stats)
}

/// A MAVLink 2 frame written by hand (to carry payloads the typed encoder cannot express).
fn v2_frame(seq: u8, sys: u8, comp: u8, msg_id: u32, extra_crc: u8, payload: &[u8]) -> Vec<u8> {
    let id = msg_id.to_le_bytes();
    let mut f = vec![0xFD, payload.len() as u8, 0, 0, seq, sys, comp, id[0], id[1], id[2]];
    f.extend_from_slice(payload);
    let crc = mavlink_core::calculate_crc(&f[1..], extra_crc);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

fn status_msg() -> MavMessage {
    let a = |k: f32| [0.1 * k, -0.2 * k, 0.3 * k];
    MavMessage::CFBS_STATUS(CFBS_STATUS_DATA {
        time_usec: 123_456_789,
        x1: a(1.0),
        x1_cmd: a(2.0),
        yc: a(3.0),
        x2: a(4.0),
        x2c: a(5.0),
        x1_tilde: a(6.0),
        z1: a(7.0),
        z2: a(8.0),
        xi1: a(9.0),
        delta1_hat: a(10.0),
        delta2_hat: a(11.0),
        x1_dot_model: a(12.0),
        x2_dot_model: a(13.0),
        w1_norm: 1.5,
        w2_norm: 2.5,
        surfaces: a(0.5),
        throttle: 0.6,
        saturated: 0b101,
        flags: 0b10_0011,
        stale_states: 7,
        refused_states: 1,
        time_resets: 2,
        foreign_datagrams: 70_000,
        link_losses: 3,
    })
}

fn setpoint_msg() -> MavMessage {
    MavMessage::CFBS_SETPOINT(CFBS_SETPOINT_DATA {
        time_boot_ms: 42,
        target_system: 1,
        target_component: 1,
        alpha: 0.05,
        beta: 0.0,
        mu: -0.3,
        airspeed: 240.0,
    })
}

fn paper_sim() -> Simulator {
    let t = trim(
        &Airframe::f16(),
        &TrimRequest { speed_mps: 238.9, altitude_m: 3048.0, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level },
    )
    .expect("trim at the paper's initial condition");
    Simulator::new(Airframe::f16(), SimConfig::default(), t.body_state(), t.command()).expect("sim")
}

fn flown_observation() -> Observation {
    let mut sim = paper_sim();
    let mut c = sim.command();
    // a little aileron and rudder so that β, φ and the rates are not all zero
    c.surfaces.aileron_rad += 0.02;
    c.surfaces.rudder_rad += 0.01;
    let mut obs = sim.observe();
    for _ in 0..50 {
        obs = sim.step(&c);
    }
    obs
}

#[test]
fn every_dialect_message_round_trips() {
    let ids = MavMessage::all_ids();
    assert!(ids.len() > 200, "common.xml should be included, found {} ids", ids.len());
    for &id in ids {
        let msg = MavMessage::default_message_from_id(id).expect("default message");
        let raw = frame_bytes(&HDR, &msg);
        let (got, stats) = decode_all(&raw);
        assert_eq!(got.len(), 1, "message {id}: {stats:?}");
        assert_eq!(got[0].0, HDR);
        assert_eq!(got[0].1, msg, "message {id}");
        assert_eq!(got[0].2, raw);
        assert_eq!(stats.garbage_bytes, 0);
    }
}

#[test]
fn cfbs_messages_round_trip_with_values() {
    let mut sim = paper_sim();
    let now = sim.step(&sim.command());
    let truth = MavMessage::CFBS_SIM_TRUTH(sim_truth(&now, sim_time_usec(now.t_s), &now, sim_time_usec(now.t_s), true));
    for msg in [status_msg(), setpoint_msg(), truth] {
        let (got, _) = decode_all(&frame_bytes(&HDR, &msg));
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].1, msg);
    }
    const { assert!(CFBS_STATUS_DATA::ENCODED_LEN <= 255) };
    // 190 bytes, then five uint32 link counters as MAVLink 2 extensions
    assert_eq!(CFBS_STATUS_DATA::ENCODED_LEN, 210);
    assert_eq!(CFBS_SIM_TRUTH_DATA::ENCODED_LEN, 109);
    assert_eq!(CFBS_SETPOINT_DATA::ENCODED_LEN, 22);
    assert_eq!((CFBS_SETPOINT_DATA::ID, CFBS_STATUS_DATA::ID, CFBS_SIM_TRUTH_DATA::ID), (52000, 52001, 52002));

    // NaN = keep survives the wire
    let keep = MavMessage::CFBS_SETPOINT(CFBS_SETPOINT_DATA { alpha: f32::NAN, ..CFBS_SETPOINT_DATA::default() });
    let (got, _) = decode_all(&frame_bytes(&HDR, &keep));
    match &got[0].1 {
        MavMessage::CFBS_SETPOINT(s) => assert!(s.alpha.is_nan() && s.beta == 0.0),
        other => panic!("{other:?}"),
    }
}

#[test]
fn three_frames_with_garbage_and_a_truncated_tail() {
    let a = frame_bytes(&HDR, &setpoint_msg());
    let b = frame_bytes(&MavHeader { sequence: 8, ..HDR }, &status_msg());
    let c = frame_bytes(&MavHeader { sequence: 9, ..HDR }, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    let tail = frame_bytes(&HDR, &status_msg());
    let garbage1 = [0x00u8, 0x55, 0xAA, 0x13, 0x37];
    let garbage2 = [0x01u8, 0x02, 0x03];
    let mut dgram = Vec::new();
    dgram.extend_from_slice(&garbage1);
    dgram.extend_from_slice(&a);
    dgram.extend_from_slice(&garbage2);
    dgram.extend_from_slice(&b);
    dgram.extend_from_slice(&c);
    dgram.extend_from_slice(&tail[..tail.len() - 5]);
    let (got, stats) = decode_all(&dgram);
    assert_eq!(got.len(), 3, "{stats:?}");
    assert_eq!(got[0].2, a);
    assert_eq!(got[1].2, b);
    assert_eq!(got[2].2, c);
    assert_eq!(got.iter().map(|g| g.0.sequence).collect::<Vec<_>>(), vec![7, 8, 9]);
    assert_eq!(stats.frames, 3);
    assert_eq!(stats.garbage_bytes as usize, garbage1.len() + garbage2.len() + tail.len() - 5);
    assert!(stats.truncated >= 1);
}

#[test]
fn a_flipped_byte_counts_a_crc_error() {
    let good = frame_bytes(&HDR, &status_msg());
    let mut bad = good.clone();
    bad[20] ^= 0x40;
    let mut dgram = bad.clone();
    dgram.extend_from_slice(&good);
    let (got, stats) = decode_all(&dgram);
    assert_eq!(got.len(), 1, "{stats:?}");
    assert_eq!(got[0].2, good);
    assert_eq!(stats.bad_crc, 1);
    assert_eq!(stats.garbage_bytes as usize, bad.len());
}

#[test]
fn random_bytes_never_panic() {
    let mut rng = SmallRng::seed_from_u64(0x000C_0FB5);
    let good = frame_bytes(&HDR, &status_msg());
    let mut total = CodecStats::default();
    for i in 0..10_000 {
        let len = rng.random_range(0..600);
        let mut buf: Vec<u8> = (0..len).map(|_| rng.random::<u8>()).collect();
        // sprinkle frame markers and, sometimes, pieces of a real frame
        for _ in 0..rng.random_range(0..8) {
            if !buf.is_empty() {
                let k = rng.random_range(0..buf.len());
                buf[k] = if rng.random::<bool>() { 0xFD } else { 0xFE };
            }
        }
        if i % 3 == 0 {
            let at = rng.random_range(0..=buf.len());
            let cut = rng.random_range(0..=good.len());
            buf.splice(at..at, good[..cut].iter().copied());
        }
        let mut stats = CodecStats::default();
        let mut n = 0;
        decode_frames(&buf, &mut |_f| n += 1, &mut stats);
        assert!(stats.garbage_bytes as usize <= buf.len());
        let _ = raw_command_long(&buf);
        total.frames += stats.frames;
        total.garbage_bytes += stats.garbage_bytes;
    }
    assert!(total.garbage_bytes > 1_000_000);
}

#[test]
fn unknown_command_is_reported_not_dropped() {
    // COMMAND_LONG payload: param1..7, command u16, target_system, target_component, confirmation
    let mut payload = Vec::new();
    for p in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0] {
        payload.extend_from_slice(&p.to_le_bytes());
    }
    payload.extend_from_slice(&31999u16.to_le_bytes());
    payload.extend_from_slice(&[1, 1, 2]);
    let f = v2_frame(3, 255, 190, COMMAND_LONG_DATA::ID, COMMAND_LONG_DATA::EXTRA_CRC, &payload);
    assert_eq!(raw_command_long(&f), Some((31999, 1, 1, 2)));

    let mut seen = Vec::new();
    let mut stats = CodecStats::default();
    decode_frames(
        &f,
        &mut |fr| {
            if let Frame::UnsupportedCommand { header, command, target_system, target_component, confirmation, raw } =
                fr
            {
                seen.push((header, command, target_system, target_component, confirmation, raw.len()));
            }
        },
        &mut stats,
    );
    assert_eq!(seen, vec![(MavHeader { system_id: 255, component_id: 190, sequence: 3 }, 31999, 1, 1, 2, f.len())]);
    assert_eq!((stats.unsupported_command, stats.garbage_bytes, stats.frames), (1, 0, 0));
    // decode_datagram (messages only) does not deliver it, but counts it
    let (got, stats) = decode_all(&f);
    assert!(got.is_empty());
    assert_eq!(stats.unsupported_command, 1);

    // a known command still decodes normally, and raw_command_long agrees
    let known = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: 1,
        param1: f32::NAN,
        ..COMMAND_LONG_DATA::default()
    });
    let k = frame_bytes(&HDR, &known);
    assert_eq!(raw_command_long(&k), Some((31010, 1, 1, 0)));
    assert_eq!(decode_all(&k).0.len(), 1);
    // not a COMMAND_LONG
    assert_eq!(raw_command_long(&frame_bytes(&HDR, &setpoint_msg())), None);
}

#[test]
fn unknown_ids_and_bad_enums_are_counted_apart() {
    let unknown = v2_frame(0, 1, 1, 52099, 0x42, &[1, 2, 3, 4]);
    // HEARTBEAT with a MAV_TYPE this dialect does not know
    let hb = v2_frame(1, 1, 1, HEARTBEAT_DATA::ID, HEARTBEAT_DATA::EXTRA_CRC, &[0, 0, 0, 0, 250, 0, 0, 4, 3]);
    let good = frame_bytes(&HDR, &setpoint_msg());
    let mut dgram = unknown.clone();
    dgram.extend_from_slice(&hb);
    dgram.extend_from_slice(&good);
    let mut kinds = Vec::new();
    let mut stats = CodecStats::default();
    decode_frames(
        &dgram,
        &mut |f| {
            kinds.push(match f {
                Frame::Message { .. } => "message",
                Frame::Unknown { msg_id, .. } => {
                    assert_eq!(msg_id, 52099);
                    "unknown"
                }
                Frame::Invalid { msg_id, .. } => {
                    assert_eq!(msg_id, HEARTBEAT_DATA::ID);
                    "invalid"
                }
                Frame::UnsupportedCommand { .. } => "command",
            })
        },
        &mut stats,
    );
    assert_eq!(kinds, vec!["unknown", "invalid", "message"]);
    assert_eq!((stats.unknown_id, stats.invalid_payload, stats.frames, stats.garbage_bytes), (1, 1, 1, 0));
}

#[test]
fn mavlink1_frames_decode() {
    let mut raw = mavlink_core::MAVLinkV1MessageRaw::new();
    let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA { mavtype: MavType::MAV_TYPE_GCS, ..HEARTBEAT_DATA::default() });
    raw.serialize_message(HDR, &msg);
    let (got, stats) = decode_all(raw.raw_bytes());
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].1, msg);
    assert_eq!((stats.frames, stats.v1_frames), (1, 1));
}

#[test]
fn signed_frames_carry_and_verify_their_signature() {
    let key = [7u8; 32];
    let signer = SigningData::from_config(SigningConfig::new(key, 1, true, false));
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_signed(&HDR, &setpoint_msg(), &signer, &mut buf);
    let f = &buf[..n];
    assert!(frame_is_signed(f));
    let (got, stats) = decode_all(f);
    assert_eq!((got.len(), stats.signed_frames), (1, 1));
    let verifier = SigningData::from_config(SigningConfig::new(key, 0, false, false));
    assert!(signature_valid(f, &verifier));
    assert!(!signature_valid(f, &verifier), "a replayed timestamp is refused");
    let stranger = SigningData::from_config(SigningConfig::new([8u8; 32], 0, false, true));
    assert!(!signature_valid(f, &stranger));
    assert!(!signature_valid(&frame_bytes(&HDR, &setpoint_msg()), &stranger), "unsigned is not 'valid'");
}

#[test]
fn roll_pitch_the_air_angles_and_the_hil_pair_at_once_equal_the_separate_computations() {
    let mut rng = SmallRng::seed_from_u64(13);
    let mut qs: Vec<UnitQuaternion<f64>> = (0..20_000)
        .map(|_| {
            let r = |rng: &mut SmallRng| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            UnitQuaternion::from_euler_angles(r(&mut rng), r(&mut rng) / 2.0, r(&mut rng))
        })
        .collect();
    // pitch ±90° (gimbal lock) and nearly so
    let near = std::f64::consts::FRAC_PI_2 - 3e-8;
    for theta in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2, near, -near] {
        qs.push(UnitQuaternion::from_euler_angles(0.3, theta, -1.2));
    }
    for q in &qs {
        let (phi, theta, _) = euler_angles(q);
        assert_eq!(sim_bridge::dynamics::roll_pitch(q), (phi, theta), "{q:?}");
    }
    let o = flown_observation();
    let both = sim_bridge::wire::hil_state_and_sensor(&o, 5_000, &GeoOrigin::default());
    assert_eq!(both, (hil_state_quaternion(&o, 5_000, &GeoOrigin::default()), hil_sensor(&o, 5_000)));
    let mut msg = hil_state_quaternion(&o, 5_000, &GeoOrigin::default());
    for saturated in [false, true] {
        if saturated {
            msg.vx = i16::MAX;
        }
        let v = vehicle_state(&msg, &GeoOrigin::default()).expect("valid");
        assert_eq!(v.velocity_saturated, saturated);
        assert_eq!(v.airspeed_alpha_beta(), (v.airspeed_mps(), v.alpha_rad(), v.beta_rad()));
    }
}

#[test]
fn hil_state_from_the_simulator_decodes_back() {
    let obs = flown_observation();
    let origin = GeoOrigin::default();
    let t_us = sim_time_usec(obs.t_s);
    let msg = MavMessage::HIL_STATE_QUATERNION(hil_state_quaternion(&obs, t_us, &origin));
    let (got, _) = decode_all(&frame_bytes(&HDR, &msg));
    let MavMessage::HIL_STATE_QUATERNION(hs) = &got[0].1 else { panic!("{:?}", got[0].1) };
    assert_eq!(got[0].1, msg);
    let vs = vehicle_state(hs, &origin).expect("valid state");
    assert_eq!(vs.time_usec, t_us);
    assert!(!vs.velocity_saturated);
    assert!(obs.air.beta_rad.abs() > 1e-4 && obs.book.phi_rad.abs() > 1e-4, "the test flight should slip and bank");
    assert!((vs.alpha_rad() - obs.air.alpha_rad).abs() < 1e-4, "α {} vs {}", vs.alpha_rad(), obs.air.alpha_rad);
    assert!((vs.beta_rad() - obs.air.beta_rad).abs() < 1e-4, "β {} vs {}", vs.beta_rad(), obs.air.beta_rad);
    let (phi, theta, psi) = vs.euler();
    let (phi0, theta0, psi0) = euler_angles(&obs.body.q_ned_from_body);
    for (a, b) in [(phi, phi0), (theta, theta0), (psi, psi0)] {
        assert!((a - b).abs() < 1e-6, "euler {a} vs {b}");
    }
    assert!((vs.mu_rad() - obs.wind.mu_rad).abs() < 1e-4);
    assert!((vs.airspeed_mps() - obs.body.vt_mps()).abs() < 0.01);
    assert!((vs.true_airspeed_mps - obs.body.vt_mps()).abs() <= 0.005 + 1e-9);
    assert!((vs.alt_m - obs.body.alt_m()).abs() <= 1e-3);
    assert!((vs.omega_b_radps - obs.body.omega_b_radps).norm() < 1e-6);
    assert!((vs.pos_ned_m - obs.body.pos_ned_m).xy().norm() < 0.02);
    assert!((vs.specific_force_b_mps2 - obs.specific_force_b_mps2).norm() < 0.01);
    // level flight at 3 km: the accelerometer reads about −1 g on z
    assert!((hs.zacc as f64 + 1000.0).abs() < 50.0, "zacc {} mG", hs.zacc);
    // calibrated airspeed is below true airspeed at altitude
    assert!(hs.ind_airspeed < hs.true_airspeed);

    let sensor = hil_sensor(&obs, t_us);
    assert!((sensor.abs_pressure - 696.8).abs() < 1.0, "ISA at 3048 m ≈ 696.8 hPa, got {}", sensor.abs_pressure);
    assert!((sensor.zgyro as f64 - obs.body.omega_b_radps[2]).abs() < 1e-6);
    assert_eq!(sensor.fields_updated.bits(), 0x1FFF);
    let (got, _) = decode_all(&frame_bytes(&HDR, &MavMessage::HIL_SENSOR(sensor.clone())));
    assert_eq!(got[0].1, MavMessage::HIL_SENSOR(sensor));
}

#[test]
fn velocity_saturates_instead_of_wrapping() {
    let mut obs = flown_observation();
    for (heading, sign) in [(0.0, 1.0), (std::f64::consts::PI, -1.0)] {
        obs.body.q_ned_from_body = UnitQuaternion::from_euler_angles(0.0, 0.0, heading);
        obs.body.v_body_mps = Vector3::new(400.0, 0.0, 0.0);
        let hs = hil_state_quaternion(&obs, 0, &GeoOrigin::default());
        assert_eq!(hs.vx, if sign > 0.0 { i16::MAX } else { i16::MIN });
        assert_eq!(hs.true_airspeed, 40_000);
        let vs = vehicle_state(&hs, &GeoOrigin::default()).expect("valid");
        assert!(vs.velocity_saturated);
        assert!((vs.airspeed_mps() - 400.0).abs() < 0.01);
        assert!(vs.v_ned_mps[0] * sign > 300.0, "no wrap to the other sign");
    }
    obs.specific_force_b_mps2 = Vector3::new(0.0, 0.0, -1e4);
    assert_eq!(hil_state_quaternion(&obs, 0, &GeoOrigin::default()).zacc, i16::MIN);
}

#[test]
fn bad_quaternions_are_refused() {
    let obs = flown_observation();
    let mut hs = hil_state_quaternion(&obs, 0, &GeoOrigin::default());
    let good = hs.attitude_quaternion;
    hs.attitude_quaternion = good.map(|c| c * 1.01);
    assert!(matches!(vehicle_state(&hs, &GeoOrigin::default()), Err(WireError::NonUnitQuaternion { .. })));
    hs.attitude_quaternion = good.map(|c| c * 1.0005);
    let vs = vehicle_state(&hs, &GeoOrigin::default()).expect("within 1e-3: normalised");
    assert!((vs.q_ned_from_body.norm() - 1.0).abs() < 1e-12);
    hs.attitude_quaternion = [f32::NAN, 0.0, 0.0, 0.0];
    assert!(matches!(vehicle_state(&hs, &GeoOrigin::default()), Err(WireError::NonFinite { .. })));
    hs.attitude_quaternion = good;
    hs.pitchspeed = f32::INFINITY;
    assert!(matches!(vehicle_state(&hs, &GeoOrigin::default()), Err(WireError::NonFinite { .. })));
}

#[test]
fn actuator_controls_round_trip() {
    let limits = [21.5f64.to_radians(), 25f64.to_radians(), 30f64.to_radians()];
    let s = Surfaces { aileron_rad: 0.1, elevator_rad: -0.2, rudder_rad: 1.0 };
    let m = hil_actuator_controls(5_000, &s, limits, 0.4, true, 0x81);
    assert_eq!(m.flags.bits(), 1);
    assert_eq!(m.mode.bits(), 0x81);
    assert_eq!(m.controls[2], 1.0, "rudder beyond its limit clamps to 1");
    assert!(m.controls[4..].iter().all(|c| *c == 0.0));
    let (got, _) = decode_all(&frame_bytes(&HDR, &MavMessage::HIL_ACTUATOR_CONTROLS(m.clone())));
    let MavMessage::HIL_ACTUATOR_CONTROLS(d) = &got[0].1 else { panic!() };
    assert_eq!(*d, m);
    let (u, thr) = surfaces_from_actuator_controls(d, limits).expect("finite");
    assert!((u.aileron_rad - 0.1).abs() < 1e-6 && (u.elevator_rad + 0.2).abs() < 1e-6);
    assert!((u.rudder_rad - limits[2]).abs() < 1e-6);
    assert!((thr - 0.4).abs() < 1e-6);
    assert_eq!(hil_actuator_controls(0, &s, limits, 0.4, false, 0).flags.bits(), 0);

    let mut bad = m.clone();
    bad.controls[1] = f32::NAN;
    assert!(matches!(surfaces_from_actuator_controls(&bad, limits), Err(WireError::NonFinite { .. })));
    assert!(matches!(surfaces_from_actuator_controls(&m, [0.0, 1.0, 1.0]), Err(WireError::BadLimit { index: 0, .. })));
    let nan = hil_actuator_controls(0, &Surfaces { aileron_rad: f64::NAN, ..s }, limits, 0.4, true, 0);
    assert!(surfaces_from_actuator_controls(&nan, limits).is_err());
}

#[test]
fn sim_truth_takes_derivatives_from_the_sent_state() {
    let mut sim = paper_sim();
    let sent = sim.step(&sim.command());
    let now = sim.step(&sim.command());
    let t = sim_truth(&now, sim_time_usec(now.t_s), &sent, sim_time_usec(sent.t_s), false);
    assert_eq!(t.time_usec, sim_time_usec(now.t_s));
    assert_eq!(t.state_time_usec, sim_time_usec(sent.t_s));
    assert!(t.time_usec > t.state_time_usec);
    assert_eq!(t.x1[0], now.wind.alpha_rad as f32);
    assert_eq!(t.x2_dot[1], sent.x2_dot[1] as f32);
    assert_eq!(t.airspeed, now.body.vt_mps() as f32);
    assert_eq!(t.lockstep, 0);
    assert_eq!(sim_truth(&now, 0, &sent, 0, true).lockstep, 1);
}

#[test]
fn a_fake_header_cannot_swallow_a_real_frame() {
    // a garbage "frame" of unknown id whose claimed length spans exactly the real frame `a`
    let a = frame_bytes(&HDR, &setpoint_msg());
    let b = frame_bytes(&MavHeader { sequence: 8, ..HDR }, &setpoint_msg());
    let mut dgram = vec![0xFD, (a.len() - 2) as u8, 0, 0, 0, 1, 1, 0x11, 0x22, 0x33];
    dgram.extend_from_slice(&a);
    dgram.extend_from_slice(&b);
    let (got, stats) = decode_all(&dgram);
    assert_eq!(got.len(), 2, "{stats:?}");
    assert_eq!((stats.unknown_id, stats.garbage_bytes), (0, 10));
}
