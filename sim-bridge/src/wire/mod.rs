//! MAVLink for the simulator and the controller: the generated cfbs dialect ([`dialect`]),
//! a datagram codec ([`decode_datagram`], [`encode`]), the HIL messages in PX4 SITL
//! conventions ([`hil_state_quaternion`], [`vehicle_state`], [`hil_actuator_controls`], ...) and
//! the simulator-truth message ([`sim_truth`]).
//!
//! Everything is a pure function over byte slices and message structs: sockets, peers and
//! sequence numbers belong to the daemons.

pub mod codec;
pub mod dialect;
pub mod hil;
pub mod truth;

pub use codec::{
    decode_datagram, decode_frames, encode, encode_signed, frame_is_signed, raw_command_long, raw_payload,
    signature_valid, CodecStats, Frame, MAX_FRAME_LEN,
};
pub use hil::{
    hil_actuator_controls, hil_sensor, hil_state_and_sensor, hil_state_quaternion, surfaces_from_actuator_controls,
    vehicle_state, GeoOrigin, VehicleState, SURFACE_SCALE_RAD,
};
pub use mavlink_core::{SigningConfig, SigningData};
pub use truth::{f32x3, sim_time_usec, sim_truth, vec3};

/// A message that cannot be turned into simulator or controller quantities.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// A field that must be finite is not.
    #[error("{message}: non-finite {field}")]
    NonFinite {
        /// Message name.
        message: &'static str,
        /// Field name.
        field: &'static str,
    },
    /// The attitude quaternion is too far from unit norm to be trusted.
    #[error("{message}: attitude quaternion norm {norm} is off 1 by more than 1e-3")]
    NonUnitQuaternion {
        /// Message name.
        message: &'static str,
        /// Its norm.
        norm: f64,
    },
    /// A surface limit is not finite and positive.
    #[error("surface limit {index} is {value} rad; it must be finite and positive")]
    BadLimit {
        /// 0 aileron, 1 elevator, 2 rudder.
        index: usize,
        /// The value given.
        value: f64,
    },
}
