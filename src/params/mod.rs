//! The one parameter table: every tunable of the aircraft controller with its
//! name (the MAVLink param_id, ≤ 16 characters, also the TOML key), default, range,
//! unit and a one-line doc, bound to [`AircraftSettings`] in one place.
//!
//! Values are in the table's units (degrees for angles, as ground stations show
//! them); the binding converts to the SI of the settings. Every value travels as a
//! REAL32 on MAVLink; flags and choices are whole numbers.
//!
//! Parameter files (`params/*.toml`) are flat: `NAME = value`, any subset of the
//! table (the rest keep their defaults). Unknown names, wrong types, non-finite or
//! out-of-range values are refused with file, line and reason; nothing is half-applied.

use std::path::Path;

use toml::Spanned;

pub mod gcs_files;
pub mod persist;
pub mod pid;

pub use gcs_files::{export_parm, export_qgc, import};
pub use persist::persist;

use crate::control::aircraft::{AircraftSettings, NnInput};
use crate::control::pid::PidSettings;
use crate::control::{PrefilterKind, UpdateLaw};

/// How a parameter takes effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Apply {
    /// At the next control step, without resetting the controller.
    Live,
    /// Only when the daemon (re)starts.
    Restart,
}

/// One parameter.
#[derive(Debug, Clone, Copy)]
pub struct ParamDef {
    /// MAVLink param_id and TOML key (≤ 16 characters, upper case).
    pub name: &'static str,
    /// Lowest accepted value (table units).
    pub min: f64,
    /// Highest accepted value (table units).
    pub max: f64,
    /// Unit of the value.
    pub unit: &'static str,
    /// One-line description.
    pub doc: &'static str,
    /// Whole numbers only (flags and choices).
    pub integer: bool,
    /// When a change takes effect.
    pub apply: Apply,
    get: fn(&AircraftSettings) -> f64,
    set: fn(&mut AircraftSettings, f64),
}

impl ParamDef {
    /// The value in `s`, table units.
    pub fn get(&self, s: &AircraftSettings) -> f64 {
        (self.get)(s)
    }

    /// The default (from [`AircraftSettings::default`]), table units.
    pub fn default_value(&self) -> f64 {
        (self.get)(&AircraftSettings::default())
    }

    /// Checks `v` against the range and type; the reason on refusal.
    pub fn check(&self, v: f64) -> Result<(), String> {
        if !v.is_finite() {
            return Err(format!("{} must be a finite number, got {v}", self.name));
        }
        if v < self.min || v > self.max {
            return Err(format!("{} = {v} is outside its range {}..{} {}", self.name, self.min, self.max, self.unit));
        }
        if self.integer && v.fract() != 0.0 {
            return Err(format!("{} takes a whole number, got {v}", self.name));
        }
        Ok(())
    }

    /// The group the parameter belongs to (by its name's prefix), for ground-station displays.
    pub fn group(&self) -> &'static str {
        const GROUPS: [(&str, &str); 15] = [
            ("CFBS_K", "Backstepping gains"),
            ("CFBS_XI", "Neural networks"),
            ("CFBS_GAM", "Neural networks"),
            ("CFBS_SIG", "Neural networks"),
            ("CFBS_WMAX", "Neural networks"),
            ("CFBS_RBF", "Neural networks"),
            ("CFBS_NN", "Neural networks"),
            ("CFBS_UPDATE", "Neural networks"),
            ("CFBS_CF", "Command filter"),
            ("CFBS_SAT", "Command filter"),
            ("CFBS_PF", "Reference prefilter"),
            ("SURF", "Surface limits"),
            ("ENV", "Setpoint envelope"),
            ("SPD", "Airspeed hold"),
            ("CFBS", "Nominal model"),
        ];
        GROUPS.iter().find(|(prefix, _)| self.name.starts_with(prefix)).map_or("Other", |(_, g)| g)
    }

    /// Sets `v` (table units) in `s` after [`ParamDef::check`].
    pub fn set(&self, s: &mut AircraftSettings, v: f64) -> Result<(), String> {
        self.check(v)?;
        (self.set)(s, v);
        Ok(())
    }
}

const D: f64 = std::f64::consts::PI / 180.0;

macro_rules! p {
    ($name:literal, $min:expr, $max:expr, $unit:literal, $doc:literal, |$s:ident| $get:expr, |$t:ident, $v:ident| $set:expr) => {
        ParamDef {
            name: $name,
            min: $min,
            max: $max,
            unit: $unit,
            doc: $doc,
            integer: false,
            apply: Apply::Live,
            get: |$s| $get,
            set: |$t, $v| $set,
        }
    };
}

