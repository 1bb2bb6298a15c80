//! The ground-station side of the daemon: what a MAVLink vehicle says and answers, one pure
//! handler per microservice (message in → replies out, no sockets, no clock of its own):
//!
//! - [`parameters`]: the parameter protocol over the one parameter table;
//! - [`commands`]: COMMAND_LONG and COMMAND_INT, one COMMAND_ACK each, before any message asked for;
//! - [`telemetry`]: the streams and their rates, HEARTBEAT, SYS_STATUS, HOME_POSITION, modes;
//! - [`mission`]: the mission protocol for a vehicle without missions (an empty mission list);
//! - [`ftp`]: MAVLink FTP, read-only, serving the files of [`metadata`]: the packed parameters
//!   and the component metadata JSON generated from the parameter table.
//!
//! [`Gcs`] ties them together: [`Gcs::handle`] takes one decoded message (with the sender's
//! header and whether its signature verified) and queues the replies; [`Gcs::due`] queues the
//! telemetry due at the wall-clock instant it is given. The daemon loop owns the sockets and
//! sends the queue to every ground station.
//!
//! Identity: system 1, component 1 (MAV_COMP_ID_AUTOPILOT1), HEARTBEAT 1 Hz as
//! MAV_TYPE_FIXED_WING / MAV_AUTOPILOT_GENERIC. base_mode has SAFETY_ARMED while the controller
//! is engaged (HIL_ENABLED and CUSTOM_MODE_ENABLED always); system_status is ACTIVE when engaged
//! with the vehicle link alive, STANDBY when disengaged, CRITICAL when engaged and the link is
//! lost.

pub mod commands;
pub mod ftp;
pub mod metadata;
pub mod mission;
pub mod parameters;
pub mod telemetry;

use std::path::PathBuf;
use std::time::Instant;

use sim_bridge::wire::dialect::*;
use sim_bridge::wire::GeoOrigin;

use super::vehicle::VehicleCore;
use crate::params;
use commands::Command;
use metadata::Metadata;
use parameters::SetOutcome;
use telemetry::Telemetry;

pub use telemetry::status_message;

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
    /// With signing on: unsigned reads (parameter reads, lists, missions, FTP, telemetry
    /// requests) are allowed.
    pub allow_unsigned_reads: bool,
    /// Signing is on: unsigned writes, setpoints and commands are refused.
    pub signing: bool,
    /// Geodetic origin of the flat Earth (GLOBAL_POSITION_INT, HOME_POSITION).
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
    /// Mission-protocol messages answered.
    pub mission: u64,
    /// MAVLink FTP requests answered.
    pub ftp: u64,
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

/// The files the FTP server serves: the packed parameters (their values when opened) and the
/// metadata JSON.
struct VehicleFiles<'a> {
    metadata: &'a Metadata,
    settings: crate::control::aircraft::AircraftSettings,
}

impl ftp::Files for VehicleFiles<'_> {
    fn list(&self, dir: &str) -> Option<Vec<(String, Option<u32>)>> {
        let file = |path: &str| {
            let name = path.rsplit('/').next().unwrap_or(path).to_string();
            (name, self.open(path).map(|d| d.len() as u32))
        };
        match dir {
            "" => Some(vec![("@PARAM".into(), None), ("@META".into(), None)]),
            "@PARAM" => Some(vec![file(metadata::PARAM_PCK)]),
            "@META" => Some(vec![file(metadata::GENERAL_PATH), file(metadata::PARAMETER_PATH)]),
            _ => None,
        }
    }

    fn open(&self, path: &str) -> Option<Vec<u8>> {
        let (file, query) = path.split_once('?').unwrap_or((path, ""));
        match file {
            metadata::PARAM_PCK => {
                Some(metadata::param_pck(&self.settings, query.split('&').any(|q| q == "withdefaults=1")))
            }
            metadata::GENERAL_PATH => Some(self.metadata.general.clone()),
            metadata::PARAMETER_PATH => Some(self.metadata.parameter.clone()),
            _ => None,
        }
    }
}

