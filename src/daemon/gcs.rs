//! The ground-station side of the daemon: what a MAVLink vehicle says and answers.
//!
//! [`Gcs`] is sans-I/O: [`Gcs::handle`] takes one decoded message (with the sender's header and
//! whether its signature verified) and queues the replies; [`Gcs::due`] queues the telemetry due
//! at the wall-clock instant it is given. The daemon loop owns the sockets and sends the queue.
//!
//! Identity: system 1, component 1 (MAV_COMP_ID_AUTOPILOT1), HEARTBEAT 1 Hz as
//! MAV_TYPE_FIXED_WING / MAV_AUTOPILOT_GENERIC. base_mode has SAFETY_ARMED while the controller
//! is engaged (HIL_ENABLED and CUSTOM_MODE_ENABLED always); system_status is ACTIVE when engaged
//! with the vehicle link alive, STANDBY when disengaged, CRITICAL when engaged and the link is
//! lost.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use sim_bridge::wire::dialect::*;
use sim_bridge::wire::{vehicle_state, GeoOrigin};

use super::vehicle::{Flier, VehicleCore};
use crate::control::aircraft::Setpoint;
use crate::params::{self, Apply};

/// MAV_CMD_USER_1: the setpoint command (param1..3 = α, β, μ in deg, param4 = airspeed m/s).
pub const CMD_SETPOINT: u16 = 31010;

/// Settings of the ground-station service.
#[derive(Debug, Clone)]
pub struct GcsConfig {
    /// Our system id.
    pub system_id: u8,
    /// Our component id.
    pub component_id: u8,
    /// Accepted parameter writes are persisted here (atomically, layout kept).
    pub params_file: Option<PathBuf>,
    /// With signing on: unsigned reads (parameter reads, lists, telemetry requests) are allowed.
    pub allow_unsigned_reads: bool,
    /// Signing is on: unsigned writes, setpoints and commands are refused.
    pub signing: bool,
    /// Geodetic origin of the flat Earth (GLOBAL_POSITION_INT).
    pub origin: GeoOrigin,
}

impl Default for GcsConfig {
    fn default() -> Self {
        GcsConfig {
            system_id: 1,
            component_id: 1,
            params_file: None,
            allow_unsigned_reads: true,
            signing: false,
            origin: GeoOrigin::default(),
        }
    }
}

/// The telemetry streams, their message ids and default intervals.
const STREAMS: [(u32, Duration); 8] = [
    (HEARTBEAT_DATA::ID, Duration::from_secs(1)),
    (SYS_STATUS_DATA::ID, Duration::from_secs(1)),
    (ATTITUDE_DATA::ID, Duration::from_millis(100)),
    (VFR_HUD_DATA::ID, Duration::from_millis(250)),
    (GLOBAL_POSITION_INT_DATA::ID, Duration::from_millis(200)),
    (SERVO_OUTPUT_RAW_DATA::ID, Duration::from_millis(200)),
    (ACTUATOR_OUTPUT_STATUS_DATA::ID, Duration::from_millis(200)),
    (CFBS_STATUS_DATA::ID, Duration::from_millis(100)),
];

#[derive(Debug, Clone, Copy)]
struct Stream {
    id: u32,
    interval: Option<Duration>,
    next: Instant,
}

/// Counters of the ground-station service.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct GcsStats {
    /// Messages handled.
    pub messages: u64,
    /// Parameter writes accepted.
    pub param_writes: u64,
    /// Parameter writes refused (range, NaN, unknown, restart-only).
    pub param_refused: u64,
    /// Setpoints accepted.
    pub setpoints: u64,
    /// Commands answered.
    pub commands: u64,
    /// Unsigned writes, setpoints or commands refused while signing is on.
    pub unsigned_refused: u64,
}

/// A queued message to the ground stations.
#[derive(Debug, Clone)]
// Queued between control steps and sent at once, never on the hot path: boxing would allocate.
#[allow(clippy::large_enum_variant)]
pub enum Outgoing {
    /// A message of the dialect.
    Msg(MavMessage),
    /// COMMAND_ACK MAV_RESULT_UNSUPPORTED for a command number the dialect does not know (the
    /// generated COMMAND_ACK cannot hold it; [`unsupported_ack_frame`] writes the frame).
    UnsupportedAck {
        /// The command number.
        command: u16,
        /// The sender's system.
        target_system: u8,
        /// The sender's component.
        target_component: u8,
    },
}

