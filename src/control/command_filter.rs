//! Farrell's second-order command filter with magnitude and rate limits (paper eqs. 14, 34;
//! Farrell, Polycarpou, Sharma & Dong 2009).
//!
//! Per channel, with input x⁰ (the virtual control α_{i−1}) and outputs x_c = q₁, ẋ_c = q₂:
//!
//! ```text
//! q̇₁ = q₂
//! q̇₂ = 2ζω [ S_R( ω/(2ζ) · (S_M(x⁰) − q₁) ) − q₂ ]
//! ```
//!
//! where S_M and S_R clip to ±M and ±R. Without limits this is ω²/(s² + 2ζωs + ω²)
//! (eq. 34; eq. 14's "ω(q₁ − x)" is a typo for ω²). The units of x_c are those of the input;
//! ẋ_c is in input units per second.
//!
//! # Discretisation
//! ω·dt is about 0.2 at 200 Hz, too large for forward Euler to reproduce the filter's
//! gain and phase, so each step is integrated exactly under a zero-order hold of the input:
//! - **linear region** (|ω/(2ζ)(S_M(x⁰) − q₁)| ≤ R at the start of the step): the exact
//!   transition matrix Φ = e^{A dt} of the linear filter, applied in deviation coordinates
//!   (q₁ − S_M(x⁰), q₂), so the DC gain is exactly 1 whatever the rounding in Φ;
//! - **rate-limited region**: the limited rate command r = ±R is held over the step and
//!   q̇₂ = 2ζω(r − q₂), q̇₁ = q₂ is solved exactly (a first-order lag of q₂ towards r).
//!
//! Both are exact solutions of Farrell's continuous filter except in the one step where
//! the rate limit engages or releases. Afterwards the state is projected so the limits
//! hold strictly: |q₂| ≤ R, and |q₁| ≤ M (Farrell's form only limits the *input*; with
//! ζ < 1 the linear part alone would overshoot M by up to exp(−πζ/√(1−ζ²))). The
//! compensator ξ of the backstepping core absorbs whatever difference the limits make.
//! Φ is cached and recomputed only when dt, ω or ζ change; a step costs no allocation.
//!
//! # The feed-forward derivative
//! The next block's control law feeds ẋ_c forward. With the filter's input built from
//! differenced, noisy measurements (the first-block observer), ẋ_c carries that noise times
//! ω, and the surfaces jitter by it. [`CommandFilterConfig::feedforward_lowpass`] puts a
//! first-order low-pass on the ẋ_c handed to the control law ([`CommandFilter::xc_dot_ff`]):
//! `f ← f + (1 − e^{−ω_f dt})(q₂ − f)` after each step, exact under a hold of q₂. The
//! filter's own states, and x_c with them, are unchanged; 0 passes q₂ through bit for bit.

use nalgebra::SVector;

use super::{check_positive, ConfigError};

/// Exact transition matrix e^{A t} of A = [[0, 1], [−ω², −2ζω]], row-major.
///
/// Closed form e^{At} = e^{−ζωt}(C·I + S·(A + ζωI)) with C, S the cos/sin (ζ < 1),
/// cosh/sinh (ζ > 1) or polynomial (ζ ≈ 1) terms; a series is used near critical damping.
pub(crate) fn second_order_transition(omega: f64, zeta: f64, t: f64) -> [[f64; 2]; 2] {
    let a = zeta * omega;
    let disc = omega * omega * (zeta * zeta - 1.0);
    let d = disc * t * t;
    let (c, s) = if d.abs() < 1e-6 {
        (1.0 + d / 2.0 + d * d / 24.0, t * (1.0 + d / 6.0 + d * d / 120.0))
    } else if disc < 0.0 {
        let w = (-disc).sqrt();
        ((w * t).cos(), (w * t).sin() / w)
    } else {
        let w = disc.sqrt();
        ((w * t).cosh(), (w * t).sinh() / w)
    };
    let e = (-a * t).exp();
    [[e * (c + s * a), e * s], [-e * s * omega * omega, e * (c - s * a)]]
}

