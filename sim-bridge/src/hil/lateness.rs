//! Send lateness of the real-time frames: a fixed log-scale histogram (1 % bins from 0.01 µs to
//! about 10 s), so a run of any length costs no memory per frame.

/// Lower edge of the first log bin, µs; anything below counts as zero.
const MIN_US: f64 = 0.01;
/// Ratio between consecutive bin edges.
const RATIO: f64 = 1.01;
/// 1 + ln(1e9) / ln(1.01) ≈ 2084 bins reach 10 s; the last bin takes everything beyond.
const BINS: usize = 2100;

/// Lateness histogram, µs.
#[derive(Debug, Clone)]
pub(crate) struct Lateness {
    bins: Vec<u64>,
    count: u64,
    max_us: f64,
    first_us: f64,
    last_us: f64,
}

impl Lateness {
    pub(crate) fn new() -> Self {
        Lateness { bins: vec![0; BINS], count: 0, max_us: 0.0, first_us: f64::NAN, last_us: f64::NAN }
    }

    fn index(us: f64) -> usize {
        if us.is_nan() || us < MIN_US {
            return 0;
        }
        let i = 1.0 + ((us / MIN_US).ln() / RATIO.ln()).floor();
        (i as usize).min(BINS - 1)
    }

    /// Records one lateness, µs (negative counts as 0).
    pub(crate) fn record(&mut self, us: f64) {
        if self.count == 0 {
            self.first_us = us;
        }
        self.last_us = us;
        let us = us.max(0.0);
        self.bins[Self::index(us)] += 1;
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Frames recorded.
    pub(crate) fn count(&self) -> u64 {
        self.count
    }

    /// How far the schedule slipped over the run: the last frame's lateness less the first's,
    /// µs (the deadlines are absolute, so this is the drift of the frame clock against the
    /// wall clock; NaN when empty).
    pub(crate) fn drift_us(&self) -> f64 {
        self.last_us - self.first_us
    }

    /// Largest lateness, µs (0 when empty).
    pub(crate) fn max_us(&self) -> f64 {
        self.max_us
    }

    /// The `q` quantile (0..1), µs, to within 1 % (the geometric middle of its bin, capped
    /// by the maximum); NaN when empty.
    pub(crate) fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                if i == 0 {
                    return 0.0;
                }
                if i == BINS - 1 {
                    return self.max_us;
                }
                let mid = MIN_US * RATIO.powf(i as f64 - 0.5);
                return mid.min(self.max_us);
            }
        }
        self.max_us
    }
}

#[cfg(test)]
mod tests {
    use super::Lateness;

    #[test]
    fn quantiles_within_a_percent() {
        let mut h = Lateness::new();
        for i in 1..=1000 {
            h.record(f64::from(i));
        }
        let p50 = h.quantile_us(0.5);
        let p99 = h.quantile_us(0.99);
        assert!((p50 - 500.0).abs() <= 5.0, "{p50}");
        assert!((p99 - 990.0).abs() <= 10.0, "{p99}");
        assert_eq!(h.max_us(), 1000.0);
        assert_eq!(h.count(), 1000);
        h.record(-3.0);
        h.record(1e12);
        assert_eq!(h.quantile_us(0.0), 0.0);
        assert_eq!(h.quantile_us(1.0), 1e12);
        assert!(Lateness::new().quantile_us(0.5).is_nan());
    }
}
