//! A PX4-style fixed-wing PID cascade: the baseline the paper's controller is compared
//! against. It knows no aircraft model, only the wind-axis kinematics.
//!
//! Per step, with x1 = [α, β, μ] measured (μ from α, β, φ, θ) and ω = [p, q, r]:
//! 1. the setpoint is clamped to the same envelope as the CFBS and prefiltered by the same
//!    [`Prefilter`] (time constant τ), giving y_c and ẏ_c, so both controllers track the same
//!    reference;
//! 2. outer loop, P on the angle errors x̃1 = x1 − y_c (μ error wrapped to (−π, π]): the
//!    wind-axis rate demand v = ẏ_c − K_angle ⊙ x̃1 is mapped to body rates through the
//!    kinematics only, ω_sp = g1⁻¹(α, β)·v (the closed form
//!    [`sim_bridge::airframe::strict_feedback::g1_inv`]), then limited per axis;
//! 3. inner loop, PI + feed-forward on the body rates, per axis:
//!    δ = δ_trim + s·(FF·ω_sp + P·(ω_sp − ω) + I∫(ω_sp − ω) dt), with the surface sign
//!    s = [`SURFACE_SIGN`] (on this F-16 a positive deflection of each surface gives a
//!    negative moment), then the surface limits;
//! 4. the same airspeed-hold PI on throttle as [`super::aircraft`].
//!
//! Anti-windup: each rate integrator (held in surface units, rad) is clamped to
//! [`PidSettings::integrator_limit`], and it does not integrate on a step where its surface
//! would be beyond its limit and the increment pushes it further out (conditional
//! integration).
//!
//! A non-finite result (from the measurement, the setpoint or the arithmetic) resets the
//! controller and commands trim, loudly (a `tracing` error and [`AircraftOutput::fault`]).
//! An invalid `dt` (≤ 0 or not finite) advances nothing (no prefilter or integrator step)
//! but still produces the output of the current state.
//!
//! A plain struct: no allocation, no I/O, no clock. SI units and radians throughout.

use nalgebra::Vector3;
use sim_bridge::airframe::strict_feedback::g1_inv;
use sim_bridge::airframe::wind::mu as wind_mu;
use sim_bridge::airframe::Surfaces;

use super::aircraft::{AircraftOutput, AircraftSettings, Measurement, Setpoint, TrimPoint};
use super::reference::{AirspeedHold, Reference, ReferenceOutput, ReferenceSettings};
use super::{check_non_negative, check_positive, wrap_pi, ConfigError};

/// The moment sign of a positive deflection of [δa, δe, δr] on this F-16: positive aileron
/// gives a negative rolling moment, positive (trailing-edge down) elevator a nose-down
/// pitching moment, positive rudder a nose-left yawing moment. The rate loop multiplies
/// its demand by this, so its gains are positive.
pub const SURFACE_SIGN: [f64; 3] = [-1.0, -1.0, -1.0];

/// Every tunable of the PID cascade (SI units, radians). Per-axis arrays are
/// [α, β, μ] for the angle loop and [p, q, r] (→ [δa, δe, δr]) for the rate loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidSettings {
    /// Outer-loop P gains on the [α, β, μ] errors, 1/s (≥ 0).
    pub angle_p: [f64; 3],
    /// Inner-loop P gains on the [p, q, r] errors, rad of surface per rad/s (≥ 0).
    pub rate_p: [f64; 3],
    /// Inner-loop I gains on the [p, q, r] errors, rad of surface per rad of integrated
    /// rate error (1/s · rad per rad/s) (≥ 0).
    pub rate_i: [f64; 3],
    /// Inner-loop feed-forward of the rate setpoints, rad of surface per rad/s (≥ 0).
    pub rate_ff: [f64; 3],
    /// Limits on the [p, q, r] setpoints (symmetric), rad/s (> 0).
    pub rate_sp_limit: [f64; 3],
    /// Limits on the rate integrators (symmetric), rad of surface (≥ 0).
    pub integrator_limit: [f64; 3],
    /// Surface limits [δa, δe, δr] (symmetric), rad (> 0).
    pub surface_limit: [f64; 3],
    /// The envelope and reference prefilter (as the CFBS's).
    pub reference: ReferenceSettings,
    /// The airspeed hold (as the CFBS's).
    pub airspeed_hold: AirspeedHold,
}

