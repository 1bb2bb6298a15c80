//! σ-modified RBF weight adaptation with a Frobenius-norm projection (paper eqs. 5, 8, 13,
//! 17).
//!
//! Ŵ ∈ R^{L×N} (L nodes, N outputs), estimate Δ̂ = Ŵᵀζ, update
//!
//! ```text
//! Ŵ̇ = Ξ (ζ eᵀ − σ Ŵ),    Ξ = diag(ξ_1..ξ_L) > 0,   then ‖Ŵ‖_F ≤ W_m
//! ```
//!
//! where the error e is the tracking error x̃ (paper eq. 8) or the compensated error z
//! (the proof's eq. 25), see [`UpdateLaw`].
//!
//! # Discretisation
//! Over a step of dt with ζ and e held: the σ-leak is solved exactly (row j decays by
//! e^{−ξ_j σ dt}) and the learning term is forward Euler (Ŵ += dt Ξ ζ eᵀ). The leak can
//! therefore never overshoot or destabilise, whatever ξ_j σ dt. Then, if ‖Ŵ‖_F > W_m, Ŵ is
//! scaled radially back onto the ball (Euclidean projection in the Frobenius norm; for
//! Ξ ∝ I it is also the Ξ⁻¹-weighted projection the Lyapunov argument uses).

use nalgebra::{SMatrix, SVector};

use super::ConfigError;
use super::{check_non_negative, check_positive};

/// Which error drives the weight update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpdateLaw {
    /// e = x̃_i = x_i − x_ic, the paper's eqs. 8, 13, 17, 35.
    TrackingError,
    /// e = z_i = x̃_i − ξ_i, the law the stability proof (eq. 25) actually needs: it makes
    /// the W̃ cross terms cancel in V̇ exactly. The default: see the module docs of
    /// [`backstepping`](super::backstepping) for the measurement.
    #[default]
    Compensated,
}

/// Settings of one block's weight adaptation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptationConfig<const L: usize> {
    /// Diagonal of the adaptation gain Ξ (each finite and > 0).
    pub gain: SVector<f64, L>,
    /// σ-modification leak (finite, ≥ 0; the paper needs > 0), 1/s per unit gain.
    pub sigma: f64,
    /// Frobenius-norm bound W_m on Ŵ (> 0, `f64::INFINITY` disables the projection).
    pub w_max: f64,
}

