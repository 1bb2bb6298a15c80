//! Pure controller math: no I/O, no clock (every `dt` is an argument, in seconds), no
//! allocation per step, deterministic. Everything is generic over fixed sizes
//! (nalgebra `SVector`/`SMatrix` with const generics) and knows nothing about aircraft.
//!
//! - [`rbf`]: Gaussian RBF basis ζ(x) (paper eq. 4), with optional input normalisation.
//! - [`command_filter`]: Farrell's second-order command filter with magnitude and rate
//!   limits (eqs. 14, 34), exactly discretised.
//! - [`prefilter`]: the reference prefilter giving y_c, ẏ_c (first or second order).
//! - [`compensator`]: the command-filter compensator ξ_i (eq. 11, corrected to g_i ξ_{i+1}),
//!   optionally compensating actuator saturation in the last block.
//! - [`adaptation`]: σ-modified weight update Ŵ̇ = Ξ(ζeᵀ − σŴ) with a Frobenius-norm
//!   projection (eqs. 5, 8, 13, 17).
//! - [`reference`]: what every aircraft controller shares: the envelope and prefilter that
//!   give y_c, ẏ_c from a setpoint, and the airspeed hold.
//! - [`backstepping`]: the n-block command-filtered adaptive backstepping core
//!   [`Cfbs`] (eqs. 7, 12, 16), with a non-finite guard.
//!
//! The aircraft layer supplies f_i, g_i, g_i⁻¹ per step through [`BlockModel`].

pub mod adaptation;
pub mod aircraft;
pub mod backstepping;
pub mod command_filter;
pub mod compensator;
pub mod pid;
pub mod prefilter;
pub mod rbf;
pub mod reference;

pub use adaptation::{Adaptation, AdaptationConfig, UpdateLaw};
pub use backstepping::{wrap_pi, BlockConfig, BlockModel, Cfbs, CfbsConfig, CfbsInput, CfbsStatus, StepError};
pub use command_filter::{CommandFilter, CommandFilterConfig};
pub use compensator::Compensator;
pub use prefilter::{Prefilter, PrefilterKind};
pub use rbf::Rbf;

/// `v` is finite and > 0, else [`ConfigError::NonPositive`] naming `what`: the one check every
/// controller setting with that rule goes through.
pub(crate) fn check_positive(v: f64, what: &'static str) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::NonPositive { what, value: v })
    }
}

/// `v` is finite and ≥ 0, else [`ConfigError::NonPositive`] naming `what`.
pub(crate) fn check_non_negative(v: f64, what: &'static str) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::NonPositive { what, value: v })
    }
}

/// A refused controller setting (construction or setter). Nothing is half-applied.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A setting that must be finite and > 0 (or ≥ 0 for σ; > 0 or ∞ for limits) is not.
    #[error("{what} must be positive and finite, got {value}")]
    NonPositive {
        /// The setting's name.
        what: &'static str,
        /// The refused value.
        value: f64,
    },
    /// A value that must be finite is not.
    #[error("{what} must be finite")]
    NonFinite {
        /// The setting's name.
        what: &'static str,
    },
    /// An RBF width b_j is not finite and > 0.
    #[error("RBF width b[{index}] must be positive and finite, got {value}")]
    NonPositiveWidth {
        /// Node index j.
        index: usize,
        /// The refused width.
        value: f64,
    },
    /// An RBF with zero inputs or zero nodes.
    #[error("an RBF network needs at least one input and one node")]
    EmptyNetwork,
    /// A grid whose node count per axis does not multiply to L.
    #[error("RBF grid has {product} nodes but the network has {nodes}")]
    GridSize {
        /// Product of the per-axis counts.
        product: usize,
        /// The network's L.
        nodes: usize,
    },
    /// A controller with zero blocks or zero channels.
    #[error("the controller needs at least one block of at least one channel")]
    NoBlocks,
}
