//! Flat-Earth 6-DOF rigid-body equations with quaternion attitude, and the view of
//! the same state in the book's variables (VT, α, β, φ, θ, ψ, p, q, r, north, east,
//! altitude, power).
//!
//! Frames: NED (north, east, down) is inertial; body axes are x forward, y right
//! wing, z down. `q_ned_from_body` rotates body-axis vectors into NED.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::airframe::wind::{self, Trig};
use crate::airframe::{AirState, Airframe, Loads, Surfaces, TableCache};

/// The rigid-body and engine state of the aircraft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Position of the c.g., NED, m (down positive: altitude = −z).
    pub pos_ned_m: Vector3<f64>,
    /// Velocity of the c.g. relative to the air mass (still air), body axes, m/s.
    pub v_body_mps: Vector3<f64>,
    /// Attitude: rotates body-axis vectors into NED. Kept unit.
    pub q_ned_from_body: UnitQuaternion<f64>,
    /// Angular velocity of the body relative to NED, body axes, rad/s.
    pub omega_b_radps: Vector3<f64>,
    /// Engine power state, %.
    pub power_pct: f64,
}

/// Time derivative of a [`BodyState`]; the quaternion rate is not unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyDerivative {
    /// ṗos, NED, m/s.
    pub pos_ned_dot: Vector3<f64>,
    /// v̇ in body axes, m/s².
    pub v_body_dot: Vector3<f64>,
    /// q̇ of `q_ned_from_body` (w, x, y, z), 1/s.
    pub q_dot: Quaternion<f64>,
    /// ω̇, body axes, rad/s².
    pub omega_b_dot: Vector3<f64>,
    /// Engine power rate, %/s.
    pub power_dot: f64,
    /// The angular velocity used by the attitude kinematics (ω plus any rotation
    /// of the body about the velocity vector by a μ disturbance), rad/s.
    pub omega_kinematic_b: Vector3<f64>,
    /// Loads at this state (zero when aerodynamics and thrust are both off).
    pub loads: Option<Loads>,
}

/// Which physical effects act; all on for flight, some off for verification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Physics {
    /// Aerodynamic forces and moments.
    pub aerodynamics: bool,
    /// Engine thrust (and its gyroscopic momentum).
    pub thrust: bool,
    /// Gravity.
    pub gravity: bool,
}

impl Default for Physics {
    fn default() -> Self {
        Physics { aerodynamics: true, thrust: true, gravity: true }
    }
}

/// Disturbances added to the strict-feedback channels at one instant:
/// `x1` on [α̇, β̇, μ̇] (rad/s), `x2` on [ṗ, q̇, ṙ] (rad/s²).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelDisturbance {
    /// Added to [α̇, β̇, μ̇], rad/s.
    pub x1: Vector3<f64>,
    /// Added to [ṗ, q̇, ṙ], rad/s².
    pub x2: Vector3<f64>,
}

/// Euler angles (φ, θ, ψ), rad, of a NED-from-body rotation (3-2-1 sequence).
pub fn euler_angles(q: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    q.euler_angles()
}

/// The roll and pitch (φ, θ) of [`euler_angles`], bit for bit, without the heading (one
/// `atan2` less, for a controller that does not use ψ).
pub fn roll_pitch(q: &UnitQuaternion<f64>) -> (f64, f64) {
    // nalgebra's `Rotation3::euler_angles`, its ψ left out
    let m = q.to_rotation_matrix();
    let s = m[(2, 0)];
    if s.abs() < 1.0 {
        let pitch = -s.asin();
        let c = pitch.cos();
        ((m[(2, 1)] / c).atan2(m[(2, 2)] / c), pitch)
    } else if s <= -1.0 {
        (m[(0, 1)].atan2(m[(0, 2)]), std::f64::consts::FRAC_PI_2)
    } else {
        (-m[(0, 1)].atan2(-m[(0, 2)]), -std::f64::consts::FRAC_PI_2)
    }
}

/// The NED-from-body rotation of Euler angles (φ, θ, ψ), rad (3-2-1 sequence).
pub fn from_euler(phi: f64, theta: f64, psi: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(phi, theta, psi)
}

impl BodyState {
    /// True airspeed, m/s.
    pub fn vt_mps(&self) -> f64 {
        self.v_body_mps.norm()
    }

    /// Altitude above the flat Earth's sea level, m.
    pub fn alt_m(&self) -> f64 {
        -self.pos_ned_m[2]
    }

    /// The state as the airframe model sees it.
    pub fn air_state(&self) -> AirState {
        self.air_state_and_psi().0
    }

    /// [`BodyState::air_state`] and the heading ψ, rad, from one Euler-angle extraction.
    pub(crate) fn air_state_and_psi(&self) -> (AirState, f64) {
        let (phi, theta, psi) = euler_angles(&self.q_ned_from_body);
        let mut s = self.air_state_without_attitude();
        s.phi_rad = phi;
        s.theta_rad = theta;
        (s, psi)
    }

