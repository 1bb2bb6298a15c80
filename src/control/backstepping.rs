//! The n-block command-filtered adaptive backstepping core (paper eqs. 6–17).
//!
//! Plant class (all blocks the same dimension N, B blocks):
//!
//! ```text
//! ẋ_i = f_i + g_i x_{i+1} + Δ_i      i < B
//! ẋ_B = f_B + g_B u + Δ_B,            y = x_1
//! ```
//!
//! Per step, with the model (f_i, g_i, g_i⁻¹) evaluated by the caller at the current state:
//!
//! ```text
//! x̃_1 = x_1 − y_c (optionally wrapped to (−π, π] per channel)
//! α_1 = −g_1⁻¹ (k_1 x̃_1 + f_1 + Ŵ_1ᵀζ_1 − ẏ_c)                              (7)
//! x_ic, ẋ_ic = command filter of α_{i−1}                                     (14/34)
//! x̃_i = x_i − x_ic,  z_i = x̃_i − ξ_i                                         (10)
//! α_i = −g_i⁻¹ (k_i x̃_i + f_i + g_{i−1}ᵀ z_{i−1} + Ŵ_iᵀζ_i − ẋ_ic)          (12, 16)
//! u = α_B
//! ξ̇_i = −k_i ξ_i + g_i (x_{i+1,c} − α_i) + g_i ξ_{i+1};  ξ_B = 0, or
//! ξ̇_B = −k_B ξ_B + g_B (u_applied − u) with saturation compensation          (11, corrected)
//! Ŵ̇_i = Ξ_i (ζ_i e_iᵀ − σ_i Ŵ_i),  e_i = x̃_i or z_i,  ‖Ŵ_i‖_F ≤ W_m            (8, 13, 17)
//! ```
//!
//! k_i is a per-channel gain vector (the paper's scalar k_i is `SVector::repeat(k_i)`);
//! the compensator ξ_i decays with the same k_i, as the proof requires.
//!
//! # Causal ordering: propagate, then evaluate
//! [`Cfbs::step`] is called at the sample instants t_k with `dt` = t_k − t_{k−1}. It first
//! advances every dynamic element over that past interval with the inputs it saw held
//! (zero-order hold): command filter i with α_{i−1}(t_{k−1}), compensator ξ_i with its
//! drive from t_{k−1} (and, under saturation compensation, with the control actually
//! applied over the interval, `u_applied`, against u(t_{k−1})), weights with ζ_i(t_{k−1})
//! and e_i(t_{k−1}). Then it evaluates x̃, z, α, u at t_k from those *propagated* states:
//! x_ic(t_k), ẋ_ic(t_k) are the filter's state before it has seen α_{i−1}(t_k), which it
//! only sees over the next interval. Since the filter has no feedthrough, this is exactly
//! the continuous filter under ZOH. On the first step after construction or reset nothing
//! is propagated (`dt` is ignored), the filters start at x_ic = α_{i−1}, ẋ_ic = 0 (no initial
//! compensator transient) and ξ = 0, Ŵ = 0.
//!
//! # Update law default: e = z
//! Measured on this module's uncertain 2-block toy plant (N = 2, state-dependent Δ, a 5×5
//! RBF grid on the normalised block state, 200 Hz, k = 3/10, σ = 0.01; RMS of x̃_1 over
//! 25–40 s): Ξ = 0.5 I: e = x̃ 1.95e-2, e = z 2.03e-2; Ξ = 20 I: 6.4e-3 vs 7.1e-3;
//! Ξ = 200 I: 1.9e-1 vs 4.0e-3; Ξ = 2000 I: e = x̃ drives ‖Ŵ‖_F onto its bound with
//! errors of order 1 while e = z tracks at 5.7e-3. So the two are alike (x̃ slightly
//! ahead) at modest gain, and e = x̃ breaks down at high gain: it feeds the filter-lag part
//! ξ of the error, which no weight can represent, into the learning. e = z is also what
//! the Lyapunov argument (eq. 25) needs. [`UpdateLaw::Compensated`] is therefore the
//! default; the paper's [`UpdateLaw::TrackingError`] is a setting (the test
//! `compensated_law_tolerates_high_adaptation_gain` keeps the Ξ = 200 I case honest).
//!
//! # Non-finite guard
//! If anything computed in a step is non-finite (NaN in the model, the state, the network
//! inputs, …), the controller resets filters and compensators, puts back the weights learnt
//! up to the last good step (they are zeroed only if those are not finite), counts a fault
//! and returns [`StepError::NonFinite`]; the caller commands trim. The next finite step
//! starts afresh as a first step. A fault never wipes what was learnt.

use nalgebra::{SMatrix, SVector};

use super::adaptation::{Adaptation, AdaptationConfig, UpdateLaw};
use super::check_positive;
use super::command_filter::{CommandFilter, CommandFilterConfig};
use super::compensator::Compensator;
use super::rbf::Rbf;
use super::ConfigError;

/// rem_euclid(2π), out of line: inlined, LLVM computes it on both paths of [`wrap_pi`] and
/// keeps one (its software fmod then costs every call).
#[cold]
#[inline(never)]
fn rem_tau(a: f64) -> f64 {
    a.rem_euclid(std::f64::consts::TAU)
}

/// Wraps an angle (rad) to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    // rem_euclid without its (software) fmod where |a| < 2π, the usual case: there a % 2π is a,
    // so this is rem_euclid bit for bit
    let r = if a.abs() < TAU {
        if a < 0.0 {
            a + TAU
        } else {
            a
        }
    } else {
        rem_tau(a)
    };
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// Settings of one block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockConfig<const N: usize, const I: usize, const L: usize> {
    /// Backstepping gain k_i per channel, 1/s (finite, > 0); also the compensator's decay.
    pub k: SVector<f64, N>,
    /// The block's RBF basis ζ_i(·), evaluated on the caller's `nn_input[i]`.
    pub rbf: Rbf<I, L>,
    /// Weight adaptation Ξ_i, σ_i, W_m.
    pub adaptation: AdaptationConfig<L>,
    /// The command filter that turns α_{i−1} into x_ic, ẋ_ic. Ignored (not validated) for
    /// block 0, whose command is the caller's y_c, ẏ_c.
    pub filter: CommandFilterConfig<N>,
}

