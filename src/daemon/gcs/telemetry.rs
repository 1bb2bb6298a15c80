//! Telemetry: the streams and their rates (MESSAGE_INTERVAL), HEARTBEAT, SYS_STATUS, the
//! vehicle's attitude, position and outputs, HOME_POSITION and the mode (standard modes).
//!
//! [`Telemetry`] holds the stream deadlines; [`Telemetry::message`] builds any message it knows
//! from the vehicle core, so the same code answers a stream deadline and a REQUEST_MESSAGE.

use std::time::{Duration, Instant};

use sim_bridge::wire::dialect::*;
use sim_bridge::wire::{vehicle_state, GeoOrigin};

use crate::daemon::vehicle::{Flier, VehicleCore};

/// The telemetry streams, their message ids and default intervals.
pub const STREAMS: [(u32, Duration); 11] = [
    (HEARTBEAT_DATA::ID, Duration::from_secs(1)),
    (SYS_STATUS_DATA::ID, Duration::from_secs(1)),
    (ATTITUDE_DATA::ID, Duration::from_millis(100)),
    (VFR_HUD_DATA::ID, Duration::from_millis(250)),
    (GLOBAL_POSITION_INT_DATA::ID, Duration::from_millis(200)),
    (SERVO_OUTPUT_RAW_DATA::ID, Duration::from_millis(200)),
    (ACTUATOR_OUTPUT_STATUS_DATA::ID, Duration::from_millis(200)),
    (CFBS_STATUS_DATA::ID, Duration::from_millis(100)),
    // Low rate, as the standard-modes microservice asks (nominally 0.5 Hz and 0.3 Hz).
    (CURRENT_MODE_DATA::ID, Duration::from_secs(2)),
    (AVAILABLE_MODES_MONITOR_DATA::ID, Duration::from_secs(3)),
    // The home position never changes: a low rate, for ground stations that joined late.
    (HOME_POSITION_DATA::ID, Duration::from_secs(5)),
];

/// What the daemon does, as a flight mode. HEARTBEAT.custom_mode carries [`Mode::custom_mode`],
/// AVAILABLE_MODES and CURRENT_MODE name it; the mode follows arming (ARM engages the
/// controller), it is not selected on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The adaptive backstepping controller flies the α, β, μ (and airspeed) setpoints.
    Engaged,
    /// The controller is out of the loop: the trim surfaces and throttle are held.
    TrimHold,
}

impl Mode {
    /// Both modes, in AVAILABLE_MODES index order (1-based on the wire).
    pub const ALL: [Mode; 2] = [Mode::Engaged, Mode::TrimHold];

    /// The mode of `core`.
    pub fn of(core: &VehicleCore) -> Mode {
        if core.engaged() {
            Mode::Engaged
        } else {
            Mode::TrimHold
        }
    }

    /// HEARTBEAT.custom_mode. With MAV_AUTOPILOT_GENERIC on a fixed wing, pymavlink and
    /// MAVProxy name custom modes by ArduPlane's table; the numbers are picked so that name says
    /// what the daemon does: 5 = FBWA (the controller holds commanded attitude angles),
    /// 0 = MANUAL (no augmentation: fixed trim surfaces).
    pub fn custom_mode(self) -> u32 {
        match self {
            Mode::Engaged => 5,
            Mode::TrimHold => 0,
        }
    }

    /// The name in AVAILABLE_MODES (what QGroundControl 5 shows).
    pub fn name(self) -> &'static str {
        match self {
            Mode::Engaged => "CFBS engaged",
            Mode::TrimHold => "Trim hold",
        }
    }
}

/// AVAILABLE_MODES for the 1-based `index` (None when out of range).
pub fn available_mode(index: u8) -> Option<MavMessage> {
    let mode = *Mode::ALL.get(usize::from(index).checked_sub(1)?)?;
    Some(MavMessage::AVAILABLE_MODES(AVAILABLE_MODES_DATA {
        custom_mode: mode.custom_mode(),
        // Engaged and disengaged by ARM/DISARM, not by a mode switch.
        properties: MavModeProperty::MAV_MODE_PROPERTY_NOT_USER_SELECTABLE,
        number_modes: Mode::ALL.len() as u8,
        mode_index: index,
        standard_mode: MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
        mode_name: mavlink_core::types::CharArray::from(mode.name()),
    }))
}

