//! The daemon's link layer: telemetry logs (and, with the ground-station issue, the
//! UDP peer table and signing).

pub mod tlog;

pub use tlog::{TlogError, TlogWriter};
