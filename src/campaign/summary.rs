//! Run records (`runs.jsonl`), the per-controller summary (`summary.json`, `summary.md`) and
//! its statistics.
//!
//! Percentiles are linear interpolations between order statistics (numpy's default): for n
//! sorted values, pₓ sits at rank x·(n − 1). Every figure is computed from the records as read
//! back from `runs.jsonl`, so a single process and a merge of its shards print the same bytes.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize, Serializer};

use crate::scenario::runner::Metrics;

/// [α, β, μ] figures, as in a record.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Channels {
    pub alpha: f64,
    pub beta: f64,
    pub mu: f64,
}

impl From<crate::scenario::runner::Channels> for Channels {
    fn from(c: crate::scenario::runner::Channels) -> Self {
        Channels { alpha: c.alpha, beta: c.beta, mu: c.mu }
    }
}

/// A run's figures as recorded: the `scenario run` metrics (NaN written as null).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordMetrics {
    /// RMS of x1 − yc, deg.
    pub rms_deg: Channels,
    /// RMS of x1 against the fixed reference, deg.
    pub rms_ref_deg: Channels,
    /// Max |x1 − yc|, deg.
    pub max_abs_deg: Channels,
    /// Fraction of steps with a surface at its position or rate limit.
    pub saturation_fraction: f64,
    /// Δ1 NRMSE pooled (null without a network).
    pub delta1_nrmse: Option<f64>,
    /// Δ1 NRMSE per channel.
    pub delta1_nrmse_channels: [Option<f64>; 3],
    /// The flight departed (see `scenario::runner::Metrics::diverged`).
    pub diverged: bool,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl From<&Metrics> for RecordMetrics {
    fn from(m: &Metrics) -> Self {
        let c = m.delta1_nrmse_channels;
        RecordMetrics {
            rms_deg: m.rms_deg.into(),
            rms_ref_deg: m.rms_ref_deg.into(),
            max_abs_deg: m.max_abs_deg.into(),
            saturation_fraction: m.saturation_fraction,
            delta1_nrmse: finite(m.delta1_nrmse),
            delta1_nrmse_channels: [finite(c.alpha), finite(c.beta), finite(c.mu)],
            diverged: m.diverged,
        }
    }
}

/// One line of `runs.jsonl`: run K flown by one controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run index K.
    pub run: usize,
    /// `cfbs` or a baseline's name.
    pub controller: String,
    /// The scenario's name.
    pub scenario: String,
    /// The varied values (and `noise_seed`).
    pub values: BTreeMap<String, f64>,
    /// The figures; null when the run could not start (`error` says why).
    pub metrics: Option<RecordMetrics>,
    /// Why the run could not start (e.g. no trim at the drawn speed and altitude).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Median, p95 and max.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// 50th percentile.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub max: f64,
}

/// The percentile `p` (0..1) of sorted, finite `v` (linear between order statistics).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let r = p * (n - 1) as f64;
            let (i, f) = (r.floor() as usize, r - r.floor());
            if i + 1 < n {
                sorted[i] + f * (sorted[i + 1] - sorted[i])
            } else {
                sorted[n - 1]
            }
        }
    }
}

impl Stats {
    fn of(values: impl Iterator<Item = f64>) -> Option<Self> {
        let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(Stats { median: percentile(&v, 0.5), p95: percentile(&v, 0.95), max: v[v.len() - 1] })
    }
}

/// Stats per channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[allow(missing_docs)]
pub struct ChannelStats {
    pub alpha: Option<Stats>,
    pub beta: Option<Stats>,
    pub mu: Option<Stats>,
}

/// One controller's figures over a campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ControllerSummary {
    /// Runs flown (that started).
    pub runs: usize,
    /// Runs that departed.
    pub diverged: usize,
    /// Runs that could not start.
    pub errors: usize,
    /// RMS tracking error against its own prefiltered command, deg, over every run flown.
    pub rms_deg: ChannelStats,
    /// RMS error against the fixed reference, deg.
    pub rms_ref_deg: ChannelStats,
    /// Saturation fraction.
    pub saturation_fraction: Option<Stats>,
    /// The indices of the runs that departed.
    pub diverged_runs: Vec<usize>,
}

/// A campaign's summary (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Campaign name.
    pub campaign: String,
    /// Distinct runs in the records.
    pub runs: usize,
    /// Per controller, in the campaign's order.
    #[serde(serialize_with = "ordered_map")]
    pub controllers: Vec<(String, ControllerSummary)>,
}

fn ordered_map<S: Serializer>(v: &[(String, ControllerSummary)], s: S) -> Result<S::Ok, S::Error> {
    s.collect_map(v.iter().map(|(k, c)| (k, c)))
}

