//! Campaign files (`params/campaigns/*.toml`): which scenarios to fly, with which controllers,
//! and how to vary their plant.
//!
//! ```toml
//! name = "quick"
//! seed = 1                     # run K's draws depend only on (seed, K)
//! draws = 1                    # Monte Carlo draws per grid point (default 1)
//! scenarios = ["../scenarios/paper.toml", "../scenarios/bank45-beta.toml"]  # relative to this file
//! controllers = ["cfbs", "pid", "no-nn"]   # cfbs = the controller under test, baselines by name
//!
//! [vary]                       # keys of the scenario files' [plant], [initial] or top level
//! controller_aero_scale = [0.5, 1.0, 2.0]                 # a grid: every value
//! state_delay_s = { uniform = [0.0, 0.02], step = 0.001 } # a draw, rounded to the step
//! actuator_bandwidth_radps = { log_uniform = [10.0, 40.0] }
//! noise_rate_degps = { normal = [0.1, 0.05], min = 0.0, max = 0.3 }  # mean, σ; bounds required
//! ```
//!
//! Runs: every scenario × every combination of the grids × `draws`, numbered K = 0, 1, … in
//! that order (scenario slowest, draw fastest). Run K is one scenario file: the scenario's own
//! text with the varied keys set (and `noise_seed` drawn), which `cfbs campaign show --run K`
//! prints and `cfbs scenario run` flies to the same figures. Unknown keys, empty lists, bad
//! bounds and values a scenario refuses are reported with the campaign file's line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use serde::Deserialize;
use toml::Spanned;
use toml_edit::DocumentMut;

use crate::scenario::runner::Baseline;
use crate::scenario::{Scenario, ScenarioError};

/// Why a campaign file was refused.
#[derive(Debug, thiserror::Error)]
pub enum CampaignFileError {
    /// A file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The campaign file is invalid.
    #[error("{path}:{line}: {reason}")]
    Invalid {
        /// The campaign file.
        path: String,
        /// 1-based line.
        line: usize,
        /// Why.
        reason: String,
    },
    /// A scenario file it names is invalid.
    #[error("{0}")]
    Scenario(#[from] ScenarioError),
}

/// Where a varied key lives in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Section {
    Plant,
    Initial,
    Top,
}

/// Every key a campaign may vary, with its scenario-file section.
const AXES: &[(&str, Section)] = &[
    ("controller_aero_scale", Section::Plant),
    ("controller_force_scale", Section::Plant),
    ("controller_moment_scale", Section::Plant),
    ("controller_control_scale", Section::Plant),
    ("controller_xcg", Section::Plant),
    ("surface_effectiveness", Section::Plant),
    ("aileron_effectiveness", Section::Plant),
    ("elevator_effectiveness", Section::Plant),
    ("rudder_effectiveness", Section::Plant),
    ("disturbance_scale", Section::Plant),
    ("disturbance_frequency_radps", Section::Plant),
    ("disturbance_phase_rad", Section::Plant),
    ("actuator_bandwidth_radps", Section::Plant),
    ("actuator_rate_limit_degps", Section::Plant),
    ("state_delay_s", Section::Plant),
    ("sample_time_s", Section::Plant),
    ("noise_angle_deg", Section::Plant),
    ("noise_rate_degps", Section::Plant),
    ("speed_scale", Section::Initial),
    ("altitude_m", Section::Initial),
    ("command_scale", Section::Top),
];

/// The names a campaign may vary.
pub fn axis_names() -> impl Iterator<Item = &'static str> {
    AXES.iter().map(|a| a.0)
}

/// How one key varies.
#[derive(Debug, Clone, PartialEq)]
pub enum Spread {
    /// Every listed value (a grid axis).
    Grid(Vec<f64>),
    /// Uniform on [lo, hi].
    Uniform(f64, f64),
    /// Log-uniform on [lo, hi], lo > 0.
    LogUniform(f64, f64),
    /// Normal (mean, σ) truncated to [lo, hi] (by rejection).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        std: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
}

/// One varied key.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The scenario-file key.
    pub name: String,
    section: Section,
    /// How it varies.
    pub spread: Spread,
    /// Draws are rounded to a multiple of this.
    pub step: Option<f64>,
}

