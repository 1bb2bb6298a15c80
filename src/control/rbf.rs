//! Gaussian radial-basis-function (RBF) layer, paper eq. 4.
//!
//! ζ_j(x) = exp(−‖x_n − c_j‖² / b_j²), j = 1..L, where x_n = (x − offset) ⊙ scale is the
//! (optionally) normalised input. The network output Ŵᵀζ(x) lives in
//! [`Adaptation`](super::adaptation::Adaptation); this type is the fixed basis only.
//!
//! Centres and widths are expressed in the *normalised* input space (the space after
//! `offset` and `scale` are applied). With the default identity scaling, that is the raw
//! input's space (for the paper: tracking errors in rad or rad/s).

use nalgebra::{SMatrix, SVector};

use super::ConfigError;

/// A Gaussian RBF basis with `I` inputs and `L` nodes.
///
/// Evaluating [`Rbf::basis`] is allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rbf<const I: usize, const L: usize> {
    /// Centres c_j, column j is node j, in normalised input units.
    centres: SMatrix<f64, I, L>,
    /// Widths b_j (> 0), in normalised input units.
    widths: SVector<f64, L>,
    /// Cached 1 / b_j².
    inv_b2: SVector<f64, L>,
    /// Input offset subtracted before scaling (raw input units).
    offset: SVector<f64, I>,
    /// Per-input scale applied after the offset (normalised units per raw unit).
    scale: SVector<f64, I>,
}

impl<const I: usize, const L: usize> Rbf<I, L> {
    /// Builds a basis from explicit centres (column j = c_j) and widths b_j.
    ///
    /// # Errors
    /// [`ConfigError::EmptyNetwork`] if `I` or `L` is zero, [`ConfigError::NonFinite`] for
    /// a non-finite centre, [`ConfigError::NonPositiveWidth`] for a width that is not a
    /// finite number > 0.
    pub fn new(centres: SMatrix<f64, I, L>, widths: SVector<f64, L>) -> Result<Self, ConfigError> {
        if I == 0 || L == 0 {
            return Err(ConfigError::EmptyNetwork);
        }
        if !centres.iter().all(|c| c.is_finite()) {
            return Err(ConfigError::NonFinite { what: "RBF centre" });
        }
        for (index, &b) in widths.iter().enumerate() {
            if !(b.is_finite() && b > 0.0) {
                return Err(ConfigError::NonPositiveWidth { index, value: b });
            }
        }
        Ok(Self {
            centres,
            widths,
            inv_b2: widths.map(|b| 1.0 / (b * b)),
            offset: SVector::zeros(),
            scale: SVector::repeat(1.0),
        })
    }