impl PidSettings {
    /// These gains with the settings every controller shares taken from `a`, the controller
    /// under test's: surface limits, prefilter, envelope and airspeed hold — so a baseline
    /// tracks the same y_c within the same limits whatever `--params` says.
    pub fn sharing(mut self, a: &AircraftSettings) -> Self {
        self.surface_limit = a.surface_limit;
        self.reference = a.reference;
        self.airspeed_hold = a.airspeed_hold;
        self
    }

    /// The untuned seed of the search that found [`PidSettings::default`] (the former
    /// `examples/tune_pid.rs`, `docs/pid-tuning.md`; rate P from the surface effectiveness at
    /// the 238.9 m/s, 3048 m trim: about 75, 18 and 6.4 rad/s² per rad).
    pub fn seed() -> Self {
        PidSettings {
            angle_p: [5.0, 3.0, 3.0],
            rate_p: [0.1, 0.5, 1.0],
            rate_i: [0.2, 1.0, 1.0],
            rate_ff: [0.05, 0.2, 0.1],
            ..PidSettings::default()
        }
    }
}

impl Default for PidSettings {
    /// `cfbs tune params/campaigns/tuning.toml --controller pid --budget 61` (300 runs, the
    /// same campaign, cost and budget as the CFBS's defaults; 55 evaluations, its 9 gains × 3
    /// rounds) from the gains of the former `examples/tune_pid.rs` (angle P 15, 9.45, 2.64;
    /// rate P 0.1875, 0.21, 1; FF 0.0315, 0.106875, 0.11664; `docs/pid-tuning.md`): cost 1 →
    /// 0.395, no departure before or after. The rate integrators are 0 (log-space steps cannot
    /// leave 0). Limits as documented on the fields; the prefilter, envelope and airspeed
    /// hold are [`AircraftSettings::default`]'s, so both controllers track the same y_c.
    fn default() -> Self {
        let a = AircraftSettings::default();
        PidSettings {
            angle_p: [10.61, 9.45, 3.1395],
            rate_p: [0.4460, 0.4995, 1.0],
            rate_i: [0.0, 0.0, 0.0],
            rate_ff: [0.063, 0.106875, 0.06935],
            rate_sp_limit: [1.5, 0.5, 0.5],
            integrator_limit: [15f64.to_radians(); 3],
            surface_limit: a.surface_limit,
            reference: a.reference,
            airspeed_hold: a.airspeed_hold,
        }
    }
}

impl PidSettings {
    /// Checks every setting.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`] for a negative or non-finite gain or integrator limit,
    /// or a rate-setpoint limit, surface limit, τ, envelope half-width or airspeed bound
    /// that is not finite and > 0; [`ConfigError::NonFinite`] for a non-finite α bound.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for i in 0..3 {
            check_non_negative(self.angle_p[i], "pid angle_p")?;
            check_non_negative(self.rate_p[i], "pid rate_p")?;
            check_non_negative(self.rate_i[i], "pid rate_i")?;
            check_non_negative(self.rate_ff[i], "pid rate_ff")?;
            check_non_negative(self.integrator_limit[i], "pid integrator_limit")?;
            check_positive(self.rate_sp_limit[i], "pid rate_sp_limit")?;
            check_positive(self.surface_limit[i], "pid surface_limit")?;
        }
        self.reference.validate()?;
        self.airspeed_hold.validate()
    }
}