fn channel_stats<'a>(ms: &[&'a RecordMetrics], f: impl Fn(&'a RecordMetrics) -> &'a Channels) -> ChannelStats {
    ChannelStats {
        alpha: Stats::of(ms.iter().map(|m| f(m).alpha)),
        beta: Stats::of(ms.iter().map(|m| f(m).beta)),
        mu: Stats::of(ms.iter().map(|m| f(m).mu)),
    }
}

impl Summary {
    /// The summary of `records`, controllers in the order of `controllers`.
    pub fn of(campaign: &str, controllers: &[String], records: &[RunRecord]) -> Self {
        let mut runs: Vec<usize> = records.iter().map(|r| r.run).collect();
        runs.sort_unstable();
        runs.dedup();
        let controllers = controllers
            .iter()
            .map(|name| {
                let mine: Vec<&RunRecord> = records.iter().filter(|r| &r.controller == name).collect();
                let ms: Vec<&RecordMetrics> = mine.iter().filter_map(|r| r.metrics.as_ref()).collect();
                let mut diverged_runs: Vec<usize> =
                    mine.iter().filter(|r| r.metrics.as_ref().is_some_and(|m| m.diverged)).map(|r| r.run).collect();
                diverged_runs.sort_unstable();
                let s = ControllerSummary {
                    runs: ms.len(),
                    diverged: diverged_runs.len(),
                    errors: mine.len() - ms.len(),
                    rms_deg: channel_stats(&ms, |m| &m.rms_deg),
                    rms_ref_deg: channel_stats(&ms, |m| &m.rms_ref_deg),
                    saturation_fraction: Stats::of(ms.iter().map(|m| m.saturation_fraction)),
                    diverged_runs,
                };
                (name.clone(), s)
            })
            .collect();
        Summary { campaign: campaign.to_string(), runs: runs.len(), controllers }
    }

    /// The summary as Markdown: one table row per controller, then the departures.
    pub fn markdown(&self, records: &[RunRecord]) -> String {
        use std::fmt::Write;
        let f = |s: &Option<Stats>| {
            s.map_or("—".to_string(), |s| format!("{:.3} / {:.3} / {:.3}", s.median, s.p95, s.max))
        };
        let mut out = format!("# Campaign `{}`: {} runs\n\n", self.campaign, self.runs);
        out.push_str(
            "RMS in degrees as median / p95 / max over the runs flown (diverged runs included, scored \
             up to where they were stopped); `ref` = against the fixed reference.\n\n",
        );
        out.push_str(
            "| controller | runs | diverged | RMS α | RMS β | RMS μ | ref RMS α | ref RMS β | ref RMS μ | saturation |\n",
        );
        out.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
        for (name, c) in &self.controllers {
            let _ = writeln!(
                out,
                "| {name} | {} | {}{} | {} | {} | {} | {} | {} | {} | {} |",
                c.runs,
                c.diverged,
                if c.errors > 0 { format!(" ({} did not start)", c.errors) } else { String::new() },
                f(&c.rms_deg.alpha),
                f(&c.rms_deg.beta),
                f(&c.rms_deg.mu),
                f(&c.rms_ref_deg.alpha),
                f(&c.rms_ref_deg.beta),
                f(&c.rms_ref_deg.mu),
                f(&c.saturation_fraction),
            );
        }
        for (name, c) in &self.controllers {
            if c.diverged_runs.is_empty() {
                continue;
            }
            let _ = writeln!(out, "\n## `{name}` departed in {} runs\n", c.diverged_runs.len());
            out.push_str("| run | scenario | values |\n|---|---|---|\n");
            for k in c.diverged_runs.iter().take(50) {
                if let Some(r) = records.iter().find(|r| r.run == *k && &r.controller == name) {
                    let vals: Vec<String> = r
                        .values
                        .iter()
                        .filter(|(k, _)| *k != "noise_seed")
                        .map(|(k, v)| format!("{k} = {v:.4}"))
                        .collect();
                    let _ = writeln!(out, "| {k} | {} | {} |", r.scenario, vals.join(", "));
                }
            }
            if c.diverged_runs.len() > 50 {
                let _ = writeln!(out, "\n… and {} more (summary.json lists them all).", c.diverged_runs.len() - 50);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_interpolate_between_order_statistics() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 1.0), 5.0);
        assert!((percentile(&v, 0.95) - 4.8).abs() < 1e-12);
        assert_eq!(percentile(&[7.0], 0.95), 7.0);
        assert!(percentile(&[], 0.5).is_nan());
    }
}
