//! What every aircraft controller shares around its own law, written once: the envelope and
//! the reference prefilter that turn a setpoint into y_c, ẏ_c ([`Reference`]), and the
//! airspeed hold ([`AirspeedHold`]). The CFBS, its baselines and the PID embed these settings,
//! so a baseline tracks the same y_c within the same limits as the controller under test, and
//! the parameter table binds them once.

use nalgebra::Vector3;

use super::aircraft::Setpoint;
use super::{check_non_negative, check_positive, wrap_pi, ConfigError, Prefilter, PrefilterKind};

/// The setpoints a controller accepts; commands outside are clamped (SI: rad, m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Lowest α command, rad.
    pub alpha_min_rad: f64,
    /// Highest α command, rad.
    pub alpha_max_rad: f64,
    /// Largest |β| command, rad.
    pub beta_max_rad: f64,
    /// Largest |μ| command (after wrapping to (−π, π]), rad.
    pub mu_max_rad: f64,
    /// Lowest airspeed command, m/s.
    pub airspeed_min_mps: f64,
    /// Highest airspeed command, m/s.
    pub airspeed_max_mps: f64,
}

impl Default for Envelope {
    /// α −5°..25°, |β| ≤ 10°, |μ| ≤ 80°, 120..320 m/s.
    fn default() -> Self {
        Envelope {
            alpha_min_rad: -5f64.to_radians(),
            alpha_max_rad: 25f64.to_radians(),
            beta_max_rad: 10f64.to_radians(),
            mu_max_rad: 80f64.to_radians(),
            airspeed_min_mps: 120.0,
            airspeed_max_mps: 320.0,
        }
    }
}

impl Envelope {
    /// # Errors
    /// [`ConfigError::NonFinite`] for a non-finite α bound; [`ConfigError::NonPositive`] for an
    /// empty α or airspeed range, or a |β|, |μ| or airspeed bound that is not finite and > 0.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (v, what) in [(self.alpha_min_rad, "envelope alpha_min"), (self.alpha_max_rad, "envelope alpha_max")] {
            if !v.is_finite() {
                return Err(ConfigError::NonFinite { what });
            }
        }
        check_positive(self.alpha_max_rad - self.alpha_min_rad, "envelope alpha_max - alpha_min")?;
        check_positive(self.beta_max_rad, "envelope beta_max")?;
        check_positive(self.mu_max_rad, "envelope mu_max")?;
        check_positive(self.airspeed_min_mps, "envelope airspeed_min")?;
        check_positive(self.airspeed_max_mps - self.airspeed_min_mps, "envelope airspeed_max - airspeed_min")
    }

    /// The setpoint clamped to the envelope: ([α, β, μ], V, whether anything was clamped —
    /// wrapping μ alone is not clamping).
    pub fn clamp(&self, sp: &Setpoint) -> (Vector3<f64>, f64, bool) {
        let a = sp.alpha_rad.clamp(self.alpha_min_rad, self.alpha_max_rad);
        let b = sp.beta_rad.clamp(-self.beta_max_rad, self.beta_max_rad);
        let mu = wrap_pi(sp.mu_rad);
        let m = mu.clamp(-self.mu_max_rad, self.mu_max_rad);
        let v = sp.airspeed_mps.clamp(self.airspeed_min_mps, self.airspeed_max_mps);
        let clamped = a != sp.alpha_rad || b != sp.beta_rad || m != mu || v != sp.airspeed_mps;
        (Vector3::new(a, b, m), v, clamped)
    }

    /// α, β and V mapped onto the envelope: −1 and 1 at its edges, 0 in its middle (β: at 0).
    pub fn normalise(&self, alpha_rad: f64, beta_rad: f64, vt_mps: f64) -> Vector3<f64> {
        let mid_a = 0.5 * (self.alpha_min_rad + self.alpha_max_rad);
        let half_a = 0.5 * (self.alpha_max_rad - self.alpha_min_rad);
        let mid_v = 0.5 * (self.airspeed_min_mps + self.airspeed_max_mps);
        let half_v = 0.5 * (self.airspeed_max_mps - self.airspeed_min_mps);
        Vector3::new((alpha_rad - mid_a) / half_a, beta_rad / self.beta_max_rad, (vt_mps - mid_v) / half_v)
    }
}

/// The envelope and the reference prefilter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSettings {
    /// The setpoints accepted.
    pub envelope: Envelope,
    /// Prefilter order.
    pub prefilter: PrefilterKind,
    /// Prefilter time constant τ, s.
    pub prefilter_tau_s: f64,
}

impl ReferenceSettings {
    /// # Errors
    /// [`Envelope::validate`]'s, or a τ that is not finite and > 0.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.envelope.validate()?;
        check_positive(self.prefilter_tau_s, "prefilter time constant")
    }
}

