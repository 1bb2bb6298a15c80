//! `cfbs tune`: a documented search over chosen parameters of one controller (the CFBS or the
//! PID baseline), scored on a campaign, so both are tuned with the same tool, the same
//! campaign, the same cost and the same rules.
//!
//! **Cost.** Over the campaign's runs flown by the tuned controller only, with m_c, p_c and w_c
//! the median, p95 and maximum over the runs of the RMS error of channel c against the fixed
//! reference (`rms_ref_deg`, which no controller setting changes), deg, and ₀ the start's:
//!
//! - [`Cost::MinMax`] (the default): cost = 100 · departed / runs + ⅑ Σ_{c ∈ α, β, μ}
//!   (m_c / m_c₀ + p_c / p_c₀ + w_c / w_c₀): the typical run, the tail and the worst run weigh
//!   the same, each relative to the start. The worst run is what a near-departure shows in
//!   before it departs; a cost without it drives the search onto knife edges whose neighbours
//!   depart (a tune with [`Cost::Typical`] reached 0 departures on the tuning campaign and
//!   departed 4 times on the validation one, with a worst β of 4.9° where the start had 0.43°).
//! - [`Cost::Typical`]: cost = 100 · departed / runs + ⅓ Σ_c (m_c + p_c) / (m_c₀ + p_c₀), the
//!   first tunes' cost.
//!
//! Runs that could not start count as departed. So the start has cost 100·d₀/n + 1, and one
//! departure in 60 runs (1.67) outweighs a 167 % change of the error term.
//!
//! **Search.** Coordinate search in log space: in round r (1, 2, 3, …) each parameter in turn is
//! tried at ×f and ÷f, f = 2^(1/2^(r−1)) (2, √2, 2^¼, …), each candidate clamped to the
//! parameter's table range; the better of the two is kept only if it lowers the cost. A candidate
//! that the clamp leaves at the current value is not flown. So the budget is at most
//! 1 + 2 · rounds · parameters campaign evaluations, fixed before the search starts; `--budget N`
//! lowers it (the search stops when it is spent), so both controllers can get the same number. Every
//! evaluation flies the whole campaign (deterministic), so the same inputs give the same result.
//! Log-space steps cannot leave 0: a parameter must start above 0, and flags and choices are not
//! tunable.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

use serde::Serialize;
use sim_bridge::airframe::Airframe;

use super::summary::{ControllerSummary, Stats};
use super::{fly_one, Campaign, RunRecord, RunSpec, Summary};
use crate::control::aircraft::AircraftSettings;
use crate::control::pid::PidSettings;
use crate::params::pid::{self as pid_params, PidParamDef};
use crate::params::{self, ParamDef};
use crate::scenario::runner::Baseline;

/// Which statistics of the runs' errors the cost weighs (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cost {
    /// Median, p95 and worst run, each relative to the start.
    #[default]
    MinMax,
    /// Median + p95, relative to the start's.
    Typical,
}

impl Cost {
    /// The cost, in words (help text, docs, output file header).
    pub fn formula(self) -> &'static str {
        match self {
            Cost::MinMax => {
                "cost = 100 x departed/runs + mean over alpha, beta, mu and over median, p95 and max \
                 of the RMS error against the fixed reference, each / the same at the start; runs that \
                 could not start count as departed"
            }
            Cost::Typical => {
                "cost = 100 x departed/runs + mean over alpha, beta, mu of (median + p95 of RMS \
                 error against the fixed reference) / (the same at the start); runs that could not \
                 start count as departed"
            }
        }
    }
}

/// Tuned when no `--tune` is given with `--controller cfbs`: k1, k2 and the command filter's ω.
pub const DEFAULT_CFBS: [&str; 7] =
    ["CFBS_K1_A", "CFBS_K1_B", "CFBS_K1_M", "CFBS_K2_P", "CFBS_K2_Q", "CFBS_K2_R", "CFBS_CF_OMEGA"];

