//! Trim: steady wings-level flight, steady coordinated turns (Stevens & Lewis'
//! turn-coordination constraint) and steady pull-ups, by Newton's method with a
//! finite-difference Jacobian and a backtracking line search.
//!
//! Unknowns: throttle, elevator, α, aileron, rudder, β. Residual: V̇, α̇, β̇, ṗ, q̇, ṙ
//! of the 6-DOF model, with the engine at its equilibrium power
//! (power = gearing(throttle)) and φ, θ, p, q, r set by the constraints.

use nalgebra::{SMatrix, SVector};

use crate::airframe::{Airframe, Surfaces};
use crate::dynamics::{self, BodyState, BookState, ChannelDisturbance, Physics};
use crate::sim::Command;

/// The steady manoeuvre to trim for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Manoeuvre {
    /// Straight and level (γ = 0), wings level.
    Level,
    /// A steady coordinated level turn at this heading rate, rad/s (positive right).
    Turn {
        /// ψ̇, rad/s.
        rate_radps: f64,
    },
    /// A steady wings-level pull-up at this pitch rate, rad/s, through γ = 0.
    PullUp {
        /// q, rad/s.
        rate_radps: f64,
    },
}

/// A trim request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrimRequest {
    /// True airspeed, m/s.
    pub speed_mps: f64,
    /// Altitude, m.
    pub altitude_m: f64,
    /// c.g., fraction of the chord.
    pub xcg_chord: f64,
    /// The manoeuvre.
    pub manoeuvre: Manoeuvre,
}

/// A trimmed flight condition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Trim {
    /// Throttle, 0..1.
    pub throttle: f64,
    /// Elevator, deg.
    pub elevator_deg: f64,
    /// Aileron, deg.
    pub aileron_deg: f64,
    /// Rudder, deg.
    pub rudder_deg: f64,
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// Roll, rad.
    pub phi_rad: f64,
    /// Pitch, rad.
    pub theta_rad: f64,
    /// Body rates, rad/s.
    pub p_radps: f64,
    /// Body rates, rad/s.
    pub q_radps: f64,
    /// Body rates, rad/s.
    pub r_radps: f64,
    /// Engine power at equilibrium, %.
    pub power_pct: f64,
    /// Euclidean norm of the residual [V̇ (m/s²), α̇, β̇ (rad/s), ṗ, q̇, ṙ (rad/s²)].
    pub residual: f64,
    /// Whether the aircraft can fly it: the throttle is within 0..1. Only
    /// [`trim_unconstrained`] returns infeasible solutions; [`trim`] refuses them.
    pub feasible: bool,
    /// Newton iterations used.
    #[serde(skip)]
    pub iterations: usize,
    /// True airspeed, m/s.
    #[serde(skip)]
    pub speed_mps: f64,
    /// Altitude, m.
    #[serde(skip)]
    pub altitude_m: f64,
}

impl Trim {
    /// The trimmed state (heading north, at the origin) in the book's variables.
    pub fn book_state(&self) -> BookState {
        BookState {
            vt_mps: self.speed_mps,
            alpha_rad: self.alpha_rad,
            beta_rad: self.beta_rad,
            phi_rad: self.phi_rad,
            theta_rad: self.theta_rad,
            psi_rad: 0.0,
            p_radps: self.p_radps,
            q_radps: self.q_radps,
            r_radps: self.r_radps,
            north_m: 0.0,
            east_m: 0.0,
            alt_m: self.altitude_m,
            power_pct: self.power_pct,
        }
    }

    /// The trimmed state as a rigid body.
    pub fn body_state(&self) -> BodyState {
        self.book_state().to_body()
    }

    /// The trim command.
    pub fn command(&self) -> Command {
        Command {
            throttle: self.throttle,
            surfaces: Surfaces {
                aileron_rad: self.aileron_deg.to_radians(),
                elevator_rad: self.elevator_deg.to_radians(),
                rudder_rad: self.rudder_deg.to_radians(),
            },
        }
    }
}

/// Why a trim failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrimError {
    /// A request field is out of range.
    #[error("invalid trim request: {0}")]
    Invalid(String),
    /// Newton's method did not converge.
    #[error("no trim found (residual {residual:.3e} after {iterations} iterations): {reason}")]
    NoConvergence {
        /// Residual norm reached.
        residual: f64,
        /// Iterations used.
        iterations: usize,
        /// Why it stopped.
        reason: &'static str,
    },
}

