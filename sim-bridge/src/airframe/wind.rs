//! Wind-axis quantities: α, β, μ (wind-axis bank), γ (flight-path angle), q̄, lift,
//! drag and side force, and the exact wind-axis rates of a 6-DOF state.

use nalgebra::Vector3;

use super::{AirState, Loads};

/// Wind-axis quantities at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindAxes {
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// Wind-axis bank angle (the bank of the velocity vector about itself), rad, (−π, π].
    pub mu_rad: f64,
    /// Flight-path angle, rad.
    pub gamma_rad: f64,
    /// Dynamic pressure, Pa.
    pub qbar_pa: f64,
    /// Lift (along −z wind), N.
    pub lift_n: f64,
    /// Drag (along −x wind), N.
    pub drag_n: f64,
    /// Wind-axis side force (along +y wind), N.
    pub side_n: f64,
}

/// sin and cos of α, β, φ and θ, computed once for the several wind-axis formulas of one
/// state (bit-identical to each formula taking them itself).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Trig {
    pub(crate) sa: f64,
    pub(crate) ca: f64,
    pub(crate) sb: f64,
    pub(crate) cb: f64,
    sp: f64,
    cp: f64,
    st: f64,
    ct: f64,
}

impl Trig {
    /// The sines and cosines of α, β, φ, θ (rad).
    pub(crate) fn new(alpha: f64, beta: f64, phi: f64, theta: f64) -> Self {
        let (sa, ca) = alpha.sin_cos();
        let (sb, cb) = beta.sin_cos();
        let (sp, cp) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        Trig { sa, ca, sb, cb, sp, cp, st, ct }
    }

    /// (sin φ, cos φ, sin θ, cos θ).
    pub(crate) fn attitude(&self) -> (f64, f64, f64, f64) {
        (self.sp, self.cp, self.st, self.ct)
    }
}

/// sin μ cos γ and cos μ cos γ as functions of (α, β, φ, θ), with their partial
/// derivatives: `[value, d/dα, d/dβ, d/dφ, d/dθ]`.
struct MuTerms {
    s: [f64; 5],
    c: [f64; 5],
}

fn mu_terms(alpha: f64, beta: f64, phi: f64, theta: f64) -> MuTerms {
    mu_terms_trig(&Trig::new(alpha, beta, phi, theta))
}

fn mu_terms_trig(t: &Trig) -> MuTerms {
    let Trig { sa, ca, sb, cb, sp, cp, st, ct } = *t;
    MuTerms {
        s: [
            st * ca * sb + sp * ct * cb - sa * sb * cp * ct,
            -st * sa * sb - ca * sb * cp * ct,
            st * ca * cb - sp * ct * sb - sa * cb * cp * ct,
            cp * ct * cb + sa * sb * sp * ct,
            ct * ca * sb - sp * st * cb + sa * sb * cp * st,
        ],
        c: [st * sa + ca * cp * ct, st * ca - sa * cp * ct, 0.0, -ca * sp * ct, ct * sa - ca * cp * st],
    }
}

/// sin γ from (α, β, φ, θ) (f16-checks.md §2.1).
pub fn sin_gamma(alpha: f64, beta: f64, phi: f64, theta: f64) -> f64 {
    sin_gamma_trig(&Trig::new(alpha, beta, phi, theta))
}

fn sin_gamma_trig(t: &Trig) -> f64 {
    let Trig { sa, ca, sb, cb, sp, cp, st, ct } = *t;
    ca * cb * st - (sp * sb + cp * sa * cb) * ct
}

/// μ from (α, β, φ, θ), in (−π, π].
pub fn mu(alpha: f64, beta: f64, phi: f64, theta: f64) -> f64 {
    let t = mu_terms(alpha, beta, phi, theta);
    t.s[0].atan2(t.c[0])
}

