//! Look-up tables on uniform breakpoints with the book's interpolation rule.
//!
//! Stevens & Lewis' Fortran (and every table of the airframe file) interpolates
//! piecewise-linearly on uniform breakpoints, bilinearly in two dimensions, and
//! extends the end interval outside the grid (linear extrapolation, no clamping).
//! The index rule, literally: `s = (x - x0) / step`, `k = trunc(s)` clamped so that
//! both neighbours exist, `d = s - k`, neighbour `l = k + sign(d)`, and
//! `value = T[k] + |d| (T[l] - T[k])`.

/// A uniform breakpoint vector: `x0, x0 + step, ..., x0 + (len - 1) step`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// First breakpoint.
    pub x0: f64,
    /// Spacing between breakpoints (> 0).
    pub step: f64,
    /// Number of breakpoints (≥ 2).
    pub len: usize,
}

/// Where a query falls on an [`Axis`]: the base index `k`, the neighbour `l` and the
/// weight `|d|` of the neighbour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bracket {
    /// Base breakpoint index.
    pub k: usize,
    /// Neighbour index, `k ± 1`.
    pub l: usize,
    /// Weight of the neighbour, `|s - k|` (above 1 when extrapolating).
    pub w: f64,
}

impl Axis {
    /// The same breakpoints, bit for bit (cheaper than `==` on the floats, and never true
    /// for two axes that could bracket a query differently).
    #[inline(always)]
    pub fn identical(&self, other: &Axis) -> bool {
        (self.x0.to_bits() == other.x0.to_bits())
            & (self.step.to_bits() == other.step.to_bits())
            & (self.len == other.len)
    }

    /// Breakpoint `i`.
    pub fn at(&self, i: usize) -> f64 {
        self.x0 + self.step * i as f64
    }

    /// The book's index rule for the query `x`.
    #[inline]
    pub fn bracket(&self, x: f64) -> Bracket {
        let s = (x - self.x0) / self.step;
        if self.len == 2 {
            return Bracket { k: 0, l: 1, w: s };
        }
        // trunc toward zero, then keep k in the interior so that k ± 1 exist. The saturating
        // cast truncates toward zero exactly like `f64::trunc` for every finite `s` (and maps
        // ±∞ to the ends), without the software `trunc` call of the baseline x86-64 target;
        // the clamp bounds are whole numbers, so `k` is the same value either way.
        let hi = (self.len - 2) as i64;
        let k = ((s as i64).clamp(1, hi)) as f64;
        let d = s - k;
        let k = k as usize;
        let l = if d >= 0.0 { k + 1 } else { k - 1 };
        if d.abs() == 1.0 {
            // On the end breakpoint: the same value, without round-off.
            return Bracket { k: l, l: k, w: 0.0 };
        }
        Bracket { k, l, w: d.abs() }
    }
}

/// A query bracketed once, reused by every table on an equal axis (a table on another axis
/// brackets the query for itself): bit-identical to evaluating each table on its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Query {
    axis: Axis,
    x: f64,
    bracket: Bracket,
    /// Every table it is used on is known to have an identical axis (no check per table).
    shared: bool,
}

impl Query {
    /// `x` bracketed on `axis`.
    #[inline(always)]
    pub fn new(axis: &Axis, x: f64) -> Self {
        Query { axis: *axis, x, bracket: axis.bracket(x), shared: false }
    }

    /// `x` bracketed on `axis`, for tables whose axes are known to be identical to `axis`
    /// (checked once, e.g. by [`crate::airframe::Airframe::shared_axes`]); with `shared`
    /// false this is [`Query::new`].
    #[inline(always)]
    pub fn with_shared(axis: &Axis, x: f64, shared: bool) -> Self {
        Query { axis: *axis, x, bracket: axis.bracket(x), shared }
    }

    /// The query's bracket on `axis`.
    #[inline(always)]
    pub fn on(&self, axis: &Axis) -> Bracket {
        if self.shared || axis.identical(&self.axis) {
            self.bracket
        } else {
            axis.bracket(self.x)
        }
    }
}

/// A one-dimensional table `T(x)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1 {
    /// The breakpoints.
    pub axis: Axis,
    /// One value per breakpoint.
    pub values: Vec<f64>,
}

