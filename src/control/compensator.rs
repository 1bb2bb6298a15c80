//! The command-filter compensator ξ_i (paper eqs. 10–11, corrected).
//!
//! ```text
//! ξ̇_i = −k_i ξ_i + g_i (x_{i+1,c} − α_i) + g_i ξ_{i+1}      i < n
//! ξ̇_n = 0  (ξ_n ≡ 0)            or, with actuator-saturation compensation,
//! ξ̇_n = −k_n ξ_n + g_n (u_sat − u)
//! ```
//!
//! The paper prints g_iᵀ ξ_{i+1} in eq. 11; only g_i ξ_{i+1} makes the compensated errors
//! z_i = x̃_i − ξ_i obey eq. 22 (ż_i = −k_i z_i − g_{i−1}ᵀ z_{i−1} + g_i z_{i+1} − W̃_iᵀζ_i + ε_i).
//! ξ_i is in block-i state units.
//!
//! # Discretisation
//! The drive v = g_i(x_{i+1,c} − α_i) + g_i ξ_{i+1} is held over the step (ZOH) and the
//! diagonal decay is solved exactly per channel:
//! ξ⁺ = e^{−k dt} ξ + (1 − e^{−k dt})/k · v, stable for every k ≥ 0 and dt ≥ 0.
//!
//! The gain k_i is *not* stored here: the proof needs the compensator's decay to equal the
//! backstepping gain of the same block, so the core passes its own k_i on every step.

use nalgebra::{SMatrix, SVector};

/// The compensator state ξ of one block with `N` channels.
#[derive(Debug, Clone, Copy)]
pub struct Compensator<const N: usize> {
    xi: SVector<f64, N>,
    /// The step factors of the last advance: the step is a fixed-rate loop, so they are
    /// computed when k or dt change, not per step.
    factors: Option<StepFactors<N>>,
}

/// The exact step of ξ̇ = −k ⊙ ξ + v over `dt`, per channel.
#[derive(Debug, Clone, Copy)]
struct StepFactors<const N: usize> {
    k: SVector<f64, N>,
    dt: f64,
    /// e^{−k dt}.
    decay: SVector<f64, N>,
    /// (1 − e^{−k dt})/k (dt where k = 0).
    gain: SVector<f64, N>,
}

/// Equal when ξ is (the cached step factors are not state).
impl<const N: usize> PartialEq for Compensator<N> {
    fn eq(&self, other: &Self) -> bool {
        self.xi == other.xi
    }
}

impl<const N: usize> Default for Compensator<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Compensator<N> {
    /// ξ = 0.
    pub fn new() -> Self {
        Self { xi: SVector::zeros(), factors: None }
    }

    /// The current ξ (block-state units).
    pub fn xi(&self) -> &SVector<f64, N> {
        &self.xi
    }

    /// Sets ξ = 0.
    pub fn reset(&mut self) {
        self.xi = SVector::zeros();
    }

    /// The drive of an inner block: g_i (x_{i+1,c} − α_i) + g_i ξ_{i+1}.
    pub fn drive(
        g: &SMatrix<f64, N, N>,
        x_next_c: &SVector<f64, N>,
        alpha: &SVector<f64, N>,
        xi_next: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        g * (x_next_c - alpha + xi_next)
    }

    /// The drive of the last block under saturation compensation: g_n (u_sat − u).
    pub fn saturation_drive(g: &SMatrix<f64, N, N>, u_sat: &SVector<f64, N>, u: &SVector<f64, N>) -> SVector<f64, N> {
        g * (u_sat - u)
    }

    /// Advances ξ̇ = −k ⊙ ξ + v over `dt` s with `v` held (exact); `dt ≤ 0` does nothing.
    /// `k` is per channel, 1/s, ≥ 0.
    pub fn advance(&mut self, k: &SVector<f64, N>, v: &SVector<f64, N>, dt: f64) {
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        let f = match self.factors {
            Some(f) if f.k == *k && f.dt.to_bits() == dt.to_bits() => f,
            _ => {
                let mut f = StepFactors { k: *k, dt, decay: SVector::zeros(), gain: SVector::zeros() };
                for ch in 0..N {
                    let kd = k[ch] * dt;
                    f.gain[ch] = if kd == 0.0 { dt } else { -(-kd).exp_m1() / k[ch] };
                    f.decay[ch] = (-kd).exp();
                }
                self.factors = Some(f);
                f
            }
        };
        for ch in 0..N {
            self.xi[ch] = f.decay[ch] * self.xi[ch] + f.gain[ch] * v[ch];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    #[test]
    fn exact_for_held_drive() {
        let mut c = Compensator::<2>::new();
        let k = Vector2::new(8.0, 0.0);
        let v = Vector2::new(2.0, 3.0);
        for _ in 0..100 {
            c.advance(&k, &v, 0.005);
        }
        let t: f64 = 0.5;
        let want0 = 2.0 / 8.0 * (1.0 - (-8.0 * t).exp());
        assert!((c.xi()[0] - want0).abs() < 1e-13);
        assert!((c.xi()[1] - 3.0 * t).abs() < 1e-12);
        c.reset();
        assert_eq!(*c.xi(), Vector2::zeros());
    }

    #[test]
    fn a_new_gain_or_step_takes_new_factors() {
        // k and dt change between advances: each advance is the exact step at its own (k, dt)
        let v = Vector2::new(2.0, -1.0);
        let mut c = Compensator::<2>::new();
        let mut want = Vector2::zeros();
        for (k, dt) in [(8.0, 0.005), (8.0, 0.005), (3.0, 0.005), (3.0, 0.02), (0.0, 0.02), (8.0, 0.005)] {
            c.advance(&Vector2::repeat(k), &v, dt);
            let (decay, gain) = if k == 0.0 { (1.0, dt) } else { ((-k * dt).exp(), (1.0 - (-k * dt).exp()) / k) };
            want = want * decay + v * gain;
            assert!((c.xi() - want).amax() < 1e-14, "k {k} dt {dt}: {} vs {want}", c.xi());
        }
    }

    #[test]
    fn drives() {
        let g = Matrix2::new(1.0, 2.0, 0.0, 1.0);
        let d = Compensator::drive(&g, &Vector2::new(1.0, 1.0), &Vector2::new(0.5, 0.0), &Vector2::new(0.0, 1.0));
        assert_eq!(d, Vector2::new(4.5, 2.0));
        let s = Compensator::saturation_drive(&g, &Vector2::new(1.0, 0.0), &Vector2::new(2.0, 0.0));
        assert_eq!(s, Vector2::new(-1.0, 0.0));
    }
}
