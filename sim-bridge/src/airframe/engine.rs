//! The F100 engine of the book: throttle gearing, first-order power lag with an
//! afterburner threshold, and thrust tables in altitude and Mach.

use super::table::{Query, Table2};

/// Engine data (power in percent, thrust in N along body +x).
#[derive(Debug, Clone, PartialEq)]
pub struct Engine {
    /// Throttle position where the gearing changes slope (military power).
    pub throttle_break: f64,
    /// Commanded power per unit throttle below the break, %.
    pub gearing_low_slope_pct: f64,
    /// Commanded power per unit throttle above the break, %.
    pub gearing_high_slope_pct: f64,
    /// Offset of the gearing above the break, %.
    pub gearing_high_offset_pct: f64,
    /// Power separating dry from afterburning operation, %.
    pub afterburner_threshold_pct: f64,
    /// Lag rate when both power levels are on the same side of the threshold (afterburning), 1/s.
    pub fast_rate_per_s: f64,
    /// Intermediate power target when lighting the afterburner, %.
    pub target_up_pct: f64,
    /// Intermediate power target when leaving the afterburner, %.
    pub target_down_pct: f64,
    /// Below this power difference the lag rate is `rate_low_per_s`, %.
    pub dp_low_pct: f64,
    /// Above this power difference the lag rate is `rate_high_per_s`, %.
    pub dp_high_pct: f64,
    /// Lag rate for small power differences, 1/s.
    pub rate_low_per_s: f64,
    /// Lag rate for large power differences, 1/s.
    pub rate_high_per_s: f64,
    /// Lag rate between the two: intercept, 1/s.
    pub rate_mid_intercept_per_s: f64,
    /// Lag rate between the two: slope, 1/(s·%).
    pub rate_mid_slope_per_s_per_pct: f64,
    /// Idle thrust (altitude m, Mach), N.
    pub idle_n: Table2,
    /// Military thrust (altitude m, Mach), N.
    pub mil_n: Table2,
    /// Maximum (afterburner) thrust (altitude m, Mach), N.
    pub max_n: Table2,
}

impl Engine {
    /// Commanded power (%) for throttle `throttle` in [0, 1] (the book's TGEAR).
    pub fn gearing_pct(&self, throttle: f64) -> f64 {
        if throttle <= self.throttle_break {
            self.gearing_low_slope_pct * throttle
        } else {
            self.gearing_high_slope_pct * throttle + self.gearing_high_offset_pct
        }
    }

    fn lag_rate(&self, dp: f64) -> f64 {
        if dp <= self.dp_low_pct {
            self.rate_low_per_s
        } else if dp >= self.dp_high_pct {
            self.rate_high_per_s
        } else {
            self.rate_mid_intercept_per_s + self.rate_mid_slope_per_s_per_pct * dp
        }
    }

    /// Rate of change of the power state (%/s), the book's PDOT:
    /// `power_pct` is the actual power, `commanded_pct` the gearing output.
    pub fn power_rate(&self, power_pct: f64, commanded_pct: f64) -> f64 {
        let th = self.afterburner_threshold_pct;
        let (target, rate) = if commanded_pct >= th {
            if power_pct >= th {
                (commanded_pct, self.fast_rate_per_s)
            } else {
                (self.target_up_pct, self.lag_rate(self.target_up_pct - power_pct))
            }
        } else if power_pct >= th {
            (self.target_down_pct, self.fast_rate_per_s)
        } else {
            (commanded_pct, self.lag_rate(commanded_pct - power_pct))
        };
        rate * (target - power_pct)
    }

    /// Thrust (N) at power `power_pct`, altitude `alt_m` and Mach `mach`.
    pub fn thrust_n(&self, power_pct: f64, alt_m: f64, mach: f64) -> f64 {
        self.thrust_n_with(power_pct, alt_m, mach, false)
    }

    /// Whether the idle, military and maximum thrust tables share their breakpoints.
    pub fn shared_axes(&self) -> bool {
        [&self.idle_n, &self.max_n]
            .iter()
            .all(|t| t.rows.identical(&self.mil_n.rows) && t.cols.identical(&self.mil_n.cols))
    }

    /// [`Engine::thrust_n`], bit for bit; `shared` must be [`Engine::shared_axes`] (or false).
    pub(crate) fn thrust_n_with(&self, power_pct: f64, alt_m: f64, mach: f64, shared: bool) -> f64 {
        debug_assert!(!shared || self.shared_axes());
        // The three tables usually share their breakpoints: bracket once (bit-identical).
        let (qh, qm) =
            (Query::with_shared(&self.mil_n.rows, alt_m, shared), Query::with_shared(&self.mil_n.cols, mach, shared));
        let eval = |t: &Table2| t.eval_q(&qh, &qm);
        let mil = eval(&self.mil_n);
        let th = self.afterburner_threshold_pct;
        if power_pct < th {
            let idle = eval(&self.idle_n);
            idle + (mil - idle) * power_pct / th
        } else {
            let max = eval(&self.max_n);
            mil + (max - mil) * (power_pct - th) / (100.0 - th)
        }
    }
}