/// Writes COMMAND_ACK(command, MAV_RESULT_UNSUPPORTED) for any command number into `buf`.
pub fn unsupported_ack_frame(
    header: &MavHeader,
    command: u16,
    target_system: u8,
    target_component: u8,
    signing: Option<&sim_bridge::wire::SigningData>,
    buf: &mut [u8; sim_bridge::wire::MAX_FRAME_LEN],
) -> usize {
    // Encode with a known command, then write the real number into the payload (its first two
    // bytes, little-endian) and redo the CRC. The result byte (UNSUPPORTED = 3) is nonzero, so
    // MAVLink 2's trailing-zero truncation never cuts into the command field.
    let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        result: MavResult::MAV_RESULT_UNSUPPORTED,
        progress: 0,
        result_param2: 0,
        target_system,
        target_component,
    });
    let mut raw = mavlink_core::MAVLinkV2MessageRaw::new();
    match signing {
        Some(_) => raw.serialize_message_for_signing(*header, &ack),
        None => raw.serialize_message(*header, &ack),
    }
    let n = raw.raw_bytes().len();
    buf[..n].copy_from_slice(raw.raw_bytes());
    const PAYLOAD_AT: usize = 10;
    buf[PAYLOAD_AT..PAYLOAD_AT + 2].copy_from_slice(&command.to_le_bytes());
    let payload_len = usize::from(buf[1]);
    let crc_at = PAYLOAD_AT + payload_len;
    let crc = mavlink_core::calculate_crc(&buf[1..crc_at], COMMAND_ACK_DATA::EXTRA_CRC);
    buf[crc_at..crc_at + 2].copy_from_slice(&crc.to_le_bytes());
    if let Some(s) = signing {
        let mut signed = mavlink_core::MAVLinkV2MessageRaw::from_bytes_unparsed(*buf);
        s.sign_message(&mut signed);
        let m = signed.raw_bytes().len();
        buf[..m].copy_from_slice(signed.raw_bytes());
        return m;
    }
    n
}

/// The ground-station service (see the module docs).
#[derive(Debug)]
pub struct Gcs {
    config: GcsConfig,
    streams: [Stream; STREAMS.len()],
    boot: Instant,
    outbox: Vec<Outgoing>,
    stats: GcsStats,
    link_alive: bool,
    persister: Option<params::persist::Persister>,
}

fn param_id(name: &str) -> CharArray16 {
    CharArray16::from(name)
}

type CharArray16 = mavlink_core::types::CharArray<16>;

fn text50(s: &str) -> mavlink_core::types::CharArray<50> {
    // STATUSTEXT holds 50 bytes; cut on a character boundary.
    let mut end = s.len().min(50);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    mavlink_core::types::CharArray::from(&s[..end])
}

impl Gcs {
    /// A service started at `now`.
    pub fn new(config: GcsConfig, now: Instant) -> Self {
        let streams = STREAMS.map(|(id, interval)| Stream { id, interval: Some(interval), next: now });
        let persister = config.params_file.clone().and_then(|p| {
            params::persist::Persister::start(p.clone())
                .map_err(|e| tracing::error!("{}: no parameter writer thread, writes not saved: {e}", p.display()))
                .ok()
        });
        Gcs {
            persister,
            config,
            streams,
            boot: now,
            outbox: Vec::with_capacity(128),
            stats: GcsStats::default(),
            link_alive: false,
        }
    }

    /// Unsigned traffic may still be admitted (signing off, or unsigned reads allowed).
    pub fn allows_unsigned_reads(&self) -> bool {
        !self.config.signing || self.config.allow_unsigned_reads
    }

    /// Our (system, component).
    pub fn identity(&self) -> (u8, u8) {
        (self.config.system_id, self.config.component_id)
    }

    /// Counters.
    pub fn stats(&self) -> &GcsStats {
        &self.stats
    }