/// μ and γ of a state and their sines and cosines, from one evaluation of its direction
/// cosines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MuGamma {
    /// μ in (−π, π], as [`mu`] gives it, rad.
    pub(crate) mu: f64,
    /// γ = asin(sin γ), sin γ as [`sin_gamma`] gives it clamped to [−1, 1], rad.
    pub(crate) gamma: f64,
    /// sin μ: sin μ cos γ over cos γ, no trigonometric call. At the vertical, where μ is
    /// undefined, 0 (and cos μ 1), as μ = atan2(0, 0) = 0 gives.
    pub(crate) sin_mu: f64,
    /// cos μ.
    pub(crate) cos_mu: f64,
    /// sin γ.
    pub(crate) sin_gamma: f64,
    /// cos γ = |(sin μ cos γ, cos μ cos γ)| ≥ 0.
    pub(crate) cos_gamma: f64,
}

/// [`MuGamma`] from the state's [`Trig`]: the angles bit for bit as [`mu`] and asin of
/// [`sin_gamma`] give them, their sines and cosines equal to theirs to rounding.
pub(crate) fn mu_gamma_trig(t: &Trig) -> MuGamma {
    let m = mu_terms_trig(t);
    let (smcg, cmcg) = (m.s[0], m.c[0]);
    let cg = (smcg * smcg + cmcg * cmcg).sqrt();
    let sg = sin_gamma_trig(t).clamp(-1.0, 1.0);
    let (sin_mu, cos_mu) = if cg > 0.0 { (smcg / cg, cmcg / cg) } else { (0.0, 1.0) };
    MuGamma { mu: smcg.atan2(cmcg), gamma: sg.asin(), sin_mu, cos_mu, sin_gamma: sg, cos_gamma: cg }
}

/// Partial derivatives of μ with respect to (α, β, φ, θ).
pub fn mu_partials(alpha: f64, beta: f64, phi: f64, theta: f64) -> [f64; 4] {
    mu_partials_trig(&Trig::new(alpha, beta, phi, theta))
}

fn mu_partials_trig(t: &Trig) -> [f64; 4] {
    let t = mu_terms_trig(t);
    let n = t.s[0] * t.s[0] + t.c[0] * t.c[0];
    let mut d = [0.0; 4];
    for (i, di) in d.iter_mut().enumerate() {
        *di = (t.c[0] * t.s[i + 1] - t.s[0] * t.c[i + 1]) / n;
    }
    d
}

/// Airspeed, α, β and μ rates from body-axis velocity and its derivative and the
/// Euler angles and their rates: the exact kinematics of the 6-DOF state, for any
/// forces. Returns `[V̇, α̇, β̇, μ̇]`.
pub fn wind_rates(
    v_b: &Vector3<f64>,
    v_b_dot: &Vector3<f64>,
    phi: f64,
    theta: f64,
    phi_dot: f64,
    theta_dot: f64,
) -> [f64; 4] {
    let (u, v, w) = (v_b[0], v_b[1], v_b[2]);
    let vt = v_b.norm();
    let alpha = w.atan2(u);
    let beta = (v / vt).asin();
    wind_rates_trig(v_b, v_b_dot, &Trig::new(alpha, beta, phi, theta), phi_dot, theta_dot)
}

/// [`wind_rates`] given the [`Trig`] of the state's α, β (as `v_b` gives them), φ and θ.
pub(crate) fn wind_rates_trig(
    v_b: &Vector3<f64>,
    v_b_dot: &Vector3<f64>,
    t: &Trig,
    phi_dot: f64,
    theta_dot: f64,
) -> [f64; 4] {
    let (u, v, w) = (v_b[0], v_b[1], v_b[2]);
    let (ud, vd, wd) = (v_b_dot[0], v_b_dot[1], v_b_dot[2]);
    let vt = v_b.norm();
    let vt_dot = (u * ud + v * vd + w * wd) / vt;
    let alpha_dot = (u * wd - w * ud) / (u * u + w * w);
    let beta_dot = (vt * vd - v * vt_dot) / (vt * vt * t.cb);
    let d = mu_partials_trig(t);
    let mu_dot = d[0] * alpha_dot + d[1] * beta_dot + d[2] * phi_dot + d[3] * theta_dot;
    [vt_dot, alpha_dot, beta_dot, mu_dot]
}

impl WindAxes {
    /// Wind-axis quantities of a state with its loads (f16-checks.md §2.1).
    pub fn new(s: &AirState, loads: &Loads) -> Self {
        Self::with_trig(s, loads, &Trig::new(s.alpha_rad, s.beta_rad, s.phi_rad, s.theta_rad))
    }