/// Tuned when no `--tune` is given with `--controller pid`: every gain that is not 0 at the
/// defaults (the rate integrators are 0 there, and log-space steps cannot leave 0).
pub const DEFAULT_PID: [&str; 9] = [
    "PID_ANG_P_A",
    "PID_ANG_P_B",
    "PID_ANG_P_M",
    "PID_RATE_P_P",
    "PID_RATE_P_Q",
    "PID_RATE_P_R",
    "PID_RATE_FF_P",
    "PID_RATE_FF_Q",
    "PID_RATE_FF_R",
];

/// Why a tune was refused.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The request is invalid (a name, a count, a start value).
    #[error("{0}")]
    Refused(String),
}

/// The controller being tuned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Controller {
    /// The controller under test (the parameter table).
    Cfbs,
    /// The PID baseline (the PID gains, [`crate::params::pid`]).
    Pid,
    /// The INDI baseline, tuned in the controller's own parameters (its outer loop, rate
    /// gains and command filter are the CFBS's k1, k2 and ω): the file it writes is INDI's,
    /// flown with `--params <file> --baseline indi`, not the CFBS's defaults.
    Indi,
}

impl Controller {
    /// What flies the campaign's runs.
    pub fn baseline(self) -> Baseline {
        match self {
            Controller::Cfbs => Baseline::None,
            Controller::Pid => Baseline::Pid,
            Controller::Indi => Baseline::Indi,
        }
    }

    /// `cfbs` or `pid`.
    pub fn label(self) -> &'static str {
        self.baseline().label()
    }
}

/// Both controllers' settings: the CFBS's (shared settings for the PID too) and the PID gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// The controller under test's settings.
    pub settings: AircraftSettings,
    /// The PID gains (flown as `pid.sharing(&settings)`, as in campaigns).
    pub pid: PidSettings,
}

/// One tuned parameter.
#[derive(Debug, Clone, Copy)]
pub enum Tunable {
    /// A parameter-table entry.
    Cfbs(&'static ParamDef),
    /// A PID gain.
    Pid(&'static PidParamDef),
}

impl Tunable {
    /// Its name.
    pub fn name(&self) -> &'static str {
        match self {
            Tunable::Cfbs(d) => d.name,
            Tunable::Pid(d) => d.name,
        }
    }

    /// Its table range.
    pub fn range(&self) -> (f64, f64) {
        match self {
            Tunable::Cfbs(d) => (d.min, d.max),
            Tunable::Pid(d) => (d.min, d.max),
        }
    }

    /// Its value at `p`.
    pub fn get(&self, p: &Point) -> f64 {
        match self {
            Tunable::Cfbs(d) => d.get(&p.settings),
            Tunable::Pid(d) => d.get(&p.pid),
        }
    }

    /// `p` with this parameter at `v` (in range).
    pub fn with(&self, p: &Point, v: f64) -> Result<Point, String> {
        let mut q = *p;
        match self {
            Tunable::Cfbs(d) => d.set(&mut q.settings, v)?,
            Tunable::Pid(d) => d.set(&mut q.pid, v)?,
        }
        Ok(q)
    }
}

/// The parameters `names` name for `controller` (the default set when empty), checked: known,
/// the controller's own, numeric (not a flag or a choice), above 0 at `start`, each once.
pub fn resolve(controller: Controller, names: &[String], start: &Point) -> Result<Vec<Tunable>, TuneError> {
    let defaults: Vec<String> = match controller {
        Controller::Cfbs | Controller::Indi => DEFAULT_CFBS.iter().map(|s| s.to_string()).collect(),
        Controller::Pid => DEFAULT_PID.iter().map(|s| s.to_string()).collect(),
    };
    let names = if names.is_empty() { &defaults[..] } else { names };
    let refuse = |s: String| Err(TuneError::Refused(s));
    let mut out: Vec<Tunable> = Vec::new();
    for name in names {
        let t = match (controller, params::find(name), pid_params::find(name)) {
            (Controller::Cfbs | Controller::Indi, Some((_, d)), _) => Tunable::Cfbs(d),
            (Controller::Pid, _, Some(d)) => Tunable::Pid(d),
            (Controller::Cfbs | Controller::Indi, None, Some(_)) => {
                return refuse(format!("--tune {name}: a PID gain; tune it with --controller pid"))
            }
            (Controller::Pid, Some(_), None) => {
                return refuse(format!(
                    "--tune {name}: a parameter of the cfbs controller; --controller pid tunes the PID gains ({})",
                    pid_params::table().iter().map(|d| d.name).collect::<Vec<_>>().join(", ")
                ))
            }
            (_, None, None) => {
                return refuse(format!(
                    "--tune {name}: unknown parameter (`cfbs params list` shows the table; PID gains are PID_*)"
                ))
            }
        };
        if let Tunable::Cfbs(d) = t {
            if d.integer {
                return refuse(format!(
                    "--tune {name}: a flag or choice ({} takes whole numbers {}..{}), not a numeric parameter; \
                     set it with --params",
                    d.name, d.min, d.max
                ));
            }
        }
        let v = t.get(start);
        if v.is_nan() || v <= 0.0 {
            return refuse(format!(
                "--tune {name}: starts at {v}; the log-space search cannot leave 0: give it a positive start in --params"
            ));
        }
        if out.iter().any(|o| o.name() == t.name()) {
            return refuse(format!("--tune {name}: given twice"));
        }
        out.push(t);
    }
    Ok(out)
}

/// The step factor of round `r` (1-based): 2, √2, 2^¼, …
pub fn factor(round: usize) -> f64 {
    2f64.powf(0.5f64.powi(round.saturating_sub(1) as i32))
}

/// [median, p95, max] of RMS-ref per channel [α, β, μ].
fn quality(s: &ControllerSummary) -> Option<[[f64; 3]; 3]> {
    let q = |st: Option<Stats>| Some([st?.median, st?.p95, st?.max]).filter(|x| x.iter().all(|v| v.is_finite()));
    let c = &s.rms_ref_deg;
    Some([q(c.alpha)?, q(c.beta)?, q(c.mu)?])
}

/// One campaign evaluation of a point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// Runs in the campaign.
    pub runs: usize,
    /// Runs that departed or could not start.
    pub departed: usize,
    /// [median, p95, max] of RMS-ref per channel [α, β, μ], deg (null: no run flew).
    pub quality_deg: Option<[[f64; 3]; 3]>,
    /// The summary of the tuned controller's runs.
    pub summary: ControllerSummary,
}

