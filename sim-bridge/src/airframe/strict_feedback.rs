//! The strict-feedback form of the wind-axis and moment equations
//! (f16-checks.md §2): ẋ1 = f1 + g1·x2, ẋ2 = f2 + g2·u with x1 = [α, β, μ],
//! x2 = [p, q, r], u = [δa, δe, δr] (rad).
//!
//! f1 is evaluated with the lift and side force at the given deflections, which
//! makes ẋ1 = f1 + g1·x2 an exact identity of the 6-DOF model. The elevator enters
//! the pitching moment through a table; g2 uses its secant slope at the given δe,
//! which makes ẋ2 = f2 + g2·u exact too.

use nalgebra::{Matrix3, Vector3};

use super::aero::ControlSplit;
use super::wind::{mu_gamma_trig, Trig};
use super::{AirState, Airframe, Surfaces, TableCache, WindAxes};

/// f1, g1, g1⁻¹, f2, g2 at one state (SI, rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrictFeedback {
    /// Drift of [α̇, β̇, μ̇], rad/s.
    pub f1: Vector3<f64>,
    /// Input matrix of [p, q, r] in [α̇, β̇, μ̇].
    pub g1: Matrix3<f64>,
    /// Closed-form inverse of g1 (valid for cos β ≠ 0).
    pub g1_inv: Matrix3<f64>,
    /// Drift of [ṗ, q̇, ṙ] at zero deflections, rad/s².
    pub f2: Vector3<f64>,
    /// Input matrix of [δa, δe, δr] (rad) in [ṗ, q̇, ṙ], rad/s² per rad.
    pub g2: Matrix3<f64>,
    /// The wind-axis quantities used.
    pub wind: WindAxes,
    /// cos β of the state, so a user of the model needs no trigonometric call of its own.
    pub cos_beta: f64,
    /// cos γ (≥ 0) of the state.
    pub cos_gamma: f64,
}

/// g1(α, β).
pub fn g1(alpha: f64, beta: f64) -> Matrix3<f64> {
    let (sa, ca) = alpha.sin_cos();
    g1_from(sa, ca, beta.cos(), beta.tan())
}

/// g1 from sin α, cos α, cos β and tan β.
fn g1_from(sa: f64, ca: f64, cb: f64, tb: f64) -> Matrix3<f64> {
    Matrix3::new(-ca * tb, 1.0, -sa * tb, sa, 0.0, -ca, ca / cb, 0.0, sa / cb)
}

/// The closed-form g1⁻¹(α, β).
pub fn g1_inv(alpha: f64, beta: f64) -> Matrix3<f64> {
    let (sa, ca) = alpha.sin_cos();
    let (sb, cb) = beta.sin_cos();
    g1_inv_from(sa, ca, sb, cb)
}

/// g1⁻¹ from the sines and cosines of α and β.
fn g1_inv_from(sa: f64, ca: f64, sb: f64, cb: f64) -> Matrix3<f64> {
    Matrix3::new(0.0, sa, ca * cb, 1.0, 0.0, sb, 0.0, -ca, sa * cb)
}

impl Airframe {
    /// Secant slope of CM in δe (per deg) at (α, δe), deg: [CM(α, δe) − CM(α, 0)]/δe, from
    /// the table values `split` read; at δe = 0 the mean of the two one-sided slopes.
    fn cm_elevator_slope_per_deg(&self, alpha_deg: f64, el_deg: f64, split: &ControlSplit) -> f64 {
        let cm = &self.aero.cm;
        if el_deg.abs() > 1e-9 {
            (split.cm_el - split.cm_zero_el) / el_deg
        } else {
            let h = 1e-3;
            (cm.eval(h, alpha_deg) - cm.eval(-h, alpha_deg)) / (2.0 * h)
        }
    }

    /// f1, g1, g1⁻¹, f2, g2 at state `s`, deflections `u` and c.g. `xcg_chord`.
    /// Aerodynamic terms carry this airframe's `aero_scale`.
    pub fn strict_feedback(&self, s: &AirState, u: &Surfaces, xcg_chord: f64) -> StrictFeedback {
        self.strict_feedback_with(s, u, xcg_chord, &TableCache::default())
    }

