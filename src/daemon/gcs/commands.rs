//! The command protocol: COMMAND_LONG and COMMAND_INT through one handler; every command gets
//! exactly one COMMAND_ACK, sent before the message a command asks for.
//!
//! A command with a non-finite parameter is DENIED (except the setpoint command, where NaN
//! keeps a channel and only ±∞ is refused); unknown commands are UNSUPPORTED.

// QGroundControl 4.x/5.0 still asks for PROTOCOL_VERSION and COMPONENT_INFORMATION (deprecated).
#![allow(deprecated)]

use std::time::Instant;

use sim_bridge::wire::dialect::*;

use super::metadata::Metadata;
use super::telemetry::{available_mode, Mode, Telemetry};
use crate::control::aircraft::Setpoint;
use crate::daemon::vehicle::VehicleCore;

/// A command from COMMAND_LONG or COMMAND_INT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The command.
    pub command: MavCmd,
    /// param1..param7 (for COMMAND_INT: param1..4, x, y, z; x and y as f32).
    pub params: [f32; 7],
}

impl Command {
    /// From a COMMAND_LONG.
    pub fn from_long(m: &COMMAND_LONG_DATA) -> Self {
        Command { command: m.command, params: [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7] }
    }

    /// From a COMMAND_INT.
    pub fn from_int(m: &COMMAND_INT_DATA) -> Self {
        Command { command: m.command, params: [m.param1, m.param2, m.param3, m.param4, m.x as f32, m.y as f32, m.z] }
    }
}

/// What a command changes and reads.
#[derive(Debug)]
pub struct Context<'a> {
    /// The streams (REQUEST_MESSAGE, SET_MESSAGE_INTERVAL).
    pub telemetry: &'a mut Telemetry,
    /// The metadata files (COMPONENT_METADATA).
    pub metadata: &'a Metadata,
    /// The vehicle.
    pub core: &'a mut VehicleCore,
    /// The vehicle link is alive.
    pub link_alive: bool,
    /// Now.
    pub now: Instant,
}

/// The answer to one command: the ACK's result, then the messages, then a STATUSTEXT.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// COMMAND_ACK result.
    pub result: MavResult,
    /// Sent after the ACK.
    pub messages: Vec<MavMessage>,
    /// A STATUSTEXT (refusal causes, engage/disengage).
    pub text: Option<(MavSeverity, String)>,
    /// A setpoint was applied.
    pub setpoint: bool,
}

impl Answer {
    fn result(result: MavResult) -> Self {
        Answer { result, messages: Vec::new(), text: None, setpoint: false }
    }

    fn with(message: MavMessage) -> Self {
        Answer { messages: vec![message], ..Self::result(MavResult::MAV_RESULT_ACCEPTED) }
    }

    fn denied(text: String) -> Self {
        Answer { text: Some((MavSeverity::MAV_SEVERITY_WARNING, text)), ..Self::result(MavResult::MAV_RESULT_DENIED) }
    }
}

/// Handles one command.
#[allow(deprecated)] // MAVProxy and older ground stations still send the superseded requests
pub fn handle(cmd: &Command, ctx: &mut Context<'_>) -> Answer {
    use MavCmd::*;
    let p = &cmd.params;
    let supported = matches!(
        cmd.command,
        MAV_CMD_COMPONENT_ARM_DISARM
            | MAV_CMD_REQUEST_MESSAGE
            | MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
            | MAV_CMD_REQUEST_PROTOCOL_VERSION
            | MAV_CMD_GET_HOME_POSITION
            | MAV_CMD_GET_MESSAGE_INTERVAL
            | MAV_CMD_SET_MESSAGE_INTERVAL
            | MAV_CMD_USER_1
    );
    if !supported {
        return Answer::result(MavResult::MAV_RESULT_UNSUPPORTED);
    }
    // The setpoint command keeps a channel on NaN; every other parameter must be finite.
    let nan_keeps = if cmd.command == MAV_CMD_USER_1 { 4 } else { 0 };
    if let Some(i) = (0..7).find(|&i| if i < nan_keeps { p[i].is_infinite() } else { !p[i].is_finite() }) {
        return Answer::denied(format!("{:?} denied: param{} is {}", cmd.command, i + 1, p[i]));
    }
    match cmd.command {
        MAV_CMD_COMPONENT_ARM_DISARM => {
            let engage = if p[0] == 1.0 {
                true
            } else if p[0] == 0.0 {
                false
            } else {
                return Answer::denied(format!("ARM_DISARM denied: param1 must be 0 or 1, got {}", p[0]));
            };
            ctx.core.set_engaged(engage);
            let text = if engage { "controller engaged" } else { "controller disengaged: trim" };
            Answer {
                text: Some((MavSeverity::MAV_SEVERITY_INFO, text.into())),
                ..Answer::result(MavResult::MAV_RESULT_ACCEPTED)
            }
        }
        MAV_CMD_REQUEST_MESSAGE => request_message(p[0], p[1], ctx),
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => Answer::with(autopilot_version()),
        MAV_CMD_REQUEST_PROTOCOL_VERSION => Answer::with(protocol_version()),
        MAV_CMD_GET_HOME_POSITION => Answer::with(ctx.telemetry.home_position()),
        MAV_CMD_GET_MESSAGE_INTERVAL => request_message(MESSAGE_INTERVAL_DATA::ID as f32, p[0], ctx),
        MAV_CMD_SET_MESSAGE_INTERVAL => Answer::result(ctx.telemetry.set_interval(ctx.now, p[0], p[1])),
        MAV_CMD_USER_1 => match apply_setpoint(ctx.core, [p[0], p[1], p[2], p[3]].map(f64::from), true) {
            Ok(()) => Answer { setpoint: true, ..Answer::result(MavResult::MAV_RESULT_ACCEPTED) },
            Err(e) => Answer::denied(e),
        },
        _ => Answer::result(MavResult::MAV_RESULT_UNSUPPORTED),
    }
}