/// One step of the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceOutput {
    /// The command in force [α, β, μ] after the envelope, rad.
    pub command: Vector3<f64>,
    /// The airspeed command in force, m/s.
    pub airspeed_mps: f64,
    /// Whether the envelope clamped the setpoint.
    pub clamped: bool,
    /// Filtered reference y_c, rad.
    pub yc: Vector3<f64>,
    /// Its derivative ẏ_c, rad/s.
    pub yc_dot: Vector3<f64>,
}

/// Setpoint → envelope → prefilter: y_c and ẏ_c for [α, β, μ]. A non-finite channel keeps the
/// last command (before any, the measured value), so a NaN never reaches a controller; the μ
/// command is unwrapped next to the filtered one, so a reversal turns the short way.
#[derive(Debug, Clone)]
pub struct Reference {
    settings: ReferenceSettings,
    prefilter: Prefilter<3>,
    last: Option<(Vector3<f64>, f64)>,
}

impl Reference {
    /// # Errors
    /// [`ReferenceSettings::validate`]'s.
    pub fn new(settings: ReferenceSettings) -> Result<Self, ConfigError> {
        settings.validate()?;
        let prefilter = Prefilter::new(settings.prefilter, Vector3::repeat(settings.prefilter_tau_s))?;
        Ok(Reference { settings, prefilter, last: None })
    }

    /// The settings in force.
    pub fn settings(&self) -> &ReferenceSettings {
        &self.settings
    }

    /// New settings, keeping y_c. Nothing is applied on error.
    ///
    /// # Errors
    /// [`ReferenceSettings::validate`]'s.
    pub fn set_settings(&mut self, s: ReferenceSettings) -> Result<(), ConfigError> {
        s.validate()?;
        self.prefilter.set_tau(Vector3::repeat(s.prefilter_tau_s))?;
        self.prefilter.set_kind(s.prefilter);
        self.settings = s;
        Ok(())
    }

    /// The filtered reference y_c of the last step.
    pub fn yc(&self) -> &Vector3<f64> {
        self.prefilter.yc()
    }

    /// One step. `restart` starts y_c at the measured `x1` = [α, β, μ] (the first step, or after
    /// a reset); `dt` advances the prefilter (None holds y_c, with ẏ_c = 0).
    pub fn step(
        &mut self,
        sp: &Setpoint,
        x1: &Vector3<f64>,
        vt_mps: f64,
        restart: bool,
        dt: Option<f64>,
    ) -> ReferenceOutput {
        let (last, last_v) = self.last.unwrap_or((*x1, vt_mps));
        let keep = |v: f64, old: f64| if v.is_finite() { v } else { old };
        let sp = Setpoint {
            alpha_rad: keep(sp.alpha_rad, last[0]),
            beta_rad: keep(sp.beta_rad, last[1]),
            mu_rad: keep(sp.mu_rad, last[2]),
            airspeed_mps: keep(sp.airspeed_mps, last_v),
        };
        let (command, airspeed_mps, clamped) = self.settings.envelope.clamp(&sp);
        if command.iter().all(|v| v.is_finite()) && airspeed_mps.is_finite() {
            self.last = Some((command, airspeed_mps));
        }
        if restart {
            self.prefilter.reset(x1);
        }
        let mut r = command;
        let yc_prev = *self.prefilter.yc();
        r[2] = yc_prev[2] + wrap_pi(command[2] - yc_prev[2]);
        let (yc, yc_dot) = match dt {
            Some(dt) => self.prefilter.step(&r, dt),
            None => (yc_prev, Vector3::zeros()),
        };
        ReferenceOutput { command, airspeed_mps, clamped, yc, yc_dot }
    }
}

/// The airspeed hold every controller flies the throttle with: a PI on the airspeed error
/// around the trim throttle, with conditional integration at the throttle stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirspeedHold {
    /// Proportional gain, throttle per m/s.
    pub kp_per_mps: f64,
    /// Integral gain, throttle per m of integrated airspeed error.
    pub ki_per_m: f64,
}

impl Default for AirspeedHold {
    /// 0.05 per m/s, 0.01 per m.
    fn default() -> Self {
        AirspeedHold { kp_per_mps: 0.05, ki_per_m: 0.01 }
    }
}