macro_rules! xi {
    ($name:literal, $field:ident, $i:literal, $doc:literal) => {
        p!($name, 1e-6, 1000.0, "", $doc, |s| s.$field[$i], |s, v| s.$field[$i] = v)
    };
}

fn restart(mut d: ParamDef) -> ParamDef {
    d.apply = Apply::Restart;
    d
}

fn choice(mut d: ParamDef, apply: Apply) -> ParamDef {
    d.integer = true;
    d.apply = apply;
    d
}

/// The table, in its fixed index order (the MAVLink param_index).
pub fn table() -> &'static [ParamDef] {
    static TABLE: std::sync::OnceLock<Vec<ParamDef>> = std::sync::OnceLock::new();
    TABLE.get_or_init(build)
}

fn build() -> Vec<ParamDef> {
    vec![
        p!("CFBS_K1_A", 0.1, 100.0, "1/s", "Outer-loop backstepping gain k1 on alpha", |s| s.k1[0], |s, v| s.k1[0] = v),
        p!("CFBS_K1_B", 0.1, 100.0, "1/s", "Outer-loop backstepping gain k1 on beta", |s| s.k1[1], |s, v| s.k1[1] = v),
        p!("CFBS_K1_M", 0.1, 100.0, "1/s", "Outer-loop backstepping gain k1 on mu", |s| s.k1[2], |s, v| s.k1[2] = v),
        p!("CFBS_K2_P", 0.1, 200.0, "1/s", "Inner-loop backstepping gain k2 on p", |s| s.k2[0], |s, v| s.k2[0] = v),
        p!("CFBS_K2_Q", 0.1, 200.0, "1/s", "Inner-loop backstepping gain k2 on q", |s| s.k2[1], |s, v| s.k2[1] = v),
        p!("CFBS_K2_R", 0.1, 200.0, "1/s", "Inner-loop backstepping gain k2 on r", |s| s.k2[2], |s, v| s.k2[2] = v),
        xi!("CFBS_XI1_0", xi1, 0, "NN1 adaptation gain Xi1, node 0"),
        xi!("CFBS_XI1_1", xi1, 1, "NN1 adaptation gain Xi1, node 1"),
        xi!("CFBS_XI1_2", xi1, 2, "NN1 adaptation gain Xi1, node 2"),
        xi!("CFBS_XI1_3", xi1, 3, "NN1 adaptation gain Xi1, node 3"),
        xi!("CFBS_XI1_4", xi1, 4, "NN1 adaptation gain Xi1, node 4"),
        xi!("CFBS_XI1_5", xi1, 5, "NN1 adaptation gain Xi1, node 5"),
        xi!("CFBS_XI1_6", xi1, 6, "NN1 adaptation gain Xi1, node 6"),
        xi!("CFBS_XI1_7", xi1, 7, "NN1 adaptation gain Xi1, node 7"),
        xi!("CFBS_XI2_0", xi2, 0, "NN2 adaptation gain Xi2, node 0"),
        xi!("CFBS_XI2_1", xi2, 1, "NN2 adaptation gain Xi2, node 1"),
        xi!("CFBS_XI2_2", xi2, 2, "NN2 adaptation gain Xi2, node 2"),
        xi!("CFBS_XI2_3", xi2, 3, "NN2 adaptation gain Xi2, node 3"),
        xi!("CFBS_XI2_4", xi2, 4, "NN2 adaptation gain Xi2, node 4"),
        xi!("CFBS_XI2_5", xi2, 5, "NN2 adaptation gain Xi2, node 5"),
        xi!("CFBS_XI2_6", xi2, 6, "NN2 adaptation gain Xi2, node 6"),
        xi!("CFBS_XI2_7", xi2, 7, "NN2 adaptation gain Xi2, node 7"),
        p!(
            "CFBS_GAM1_A",
            0.0,
            10.0,
            "",
            "NN1 learning gain on the alpha channel (1 = paper)",
            |s| s.nn1_channel_gain[0],
            |s, v| s.nn1_channel_gain[0] = v
        ),
        p!(
            "CFBS_GAM1_B",
            0.0,
            10.0,
            "",
            "NN1 learning gain on the beta channel (1 = paper)",
            |s| s.nn1_channel_gain[1],
            |s, v| s.nn1_channel_gain[1] = v
        ),
        p!(
            "CFBS_GAM1_M",
            0.0,
            10.0,
            "",
            "NN1 learning gain on the mu channel (1 = paper)",
            |s| s.nn1_channel_gain[2],
            |s, v| s.nn1_channel_gain[2] = v
        ),
        p!(
            "CFBS_SIG1X_A",
            0.0,
            1000.0,
            "",
            "NN1 sigma multiplier on the alpha channel (sigma = CFBS_SIGMA1 x this; 1 = paper)",
            |s| s.nn1_channel_sigma[0],
            |s, v| s.nn1_channel_sigma[0] = v
        ),
        p!(
            "CFBS_SIG1X_B",
            0.0,
            1000.0,
            "",
            "NN1 sigma multiplier on the beta channel (sigma = CFBS_SIGMA1 x this; 1 = paper)",
            |s| s.nn1_channel_sigma[1],
            |s, v| s.nn1_channel_sigma[1] = v
        ),
        p!(
            "CFBS_SIG1X_M",
            0.0,
            1000.0,
            "",
            "NN1 sigma multiplier on the mu channel (sigma = CFBS_SIGMA1 x this; 1 = paper)",
            |s| s.nn1_channel_sigma[2],
            |s, v| s.nn1_channel_sigma[2] = v
        ),
        p!(
            "CFBS_GAM2_P",
            0.0,
            10.0,
            "",
            "NN2 learning gain on the p channel (1 = paper)",
            |s| s.nn2_channel_gain[0],
            |s, v| s.nn2_channel_gain[0] = v
        ),
        p!(
            "CFBS_GAM2_Q",
            0.0,
            10.0,
            "",
            "NN2 learning gain on the q channel (1 = paper)",
            |s| s.nn2_channel_gain[1],
            |s, v| s.nn2_channel_gain[1] = v
        ),
        p!(
            "CFBS_GAM2_R",
            0.0,
            10.0,
            "",
            "NN2 learning gain on the r channel (1 = paper)",
            |s| s.nn2_channel_gain[2],
            |s, v| s.nn2_channel_gain[2] = v
        ),
        p!("CFBS_SIGMA1", 0.0, 10.0, "", "NN1 sigma-modification leak", |s| s.sigma1, |s, v| s.sigma1 = v),
        p!("CFBS_SIGMA2", 0.0, 10.0, "", "NN2 sigma-modification leak", |s| s.sigma2, |s, v| s.sigma2 = v),
        p!("CFBS_WMAX", 0.01, 1000.0, "", "Frobenius-norm bound Wm on each network's weights", |s| s.w_max, |s, v| s
            .w_max =
            v),
        restart(p!(
            "CFBS_RBF_WIDTH",
            0.01,
            100.0,
            "",
            "RBF width b of every node, in network-input units",
            |s| s.rbf_width,
            |s, v| s.rbf_width = v
        )),
        restart(p!(
            "CFBS_RBF_CENTRE",
            0.0,
            10.0,
            "",
            "RBF centre extent c: diagonal of (-c, c)^3 or grid at +-c",
            |s| s.rbf_centre,
            |s, v| s.rbf_centre = v
        )),
        choice(
            p!(
                "CFBS_NN_INPUT",
                0.0,
                1.0,
                "",
                "Network inputs: 0 = tracking errors (paper), 1 = normalised alpha, beta, V",
                |s| match s.nn_input {
                    NnInput::TrackingError => 0.0,
                    NnInput::State => 1.0,
                },
                |s, v| s.nn_input = if v == 0.0 { NnInput::TrackingError } else { NnInput::State }
            ),
            Apply::Restart,
        ),
        choice(
            p!(
                "CFBS_UPDATE_LAW",
                0.0,
                1.0,
                "",
                "Update law error: 0 = tracking error x~ (paper eq. 8), 1 = compensated z (eq. 25)",
                |s| match s.update_law {
                    UpdateLaw::TrackingError => 0.0,
                    UpdateLaw::Compensated => 1.0,
                },
                |s, v| s.update_law = if v == 0.0 { UpdateLaw::TrackingError } else { UpdateLaw::Compensated }
            ),
            Apply::Live,
        ),
        p!(
            "CFBS_CF_OMEGA",
            1.0,
            500.0,
            "rad/s",
            "Command filter natural frequency omega",
            |s| s.filter_omega,
            |s, v| s.filter_omega = v
        ),
        p!("CFBS_CF_ZETA", 0.1, 2.0, "", "Command filter damping ratio zeta", |s| s.filter_zeta, |s, v| s
            .filter_zeta =
            v),
        p!(
            "CFBS_CF_RATE_LIM",
            1.0,
            1000.0,
            "deg/s",
            "Command filter magnitude limit on the p, q, r commands",
            |s| s.filter_rate_cmd_limit / D,
            |s, v| s.filter_rate_cmd_limit = v * D
        ),
        p!(
            "CFBS_CF_ACC_LIM",
            1.0,
            100000.0,
            "deg/s^2",
            "Command filter rate limit on the p, q, r commands",
            |s| s.filter_accel_limit / D,
            |s, v| s.filter_accel_limit = v * D
        ),
        p!(
            "CFBS_CF_FF_LP_P",
            0.0,
            1000.0,
            "rad/s",
            "Command filter: low-pass on the p command's derivative that the inner loop feeds forward (0 = none)",
            |s| s.filter_feedforward_lowpass_radps[0],
            |s, v| s.filter_feedforward_lowpass_radps[0] = v
        ),
        p!(
            "CFBS_CF_FF_LP_Q",
            0.0,
            1000.0,
            "rad/s",
            "Command filter: low-pass on the q command's derivative that the inner loop feeds forward (0 = none)",
            |s| s.filter_feedforward_lowpass_radps[1],
            |s, v| s.filter_feedforward_lowpass_radps[1] = v
        ),
        p!(
            "CFBS_CF_FF_LP_R",
            0.0,
            1000.0,
            "rad/s",
            "Command filter: low-pass on the r command's derivative that the inner loop feeds forward (0 = none)",
            |s| s.filter_feedforward_lowpass_radps[2],
            |s, v| s.filter_feedforward_lowpass_radps[2] = v
        ),
        choice(
            p!(
                "CFBS_PF_ORDER",
                1.0,
                2.0,
                "",
                "Reference prefilter order: 1 (paper) or 2 (critically damped)",
                |s| match s.reference.prefilter {
                    PrefilterKind::FirstOrder => 1.0,
                    PrefilterKind::SecondOrder => 2.0,
                },
                |s, v| s.reference.prefilter =
                    if v == 1.0 { PrefilterKind::FirstOrder } else { PrefilterKind::SecondOrder }
            ),
            Apply::Live,
        ),
        p!(
            "CFBS_PF_TAU",
            0.01,
            5.0,
            "s",
            "Reference prefilter time constant tau",
            |s| s.reference.prefilter_tau_s,
            |s, v| s.reference.prefilter_tau_s = v
        ),
        choice(
            p!(
                "CFBS_SAT_COMP",
                0.0,
                1.0,
                "",
                "Compensate actuator saturation in xi2 (1) or not (0, paper)",
                |s| f64::from(u8::from(s.saturation_compensation)),
                |s, v| s.saturation_compensation = v != 0.0
            ),
            Apply::Live,
        ),
        p!(
            "CFBS_AERO_SCALE",
            0.1,
            10.0,
            "",
            "Aerodynamic scale of the nominal model (2 = the paper's 100 % error)",
            |s| s.aero_scale,
            |s, v| s.aero_scale = v
        ),
        p!(
            "CFBS_XCG",
            0.1,
            0.6,
            "",
            "Centre of gravity the nominal model assumes, fraction of chord",
            |s| s.xcg,
            |s, v| s.xcg = v
        ),
        p!(
            "CFBS_B1_GAIN",
            0.0,
            100.0,
            "1/s^2",
            "First-block adaptive bias: gain of b1' = gain x z1, added to the nominal f1 (0 = off)",
            |s| s.bias1_gain,
            |s, v| s.bias1_gain = v
        ),
        p!(
            "CFBS_B1_MAX",
            0.001,
            10.0,
            "rad/s",
            "First-block adaptive bias: bound on each channel (projection)",
            |s| s.bias1_max_radps,
            |s, v| s.bias1_max_radps = v
        ),
        p!(
            "CFBS_DOB1_BW_A",
            0.0,
            500.0,
            "rad/s",
            "First-block disturbance observer on alpha: bandwidth of d1, the low-passed residual of the measured rate against f1 + g1 x2 and the networks, added to f1 (0 = off)",
            |s| s.observer1_bandwidth_radps[0],
            |s, v| s.observer1_bandwidth_radps[0] = v
        ),
        p!(
            "CFBS_DOB1_BW_B",
            0.0,
            500.0,
            "rad/s",
            "First-block disturbance observer on beta: bandwidth of d1, the low-passed residual of the measured rate against f1 + g1 x2 and the networks, added to f1 (0 = off)",
            |s| s.observer1_bandwidth_radps[1],
            |s, v| s.observer1_bandwidth_radps[1] = v
        ),
        p!(
            "CFBS_DOB1_BW_M",
            0.0,
            500.0,
            "rad/s",
            "First-block disturbance observer on mu: bandwidth of d1, the low-passed residual of the measured rate against f1 + g1 x2 and the networks, added to f1 (0 = off)",
            |s| s.observer1_bandwidth_radps[2],
            |s, v| s.observer1_bandwidth_radps[2] = v
        ),
        choice(
            p!(
                "CFBS_DOB1_ORDER",
                1.0,
                2.0,
                "",
                "First-block disturbance observer: order of its low-pass, 1 (one lag) or 2 (two lags in series at the same bandwidth: the angle noise rolls off as 1/w^2)",
                |s| f64::from(s.observer1_order),
                |s, v| s.observer1_order = if v == 2.0 { 2 } else { 1 }
            ),
            Apply::Live,
        ),
        choice(
            p!(
                "CFBS_DOB_WARM",
                0.0,
                1.0,
                "",
                "Disturbance observers: bumpless engagement, 1 = d1 and d2 start at the model's residual of the first (taken as steady) state, 0 = at zero",
                |s| f64::from(u8::from(s.observer_warm_start)),
                |s, v| s.observer_warm_start = v != 0.0
            ),
            Apply::Live,
        ),
        p!(
            "CFBS_DOB1_MAX",
            0.001,
            10.0,
            "rad/s",
            "First-block disturbance observer: bound on each channel of d1",
            |s| s.observer1_max_radps,
            |s, v| s.observer1_max_radps = v
        ),
        p!(
            "CFBS_DOB2_BW_P",
            0.0,
            500.0,
            "rad/s",
            "Second-block disturbance observer on p: bandwidth of d2, the low-passed residual of the gyro differences against f2 + g2 u and the networks, added to f2 (0 = off)",
            |s| s.observer2_bandwidth_radps[0],
            |s, v| s.observer2_bandwidth_radps[0] = v
        ),
        p!(
            "CFBS_DOB2_BW_Q",
            0.0,
            500.0,
            "rad/s",
            "Second-block disturbance observer on q: bandwidth of d2, the low-passed residual of the gyro differences against f2 + g2 u and the networks, added to f2 (0 = off)",
            |s| s.observer2_bandwidth_radps[1],
            |s, v| s.observer2_bandwidth_radps[1] = v
        ),
        p!(
            "CFBS_DOB2_BW_R",
            0.0,
            500.0,
            "rad/s",
            "Second-block disturbance observer on r: bandwidth of d2, the low-passed residual of the gyro differences against f2 + g2 u and the networks, added to f2 (0 = off)",
            |s| s.observer2_bandwidth_radps[2],
            |s, v| s.observer2_bandwidth_radps[2] = v
        ),
        p!(
            "CFBS_DOB2_MAX",
            0.001,
            100.0,
            "rad/s^2",
            "Second-block disturbance observer: bound on each channel of d2",
            |s| s.observer2_max_radps2,
            |s, v| s.observer2_max_radps2 = v
        ),
        p!(
            "CFBS_AS_GAIN",
            0.0,
            100.0,
            "1/s",
            "Online estimate of the nominal model's aerodynamic scale from the lift in the alpha residual: normalised-gradient gain (0 = off)",
            |s| s.aero_scale_gain,
            |s, v| s.aero_scale_gain = v
        ),
        p!(
            "CFBS_AS_MIN",
            0.01,
            1.0,
            "",
            "Online aerodynamic scale estimate: lower bound (relative to CFBS_AERO_SCALE)",
            |s| s.aero_scale_min,
            |s, v| s.aero_scale_min = v
        ),
        p!(
            "CFBS_AS_MAX",
            1.0,
            100.0,
            "",
            "Online aerodynamic scale estimate: upper bound (relative to CFBS_AERO_SCALE)",
            |s| s.aero_scale_max,
            |s, v| s.aero_scale_max = v
        ),
        p!(
            "CFBS_TH_GAIN",
            0.0,
            1000.0,
            "",
            "Control-effectiveness estimation: adaptation gain of the per-surface scale on g2 (0 = off)",
            |s| s.effectiveness_gain,
            |s, v| s.effectiveness_gain = v
        ),
        p!(
            "CFBS_TH_MIN",
            0.05,
            1.0,
            "",
            "Control-effectiveness estimate: lower bound (projection)",
            |s| s.effectiveness_min,
            |s, v| s.effectiveness_min = v
        ),
        p!(
            "CFBS_TH_MAX",
            1.0,
            20.0,
            "",
            "Control-effectiveness estimate: upper bound (projection)",
            |s| s.effectiveness_max,
            |s, v| s.effectiveness_max = v
        ),
        p!(
            "CFBS_TH_SIGMA",
            0.0,
            100.0,
            "1/s",
            "Control-effectiveness estimate: leak towards 1",
            |s| s.effectiveness_sigma,
            |s, v| s.effectiveness_sigma = v
        ),
        p!(
            "SURF_ACT_BW",
            0.0,
            200.0,
            "rad/s",
            "Actuator bandwidth the controller assumes (0 = none: surfaces where commanded)",
            |s| s.actuator_bandwidth_radps,
            |s, v| s.actuator_bandwidth_radps = v
        ),
        p!(
            "SURF_ACT_RATE",
            1.0,
            1000.0,
            "deg/s",
            "Actuator rate limit the controller assumes",
            |s| s.actuator_rate_degps,
            |s, v| s.actuator_rate_degps = v
        ),
        p!(
            "CFBS_OSC_AMP",
            0.0,
            30.0,
            "deg",
            "Gain-margin monitor: command-vs-actuator oscillation amplitude that raises theta (0 = off)",
            |s| s.oscillation_amplitude_deg,
            |s, v| s.oscillation_amplitude_deg = v
        ),
        p!(
            "CFBS_OSC_GAIN",
            0.01,
            100.0,
            "1/s",
            "Gain-margin monitor: rise rate of theta per unit of excess amplitude",
            |s| s.oscillation_gain,
            |s, v| s.oscillation_gain = v
        ),
        p!(
            "CFBS_OSC_WIN",
            0.05,
            5.0,
            "s",
            "Gain-margin monitor: window of the peak detectors",
            |s| s.oscillation_window_s,
            |s, v| s.oscillation_window_s = v
        ),
        p!(
            "CFBS_OSC_REC",
            0.1,
            1000.0,
            "s",
            "Gain-margin monitor: time constant of theta's return to 1",
            |s| s.oscillation_recovery_s,
            |s, v| s.oscillation_recovery_s = v
        ),
        p!(
            "CFBS_OSC_LP",
            0.0,
            500.0,
            "rad/s",
            "Gain-margin monitor: low-pass on the command-vs-actuator difference before the peak detectors (0 = none)",
            |s| s.oscillation_filter_radps,
            |s, v| s.oscillation_filter_radps = v
        ),
        p!("SURF_LIM_AIL", 1.0, 30.0, "deg", "Aileron deflection limit", |s| s.surface_limit[0] / D, |s, v| s
            .surface_limit[0] =
            v * D),
        p!("SURF_LIM_ELE", 1.0, 30.0, "deg", "Elevator deflection limit", |s| s.surface_limit[1] / D, |s, v| s
            .surface_limit[1] =
            v * D),
        p!("SURF_LIM_RUD", 1.0, 30.0, "deg", "Rudder deflection limit", |s| s.surface_limit[2] / D, |s, v| s
            .surface_limit[2] =
            v * D),
        p!(
            "ENV_ALPHA_MIN",
            -20.0,
            0.0,
            "deg",
            "Lowest alpha setpoint accepted (lower ones are clamped)",
            |s| s.reference.envelope.alpha_min_rad / D,
            |s, v| s.reference.envelope.alpha_min_rad = v * D
        ),
        p!(
            "ENV_ALPHA_MAX",
            1.0,
            40.0,
            "deg",
            "Highest alpha setpoint accepted",
            |s| s.reference.envelope.alpha_max_rad / D,
            |s, v| s.reference.envelope.alpha_max_rad = v * D
        ),
        p!(
            "ENV_BETA_MAX",
            0.5,
            30.0,
            "deg",
            "Largest |beta| setpoint accepted",
            |s| s.reference.envelope.beta_max_rad / D,
            |s, v| s.reference.envelope.beta_max_rad = v * D
        ),
        p!(
            "ENV_MU_MAX",
            1.0,
            180.0,
            "deg",
            "Largest |mu| setpoint accepted",
            |s| s.reference.envelope.mu_max_rad / D,
            |s, v| s.reference.envelope.mu_max_rad = v * D
        ),
        p!(
            "ENV_VEL_MIN",
            50.0,
            300.0,
            "m/s",
            "Lowest airspeed setpoint accepted",
            |s| s.reference.envelope.airspeed_min_mps,
            |s, v| s.reference.envelope.airspeed_min_mps = v
        ),
        p!(
            "ENV_VEL_MAX",
            100.0,
            400.0,
            "m/s",
            "Highest airspeed setpoint accepted",
            |s| s.reference.envelope.airspeed_max_mps,
            |s, v| s.reference.envelope.airspeed_max_mps = v
        ),
        p!(
            "SPD_KP",
            0.0,
            1.0,
            "1/(m/s)",
            "Airspeed hold: throttle per m/s of airspeed error",
            |s| s.airspeed_hold.kp_per_mps,
            |s, v| s.airspeed_hold.kp_per_mps = v
        ),
        p!(
            "SPD_KI",
            0.0,
            1.0,
            "1/m",
            "Airspeed hold: throttle per metre of integrated airspeed error",
            |s| s.airspeed_hold.ki_per_m,
            |s, v| s.airspeed_hold.ki_per_m = v
        ),
    ]
}