    /// The paper's layout: `L` centres evenly spaced on the diagonal of the hypercube
    /// (lo, hi)^I, endpoints included (node j has every coordinate equal to
    /// lo + j (hi − lo)/(L − 1); a single node sits at the midpoint), all widths 1.
    ///
    /// The paper: 8 nodes "evenly spaced in (−0.5, 0.5)", widths 1 → `paper_diagonal(-0.5, 0.5)`.
    ///
    /// # Errors
    /// As [`Rbf::new`]; also [`ConfigError::NonFinite`] if `lo` or `hi` is not finite.
    pub fn paper_diagonal(lo: f64, hi: f64) -> Result<Self, ConfigError> {
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(ConfigError::NonFinite { what: "RBF centre range" });
        }
        let mut centres = SMatrix::<f64, I, L>::zeros();
        for j in 0..L {
            let c = if L == 1 { 0.5 * (lo + hi) } else { lo + (hi - lo) * (j as f64) / ((L - 1) as f64) };
            centres.column_mut(j).fill(c);
        }
        Self::new(centres, SVector::repeat(1.0))
    }

    /// A tensor-product grid: `per_axis[k]` nodes evenly spaced on [lo_k, hi_k] along
    /// input k (endpoints included; one node sits at the midpoint), all widths `width`.
    /// Node ordering: input 0 varies fastest.
    ///
    /// # Errors
    /// [`ConfigError::GridSize`] if Π per_axis ≠ L; otherwise as [`Rbf::new`].
    pub fn grid(
        lo: SVector<f64, I>,
        hi: SVector<f64, I>,
        per_axis: [usize; I],
        width: f64,
    ) -> Result<Self, ConfigError> {
        let product: usize = per_axis.iter().product();
        if product != L || per_axis.contains(&0) {
            return Err(ConfigError::GridSize { product, nodes: L });
        }
        if !(lo.iter().all(|v| v.is_finite()) && hi.iter().all(|v| v.is_finite())) {
            return Err(ConfigError::NonFinite { what: "RBF grid range" });
        }
        let mut centres = SMatrix::<f64, I, L>::zeros();
        for j in 0..L {
            let mut rem = j;
            for k in 0..I {
                let n = per_axis[k];
                let idx = rem % n;
                rem /= n;
                centres[(k, j)] = if n == 1 {
                    0.5 * (lo[k] + hi[k])
                } else {
                    lo[k] + (hi[k] - lo[k]) * (idx as f64) / ((n - 1) as f64)
                };
            }
        }
        Self::new(centres, SVector::repeat(width))
    }

    /// Sets the input normalisation x_n = (x − offset) ⊙ scale (builder style).
    ///
    /// # Errors
    /// [`ConfigError::NonFinite`] if any entry is non-finite or a scale is zero.
    pub fn with_scaling(mut self, offset: SVector<f64, I>, scale: SVector<f64, I>) -> Result<Self, ConfigError> {
        if !offset.iter().all(|v| v.is_finite()) {
            return Err(ConfigError::NonFinite { what: "RBF input offset" });
        }
        if !scale.iter().all(|v| v.is_finite() && *v != 0.0) {
            return Err(ConfigError::NonFinite { what: "RBF input scale" });
        }
        self.offset = offset;
        self.scale = scale;
        Ok(self)
    }

    /// The centres (column j = c_j), normalised input units.
    pub fn centres(&self) -> &SMatrix<f64, I, L> {
        &self.centres
    }

    /// The widths b_j, normalised input units.
    pub fn widths(&self) -> &SVector<f64, L> {
        &self.widths
    }

    /// The input offset (raw input units).
    pub fn offset(&self) -> &SVector<f64, I> {
        &self.offset
    }

    /// The per-input scale.
    pub fn scale(&self) -> &SVector<f64, I> {
        &self.scale
    }

    /// The normalised input x_n = (x − offset) ⊙ scale.
    pub fn normalise(&self, x: &SVector<f64, I>) -> SVector<f64, I> {
        (x - self.offset).component_mul(&self.scale)
    }

    /// The basis vector ζ(x) ∈ (0, 1]^L for a raw input `x`. NaN in → NaN out.
    pub fn basis(&self, x: &SVector<f64, I>) -> SVector<f64, L> {
        let xn = self.normalise(x);
        SVector::from_fn(|j, _| {
            let d2 = (xn - self.centres.column(j)).norm_squared();
            (-d2 * self.inv_b2[j]).exp()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    #[test]
    fn paper_diagonal_spacing_and_values() {
        let rbf = Rbf::<3, 8>::paper_diagonal(-0.5, 0.5).expect("valid layout");
        assert!((rbf.centres()[(0, 0)] + 0.5).abs() < 1e-15);
        assert!((rbf.centres()[(2, 7)] - 0.5).abs() < 1e-15);
        let step = rbf.centres()[(1, 1)] - rbf.centres()[(1, 0)];
        assert!((step - 1.0 / 7.0).abs() < 1e-15);
        // at a centre the node is exactly 1
        let c3: Vector3<f64> = rbf.centres().column(3).into();
        let z = rbf.basis(&c3);
        assert!((z[3] - 1.0).abs() < 1e-15);
        // ζ_j(0) = exp(-3 c_j²)
        let z0 = rbf.basis(&Vector3::zeros());
        let c = rbf.centres()[(0, 0)];
        assert!((z0[0] - (-3.0 * c * c).exp()).abs() < 1e-15);
        assert!(z0.iter().all(|v| *v > 0.0 && *v <= 1.0));
    }

    #[test]
    fn grid_and_scaling() {
        let rbf = Rbf::<2, 6>::grid(Vector2::new(-1.0, 0.0), Vector2::new(1.0, 2.0), [3, 2], 0.5).expect("3x2 grid");
        assert_eq!(rbf.centres().column(4).as_slice(), &[0.0, 2.0]);
        assert!(Rbf::<2, 5>::grid(Vector2::zeros(), Vector2::repeat(1.0), [3, 2], 1.0).is_err());
        // scaling maps raw x = 10 onto the centre at 0 (offset 10, scale 2)
        let rbf = rbf.with_scaling(Vector2::new(10.0, 10.0), Vector2::new(2.0, 2.0)).expect("finite scaling");
        let z = rbf.basis(&Vector2::new(10.0, 11.0)); // x_n = (0, 2)
        assert!((z[4] - 1.0).abs() < 1e-15);
        let z = rbf.basis(&Vector2::new(10.25, 11.0)); // x_n = (0.5, 2): d² = 0.25, b² = 0.25
        assert!((z[4] - (-1.0f64).exp()).abs() < 1e-15);
    }

    #[test]
    fn rejects_bad_widths() {
        let c = SMatrix::<f64, 1, 2>::zeros();
        assert!(matches!(Rbf::new(c, Vector2::new(1.0, 0.0)), Err(ConfigError::NonPositiveWidth { index: 1, .. })));
        assert!(Rbf::new(c, Vector2::new(-1.0, 1.0)).is_err());
        assert!(Rbf::new(c, Vector2::new(f64::NAN, 1.0)).is_err());
        assert!(Rbf::<1, 2>::paper_diagonal(0.0, f64::INFINITY).is_err());
    }
}