impl AirspeedHold {
    /// # Errors
    /// [`ConfigError::NonPositive`] for a gain that is negative or not finite.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (v, what) in [(self.kp_per_mps, "airspeed hold kp"), (self.ki_per_m, "airspeed hold ki")] {
            check_non_negative(v, what)?;
        }
        Ok(())
    }

    /// (throttle in 0..1, the next integral) for the command `v_cmd` at `vt`, m/s; `dt`
    /// integrates (None holds the integral). The integral does not wind up against the stops.
    pub fn throttle(&self, trim_throttle: f64, v_cmd: f64, vt: f64, integral: f64, dt: Option<f64>) -> (f64, f64) {
        let e = v_cmd - vt;
        let throttle_p = trim_throttle + self.kp_per_mps * e;
        let mut integral = integral;
        if let Some(dt) = dt {
            let next = integral + self.ki_per_m * e * dt;
            if (0.0..=1.0).contains(&(throttle_p + next)) {
                integral = next;
            }
        }
        ((throttle_p + integral).clamp(0.0, 1.0), integral)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sp(a: f64, b: f64, mu: f64, v: f64) -> Setpoint {
        Setpoint { alpha_rad: a, beta_rad: b, mu_rad: mu, airspeed_mps: v }
    }

    fn settings() -> ReferenceSettings {
        ReferenceSettings {
            envelope: Envelope::default(),
            prefilter: PrefilterKind::SecondOrder,
            prefilter_tau_s: 0.33,
        }
    }

    #[test]
    fn the_envelope_clamps_and_normalises_to_its_edges() {
        let e = Envelope::default();
        let (c, v, clamped) = e.clamp(&sp(1.0, -1.0, 0.1, 500.0));
        assert_eq!((c[0], c[1], c[2], v, clamped), (e.alpha_max_rad, -e.beta_max_rad, 0.1, 320.0, true));
        // wrapping μ alone is not clamping
        let (c, _, clamped) = e.clamp(&sp(0.0, 0.0, 0.1 + std::f64::consts::TAU, 200.0));
        assert!((c[2] - 0.1).abs() < 1e-12 && !clamped);
        let lo = e.normalise(e.alpha_min_rad, -e.beta_max_rad, e.airspeed_min_mps);
        let hi = e.normalise(e.alpha_max_rad, e.beta_max_rad, e.airspeed_max_mps);
        for i in 0..3 {
            assert!((lo[i] + 1.0).abs() < 1e-12 && (hi[i] - 1.0).abs() < 1e-12, "{lo} {hi}");
        }
        let bad = Envelope { airspeed_min_mps: 400.0, ..e };
        assert!(bad.validate().is_err());
        assert!(Envelope { alpha_min_rad: f64::NAN, ..e }.validate().is_err());
    }

    #[test]
    fn a_non_finite_channel_keeps_the_last_command_and_mu_turns_the_short_way() {
        let mut r = Reference::new(settings()).unwrap();
        let x1 = Vector3::new(0.05, 0.0, 0.0);
        // before any command, a NaN channel holds the measured state
        let o = r.step(&sp(f64::NAN, 0.0, 0.0, f64::NAN), &x1, 200.0, true, None);
        assert_eq!((o.command[0], o.airspeed_mps), (0.05, 200.0));
        let o = r.step(&sp(0.1, 0.0, 3.0, 210.0), &x1, 200.0, false, Some(0.005));
        assert_eq!((o.command[0], o.airspeed_mps), (0.1, 210.0));
        let o = r.step(&sp(f64::NAN, f64::INFINITY, 3.0, f64::NAN), &x1, 200.0, false, Some(0.005));
        assert_eq!((o.command[0], o.command[1], o.airspeed_mps), (0.1, 0.0, 210.0));
        assert!(o.yc.iter().chain(o.yc_dot.iter()).all(|v| v.is_finite()));
        // μ from 3.0 rad to −3.0 rad (|μ| up to π): 0.28 rad the short way, through π
        let mut r = Reference::new(ReferenceSettings {
            envelope: Envelope { mu_max_rad: std::f64::consts::PI, ..Envelope::default() },
            ..settings()
        })
        .unwrap();
        let start = Vector3::new(0.0, 0.0, 3.0);
        r.step(&sp(0.0, 0.0, 3.0, 200.0), &start, 200.0, true, None);
        let mut o = r.step(&sp(0.0, 0.0, -3.0, 200.0), &start, 200.0, false, Some(0.005));
        for _ in 0..400 {
            o = r.step(&sp(0.0, 0.0, -3.0, 200.0), &start, 200.0, false, Some(0.005));
        }
        assert!(o.yc[2] > 3.0, "{}", o.yc[2]);
    }

    #[test]
    fn the_airspeed_hold_does_not_wind_up_at_the_stops() {
        let h = AirspeedHold::default();
        // far below the command: throttle at the stop and the integral frozen
        let (t, i) = h.throttle(0.5, 210.0, 200.0, 0.0, Some(0.1));
        assert_eq!((t, i), (1.0, 0.0));
        let (t, i) = h.throttle(0.5, 201.0, 200.0, 0.0, Some(0.1));
        assert!((t - 0.551).abs() < 1e-12 && (i - 0.001).abs() < 1e-12, "{t} {i}");
        let (_, held) = h.throttle(0.5, 201.0, 200.0, i, None);
        assert_eq!(held, i);
        assert!(AirspeedHold { kp_per_mps: -1.0, ..h }.validate().is_err());
    }
}
