//! `cfbs`: adaptive command-filtered block backstepping (CFBS) with RBF neural networks,
//! an inner-loop flight-control companion process that speaks MAVLink.
//!
//! # Layout
//! - [`control`]: pure math, no I/O, no clock, no allocation per step: RBF networks, the
//!   second-order command filter, the reference prefilter, the compensator ξ, σ-modified
//!   adaptation with a Frobenius-norm projection, and the n-block backstepping core.
//!
//! The simulated aircraft, its nominal model and the wire live in [`sim_bridge`].

pub mod cli;
pub mod control;
pub mod link;
pub mod params;
pub mod scenario;