#[derive(Debug, Clone, Copy)]
struct Stream {
    id: u32,
    interval: Option<Duration>,
    next: Instant,
}

/// The telemetry service (see the module docs).
#[derive(Debug, Clone)]
pub struct Telemetry {
    streams: [Stream; STREAMS.len()],
    origin: GeoOrigin,
    boot: Instant,
}

impl Telemetry {
    /// Streams at their default rates, all due at `now`; positions relative to `origin`.
    pub fn new(origin: GeoOrigin, now: Instant) -> Self {
        let streams = STREAMS.map(|(id, interval)| Stream { id, interval: Some(interval), next: now });
        Telemetry { streams, origin, boot: now }
    }

    /// When the next stream is due.
    pub fn next_due(&self) -> Option<Instant> {
        self.streams.iter().filter(|s| s.interval.is_some()).map(|s| s.next).min()
    }

    /// Milliseconds since the service started.
    pub fn time_boot_ms(&self, now: Instant) -> u32 {
        now.duration_since(self.boot).as_millis() as u32
    }

    /// The messages of the streams due at `now` (each moves to its next deadline).
    pub fn due(&mut self, now: Instant, core: &VehicleCore, link_alive: bool, out: &mut Vec<MavMessage>) {
        for i in 0..self.streams.len() {
            let s = self.streams[i];
            let Some(interval) = s.interval else { continue };
            if now < s.next {
                continue;
            }
            // Next deadline on the stream's own grid; skip missed ones rather than burst.
            let mut next = s.next + interval;
            if next <= now {
                next = now + interval;
            }
            self.streams[i].next = next;
            if let Some(m) = self.message(s.id, now, core, link_alive) {
                out.push(m);
            }
        }
    }

    /// True if `id` is one of the streams.
    pub fn is_stream(&self, id: u32) -> bool {
        self.streams.iter().any(|s| s.id == id)
    }

