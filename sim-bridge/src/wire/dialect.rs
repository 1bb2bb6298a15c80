//! The project's MAVLink dialect, generated at build time by mavlink-bindgen (with MAVLink 2
//! message extensions) from `message_definitions/cfbs.xml`, which includes common.xml,
//! standard.xml and minimal.xml.
//!
//! Everything of the generated `cfbs` module is re-exported here: [`MavMessage`], every
//! `*_DATA` struct, every enum and bitflags type, plus the mavlink-core types needed to use them.
//!
//! The cfbs messages: [`CFBS_SETPOINT_DATA`] (52000), [`CFBS_STATUS_DATA`] (52001),
//! [`CFBS_SIM_TRUTH_DATA`] (52002); the bit names of `CFBS_STATUS.flags` and `.saturated` are
//! [`CfbsStatusFlags`] and [`CfbsSaturationFlags`] (the fields themselves are plain `u8`).
//!
//! Beware: the generated `Default` of a bitflags type is its *first* flag, not empty (for
//! instance `MavModeFlag::default()` is `MAV_MODE_FLAG_SAFETY_ARMED` and
//! `HilActuatorControlsFlags::default()` is `LOCKSTEP`), so `..Default::default()` on a message
//! with bitflags fields sets bits. Set such fields explicitly.

#[allow(
    missing_docs,
    missing_debug_implementations,
    unused_imports,
    unused_qualifications,
    non_upper_case_globals,
    clippy::all,
    clippy::pedantic,
    clippy::nursery,
    clippy::unwrap_used,
    clippy::dbg_macro,
    clippy::todo
)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/mod.rs"));
}

pub use generated::cfbs::*;
pub use mavlink_core::{MavHeader, MavlinkVersion, Message, MessageData};
