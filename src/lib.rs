//! `cfbs`: adaptive command-filtered block backstepping (CFBS) with RBF neural networks,
//! an inner-loop flight-control companion process that speaks MAVLink.
//!
//! # Layout
//! - [`control`]: pure math, no I/O, no clock, no allocation per step: RBF networks, the
//!   second-order command filter, the reference prefilter, the compensator ξ, σ-modified
//!   adaptation with a Frobenius-norm projection, and the n-block backstepping core.
//! - [`params`]: the one parameter table (name, default, range, unit, doc) and its TOML files.
//! - [`scenario`]: scenario programs, the deterministic in-process runner, metrics, reports,
//!   and `cfbs demo` (the daemon flying sim-bridge over loopback UDP).
//! - [`campaign`]: many scenario runs (grids and Monte Carlo draws over the plant) on all
//!   cores, sharded for clusters, merged, summarised per controller.
//! - [`daemon`]: the vehicle loop's pure core with the link guard, what it flies (controller
//!   choice, trim, setpoint program), the ground-station protocol (`daemon::gcs`, one pure
//!   handler per microservice: parameters, commands, telemetry, mission, MAVLink FTP, component
//!   metadata), and the `Daemon` loop (tokio).
//! - [`link`]: the daemon's link layer: ground-station endpoints and peers, signing, telemetry
//!   logs.
//! - [`bench`]: `cfbs bench`, every performance figure with its anchor, in one run.
//! - [`cli`]: the command line (the binary is a thin wrapper).
//!
//! The simulated aircraft, its nominal model and the wire live in [`sim_bridge`].

pub mod bench;
pub mod campaign;
pub mod cli;
pub mod control;
pub mod daemon;
pub mod link;
pub mod params;
pub mod scenario;