/// The ground-station service (see the module docs).
#[derive(Debug)]
pub struct Gcs {
    config: GcsConfig,
    telemetry: Telemetry,
    metadata: Metadata,
    ftp: ftp::FtpServer,
    outbox: Vec<Outgoing>,
    stats: GcsStats,
    link_alive: bool,
    boot: Instant,
    /// Parameter saves, on a writer thread (coalesced, atomic); none without a params file.
    persister: Option<params::persist::Persister>,
}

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
        let persister = config.params_file.clone().and_then(|p| {
            params::persist::Persister::start(p.clone())
                .map_err(|e| tracing::error!("{}: no parameter writer thread, writes not saved: {e}", p.display()))
                .ok()
        });
        Gcs {
            persister,
            telemetry: Telemetry::new(config.origin, now),
            config,
            metadata: Metadata::new(),
            ftp: ftp::FtpServer::new(),
            outbox: Vec::with_capacity(128),
            stats: GcsStats::default(),
            link_alive: false,
            boot: now,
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
        self.telemetry.next_due()
    }

    /// Queues the telemetry due at `now` (and a STATUSTEXT for each parameter save that failed).
    pub fn due(&mut self, now: Instant, core: &VehicleCore) {
        let failed: Vec<String> =
            self.persister.iter().flat_map(|w| w.outcomes()).filter_map(Result::err).map(|e| e.to_string()).collect();
        for e in failed {
            tracing::warn!("parameter applied but not saved: {e}");
            self.statustext(MavSeverity::MAV_SEVERITY_ERROR, &format!("param not saved: {e}"));
        }
        let mut msgs = Vec::new();
        self.telemetry.due(now, core, self.link_alive, &mut msgs);
        self.outbox.extend(msgs.into_iter().map(Outgoing::Msg));
    }

    fn push(&mut self, m: MavMessage) {
        self.outbox.push(Outgoing::Msg(m));
    }

    fn for_us(&self, system: u8, component: u8) -> bool {
        (system == 0 || system == self.config.system_id) && (component == 0 || component == self.config.component_id)
    }

    fn ack(&mut self, command: MavCmd, result: MavResult, header: &MavHeader) {
        self.stats.commands += 1;
        self.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: header.system_id as u8,
            target_component: header.component_id,
        }));
    }

    /// Answers a COMMAND_LONG or COMMAND_INT whose command this dialect does not know (the
    /// codec reports those apart): COMMAND_ACK UNSUPPORTED, with the raw command number, signed
    /// or not (it is unsupported either way).
    pub fn unsupported_command(
        &mut self,
        command: u16,
        target_system: u8,
        target_component: u8,
        header: &MavHeader,
        _signed: bool,
    ) {
        if !self.for_us(target_system, target_component) {
            return;
        }
        self.stats.commands += 1;
        self.outbox.push(Outgoing::UnsupportedAck {
            command,
            target_system: header.system_id as u8,
            target_component: header.component_id,
        });
    }

    /// Handles a frame with a good CRC that the dialect could not decode (an enum value it does
    /// not know): a COMMAND_INT with an unknown command is answered UNSUPPORTED, a PARAM_SET
    /// with a param_type outside MAV_PARAM_TYPE (0, 255: values are REAL32 anyway) is handled as
    /// a REAL32 write. Anything else is ignored.
    pub fn handle_undecodable(&mut self, header: &MavHeader, raw: &[u8], signed: bool, core: &mut VehicleCore) {
        let Some((id, p)) = sim_bridge::wire::raw_payload(raw) else { return };
        self.stats.messages += 1;
        if id == COMMAND_INT_DATA::ID {
            // Wire order: param1..4, x, y, z (7 × 4 bytes), command u16, target system, component.
            let command = u16::from_le_bytes([p[28], p[29]]);
            self.unsupported_command(command, p[30], p[31], header, signed);
        } else if id == PARAM_SET_DATA::ID {
            let (value, system, component, name) = parameters::raw_param_set(&p);
            if self.for_us(system, component) {
                self.param_set(&name, value, signed, core);
            }
        }
    }

    /// Handles one message from a ground station. `signed`: its MAVLink 2 signature verified.
    pub fn handle(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage, signed: bool, core: &mut VehicleCore) {
        self.stats.messages += 1;
        let unsigned_blocked = self.config.signing && !signed;
        let reads_blocked = unsigned_blocked && !self.config.allow_unsigned_reads;
        match msg {
            MavMessage::PARAM_REQUEST_LIST(m)
                if self.for_us(m.target_system, m.target_component) && self.read_allowed(reads_blocked) =>
            {
                let mut out = Vec::with_capacity(params::table().len());
                parameters::list(&parameters::settings_of(core), &mut out);
                self.outbox.extend(out.into_iter().map(Outgoing::Msg));
            }
            MavMessage::PARAM_REQUEST_READ(m)
                if self.for_us(m.target_system, m.target_component) && self.read_allowed(reads_blocked) =>
            {
                match parameters::read(m, &parameters::settings_of(core)) {
                    Ok(v) => self.push(v),
                    Err(e) => self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &e),
                }
            }
            MavMessage::PARAM_SET(m) if self.for_us(m.target_system, m.target_component) => {
                let name = m.param_id.to_str().unwrap_or("").to_string();
                self.param_set(&name, m.param_value, signed, core);
            }
            MavMessage::CFBS_SETPOINT(m) if self.for_us(m.target_system, m.target_component) => {
                if unsigned_blocked {
                    self.stats.unsigned_refused += 1;
                    self.statustext(MavSeverity::MAV_SEVERITY_WARNING, "unsigned setpoint refused: signing is on");
                    return;
                }
                let v = [m.alpha, m.beta, m.mu, m.airspeed].map(f64::from);
                match commands::apply_setpoint(core, v, false) {
                    Ok(()) => self.stats.setpoints += 1,
                    Err(e) => self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &e),
                }
            }
            MavMessage::COMMAND_LONG(m) if self.for_us(m.target_system, m.target_component) => {
                self.command(now, &Command::from_long(m), header, signed, core);
            }
            MavMessage::COMMAND_INT(m) if self.for_us(m.target_system, m.target_component) => {
                self.command(now, &Command::from_int(m), header, signed, core);
            }
            MavMessage::TIMESYNC(m) if m.tc1 == 0 => {
                let now_ns = now.duration_since(self.boot).as_nanos() as i64;
                self.push(MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: now_ns,
                    ts1: m.ts1,
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                }));
            }
            m if mission::is_mission(m) && for_us_msg(self, m) && self.read_allowed(reads_blocked) => {
                self.stats.mission += 1;
                if let Some(answer) = mission::handle(header, m) {
                    self.push(answer);
                }
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(m)
                if self.for_us(m.target_system, m.target_component) && self.read_allowed(reads_blocked) =>
            {
                self.stats.ftp += 1;
                let files = VehicleFiles { metadata: &self.metadata, settings: parameters::settings_of(core) };
                let client = (header.system_id as u8, header.component_id);
                let replies = self.ftp.handle(client, now, &m.payload, &files);
                for payload in replies {
                    self.push(MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                        target_network: 0,
                        target_system: header.system_id as u8,
                        target_component: header.component_id,
                        payload,
                    }));
                }
            }
            _ => {}
        }
    }

    /// False (and counted) when an unsigned read is refused.
    fn read_allowed(&mut self, blocked: bool) -> bool {
        if blocked {
            self.stats.unsigned_refused += 1;
        }
        !blocked
    }

    fn command(&mut self, now: Instant, cmd: &Command, header: &MavHeader, signed: bool, core: &mut VehicleCore) {
        if self.config.signing && !signed {
            self.stats.unsigned_refused += 1;
            self.ack(cmd.command, MavResult::MAV_RESULT_DENIED, header);
            self.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("unsigned command {} refused: signing is on", cmd.command as u32),
            );
            return;
        }
        let mut ctx = commands::Context {
            telemetry: &mut self.telemetry,
            metadata: &self.metadata,
            core,
            link_alive: self.link_alive,
            now,
        };
        let answer = commands::handle(cmd, &mut ctx);
        if answer.setpoint {
            self.stats.setpoints += 1;
        }
        self.ack(cmd.command, answer.result, header);
        self.outbox.extend(answer.messages.into_iter().map(Outgoing::Msg));
        if let Some((severity, text)) = answer.text {
            self.statustext(severity, &text);
        }
    }

    fn param_set(&mut self, name: &str, value: f32, signed: bool, core: &mut VehicleCore) {
        let outcome = if self.config.signing && !signed {
            self.stats.unsigned_refused += 1;
            SetOutcome::Refused {
                index: params::find(name).map(|(i, _)| i),
                reason: format!("unsigned PARAM_SET {name} refused: signing is on"),
            }
        } else {
            parameters::set(name, value, core)
        };
        let index = match outcome {
            SetOutcome::Unchanged { index } => index,
            SetOutcome::Applied { index, value } => {
                self.stats.param_writes += 1;
                // Saved on the writer thread (coalesced); failures come back through `due`.
                if let Some(w) = &self.persister {
                    w.save(params::table()[index].name, value);
                }
                index
            }
            SetOutcome::Refused { index, reason } => {
                self.stats.param_refused += 1;
                tracing::warn!("PARAM_SET {name} = {value}: {reason}");
                self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &reason);
                match index {
                    Some(i) => i,
                    None => return,
                }
            }
        };
        self.push(parameters::value(index, &parameters::settings_of(core)));
    }
}

