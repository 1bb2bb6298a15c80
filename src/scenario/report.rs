//! CSV and PNG reports for a recorded scenario run, after Figs 2–5 of the paper.
//!
//! - [`write_csv`]: one row per [`TraceRow`], angles in deg, rates in deg/s, Δ in rad/s or
//!   rad/s² (the controller's units), column names carrying their units (see [`csv_header`]).
//! - [`write_plots`]: `tracking.png` (Fig 4), `error_delta1.png` (Fig 2),
//!   `delta1_estimate.png` (Fig 3) and `surfaces.png` (Fig 5).
//! - [`write_report`]: both, the CSV named `trace.csv`.
//!
//! # Text without system fonts
//! plotters' default `ttf` feature goes through font-kit, which needs fontconfig and
//! freetype on the machine. This crate enables plotters with `default-features = false` and
//! the pure-Rust `ab_glyph` feature instead, and registers DejaVu Sans, shipped in
//! `assets/fonts/` (licence beside it) and embedded with `include_bytes!`, as the
//! `sans-serif` family. Plots therefore render identically on any machine, with no font
//! installed and nothing loaded at run time. plotters' ab_glyph path places each glyph at the
//! pen position and ignores its bearings, so combining marks (x̃, Δ̂) would land beside their
//! letter: plot text uses precomposed characters only (Greek letters, subscripts).
//!
//! # Empty and non-finite data
//! An empty trace gives a header-only CSV and plots with empty axes captioned "no data";
//! non-finite samples break a plotted line instead of drawing through it, and are written to
//! the CSV as `NaN`, `inf` or `-inf`.

use std::error::Error as StdError;
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::trace::{Trace, TraceRow};

/// Why a report could not be written. Every variant names the file or folder concerned.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Creating the folder or writing the file failed.
    #[error("cannot write {}: {source}", .path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// The plotting backend failed (drawing, PNG encoding or saving, font loading).
    #[error("cannot plot {}: {reason}", .path.display())]
    Plot {
        /// The PNG file.
        path: PathBuf,
        /// The backend's message.
        reason: String,
    },
}

impl ReportError {
    /// The file or folder the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. } | Self::Plot { path, .. } => path,
        }
    }

    fn io(path: &Path) -> impl FnOnce(io::Error) -> Self + '_ {
        move |source| Self::Io { path: path.to_path_buf(), source }
    }
}

/// File name of the CSV written by [`write_report`].
pub const CSV_FILE: &str = "trace.csv";
/// File names of the PNGs written by [`write_plots`], in the order they are returned.
pub const PLOT_FILES: [&str; 4] = ["tracking.png", "error_delta1.png", "delta1_estimate.png", "surfaces.png"];

/// Writes the CSV and the plots into `dir` (created if missing). Returns the paths written:
/// `trace.csv` first, then the PNGs in the order of [`PLOT_FILES`].
pub fn write_report(trace: &Trace, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    fs::create_dir_all(dir).map_err(ReportError::io(dir))?;
    let csv = dir.join(CSV_FILE);
    write_csv(trace, &csv)?;
    let mut written = vec![csv];
    written.extend(write_plots(trace, dir)?);
    Ok(written)
}

// ---------------------------------------------------------------------------------------
// CSV
// ---------------------------------------------------------------------------------------

/// One CSV column: its name (with unit) and how to get its value from a row.
struct Column {
    name: &'static str,
    value: fn(&TraceRow) -> f64,
}

fn flag(b: bool) -> f64 {
    if b {
        1.0
    } else {
        0.0
    }
}