    /// [`BodyState::air_state`] without the Euler angles, which cost two `atan2`, an `asin`
    /// and a `cos`, and which [`Airframe::loads`] never reads: φ and θ are NaN here, so that
    /// any use of them would show.
    fn air_state_without_attitude(&self) -> AirState {
        let v = self.v_body_mps;
        let vt = v.norm();
        AirState {
            vt_mps: vt,
            alpha_rad: v[2].atan2(v[0]),
            beta_rad: if vt > 0.0 { (v[1] / vt).asin() } else { 0.0 },
            phi_rad: f64::NAN,
            theta_rad: f64::NAN,
            p_radps: self.omega_b_radps[0],
            q_radps: self.omega_b_radps[1],
            r_radps: self.omega_b_radps[2],
            alt_m: self.alt_m(),
            power_pct: self.power_pct,
        }
    }
}

/// Rigid-body equations: the derivative of `x` with surfaces at `surfaces`,
/// throttle `throttle` (0..1) and c.g. `xcg_chord`, with disturbances `d`.
///
/// The α and β disturbances turn the velocity vector in body axes (speed kept);
/// the μ disturbance turns the body about the velocity vector (α, β kept), less
/// the μ change that turning the velocity vector causes, so that the true
/// [α̇, β̇, μ̇] exceed the undisturbed ones by exactly `d.x1`.
pub fn derivative(
    airframe: &Airframe,
    physics: &Physics,
    xcg_chord: f64,
    x: &BodyState,
    surfaces: &Surfaces,
    throttle: f64,
    d: &ChannelDisturbance,
) -> BodyDerivative {
    derivative_with(airframe, &TableCache::default(), None, physics, xcg_chord, x, surfaces, throttle, d)
}

/// [`derivative`], bit for bit; `tables` must be `airframe.table_cache()` (or the default) and
/// `air`, when given, `x.air_state()` (its φ and θ are not read).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn derivative_with(
    airframe: &Airframe,
    tables: &TableCache,
    air: Option<&AirState>,
    physics: &Physics,
    xcg_chord: f64,
    x: &BodyState,
    surfaces: &Surfaces,
    throttle: f64,
    d: &ChannelDisturbance,
) -> BodyDerivative {
    let m = airframe.mass.mass_kg;
    let v_b = x.v_body_mps;
    let w_b = x.omega_b_radps;
    // φ and θ only matter to a μ disturbance: extracted there, not on every call.
    let s = match air {
        Some(s) => *s,
        None => x.air_state_without_attitude(),
    };

    let loads = (physics.aerodynamics || physics.thrust).then(|| airframe.loads_with(&s, surfaces, xcg_chord, tables));
    let mut force = Vector3::zeros();
    let mut moment = Vector3::zeros();
    if let Some(l) = &loads {
        if physics.aerodynamics {
            force += l.aero_force_b_n;
            moment += l.moment_b_nm;
        }
        if physics.thrust {
            force[0] += l.thrust_n;
        }
    }
    let gravity_b = if physics.gravity {
        x.q_ned_from_body.inverse_transform_vector(&Vector3::new(0.0, 0.0, airframe.mass.gravity_mps2))
    } else {
        Vector3::zeros()
    };

    let mut v_body_dot = force / m + gravity_b - w_b.cross(&v_b);
    let mut omega_kinematic_b = w_b;
    let vt = v_b.norm();
    if d.x1 != Vector3::zeros() && vt > 0.0 {
        let (sa, ca) = s.alpha_rad.sin_cos();
        let (sb, cb) = s.beta_rad.sin_cos();
        let dv_dalpha = vt * Vector3::new(-sa * cb, 0.0, ca * cb);
        let dv_dbeta = vt * Vector3::new(-ca * sb, cb, -sa * sb);
        v_body_dot += dv_dalpha * d.x1[0] + dv_dbeta * d.x1[1];
        let (phi, theta, _) = euler_angles(&x.q_ned_from_body);
        let mp = wind::mu_partials(s.alpha_rad, s.beta_rad, phi, theta);
        let rate_about_velocity = d.x1[2] - mp[0] * d.x1[0] - mp[1] * d.x1[1];
        omega_kinematic_b += (v_b / vt) * rate_about_velocity;
    }

    // Engine gyroscopic momentum acts only with the engine on.
    let he = if physics.thrust { airframe.geometry.engine_momentum_kg_m2ps } else { 0.0 };
    let omega_b_dot = airframe.angular_acceleration_with_momentum(&w_b, &moment, he) + d.x2;

    let q = x.q_ned_from_body.into_inner();
    let q_dot = q * Quaternion::from_imag(omega_kinematic_b) * 0.5;

    let power_dot = airframe.engine.power_rate(x.power_pct, airframe.engine.gearing_pct(throttle));

    BodyDerivative {
        pos_ned_dot: x.q_ned_from_body.transform_vector(&v_b),
        v_body_dot,
        q_dot,
        omega_b_dot,
        power_dot,
        omega_kinematic_b,
        loads,
    }
}

