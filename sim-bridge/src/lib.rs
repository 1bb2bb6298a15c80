//! `sim-bridge`: the bundled aircraft — a nonlinear 6-DOF F-16 (Stevens & Lewis)
//! on a flat Earth, and its MAVLink HIL endpoint.
//!
//! # Layout
//! - [`airframe`]: the airframe file, tables, atmosphere, engine, aerodynamics,
//!   wind-axis quantities and the strict-feedback f1, g1, g1⁻¹, f2, g2.
//! - [`dynamics`]: rigid-body equations (quaternion attitude, NED) and the book's
//!   13-state view.
//! - [`sim`]: the executive — actuators, disturbances, integrator, state delay.
//! - [`trim`]: level, turning and pull-up trim.
//! - [`scenario`]: scenario files (setpoint program, plant, initial condition).
//! - [`cli`]: the `sim-bridge` command line (the binary is a thin wrapper).
//! - [`wire`]: MAVLink — the generated cfbs dialect, the datagram codec and the HIL messages.
//! - [`hil`]: the HIL endpoint over UDP (`sim-bridge run`): lockstep and real-time pacing.
//! - [`bench`]: the open-loop frame-rate benchmark (`examples/sim_speed.rs`, `cfbs bench`).
//!
//! SI units and radians at every public interface.

pub mod airframe;
pub mod bench;
pub mod cli;
pub mod dynamics;
pub mod hil;
pub mod scenario;
pub mod sim;
pub mod trim;
pub mod wire;