/// The CSV schema. `x2c` (the filtered virtual control) is written as `p_cmd_degps`…,
/// `x̃1` as `x1_tilde_*_deg`, the surfaces after the limits as `*_cmd_deg`.
#[rustfmt::skip]
const COLUMNS: &[Column] = &[
    Column { name: "t_s", value: |r| r.t_s },
    Column { name: "alpha_deg", value: |r| r.x1[0].to_degrees() },
    Column { name: "beta_deg", value: |r| r.x1[1].to_degrees() },
    Column { name: "mu_deg", value: |r| r.x1[2].to_degrees() },
    Column { name: "alpha_cmd_deg", value: |r| r.command[0].to_degrees() },
    Column { name: "beta_cmd_deg", value: |r| r.command[1].to_degrees() },
    Column { name: "mu_cmd_deg", value: |r| r.command[2].to_degrees() },
    Column { name: "alpha_yc_deg", value: |r| r.yc[0].to_degrees() },
    Column { name: "beta_yc_deg", value: |r| r.yc[1].to_degrees() },
    Column { name: "mu_yc_deg", value: |r| r.yc[2].to_degrees() },
    Column { name: "p_degps", value: |r| r.x2[0].to_degrees() },
    Column { name: "q_degps", value: |r| r.x2[1].to_degrees() },
    Column { name: "r_degps", value: |r| r.x2[2].to_degrees() },
    Column { name: "p_cmd_degps", value: |r| r.x2c[0].to_degrees() },
    Column { name: "q_cmd_degps", value: |r| r.x2c[1].to_degrees() },
    Column { name: "r_cmd_degps", value: |r| r.x2c[2].to_degrees() },
    Column { name: "x1_tilde_alpha_deg", value: |r| r.x1_tilde[0].to_degrees() },
    Column { name: "x1_tilde_beta_deg", value: |r| r.x1_tilde[1].to_degrees() },
    Column { name: "x1_tilde_mu_deg", value: |r| r.x1_tilde[2].to_degrees() },
    Column { name: "delta1_alpha_radps", value: |r| r.delta1[0] },
    Column { name: "delta1_beta_radps", value: |r| r.delta1[1] },
    Column { name: "delta1_mu_radps", value: |r| r.delta1[2] },
    Column { name: "delta1_hat_alpha_radps", value: |r| r.delta1_hat[0] },
    Column { name: "delta1_hat_beta_radps", value: |r| r.delta1_hat[1] },
    Column { name: "delta1_hat_mu_radps", value: |r| r.delta1_hat[2] },
    Column { name: "delta2_p_radps2", value: |r| r.delta2[0] },
    Column { name: "delta2_q_radps2", value: |r| r.delta2[1] },
    Column { name: "delta2_r_radps2", value: |r| r.delta2[2] },
    Column { name: "delta2_hat_p_radps2", value: |r| r.delta2_hat[0] },
    Column { name: "delta2_hat_q_radps2", value: |r| r.delta2_hat[1] },
    Column { name: "delta2_hat_r_radps2", value: |r| r.delta2_hat[2] },
    Column { name: "aileron_cmd_deg", value: |r| r.surfaces_cmd[0].to_degrees() },
    Column { name: "elevator_cmd_deg", value: |r| r.surfaces_cmd[1].to_degrees() },
    Column { name: "rudder_cmd_deg", value: |r| r.surfaces_cmd[2].to_degrees() },
    Column { name: "aileron_deg", value: |r| r.surfaces[0].to_degrees() },
    Column { name: "elevator_deg", value: |r| r.surfaces[1].to_degrees() },
    Column { name: "rudder_deg", value: |r| r.surfaces[2].to_degrees() },
    Column { name: "throttle", value: |r| r.throttle },
    Column { name: "airspeed_mps", value: |r| r.airspeed_mps },
    Column { name: "saturated", value: |r| flag(r.saturated) },
    Column { name: "y_ref_alpha_deg", value: |r| r.y_ref[0].to_degrees() },
    Column { name: "y_ref_beta_deg", value: |r| r.y_ref[1].to_degrees() },
    Column { name: "y_ref_mu_deg", value: |r| r.y_ref[2].to_degrees() },
    Column { name: "surface_limited", value: |r| flag(r.surface_limited) },
    Column { name: "theta_ail", value: |r| r.effectiveness[0] },
    Column { name: "theta_ele", value: |r| r.effectiveness[1] },
    Column { name: "theta_rud", value: |r| r.effectiveness[2] },
    Column { name: "aero_scale_est", value: |r| r.aero_scale_estimate },
    Column { name: "gamma_deg", value: |r| r.gamma.to_degrees() },
];