/// Settings of the whole controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CfbsConfig<const B: usize, const N: usize, const I: usize, const L: usize> {
    /// Per-block settings, outermost (block 0, y = x_1) first.
    pub blocks: [BlockConfig<N, I, L>; B],
    /// Error driving the weight updates (default [`UpdateLaw::Compensated`]).
    pub update_law: UpdateLaw,
    /// Channels of block 0 whose tracking error x̃_1 is wrapped to (−π, π] (angles such as μ).
    pub wrap_mask: [bool; N],
    /// Compensate actuator saturation in the last block's ξ (ξ̇_B = −k_B ξ_B + g_B(u_applied − u)).
    pub saturation_compensation: bool,
}

/// The nominal model at the current state, supplied by the caller every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockModel<const B: usize, const N: usize> {
    /// f_i, block-i state units per second.
    pub f: [SVector<f64, N>; B],
    /// g_i (input gain of block i: x_{i+1}, or u for the last block).
    pub g: [SMatrix<f64, N, N>; B],
    /// g_i⁻¹ (the caller's closed form or numerical inverse).
    pub g_inv: [SMatrix<f64, N, N>; B],
}

/// Measurements and reference for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CfbsInput<const B: usize, const N: usize, const I: usize> {
    /// Block states x_i at t_k (SI units; angles in rad).
    pub x: [SVector<f64, N>; B],
    /// Reference y_c(t_k) for x_1.
    pub yc: SVector<f64, N>,
    /// Reference derivative ẏ_c(t_k), per second.
    pub yc_dot: SVector<f64, N>,
    /// The network input of each block (the paper: tracking errors; or a normalised state).
    pub nn_input: [SVector<f64, I>; B],
    /// The control actually applied over [t_{k−1}, t_k] (after saturation); used only with
    /// saturation compensation, ignored on a first step.
    pub u_applied: SVector<f64, N>,
}

/// Plain-data snapshot of the last successful step (all at t_k).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CfbsStatus<const B: usize, const N: usize> {
    /// Tracking errors x̃_i = x_i − x_ic.
    pub x_tilde: [SVector<f64, N>; B],
    /// Compensated errors z_i = x̃_i − ξ_i.
    pub z: [SVector<f64, N>; B],
    /// Compensator states ξ_i.
    pub xi: [SVector<f64, N>; B],
    /// Virtual controls α_i (α_B = u), in block-(i+1) state units.
    pub alpha: [SVector<f64, N>; B],
    /// Network estimates Δ̂_i = Ŵ_iᵀζ_i.
    pub delta_hat: [SVector<f64, N>; B],
    /// ‖Ŵ_i‖_F.
    pub w_norm: [f64; B],
    /// Commands x_ic (x_1c = y_c).
    pub xc: [SVector<f64, N>; B],
    /// Command derivatives ẋ_ic as fed forward (ẋ_1c = ẏ_c; for i ≥ 1 through the filter's
    /// feed-forward low-pass where it has one).
    pub xc_dot: [SVector<f64, N>; B],
    /// The control u = α_B (unsaturated).
    pub u: SVector<f64, N>,
}

impl<const B: usize, const N: usize> Default for CfbsStatus<B, N> {
    fn default() -> Self {
        let z = [SVector::zeros(); B];
        Self { x_tilde: z, z, xi: z, alpha: z, delta_hat: z, w_norm: [0.0; B], xc: z, xc_dot: z, u: SVector::zeros() }
    }
}

/// A failed step.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    /// Something computed was NaN or infinite; the controller has been reset.
    #[error("non-finite {what} in block {block}: controller reset")]
    NonFinite {
        /// Which quantity first failed the check.
        what: &'static str,
        /// Block index (0 = outermost).
        block: usize,
    },
    /// `dt` was negative or not finite; nothing was changed.
    #[error("invalid time step {dt} s")]
    InvalidDt {
        /// The refused value, s.
        dt: f64,
    },
}

/// The controller: B blocks of N channels, RBF networks of I inputs and L nodes.
#[derive(Debug, Clone)]
pub struct Cfbs<const B: usize, const N: usize, const I: usize, const L: usize> {
    k: [SVector<f64, N>; B],
    rbf: [Rbf<I, L>; B],
    /// `shared_rbf[i]`: block i's network is block i−1's (then, with the same input, so is
    /// the basis). Fixed at construction, as the networks are.
    shared_rbf: [bool; B],
    weights: [Adaptation<L, N>; B],
    /// `filters[i]` produces x_ic for i ≥ 1; `filters[0]` is unused.
    filters: [CommandFilter<N>; B],
    comp: [Compensator<N>; B],
    update_law: UpdateLaw,
    wrap_mask: [bool; N],
    saturation_compensation: bool,
    initialized: bool,
    // held inputs of the interval that starts at the last step
    alpha_prev: [SVector<f64, N>; B],
    g_prev: [SMatrix<f64, N, N>; B],
    zeta_prev: [SVector<f64, L>; B],
    e_prev: [SVector<f64, N>; B],
    status: CfbsStatus<B, N>,
    faults: u64,
}

impl<const B: usize, const N: usize, const I: usize, const L: usize> Cfbs<B, N, I, L> {
    /// Builds a controller at rest (first step pending).
    ///
    /// # Errors
    /// [`ConfigError::NoBlocks`] if B or N is 0; [`ConfigError::NonPositive`] for a gain,
    /// filter or adaptation setting out of range.
    pub fn new(cfg: CfbsConfig<B, N, I, L>) -> Result<Self, ConfigError> {
        if B == 0 || N == 0 {
            return Err(ConfigError::NoBlocks);
        }
        for (i, b) in cfg.blocks.iter().enumerate() {
            for &k in b.k.iter() {
                check_positive(k, "backstepping gain k")?;
            }
            b.adaptation.validate()?;
            if i > 0 {
                b.filter.validate()?;
            }
        }
        let mut weights = [Adaptation::new(cfg.blocks[0].adaptation)?; B];
        let mut filters = [CommandFilter::new(CommandFilterConfig::unlimited(1.0, 1.0))?; B];
        for i in 0..B {
            weights[i] = Adaptation::new(cfg.blocks[i].adaptation)?;
            if i > 0 {
                filters[i] = CommandFilter::new(cfg.blocks[i].filter)?;
            }
        }
        Ok(Self {
            k: cfg.blocks.map(|b| b.k),
            rbf: cfg.blocks.map(|b| b.rbf),
            shared_rbf: std::array::from_fn(|i| i > 0 && cfg.blocks[i].rbf == cfg.blocks[i - 1].rbf),
            weights,
            filters,
            comp: [Compensator::new(); B],
            update_law: cfg.update_law,
            wrap_mask: cfg.wrap_mask,
            saturation_compensation: cfg.saturation_compensation,
            initialized: false,
            alpha_prev: [SVector::zeros(); B],
            g_prev: [SMatrix::zeros(); B],
            zeta_prev: [SVector::zeros(); B],
            e_prev: [SVector::zeros(); B],
            status: CfbsStatus::default(),
            faults: 0,
        })
    }