/// MAV_CMD_REQUEST_MESSAGE(id, param2).
fn request_message(id: f32, param2: f32, ctx: &mut Context<'_>) -> Answer {
    if !(id >= 0.0 && id.fract() == 0.0 && id <= u32::MAX as f32) {
        return Answer::denied(format!("REQUEST_MESSAGE denied: {id} is not a message id"));
    }
    let id = id as u32;
    let ms = ctx.telemetry.time_boot_ms(ctx.now);
    match id {
        AUTOPILOT_VERSION_DATA::ID => Answer::with(autopilot_version()),
        PROTOCOL_VERSION_DATA::ID => Answer::with(protocol_version()),
        COMPONENT_METADATA_DATA::ID => Answer::with(ctx.metadata.component_metadata(ms)),
        COMPONENT_INFORMATION_DATA::ID => Answer::with(ctx.metadata.component_information(ms)),
        MESSAGE_INTERVAL_DATA::ID if (0.0..=f32::from(u16::MAX)).contains(&param2) && param2.fract() == 0.0 => {
            Answer::with(ctx.telemetry.interval_message(param2 as u16))
        }
        AVAILABLE_MODES_DATA::ID => {
            // param2: the mode's 1-based index, 0 for all of them.
            let all: Vec<MavMessage> = if param2 == 0.0 {
                (1..=Mode::ALL.len() as u8).filter_map(available_mode).collect()
            } else if param2.fract() == 0.0 && (1.0..=255.0).contains(&param2) {
                available_mode(param2 as u8).into_iter().collect()
            } else {
                Vec::new()
            };
            if all.is_empty() {
                return Answer::denied(format!("AVAILABLE_MODES denied: no mode {param2}"));
            }
            Answer { messages: all, ..Answer::result(MavResult::MAV_RESULT_ACCEPTED) }
        }
        _ => match ctx.telemetry.message(id, ctx.now, ctx.core, ctx.link_alive) {
            Some(m) => Answer::with(m),
            // A vehicle message before the first vehicle state: ask again later.
            None if ctx.telemetry.is_stream(id) => Answer::result(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
            None => Answer::result(MavResult::MAV_RESULT_UNSUPPORTED),
        },
    }
}

/// Applies a setpoint [α, β, μ, V] (angles in deg if `degrees`, else rad): NaN keeps a channel,
/// ±∞ is refused.
pub fn apply_setpoint(core: &mut VehicleCore, v: [f64; 4], degrees: bool) -> Result<(), String> {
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

/// What we implement, and nothing else: MAVLink 2, C-cast parameter values (every value is a
/// REAL32), COMMAND_INT, MAVLink FTP, and the mission protocol with MISSION_ITEM_INT (an empty
/// mission). No fence or rally (so QGroundControl does not ask for them).
pub fn capabilities() -> MavProtocolCapability {
    MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
}

/// AUTOPILOT_VERSION: [`capabilities`] and the crate version.
pub fn autopilot_version() -> MavMessage {
    let part = |v: &str| v.parse::<u32>().unwrap_or(0);
    let sw = (part(env!("CARGO_PKG_VERSION_MAJOR")) << 24)
        | (part(env!("CARGO_PKG_VERSION_MINOR")) << 16)
        | (part(env!("CARGO_PKG_VERSION_PATCH")) << 8)
        | 0xFF; // FIRMWARE_VERSION_TYPE_OFFICIAL
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: capabilities(),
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

/// PROTOCOL_VERSION as PX4 answers it: MAVLink 2 (200), talks 1 to 2.
pub fn protocol_version() -> MavMessage {
    MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
        version: 200,
        min_version: 100,
        max_version: 200,
        spec_version_hash: [0; 8],
        library_version_hash: [0; 8],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::gcs::tests::core;

    fn run(command: MavCmd, params: [f32; 7], core: &mut VehicleCore) -> Answer {
        let now = Instant::now();
        let mut telemetry = Telemetry::new(Default::default(), now);
        let metadata = Metadata::new();
        let mut ctx = Context { telemetry: &mut telemetry, metadata: &metadata, core, link_alive: true, now };
        handle(&Command { command, params }, &mut ctx)
    }

    fn p(v: &[f32]) -> [f32; 7] {
        let mut a = [0.0; 7];
        a[..v.len()].copy_from_slice(v);
        a
    }

    #[test]
    fn non_finite_parameters_are_denied_with_the_cause() {
        let mut c = core();
        let a = run(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(&[f32::NAN]), &mut c);
        assert_eq!(a.result, MavResult::MAV_RESULT_DENIED);
        assert!(a.text.expect("text").1.contains("param1 is NaN"));
        assert!(c.engaged(), "a NaN did not disengage");
        assert_eq!(run(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(&[0.5]), &mut c).result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(run(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(&[0.0]), &mut c).result, MavResult::MAV_RESULT_ACCEPTED);
        assert!(!c.engaged());
        // The setpoint command: NaN keeps, infinity is denied.
        let keep = p(&[4.0, f32::NAN, f32::NAN, f32::NAN]);
        assert_eq!(run(MavCmd::MAV_CMD_USER_1, keep, &mut c).result, MavResult::MAV_RESULT_ACCEPTED);
        let inf = p(&[f32::INFINITY, 0.0, 0.0, f32::NAN]);
        assert_eq!(run(MavCmd::MAV_CMD_USER_1, inf, &mut c).result, MavResult::MAV_RESULT_DENIED);
        let nan7 = p(&[4.0, 0.0, 0.0, 200.0, 0.0, 0.0, f32::NAN]);
        assert_eq!(run(MavCmd::MAV_CMD_USER_1, nan7, &mut c).result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(run(MavCmd::MAV_CMD_DO_SET_MODE, p(&[f32::NAN]), &mut c).result, MavResult::MAV_RESULT_UNSUPPORTED);
    }

    #[test]
    fn requests_are_accepted_and_answered_with_the_message() {
        let mut c = core();
        let one = |id: u32, p2: f32, c: &mut VehicleCore| {
            let a = run(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(&[id as f32, p2]), c);
            assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED, "message {id}");
            a.messages
        };
        let Some(MavMessage::PROTOCOL_VERSION(v)) = one(300, 0.0, &mut c).pop() else { panic!() };
        assert_eq!((v.version, v.min_version, v.max_version), (200, 100, 200));
        let Some(MavMessage::AUTOPILOT_VERSION(v)) = one(148, 0.0, &mut c).pop() else { panic!() };
        assert!(v.capabilities.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP));
        assert!(!v.capabilities.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE));
        assert!(matches!(one(242, 0.0, &mut c).pop(), Some(MavMessage::HOME_POSITION(_))));
        let Some(MavMessage::MESSAGE_INTERVAL(i)) = one(244, 30.0, &mut c).pop() else { panic!() };
        assert_eq!((i.message_id, i.interval_us), (30, 100_000));
        let Some(MavMessage::MESSAGE_INTERVAL(i)) = one(244, 148.0, &mut c).pop() else { panic!() };
        assert_eq!(i.interval_us, 0, "not a stream");
        let modes = one(435, 0.0, &mut c);
        assert_eq!(modes.len(), 2);
        let Some(MavMessage::COMPONENT_METADATA(m)) = one(397, 0.0, &mut c).pop() else { panic!() };
        assert_eq!(m.uri.to_str().expect("utf-8"), super::super::metadata::GENERAL_URI);
        // Telemetry of the vehicle before its first state: later, not never.
        let a = run(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(&[30.0]), &mut c);
        assert_eq!(a.result, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        let a = run(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(&[12345.0]), &mut c);
        assert_eq!(a.result, MavResult::MAV_RESULT_UNSUPPORTED);
    }
}