impl Axis {
    fn draw(&self, rng: &mut impl Rng) -> f64 {
        let x = match self.spread {
            Spread::Grid(_) => unreachable!("grid axes are not drawn"),
            Spread::Uniform(lo, hi) => lo + (hi - lo) * rng.random::<f64>(),
            Spread::LogUniform(lo, hi) => (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp(),
            Spread::Normal { mean, std, lo, hi } => {
                let mut x = mean;
                for _ in 0..1000 {
                    let u1: f64 = 1.0 - rng.random::<f64>();
                    let u2: f64 = rng.random();
                    x = mean + std * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    if (lo..=hi).contains(&x) {
                        break;
                    }
                }
                x.clamp(lo, hi)
            }
        };
        self.quantised(x)
    }

    fn quantised(&self, x: f64) -> f64 {
        match self.step {
            Some(s) => {
                let (lo, hi) = self.bounds();
                // round to the step, and print it as the short decimal it is
                let q = (x / s).round() * s;
                let q: f64 = format!("{:.12}", q.clamp(lo, hi)).parse().unwrap_or(q);
                q
            }
            None => x,
        }
    }

    fn bounds(&self) -> (f64, f64) {
        match &self.spread {
            Spread::Grid(v) => {
                (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max))
            }
            Spread::Uniform(lo, hi) | Spread::LogUniform(lo, hi) => (*lo, *hi),
            Spread::Normal { lo, hi, .. } => (*lo, *hi),
        }
    }
}

/// A scenario a campaign flies.
#[derive(Debug, Clone)]
pub struct CampaignScenario {
    /// The path as written in the campaign file.
    pub path: String,
    /// Resolved against the campaign file's folder.
    pub resolved: PathBuf,
    /// Its text.
    pub text: String,
    /// Parsed.
    pub scenario: Scenario,
}

/// A validated campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// Name.
    pub name: String,
    /// The file, as given.
    pub path: String,
    /// The file's text (part of the fingerprint).
    pub text: String,
    /// Seed of every draw.
    pub seed: u64,
    /// Monte Carlo draws per grid point.
    pub draws: usize,
    /// Scenarios flown.
    pub scenarios: Vec<CampaignScenario>,
    /// Controllers flown on every run, in report order.
    pub controllers: Vec<Baseline>,
    /// Varied keys (sorted by name).
    pub axes: Vec<Axis>,
}

/// One run of a campaign: a scenario file with the varied keys set.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// Run index K.
    pub index: usize,
    /// Which scenario of the campaign.
    pub scenario: usize,
    /// The values of the varied keys (sorted by name), and `noise_seed`.
    pub values: BTreeMap<String, f64>,
    /// The scenario file of this run.
    pub text: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Root {
    name: String,
    #[serde(default)]
    description: Option<String>,
    seed: Spanned<i64>,
    #[serde(default)]
    draws: Option<Spanned<i64>>,
    scenarios: Spanned<Vec<Spanned<String>>>,
    controllers: Spanned<Vec<Spanned<String>>>,
    #[serde(default)]
    vary: BTreeMap<Spanned<String>, Spanned<toml::Value>>,
}

struct Ctx<'a> {
    path: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn err<T>(&self, offset: usize, reason: impl Into<String>) -> Result<T, CampaignFileError> {
        let line = self.text.as_bytes()[..offset.min(self.text.len())].iter().filter(|&&b| b == b'\n').count() + 1;
        Err(CampaignFileError::Invalid { path: self.path.into(), line, reason: reason.into() })
    }
}

