//! The PID baseline's tunables: its twelve gains (angle P per channel; rate P, I and
//! feed-forward per axis) with name, range, unit and doc, bound to [`PidSettings`] in one
//! place, as [`super::table`] binds the controller's.
//!
//! They live in the same flat parameter files (`PID_RATE_P_Q = 0.21`), so a file written by
//! `cfbs tune --controller pid` flies with `cfbs campaign run --params` (and `scenario run
//! --baseline pid --params`). They are not MAVLink parameters: the daemon flies the CFBS. The
//! PID's limits are not tunables, and the settings every controller shares (prefilter,
//! envelope, surface limits, airspeed hold) come from the controller's table through
//! [`PidSettings::sharing`].

use crate::control::pid::PidSettings;

/// One PID gain.
#[derive(Debug, Clone, Copy)]
pub struct PidParamDef {
    /// TOML key (≤ 16 characters, upper case, `PID_` prefix).
    pub name: &'static str,
    /// Lowest accepted value.
    pub min: f64,
    /// Highest accepted value.
    pub max: f64,
    /// Unit of the value.
    pub unit: &'static str,
    /// One-line description.
    pub doc: &'static str,
    get: fn(&PidSettings) -> f64,
    set: fn(&mut PidSettings, f64),
}

impl PidParamDef {
    /// The value in `s`.
    pub fn get(&self, s: &PidSettings) -> f64 {
        (self.get)(s)
    }

    /// The default (from [`PidSettings::default`]).
    pub fn default_value(&self) -> f64 {
        (self.get)(&PidSettings::default())
    }

    /// Checks `v` against the range; the reason on refusal.
    pub fn check(&self, v: f64) -> Result<(), String> {
        if !v.is_finite() {
            return Err(format!("{} must be a finite number, got {v}", self.name));
        }
        if v < self.min || v > self.max {
            return Err(format!("{} = {v} is outside its range {}..{} {}", self.name, self.min, self.max, self.unit));
        }
        Ok(())
    }

    /// Sets `v` in `s` after [`PidParamDef::check`].
    pub fn set(&self, s: &mut PidSettings, v: f64) -> Result<(), String> {
        self.check(v)?;
        (self.set)(s, v);
        Ok(())
    }
}

macro_rules! g {
    ($name:literal, $field:ident, $i:literal, $max:expr, $unit:literal, $doc:literal) => {
        PidParamDef {
            name: $name,
            min: 0.0,
            max: $max,
            unit: $unit,
            doc: $doc,
            get: |s| s.$field[$i],
            set: |s, v| s.$field[$i] = v,
        }
    };
}

const TABLE: [PidParamDef; 12] = [
    g!("PID_ANG_P_A", angle_p, 0, 100.0, "1/s", "PID outer-loop P gain on the alpha error"),
    g!("PID_ANG_P_B", angle_p, 1, 100.0, "1/s", "PID outer-loop P gain on the beta error"),
    g!("PID_ANG_P_M", angle_p, 2, 100.0, "1/s", "PID outer-loop P gain on the mu error"),
    g!("PID_RATE_P_P", rate_p, 0, 10.0, "rad/(rad/s)", "PID rate-loop P gain on p (aileron)"),
    g!("PID_RATE_P_Q", rate_p, 1, 10.0, "rad/(rad/s)", "PID rate-loop P gain on q (elevator)"),
    g!("PID_RATE_P_R", rate_p, 2, 10.0, "rad/(rad/s)", "PID rate-loop P gain on r (rudder)"),
    g!("PID_RATE_I_P", rate_i, 0, 100.0, "rad/rad", "PID rate-loop I gain on p (aileron)"),
    g!("PID_RATE_I_Q", rate_i, 1, 100.0, "rad/rad", "PID rate-loop I gain on q (elevator)"),
    g!("PID_RATE_I_R", rate_i, 2, 100.0, "rad/rad", "PID rate-loop I gain on r (rudder)"),
    g!("PID_RATE_FF_P", rate_ff, 0, 10.0, "rad/(rad/s)", "PID rate-loop feed-forward on p (aileron)"),
    g!("PID_RATE_FF_Q", rate_ff, 1, 10.0, "rad/(rad/s)", "PID rate-loop feed-forward on q (elevator)"),
    g!("PID_RATE_FF_R", rate_ff, 2, 10.0, "rad/(rad/s)", "PID rate-loop feed-forward on r (rudder)"),
];

/// The PID gains, in a fixed order.
pub fn table() -> &'static [PidParamDef] {
    &TABLE
}

/// The PID gain named `name` (exact, upper case).
pub fn find(name: &str) -> Option<&'static PidParamDef> {
    TABLE.iter().find(|d| d.name == name)
}

/// The PID lines of a parameter file: one commented `NAME = value` per gain.
pub fn render(s: &PidSettings) -> String {
    let mut out = String::from("\n# PID baseline gains (cfbs campaign run, scenario run --baseline pid)\n");
    for d in table() {
        let unit = if d.unit.is_empty() { String::new() } else { format!("{}: ", d.unit) };
        out.push_str(&format!(
            "{:<16} = {:<12} # {unit}{} [{}..{}]\n",
            d.name,
            super::format_real(d.get(s)),
            d.doc,
            d.min,
            d.max
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_gain_binds_its_own_field_and_its_default_is_in_range() {
        let mut s = PidSettings::default();
        for (i, d) in table().iter().enumerate() {
            assert!(d.name.len() <= 16, "{}", d.name);
            d.check(d.default_value()).expect("default in range");
            d.set(&mut s, 1.0 + i as f64 / 100.0).expect("in range");
        }
        for (i, d) in table().iter().enumerate() {
            assert_eq!(d.get(&s), 1.0 + i as f64 / 100.0, "{}", d.name);
        }
        assert!(find("PID_RATE_P_Q").is_some() && find("pid_rate_p_q").is_none());
        assert!(find("PID_RATE_P_Q").is_some_and(|d| d.set(&mut s, -1.0).is_err()));
    }
}
