//! Reference prefilter: turns a raw command r into a smooth reference y_c and its
//! derivative ẏ_c (the paper's "first order filter between command signals and desired
//! trajectory", needed for its assumption that y_c and ẏ_c are continuous and bounded).
//!
//! Per channel, with time constant τ (s):
//! - [`PrefilterKind::FirstOrder`] (the paper's): ẏ = (r − y)/τ, i.e. 1/(τs + 1).
//!   ẏ_c jumps when r jumps.
//! - [`PrefilterKind::SecondOrder`]: critically damped with ω = 1/τ, i.e. two cascaded
//!   first-order lags of time constant τ, 1/(τs + 1)²: ÿ = (r − y)/τ² − 2ẏ/τ. We chose
//!   ω = 1/τ (rather than matching the first-order rise time) so that the same τ means the
//!   same pole location; it is slower (63 % at ≈ 2.15 τ) but ẏ_c is continuous, which
//!   spares the outer loop a derivative kick on command steps.
//!
//! # Discretisation and causal ordering
//! Both are integrated exactly for a command held between calls (ZOH). [`Prefilter::step`]
//! takes the command that applies *from now on* and `dt`, the time elapsed since the
//! previous call: it first advances the state over `dt` with the *previous* command held,
//! then returns y_c(t) and the right derivative ẏ_c(t⁺) under the new command. This is the
//! same "propagate, then evaluate" ordering as the backstepping core, so y_c, ẏ_c
//! describe the same instant as the measured state passed with them.

use nalgebra::SVector;

use super::check_positive;
use super::command_filter::second_order_transition;
use super::ConfigError;

/// Which prefilter dynamics to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PrefilterKind {
    /// ẏ = (r − y)/τ (paper).
    #[default]
    FirstOrder,
    /// Critically damped second order with ω = 1/τ: 1/(τs + 1)².
    SecondOrder,
}

/// A per-channel reference prefilter of `N` channels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prefilter<const N: usize> {
    kind: PrefilterKind,
    /// Time constant per channel, s.
    tau: SVector<f64, N>,
    y: SVector<f64, N>,
    /// Second order: the state ẏ. First order: the last output derivative.
    y_dot: SVector<f64, N>,
    /// Command held since the previous call.
    r_prev: SVector<f64, N>,
    /// dt for which `phi` and `decay` are valid (NaN: not computed).
    phi_dt: f64,
    /// Second order: the transition matrix over dt, per channel.
    phi: [[[f64; 2]; 2]; N],
    /// First order: e^{−dt/τ} per channel.
    decay: SVector<f64, N>,
}

impl<const N: usize> Prefilter<N> {
    /// A prefilter at rest at zero.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`] if a τ is not finite and > 0.
    pub fn new(kind: PrefilterKind, tau: SVector<f64, N>) -> Result<Self, ConfigError> {
        for &t in tau.iter() {
            check_positive(t, "prefilter time constant")?;
        }
        Ok(Self {
            kind,
            tau,
            y: SVector::zeros(),
            y_dot: SVector::zeros(),
            r_prev: SVector::zeros(),
            phi_dt: f64::NAN,
            phi: [[[0.0; 2]; 2]; N],
            decay: SVector::zeros(),
        })
    }

    /// The dynamics in use.
    pub fn kind(&self) -> PrefilterKind {
        self.kind
    }

    /// The time constants, s.
    pub fn tau(&self) -> &SVector<f64, N> {
        &self.tau
    }

    /// Changes the time constants, keeping the state.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`]; unchanged on error.
    pub fn set_tau(&mut self, tau: SVector<f64, N>) -> Result<(), ConfigError> {
        for &t in tau.iter() {
            check_positive(t, "prefilter time constant")?;
        }
        self.tau = tau;
        self.phi_dt = f64::NAN;
        Ok(())
    }

    /// Changes the dynamics, keeping y and ẏ.
    pub fn set_kind(&mut self, kind: PrefilterKind) {
        self.kind = kind;
    }

    /// Resets to y_c = v, ẏ_c = 0, with v as the held command.
    pub fn reset(&mut self, v: &SVector<f64, N>) {
        self.y = *v;
        self.y_dot = SVector::zeros();
        self.r_prev = *v;
    }

    /// The current reference y_c (command units).
    pub fn yc(&self) -> &SVector<f64, N> {
        &self.y
    }

    /// The current reference derivative ẏ_c (command units per second).
    pub fn yc_dot(&self) -> &SVector<f64, N> {
        &self.y_dot
    }