/// The CSV column names, in order.
pub fn csv_header() -> Vec<&'static str> {
    COLUMNS.iter().map(|c| c.name).collect()
}

/// Writes `v` so that it parses back to the same `f64`: plain decimal in the usual range
/// (`{}` is the shortest round-trip form), exponent form for very small or large magnitudes
/// (where `{}` would print hundreds of digits).
fn write_number(w: &mut impl Write, v: f64) -> io::Result<()> {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-5..1e15).contains(&a) {
        write!(w, "{v}")
    } else {
        write!(w, "{v:e}")
    }
}

/// Writes `trace` as CSV to `path`: a header row (see [`csv_header`]), then one row per
/// [`TraceRow`]; `saturated` is 0 or 1. An empty trace gives the header alone.
///
/// Hand-written rather than with the `csv` crate: every field is a number or a fixed ASCII
/// name, so nothing ever needs quoting or escaping, and the one thing that matters, numbers
/// that parse back exactly, is `f64`'s own `Display`/`LowerExp`.
pub fn write_csv(trace: &Trace, path: &Path) -> Result<(), ReportError> {
    let file = File::create(path).map_err(ReportError::io(path))?;
    let mut w = BufWriter::new(file);
    write_csv_to(trace, &mut w).map_err(ReportError::io(path))?;
    w.flush().map_err(ReportError::io(path))
}

fn write_csv_to(trace: &Trace, w: &mut impl Write) -> io::Result<()> {
    writeln!(w, "{}", csv_header().join(","))?;
    for row in &trace.rows {
        for (i, col) in COLUMNS.iter().enumerate() {
            if i > 0 {
                w.write_all(b",")?;
            }
            write_number(w, (col.value)(row))?;
        }
        w.write_all(b"\n")?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Plots
// ---------------------------------------------------------------------------------------

/// DejaVu Sans, shipped in `assets/fonts/` with its licence.
static FONT_TTF: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/fonts/DejaVuSans.ttf"));
/// The family every text style here uses; also plotters' default for labels.
const FONT: &str = "sans-serif";

/// Registers the embedded font once per process.
fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font(FONT, FontStyle::Normal, FONT_TTF)
                .map_err(|_| "the embedded DejaVu Sans font could not be parsed".to_string())
        })
        .clone()
}

pub(crate) const BLUE_C: RGBColor = RGBColor(31, 119, 180);
pub(crate) const RED_C: RGBColor = RGBColor(214, 39, 40);
pub(crate) const ORANGE_C: RGBColor = RGBColor(255, 127, 14);
pub(crate) const GREY_C: RGBColor = RGBColor(120, 120, 120);
const GRID_C: RGBColor = RGBColor(232, 232, 232);

const ANGLES: [&str; 3] = ["α", "β", "μ"];
const ANGLE_NAMES: [&str; 3] = ["angle of attack α", "sideslip angle β", "conical rotation angle μ"];
const SURFACES: [&str; 3] = ["δa", "δe", "δr"];
const SURFACE_NAMES: [&str; 3] = ["aileron δa", "elevator δe", "rudder δr"];

/// How a [`Line`] is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stroke {
    Solid,
    Dashed,
    /// One dot per point (a scatter plot).
    Points,
}

/// One plotted curve.
pub(crate) struct Line {
    label: String,
    color: RGBColor,
    stroke: Stroke,
    width: u32,
    points: Vec<(f64, f64)>,
}

impl Line {
    pub(crate) fn new(
        label: impl Into<String>,
        color: RGBColor,
        stroke: Stroke,
        width: u32,
        points: Vec<(f64, f64)>,
    ) -> Self {
        Self { label: label.into(), color, stroke, width, points }
    }
}

