//! A campaign's plots: `rms_cdf.png`, the distribution of each channel's RMS per controller (an
//! empirical CDF, RMS on a log₁₀ axis), and `rms_vs_<key>.png`, each channel's RMS against the
//! varied value that influences the first controller's RMS most (largest |Spearman ρ| over the
//! three channels).

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;

use super::summary::{RecordMetrics, RunRecord};
use crate::scenario::report::{draw_figure, Figure, Line, Panel, ReportError, Stroke, BLUE_C, GREY_C, ORANGE_C, RED_C};

const COLORS: [RGBColor; 7] =
    [BLUE_C, RED_C, ORANGE_C, GREY_C, RGBColor(44, 160, 44), RGBColor(148, 103, 189), RGBColor(140, 86, 75)];
const CHANNELS: [&str; 3] = ["α", "β", "μ"];

fn channel(m: &RecordMetrics, i: usize) -> f64 {
    [m.rms_deg.alpha, m.rms_deg.beta, m.rms_deg.mu][i]
}

/// Ranks (average ranks for ties).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        for k in i..=j {
            r[idx[k]] = (i + j) as f64 / 2.0;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation (NaN when either side is constant).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let (rx, ry) = (ranks(x), ranks(y));
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    sxy / (sxx * syy).sqrt()
}

/// The varied key (not `noise_seed`) with the largest |Spearman ρ| against `controller`'s RMS.
pub fn most_influential(records: &[RunRecord], controller: &str) -> Option<String> {
    let mine: Vec<&RunRecord> = records.iter().filter(|r| r.controller == controller && r.metrics.is_some()).collect();
    let keys: Vec<&String> = mine.first()?.values.keys().filter(|k| *k != "noise_seed").collect();
    let mut best: Option<(f64, String)> = None;
    for key in keys {
        let x: Vec<f64> = mine.iter().map(|r| r.values.get(key).copied().unwrap_or(f64::NAN)).collect();
        for i in 0..3 {
            let y: Vec<f64> = mine.iter().filter_map(|r| r.metrics.as_ref()).map(|m| channel(m, i)).collect();
            let rho = spearman(&x, &y).abs();
            if rho.is_finite() && best.as_ref().is_none_or(|(b, _)| rho > *b) {
                best = Some((rho, key.clone()));
            }
        }
    }
    best.map(|b| b.1)
}

/// Writes the plots into `dir`; returns their paths.
pub fn write(dir: &Path, controllers: &[String], records: &[RunRecord]) -> Result<Vec<PathBuf>, ReportError> {
    let color = |i: usize| COLORS[i % COLORS.len()];
    let panels = (0..3)
        .map(|ch| Panel {
            caption: format!("RMS {} over the runs", CHANNELS[ch]),
            x_desc: format!("log₁₀ RMS {} (deg)", CHANNELS[ch]),
            y_desc: "fraction of runs".into(),
            lines: controllers
                .iter()
                .enumerate()
                .map(|(ci, name)| {
                    let mut v: Vec<f64> = records
                        .iter()
                        .filter(|r| &r.controller == name)
                        .filter_map(|r| r.metrics.as_ref())
                        .map(|m| channel(m, ch).max(1e-6).log10())
                        .collect();
                    v.sort_by(f64::total_cmp);
                    let n = v.len() as f64;
                    let mut pts = Vec::with_capacity(2 * v.len());
                    for (i, x) in v.iter().enumerate() {
                        pts.push((*x, i as f64 / n));
                        pts.push((*x, (i + 1) as f64 / n));
                    }
                    Line::new(name.clone(), color(ci), Stroke::Solid, 2, pts)
                })
                .collect(),
        })
        .collect();
    let mut written = vec![draw_figure(
        &Figure {
            file: "rms_cdf.png".into(),
            title: "RMS tracking error per controller".into(),
            size: (1200, 1100),
            grid: (3, 1),
            panels,
        },
        dir,
    )?];
    let Some(first) = controllers.first() else { return Ok(written) };
    if let Some(key) = most_influential(records, first) {
        let panels = (0..3)
            .map(|ch| Panel {
                caption: format!("RMS {} against {key}", CHANNELS[ch]),
                x_desc: key.clone(),
                y_desc: format!("log₁₀ RMS {} (deg)", CHANNELS[ch]),
                lines: controllers
                    .iter()
                    .enumerate()
                    .map(|(ci, name)| {
                        let pts = records
                            .iter()
                            .filter(|r| &r.controller == name)
                            .filter_map(|r| {
                                Some((*r.values.get(&key)?, channel(r.metrics.as_ref()?, ch).max(1e-6).log10()))
                            })
                            .collect();
                        Line::new(name.clone(), color(ci), Stroke::Points, 3, pts)
                    })
                    .collect(),
            })
            .collect();
        written.push(draw_figure(
            &Figure {
                file: format!("rms_vs_{key}.png"),
                title: format!("RMS against the most influential varied value, {key}"),
                size: (1200, 1100),
                grid: (3, 1),
                panels,
            },
            dir,
        )?);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spearman_sees_monotone_relations_and_ties() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert!((spearman(&x, &[10.0, 20.0, 30.0, 1000.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&x, &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert!(spearman(&x, &[1.0, 1.0, 1.0, 1.0]).is_nan());
        assert_eq!(ranks(&[3.0, 1.0, 3.0]), vec![1.5, 0.0, 1.5]);
    }
}