impl Evaluation {
    /// The `kind` cost against the start's quality `q0`.
    pub fn cost(&self, kind: Cost, q0: &[[f64; 3]; 3]) -> f64 {
        let Some(q) = self.quality_deg else { return f64::INFINITY };
        let err = match kind {
            Cost::MinMax => q.iter().flatten().zip(q0.iter().flatten()).map(|(x, x0)| x / x0).sum::<f64>() / 9.0,
            Cost::Typical => (0..3).map(|c| (q[c][0] + q[c][1]) / (q0[c][0] + q0[c][1])).sum::<f64>() / 3.0,
        };
        let c = 100.0 * self.departed as f64 / self.runs.max(1) as f64 + err;
        if c.is_nan() {
            f64::INFINITY
        } else {
            c
        }
    }
}

/// Flies every run of `c` with `controller` at `point` on `jobs` threads and summarises them.
pub fn evaluate(
    c: &Campaign,
    specs: &[RunSpec],
    controller: Controller,
    point: &Point,
    jobs: usize,
    airframe: &Airframe,
) -> Evaluation {
    let next = AtomicUsize::new(0);
    let jobs = jobs.max(1).min(specs.len().max(1));
    let mut records: Vec<RunRecord> = std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<RunRecord>();
        for _ in 0..jobs {
            let tx = tx.clone();
            let next = &next;
            scope.spawn(move || loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(spec) = specs.get(i) else { break };
                let r = fly_one(c, spec, controller.baseline(), airframe, &point.settings, &point.pid);
                if tx.send(r).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        rx.into_iter().collect()
    });
    records.sort_by_key(|r| r.run);
    let label = controller.label().to_string();
    let summary = Summary::of(&c.name, std::slice::from_ref(&label), &records);
    let s = summary.controllers.into_iter().next().map(|(_, s)| s).unwrap_or_else(|| ControllerSummary {
        runs: 0,
        diverged: 0,
        errors: 0,
        rms_deg: super::summary::ChannelStats { alpha: None, beta: None, mu: None },
        rms_ref_deg: super::summary::ChannelStats { alpha: None, beta: None, mu: None },
        saturation_fraction: None,
        diverged_runs: Vec::new(),
    });
    Evaluation { runs: specs.len(), departed: s.diverged + s.errors, quality_deg: quality(&s), summary: s }
}