/// One chart of a figure.
pub(crate) struct Panel {
    pub(crate) caption: String,
    pub(crate) x_desc: String,
    pub(crate) y_desc: String,
    pub(crate) lines: Vec<Line>,
}

/// One PNG: a title over a grid of panels, filled row by row.
pub(crate) struct Figure {
    pub(crate) file: String,
    pub(crate) title: String,
    pub(crate) size: (u32, u32),
    pub(crate) grid: (usize, usize),
    pub(crate) panels: Vec<Panel>,
}

/// `(t, f(row))` for every row.
fn series(trace: &Trace, f: impl Fn(&TraceRow) -> f64) -> Vec<(f64, f64)> {
    trace.rows.iter().map(|r| (r.t_s, f(r))).collect()
}

fn title(trace: &Trace, what: &str) -> String {
    if trace.name.is_empty() {
        what.to_string()
    } else {
        format!("{}: {what}", trace.name)
    }
}

/// Writes the four PNGs into `dir` (created if missing) and returns their paths, in the order
/// of [`PLOT_FILES`]. An empty trace gives empty, labelled axes.
pub fn write_plots(trace: &Trace, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    fs::create_dir_all(dir).map_err(ReportError::io(dir))?;
    let figures = [tracking(trace), error_delta1(trace), delta1_estimate(trace), surfaces(trace)];
    figures.iter().map(|fig| draw_figure(fig, dir)).collect()
}

/// Fig 4: α, β, μ against the prefiltered yc and the raw command.
fn tracking(trace: &Trace) -> Figure {
    let panels = (0..3)
        .map(|i| Panel {
            x_desc: "t (s)".into(),
            caption: ANGLE_NAMES[i].to_string(),
            y_desc: format!("{} (deg)", ANGLES[i]),
            lines: vec![
                Line::new("command", GREY_C, Stroke::Solid, 1, series(trace, |r| r.command[i].to_degrees())),
                Line::new("yc (prefiltered)", RED_C, Stroke::Dashed, 2, series(trace, |r| r.yc[i].to_degrees())),
                Line::new(ANGLES[i], BLUE_C, Stroke::Solid, 2, series(trace, |r| r.x1[i].to_degrees())),
            ],
        })
        .collect();
    Figure {
        file: PLOT_FILES[0].into(),
        title: title(trace, "tracking of α, β, μ"),
        size: (1200, 1100),
        grid: (3, 1),
        panels,
    }
}

/// Fig 2: tracking error x̃1 (left column) and the unknown function Δ1 (right), per channel.
fn error_delta1(trace: &Trace) -> Figure {
    let mut panels = Vec::with_capacity(6);
    for (i, angle) in ANGLES.iter().enumerate() {
        panels.push(Panel {
            x_desc: "t (s)".into(),
            caption: format!("tracking error, {} channel", angle),
            y_desc: format!("{} error (deg)", angle),
            lines: vec![Line::new(
                format!("{} error", angle),
                BLUE_C,
                Stroke::Solid,
                2,
                series(trace, |r| r.x1_tilde[i].to_degrees()),
            )],
        });
        panels.push(Panel {
            x_desc: "t (s)".into(),
            caption: format!("unknown function Δ₁, {} channel", angle),
            y_desc: format!("Δ₁ {} (rad/s)", angle),
            lines: vec![Line::new(format!("Δ₁ {}", angle), RED_C, Stroke::Solid, 2, series(trace, |r| r.delta1[i]))],
        });
    }
    Figure {
        file: PLOT_FILES[1].into(),
        title: title(trace, "tracking error and unknown function Δ₁"),
        size: (1600, 1100),
        grid: (3, 2),
        panels,
    }
}