    /// Advances over `dt` (s, elapsed since the previous call; ≤ 0 or NaN: no advance) with
    /// the previous command held, then takes `r` as the new command. Returns (y_c, ẏ_c).
    pub fn step(&mut self, r: &SVector<f64, N>, dt: f64) -> (SVector<f64, N>, SVector<f64, N>) {
        if dt > 0.0 {
            // the step factors of both kinds, computed when dt changes (a fixed-rate loop: once)
            if self.phi_dt.to_bits() != dt.to_bits() {
                for ch in 0..N {
                    self.phi[ch] = second_order_transition(1.0 / self.tau[ch], 1.0, dt);
                    self.decay[ch] = (-dt / self.tau[ch]).exp();
                }
                self.phi_dt = dt;
            }
            match self.kind {
                PrefilterKind::FirstOrder => {
                    for ch in 0..N {
                        self.y[ch] = self.r_prev[ch] + (self.y[ch] - self.r_prev[ch]) * self.decay[ch];
                    }
                }
                PrefilterKind::SecondOrder => {
                    for ch in 0..N {
                        let p = self.phi[ch];
                        let e = self.y[ch] - self.r_prev[ch];
                        let v = self.y_dot[ch];
                        self.y[ch] = self.r_prev[ch] + p[0][0] * e + p[0][1] * v;
                        self.y_dot[ch] = p[1][0] * e + p[1][1] * v;
                    }
                }
            }
        }
        self.r_prev = *r;
        if self.kind == PrefilterKind::FirstOrder {
            self.y_dot = (r - self.y).component_div(&self.tau);
        }
        (self.y, self.y_dot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector1, Vector2};

    #[test]
    fn first_order_reaches_63_percent_at_tau() {
        let dt = 0.005;
        let tau = 0.5;
        let mut p = Prefilter::new(PrefilterKind::FirstOrder, Vector1::new(tau)).expect("valid");
        let n = (tau / dt).round() as usize;
        let mut y = 0.0;
        for k in 0..=n {
            let (yc, _) = p.step(&Vector1::new(2.0), if k == 0 { 0.0 } else { dt });
            y = yc[0];
        }
        let frac = y / 2.0;
        let want = 1.0 - (-1.0f64).exp();
        assert!((frac / want - 1.0).abs() < 0.01, "{frac} vs {want}");
    }

    #[test]
    fn derivative_is_consistent_and_dc_gain_is_one() {
        for kind in [PrefilterKind::FirstOrder, PrefilterKind::SecondOrder] {
            let dt = 0.001;
            let mut p = Prefilter::new(kind, Vector2::new(0.2, 0.4)).expect("valid");
            p.reset(&Vector2::new(0.1, -0.1));
            let r = Vector2::new(1.0, 0.5);
            let (mut y_prev, _) = p.step(&r, 0.0);
            let mut worst: f64 = 0.0;
            for _ in 0..15000 {
                let yd_before = *p.yc_dot();
                let (y, yd) = p.step(&r, dt);
                // trapezoid of ẏ over the step against the change in y
                let dy = (y - y_prev) - 0.5 * dt * (yd_before + yd);
                worst = worst.max(dy.amax());
                y_prev = y;
            }
            assert!(worst < 1e-6, "{kind:?}: {worst}");
            assert!((p.yc() - r).amax() < 1e-9, "{kind:?}");
        }
    }

    #[test]
    fn second_order_is_two_cascaded_lags() {
        // step response of 1/(τs+1)²: 1 − (1 + t/τ) e^{−t/τ}
        let (dt, tau) = (0.005, 0.3);
        let mut p = Prefilter::new(PrefilterKind::SecondOrder, Vector1::new(tau)).expect("valid");
        p.step(&Vector1::new(1.0), 0.0);
        for k in 1..=200 {
            let (y, _) = p.step(&Vector1::new(1.0), dt);
            let t = k as f64 * dt;
            let want = 1.0 - (1.0 + t / tau) * (-t / tau).exp();
            assert!((y[0] - want).abs() < 1e-12, "t={t}");
        }
    }

    #[test]
    fn rejects_bad_tau() {
        assert!(Prefilter::new(PrefilterKind::FirstOrder, Vector1::new(0.0)).is_err());
        assert!(Prefilter::new(PrefilterKind::SecondOrder, Vector1::new(f64::NAN)).is_err());
    }
}