/// What a tune does.
#[derive(Debug, Clone)]
pub struct TuneOptions {
    /// The controller tuned.
    pub controller: Controller,
    /// The parameters, in search order.
    pub tunables: Vec<Tunable>,
    /// Rounds (≥ 1).
    pub rounds: usize,
    /// Worker threads per evaluation.
    pub jobs: usize,
    /// At most this many campaign evaluations, the start included (`None`: 1 + 2 · rounds ·
    /// parameters). The same number for both controllers gives them the same budget.
    pub budget: Option<usize>,
    /// What the cost weighs.
    pub cost: Cost,
}

impl TuneOptions {
    /// The evaluation budget: [`TuneOptions::budget`], at most 1 + 2 · rounds · parameters.
    pub fn budget(&self) -> usize {
        let full = 1 + 2 * self.rounds * self.tunables.len();
        self.budget.map_or(full, |b| b.min(full))
    }
}

/// One evaluation of the search, as it happens.
#[derive(Debug, Clone, Serialize)]
pub struct Step {
    /// 1-based evaluation count (1 = the start).
    pub evaluation: usize,
    /// Round (0 = the start).
    pub round: usize,
    /// The parameter moved (empty for the start).
    pub param: &'static str,
    /// Its candidate value.
    pub value: f64,
    /// The candidate's cost.
    pub cost: f64,
    /// Departed runs.
    pub departed: usize,
    /// The best cost so far (after this step's decision, for the second candidate of a pair).
    pub best: f64,
}

/// A parameter's start and final value.
#[derive(Debug, Clone, Serialize)]
pub struct Change {
    /// Name.
    pub name: &'static str,
    /// At the start.
    pub start: f64,
    /// Chosen.
    pub last: f64,
}

/// The outcome of a tune.
#[derive(Debug, Clone)]
pub struct TuneResult {
    /// The start point.
    pub start: Point,
    /// The chosen point.
    pub best: Point,
    /// The start's evaluation.
    pub start_eval: Evaluation,
    /// The chosen point's evaluation.
    pub best_eval: Evaluation,
    /// The start's cost (100·d₀/n + 1).
    pub start_cost: f64,
    /// The chosen point's cost.
    pub best_cost: f64,
    /// Campaign evaluations flown (the start included).
    pub evaluations: usize,
    /// The budget fixed before the search: `--budget`, at most 1 + 2 · rounds · parameters.
    pub budget: usize,
    /// Candidates the range clamp left at the current value (not flown).
    pub skipped: usize,
    /// Per parameter, start → final.
    pub changes: Vec<Change>,
}

