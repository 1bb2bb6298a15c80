//! The simulator-truth message (CFBS_SIM_TRUTH) and small conversions shared by the cfbs
//! messages.

use nalgebra::Vector3;

use super::dialect::CFBS_SIM_TRUTH_DATA;
use crate::sim::Observation;

/// Sim time `t_s` (s) in whole microseconds, rounded (negative and NaN give 0).
pub fn sim_time_usec(t_s: f64) -> u64 {
    (t_s * 1e6).round().max(0.0) as u64
}

/// A vector as the `float[3]` of a message.
pub fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

/// A message's `float[3]` as a vector.
pub fn vec3(a: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(a[0]), f64::from(a[1]), f64::from(a[2]))
}

/// CFBS_SIM_TRUTH from the truth `now` (at sim time `time_usec`) and the observation `sent`
/// whose state went out in the accompanying HIL_STATE_QUATERNION (at `state_time_usec`; the
/// same observation as `now` when the simulator does not delay the state). The "now" fields
/// come from `now`; x1_dot, x2_dot and the disturbance from `sent`. `lockstep`: the simulator
/// waits for the answer to this state before its next frame (the controller echoes it in
/// HIL_ACTUATOR_CONTROLS.flags bit 0).
pub fn sim_truth(
    now: &Observation,
    time_usec: u64,
    sent: &Observation,
    state_time_usec: u64,
    lockstep: bool,
) -> CFBS_SIM_TRUTH_DATA {
    CFBS_SIM_TRUTH_DATA {
        time_usec,
        x1: [now.wind.alpha_rad as f32, now.wind.beta_rad as f32, now.wind.mu_rad as f32],
        x2: f32x3(&now.body.omega_b_radps),
        airspeed: now.body.vt_mps() as f32,
        surfaces: f32x3(&now.surfaces.to_vector()),
        throttle: now.throttle as f32,
        state_time_usec,
        x1_dot: f32x3(&sent.x1_dot),
        x2_dot: f32x3(&sent.x2_dot),
        disturbance_x1: f32x3(&sent.disturbance.x1),
        disturbance_x2: f32x3(&sent.disturbance.x2),
        lockstep: u8::from(lockstep),
    }
}