/// Euler-angle rates (φ̇, θ̇, ψ̇) from body angular velocity and Euler angles.
pub fn euler_rates(omega_b: &Vector3<f64>, phi: f64, theta: f64) -> Vector3<f64> {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    euler_rates_trig(omega_b, (sp, cp, st, ct))
}

/// [`euler_rates`] given (sin φ, cos φ, sin θ, cos θ).
fn euler_rates_trig(omega_b: &Vector3<f64>, (sp, cp, st, ct): (f64, f64, f64, f64)) -> Vector3<f64> {
    let (p, q, r) = (omega_b[0], omega_b[1], omega_b[2]);
    Vector3::new(p + st / ct * (q * sp + r * cp), q * cp - r * sp, (q * sp + r * cp) / ct)
}

/// The book's 13-state vector: VT, α, β, φ, θ, ψ, p, q, r, north, east, altitude, power (SI).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[allow(missing_docs)]
pub struct BookState {
    pub vt_mps: f64,
    pub alpha_rad: f64,
    pub beta_rad: f64,
    pub phi_rad: f64,
    pub theta_rad: f64,
    pub psi_rad: f64,
    pub p_radps: f64,
    pub q_radps: f64,
    pub r_radps: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub alt_m: f64,
    pub power_pct: f64,
}

impl BookState {
    /// The same state as a [`BodyState`].
    pub fn to_body(&self) -> BodyState {
        let (sa, ca) = self.alpha_rad.sin_cos();
        let (sb, cb) = self.beta_rad.sin_cos();
        BodyState {
            pos_ned_m: Vector3::new(self.north_m, self.east_m, -self.alt_m),
            v_body_mps: self.vt_mps * Vector3::new(ca * cb, sb, sa * cb),
            q_ned_from_body: from_euler(self.phi_rad, self.theta_rad, self.psi_rad),
            omega_b_radps: Vector3::new(self.p_radps, self.q_radps, self.r_radps),
            power_pct: self.power_pct,
        }
    }

    /// The book's view of a [`BodyState`].
    pub fn from_body(x: &BodyState) -> Self {
        let (s, psi) = x.air_state_and_psi();
        Self::from_air(x, &s, psi)
    }

    /// [`BookState::from_body`] given `x`'s [`AirState`] `s` and heading `psi`.
    pub(crate) fn from_air(x: &BodyState, s: &AirState, psi: f64) -> Self {
        BookState {
            vt_mps: s.vt_mps,
            alpha_rad: s.alpha_rad,
            beta_rad: s.beta_rad,
            phi_rad: s.phi_rad,
            theta_rad: s.theta_rad,
            psi_rad: psi,
            p_radps: s.p_radps,
            q_radps: s.q_radps,
            r_radps: s.r_radps,
            north_m: x.pos_ned_m[0],
            east_m: x.pos_ned_m[1],
            alt_m: s.alt_m,
            power_pct: s.power_pct,
        }
    }

    /// The book's 13 derivatives of state `x` whose [`BodyDerivative`] is `dx`
    /// (exact kinematics, any forces). μ̇ is returned beside them.
    pub fn rates(x: &BodyState, dx: &BodyDerivative) -> (BookState, f64) {
        Self::rates_at(x, &x.air_state(), dx)
    }

    /// [`BookState::rates`] given `x`'s [`AirState`] `s`.
    pub(crate) fn rates_at(x: &BodyState, s: &AirState, dx: &BodyDerivative) -> (BookState, f64) {
        Self::rates_trig(x, &Trig::new(s.alpha_rad, s.beta_rad, s.phi_rad, s.theta_rad), dx)
    }

    /// [`BookState::rates`] given the [`Trig`] of `x`'s α, β, φ, θ.
    pub(crate) fn rates_trig(x: &BodyState, t: &Trig, dx: &BodyDerivative) -> (BookState, f64) {
        let e = euler_rates_trig(&dx.omega_kinematic_b, t.attitude());
        let w = wind::wind_rates_trig(&x.v_body_mps, &dx.v_body_dot, t, e[0], e[1]);
        (
            BookState {
                vt_mps: w[0],
                alpha_rad: w[1],
                beta_rad: w[2],
                phi_rad: e[0],
                theta_rad: e[1],
                psi_rad: e[2],
                p_radps: dx.omega_b_dot[0],
                q_radps: dx.omega_b_dot[1],
                r_radps: dx.omega_b_dot[2],
                north_m: dx.pos_ned_dot[0],
                east_m: dx.pos_ned_dot[1],
                alt_m: -dx.pos_ned_dot[2],
                power_pct: dx.power_dot,
            },
            w[3],
        )
    }
}