impl<const L: usize> AdaptationConfig<L> {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`] naming the offending setting.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for &g in self.gain.iter() {
            check_positive(g, "adaptation gain")?;
        }
        check_non_negative(self.sigma, "sigma")?;
        if self.w_max.is_nan() || self.w_max <= 0.0 {
            return Err(ConfigError::NonPositive { what: "weight bound w_max", value: self.w_max });
        }
        Ok(())
    }
}

/// One block's RBF output weights Ŵ ∈ R^{L×N} and their update law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adaptation<const L: usize, const N: usize> {
    cfg: AdaptationConfig<L>,
    w: SMatrix<f64, L, N>,
    frozen: bool,
    /// Per-output-channel gain Γ (the update is Ŵ̇ = Ξ(ζeᵀΓ − σŴ); Γ = I in the paper).
    channel_gain: SVector<f64, N>,
    channel_sigma: SVector<f64, N>,
    /// The σ-decay factors exp(−ξ_j σ s_ch dt) for the `dt` they were computed for: the step
    /// is constant in flight, so the L·N exponentials are computed once, not every update.
    /// Cleared by every setting that enters them.
    decay: Option<(f64, SMatrix<f64, L, N>)>,
}

impl<const L: usize, const N: usize> Adaptation<L, N> {
    /// Zero weights, adapting.
    ///
    /// # Errors
    /// See [`AdaptationConfig::validate`].
    pub fn new(cfg: AdaptationConfig<L>) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            w: SMatrix::zeros(),
            frozen: false,
            channel_gain: SVector::repeat(1.0),
            channel_sigma: SVector::repeat(1.0),
            decay: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &AdaptationConfig<L> {
        &self.cfg
    }

    /// Replaces the settings, keeping Ŵ (projected at the next update).
    ///
    /// # Errors
    /// See [`AdaptationConfig::validate`]; unchanged on error.
    pub fn set_config(&mut self, cfg: AdaptationConfig<L>) -> Result<(), ConfigError> {
        cfg.validate()?;
        self.cfg = cfg;
        self.decay = None;
        Ok(())
    }

    /// The weights Ŵ (row j: node j, column: output channel).
    pub fn weights(&self) -> &SMatrix<f64, L, N> {
        &self.w
    }

    /// Sets the weights (e.g. a warm start), projected onto ‖Ŵ‖_F ≤ W_m.
    pub fn set_weights(&mut self, w: SMatrix<f64, L, N>) {
        self.w = w;
        self.project();
    }

    /// ‖Ŵ‖_F.
    pub fn norm(&self) -> f64 {
        self.w.norm()
    }

    /// The estimate Δ̂ = Ŵᵀζ (output units of the block).
    pub fn estimate(&self, zeta: &SVector<f64, L>) -> SVector<f64, N> {
        self.w.tr_mul(zeta)
    }

    /// Ŵ = 0 (keeps the freeze flag).
    pub fn reset(&mut self) {
        self.w = SMatrix::zeros();
    }

    /// Pauses (`true`) or resumes adaptation; the estimate keeps being applied.
    pub fn set_frozen(&mut self, frozen: bool) {
        self.frozen = frozen;
    }

    /// Sets the per-channel gain Γ (each finite and ≥ 0; 0 stops learning that channel).
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`] for a negative or non-finite entry; unchanged on error.
    pub fn set_channel_gain(&mut self, gamma: SVector<f64, N>) -> Result<(), ConfigError> {
        if let Some(&g) = gamma.iter().find(|g| !(g.is_finite() && **g >= 0.0)) {
            return Err(ConfigError::NonPositive { what: "channel adaptation gain", value: g });
        }
        self.channel_gain = gamma;
        Ok(())
    }

    /// Sets per-channel multipliers of σ (each finite and ≥ 0; 1 everywhere by default), so
    /// one channel's estimate can leak faster than the others'.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`] for a negative or non-finite entry; unchanged on error.
    pub fn set_channel_sigma(&mut self, scale: SVector<f64, N>) -> Result<(), ConfigError> {
        if let Some(&g) = scale.iter().find(|g| !(g.is_finite() && **g >= 0.0)) {
            return Err(ConfigError::NonPositive { what: "channel sigma multiplier", value: g });
        }
        self.channel_sigma = scale;
        self.decay = None;
        Ok(())
    }

    /// Whether adaptation is paused.
    pub fn is_frozen(&self) -> bool {
        self.frozen
    }

    /// One update over `dt` s with ζ and e held (no-op if frozen or dt ≤ 0).
    pub fn update(&mut self, zeta: &SVector<f64, L>, e: &SVector<f64, N>, dt: f64) {
        if self.frozen || dt.is_nan() || dt <= 0.0 {
            return;
        }
        if self.decay.as_ref().is_none_or(|(d, _)| *d != dt) {
            let (cfg, sigma) = (&self.cfg, &self.channel_sigma);
            self.decay = Some((dt, SMatrix::from_fn(|j, ch| (-cfg.gain[j] * cfg.sigma * sigma[ch] * dt).exp())));
        }
        // read in place: a copy of the decay matrix per step costs as much as the update
        let Some((_, decay)) = &self.decay else { return };
        for j in 0..L {
            let drive = dt * self.cfg.gain[j] * zeta[j];
            for ch in 0..N {
                self.w[(j, ch)] = decay[(j, ch)] * self.w[(j, ch)] + drive * self.channel_gain[ch] * e[ch];
            }
        }
        self.project();
    }

    fn project(&mut self) {
        let n = self.w.norm();
        if n > self.cfg.w_max {
            self.w *= self.cfg.w_max / n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    fn cfg(w_max: f64) -> AdaptationConfig<3> {
        AdaptationConfig { gain: Vector3::new(1.0, 2.0, 0.5), sigma: 0.1, w_max }
    }

    #[test]
    fn a_channel_sigma_multiplier_leaks_that_channel_only() {
        let mut a = Adaptation::<3, 2>::new(cfg(100.0)).expect("valid");
        a.set_channel_sigma(Vector2::new(1.0, 30.0)).expect("valid");
        a.set_weights(SMatrix::repeat(1.0));
        // No drive (e = 0): pure σ-decay, exp(−ξ_j σ s_ch t) per entry.
        for _ in 0..200 {
            a.update(&Vector3::repeat(0.5), &Vector2::zeros(), 0.005);
        }
        let w = a.weights();
        for j in 0..3 {
            let xi = cfg(100.0).gain[j];
            assert!((w[(j, 0)] - (-xi * 0.1 * 1.0).exp()).abs() < 1e-12, "{w}");
            assert!((w[(j, 1)] - (-xi * 0.1 * 30.0).exp()).abs() < 1e-12, "{w}");
        }
        assert!(a.set_channel_sigma(Vector2::new(-1.0, 1.0)).is_err());
        assert!(a.set_channel_sigma(Vector2::new(f64::NAN, 1.0)).is_err());
    }

    #[test]
    fn the_cached_decay_follows_dt_and_every_setting_that_enters_it() {
        // pure decay from W = 1: after one update each entry is exp(−ξ_j σ s_ch dt)
        let decay_of = |a: &mut Adaptation<3, 2>, dt: f64| {
            a.set_weights(SMatrix::repeat(1.0));
            a.update(&Vector3::zeros(), &Vector2::zeros(), dt);
            *a.weights()
        };
        let expect =
            |sigma: f64, s: [f64; 2], dt: f64, j: usize, ch: usize| (-cfg(100.0).gain[j] * sigma * s[ch] * dt).exp();
        let mut a = Adaptation::<3, 2>::new(cfg(100.0)).expect("valid");
        for (dt, sigma, s) in [(0.005, 0.1, [1.0, 1.0]), (0.02, 0.1, [1.0, 1.0]), (0.005, 0.1, [1.0, 1.0])] {
            let w = decay_of(&mut a, dt);
            assert_eq!(w[(2, 1)], expect(sigma, s, dt, 2, 1), "dt {dt}");
        }
        a.set_channel_sigma(Vector2::new(1.0, 4.0)).expect("valid");
        assert_eq!(decay_of(&mut a, 0.005)[(1, 1)], expect(0.1, [1.0, 4.0], 0.005, 1, 1));
        a.set_config(AdaptationConfig { sigma: 0.3, ..cfg(100.0) }).expect("valid");
        assert_eq!(decay_of(&mut a, 0.005)[(0, 0)], expect(0.3, [1.0, 4.0], 0.005, 0, 0));
    }

    #[test]
    fn projection_keeps_norm_bounded() {
        let mut a = Adaptation::<3, 2>::new(cfg(0.75)).expect("valid");
        let zeta = Vector3::new(0.9, 0.5, 0.2);
        let mut hit = false;
        for k in 0..5000 {
            let e = Vector2::new((k as f64 * 0.01).sin() * 5.0, 3.0);
            a.update(&zeta, &e, 0.005);
            assert!(a.norm() <= 0.75 * (1.0 + 1e-12), "{}", a.norm());
            hit |= a.norm() > 0.75 * (1.0 - 1e-9);
        }
        assert!(hit, "the test should push Ŵ onto the ball");
        a.set_weights(SMatrix::repeat(10.0));
        assert!(a.norm() <= 0.75 * (1.0 + 1e-12));
    }

    #[test]
    fn euler_drive_exact_leak_and_freeze() {
        let mut a = Adaptation::<3, 2>::new(cfg(f64::INFINITY)).expect("valid");
        let zeta = Vector3::new(1.0, 0.5, 0.0);
        a.update(&zeta, &Vector2::new(1.0, -2.0), 0.01);
        // Ŵ = dt Ξ ζ eᵀ from zero
        assert!((a.weights()[(1, 1)] - 0.01 * 2.0 * 0.5 * -2.0).abs() < 1e-15);
        assert!((a.estimate(&zeta)[0] - (0.01 + 0.01 * 0.5)).abs() < 1e-15);
        // pure leak: e^{-ξσt}
        let w0 = *a.weights();
        for _ in 0..100 {
            a.update(&zeta, &Vector2::zeros(), 0.01);
        }
        assert!((a.weights()[(1, 0)] - w0[(1, 0)] * (-2.0f64 * 0.1).exp()).abs() < 1e-15);
        a.set_frozen(true);
        let w1 = *a.weights();
        a.update(&zeta, &Vector2::new(5.0, 5.0), 0.01);
        assert_eq!(*a.weights(), w1);
        a.reset();
        assert_eq!(a.norm(), 0.0);
    }

    #[test]
    fn rejects_bad_settings() {
        let mut c = cfg(1.0);
        c.gain[2] = 0.0;
        assert!(Adaptation::<3, 2>::new(c).is_err());
        let mut c = cfg(1.0);
        c.sigma = f64::NAN;
        assert!(c.validate().is_err());
        assert!(cfg(0.0).validate().is_err());
        assert!(cfg(f64::NAN).validate().is_err());
    }
}