/// Unknowns: throttle, elevator (rad), α, aileron (rad), rudder (rad), β.
type X = SVector<f64, 6>;

/// θ from the rate-of-climb constraint (γ given), Stevens & Lewis eq. 3.6-8.
fn theta_for_gamma(alpha: f64, beta: f64, phi: f64, gamma: f64) -> f64 {
    let a = alpha.cos() * beta.cos();
    let b = phi.sin() * beta.sin() + phi.cos() * alpha.sin() * beta.cos();
    let sg = gamma.sin();
    let num = a * b + sg * (a * a - sg * sg + b * b).sqrt();
    let den = a * a - sg * sg;
    num.atan2(den)
}

/// φ from the turn-coordination constraint, Stevens & Lewis eq. 3.6-7.
fn phi_for_turn(alpha: f64, beta: f64, gamma: f64, g_factor: f64) -> f64 {
    let g = g_factor;
    let (ca, ta) = (alpha.cos(), alpha.tan());
    let (sb, cb) = beta.sin_cos();
    let a = 1.0 - g * ta * sb;
    let b = gamma.sin() / cb;
    let c = 1.0 + g * g * cb * cb;
    let num = g * (cb / ca) * ((a - b * b) + b * ta * (c * (1.0 - b * b) + g * g * sb * sb).sqrt());
    let den = a * a - b * b * (1.0 + c * ta * ta);
    num.atan2(den)
}

struct Problem<'a> {
    airframe: &'a Airframe,
    req: TrimRequest,
}

impl Problem<'_> {
    fn book(&self, x: &X) -> BookState {
        let (alpha, beta) = (x[2], x[5]);
        let (phi, theta, p, q, r) = match self.req.manoeuvre {
            Manoeuvre::Level => (0.0, theta_for_gamma(alpha, beta, 0.0, 0.0), 0.0, 0.0, 0.0),
            Manoeuvre::Turn { rate_radps: w } => {
                let gf = w * self.req.speed_mps / self.airframe.mass.gravity_mps2;
                let phi = phi_for_turn(alpha, beta, 0.0, gf);
                let theta = theta_for_gamma(alpha, beta, phi, 0.0);
                (phi, theta, -w * theta.sin(), w * phi.sin() * theta.cos(), w * phi.cos() * theta.cos())
            }
            Manoeuvre::PullUp { rate_radps: q } => (0.0, theta_for_gamma(alpha, beta, 0.0, 0.0), 0.0, q, 0.0),
        };
        BookState {
            vt_mps: self.req.speed_mps,
            alpha_rad: alpha,
            beta_rad: beta,
            phi_rad: phi,
            theta_rad: theta,
            psi_rad: 0.0,
            p_radps: p,
            q_radps: q,
            r_radps: r,
            north_m: 0.0,
            east_m: 0.0,
            alt_m: self.req.altitude_m,
            power_pct: self.airframe.engine.gearing_pct(x[0]),
        }
    }

    fn surfaces(x: &X) -> Surfaces {
        Surfaces { aileron_rad: x[3], elevator_rad: x[1], rudder_rad: x[4] }
    }

    fn residual(&self, x: &X) -> X {
        let book = self.book(x);
        let body = book.to_body();
        let d = dynamics::derivative(
            self.airframe,
            &Physics::default(),
            self.req.xcg_chord,
            &body,
            &Self::surfaces(x),
            x[0],
            &ChannelDisturbance::default(),
        );
        let (rates, _) = BookState::rates(&body, &d);
        X::from_column_slice(&[
            rates.vt_mps,
            rates.alpha_rad,
            rates.beta_rad,
            rates.p_radps,
            rates.q_radps,
            rates.r_radps,
        ])
    }
}

/// Trims `airframe` for `req`: a solution the aircraft can fly, or an error — among them
/// `NoConvergence` with the reason "it needs a throttle outside 0..1" when the equilibrium
/// exists only beyond full throttle (use [`trim_unconstrained`] to see it).
pub fn trim(airframe: &Airframe, req: &TrimRequest) -> Result<Trim, TrimError> {
    let t = trim_unconstrained(airframe, req)?;
    if !t.feasible {
        return Err(TrimError::NoConvergence {
            residual: t.residual,
            iterations: t.iterations,
            reason: "it needs a throttle outside 0..1",
        });
    }
    Ok(t)
}