    /// Takes the queued messages (the daemon sends them to every ground station).
    pub fn drain(&mut self) -> std::vec::Drain<'_, Outgoing> {
        self.outbox.drain(..)
    }

    /// Tells the service whether the vehicle link is alive (for HEARTBEAT and SYS_STATUS).
    pub fn set_link_alive(&mut self, alive: bool) {
        self.link_alive = alive;
    }

    /// Queues a STATUSTEXT.
    pub fn statustext(&mut self, severity: MavSeverity, text: &str) {
        self.outbox.push(Outgoing::Msg(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: text50(text),
            id: 0,
            chunk_seq: 0,
        })));
    }

    /// When the next telemetry message is due.
    pub fn next_due(&self) -> Option<Instant> {
        self.streams.iter().filter(|s| s.interval.is_some()).map(|s| s.next).min()
    }

    fn time_boot_ms(&self, now: Instant) -> u32 {
        now.duration_since(self.boot).as_millis() as u32
    }

    /// Queues the telemetry due at `now` (and a STATUSTEXT for each parameter save that failed).
    pub fn due(&mut self, now: Instant, core: &VehicleCore) {
        let failed: Vec<String> =
            self.persister.iter().flat_map(|w| w.outcomes()).filter_map(Result::err).map(|e| e.to_string()).collect();
        for e in failed {
            tracing::warn!("parameter applied but not saved: {e}");
            self.statustext(MavSeverity::MAV_SEVERITY_ERROR, &format!("param not saved: {e}"));
        }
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
            if let Some(m) = self.telemetry(s.id, now, core) {
                self.outbox.push(Outgoing::Msg(m));
            }
        }
    }

    fn heartbeat(&self, core: &VehicleCore) -> MavMessage {
        let engaged = core.engaged();
        let mut mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED;
        if engaged {
            mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        let status = match (engaged, self.link_alive) {
            (false, _) => MavState::MAV_STATE_STANDBY,
            (true, true) => MavState::MAV_STATE_ACTIVE,
            (true, false) => MavState::MAV_STATE_CRITICAL,
        };
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode: mode,
            system_status: status,
            mavlink_version: 3,
        })
    }

    /// One telemetry message by id (None if there is nothing to say yet).
    fn telemetry(&self, id: u32, now: Instant, core: &VehicleCore) -> Option<MavMessage> {
        let ms = self.time_boot_ms(now);
        if id == HEARTBEAT_DATA::ID {
            return Some(self.heartbeat(core));
        }
        if id == SYS_STATUS_DATA::ID {
            let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL;
            let health = if self.link_alive { sensors } else { MavSysStatusSensor::empty() };
            let enabled = if core.engaged() { sensors } else { MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO };
            return Some(MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: sensors,
                onboard_control_sensors_enabled: enabled,
                onboard_control_sensors_health: health,
                load: 0,
                voltage_battery: u16::MAX,
                current_battery: -1,
                drop_rate_comm: 0,
                errors_comm: 0,
                errors_count1: (core.stats().bad_states + core.stats().implausible).min(u64::from(u16::MAX)) as u16,
                errors_count2: core.stats().time_resets.min(u64::from(u16::MAX)) as u16,
                errors_count3: core.stats().faults.min(u64::from(u16::MAX)) as u16,
                errors_count4: 0,
                battery_remaining: -1,
                onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
            }));
        }
        let state = core.last_state()?;
        let v = vehicle_state(state, &self.config.origin).ok()?;
        let (roll, pitch, yaw) = v.euler();
        let out = core.last_output();
        let limits = core.flier().surface_limit();
        let u = out.surfaces.to_vector();
        let norm = |i: usize| (u[i] / limits[i]).clamp(-1.0, 1.0);
        let heading_deg = yaw.to_degrees().rem_euclid(360.0);
        let ground = (v.v_ned_mps[0].powi(2) + v.v_ned_mps[1].powi(2)).sqrt();
        Some(if id == ATTITUDE_DATA::ID {
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: roll as f32,
                pitch: pitch as f32,
                yaw: yaw as f32,
                rollspeed: v.omega_b_radps[0] as f32,
                pitchspeed: v.omega_b_radps[1] as f32,
                yawspeed: v.omega_b_radps[2] as f32,
            })
        } else if id == VFR_HUD_DATA::ID {
            MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: v.airspeed_mps() as f32,
                groundspeed: ground as f32,
                alt: v.alt_m as f32,
                climb: (-v.v_ned_mps[2]) as f32,
                heading: heading_deg.round() as i16 % 360,
                throttle: (out.throttle * 100.0).round().clamp(0.0, 100.0) as u16,
            })
        } else if id == GLOBAL_POSITION_INT_DATA::ID {
            MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: ms,
                lat: state.lat,
                lon: state.lon,
                alt: state.alt,
                relative_alt: ((v.alt_m - self.config.origin.alt_m) * 1000.0) as i32,
                vx: state.vx,
                vy: state.vy,
                vz: state.vz,
                hdg: ((heading_deg * 100.0).round() as u16) % 36000,
            })
        } else if id == SERVO_OUTPUT_RAW_DATA::ID {
            let pwm = |x: f64| (1500.0 + 500.0 * x).round() as u16;
            MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                time_usec: state.time_usec as u32,
                servo1_raw: pwm(norm(0)),
                servo2_raw: pwm(norm(1)),
                servo3_raw: pwm(2.0 * out.throttle.clamp(0.0, 1.0) - 1.0),
                servo4_raw: pwm(norm(2)),
                ..SERVO_OUTPUT_RAW_DATA::default()
            })
        } else if id == ACTUATOR_OUTPUT_STATUS_DATA::ID {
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
        } else if id == CFBS_STATUS_DATA::ID {
            MavMessage::CFBS_STATUS(status_message(core, state.time_usec, self.link_alive))
        } else {
            return None;
        })
    }

    fn param_value(&self, index: usize, settings: &crate::control::aircraft::AircraftSettings) -> MavMessage {
        let t = params::table();
        let d = &t[index];
        MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: d.get(settings) as f32,
            param_count: t.len() as u16,
            param_index: index as u16,
            param_id: param_id(d.name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    fn for_us(&self, system: u8, component: u8) -> bool {
        (system == 0 || system == self.config.system_id) && (component == 0 || component == self.config.component_id)
    }

    fn ack(&mut self, command: MavCmd, result: MavResult, header: &MavHeader) {
        self.stats.commands += 1;
        self.outbox.push(Outgoing::Msg(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: header.system_id as u8,
            target_component: header.component_id,
        })));
    }

    /// Answers a COMMAND_LONG whose command this dialect does not know (the codec reports those
    /// apart): COMMAND_ACK UNSUPPORTED, with the raw command number.
    pub fn unsupported_command(
        &mut self,
        command: u16,
        target_system: u8,
        target_component: u8,
        header: &MavHeader,
        signed: bool,
    ) {
        if !self.for_us(target_system, target_component) {
            return;
        }
        if self.config.signing && !signed {
            self.stats.unsigned_refused += 1;
            return;
        }
        self.stats.commands += 1;
        self.outbox.push(Outgoing::UnsupportedAck {
            command,
            target_system: header.system_id as u8,
            target_component: header.component_id,
        });
    }

    /// Handles one message from a ground station. `signed`: its MAVLink 2 signature verified.
    pub fn handle(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage, signed: bool, core: &mut VehicleCore) {
        self.stats.messages += 1;
        let unsigned_blocked = self.config.signing && !signed;
        let reads_blocked = unsigned_blocked && !self.config.allow_unsigned_reads;
        match msg {
            MavMessage::PARAM_REQUEST_LIST(m) if self.for_us(m.target_system, m.target_component) => {
                if reads_blocked {
                    self.stats.unsigned_refused += 1;
                    return;
                }
                let s = settings_of(core);
                for i in 0..params::table().len() {
                    let v = self.param_value(i, &s);
                    self.outbox.push(Outgoing::Msg(v));
                }
            }
            MavMessage::PARAM_REQUEST_READ(m) if self.for_us(m.target_system, m.target_component) => {
                if reads_blocked {
                    self.stats.unsigned_refused += 1;
                    return;
                }
                let s = settings_of(core);
                let index = if m.param_index >= 0 {
                    Some(m.param_index as usize).filter(|i| *i < params::table().len())
                } else {
                    m.param_id.to_str().ok().and_then(params::find).map(|(i, _)| i)
                };
                match index {
                    Some(i) => {
                        let v = self.param_value(i, &s);
                        self.outbox.push(Outgoing::Msg(v));
                    }
                    None => {
                        let name = m.param_id.to_str().unwrap_or("?").to_string();
                        self.statustext(
                            MavSeverity::MAV_SEVERITY_WARNING,
                            &format!("no parameter {name} / index {}", m.param_index),
                        );
                    }
                }
            }
            MavMessage::PARAM_SET(m) if self.for_us(m.target_system, m.target_component) => {
                if unsigned_blocked {
                    self.stats.unsigned_refused += 1;
                    self.refuse_param(m, core, "unsigned PARAM_SET refused (signing is on)");
                    return;
                }
                self.param_set(m, core);
            }
            MavMessage::CFBS_SETPOINT(m) if self.for_us(m.target_system, m.target_component) => {
                if unsigned_blocked {
                    self.stats.unsigned_refused += 1;
                    self.statustext(MavSeverity::MAV_SEVERITY_WARNING, "unsigned setpoint refused");
                    return;
                }
                let v = [m.alpha, m.beta, m.mu, m.airspeed].map(f64::from);
                if let Err(e) = apply_setpoint(core, v, false) {
                    self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &e);
                } else {
                    self.stats.setpoints += 1;
                }
            }
            MavMessage::COMMAND_LONG(m) if self.for_us(m.target_system, m.target_component) => {
                if unsigned_blocked {
                    self.stats.unsigned_refused += 1;
                    self.ack(m.command, MavResult::MAV_RESULT_DENIED, header);
                    return;
                }
                self.command(now, m, header, core);
            }
            MavMessage::TIMESYNC(m) if m.tc1 == 0 => {
                let now_ns = now.duration_since(self.boot).as_nanos() as i64;
                self.outbox.push(Outgoing::Msg(MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: now_ns,
                    ts1: m.ts1,
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                })));
            }
            _ => {}
        }
    }

    fn refuse_param(&mut self, m: &PARAM_SET_DATA, core: &VehicleCore, why: &str) {
        self.stats.param_refused += 1;
        let name = m.param_id.to_str().unwrap_or("?");
        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, why);
        tracing::warn!("PARAM_SET {name} = {}: {why}", m.param_value);
        if let Some((i, _)) = params::find(name) {
            let v = self.param_value(i, &settings_of(core));
            self.outbox.push(Outgoing::Msg(v));
        }
    }

    fn param_set(&mut self, m: &PARAM_SET_DATA, core: &mut VehicleCore) {
        let name = m.param_id.to_str().unwrap_or("").to_string();
        let Some((index, def)) = params::find(&name) else {
            self.refuse_param(m, core, &format!("no parameter {name}"));
            return;
        };
        // REAL32 on the wire: take the f32's shortest decimal (0.1, not 0.10000000149), so a
        // value at the edge of the range is not refused for its f32 rounding.
        let value = params::gcs_files::real32_to_f64(m.param_value);
        let mut s = settings_of(core);
        if def.apply == Apply::Restart {
            if (def.get(&s) as f32) == m.param_value {
                let v = self.param_value(index, &s);
                self.outbox.push(Outgoing::Msg(v));
                return;
            }
            self.refuse_param(m, core, &format!("{name} needs a restart: set it in the file"));
            return;
        }
        // Checked against the nominal airframe the controller already holds (no re-parse).
        let consistent = |s: &crate::control::aircraft::AircraftSettings| match core.flier() {
            Flier::Cfbs(c) => params::check_consistent_with(s, c.nominal()),
            Flier::Pid(_) => Ok(()),
        };
        if let Err(e) = def.set(&mut s, value).and_then(|()| consistent(&s)) {
            self.refuse_param(m, core, &e);
            return;
        }
        if let Err(e) = set_settings(core, s) {
            self.refuse_param(m, core, &e);
            return;
        }
        self.stats.param_writes += 1;
        // Saved on the writer thread (coalesced); failures come back through `due`.
        if let Some(w) = &self.persister {
            w.save(def.name, value);
        }
        let v = self.param_value(index, &settings_of(core));
        self.outbox.push(Outgoing::Msg(v));
    }

    fn command(&mut self, now: Instant, m: &COMMAND_LONG_DATA, header: &MavHeader, core: &mut VehicleCore) {
        let result = match m.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let engage = m.param1 >= 0.5;
                core.set_engaged(engage);
                self.statustext(
                    MavSeverity::MAV_SEVERITY_INFO,
                    if engage { "controller engaged" } else { "controller disengaged: trim" },
                );
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let id = m.param1;
                if id == AUTOPILOT_VERSION_DATA::ID as f32 {
                    self.outbox.push(Outgoing::Msg(autopilot_version()));
                    MavResult::MAV_RESULT_ACCEPTED
                } else if let Some(msg) =
                    (id >= 0.0 && id.fract() == 0.0).then(|| self.telemetry(id as u32, now, core)).flatten()
                {
                    self.outbox.push(Outgoing::Msg(msg));
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_UNSUPPORTED
                }
            }
            #[allow(deprecated)] // MAVProxy and older ground stations still send it
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.outbox.push(Outgoing::Msg(autopilot_version()));
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => self.set_interval(now, m.param1, m.param2),
            MavCmd::MAV_CMD_USER_1 => {
                let v = [m.param1, m.param2, m.param3, m.param4].map(f64::from);
                match apply_setpoint(core, v, true) {
                    Ok(()) => {
                        self.stats.setpoints += 1;
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    Err(e) => {
                        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &e);
                        MavResult::MAV_RESULT_DENIED
                    }
                }
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        self.ack(m.command, result, header);
    }

    fn set_interval(&mut self, now: Instant, id: f32, interval_us: f32) -> MavResult {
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
}