/// Settings of a [`CommandFilter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandFilterConfig<const N: usize> {
    /// Natural frequency ω, rad/s (> 0). The paper asks for ω > k_i.
    pub omega: f64,
    /// Damping ratio ζ (> 0; the paper uses (0, 1)).
    pub zeta: f64,
    /// Magnitude limit M per channel (> 0, may be `f64::INFINITY`), input units.
    pub mag_limit: SVector<f64, N>,
    /// Rate limit R per channel (> 0, may be `f64::INFINITY`), input units per second.
    pub rate_limit: SVector<f64, N>,
    /// Bandwidth of the low-pass on the fed-forward ẋ_c per channel, rad/s (≥ 0, finite;
    /// 0 = none: [`CommandFilter::xc_dot_ff`] is ẋ_c).
    pub feedforward_lowpass: SVector<f64, N>,
}

impl<const N: usize> CommandFilterConfig<N> {
    /// A filter with ω, ζ and no magnitude or rate limits.
    pub fn unlimited(omega: f64, zeta: f64) -> Self {
        Self {
            omega,
            zeta,
            mag_limit: SVector::repeat(f64::INFINITY),
            rate_limit: SVector::repeat(f64::INFINITY),
            feedforward_lowpass: SVector::zeros(),
        }
    }

    /// Checks ω, ζ finite and > 0, limits > 0 (∞ allowed, NaN refused), and the
    /// feed-forward low-pass finite and ≥ 0.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`] naming the offending setting.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive(self.omega, "command filter omega")?;
        check_positive(self.zeta, "command filter zeta")?;
        for &m in self.mag_limit.iter() {
            if m.is_nan() || m <= 0.0 {
                return Err(ConfigError::NonPositive { what: "command filter magnitude limit", value: m });
            }
        }
        for &r in self.rate_limit.iter() {
            if r.is_nan() || r <= 0.0 {
                return Err(ConfigError::NonPositive { what: "command filter rate limit", value: r });
            }
        }
        for &w in self.feedforward_lowpass.iter() {
            if !(w.is_finite() && w >= 0.0) {
                return Err(ConfigError::NonPositive { what: "command filter feed-forward low-pass", value: w });
            }
        }
        Ok(())
    }
}

/// A vector of `N` independent second-order command filters sharing ω and ζ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandFilter<const N: usize> {
    cfg: CommandFilterConfig<N>,
    /// q₁ = x_c.
    q1: SVector<f64, N>,
    /// q₂ = ẋ_c.
    q2: SVector<f64, N>,
    /// ẋ_c through the feed-forward low-pass (q₂ where it is 0).
    q2_ff: SVector<f64, N>,
    /// dt for which `phi` and `lag` are valid (NaN: not computed yet).
    phi_dt: f64,
    phi: [[f64; 2]; 2],
    /// The rate-limited branch's (e^{−a dt}, ∫₀^dt e^{−aτ} dτ), a = 2ζω.
    lag: (f64, f64),
    /// The feed-forward low-pass's 1 − e^{−ω_f dt} per channel (valid with `phi`).
    ff_gain: SVector<f64, N>,
}