/// The mission message is addressed to us.
#[allow(deprecated)] // MISSION_ITEM, MISSION_REQUEST
fn for_us_msg(g: &Gcs, m: &MavMessage) -> bool {
    let (s, c) = match m {
        MavMessage::MISSION_REQUEST_LIST(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_COUNT(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_ITEM_INT(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_ITEM(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_CLEAR_ALL(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_REQUEST_INT(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_REQUEST(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_ACK(m) => (m.target_system, m.target_component),
        _ => return false,
    };
    g.for_us(s, c)
}

#[cfg(test)]
#[allow(deprecated)] // PROTOCOL_VERSION
pub(crate) mod tests {
    use super::*;
    use crate::scenario::runner::{self, RunOptions};

    /// A core flying the bundled paper scenario's trim (no state received yet).
    pub(crate) fn core() -> VehicleCore {
        let airframe = sim_bridge::airframe::Airframe::f16();
        let plan = sim_bridge::scenario::Scenario::parse(crate::cli::PAPER_SCENARIO, "paper.toml").expect("scenario");
        let (_, trim) = runner::plant_for(&plan, &airframe).expect("trim");
        let opts =
            RunOptions { settings: Default::default(), pid: Default::default(), baseline: runner::Baseline::None };
        runner::core_for(&plan, &airframe, &opts, trim).expect("core")
    }

    const QGC: MavHeader = MavHeader { system_id: 255, component_id: 190, sequence: 0 };

    fn msgs(g: &mut Gcs) -> Vec<MavMessage> {
        g.drain()
            .filter_map(|o| match o {
                Outgoing::Msg(m) => Some(m),
                Outgoing::UnsupportedAck { .. } => None,
            })
            .collect()
    }

    fn request(id: u32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            param1: id as f32,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    #[test]
    fn the_ack_goes_out_before_the_message_and_command_int_is_answered_too() {
        let mut c = core();
        let now = Instant::now();
        let mut g = Gcs::new(GcsConfig::default(), now);
        g.handle(now, &QGC, &request(AUTOPILOT_VERSION_DATA::ID), false, &mut c);
        let out = msgs(&mut g);
        assert!(matches!(&out[..], [MavMessage::COMMAND_ACK(a), MavMessage::AUTOPILOT_VERSION(_)]
            if a.result == MavResult::MAV_RESULT_ACCEPTED && a.target_system == 255 && a.target_component == 190));
        let int = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            param1: PROTOCOL_VERSION_DATA::ID as f32,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        g.handle(now, &QGC, &int, false, &mut c);
        assert!(matches!(&msgs(&mut g)[..], [MavMessage::COMMAND_ACK(a), MavMessage::PROTOCOL_VERSION(_)]
            if a.result == MavResult::MAV_RESULT_ACCEPTED));
    }

    #[test]
    fn an_undecodable_param_set_gets_a_param_value_and_an_unknown_command_int_an_ack() {
        let mut c = core();
        let now = Instant::now();
        let mut g = Gcs::new(GcsConfig::default(), now);
        let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 11.0,
            target_system: 1,
            target_component: 1,
            param_id: mavlink_core::types::CharArray::from("CFBS_K1_B"),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        for param_type in [0u8, 255] {
            let mut buf = [0u8; sim_bridge::wire::MAX_FRAME_LEN];
            let n = sim_bridge::wire::encode(&QGC, &set, &mut buf);
            // param_type is the payload's last byte (offset 22): patch it and redo the CRC.
            buf[10 + 22] = param_type;
            let crc = mavlink_core::calculate_crc(&buf[1..10 + 23], PARAM_SET_DATA::EXTRA_CRC);
            buf[33..35].copy_from_slice(&crc.to_le_bytes());
            g.handle_undecodable(&QGC, &buf[..n], false, &mut c);
            let Some(MavMessage::PARAM_VALUE(v)) = msgs(&mut g).pop() else { panic!("no PARAM_VALUE") };
            assert_eq!((v.param_id.to_str().expect("utf-8"), v.param_value), ("CFBS_K1_B", 11.0));
        }
        assert_eq!(parameters::settings_of(&c).k1[1], 11.0);
    }

    #[test]
    fn qgc_connect_requests_all_get_answers() {
        let mut c = core();
        let now = Instant::now();
        let mut g = Gcs::new(GcsConfig::default(), now);
        let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 0,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        g.handle(now, &QGC, &list, false, &mut c);
        assert!(matches!(&msgs(&mut g)[..], [MavMessage::MISSION_COUNT(m)] if m.count == 0));
        // The FTP download of the general metadata the COMPONENT_METADATA names.
        g.handle(now, &QGC, &request(COMPONENT_METADATA_DATA::ID), false, &mut c);
        let Some(MavMessage::COMPONENT_METADATA(cm)) = msgs(&mut g).pop() else { panic!() };
        let path = cm.uri.to_str().expect("utf-8").trim_start_matches("mftp://").to_string();
        let mut open = ftp::Packet {
            seq: 0,
            session: 0,
            opcode: ftp::op::OPEN_FILE_RO,
            size: 0,
            req_opcode: 0,
            burst_complete: 0,
            offset: 0,
            data: path.into_bytes(),
        };
        let ftp_msg = |p: &ftp::Packet| {
            MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: 1,
                target_component: 1,
                payload: p.encode(),
            })
        };
        g.handle(now, &QGC, &ftp_msg(&open), false, &mut c);
        let Some(MavMessage::FILE_TRANSFER_PROTOCOL(r)) = msgs(&mut g).pop() else { panic!() };
        let r = ftp::Packet::parse(&r.payload);
        assert_eq!(r.opcode, ftp::op::ACK);
        let size = u32::from_le_bytes(r.data[..4].try_into().expect("size")) as usize;
        open.opcode = ftp::op::BURST_READ_FILE;
        open.data.clear();
        g.handle(now, &QGC, &ftp_msg(&open), false, &mut c);
        let mut file = Vec::new();
        for m in msgs(&mut g) {
            let MavMessage::FILE_TRANSFER_PROTOCOL(r) = m else { panic!() };
            file.extend_from_slice(&ftp::Packet::parse(&r.payload).data);
        }
        assert_eq!(file.len(), size);
        assert_eq!(crc32fast::hash(&file), cm.file_crc);
    }
}