impl Table1 {
    /// Interpolated (or end-interval extrapolated) value at `x`.
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        self.eval_at(&self.axis.bracket(x))
    }

    /// The value at a [`Query`]: [`Table1::eval`] at its `x`, bit for bit.
    #[inline(always)]
    pub fn eval_q(&self, q: &Query) -> f64 {
        self.eval_at(&q.on(&self.axis))
    }

    /// The value at a query already bracketed on this table's axis (`self.axis.bracket(x)`,
    /// or the bracket of an equal axis): bit-identical to [`Table1::eval`] at that `x`.
    #[inline]
    pub fn eval_at(&self, b: &Bracket) -> f64 {
        let t = self.values[b.k];
        t + b.w * (self.values[b.l] - t)
    }
}

/// A two-dimensional table `T(row, col)`, stored row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Table2 {
    /// Breakpoints of the first index.
    pub rows: Axis,
    /// Breakpoints of the second index.
    pub cols: Axis,
    /// `rows.len * cols.len` values, row-major.
    pub values: Vec<f64>,
}

impl Table2 {
    #[inline]
    fn get(&self, r: usize, c: usize) -> f64 {
        self.values[r * self.cols.len + c]
    }

    /// Bilinear value at (`row`, `col`), the book's way: interpolate along the
    /// rows at both column neighbours, then along the columns.
    #[inline]
    pub fn eval(&self, row: f64, col: f64) -> f64 {
        self.eval_at(&self.rows.bracket(row), &self.cols.bracket(col))
    }

    /// The value at two [`Query`]s: [`Table2::eval`] at their `x`, bit for bit.
    #[inline(always)]
    pub fn eval_q(&self, row: &Query, col: &Query) -> f64 {
        self.eval_at(&row.on(&self.rows), &col.on(&self.cols))
    }

    /// The value at queries already bracketed on this table's axes: bit-identical to
    /// [`Table2::eval`] at the same (`row`, `col`).
    #[inline]
    pub fn eval_at(&self, r: &Bracket, c: &Bracket) -> f64 {
        let t = self.get(r.k, c.k);
        let u = self.get(r.k, c.l);
        let v = t + r.w * (self.get(r.l, c.k) - t);
        let w = u + r.w * (self.get(r.l, c.l) - u);
        v + (w - v) * c.w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn alpha() -> Axis {
        Axis { x0: -10.0, step: 5.0, len: 12 }
    }

    #[test]
    fn one_d_returns_the_table_at_breakpoints_and_extrapolates_linearly() {
        let values: Vec<f64> = (0..12).map(|i| ((i * i) as f64).sin()).collect();
        let t = Table1 { axis: alpha(), values: values.clone() };
        for (i, v) in values.iter().enumerate() {
            assert_eq!(t.eval(t.axis.at(i)), *v, "breakpoint {i}");
        }
        // midpoint
        let mid = t.eval(-7.5);
        assert!((mid - 0.5 * (values[0] + values[1])).abs() < 1e-15);
        // below the grid: the first interval extended
        let below = t.eval(-12.0);
        let slope = (values[1] - values[0]) / 5.0;
        assert!((below - (values[0] - 2.0 * slope)).abs() < 1e-14);
        // above the grid: the last interval extended
        let above = t.eval(47.0);
        let slope = (values[11] - values[10]) / 5.0;
        assert!((above - (values[11] + 2.0 * slope)).abs() < 1e-14);
    }

    #[test]
    fn two_d_is_bilinear_and_exact_at_breakpoints() {
        let rows = Axis { x0: -24.0, step: 12.0, len: 5 };
        let values: Vec<f64> = (0..60).map(|i| (i as f64 * 0.37).cos()).collect();
        let t = Table2 { rows, cols: alpha(), values: values.clone() };
        for r in 0..5 {
            for c in 0..12 {
                assert_eq!(t.eval(rows.at(r), alpha().at(c)), values[r * 12 + c]);
            }
        }
        // a bilinear function is reproduced everywhere, extrapolation included
        let f = |r: f64, c: f64| 0.3 + 0.01 * r - 0.02 * c + 0.001 * r * c;
        let mut vals = vec![];
        for r in 0..5 {
            for c in 0..12 {
                vals.push(f(rows.at(r), alpha().at(c)));
            }
        }
        let t = Table2 { rows, cols: alpha(), values: vals };
        for &(r, c) in &[(3.3, 7.7), (-30.0, -13.0), (25.0, 50.0), (0.0, 0.1)] {
            assert!((t.eval(r, c) - f(r, c)).abs() < 1e-12, "({r}, {c})");
        }
    }
}