/// The parameter named `name` (exact, upper case) and its index.
pub fn find(name: &str) -> Option<(usize, &'static ParamDef)> {
    table().iter().enumerate().find(|(_, d)| d.name == name)
}

/// Why a parameter file, or a `NAME=VALUE`, was refused.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// The file could not be read.
    #[error("{path}: cannot read parameter file: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The file could not be written (saving parameters).
    #[error("{path}: cannot write parameter file: {source}")]
    Write {
        /// The file.
        path: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A file entry is invalid.
    #[error("{path}:{line}: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// Why.
        reason: String,
    },
    /// A `NAME=VALUE` is invalid.
    #[error("{0}")]
    Assignment(String),
    /// The values are each valid but together they are not (the controller refused them).
    #[error("{path}: the parameters are inconsistent: {reason}")]
    Inconsistent {
        /// The file or origin.
        path: String,
        /// Why.
        reason: String,
    },
}

impl ParamError {
    /// The line of an `Invalid` error.
    pub fn line(&self) -> Option<usize> {
        match self {
            ParamError::Invalid { line, .. } => Some(*line),
            _ => None,
        }
    }
}

fn suggestion(name: &str) -> String {
    let upper = name.to_ascii_uppercase();
    if find(&upper).is_some() {
        return format!(" (names are upper case: {upper})");
    }
    if pid::find(&upper).is_some() {
        return format!(" (names are upper case: {upper})");
    }
    let names = table().iter().map(|d| d.name).chain(pid::table().iter().map(|d| d.name));
    let close = names.map(|n| (strsim(&upper, n), n)).min_by_key(|(d, _)| *d);
    match close {
        Some((d, n)) if d <= 3 => format!(" (did you mean {n}?)"),
        _ => String::new(),
    }
}