    /// MESSAGE_INTERVAL for `id`: its interval in µs, −1 when stopped, 0 when it is not a stream.
    pub fn interval_message(&self, id: u16) -> MavMessage {
        let interval_us = match self.streams.iter().find(|s| s.id == u32::from(id)) {
            Some(Stream { interval: Some(d), .. }) => d.as_micros().min(i32::MAX as u128) as i32,
            Some(Stream { interval: None, .. }) => -1,
            None => 0,
        };
        MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA { interval_us, message_id: id })
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval_us` −1 stops the stream, 0 restores its default,
    /// ≥ 1000 µs sets it. Unknown ids are UNSUPPORTED, other intervals DENIED.
    pub fn set_interval(&mut self, now: Instant, id: f32, interval_us: f32) -> MavResult {
        let Some(i) = self.streams.iter().position(|s| id >= 0.0 && s.id as f32 == id) else {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        };
        let default = STREAMS[i].1;
        let interval = if interval_us == -1.0 {
            None
        } else if interval_us == 0.0 {
            Some(default)
        } else if interval_us.is_finite() && interval_us >= 1000.0 {
            Some(Duration::from_micros(interval_us as u64))
        } else {
            return MavResult::MAV_RESULT_DENIED;
        };
        self.streams[i].interval = interval;
        self.streams[i].next = now;
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// HOME_POSITION: the flat Earth's origin (where the scenario's positions are measured from).
    pub fn home_position(&self) -> MavMessage {
        MavMessage::HOME_POSITION(HOME_POSITION_DATA {
            latitude: (self.origin.lat_deg * 1e7).round() as i32,
            longitude: (self.origin.lon_deg * 1e7).round() as i32,
            altitude: (self.origin.alt_m * 1000.0).round() as i32,
            x: 0.0,
            y: 0.0,
            z: 0.0,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: 0,
        })
    }

    /// HEARTBEAT: base_mode SAFETY_ARMED while engaged; system_status ACTIVE (engaged, link
    /// alive), STANDBY (disengaged) or CRITICAL (engaged, link lost).
    pub fn heartbeat(core: &VehicleCore, link_alive: bool) -> MavMessage {
        let engaged = core.engaged();
        let mut mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED;
        if engaged {
            mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        let status = match (engaged, link_alive) {
            (false, _) => MavState::MAV_STATE_STANDBY,
            (true, true) => MavState::MAV_STATE_ACTIVE,
            (true, false) => MavState::MAV_STATE_CRITICAL,
        };
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: Mode::of(core).custom_mode(),
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode: mode,
            system_status: status,
            mavlink_version: 3,
        })
    }

    /// SYS_STATUS, claiming only what the vehicle has: the body rates it receives (3D gyro,
    /// healthy while the vehicle link is alive), attitude stabilisation and rate control (enabled
    /// while engaged, healthy while the link is alive and the controller is not faulted). No
    /// geofence is present or enabled, and, as ArduPilot does, its health bit stays set while no
    /// fence is breached (always): ground stations (MAVProxy) read a clear bit as a breach. No
    /// battery: voltage UINT16_MAX, current and remaining −1 ("unknown").
    pub fn sys_status(core: &VehicleCore, link_alive: bool) -> MavMessage {
        let gyro = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO;
        let control = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL;
        let mut health = MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
        if link_alive {
            health |= gyro;
            if !core.last_output().fault {
                health |= control;
            }
        }
        let enabled = if core.engaged() { gyro | control } else { gyro };
        let count = |n: u64| n.min(u64::from(u16::MAX)) as u16;
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: gyro | control,
            onboard_control_sensors_enabled: enabled,
            onboard_control_sensors_health: health,
            load: 0,
            voltage_battery: u16::MAX,
            current_battery: -1,
            drop_rate_comm: 0,
            errors_comm: 0,
            errors_count1: count(core.stats().bad_states + core.stats().implausible),
            errors_count2: count(core.stats().time_resets),
            errors_count3: count(core.stats().faults),
            errors_count4: 0,
            battery_remaining: -1,
            onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
        })
    }

    /// One message by id (None if the id is not one we send, or there is nothing to say yet:
    /// the vehicle's own messages need a first state).
    pub fn message(&self, id: u32, now: Instant, core: &VehicleCore, link_alive: bool) -> Option<MavMessage> {
        let ms = self.time_boot_ms(now);
        match id {
            HEARTBEAT_DATA::ID => return Some(Self::heartbeat(core, link_alive)),
            SYS_STATUS_DATA::ID => return Some(Self::sys_status(core, link_alive)),
            HOME_POSITION_DATA::ID => return Some(self.home_position()),
            CURRENT_MODE_DATA::ID => {
                let m = Mode::of(core).custom_mode();
                return Some(MavMessage::CURRENT_MODE(CURRENT_MODE_DATA {
                    custom_mode: m,
                    intended_custom_mode: m,
                    standard_mode: MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
                }));
            }
            // The set of modes never changes.
            AVAILABLE_MODES_MONITOR_DATA::ID => {
                return Some(MavMessage::AVAILABLE_MODES_MONITOR(AVAILABLE_MODES_MONITOR_DATA { seq: 0 }))
            }
            _ => {}
        }
        let state = core.last_state()?;
        let v = vehicle_state(state, &self.origin).ok()?;
        let (roll, pitch, yaw) = v.euler();
        let out = core.last_output();
        let limits = core.flier().surface_limit();
        let u = out.surfaces.to_vector();
        let norm = |i: usize| (u[i] / limits[i]).clamp(-1.0, 1.0);
        let heading_deg = yaw.to_degrees().rem_euclid(360.0);
        let ground = (v.v_ned_mps[0].powi(2) + v.v_ned_mps[1].powi(2)).sqrt();
        Some(match id {
            ATTITUDE_DATA::ID => MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: roll as f32,
                pitch: pitch as f32,
                yaw: yaw as f32,
                rollspeed: v.omega_b_radps[0] as f32,
                pitchspeed: v.omega_b_radps[1] as f32,
                yawspeed: v.omega_b_radps[2] as f32,
            }),
            VFR_HUD_DATA::ID => MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: v.airspeed_mps() as f32,
                groundspeed: ground as f32,
                alt: v.alt_m as f32,
                climb: (-v.v_ned_mps[2]) as f32,
                heading: heading_deg.round() as i16 % 360,
                throttle: (out.throttle * 100.0).round().clamp(0.0, 100.0) as u16,
            }),
            GLOBAL_POSITION_INT_DATA::ID => MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: ms,
                lat: state.lat,
                lon: state.lon,
                alt: state.alt,
                relative_alt: ((v.alt_m - self.origin.alt_m) * 1000.0) as i32,
                vx: state.vx,
                vy: state.vy,
                vz: state.vz,
                hdg: ((heading_deg * 100.0).round() as u16) % 36000,
            }),
            SERVO_OUTPUT_RAW_DATA::ID => {
                let pwm = |x: f64| (1500.0 + 500.0 * x).round() as u16;
                MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                    time_usec: state.time_usec as u32,
                    servo1_raw: pwm(norm(0)),
                    servo2_raw: pwm(norm(1)),
                    servo3_raw: pwm(2.0 * out.throttle.clamp(0.0, 1.0) - 1.0),
                    servo4_raw: pwm(norm(2)),
                    ..SERVO_OUTPUT_RAW_DATA::default()
                })
            }
            ACTUATOR_OUTPUT_STATUS_DATA::ID => {
                let mut actuator = [0.0f32; 32];
                actuator[0] = norm(0) as f32;
                actuator[1] = norm(1) as f32;
                actuator[2] = norm(2) as f32;
                actuator[3] = out.throttle as f32;
                MavMessage::ACTUATOR_OUTPUT_STATUS(ACTUATOR_OUTPUT_STATUS_DATA {
                    time_usec: state.time_usec,
                    active: 4,
                    actuator,
                })
            }
            CFBS_STATUS_DATA::ID => MavMessage::CFBS_STATUS(status_message(core, state.time_usec, link_alive)),
            _ => return None,
        })
    }
}

/// CFBS_STATUS for the core's last step.
pub fn status_message(core: &VehicleCore, time_usec: u64, link_alive: bool) -> CFBS_STATUS_DATA {
    let f = |v: &nalgebra::Vector3<f64>| [v[0] as f32, v[1] as f32, v[2] as f32];
    let out = core.last_output();
    let mut flags = 0u8;
    if core.engaged() {
        flags |= 1;
    }
    if link_alive {
        flags |= 2;
    }
    if out.fault {
        flags |= 4;
    }
    if core.adaptation_paused() {
        flags |= 8;
    }
    if core.clamped() {
        flags |= 16;
    }
    if core.holding() {
        flags |= 32;
    }
    let saturated = out.saturated.iter().enumerate().fold(0u8, |a, (i, s)| a | (u8::from(*s) << i));
    let n = core.stats();
    let c32 = |v: u64| v.min(u64::from(u32::MAX)) as u32;
    let mut m = CFBS_STATUS_DATA {
        time_usec,
        stale_states: c32(n.stale),
        refused_states: c32(n.bad_states + n.implausible),
        time_resets: c32(n.time_resets),
        foreign_datagrams: c32(n.foreign),
        link_losses: c32(n.link_losses),
        surfaces: f(&out.surfaces.to_vector()),
        throttle: out.throttle as f32,
        saturated,
        flags,
        ..CFBS_STATUS_DATA::default()
    };
    if let Flier::Cfbs(c) = core.flier() {
        let st = c.status();
        m.x1 = f(&st.x1);
        m.x1_cmd = f(&st.command);
        m.yc = f(&st.yc);
        m.x2 = f(&st.x2);
        m.x2c = f(&st.core.xc[1]);
        m.x1_tilde = f(&st.core.x_tilde[0]);
        m.z1 = f(&st.core.z[0]);
        m.z2 = f(&st.core.z[1]);
        m.xi1 = f(&st.core.xi[0]);
        m.delta1_hat = f(&st.delta1_estimate);
        m.delta2_hat = f(&st.core.delta_hat[1]);
        if let Some((x1_dot_model, x2_dot_model)) = core.model_prediction() {
            m.x1_dot_model = f(&x1_dot_model);
            m.x2_dot_model = f(&x2_dot_model);
        }
        m.w1_norm = st.core.w_norm[0] as f32;
        m.w2_norm = st.core.w_norm[1] as f32;
    }
    m
}