    /// Resets filters, compensators and weights; the next step is a first step.
    /// Gains, settings, freeze flags and the fault count are kept.
    pub fn reset(&mut self) {
        for w in &mut self.weights {
            w.reset();
        }
        for c in &mut self.comp {
            c.reset();
        }
        for f in &mut self.filters {
            f.reset(&SVector::zeros());
        }
        self.initialized = false;
        self.status = CfbsStatus::default();
    }

    /// Resets the command filters and compensators but keeps the learnt weights (after a
    /// time jump: the filters' history is meaningless, the network's knowledge is not).
    /// The next step is a first step.
    pub fn reset_filters(&mut self) {
        for c in &mut self.comp {
            c.reset();
        }
        for f in &mut self.filters {
            f.reset(&SVector::zeros());
        }
        self.initialized = false;
    }

    /// One control step at t_k; `dt` = t_k − t_{k−1} in s (ignored on a first step).
    /// Returns u = α_B (unsaturated; the caller applies its limits and reports the applied
    /// value next step in `u_applied`). See the module docs for the ordering.
    ///
    /// # Errors
    /// [`StepError::InvalidDt`] (state untouched) or [`StepError::NonFinite`] (filters reset,
    /// weights of the last good step kept).
    pub fn step(
        &mut self,
        dt: f64,
        model: &BlockModel<B, N>,
        input: &CfbsInput<B, N, I>,
    ) -> Result<SVector<f64, N>, StepError> {
        // The weights of the last good step, put back if this one faults (a copy of fixed-size
        // matrices: no allocation).
        let kept: [SMatrix<f64, L, N>; B] = std::array::from_fn(|i| *self.weights[i].weights());
        if self.initialized {
            if !(dt.is_finite() && dt >= 0.0) {
                return Err(StepError::InvalidDt { dt });
            }
            self.propagate(dt, &input.u_applied);
        }

        // written in place (every field, every block): the status is the step's output, and a
        // copy of it is a memcpy of B·8·N + B + N values a step
        let s = &mut self.status;
        for i in 0..B {
            let (xc, xc_dot) = if i == 0 {
                (input.yc, input.yc_dot)
            } else {
                if !self.initialized {
                    self.filters[i].reset(&s.alpha[i - 1]);
                }
                (*self.filters[i].xc(), *self.filters[i].xc_dot_ff())
            };
            let mut x_tilde = input.x[i] - xc;
            if i == 0 {
                for (ch, wrap) in self.wrap_mask.iter().enumerate() {
                    if *wrap {
                        x_tilde[ch] = wrap_pi(x_tilde[ch]);
                    }
                }
            }
            let xi = *self.comp[i].xi();
            let z = x_tilde - xi;
            // stored for the next interval's update (irrelevant if this step faults: reset)
            // (block i's network often sees block i−1's input through the same basis: reuse it)
            self.zeta_prev[i] = if self.shared_rbf[i] && input.nn_input[i] == input.nn_input[i - 1] {
                self.zeta_prev[i - 1]
            } else {
                self.rbf[i].basis(&input.nn_input[i])
            };
            let delta_hat = self.weights[i].estimate(&self.zeta_prev[i]);
            let mut v = self.k[i].component_mul(&x_tilde) + model.f[i] + delta_hat - xc_dot;
            if i > 0 {
                v += model.g[i - 1].tr_mul(&s.z[i - 1]);
            }
            let alpha = -(model.g_inv[i] * v);

            s.x_tilde[i] = x_tilde;
            s.z[i] = z;
            s.xi[i] = xi;
            s.alpha[i] = alpha;
            s.delta_hat[i] = delta_hat;
            s.w_norm[i] = self.weights[i].norm();
            s.xc[i] = xc;
            s.xc_dot[i] = xc_dot;
        }
        s.u = s.alpha[B - 1];

        if let Some((what, block)) = first_non_finite(s) {
            self.faults += 1;
            self.reset_filters();
            self.status = CfbsStatus::default();
            if kept.iter().all(|w| w.iter().all(|v| v.is_finite())) {
                for (a, w) in self.weights.iter_mut().zip(kept) {
                    a.set_weights(w);
                }
            } else {
                self.weights.iter_mut().for_each(Adaptation::reset);
            }
            return Err(StepError::NonFinite { what, block });
        }

        for i in 0..B {
            self.e_prev[i] = match self.update_law {
                UpdateLaw::TrackingError => s.x_tilde[i],
                UpdateLaw::Compensated => s.z[i],
            };
        }
        self.alpha_prev = s.alpha;
        self.g_prev = model.g;
        self.initialized = true;
        Ok(s.u)
    }

    /// Advances filters, compensators and weights over the past interval (ZOH inputs).
    fn propagate(&mut self, dt: f64, u_applied: &SVector<f64, N>) {
        for i in 0..B {
            if i + 1 < B {
                // uses ξ_{i+1} before its own advance (ascending order)
                let drive = Compensator::drive(
                    &self.g_prev[i],
                    self.filters[i + 1].xc(),
                    &self.alpha_prev[i],
                    self.comp[i + 1].xi(),
                );
                self.comp[i].advance(&self.k[i], &drive, dt);
            } else if self.saturation_compensation {
                let drive = Compensator::saturation_drive(&self.g_prev[i], u_applied, &self.alpha_prev[i]);
                self.comp[i].advance(&self.k[i], &drive, dt);
            }
        }
        for i in 1..B {
            self.filters[i].advance(&self.alpha_prev[i - 1], dt);
        }
        for i in 0..B {
            self.weights[i].update(&self.zeta_prev[i], &self.e_prev[i], dt);
        }
    }