/// Levenshtein distance (for "did you mean").
fn strsim(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

/// Applies parameter-file text on top of `base`; `origin` names it in errors. The file may
/// also hold PID gains ([`pid::table`]): checked, not applied here (see [`parse_onto_with_pid`]).
pub fn parse_onto(text: &str, origin: &str, base: &AircraftSettings) -> Result<AircraftSettings, ParamError> {
    parse_onto_with_pid(text, origin, base, &PidSettings::default()).map(|(s, _)| s)
}

/// Applies parameter-file text on top of `base` (controller table names) and `base_pid` (PID
/// gains, `PID_*`); `origin` names it in errors.
pub fn parse_onto_with_pid(
    text: &str,
    origin: &str,
    base: &AircraftSettings,
    base_pid: &PidSettings,
) -> Result<(AircraftSettings, PidSettings), ParamError> {
    let line_of = |off: usize| text.as_bytes()[..off.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1;
    let entries: std::collections::BTreeMap<Spanned<String>, Spanned<toml::Value>> =
        toml::from_str(text).map_err(|e| ParamError::Invalid {
            path: origin.into(),
            line: e.span().map_or(0, |s| line_of(s.start)),
            reason: e.message().to_string(),
        })?;
    let mut s = *base;
    let mut p = *base_pid;
    let invalid = |off: usize, reason: String| ParamError::Invalid { path: origin.into(), line: line_of(off), reason };
    for (k, v) in &entries {
        let name = k.get_ref().as_str();
        let def = find(name);
        let pid_def = pid::find(name);
        if def.is_none() && pid_def.is_none() {
            return Err(invalid(k.span().start, format!("unknown parameter {name}{}", suggestion(name))));
        }
        let value = match v.get_ref() {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            toml::Value::Boolean(b) if def.is_some() => f64::from(u8::from(*b)),
            other => return Err(invalid(v.span().start, format!("{name} takes a number, got a {}", other.type_str()))),
        };
        match (def, pid_def) {
            (Some((_, d)), _) => d.set(&mut s, value),
            (None, Some(d)) => d.set(&mut p, value),
            (None, None) => unreachable!("refused above"),
        }
        .map_err(|r| invalid(v.span().start, r))?;
    }
    check_consistent(&s).map_err(|reason| ParamError::Inconsistent { path: origin.into(), reason })?;
    p.sharing(&s).validate().map_err(|e| ParamError::Inconsistent { path: origin.into(), reason: e.to_string() })?;
    Ok((s, p))
}

/// Settings the controller would refuse as a whole (each value in range, together not).
pub fn check_consistent(s: &AircraftSettings) -> Result<(), String> {
    check_consistent_with(s, &sim_bridge::airframe::Airframe::f16())
}

/// [`check_consistent`] against a nominal airframe already in memory (the running controller's:
/// no F-16 data is parsed again).
pub fn check_consistent_with(s: &AircraftSettings, airframe: &sim_bridge::airframe::Airframe) -> Result<(), String> {
    if s.reference.envelope.airspeed_min_mps >= s.reference.envelope.airspeed_max_mps {
        return Err(format!(
            "ENV_VEL_MIN ({}) must be below ENV_VEL_MAX ({})",
            s.reference.envelope.airspeed_min_mps, s.reference.envelope.airspeed_max_mps
        ));
    }
    crate::control::aircraft::AircraftController::new(*s, airframe, Default::default())
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// Reads a parameter file on top of the defaults.
pub fn load(path: &Path) -> Result<AircraftSettings, ParamError> {
    load_with_pid(path).map(|(s, _)| s)
}

/// Reads a parameter file on top of the defaults: the controller's settings and the PID gains.
pub fn load_with_pid(path: &Path) -> Result<(AircraftSettings, PidSettings), ParamError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ParamError::Io { path: shown.clone(), source })?;
    parse_onto_with_pid(&text, &shown, &AircraftSettings::default(), &PidSettings::default())
}

/// Applies `NAME=VALUE` to `s`, or to `pid` for a PID gain (`PID_*`).
pub fn assign_with_pid(s: &mut AircraftSettings, pid: &mut PidSettings, assignment: &str) -> Result<(), ParamError> {
    let name = assignment.split_once('=').map_or("", |(n, _)| n.trim());
    let Some(def) = self::pid::find(name) else {
        return assign(s, assignment);
    };
    let value = assignment.split_once('=').map_or("", |(_, v)| v.trim());
    let v: f64 = value.parse().map_err(|_| ParamError::Assignment(format!("{name}: {value:?} is not a number")))?;
    def.set(pid, v).map_err(ParamError::Assignment)
}

/// Applies `NAME=VALUE` (table units) to `s`.
pub fn assign(s: &mut AircraftSettings, assignment: &str) -> Result<(), ParamError> {
    let (name, value) = assignment
        .split_once('=')
        .ok_or_else(|| ParamError::Assignment(format!("--set wants NAME=VALUE, got {assignment:?}")))?;
    let name = name.trim();
    let (_, def) =
        find(name).ok_or_else(|| ParamError::Assignment(format!("unknown parameter {name}{}", suggestion(name))))?;
    let v: f64 = value
        .trim()
        .parse()
        .map_err(|_| ParamError::Assignment(format!("{name}: {:?} is not a number", value.trim())))?;
    let mut next = *s;
    def.set(&mut next, v).map_err(ParamError::Assignment)?;
    check_consistent(&next).map_err(ParamError::Assignment)?;
    *s = next;
    Ok(())
}

/// A complete parameter file for `s`, one commented line per parameter.
pub fn render(s: &AircraftSettings, title: &str) -> String {
    let mut out = String::new();
    for line in title.lines() {
        out.push_str("# ");
        out.push_str(line);
        out.push('\n');
    }
    out.push_str("# NAME = value   # unit: doc [min..max]\n\n");
    for d in table() {
        let v = d.get(s);
        let shown = if d.integer { format!("{v:.0}") } else { format_real(v) };
        let unit = if d.unit.is_empty() { String::new() } else { format!("{}: ", d.unit) };
        out.push_str(&format!("{:<16} = {:<12} # {unit}{} [{}..{}]\n", d.name, shown, d.doc, d.min, d.max));
    }
    out
}

/// [`render`] followed by the PID gains ([`pid::render`]): a file that carries both controllers.
pub fn render_with_pid(s: &AircraftSettings, p: &PidSettings, title: &str) -> String {
    let mut out = render(s, title);
    out.push_str(&pid::render(p));
    out
}

/// The shortest text that reads back as exactly `v`.
fn format_real(v: f64) -> String {
    let s = format!("{v}");
    if s.contains('.') || s.contains('e') {
        s
    } else {
        format!("{s}.0")
    }
}