    /// [`WindAxes::new`] given the [`Trig`] of `s`.
    pub(crate) fn with_trig(s: &AirState, loads: &Loads, t: &Trig) -> Self {
        Self::with_mu_gamma(s, loads, t, &mu_gamma_trig(t))
    }

    /// [`WindAxes::with_trig`] given also the [`MuGamma`] of `s`.
    pub(crate) fn with_mu_gamma(s: &AirState, loads: &Loads, t: &Trig, mg: &MuGamma) -> Self {
        let (sa, ca, sb, cb) = (t.sa, t.ca, t.sb, t.cb);
        let f = &loads.aero_force_b_n;
        let (x, y, z) = (f[0], f[1], f[2]);
        WindAxes {
            alpha_rad: s.alpha_rad,
            beta_rad: s.beta_rad,
            mu_rad: mg.mu,
            gamma_rad: mg.gamma,
            qbar_pa: loads.air.qbar_pa,
            lift_n: x * sa - z * ca,
            drag_n: -(ca * cb * x + sb * y + sa * cb * z),
            side_n: -ca * sb * x + cb * y - sa * sb * z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mu_and_gamma_sines_from_the_direction_cosines_equal_those_of_the_angles() {
        let mut n = 0;
        for a in [-0.3, 0.0, 0.17, 0.6] {
            for b in [-0.2, 0.0, 0.05] {
                for p in [-3.0, -1.2, 0.0, 0.7, 2.9] {
                    for t in [-1.5, -0.4, 0.0, 0.3, 1.2, 1.5] {
                        let tr = Trig::new(a, b, p, t);
                        let mg = mu_gamma_trig(&tr);
                        let (mu, gamma) = (mu(a, b, p, t), sin_gamma(a, b, p, t).clamp(-1.0, 1.0).asin());
                        assert_eq!((mg.mu, mg.gamma), (mu, gamma), "the angles, bit for bit");
                        let MuGamma { sin_mu: sm, cos_mu: cm, sin_gamma: sg, cos_gamma: cg, .. } = mg;
                        for (got, want) in [(sm, mu.sin()), (cm, mu.cos()), (sg, gamma.sin()), (cg, gamma.cos())] {
                            assert!((got - want).abs() < 1e-12, "α {a} β {b} φ {p} θ {t}: {got} against {want}");
                        }
                        n += 1;
                    }
                }
            }
        }
        assert_eq!(n, 360);
        // straight up (γ = 90°): μ is undefined and taken as 0, as `mu` gives it
        let MuGamma { sin_mu: sm, cos_mu: cm, sin_gamma: sg, cos_gamma: cg, .. } =
            mu_gamma_trig(&Trig::new(0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2));
        assert!(
            sm.abs() < 1e-12 && (cm - 1.0).abs() < 1e-12 && (sg - 1.0).abs() < 1e-15 && cg < 1e-12,
            "{sm} {cm} {sg} {cg}"
        );
    }

    #[test]
    fn mu_partials_match_finite_differences() {
        let (a, b, p, t) = (0.2, -0.1, 0.7, 0.3);
        let d = mu_partials(a, b, p, t);
        let h = 1e-6;
        let fd = [
            (mu(a + h, b, p, t) - mu(a - h, b, p, t)) / (2.0 * h),
            (mu(a, b + h, p, t) - mu(a, b - h, p, t)) / (2.0 * h),
            (mu(a, b, p + h, t) - mu(a, b, p - h, t)) / (2.0 * h),
            (mu(a, b, p, t + h) - mu(a, b, p, t - h)) / (2.0 * h),
        ];
        for i in 0..4 {
            assert!((d[i] - fd[i]).abs() < 1e-8, "partial {i}: {} vs {}", d[i], fd[i]);
        }
    }

    #[test]
    fn wings_level_zero_sideslip_has_zero_mu_and_gamma_theta_minus_alpha() {
        assert_eq!(mu(0.1, 0.0, 0.0, 0.1), 0.0);
        assert!((sin_gamma(0.1, 0.0, 0.0, 0.25).asin() - 0.15).abs() < 1e-14);
        // banked with zero alpha and beta: mu = phi
        assert!((mu(0.0, 0.0, 0.6, 0.0) - 0.6).abs() < 1e-14);
    }
}