/// Trims `airframe` for `req` without the throttle's 0..1 limit: the equilibrium of the
/// equations, marked `feasible: false` when it needs a throttle outside 0..1 (Stevens &
/// Lewis' 0.3 rad/s pull-up at 502 ft/s, sea level, c.g. 0.3 needs 1.023). For reporting;
/// whatever flies the result needs [`trim`].
pub fn trim_unconstrained(airframe: &Airframe, req: &TrimRequest) -> Result<Trim, TrimError> {
    let finite = [req.speed_mps, req.altitude_m, req.xcg_chord].iter().all(|v| v.is_finite());
    if !finite {
        return Err(TrimError::Invalid("speed, altitude and c.g. must be finite".into()));
    }
    if !(30.0..=400.0).contains(&req.speed_mps) {
        return Err(TrimError::Invalid(format!("speed {} m/s outside 30..400 m/s", req.speed_mps)));
    }
    if !(-500.0..=15_240.0).contains(&req.altitude_m) {
        return Err(TrimError::Invalid(format!("altitude {} m outside -500..15240 m", req.altitude_m)));
    }
    if !(0.0..=1.0).contains(&req.xcg_chord) {
        return Err(TrimError::Invalid(format!("c.g. {} outside 0..1 of the chord", req.xcg_chord)));
    }
    match req.manoeuvre {
        Manoeuvre::Turn { rate_radps: w } | Manoeuvre::PullUp { rate_radps: w }
            if !(w.is_finite() && w.abs() <= 1.0) =>
        {
            return Err(TrimError::Invalid(format!("manoeuvre rate {w} rad/s outside -1..1 rad/s")));
        }
        _ => {}
    }
    let prob = Problem { airframe, req: *req };
    let mut x = X::from_column_slice(&[0.3, -1f64.to_radians(), 4f64.to_radians(), 0.0, 0.0, 0.0]);
    let mut r = prob.residual(&x);
    let mut norm = r.norm();
    let max_iter = 100;
    for it in 0..max_iter {
        if !norm.is_finite() {
            return Err(TrimError::NoConvergence { residual: norm, iterations: it, reason: "residual is not finite" });
        }
        if norm < 1e-12 {
            return finish(&prob, &x, norm, it);
        }
        let mut jac = SMatrix::<f64, 6, 6>::zeros();
        for j in 0..6 {
            let h = 1e-7 * x[j].abs().max(1e-2);
            let mut xp = x;
            let mut xm = x;
            xp[j] += h;
            xm[j] -= h;
            let col = (prob.residual(&xp) - prob.residual(&xm)) / (2.0 * h);
            jac.set_column(j, &col);
        }
        let Some(step) = jac.lu().solve(&(-r)) else {
            return Err(TrimError::NoConvergence { residual: norm, iterations: it, reason: "singular Jacobian" });
        };
        let mut lambda = 1.0;
        loop {
            let xn = x + step * lambda;
            let rn = prob.residual(&xn);
            if rn.norm() < norm || lambda < 1e-6 {
                x = xn;
                r = rn;
                norm = rn.norm();
                break;
            }
            lambda *= 0.5;
        }
    }
    if norm < 1e-9 {
        return finish(&prob, &x, norm, max_iter);
    }
    Err(TrimError::NoConvergence { residual: norm, iterations: max_iter, reason: "iteration limit" })
}

fn finish(prob: &Problem<'_>, x: &X, residual: f64, iterations: usize) -> Result<Trim, TrimError> {
    let b = prob.book(x);
    Ok(Trim {
        throttle: x[0],
        elevator_deg: x[1].to_degrees(),
        aileron_deg: x[3].to_degrees(),
        rudder_deg: x[4].to_degrees(),
        alpha_rad: x[2],
        beta_rad: x[5],
        phi_rad: b.phi_rad,
        theta_rad: b.theta_rad,
        p_radps: b.p_radps,
        q_radps: b.q_radps,
        r_radps: b.r_radps,
        power_pct: b.power_pct,
        residual,
        feasible: (0.0..=1.0).contains(&x[0]),
        iterations,
        speed_mps: prob.req.speed_mps,
        altitude_m: prob.req.altitude_m,
    })
}