/// Runs the search from `start`; `on_step` sees every evaluation.
pub fn tune(
    c: &Campaign,
    start: Point,
    opts: &TuneOptions,
    on_step: &mut dyn FnMut(&Step),
) -> Result<TuneResult, TuneError> {
    if opts.rounds == 0 {
        return Err(TuneError::Refused("--rounds must be at least 1".into()));
    }
    if opts.tunables.is_empty() {
        return Err(TuneError::Refused("nothing to tune".into()));
    }
    if opts.budget == Some(0) {
        return Err(TuneError::Refused("--budget must be at least 1 (the start)".into()));
    }
    let budget = opts.budget();
    let specs: Vec<RunSpec> = (0..c.runs()).filter_map(|k| c.run(k)).collect();
    if specs.is_empty() {
        return Err(TuneError::Refused(format!("{}: the campaign has no runs", c.path)));
    }
    let airframe = Airframe::f16();
    let eval = |p: &Point| evaluate(c, &specs, opts.controller, p, opts.jobs, &airframe);
    let start_eval = eval(&start);
    let Some(q0) = start_eval.quality_deg.filter(|q| q.iter().flatten().all(|x| *x > 0.0)) else {
        return Err(TuneError::Refused(format!(
            "{}: the start point flies no run of the campaign with {} ({} of {} could not start or departed \
             without a figure): nothing to compare candidates with",
            c.path,
            opts.controller.label(),
            start_eval.departed,
            start_eval.runs
        )));
    };
    let start_cost = start_eval.cost(opts.cost, &q0);
    let mut evaluations = 1;
    on_step(&Step {
        evaluation: 1,
        round: 0,
        param: "",
        value: f64::NAN,
        cost: start_cost,
        departed: start_eval.departed,
        best: start_cost,
    });
    let (mut best, mut best_eval, mut best_cost) = (start, start_eval.clone(), start_cost);
    let mut skipped = 0;
    'search: for round in 1..=opts.rounds {
        let f = factor(round);
        for t in &opts.tunables {
            let x = t.get(&best);
            let (lo, hi) = t.range();
            let mut winner: Option<(Point, Evaluation, f64)> = None;
            for v in [(x * f).min(hi), (x / f).max(lo)] {
                if v == x {
                    skipped += 1;
                    continue;
                }
                if evaluations >= budget {
                    if let Some((p, e, cost)) = winner {
                        (best, best_eval, best_cost) = (p, e, cost);
                    }
                    break 'search;
                }
                let cand = t.with(&best, v).map_err(TuneError::Refused)?;
                let e = eval(&cand);
                let cost = e.cost(opts.cost, &q0);
                evaluations += 1;
                let beats = cost < winner.as_ref().map_or(best_cost, |w| w.2);
                let departed = e.departed;
                if beats {
                    winner = Some((cand, e, cost));
                }
                on_step(&Step {
                    evaluation: evaluations,
                    round,
                    param: t.name(),
                    value: v,
                    cost,
                    departed,
                    best: winner.as_ref().map_or(best_cost, |w| w.2),
                });
            }
            if let Some((p, e, cost)) = winner {
                (best, best_eval, best_cost) = (p, e, cost);
            }
        }
    }
    let changes =
        opts.tunables.iter().map(|t| Change { name: t.name(), start: t.get(&start), last: t.get(&best) }).collect();
    Ok(TuneResult { start, best, start_eval, best_eval, start_cost, best_cost, evaluations, budget, skipped, changes })
}