    /// [`Airframe::strict_feedback`] with the loads read through `cache` (this airframe's).
    pub(crate) fn strict_feedback_with(
        &self,
        s: &AirState,
        u: &Surfaces,
        xcg_chord: f64,
        cache: &TableCache,
    ) -> StrictFeedback {
        let (loads, zero_moment, split) = self.loads_split_with(s, u, xcg_chord, cache);
        // one set of sines and cosines for the wind axes, f1, g1 and g1⁻¹
        let trig = Trig::new(s.alpha_rad, s.beta_rad, s.phi_rad, s.theta_rad);
        let mg = mu_gamma_trig(&trig);
        let wind = WindAxes::with_mu_gamma(s, &loads, &trig, &mg);
        let m = self.mass.mass_kg;
        let g = self.mass.gravity_mps2;
        let v = s.vt_mps;
        let t = loads.thrust_n;
        let (sa, ca, sb, cb) = (trig.sa, trig.ca, trig.sb, trig.cb);
        let tb = sb / cb;
        let (sm, cm, sg, cg) = (mg.sin_mu, mg.cos_mu, mg.sin_gamma, mg.cos_gamma);
        let tg = sg / cg;
        let (l, y) = (wind.lift_n, wind.side_n);
        let mv = m * v;
        let f1 = Vector3::new(
            (-l - t * sa + m * g * cg * cm) / (mv * cb),
            (y - t * ca * sb + m * g * cg * sm) / mv,
            ((l + t * sa) * (tb + tg * sm) + (y - t * ca * sb) * tg * cm) / mv - g / v * cg * cm * tb,
        );

        // f2: the moment equations at zero deflections.
        let f2 = self.angular_acceleration(&s.omega_b(), &zero_moment);

        // g2: control effectiveness, per rad of deflection.
        let geo = &self.geometry;
        let ad = &self.aero;
        let k = self.aero_scale.overall * self.aero_scale.control * 180.0 / std::f64::consts::PI;
        let qs = loads.air.qbar_pa * geo.wing_area_m2;
        let (qsb, qsc) = (qs * geo.span_m, qs * geo.chord_m);
        let dx = geo.xcg_ref_chord - xcg_chord;
        let a_deg = s.alpha_rad.to_degrees();
        let cbar_b = geo.chord_m / geo.span_m;
        let la = k * qsb / ad.aileron_norm_deg * split.dlda;
        let lr = k * qsb / ad.rudder_norm_deg * split.dldr;
        let na = k * qsb / ad.aileron_norm_deg * (split.dnda - ad.cy_aileron * dx * cbar_b);
        let nr = k * qsb / ad.rudder_norm_deg * (split.dndr - ad.cy_rudder * dx * cbar_b);
        let me = k
            * qsc
            * (self.cm_elevator_slope_per_deg(a_deg, u.elevator_rad.to_degrees(), &split)
                + ad.cz_elevator / ad.cz_elevator_norm_deg * dx);
        let c = &self.inertia;
        let g2 = Matrix3::new(
            c.c3 * la + c.c4 * na,
            0.0,
            c.c3 * lr + c.c4 * nr,
            0.0,
            c.c7 * me,
            0.0,
            c.c4 * la + c.c9 * na,
            0.0,
            c.c4 * lr + c.c9 * nr,
        );
        let g1 = g1_from(sa, ca, cb, tb);
        StrictFeedback { f1, g1, g1_inv: g1_inv_from(sa, ca, sb, cb), f2, g2, wind, cos_beta: cb, cos_gamma: cg }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_inverse_inverts_g1() {
        for &(a, b) in &[(0.0, 0.0), (0.3, -0.2), (-0.1, 0.5), (0.7, 0.35)] {
            let p = g1(a, b) * g1_inv(a, b);
            assert!((p - Matrix3::identity()).norm() < 1e-14, "({a}, {b})");
            assert!((g1(a, b).determinant() + 1.0 / f64::cos(b)).abs() < 1e-13);
        }
    }
}