    /// The last successful step's snapshot (zeros after a reset).
    pub fn status(&self) -> &CfbsStatus<B, N> {
        &self.status
    }

    /// Number of non-finite faults since construction.
    pub fn fault_count(&self) -> u64 {
        self.faults
    }

    /// Whether the next step propagates (false right after construction or reset).
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// Block `i`'s weights Ŵ_i (L × N). Panics if `i ≥ B`.
    pub fn weights(&self, i: usize) -> &SMatrix<f64, L, N> {
        self.weights[i].weights()
    }

    /// Block `i`'s adaptation (settings, weights, freeze flag). Panics if `i ≥ B`.
    pub fn adaptation(&self, i: usize) -> &Adaptation<L, N> {
        &self.weights[i]
    }

    /// Block `i`'s RBF basis. Panics if `i ≥ B`.
    pub fn rbf(&self, i: usize) -> &Rbf<I, L> {
        &self.rbf[i]
    }

    /// Block `i`'s gain k_i. Panics if `i ≥ B`.
    pub fn k(&self, i: usize) -> &SVector<f64, N> {
        &self.k[i]
    }

    /// The update law in use.
    pub fn update_law(&self) -> UpdateLaw {
        self.update_law
    }

    /// Sets block `i`'s gain k_i (per channel, > 0), keeping all state. Panics if `i ≥ B`.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`]; unchanged on error.
    pub fn set_k(&mut self, i: usize, k: SVector<f64, N>) -> Result<(), ConfigError> {
        for &v in k.iter() {
            check_positive(v, "backstepping gain k")?;
        }
        self.k[i] = k;
        Ok(())
    }

    /// Sets block `i`'s adaptation gain Ξ_i (diagonal), keeping Ŵ. Panics if `i ≥ B`.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`]; unchanged on error.
    pub fn set_xi_gain(&mut self, i: usize, gain: SVector<f64, L>) -> Result<(), ConfigError> {
        let cfg = AdaptationConfig { gain, ..*self.weights[i].config() };
        self.weights[i].set_config(cfg)
    }

    /// Sets block `i`'s per-channel adaptation gain Γ (Ŵ̇ = Ξ(ζeᵀΓ − σŴ)), keeping state.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`] for a negative or non-finite entry.
    pub fn set_channel_gain(&mut self, i: usize, gamma: SVector<f64, N>) -> Result<(), ConfigError> {
        self.weights[i].set_channel_gain(gamma)
    }

    /// Sets block `i`'s per-channel σ multipliers, keeping Ŵ. Panics if `i ≥ B`.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`]; unchanged on error.
    pub fn set_channel_sigma(&mut self, i: usize, scale: SVector<f64, N>) -> Result<(), ConfigError> {
        self.weights[i].set_channel_sigma(scale)
    }

    /// Sets block `i`'s σ-modification, keeping Ŵ. Panics if `i ≥ B`.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`]; unchanged on error.
    pub fn set_sigma(&mut self, i: usize, sigma: f64) -> Result<(), ConfigError> {
        let cfg = AdaptationConfig { sigma, ..*self.weights[i].config() };
        self.weights[i].set_config(cfg)
    }

    /// Sets block `i`'s weight bound W_m (applied at the next update). Panics if `i ≥ B`.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`]; unchanged on error.
    pub fn set_w_max(&mut self, i: usize, w_max: f64) -> Result<(), ConfigError> {
        let cfg = AdaptationConfig { w_max, ..*self.weights[i].config() };
        self.weights[i].set_config(cfg)
    }

    /// Sets the ω, ζ of the command filter feeding block `i` (1 ≤ i < B), keeping its
    /// state. For i = 0 this is accepted and has no effect. Panics if `i ≥ B`.
    ///
    /// # Errors
    /// [`ConfigError::NonPositive`]; unchanged on error.
    pub fn set_filter(&mut self, i: usize, omega: f64, zeta: f64) -> Result<(), ConfigError> {
        self.filters[i].set_filter(omega, zeta)
    }

    /// Sets the whole configuration of the command filter feeding block `i` (ω, ζ, limits,
    /// feed-forward low-pass), keeping its state. Panics if `i ≥ B`.
    ///
    /// # Errors
    /// See [`CommandFilterConfig::validate`]; unchanged on error.
    pub fn set_filter_config(&mut self, i: usize, cfg: CommandFilterConfig<N>) -> Result<(), ConfigError> {
        self.filters[i].set_config(cfg)
    }

    /// Chooses the update law (takes effect from the next interval).
    pub fn set_update_law(&mut self, law: UpdateLaw) {
        self.update_law = law;
    }

    /// Switches saturation compensation; switching it off zeroes ξ_B (its definition then).
    pub fn set_saturation_compensation(&mut self, on: bool) {
        self.saturation_compensation = on;
        if !on {
            self.comp[B - 1].reset();
        }
    }

    /// Sets the channels of x̃_1 wrapped to (−π, π].
    pub fn set_wrap_mask(&mut self, mask: [bool; N]) {
        self.wrap_mask = mask;
    }

    /// Pauses or resumes adaptation of every block (estimates stay applied).
    pub fn set_frozen(&mut self, frozen: bool) {
        for w in &mut self.weights {
            w.set_frozen(frozen);
        }
    }

    /// Whether every block's adaptation is paused.
    pub fn is_frozen(&self) -> bool {
        self.weights.iter().all(|w| w.is_frozen())
    }

    /// Pauses or resumes adaptation of block `i`. Panics if `i ≥ B`.
    pub fn set_block_frozen(&mut self, i: usize, frozen: bool) {
        self.weights[i].set_frozen(frozen);
    }

    /// The Lyapunov function of eq. 24 at the last step,
    /// V = ½ Σ_i (z_iᵀ z_i + tr(W̃_iᵀ Ξ_i⁻¹ W̃_i)), W̃_i = Ŵ_i − W_i*, for given ideal weights.
    pub fn lyapunov(&self, w_star: &[SMatrix<f64, L, N>; B]) -> f64 {
        let mut v = 0.0;
        for (i, ws) in w_star.iter().enumerate() {
            v += self.status.z[i].norm_squared();
            let wt = self.weights[i].weights() - ws;
            let gain = &self.weights[i].config().gain;
            for j in 0..L {
                v += wt.row(j).norm_squared() / gain[j];
            }
        }
        0.5 * v
    }
}