/// SplitMix64: a well-mixed 64-bit value for (seed, K).
fn mix(seed: u64, k: u64) -> u64 {
    let mut z = seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn pair(v: &toml::Value) -> Option<(f64, f64)> {
    match v.as_array()?.as_slice() {
        [a, b] => Some((number(a)?, number(b)?)),
        _ => None,
    }
}

fn parse_axis(ctx: &Ctx, name: &Spanned<String>, v: &Spanned<toml::Value>) -> Result<Axis, CampaignFileError> {
    let at = v.span().start;
    let Some(&(_, section)) = AXES.iter().find(|a| a.0 == name.get_ref()) else {
        let known: Vec<_> = axis_names().collect();
        return ctx.err(
            name.span().start,
            format!("unknown key `{}` in [vary]; known: {}", name.get_ref(), known.join(", ")),
        );
    };
    let name = name.get_ref().clone();
    let finite = |x: f64, what: &str| -> Result<f64, CampaignFileError> {
        if x.is_finite() {
            Ok(x)
        } else {
            ctx.err(at, format!("{name}: {what} must be finite, got {x}"))
        }
    };
    match v.get_ref() {
        toml::Value::Array(list) => {
            if list.is_empty() {
                return ctx.err(at, format!("{name}: an empty list varies nothing"));
            }
            let mut values = Vec::with_capacity(list.len());
            for x in list {
                let Some(x) = number(x) else { return ctx.err(at, format!("{name}: list values must be numbers")) };
                values.push(finite(x, "a value")?);
            }
            Ok(Axis { name, section, spread: Spread::Grid(values), step: None })
        }
        toml::Value::Table(t) => {
            let allowed = ["uniform", "log_uniform", "normal", "min", "max", "step"];
            if let Some(k) = t.keys().find(|k| !allowed.contains(&k.as_str())) {
                return ctx.err(at, format!("{name}: unknown key `{k}` (expected one of {})", allowed.join(", ")));
            }
            let kinds: Vec<&str> =
                ["uniform", "log_uniform", "normal"].into_iter().filter(|k| t.contains_key(*k)).collect();
            let [kind] = kinds.as_slice() else {
                return ctx.err(at, format!("{name}: give exactly one of uniform, log_uniform, normal"));
            };
            let Some((a, b)) = pair(&t[*kind]) else {
                return ctx.err(at, format!("{name}: {kind} takes two numbers, e.g. {kind} = [1.0, 2.0]"));
            };
            let (a, b) = (finite(a, "a bound")?, finite(b, "a bound")?);
            let bound = |k: &str| -> Result<Option<f64>, CampaignFileError> {
                t.get(k)
                    .map(|v| match number(v) {
                        Some(x) => finite(x, k),
                        None => ctx.err(at, format!("{name}: {k} must be a number")),
                    })
                    .transpose()
            };
            let (min, max, step) = (bound("min")?, bound("max")?, bound("step")?);
            let spread = match *kind {
                "normal" => {
                    let (Some(lo), Some(hi)) = (min, max) else {
                        return ctx.err(at, format!("{name}: a normal draw needs bounds: min = .., max = .."));
                    };
                    if b <= 0.0 {
                        return ctx.err(at, format!("{name}: the normal's σ must be > 0, got {b}"));
                    }
                    if lo >= hi || !(lo..=hi).contains(&a) {
                        return ctx
                            .err(at, format!("{name}: need min < max with the mean inside, got {lo}..{hi}, mean {a}"));
                    }
                    Spread::Normal { mean: a, std: b, lo, hi }
                }
                k => {
                    if min.is_some() || max.is_some() {
                        return ctx.err(at, format!("{name}: min/max are for normal draws; {k} has its own bounds"));
                    }
                    if a >= b {
                        return ctx.err(at, format!("{name}: {k} bounds must increase, got [{a}, {b}]"));
                    }
                    if k == "log_uniform" {
                        if a <= 0.0 {
                            return ctx.err(at, format!("{name}: log_uniform bounds must be > 0, got {a}"));
                        }
                        Spread::LogUniform(a, b)
                    } else {
                        Spread::Uniform(a, b)
                    }
                }
            };
            if let Some(s) = step {
                if s <= 0.0 {
                    return ctx.err(at, format!("{name}: step must be > 0, got {s}"));
                }
            }
            Ok(Axis { name, section, spread, step })
        }
        _ => ctx.err(at, format!("{name}: expected a list of values or a table {{ uniform = [lo, hi] }}")),
    }
}

/// Sets `key = value` in a scenario document (creating the section when missing).
fn set_key(doc: &mut DocumentMut, section: Section, key: &str, value: toml_edit::Item) {
    let table = match section {
        Section::Top => doc.as_table_mut(),
        Section::Plant | Section::Initial => {
            let name = if section == Section::Plant { "plant" } else { "initial" };
            if !doc.contains_key(name) {
                doc.insert(name, toml_edit::Item::Table(toml_edit::Table::new()));
            }
            match doc[name].as_table_mut() {
                Some(t) => t,
                None => return,
            }
        }
    };
    table.insert(key, value);
}

fn scenario_text(base: &str, sets: &[(Section, &str, toml_edit::Item)]) -> String {
    // The base text parsed as a valid scenario, so it is valid TOML.
    let mut doc: DocumentMut = base.parse().unwrap_or_default();
    for (section, key, value) in sets {
        set_key(&mut doc, *section, key, value.clone());
    }
    doc.to_string()
}

impl Campaign {
    /// Reads and validates a campaign file and the scenarios it names.
    pub fn load(path: &Path) -> Result<Self, CampaignFileError> {
        let shown = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| CampaignFileError::Io { path: shown.clone(), source })?;
        Self::parse(&text, &shown, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses campaign text; scenario paths resolve against `dir`; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str, dir: &Path) -> Result<Self, CampaignFileError> {
        let ctx = Ctx { path: origin, text };
        let root: Root = match toml::from_str(text) {
            Ok(r) => r,
            Err(e) => return ctx.err(e.span().map_or(0, |s| s.start), e.message().to_string()),
        };
        let _ = root.description;
        let seed = u64::try_from(*root.seed.get_ref())
            .or_else(|_| ctx.err(root.seed.span().start, format!("seed must be >= 0, got {}", root.seed.get_ref())))?;
        let draws = match &root.draws {
            None => 1,
            Some(d) => match usize::try_from(*d.get_ref()) {
                Ok(n) if (1..=1_000_000).contains(&n) => n,
                _ => return ctx.err(d.span().start, format!("draws must be in 1..1000000, got {}", d.get_ref())),
            },
        };
        if root.scenarios.get_ref().is_empty() {
            return ctx.err(root.scenarios.span().start, "a campaign needs at least one scenario");
        }
        let mut scenarios = Vec::new();
        for s in root.scenarios.get_ref() {
            let resolved = dir.join(s.get_ref());
            let stext = match std::fs::read_to_string(&resolved) {
                Ok(t) => t,
                Err(e) => return ctx.err(s.span().start, format!("cannot read scenario {}: {e}", resolved.display())),
            };
            let scenario = Scenario::parse(&stext, &resolved.display().to_string())?;
            scenarios.push(CampaignScenario { path: s.get_ref().clone(), resolved, text: stext, scenario });
        }
        if root.controllers.get_ref().is_empty() {
            return ctx.err(root.controllers.span().start, "a campaign needs at least one controller");
        }
        let mut controllers = Vec::new();
        for c in root.controllers.get_ref() {
            let Some(b) = Baseline::from_name(c.get_ref()) else {
                let names: Vec<_> = Baseline::EVERY.iter().map(|b| b.label()).collect();
                return ctx
                    .err(c.span().start, format!("unknown controller `{}`; known: {}", c.get_ref(), names.join(", ")));
            };
            if controllers.contains(&b) {
                return ctx.err(c.span().start, format!("controller `{}` listed twice", c.get_ref()));
            }
            controllers.push(b);
        }
        let mut axes = Vec::new();
        for (name, v) in &root.vary {
            let axis = parse_axis(&ctx, name, v)?;
            // every value an axis can take must be one its scenarios accept
            let (lo, hi) = axis.bounds();
            let probe: Vec<f64> = match &axis.spread {
                Spread::Grid(v) => v.clone(),
                _ => vec![lo, hi],
            };
            for s in &scenarios {
                for x in &probe {
                    let t = scenario_text(&s.text, &[(axis.section, &axis.name, toml_edit::value(*x))]);
                    if let Err(e) = Scenario::parse(&t, &s.path) {
                        let reason = match e {
                            ScenarioError::Invalid { reason, .. } => reason,
                            other => other.to_string(),
                        };
                        return ctx
                            .err(v.span().start, format!("{} = {x} is refused by {}: {reason}", axis.name, s.path));
                    }
                }
            }
            axes.push(axis);
        }
        Ok(Campaign {
            name: root.name,
            path: origin.to_string(),
            text: text.to_string(),
            seed,
            draws,
            scenarios,
            controllers,
            axes,
        })
    }

    fn grid_points(&self) -> usize {
        self.axes.iter().map(|a| if let Spread::Grid(v) = &a.spread { v.len() } else { 1 }).product()
    }

    /// Number of runs: scenarios × grid points × draws.
    pub fn runs(&self) -> usize {
        self.scenarios.len() * self.grid_points() * self.draws
    }

    /// Run K: its scenario file and the values it was given. Depends only on (seed, K).
    pub fn run(&self, k: usize) -> Option<RunSpec> {
        if k >= self.runs() {
            return None;
        }
        let per_scenario = self.grid_points() * self.draws;
        let scenario = k / per_scenario;
        let mut grid = (k % per_scenario) / self.draws;
        let run_seed = mix(self.seed, k as u64);
        let mut rng = rand::rngs::StdRng::seed_from_u64(run_seed);
        let mut values = BTreeMap::new();
        let mut sets = Vec::new();
        // grid axes: mixed radix, the last axis fastest
        let mut picks = vec![0usize; self.axes.len()];
        for (i, a) in self.axes.iter().enumerate().rev() {
            if let Spread::Grid(v) = &a.spread {
                picks[i] = grid % v.len();
                grid /= v.len();
            }
        }
        for (i, a) in self.axes.iter().enumerate() {
            let x = match &a.spread {
                Spread::Grid(v) => v[picks[i]],
                _ => a.draw(&mut rng),
            };
            values.insert(a.name.clone(), x);
            sets.push((a.section, a.name.as_str(), toml_edit::value(x)));
        }
        let noise_seed = (run_seed >> 11) as i64; // 53 bits: exact as a TOML integer and as an f64
        values.insert("noise_seed".into(), noise_seed as f64);
        sets.push((Section::Plant, "noise_seed", toml_edit::value(noise_seed)));
        let header = format!(
            "# Run {k} of campaign `{}` ({}), scenario {}: `cfbs campaign show {} --run {k}`\n",
            self.name, self.path, self.scenarios[scenario].path, self.path
        );
        let text = header + &scenario_text(&self.scenarios[scenario].text, &sets);
        Some(RunSpec { index: k, scenario, values, text })
    }

    /// Run K's scenario, parsed from its text (exactly what `scenario run` flies).
    pub fn scenario(&self, spec: &RunSpec) -> Result<Scenario, ScenarioError> {
        Scenario::parse(&spec.text, &format!("{} run {}", self.path, spec.index))
    }
}