/// Snapshot of the last step, for logging and telemetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidStatus {
    /// Measured x1 = [α, β, μ], rad.
    pub x1: Vector3<f64>,
    /// Measured x2 = [p, q, r], rad/s.
    pub x2: Vector3<f64>,
    /// The setpoint after the envelope clamp, rad.
    pub command: Vector3<f64>,
    /// Prefiltered command y_c, rad.
    pub yc: Vector3<f64>,
    /// ẏ_c, rad/s.
    pub yc_dot: Vector3<f64>,
    /// Angle errors x̃1 = x1 − y_c (μ wrapped), rad (the CFBS's x̃1).
    pub angle_error: Vector3<f64>,
    /// Body-rate setpoints [p, q, r] after the limits, rad/s.
    pub rate_sp: Vector3<f64>,
    /// Which rate setpoints hit their limit.
    pub rate_sp_limited: [bool; 3],
    /// Rate errors ω_sp − ω, rad/s.
    pub rate_error: Vector3<f64>,
    /// Rate integrators I∫(ω_sp − ω) dt, rad of surface (before the surface sign).
    pub integrator: Vector3<f64>,
    /// Surfaces before the limits, rad.
    pub u_raw: Vector3<f64>,
    /// The last output (surfaces after the limits, throttle, saturation, fault).
    pub output: AircraftOutput,
    /// The setpoint was clamped to the envelope this step.
    pub clamped: bool,
    /// Faults since construction.
    pub faults: u64,
}

/// The PID cascade.
#[derive(Debug, Clone)]
pub struct PidController {
    settings: PidSettings,
    trim: TrimPoint,
    reference: Reference,
    integrator: Vector3<f64>,
    airspeed_integral: f64,
    initialized: bool,
    faults: u64,
    status: PidStatus,
}