impl<const N: usize> CommandFilter<N> {
    /// A filter at rest at zero.
    ///
    /// # Errors
    /// See [`CommandFilterConfig::validate`].
    pub fn new(cfg: CommandFilterConfig<N>) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            q1: SVector::zeros(),
            q2: SVector::zeros(),
            q2_ff: SVector::zeros(),
            phi_dt: f64::NAN,
            phi: [[0.0; 2]; 2],
            lag: (0.0, 0.0),
            ff_gain: SVector::zeros(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &CommandFilterConfig<N> {
        &self.cfg
    }

    /// Changes the settings (ω, ζ, the limits, the feed-forward low-pass), keeping the
    /// state (x_c, ẋ_c and the fed-forward ẋ_c; the next step projects it onto new limits).
    ///
    /// # Errors
    /// See [`CommandFilterConfig::validate`]; the filter is unchanged on error.
    pub fn set_config(&mut self, cfg: CommandFilterConfig<N>) -> Result<(), ConfigError> {
        cfg.validate()?;
        self.cfg = cfg;
        self.phi_dt = f64::NAN;
        Ok(())
    }

    /// Changes ω and ζ, keeping the state (x_c, ẋ_c).
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`]; the filter is unchanged on error.
    pub fn set_filter(&mut self, omega: f64, zeta: f64) -> Result<(), ConfigError> {
        self.set_config(CommandFilterConfig { omega, zeta, ..self.cfg })
    }

    /// Resets to x_c = S_M(v), ẋ_c = 0.
    pub fn reset(&mut self, v: &SVector<f64, N>) {
        self.q1 = v.zip_map(&self.cfg.mag_limit, |x, m| x.clamp(-m, m));
        self.q2 = SVector::zeros();
        self.q2_ff = SVector::zeros();
    }

    /// The filtered command x_c (input units).
    pub fn xc(&self) -> &SVector<f64, N> {
        &self.q1
    }

    /// Its derivative ẋ_c (input units per second).
    pub fn xc_dot(&self) -> &SVector<f64, N> {
        &self.q2
    }

    /// The derivative the next block's control law feeds forward: ẋ_c through the
    /// feed-forward low-pass ([`CommandFilterConfig::feedforward_lowpass`]; ẋ_c without it).
    pub fn xc_dot_ff(&self) -> &SVector<f64, N> {
        &self.q2_ff
    }

    /// Advances the filter by `dt` seconds with the input `x_in` held constant (ZOH).
    /// `dt ≤ 0` leaves the state unchanged. A NaN input makes the state NaN.
    pub fn advance(&mut self, x_in: &SVector<f64, N>, dt: f64) {
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        // `phi_dt` starts as NaN, so the first comparison always recomputes
        let a = 2.0 * self.cfg.zeta * self.cfg.omega;
        if self.phi_dt.to_bits() != dt.to_bits() {
            self.phi = second_order_transition(self.cfg.omega, self.cfg.zeta, dt);
            // the rate-limited branch's lag and ∫₀^dt e^{−aτ} dτ
            self.lag = ((-a * dt).exp(), -(-a * dt).exp_m1() / a);
            self.ff_gain = self.cfg.feedforward_lowpass.map(|w| -(-w * dt).exp_m1());
            self.phi_dt = dt;
        }
        let (phi, (lag, lag_int)) = (self.phi, self.lag);
        let kr = self.cfg.omega / (2.0 * self.cfg.zeta);
        for ch in 0..N {
            let m = self.cfg.mag_limit[ch];
            let r_max = self.cfg.rate_limit[ch];
            let target = x_in[ch].clamp(-m, m);
            let (q1, q2) = (self.q1[ch], self.q2[ch]);
            let r_lin = kr * (target - q1);
            let (mut n1, mut n2) = if r_lin.abs() <= r_max {
                let e = q1 - target;
                (target + phi[0][0] * e + phi[0][1] * q2, phi[1][0] * e + phi[1][1] * q2)
            } else {
                let r = r_max.copysign(r_lin);
                (q1 + r * dt + (q2 - r) * lag_int, r + (q2 - r) * lag)
            };
            n2 = n2.clamp(-r_max, r_max);
            if n1 > m {
                n1 = m;
                n2 = n2.min(0.0);
            } else if n1 < -m {
                n1 = -m;
                n2 = n2.max(0.0);
            }
            self.q1[ch] = n1;
            self.q2[ch] = n2;
            self.q2_ff[ch] = if self.cfg.feedforward_lowpass[ch] == 0.0 {
                n2
            } else {
                self.q2_ff[ch] + (n2 - self.q2_ff[ch]) * self.ff_gain[ch]
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector1, Vector2};

    const DT: f64 = 0.005;

    #[test]
    fn transition_matches_matrix_exponential() {
        for &(w, z) in &[(40.0, 0.7), (40.0, 1.0), (10.0, 1.0 + 1e-9), (5.0, 2.5), (1.0, 0.05)] {
            let a = Matrix2::new(0.0, 1.0, -w * w, -2.0 * z * w) * DT;
            let e = a.exp();
            let p = second_order_transition(w, z, DT);
            for r in 0..2 {
                for c in 0..2 {
                    assert!((e[(r, c)] - p[r][c]).abs() < 1e-12 * (1.0 + e[(r, c)].abs()), "{w} {z}");
                }
            }
        }
    }

    #[test]
    fn unit_dc_gain() {
        let mut f = CommandFilter::<2>::new(CommandFilterConfig::unlimited(40.0, 0.7)).expect("valid");
        let x = Vector2::new(1.234_567, -0.3);
        for _ in 0..2000 {
            f.advance(&x, DT);
        }
        assert!((f.xc() - x).amax() < 1e-9, "{}", f.xc() - x);
        assert!(f.xc_dot().amax() < 1e-9);
    }

    /// Drive a sine at ω and fit amplitude: |H(jω)| = 1/(2ζ).
    #[test]
    fn bandwidth_at_natural_frequency() {
        for &(w, z) in &[(40.0, 0.7), (20.0, 0.5), (40.0, 1.0)] {
            let mut f = CommandFilter::<1>::new(CommandFilterConfig::unlimited(w, z)).expect("valid");
            // least-squares fit of y = a sin + b cos + c over the last 4 s
            let (mut ata, mut aty) = (nalgebra::Matrix3::<f64>::zeros(), nalgebra::Vector3::<f64>::zeros());
            let n = 2000;
            for k in 0..n {
                let t = k as f64 * DT;
                let y = f.xc()[0];
                if t >= 6.0 {
                    let row = nalgebra::Vector3::new((w * t).sin(), (w * t).cos(), 1.0);
                    ata += row * row.transpose();
                    aty += row * y;
                }
                f.advance(&Vector1::new((w * t).sin()), DT);
            }
            let p = ata.lu().solve(&aty).expect("well-posed fit");
            let amp = p[0].hypot(p[1]);
            let want = 1.0 / (2.0 * z);
            assert!((amp / want - 1.0).abs() < 0.02, "ω={w} ζ={z}: {amp} vs {want}");
        }
    }

    #[test]
    fn matches_fine_rk4_of_continuous_filter() {
        // Linear region and rate-limited region against a 100x finer RK4 of Farrell's ODE.
        let (w, z, rl) = (40.0, 0.7, 2.0);
        let cfg = CommandFilterConfig {
            omega: w,
            zeta: z,
            mag_limit: Vector1::new(f64::INFINITY),
            rate_limit: Vector1::new(rl),
            feedforward_lowpass: Vector1::zeros(),
        };
        let mut f = CommandFilter::<1>::new(cfg).expect("valid");
        let rhs = |q: [f64; 2], u: f64| {
            let r = (w / (2.0 * z) * (u - q[0])).clamp(-rl, rl);
            [q[1], 2.0 * z * w * (r - q[1])]
        };
        let mut q = [0.0, 0.0];
        let h = DT / 100.0;
        let mut worst: f64 = 0.0;
        for k in 0..400 {
            let u = if k < 200 { 1.0 } else { 0.6 + 0.01 * (k as f64) }; // step (rate limited), then ramp
            for _ in 0..100 {
                let k1 = rhs(q, u);
                let k2 = rhs([q[0] + 0.5 * h * k1[0], q[1] + 0.5 * h * k1[1]], u);
                let k3 = rhs([q[0] + 0.5 * h * k2[0], q[1] + 0.5 * h * k2[1]], u);
                let k4 = rhs([q[0] + h * k3[0], q[1] + h * k3[1]], u);
                q[0] += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
                q[1] += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
            }
            f.advance(&Vector1::new(u), DT);
            worst = worst.max((f.xc()[0] - q[0]).abs());
        }
        // exact in each region; the regime switch costs a small error
        assert!(worst < 2e-3, "worst |Δx_c| = {worst}");
    }

    #[test]
    fn rate_limit_caps_xc_dot() {
        let cfg = CommandFilterConfig {
            omega: 40.0,
            zeta: 0.7,
            mag_limit: Vector2::repeat(f64::INFINITY),
            rate_limit: Vector2::new(0.5, 3.0),
            feedforward_lowpass: Vector2::zeros(),
        };
        let mut f = CommandFilter::new(cfg).expect("valid");
        let mut peak = Vector2::<f64>::zeros();
        for _ in 0..1000 {
            f.advance(&Vector2::new(1.0, -1.0), DT);
            peak = peak.zip_map(f.xc_dot(), |p, v| p.max(v.abs()));
        }
        assert!(peak[0] <= 0.5 && peak[0] > 0.49, "{peak}");
        assert!(peak[1] <= 3.0 && peak[1] > 2.9, "{peak}");
        // a rate-limited ramp takes about 1/0.5 = 2 s to reach 1
        assert!((f.xc()[0] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn magnitude_limit_caps_xc() {
        let cfg = CommandFilterConfig {
            omega: 40.0,
            zeta: 0.5, // underdamped: Farrell's form alone would overshoot M
            mag_limit: Vector1::new(1.0),
            rate_limit: Vector1::new(f64::INFINITY),
            feedforward_lowpass: Vector1::zeros(),
        };
        let mut f = CommandFilter::new(cfg).expect("valid");
        let mut peak: f64 = 0.0;
        for _ in 0..1000 {
            f.advance(&Vector1::new(10.0), DT);
            peak = peak.max(f.xc()[0]);
        }
        assert!(peak <= 1.0);
        assert!((f.xc()[0] - 1.0).abs() < 1e-12);
        f.reset(&Vector1::new(-7.0));
        assert_eq!(f.xc()[0], -1.0);
        assert_eq!(f.xc_dot()[0], 0.0);
    }

    #[test]
    fn the_feedforward_low_pass_smooths_xc_dot_and_leaves_xc_alone() {
        // a ramp of 0.3/s with ±0.01 alternating every frame on top: what d̂1's noise does
        let input = |k: usize| 0.3 * k as f64 * DT + if k % 2 == 0 { 0.01 } else { -0.01 };
        let fly = |ff: f64| {
            let cfg = CommandFilterConfig {
                rate_limit: Vector1::new(100.0),
                feedforward_lowpass: Vector1::new(ff),
                ..CommandFilterConfig::unlimited(113.1, 0.8)
            };
            let mut f = CommandFilter::<1>::new(cfg).expect("valid");
            let mut rows = Vec::new();
            for k in 0..1200 {
                f.advance(&Vector1::new(input(k)), DT);
                rows.push((f.xc()[0], f.xc_dot()[0], f.xc_dot_ff()[0]));
            }
            rows
        };
        let (bare, smooth) = (fly(0.0), fly(60.0));
        // off: the fed-forward derivative is ẋ_c bit for bit
        assert!(bare.iter().all(|r| r.2.to_bits() == r.1.to_bits()));
        // on: the filter's own states are untouched, the fed-forward one is a lag of ẋ_c
        let gain = -(-60.0 * DT).exp_m1();
        let mut lag = 0.0;
        for (b, s) in bare.iter().zip(&smooth) {
            assert_eq!((b.0.to_bits(), b.1.to_bits()), (s.0.to_bits(), s.1.to_bits()));
            lag += (s.1 - lag) * gain;
            assert!((s.2 - lag).abs() < 1e-12, "{} vs {lag}", s.2);
        }
        let swing =
            |rows: &[(f64, f64, f64)]| rows[600..].windows(2).map(|w| (w[1].2 - w[0].2).abs()).fold(0.0, f64::max);
        assert!(swing(&smooth) < 0.3 * swing(&bare), "{} vs {}", swing(&smooth), swing(&bare));
        // and the ramp's slope comes through as it does without the low-pass (ẋ_c sampled at
        // the end of each held step sits 3 % under the slope at ω·dt = 0.57)
        let mean = |rows: &[(f64, f64, f64)]| rows[800..].iter().map(|r| r.2).sum::<f64>() / 400.0;
        assert!((mean(&smooth) - mean(&bare)).abs() < 1e-9, "{} vs {}", mean(&smooth), mean(&bare));
        assert!((mean(&bare) / 0.3 - 1.0).abs() < 0.04, "{}", mean(&bare));

        // a reset zeroes it; a bad bandwidth is refused and changes nothing
        let mut f = CommandFilter::<1>::new(CommandFilterConfig {
            feedforward_lowpass: Vector1::new(60.0),
            ..CommandFilterConfig::unlimited(40.0, 0.7)
        })
        .expect("valid");
        for k in 0..100 {
            f.advance(&Vector1::new(input(k)), DT);
        }
        assert!(f.xc_dot_ff()[0] != 0.0);
        f.reset(&Vector1::new(0.1));
        assert_eq!(f.xc_dot_ff()[0], 0.0);
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let cfg = CommandFilterConfig { feedforward_lowpass: Vector1::new(bad), ..*f.config() };
            assert!(cfg.validate().is_err(), "{bad}");
            assert!(f.set_config(cfg).is_err(), "{bad}");
        }
        assert_eq!(f.config().feedforward_lowpass[0], 60.0);
    }

    #[test]
    fn rejects_bad_settings() {
        assert!(CommandFilter::<1>::new(CommandFilterConfig::unlimited(0.0, 0.7)).is_err());
        assert!(CommandFilter::<1>::new(CommandFilterConfig::unlimited(40.0, f64::NAN)).is_err());
        let mut cfg = CommandFilterConfig::<1>::unlimited(40.0, 0.7);
        cfg.rate_limit[0] = f64::NAN;
        assert!(cfg.validate().is_err());
        cfg.rate_limit[0] = -1.0;
        assert!(cfg.validate().is_err());
        let mut f = CommandFilter::<1>::new(CommandFilterConfig::unlimited(40.0, 0.7)).expect("valid");
        assert!(f.set_filter(-1.0, 0.7).is_err());
        assert_eq!(f.config().omega, 40.0);
    }
}