/// Block `i`'s status fields, named as a fault reports them, in the order they are checked.
fn block_fields<const B: usize, const N: usize>(s: &CfbsStatus<B, N>, i: usize) -> [(&'static str, &[f64]); 8] {
    [
        ("command", s.xc[i].as_slice()),
        ("command", s.xc_dot[i].as_slice()),
        ("compensator", s.xi[i].as_slice()),
        ("weights", std::slice::from_ref(&s.w_norm[i])),
        ("tracking error", s.x_tilde[i].as_slice()),
        ("network estimate", s.delta_hat[i].as_slice()),
        ("compensated error", s.z[i].as_slice()),
        ("virtual control", s.alpha[i].as_slice()),
    ]
}

fn first_non_finite<const B: usize, const N: usize>(s: &CfbsStatus<B, N>) -> Option<(&'static str, usize)> {
    // the fast path: x·0 is 0 for every finite x and NaN otherwise, so one sum tells whether
    // anything is non-finite (it cannot overflow); only then find what
    let mut nan = 0.0;
    for i in 0..B {
        for (_, v) in block_fields(s, i) {
            for x in v {
                nan += x * 0.0;
            }
        }
    }
    if nan == 0.0 {
        return None;
    }
    (0..B).find_map(|i| {
        block_fields(s, i).into_iter().find(|(_, v)| !v.iter().all(|x| x.is_finite())).map(|(what, _)| (what, i))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    type V2 = Vector2<f64>;
    type M2 = Matrix2<f64>;
    type DeltaFn<const B: usize> = Box<dyn Fn(&[V2; B]) -> [V2; B]>;

    // ---- toy strict-feedback plants (N = 2) ------------------------------------------

    fn f_outer(x1: &V2) -> V2 {
        V2::new(-0.5 * x1[0] + 0.4 * x1[1].sin(), 0.3 * x1[0].sin() * x1[1].cos())
    }
    fn g_outer(x1: &V2) -> M2 {
        M2::new(1.0 + 0.3 * x1[0].cos(), 0.2, -0.1, 1.2 + 0.2 * x1[1].sin())
    }
    fn f_mid(x1: &V2, x2: &V2) -> V2 {
        V2::new(-x2[0] + 0.5 * x1[0].sin() * x2[1], -0.8 * x2[1] + 0.4 * x1[1].cos())
    }
    fn g_mid(x1: &V2) -> M2 {
        M2::new(2.0, 0.3, -0.2, 1.5 + 0.5 * x1[0].sin())
    }
    fn f_inner(x1: &V2, x2: &V2, x3: &V2) -> V2 {
        V2::new(-0.5 * x3[0] + 0.2 * x2[0].sin(), -0.3 * x3[1] + 0.2 * x1[0])
    }
    fn g_inner(x2: &V2) -> M2 {
        M2::new(1.5, 0.0, 0.2, 1.0 + 0.2 * x2[1].cos())
    }

    fn inv(g: &M2) -> M2 {
        g.try_inverse().expect("toy plant g is invertible")
    }

    /// Nominal model of the 2- or 3-block toy plant (blocks use the functions above).
    fn model<const B: usize>(x: &[V2; B]) -> BlockModel<B, 2> {
        let (f, g): ([V2; B], [M2; B]) = match B {
            2 => (
                std::array::from_fn(|i| if i == 0 { f_outer(&x[0]) } else { f_mid(&x[0], &x[1]) }),
                std::array::from_fn(|i| if i == 0 { g_outer(&x[0]) } else { g_mid(&x[0]) }),
            ),
            3 => (
                std::array::from_fn(|i| match i {
                    0 => f_outer(&x[0]),
                    1 => f_mid(&x[0], &x[1]),
                    _ => f_inner(&x[0], &x[1], &x[2]),
                }),
                std::array::from_fn(|i| match i {
                    0 => g_outer(&x[0]),
                    1 => g_mid(&x[0]),
                    _ => g_inner(&x[1]),
                }),
            ),
            _ => unreachable!("toy plants have 2 or 3 blocks"),
        };
        BlockModel { f, g, g_inv: g.map(|g| inv(&g)) }
    }

    struct Plant<const B: usize> {
        /// Unknown part Δ_i(x), not in the model.
        delta: DeltaFn<B>,
        /// Symmetric input saturation.
        u_max: f64,
    }

    impl<const B: usize> Plant<B> {
        fn nominal() -> Self {
            Self { delta: Box::new(|_| [V2::zeros(); B]), u_max: f64::INFINITY }
        }
        fn deriv(&self, x: &[V2; B], u: &V2) -> [V2; B] {
            let m = model(x);
            let d = (self.delta)(x);
            std::array::from_fn(|i| {
                let next = if i + 1 < B { x[i + 1] } else { *u };
                m.f[i] + m.g[i] * next + d[i]
            })
        }
        fn saturate(&self, u: &V2) -> V2 {
            u.map(|v| v.clamp(-self.u_max, self.u_max))
        }
        fn rk4(&self, x: &mut [V2; B], u: &V2, h: f64) {
            let add = |x: &[V2; B], k: &[V2; B], s: f64| -> [V2; B] { std::array::from_fn(|i| x[i] + k[i] * s) };
            let k1 = self.deriv(x, u);
            let k2 = self.deriv(&add(x, &k1, 0.5 * h), u);
            let k3 = self.deriv(&add(x, &k2, 0.5 * h), u);
            let k4 = self.deriv(&add(x, &k3, h), u);
            for i in 0..B {
                x[i] += (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) * (h / 6.0);
            }
        }
    }

    fn reference(t: f64) -> (V2, V2) {
        (
            V2::new(0.5 * (0.5 * t).sin(), 0.3 * (0.8 * t + 1.0).sin()),
            V2::new(0.25 * (0.5 * t).cos(), 0.24 * (0.8 * t + 1.0).cos()),
        )
    }

    fn block<const I: usize, const L: usize>(
        k: f64,
        rbf: Rbf<I, L>,
        gain: f64,
        sigma: f64,
        omega: f64,
    ) -> BlockConfig<2, I, L> {
        BlockConfig {
            k: V2::repeat(k),
            rbf,
            adaptation: AdaptationConfig { gain: SVector::repeat(gain), sigma, w_max: 100.0 },
            filter: CommandFilterConfig::unlimited(omega, 0.8),
        }
    }

    fn config<const B: usize, const I: usize, const L: usize>(
        blocks: [BlockConfig<2, I, L>; B],
    ) -> CfbsConfig<B, 2, I, L> {
        CfbsConfig { blocks, update_law: UpdateLaw::Compensated, wrap_mask: [false; 2], saturation_compensation: false }
    }

    /// Closed loop: controller every `dt`, plant RK4 with `sub` sub-steps, ZOH control.
    /// `observe(t, controller, true state, reference)` runs after every controller step.
    #[allow(clippy::too_many_arguments)]
    fn simulate<const B: usize, const I: usize, const L: usize>(
        ctrl: &mut Cfbs<B, 2, I, L>,
        plant: &Plant<B>,
        mut x: [V2; B],
        nn: impl Fn(&[V2; B], &V2) -> [SVector<f64, I>; B],
        t_end: f64,
        dt: f64,
        sub: usize,
        mut observe: impl FnMut(f64, &Cfbs<B, 2, I, L>, &[V2; B], &V2),
    ) {
        let steps = (t_end / dt).round() as usize;
        let mut u_applied = V2::zeros();
        for k in 0..=steps {
            let t = k as f64 * dt;
            let (yc, yc_dot) = reference(t);
            let input = CfbsInput { x, yc, yc_dot, nn_input: nn(&x, &(x[0] - yc)), u_applied };
            let u = ctrl.step(dt, &model(&x), &input).expect("finite closed loop");
            observe(t, ctrl, &x, &yc);
            u_applied = plant.saturate(&u);
            for _ in 0..sub {
                plant.rk4(&mut x, &u_applied, dt / sub as f64);
            }
        }
    }

    fn own_state<const B: usize>(x: &[V2; B], _e: &V2) -> [V2; B] {
        *x
    }

    /// RMS and max of |x_1 − y_c|_∞ over t ≥ t_from.
    fn track_error<const B: usize, const L: usize>(
        ctrl: &mut Cfbs<B, 2, 2, L>,
        plant: &Plant<B>,
        x0: [V2; B],
        t_end: f64,
        t_from: f64,
    ) -> (f64, f64) {
        let (mut sum, mut n, mut max) = (0.0, 0usize, 0.0f64);
        simulate(ctrl, plant, x0, own_state, t_end, 0.005, 10, |t, _, x, yc| {
            if t >= t_from {
                let e = (x[0] - yc).amax();
                sum += e * e;
                n += 1;
                max = max.max(e);
            }
        });
        ((sum / n as f64).sqrt(), max)
    }

    fn paper_rbf() -> Rbf<2, 8> {
        Rbf::paper_diagonal(-0.5, 0.5).expect("valid")
    }

    // ---- tracking ---------------------------------------------------------------------

    #[test]
    fn two_block_tracks_smooth_reference() {
        let cfg = config([block(3.0, paper_rbf(), 0.5, 0.01, 40.0), block(10.0, paper_rbf(), 0.5, 0.01, 40.0)]);
        let mut c = Cfbs::new(cfg).expect("valid");
        let x0 = [V2::new(0.3, -0.2), V2::zeros()];
        let (rms, max) = track_error(&mut c, &Plant::nominal(), x0, 20.0, 10.0);
        // exact model: what remains is the command-filter lag carried by ξ
        assert!(max < 1e-2, "rms {rms:.2e} max {max:.2e}");
    }

    #[test]
    fn three_block_tracks_smooth_reference() {
        let cfg = config([
            block(2.0, paper_rbf(), 0.5, 0.01, 40.0),
            block(6.0, paper_rbf(), 0.5, 0.01, 40.0),
            block(12.0, paper_rbf(), 0.5, 0.01, 60.0),
        ]);
        let mut c = Cfbs::new(cfg).expect("valid");
        let x0 = [V2::new(-0.2, 0.3), V2::zeros(), V2::zeros()];
        let (rms, max) = track_error(&mut c, &Plant::nominal(), x0, 20.0, 10.0);
        assert!(max < 1e-2, "rms {rms:.2e} max {max:.2e}");
    }

    // ---- adaptation --------------------------------------------------------------------

    fn state_rbf() -> Rbf<2, 25> {
        Rbf::grid(V2::repeat(-1.0), V2::repeat(1.0), [5, 5], 0.5)
            .expect("5x5 grid")
            .with_scaling(V2::zeros(), V2::repeat(1.0 / 0.8))
            .expect("finite scaling")
    }

    fn uncertain_plant() -> Plant<2> {
        Plant {
            delta: Box::new(|x: &[V2; 2]| {
                [
                    V2::new(0.3 + 0.3 * (2.0 * x[0][0]).sin(), -0.2 + 0.3 * x[0][1] * x[0][0].cos()),
                    V2::new(0.5 * x[1][0].cos(), 0.3 + 0.2 * x[1][1].sin()),
                ]
            }),
            u_max: f64::INFINITY,
        }
    }

    fn adaptive_config(law: UpdateLaw, gain: f64) -> CfbsConfig<2, 2, 2, 25> {
        let mut cfg = config([block(3.0, state_rbf(), gain, 0.01, 40.0), block(10.0, state_rbf(), gain, 0.01, 40.0)]);
        cfg.update_law = law;
        cfg
    }

    #[test]
    fn adaptation_lowers_steady_error_against_unknown_delta() {
        let x0 = [V2::new(0.3, -0.2), V2::zeros()];
        let plant = uncertain_plant();
        let mut off = Cfbs::new(adaptive_config(UpdateLaw::Compensated, 20.0)).expect("valid");
        off.set_frozen(true);
        let (rms_off, _) = track_error(&mut off, &plant, x0, 40.0, 25.0);
        let mut on = Cfbs::new(adaptive_config(UpdateLaw::Compensated, 20.0)).expect("valid");
        let (rms_on, _) = track_error(&mut on, &plant, x0, 40.0, 25.0);
        assert!(off.status().w_norm[0] == 0.0 && on.status().w_norm[0] > 0.0);
        assert!(rms_on <= 0.7 * rms_off, "adaptation on {rms_on:.3e} vs off {rms_off:.3e}");
    }

    /// The measurement behind the default: at Ξ = 200 I, e = x̃ (paper) degrades badly
    /// while e = z (proof) keeps tracking; at Ξ = 20 I they are within ~10 %.
    #[test]
    fn compensated_law_tolerates_high_adaptation_gain() {
        let x0 = [V2::new(0.3, -0.2), V2::zeros()];
        let plant = uncertain_plant();
        let mut z_law = Cfbs::new(adaptive_config(UpdateLaw::Compensated, 200.0)).expect("valid");
        let (rms_z, _) = track_error(&mut z_law, &plant, x0, 40.0, 25.0);
        let mut x_law = Cfbs::new(adaptive_config(UpdateLaw::TrackingError, 200.0)).expect("valid");
        let (rms_x, _) = track_error(&mut x_law, &plant, x0, 40.0, 25.0);
        assert!(rms_z < 1e-2 && rms_z < 0.2 * rms_x, "e = z: {rms_z:.3e}, e = x̃: {rms_x:.3e}");
    }

    // ---- Lyapunov function (eq. 24) ----------------------------------------------------

    /// Δ_i = W_i*ᵀ ζ_i(x_i) exactly (ε = 0), e = z, no filter limits, ω ≫ k. Continuous-time
    /// theory (eqs. 25–29 with ε = 0, Ξ_i = γI): V̇ ≤ −κV + c with κ = min(2k_i, σγ) and
    /// c = Σ σ/2 ‖W_i*‖², so V must fall while V > c/κ, and V(t) ≤ c/κ + (V₀ − c/κ)e^{−κt}.
    /// The controller is sampled (1 kHz, ZOH) and its filter/compensator are discretised,
    /// so V̇ ≤ −κV + c only holds up to O(dt): we assert a strict decrease at *every* sample
    /// while V > 1.5 c/κ (the margin absorbs the O(dt) terms) and the eq. 31 envelope
    /// (with a 2 % + small absolute slack) over the whole run.
    #[test]
    fn lyapunov_decreases_outside_residual_set() {
        let rbf: Rbf<2, 9> = Rbf::grid(V2::repeat(-1.0), V2::repeat(1.0), [3, 3], 1.0).expect("3x3 grid");
        let w_star: [SMatrix<f64, 9, 2>; 2] =
            std::array::from_fn(|i| SMatrix::from_fn(|j, c| 0.3 * (1.7 * j as f64 + 2.3 * c as f64 + i as f64).sin()));
        let (gamma, sigma, k) = (4.0, 0.5, [3.0, 8.0]);
        let mut cfg = config([block(k[0], rbf, gamma, sigma, 200.0), block(k[1], rbf, gamma, sigma, 200.0)]);
        cfg.blocks[1].filter.zeta = 1.0;
        let mut c = Cfbs::new(cfg).expect("valid");
        let plant = Plant::<2> {
            delta: Box::new(move |x: &[V2; 2]| std::array::from_fn(|i| w_star[i].tr_mul(&rbf.basis(&x[i])))),
            u_max: f64::INFINITY,
        };
        let kappa = (2.0 * k[0]).min(2.0 * k[1]).min(sigma * gamma);
        let cc: f64 = w_star.iter().map(|w| 0.5 * sigma * w.norm_squared()).sum();
        let resid = cc / kappa;
        let (y0, _) = reference(0.0);
        let x0 = [y0 + V2::new(1.0, -0.8), V2::zeros()];
        let mut vs = Vec::new();
        simulate(&mut c, &plant, x0, own_state, 3.0, 0.001, 10, |t, ctrl, _, _| {
            vs.push((t, ctrl.lyapunov(&w_star)));
        });
        let v0 = vs[0].1;
        assert!(v0 > 10.0 * resid, "start well outside: V0 {v0} vs c/κ {resid}");
        let mut checked = 0;
        for w in vs.windows(2) {
            let ((_, va), (t, vb)) = (w[0], w[1]);
            if va > 1.5 * resid {
                assert!(vb < va, "V rose outside the residual set at t={t}: {va} -> {vb}");
                checked += 1;
            }
            let bound = resid + (v0 - resid) * (-kappa * t).exp();
            assert!(vb <= 1.02 * bound + 1e-3, "eq. 31 envelope broken at t={t}: {vb} > {bound}");
        }
        assert!(checked > 100, "the decrease check should cover the transient ({checked} samples)");
        let v_end = vs.last().expect("samples").1;
        assert!(v_end < 1.5 * resid, "V should enter the residual set: {v_end} vs {resid}");
    }

    // ---- guard, saturation, wrap, setters ---------------------------------------------

    fn small_controller() -> Cfbs<2, 2, 2, 8> {
        Cfbs::new(config([block(3.0, paper_rbf(), 5.0, 0.01, 40.0), block(10.0, paper_rbf(), 5.0, 0.01, 40.0)]))
            .expect("valid")
    }

    fn input_at(x: [V2; 2], t: f64) -> CfbsInput<2, 2, 2> {
        let (yc, yc_dot) = reference(t);
        CfbsInput { x, yc, yc_dot, nn_input: [x[0] - yc, x[1]], u_applied: V2::zeros() }
    }

    #[test]
    fn non_finite_model_trips_guard_and_recovers() {
        let mut c = small_controller();
        let x = [V2::new(0.2, 0.1), V2::new(0.05, -0.02)];
        for k in 0..50 {
            c.step(0.005, &model(&x), &input_at(x, k as f64 * 0.005)).expect("finite");
        }
        assert!(c.status().w_norm[0] > 0.0 && c.status().xi[0].norm() > 0.0);
        let kept = c.clone();
        let mut bad = model(&x);
        bad.f[0][1] = f64::NAN;
        let err = c.step(0.005, &bad, &input_at(x, 0.25)).expect_err("NaN must trip the guard");
        assert!(matches!(err, StepError::NonFinite { block: 0, .. }), "{err}");
        assert_eq!(c.fault_count(), 1);
        assert!(!c.is_initialized());
        assert_eq!(*c.weights(0), *kept.weights(0), "the weights learnt so far are kept");
        assert!(c.weights(0).norm() > 0.0);
        assert_eq!(*c.status(), CfbsStatus::default());
        let u = c.step(0.005, &model(&x), &input_at(x, 0.255)).expect("recovers");
        assert!(u.iter().all(|v| v.is_finite()));
        assert_eq!(c.status().xi[0], V2::zeros(), "fresh start: ξ = 0");
        assert_eq!(c.status().xc[1], c.status().alpha[0], "fresh start: x_2c = α_1");
        // bad dt is refused without touching the state
        let before = *c.status();
        assert!(matches!(c.step(-1.0, &model(&x), &input_at(x, 0.26)), Err(StepError::InvalidDt { .. })));
        assert_eq!(*c.status(), before);
    }

    #[test]
    fn saturation_compensation_keeps_z_small_while_saturated() {
        let run = |sat_comp: bool| {
            let mut cfg = config([block(3.0, paper_rbf(), 0.5, 0.01, 40.0), block(10.0, paper_rbf(), 0.5, 0.01, 40.0)]);
            cfg.saturation_compensation = sat_comp;
            let mut c = Cfbs::new(cfg).expect("valid");
            let plant = Plant::<2> { delta: Box::new(|_| [V2::zeros(); 2]), u_max: 0.6 };
            let (mut z_max, mut xi_max, mut late) = (0.0f64, 0.0f64, 0.0f64);
            // starts 0.8 rad off: the control saturates for a while
            simulate(
                &mut c,
                &plant,
                [V2::new(0.8, -0.8), V2::zeros()],
                own_state,
                15.0,
                0.005,
                10,
                |t, ctrl, x, yc| {
                    if t >= 0.25 {
                        // after the first-step transient (z_2(0) = x_2 − α_1(0) in both runs)
                        z_max = z_max.max(ctrl.status().z[1].amax());
                    }
                    xi_max = xi_max.max(ctrl.status().xi[1].amax());
                    if t > 10.0 {
                        late = late.max((x[0] - yc).amax());
                    }
                },
            );
            (z_max, xi_max, late)
        };
        let (z_on, xi_on, late_on) = run(true);
        let (z_off, xi_off, late_off) = run(false);
        assert_eq!(xi_off, 0.0, "ξ_B ≡ 0 without saturation compensation");
        assert!(xi_on > 0.1, "ξ_B should absorb the saturation deficit ({xi_on})");
        assert!(z_on < 0.5 * z_off, "z_2 with compensation {z_on:.3} vs without {z_off:.3}");
        assert!(
            late_on < 2e-2 && late_on < 0.5 * late_off,
            "late tracking error with compensation {late_on:.2e} vs without {late_off:.2e}"
        );
    }

    #[test]
    fn the_first_non_finite_field_is_named_with_its_block() {
        let mut s = CfbsStatus::<2, 2>::default();
        assert_eq!(first_non_finite(&s), None);
        s.z[1][0] = f64::NAN;
        assert_eq!(first_non_finite(&s), Some(("compensated error", 1)));
        s.w_norm[1] = f64::INFINITY;
        assert_eq!(first_non_finite(&s), Some(("weights", 1)), "checked before the errors");
        s.xc_dot[0][1] = f64::NEG_INFINITY;
        assert_eq!(first_non_finite(&s), Some(("command", 0)), "block 0 first");
        // large but finite values are not a fault (x·0 cannot overflow)
        let mut big = CfbsStatus::<2, 2>::default();
        big.alpha[0] = SVector::repeat(f64::MAX);
        big.alpha[1] = SVector::repeat(f64::MAX);
        assert_eq!(first_non_finite(&big), None);
    }

    #[test]
    fn wraps_angle_errors() {
        use std::f64::consts::PI;
        assert_eq!(wrap_pi(PI), PI);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-15);
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        // the fast path is rem_euclid's result bit for bit, at and around its edges too
        let by_rem = |a: f64| {
            let r = a.rem_euclid(std::f64::consts::TAU);
            if r > PI {
                r - std::f64::consts::TAU
            } else {
                r
            }
        };
        let edges = [0.0, -0.0, 1e-300, -1e-300, PI, -PI, std::f64::consts::TAU, -std::f64::consts::TAU];
        let near = edges.iter().flat_map(|&e: &f64| [e, e.next_up(), e.next_down()]);
        for a in near.chain((-4000..4000).map(|i| i as f64 * 0.003_7)) {
            assert_eq!(wrap_pi(a).to_bits(), by_rem(a).to_bits(), "{a:e}");
        }
        assert!(wrap_pi(f64::NAN).is_nan());
        let mut c = small_controller();
        c.set_wrap_mask([false, true]);
        let x = [V2::new(0.0, PI - 0.01), V2::zeros()];
        let mut input = input_at(x, 0.0);
        input.yc = V2::new(0.0, -PI + 0.01);
        c.step(0.005, &model(&x), &input).expect("finite");
        assert!((c.status().x_tilde[0][1] + 0.02).abs() < 1e-12, "{}", c.status().x_tilde[0]);
    }

    #[test]
    fn setters_keep_state_and_refuse_bad_values() {
        let mut c = small_controller();
        let x = [V2::new(0.2, 0.1), V2::new(0.05, -0.02)];
        for k in 0..20 {
            c.step(0.005, &model(&x), &input_at(x, k as f64 * 0.005)).expect("finite");
        }
        let w = *c.weights(0);
        c.set_k(0, V2::new(4.0, 5.0)).expect("valid");
        c.set_xi_gain(1, SVector::repeat(0.1)).expect("valid");
        c.set_sigma(0, 0.2).expect("valid");
        c.set_w_max(0, 50.0).expect("valid");
        c.set_filter(1, 30.0, 0.9).expect("valid");
        c.set_update_law(UpdateLaw::TrackingError);
        assert_eq!(*c.weights(0), w);
        assert!(c.is_initialized());
        assert!(c.set_k(0, V2::new(-1.0, 1.0)).is_err());
        assert!(c.set_sigma(0, f64::NAN).is_err());
        assert!(c.set_filter(1, 0.0, 0.9).is_err());
        assert_eq!(*c.k(0), V2::new(4.0, 5.0));
        assert_eq!(c.adaptation(0).config().sigma, 0.2);
        assert_eq!(c.update_law(), UpdateLaw::TrackingError);
        c.set_frozen(true);
        c.step(0.005, &model(&x), &input_at(x, 0.1)).expect("finite");
        assert_eq!(*c.weights(0), w, "frozen: no update");
    }
}