fn settings_of(core: &VehicleCore) -> crate::control::aircraft::AircraftSettings {
    match core.flier() {
        Flier::Cfbs(c) => *c.settings(),
        Flier::Pid(_) => Default::default(),
    }
}

fn set_settings(core: &mut VehicleCore, s: crate::control::aircraft::AircraftSettings) -> Result<(), String> {
    match core.flier_mut() {
        Flier::Cfbs(c) => c.set_settings(s).map_err(|e| e.to_string()),
        Flier::Pid(_) => Err("the PID baseline has no live parameters".into()),
    }
}

/// Applies a setpoint [α, β, μ, V] (angles in deg if `degrees`, else rad): NaN keeps a channel,
/// ±∞ is refused.
fn apply_setpoint(core: &mut VehicleCore, v: [f64; 4], degrees: bool) -> Result<(), String> {
    if v.iter().any(|x| x.is_infinite()) {
        return Err(format!("setpoint refused: infinite value in {v:?}"));
    }
    let sp = *core.setpoint();
    let conv = |x: f64, keep: f64| {
        if x.is_nan() {
            keep
        } else if degrees {
            x.to_radians()
        } else {
            x
        }
    };
    core.set_setpoint(Setpoint {
        alpha_rad: conv(v[0], sp.alpha_rad),
        beta_rad: conv(v[1], sp.beta_rad),
        mu_rad: conv(v[2], sp.mu_rad),
        airspeed_mps: if v[3].is_nan() { sp.airspeed_mps } else { v[3] },
    });
    Ok(())
}

fn autopilot_version() -> MavMessage {
    let part = |v: &str| v.parse::<u32>().unwrap_or(0);
    let sw = (part(env!("CARGO_PKG_VERSION_MAJOR")) << 24)
        | (part(env!("CARGO_PKG_VERSION_MINOR")) << 16)
        | (part(env!("CARGO_PKG_VERSION_PATCH")) << 8)
        | 0xFF; // FIRMWARE_VERSION_TYPE_OFFICIAL
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        uid: 0x0C0F_B500_0000_0001,
        flight_sw_version: sw,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: [0; 8],
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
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
        m.delta1_hat = f(&st.core.delta_hat[0]);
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