/// The parameter file of the result: a header (campaign, fingerprint, cost, start and final
/// cost, evaluations, start → final per parameter), then every controller parameter and every
/// PID gain.
pub fn render(c: &Campaign, opts: &TuneOptions, r: &TuneResult) -> String {
    use std::fmt::Write;
    let mut title = format!(
        "cfbs tune --controller {}: tuned on campaign `{}` ({}, {} runs), fingerprint {} (campaign, scenarios \
         and start settings)\n",
        opts.controller.label(),
        c.name,
        c.path,
        c.runs(),
        super::fingerprint(c, &r.start.settings, &r.start.pid)
    );
    let _ = writeln!(title, "{}", opts.cost.formula());
    let _ = writeln!(
        title,
        "start cost {:.6} ({} of {} departed) -> final cost {:.6} ({} departed)",
        r.start_cost, r.start_eval.departed, r.start_eval.runs, r.best_cost, r.best_eval.departed
    );
    let _ = writeln!(
        title,
        "{} rounds (factors 2, 2^(1/2), 2^(1/4), ...), {} campaign evaluations (budget {}, at most 1 + 2 x rounds x \
         {} parameters; {} candidates at a range bound not flown)",
        opts.rounds,
        r.evaluations,
        r.budget,
        opts.tunables.len(),
        r.skipped
    );
    for ch in &r.changes {
        let _ = writeln!(title, "{}: {} -> {}", ch.name, ch.start, ch.last);
    }
    title.push_str(match opts.controller {
        Controller::Indi => {
            "Made with `cfbs tune --controller indi`: INDI's gains in the controller's names, not the CFBS's \
             defaults; fly it with `cfbs scenario run <scenario> --baseline indi --params <this file>` or a campaign \
             whose controllers are [\"indi\"]."
        }
        _ => "Made with `cfbs tune`; fly it with `cfbs campaign run <campaign> --params <this file>`.",
    });
    params::render_with_pid(&r.best.settings, &r.best.pid, &title)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_halve_in_log_space() {
        assert_eq!(factor(1), 2.0);
        assert!((factor(2) - 2f64.sqrt()).abs() < 1e-15);
        assert!((factor(3) - 2f64.powf(0.25)).abs() < 1e-15);
    }

    #[test]
    fn names_are_checked_against_the_controller() {
        let p = Point { settings: AircraftSettings::default(), pid: PidSettings::default() };
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(resolve(Controller::Cfbs, &[], &p).map(|v| v.len()).ok(), Some(7));
        assert_eq!(resolve(Controller::Pid, &[], &p).map(|v| v.len()).ok(), Some(9));
        for (c, bad) in [
            (Controller::Cfbs, "CFBS_NOPE"),
            (Controller::Cfbs, "PID_RATE_P_Q"),
            (Controller::Pid, "CFBS_K2_Q"),
            (Controller::Cfbs, "CFBS_NN_INPUT"),
            (Controller::Pid, "PID_RATE_I_Q"),
        ] {
            assert!(resolve(c, &names(&[bad]), &p).is_err(), "{bad}");
        }
        assert!(resolve(Controller::Cfbs, &names(&["CFBS_K2_Q", "CFBS_K2_Q"]), &p).is_err());
    }

    #[test]
    fn a_departure_in_sixty_runs_outweighs_167_percent_of_error() {
        let e = |departed, q: f64| Evaluation {
            runs: 60,
            departed,
            quality_deg: Some([[q; 3]; 3]),
            summary: ControllerSummary {
                runs: 60,
                diverged: departed,
                errors: 0,
                rms_deg: super::super::summary::ChannelStats { alpha: None, beta: None, mu: None },
                rms_ref_deg: super::super::summary::ChannelStats { alpha: None, beta: None, mu: None },
                saturation_fraction: None,
                diverged_runs: vec![],
            },
        };
        let q0 = [[1.0; 3]; 3];
        for kind in [Cost::MinMax, Cost::Typical] {
            assert_eq!(e(0, 1.0).cost(kind, &q0), 1.0);
            assert!(e(1, 1.0).cost(kind, &q0) > e(0, 2.6).cost(kind, &q0));
            assert!(e(1, 1.0).cost(kind, &q0) < e(0, 2.7).cost(kind, &q0));
        }
    }

    #[test]
    fn the_min_max_cost_sees_a_worse_worst_run_that_the_typical_cost_does_not() {
        let with = |q: [[f64; 3]; 3]| Evaluation {
            runs: 1200,
            departed: 0,
            quality_deg: Some(q),
            summary: ControllerSummary {
                runs: 1200,
                diverged: 0,
                errors: 0,
                rms_deg: super::super::summary::ChannelStats { alpha: None, beta: None, mu: None },
                rms_ref_deg: super::super::summary::ChannelStats { alpha: None, beta: None, mu: None },
                saturation_fraction: None,
                diverged_runs: vec![],
            },
        };
        // [median, p95, max] per channel: the second tune's β, better typical runs, a worst run
        // eleven times the start's
        let q0 = [[0.555, 1.24, 2.58], [0.069, 0.179, 0.432], [1.02, 3.80, 37.5]];
        let edge = with([[0.558, 1.16, 3.01], [0.038, 0.112, 4.86], [0.874, 3.73, 15.0]]);
        assert!(edge.cost(Cost::Typical, &q0) < 1.0, "{}", edge.cost(Cost::Typical, &q0));
        assert!(edge.cost(Cost::MinMax, &q0) > 1.0, "{}", edge.cost(Cost::MinMax, &q0));
        // each statistic weighs one ninth, relative to the start's
        let mut q = q0;
        q[2][2] *= 2.0;
        assert!((with(q).cost(Cost::MinMax, &q0) - (1.0 + 1.0 / 9.0)).abs() < 1e-12);
    }
}