/// Fig 3: the network's estimate Δ̂1 against the true Δ1, per channel.
fn delta1_estimate(trace: &Trace) -> Figure {
    let panels = (0..3)
        .map(|i| Panel {
            x_desc: "t (s)".into(),
            caption: format!("RBF approximation of Δ₁, {} channel", ANGLES[i]),
            y_desc: format!("Δ₁ {} (rad/s)", ANGLES[i]),
            lines: vec![
                Line::new("Δ₁ (true)", BLUE_C, Stroke::Solid, 2, series(trace, |r| r.delta1[i])),
                Line::new("Δ₁ estimate (RBF NN)", ORANGE_C, Stroke::Dashed, 2, series(trace, |r| r.delta1_hat[i])),
            ],
        })
        .collect();
    Figure {
        file: PLOT_FILES[2].into(),
        title: title(trace, "RBF NN approximation of Δ₁"),
        size: (1200, 1100),
        grid: (3, 1),
        panels,
    }
}

/// Fig 5: commanded and actual surface deflections, with the limits dashed.
fn surfaces(trace: &Trace) -> Figure {
    let (t0, t1) = time_span(trace);
    let panels = (0..3)
        .map(|i| {
            let mut lines = vec![
                Line::new("commanded", ORANGE_C, Stroke::Solid, 1, series(trace, |r| r.surfaces_cmd[i].to_degrees())),
                Line::new("actual", BLUE_C, Stroke::Solid, 2, series(trace, |r| r.surfaces[i].to_degrees())),
            ];
            let limit = trace.surface_limit[i].abs().to_degrees();
            if limit.is_finite() && limit > 0.0 && !trace.rows.is_empty() {
                lines.push(Line::new("limit", BLACK, Stroke::Dashed, 1, vec![(t0, limit), (t1, limit)]));
                lines.push(Line::new("", BLACK, Stroke::Dashed, 1, vec![(t0, -limit), (t1, -limit)]));
            }
            Panel {
                x_desc: "t (s)".into(),
                caption: SURFACE_NAMES[i].to_string(),
                y_desc: format!("{} (deg)", SURFACES[i]),
                lines,
            }
        })
        .collect();
    Figure {
        file: PLOT_FILES[3].into(),
        title: title(trace, "control surface deflections"),
        size: (1200, 1100),
        grid: (3, 1),
        panels,
    }
}

/// First and last finite time stamp (0, 0 for none).
fn time_span(trace: &Trace) -> (f64, f64) {
    let mut ts = trace.rows.iter().map(|r| r.t_s).filter(|t| t.is_finite());
    let first = ts.next().unwrap_or(0.0);
    ts.fold((first, first), |(lo, hi), t| (lo.min(t), hi.max(t)))
}

/// `[lo, hi]` widened into a non-empty plotting range: 5 % margin, a fixed half-width around
/// a constant, `default` when there is no data.
fn padded(lo_hi: Option<(f64, f64)>, default: Range<f64>) -> Range<f64> {
    match lo_hi {
        None => default,
        Some((lo, hi)) => {
            let span = hi - lo;
            if span > 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
                let pad = 0.05 * span;
                (lo - pad)..(hi + pad)
            } else {
                let pad = if lo.abs() > 0.0 { 0.1 * lo.abs() } else { 1.0 };
                (lo - pad)..(hi + pad)
            }
        }
    }
}

fn bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// The maximal runs of finite points: a non-finite sample breaks the line.
fn finite_runs(points: &[(f64, f64)]) -> impl Iterator<Item = &[(f64, f64)]> {
    points.split(|(x, y)| !(x.is_finite() && y.is_finite())).filter(|run| !run.is_empty())
}

pub(crate) fn draw_figure(fig: &Figure, dir: &Path) -> Result<PathBuf, ReportError> {
    let path = dir.join(&fig.file);
    render(fig, &path).map_err(|e| ReportError::Plot { path: path.clone(), reason: e.to_string() })?;
    Ok(path)
}

type PlotResult = Result<(), Box<dyn StdError>>;