impl PidController {
    /// A controller falling back to `trim`.
    ///
    /// # Errors
    /// [`PidSettings::validate`]'s.
    pub fn new(settings: PidSettings, trim: TrimPoint) -> Result<Self, ConfigError> {
        settings.validate()?;
        let reference = Reference::new(settings.reference)?;
        let u0 = trim.surfaces.to_vector();
        Ok(PidController {
            settings,
            trim,
            reference,
            integrator: Vector3::zeros(),
            airspeed_integral: 0.0,
            initialized: false,
            faults: 0,
            status: PidStatus {
                x1: Vector3::zeros(),
                x2: Vector3::zeros(),
                command: Vector3::zeros(),
                yc: Vector3::zeros(),
                yc_dot: Vector3::zeros(),
                angle_error: Vector3::zeros(),
                rate_sp: Vector3::zeros(),
                rate_sp_limited: [false; 3],
                rate_error: Vector3::zeros(),
                integrator: Vector3::zeros(),
                u_raw: u0,
                output: AircraftOutput {
                    surfaces: trim.surfaces,
                    throttle: trim.throttle,
                    saturated: [false; 3],
                    fault: false,
                },
                clamped: false,
                faults: 0,
            },
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &PidSettings {
        &self.settings
    }

    /// Applies new settings, keeping the state (integrators are re-clamped to the new
    /// limits). Nothing is applied on error.
    ///
    /// # Errors
    /// [`PidSettings::validate`]'s.
    pub fn set_settings(&mut self, s: PidSettings) -> Result<(), ConfigError> {
        s.validate()?;
        self.reference.set_settings(s.reference)?;
        for i in 0..3 {
            self.integrator[i] = self.integrator[i].clamp(-s.integrator_limit[i], s.integrator_limit[i]);
        }
        self.settings = s;
        Ok(())
    }

    /// The trim the controller falls back to.
    pub fn trim(&self) -> &TrimPoint {
        &self.trim
    }

    /// The last step's snapshot.
    pub fn status(&self) -> PidStatus {
        self.status
    }

    /// Resets the prefilter (to the next measurement), the rate integrators and the
    /// airspeed integrator.
    pub fn reset(&mut self) {
        self.integrator = Vector3::zeros();
        self.airspeed_integral = 0.0;
        self.initialized = false;
    }

    fn trim_output(&self) -> AircraftOutput {
        AircraftOutput {
            surfaces: self.trim.surfaces,
            throttle: self.trim.throttle,
            saturated: [false; 3],
            fault: true,
        }
    }

    /// One control step: `dt` is the time since the previous step, s (ignored on the first).
    pub fn update(&mut self, m: &Measurement, sp: &Setpoint, dt: f64) -> AircraftOutput {
        let s = self.settings;
        let mu = wind_mu(m.alpha_rad, m.beta_rad, m.phi_rad, m.theta_rad);
        let x1 = Vector3::new(m.alpha_rad, m.beta_rad, mu);
        let x2 = m.omega_b_radps;
        let advance = self.initialized && dt.is_finite() && dt > 0.0;

        // 1. reference: the envelope and prefilter every controller shares.
        let ReferenceOutput { command: cmd, airspeed_mps: v_cmd, clamped, yc, yc_dot } =
            self.reference.step(sp, &x1, m.vt_mps, !self.initialized, advance.then_some(dt));

        // 2. outer P loop → wind-axis rate demand → body-rate setpoints (kinematics only).
        let mut e1 = x1 - yc;
        e1[2] = wrap_pi(e1[2]);
        let v = yc_dot - Vector3::from(s.angle_p).component_mul(&e1);
        let w_raw = g1_inv(m.alpha_rad, m.beta_rad) * v;
        let mut w_sp = w_raw;
        let mut w_lim = [false; 3];
        for i in 0..3 {
            w_sp[i] = w_raw[i].clamp(-s.rate_sp_limit[i], s.rate_sp_limit[i]);
            w_lim[i] = w_sp[i] != w_raw[i];
        }

        // 3. inner PI + FF per axis, with conditional integration.
        let e2 = w_sp - x2;
        let trim_u = self.trim.surfaces.to_vector();
        let mut integ = self.integrator;
        let mut u_raw = Vector3::zeros();
        let mut u = Vector3::zeros();
        let mut sat = [false; 3];
        for i in 0..3 {
            let lim = s.surface_limit[i];
            let pd = s.rate_ff[i] * w_sp[i] + s.rate_p[i] * e2[i];
            if advance {
                let ilim = s.integrator_limit[i];
                let next = (integ[i] + s.rate_i[i] * e2[i] * dt).clamp(-ilim, ilim);
                let u_next = trim_u[i] + SURFACE_SIGN[i] * (pd + next);
                let outward = SURFACE_SIGN[i] * (next - integ[i]) * u_next > 0.0;
                if u_next.abs() <= lim || !outward {
                    integ[i] = next;
                }
            }
            u_raw[i] = trim_u[i] + SURFACE_SIGN[i] * (pd + integ[i]);
            u[i] = u_raw[i].clamp(-lim, lim);
            sat[i] = u[i] != u_raw[i];
        }

        // 4. airspeed hold (as the CFBS's).
        let (throttle, v_int) = s.airspeed_hold.throttle(
            self.trim.throttle,
            v_cmd,
            m.vt_mps,
            self.airspeed_integral,
            advance.then_some(dt),
        );

        // inputs too: a non-finite command on the first step after a reset leaves y_c finite
        let finite = u.iter().chain(integ.iter()).chain(yc.iter()).chain(cmd.iter()).all(|x| x.is_finite())
            && x1.iter().chain(x2.iter()).all(|x| x.is_finite())
            && throttle.is_finite()
            && v_cmd.is_finite()
            && v_int.is_finite();
        let out = if finite {
            self.integrator = integ;
            self.airspeed_integral = v_int;
            self.initialized = true;
            AircraftOutput { surfaces: Surfaces::from_vector(&u), throttle, saturated: sat, fault: false }
        } else {
            tracing::error!(?x1, ?x2, ?cmd, dt, "non-finite PID output: controller reset, commanding trim");
            self.reset();
            self.faults += 1;
            self.trim_output()
        };
        self.status = PidStatus {
            x1,
            x2,
            command: cmd,
            yc,
            yc_dot,
            angle_error: e1,
            rate_sp: w_sp,
            rate_sp_limited: w_lim,
            rate_error: e2,
            integrator: self.integrator,
            u_raw,
            output: out,
            clamped,
            faults: self.faults,
        };
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::runner::measure;
    use sim_bridge::airframe::Airframe;
    use sim_bridge::sim::{Command, SimConfig, Simulator};
    use sim_bridge::trim::{trim, Manoeuvre, Trim, TrimRequest};

    const V: f64 = 238.9;

    fn level_trim() -> (Airframe, Trim) {
        let af = Airframe::f16();
        let t =
            trim(&af, &TrimRequest { speed_mps: V, altitude_m: 3048.0, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level })
                .expect("level trim");
        (af, t)
    }

    fn trim_point(t: &Trim) -> TrimPoint {
        let c = t.command();
        TrimPoint { surfaces: c.surfaces, throttle: c.throttle }
    }

    /// Flies `settings` on the exact model (default actuators, 5 ms state delay) from the
    /// level trim with the setpoint trim + (Δα, μ) from `t_step`, for `t_end` s; returns the
    /// largest |x1 − command| per channel over [t_check, t_end] (rad).
    fn fly_step(settings: PidSettings, d_alpha: f64, mu: f64, t_step: f64, t_check: f64, t_end: f64) -> [f64; 3] {
        let (af, t) = level_trim();
        let config = SimConfig { state_delay_s: 0.005, ..SimConfig::default() };
        let mut sim = Simulator::new(af, config, t.body_state(), t.command()).expect("simulator");
        let mut pid = PidController::new(settings, trim_point(&t)).expect("settings");
        let dt = config.frame_s;
        let mut seen = sim.observe();
        let mut worst = [0.0f64; 3];
        for k in 0..(t_end / dt).round() as usize {
            let time = k as f64 * dt;
            let on = time >= t_step;
            let sp = Setpoint {
                alpha_rad: t.alpha_rad + if on { d_alpha } else { 0.0 },
                beta_rad: 0.0,
                mu_rad: if on { mu } else { 0.0 },
                airspeed_mps: V,
            };
            let truth = sim.observe();
            if time >= t_check {
                let w = &truth.wind;
                let e = [w.alpha_rad - sp.alpha_rad, w.beta_rad, wrap_pi(w.mu_rad - sp.mu_rad)];
                for i in 0..3 {
                    worst[i] = worst[i].max(e[i].abs());
                }
            }
            let out = pid.update(&measure(&seen), &sp, dt);
            assert!(!out.fault, "fault at {time} s");
            seen = sim.step(&Command { throttle: out.throttle, surfaces: out.surfaces });
        }
        worst
    }

    #[test]
    fn tuned_pid_tracks_an_alpha_step_within_0_3_deg_after_3_s() {
        let worst = fly_step(PidSettings::default(), 2f64.to_radians(), 0.0, 0.5, 3.5, 5.0);
        assert!(worst[0] < 0.3f64.to_radians(), "alpha error {:.3} deg", worst[0].to_degrees());
        assert!(worst[1] < 0.3f64.to_radians(), "beta error {:.3} deg", worst[1].to_degrees());
        // the bound discriminates: a weak angle loop (1/s) leaves a steady error above it
        let weak = PidSettings { angle_p: [1.0, 9.45, 2.64], ..PidSettings::default() };
        let worst = fly_step(weak, 2f64.to_radians(), 0.0, 0.5, 3.5, 5.0);
        assert!(worst[0] > 0.3f64.to_radians(), "weak alpha loop error {:.3} deg", worst[0].to_degrees());
    }

    #[test]
    fn tuned_pid_tracks_a_mu_step_within_2_deg_after_4_s() {
        let worst = fly_step(PidSettings::default(), 0.0, 20f64.to_radians(), 0.5, 4.5, 6.0);
        assert!(worst[2] < 2f64.to_radians(), "mu error {:.3} deg", worst[2].to_degrees());
        assert!(worst[1] < 0.5f64.to_radians(), "beta error {:.3} deg", worst[1].to_degrees());
        assert!(worst[0] < 0.5f64.to_radians(), "alpha error {:.3} deg", worst[0].to_degrees());
    }

    fn level_measurement(t: &Trim) -> Measurement {
        Measurement {
            vt_mps: V,
            alpha_rad: t.alpha_rad,
            beta_rad: 0.0,
            phi_rad: 0.0,
            theta_rad: t.theta_rad,
            omega_b_radps: Vector3::zeros(),
            alt_m: 3048.0,
        }
    }

    fn level_setpoint(t: &Trim) -> Setpoint {
        Setpoint { alpha_rad: t.alpha_rad, beta_rad: 0.0, mu_rad: 0.0, airspeed_mps: V }
    }

    #[test]
    fn non_finite_input_commands_trim_with_fault_and_recovers() {
        let (_, t) = level_trim();
        let tp = trim_point(&t);
        let mut pid = PidController::new(PidSettings::default(), tp).expect("settings");
        let good = level_measurement(&t);
        let sp = level_setpoint(&t);
        // move away from trim first, so that a trim output is distinguishable
        let mut m = good;
        m.omega_b_radps = Vector3::new(0.2, 0.1, -0.1);
        pid.update(&good, &sp, 0.005);
        let moved = pid.update(&m, &sp, 0.005);
        assert!(!moved.fault);
        assert_ne!(moved.surfaces, tp.surfaces);

        m.alpha_rad = f64::NAN;
        let out = pid.update(&m, &sp, 0.005);
        assert!(out.fault);
        assert_eq!(out.surfaces, tp.surfaces);
        assert_eq!(out.throttle, tp.throttle);
        assert_eq!(pid.status().faults, 1);
        assert!(pid.status().output.fault);

        // a non-finite setpoint channel keeps the last command (the shared reference), as the
        // CFBS's: no fault, and the μ command in force is the last finite one
        let out = pid.update(&good, &sp, 0.005);
        assert!(!out.fault);
        let bad_sp = Setpoint { mu_rad: f64::INFINITY, ..sp };
        let out = pid.update(&good, &bad_sp, 0.005);
        assert!(!out.fault && out.surfaces.to_vector().iter().all(|v| v.is_finite()));
        assert_eq!(pid.status().command[2], sp.mu_rad);
        assert_eq!(pid.status().faults, 1);

        // finite again: flies on, with finite integrators
        let out = pid.update(&good, &sp, 0.005);
        assert!(!out.fault);
        assert!(out.surfaces.to_vector().iter().all(|v| v.is_finite()));
        assert!(pid.status().integrator.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn integrators_do_not_wind_up_under_saturation() {
        let (_, t) = level_trim();
        let tp = trim_point(&t);
        let sp = level_setpoint(&t);
        let mut m = level_measurement(&t);
        // a large, persistent rate error the surfaces cannot remove
        m.omega_b_radps = Vector3::new(-3.0, -1.5, -1.5);
        let run = |s: PidSettings, m: &Measurement| {
            let mut pid = PidController::new(s, tp).expect("settings");
            for _ in 0..2000 {
                pid.update(m, &sp, 0.005);
            }
            pid
        };

        // I alone drives the surfaces, with a clamp (1 rad) too wide to be what bounds it
        let s = PidSettings {
            rate_p: [0.0; 3],
            rate_ff: [0.0; 3],
            rate_i: [2.0; 3],
            integrator_limit: [1.0; 3],
            ..PidSettings::default()
        };
        let mut pid = run(s, &m);
        let st = pid.status();
        for i in 0..3 {
            // integration stopped at the surface limit: the raw command ends within one
            // integration step of it, and the integrator far inside its clamp
            let step = s.rate_i[i] * st.rate_error[i].abs() * 0.005;
            let u = st.u_raw[i].abs();
            assert!((u - s.surface_limit[i]).abs() <= step + 1e-12, "u_raw[{i}] = {}: {st:?}", st.u_raw[i]);
            assert!(st.integrator[i].abs() < 0.5, "integrator[{i}] = {}", st.integrator[i]);
        }
        // so the surfaces come off the stop at once when the error reverses
        let before = st.output.surfaces.to_vector();
        let rev = Measurement { omega_b_radps: -m.omega_b_radps, ..m };
        let after = pid.update(&rev, &sp, 0.005).surfaces.to_vector();
        for i in 0..3 {
            assert!(after[i].abs() < before[i].abs(), "axis {i}: {} -> {}", before[i], after[i]);
        }

        // P alone saturates the surfaces: the integrators do not move at all
        let s =
            PidSettings { rate_i: [2.0; 3], integrator_limit: [1.0; 3], rate_p: [0.5; 3], ..PidSettings::default() };
        let st = run(s, &m).status();
        assert!(st.output.saturated.iter().all(|x| *x), "{st:?}");
        assert!(st.integrator.iter().all(|v| *v == 0.0), "{:?}", st.integrator);

        // the clamp holds where the surfaces do not saturate
        let lim = 2f64.to_radians();
        let s = PidSettings {
            rate_p: [0.0; 3],
            rate_ff: [0.0; 3],
            rate_i: [2.0; 3],
            integrator_limit: [lim; 3],
            ..PidSettings::default()
        };
        let st = run(s, &m).status();
        assert!(st.output.saturated.iter().all(|x| !*x));
        assert!(st.integrator.iter().all(|v| v.abs() <= lim + 1e-15), "{:?}", st.integrator);
        assert!(st.integrator.iter().all(|v| v.abs() > 0.99 * lim), "{:?}", st.integrator);
    }

    #[test]
    fn mu_error_is_wrapped_and_bad_settings_are_refused() {
        let (_, t) = level_trim();
        let mut pid = PidController::new(PidSettings::default(), trim_point(&t)).expect("settings");
        // banked at +179°, commanded −179°: a 2° error the short way, not 358°
        let mut m = level_measurement(&t);
        m.alpha_rad = 0.0;
        m.theta_rad = 0.0;
        m.phi_rad = 179f64.to_radians();
        let mut s = PidSettings::default();
        s.reference.envelope.mu_max_rad = std::f64::consts::PI;
        pid.set_settings(s).expect("settings");
        let sp = Setpoint { mu_rad: -179f64.to_radians(), ..level_setpoint(&t) };
        for _ in 0..600 {
            pid.update(&m, &sp, 0.005);
        }
        // y_c has settled at −179° (as +181°): x̃μ = 179° − 181° = −2°
        let st = pid.status();
        assert!((st.angle_error[2] + 2f64.to_radians()).abs() < 1e-3, "mu error {}", st.angle_error[2]);
        assert!(st.yc[2] > 180f64.to_radians(), "y_c turned the long way: {}", st.yc[2]);

        for bad in [
            PidSettings { angle_p: [-1.0, 1.0, 1.0], ..PidSettings::default() },
            PidSettings { rate_i: [0.0, f64::NAN, 0.0], ..PidSettings::default() },
            PidSettings { surface_limit: [0.0; 3], ..PidSettings::default() },
            {
                let mut b = PidSettings::default();
                b.reference.prefilter_tau_s = 0.0;
                b
            },
        ] {
            assert!(matches!(PidController::new(bad, trim_point(&t)), Err(ConfigError::NonPositive { .. })));
            assert!(pid.set_settings(bad).is_err());
        }
        assert_eq!(pid.settings(), &s);
    }
}
