//! The daemon's link layer: telemetry logs (and, with the ground-station issue, the
//! UDP peer table and signing).

pub mod peers;
pub mod probe;
pub mod signing;
pub mod tlog;

pub use peers::{EndpointSpec, GcsLink};
pub use tlog::{TlogError, TlogWriter};