fn render(fig: &Figure, path: &Path) -> PlotResult {
    ensure_font()?;
    let root = BitMapBackend::new(path, fig.size).into_drawing_area();
    root.fill(&WHITE)?;
    let body = root.titled(&fig.title, (FONT, 26))?;
    for (area, panel) in body.split_evenly(fig.grid).iter().zip(&fig.panels) {
        draw_panel(area, panel)?;
    }
    root.present()?;
    Ok(())
}

/// Tick labels with as many decimals as the axis span needs, and no "-0.00".
fn tick_label(span: f64) -> impl Fn(&f64) -> String {
    let decimals = if span.is_finite() && span > 0.0 { (-(span / 10.0).log10()).ceil().clamp(0.0, 12.0) } else { 2.0 };
    let decimals = decimals as usize;
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }
}

fn draw_panel(area: &DrawingArea<BitMapBackend<'_>, Shift>, panel: &Panel) -> PlotResult {
    let all = || panel.lines.iter().flat_map(|l| l.points.iter().copied());
    let has_data = all().any(|(x, y)| x.is_finite() && y.is_finite());
    // No margin on the time axis: the data starts and ends at the frame.
    let x_range = match bounds(all().map(|p| p.0)) {
        Some((lo, hi)) if hi > lo => lo..hi,
        other => padded(other, 0.0..1.0),
    };
    let y_range = padded(bounds(all().filter(|(x, _)| x.is_finite()).map(|p| p.1)), -1.0..1.0);
    let y_label = tick_label(y_range.end - y_range.start);
    let caption = if has_data { panel.caption.clone() } else { format!("{} (no data)", panel.caption) };

    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 20))
        .margin_top(4)
        .margin_bottom(4)
        .margin_left(8)
        .margin_right(20)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d(x_range, y_range)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_desc.as_str())
        .y_desc(panel.y_desc.as_str())
        .y_label_formatter(&y_label)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(GRID_C)
        .bold_line_style(GRID_C)
        .draw()?;

    let mut legend = false;
    for line in &panel.lines {
        let style = ShapeStyle::from(&line.color).stroke_width(line.width);
        let mut labelled = line.label.is_empty();
        for run in finite_runs(&line.points) {
            let points = run.to_vec();
            let anno = match line.stroke {
                Stroke::Solid => chart.draw_series(LineSeries::new(points, style))?,
                Stroke::Dashed => chart.draw_series(DashedLineSeries::new(points, 10, 6, style))?,
                Stroke::Points => {
                    chart.draw_series(points.into_iter().map(|p| Circle::new(p, line.width, style.filled())))?
                }
            };
            if !labelled {
                labelled = true;
                legend = true;
                let stroke = line.stroke;
                anno.label(line.label.as_str()).legend(move |(x, y)| match stroke {
                    Stroke::Solid => PathElement::new(vec![(x, y), (x + 24, y)], style).into_dyn(),
                    Stroke::Points => Circle::new((x + 12, y), 4, style.filled()).into_dyn(),
                    Stroke::Dashed => DashedPathElement::new(vec![(x, y), (x + 24, y)], 7, 4, style).into_dyn(),
                });
            }
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 15))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(n: usize) -> Trace {
        let rows = (0..n)
            .map(|k| {
                let t = k as f64 * 0.02;
                let s = |w: f64, a: f64| a * (w * t).sin();
                let c = |w: f64, a: f64| a * (w * t).cos();
                TraceRow {
                    t_s: t,
                    x1: [0.05 + s(0.8, 0.04), s(1.1, 0.01), s(0.5, 0.3)],
                    command: [0.05 + 0.04 * (0.8 * t).sin().signum(), 0.0, 0.3 * (0.5 * t).sin().signum()],
                    yc: [0.05 + s(0.8, 0.038), s(1.1, 0.009), s(0.5, 0.29)],
                    x2: [c(0.5, 0.2), c(0.8, 0.05), c(1.1, 0.02)],
                    x2c: [c(0.5, 0.19), c(0.8, 0.05), c(1.1, 0.018)],
                    x1_tilde: [s(3.0, 0.002), s(2.0, 0.001), s(1.5, 0.004)],
                    delta1: [s(std::f64::consts::PI, 0.05), s(std::f64::consts::PI, 0.01), s(1.0, 0.05)],
                    delta1_hat: [s(3.0, 0.045), s(3.0, 0.011), s(1.1, 0.048)],
                    delta2: [c(2.0, 0.5), c(2.0, 0.2), c(2.0, 0.1)],
                    delta2_hat: [c(2.1, 0.45), c(2.1, 0.18), c(2.1, 0.09)],
                    surfaces_cmd: [s(0.7, 0.5), -0.05 + s(0.9, 0.1), s(1.3, 0.2)],
                    surfaces: [s(0.7, 0.45), -0.05 + s(0.9, 0.095), s(1.3, 0.19)],
                    throttle: 0.6 + s(0.1, 0.1),
                    airspeed_mps: 25.0 + s(0.2, 1.0),
                    saturated: s(0.7, 0.5).abs() > 0.436,
                    y_ref: [0.05 + s(0.8, 0.037), s(1.1, 0.009), s(0.5, 0.28)],
                    surface_limited: false,
                    effectiveness: [1.0; 3],
                    aero_scale_estimate: 1.0 + s(0.3, 0.2),
                    gamma: s(0.4, 0.5),
                }
            })
            .collect();
        Trace { name: "synthetic sines".to_string(), surface_limit: [0.436, 0.436, 0.524], rows }
    }

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];

    fn assert_png(path: &Path) {
        let bytes = fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(bytes.starts_with(&PNG_SIGNATURE), "{} is not a PNG", path.display());
        assert!(bytes.len() > 20_000, "{} is only {} bytes", path.display(), bytes.len());
    }

    /// With `CFBS_REPORT_KEEP=<dir>`, copies the files there to look at them.
    fn keep_for_inspection(written: &[PathBuf], prefix: &str) {
        if let Some(keep) = std::env::var_os("CFBS_REPORT_KEEP") {
            let keep = PathBuf::from(keep);
            fs::create_dir_all(&keep).expect("keep dir");
            for f in written {
                let name = format!("{prefix}{}", f.file_name().expect("name").to_string_lossy());
                fs::copy(f, keep.join(name)).expect("copy");
            }
        }
    }

    #[test]
    fn report_writes_csv_and_pngs() {
        let trace = synthetic(400);
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("out").join("run");
        let written = write_report(&trace, &dir).expect("report");

        let mut expected = vec![dir.join(CSV_FILE)];
        expected.extend(PLOT_FILES.iter().map(|f| dir.join(f)));
        assert_eq!(written, expected);

        let text = fs::read_to_string(dir.join(CSV_FILE)).expect("csv");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 1 + trace.rows.len());
        let header: Vec<&str> = lines[0].split(',').collect();
        assert_eq!(header, csv_header());
        assert_eq!(header.len(), 49);
        for name in [
            "t_s",
            "alpha_deg",
            "mu_cmd_deg",
            "p_degps",
            "delta1_hat_alpha_radps",
            "aileron_deg",
            "saturated",
            "y_ref_mu_deg",
            "theta_ele",
        ] {
            assert!(header.contains(&name), "{name} missing");
        }
        for line in &lines[1..] {
            assert_eq!(line.split(',').count(), header.len(), "{line}");
        }

        let first: Vec<f64> = lines[1].split(',').map(|v| v.parse().expect("number")).collect();
        let col = |name: &str| first[header.iter().position(|h| *h == name).expect("column")];
        let r = &trace.rows[0];
        assert_eq!(col("t_s"), r.t_s);
        assert_eq!(col("alpha_deg"), r.x1[0].to_degrees());
        assert_eq!(col("mu_yc_deg"), r.yc[2].to_degrees());
        assert_eq!(col("r_cmd_degps"), r.x2c[2].to_degrees());
        assert_eq!(col("delta2_hat_q_radps2"), r.delta2_hat[1]);
        assert_eq!(col("elevator_deg"), r.surfaces[1].to_degrees());
        assert_eq!(col("airspeed_mps"), r.airspeed_mps);
        assert_eq!(col("gamma_deg"), r.gamma.to_degrees());
        assert_eq!(col("saturated"), 0.0);
        let sat_col = header.iter().position(|h| *h == "saturated").expect("saturated column");
        let saturated: usize = lines[1..].iter().filter(|l| l.split(',').nth(sat_col) == Some("1")).count();
        assert_eq!(saturated, trace.rows.iter().filter(|r| r.saturated).count());
        assert!(saturated > 0);

        for png in &written[1..] {
            assert_png(png);
        }
        keep_for_inspection(&written, "");
    }

    #[test]
    fn numbers_round_trip() {
        for v in [0.0, -0.0, 1.0, -2.5, 0.1 + 0.2, 1e-7, -3.3e-300, 1e20, f64::MAX, f64::MIN_POSITIVE, 5e-324] {
            let mut buf = Vec::new();
            write_number(&mut buf, v).expect("write");
            let s = String::from_utf8(buf).expect("utf8");
            assert!(s.len() < 30, "{s}");
            assert_eq!(s.parse::<f64>().expect("parse"), v, "{s}");
        }
        let mut buf = Vec::new();
        write_number(&mut buf, f64::NAN).expect("write");
        assert!(String::from_utf8(buf).expect("utf8").parse::<f64>().expect("parse").is_nan());
    }

    #[test]
    fn empty_trace_gives_header_and_empty_plots() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let written = write_report(&Trace::default(), tmp.path()).expect("report");
        assert_eq!(written.len(), 5);
        let text = fs::read_to_string(&written[0]).expect("csv");
        assert_eq!(text, format!("{}\n", csv_header().join(",")));
        for png in &written[1..] {
            assert_png(png);
        }
        keep_for_inspection(&written, "empty_");
    }

    #[test]
    fn single_row_and_non_finite_samples_do_not_panic() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut one = synthetic(1);
        one.surface_limit = [f64::NAN, 0.0, -0.3];
        write_report(&one, &tmp.path().join("one")).expect("single row");

        let mut holes = synthetic(200);
        holes.rows[50].x1[0] = f64::NAN;
        holes.rows[51].t_s = f64::INFINITY;
        holes.rows[60].delta1 = [f64::NEG_INFINITY; 3];
        holes.rows.iter_mut().for_each(|r| r.delta1_hat[2] = f64::NAN);
        let written = write_report(&holes, &tmp.path().join("holes")).expect("non-finite");
        let text = fs::read_to_string(&written[0]).expect("csv");
        assert!(text.lines().nth(51).expect("row 50").split(',').nth(1) == Some("NaN"));
    }

    #[test]
    fn unwritable_target_names_the_path() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let blocker = tmp.path().join("not-a-dir");
        fs::write(&blocker, b"regular file").expect("blocker");
        let trace = synthetic(10);

        let dir = blocker.join("report");
        let err = write_report(&trace, &dir).expect_err("directory under a regular file");
        assert!(matches!(err, ReportError::Io { .. }), "{err:?}");
        assert!(err.path().starts_with(&blocker), "{err:?}");
        assert!(err.to_string().contains(&*blocker.to_string_lossy()), "{err}");

        let err = write_plots(&trace, &dir).expect_err("plots under a regular file");
        assert!(err.to_string().contains(&*blocker.to_string_lossy()), "{err}");

        let csv = blocker.join("trace.csv");
        let err = write_csv(&trace, &csv).expect_err("csv under a regular file");
        assert_eq!(err.path(), csv);
        assert!(err.to_string().contains(&*csv.to_string_lossy()), "{err}");
    }
}
