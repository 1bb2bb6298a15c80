//! Tunes the PX4-style PID baseline (`cfbs::control::pid`) by a documented search.
//!
//! Run with `cargo run --release --example tune_pid` (about two minutes on 2 cores).
//! See `docs/pid-tuning.md` for the manoeuvre, the cost, the search and the result.
//!
//! Plant: the sim-bridge F-16 with the EXACT model (the PID has no model to be wrong),
//! `SimConfig::default()` actuators (±25°, 60°/s, 20.2 rad/s lag, RK4 1 ms in 5 ms frames),
//! a 5 ms state delay, no disturbance, from a level trim at 238.9 m/s, 3048 m.
//!
//! Manoeuvre (NOT the paper scenario, which is kept as a held-out check), 20 s, β = 0,
//! airspeed held at 238.9 m/s, α0 = the trim α (0.527°):
//! - α: α0, then α0 + 2° at 1.5 s, α0 − 1.5° at 8.5 s, α0 at 13 s;
//! - μ: 0, then +30° at 3 s, −30° at 6 s (a reversal at high α), +15° at 11 s, 0 at 15 s.
//!
//! Flight cost J = Σ w_i · RMS(x1,i − yc,i) [deg] with w = [1, 1, 0.2] for [α, β, μ]
//!      + 5 · (fraction of frames with a surface at its position or rate limit)
//!      + 1000 · (1 + fraction of the run not flown) if it leaves the envelope or faults.
//! Candidate cost = the mean of J over three flights of the manoeuvre: the nominal plant,
//! the state delay raised to 20 ms (a delay margin), and the rate-loop gains (P, I, FF)
//! ×2 ([`STRESS_GAIN`], a gain margin: the same as 2× surface effectiveness). Without the two margin
//! flights the search ends on the edge of stability (it limit-cycled with 10 ms of delay).
//!
//! Search: stage 1, a coarse grid over the pitch gains, then one over the lateral P gains;
//! stage 2, coordinate descent over all 12 gains (angle P per channel; rate P, I, FF per
//! axis), multiplicative steps shrinking per pass, with a line extension when the best
//! step is an extreme one. Every distinct candidate is printed once.
//!
//! `-- --trace [--paper]` prints a CSV time history of `PidSettings::default()` instead.

use std::collections::HashMap;
use std::time::Instant;

use cfbs::control::aircraft::{Setpoint, TrimPoint};
use cfbs::control::pid::{PidController, PidSettings};
use cfbs::control::wrap_pi;
use cfbs::scenario::runner::{measure, out_of_envelope};
use sim_bridge::airframe::Airframe;
use sim_bridge::sim::{SimConfig, Simulator};
use sim_bridge::trim::{trim, Manoeuvre, Trim, TrimRequest};

const SPEED_MPS: f64 = 238.9;
const ALT_M: f64 = 3048.0;
const DURATION_S: f64 = 20.0;
/// Cost weights on the RMS tracking errors [α, β, μ], per degree.
const W_RMS: [f64; 3] = [1.0, 1.0, 0.2];
/// Cost weight on the saturated fraction of the run.
const W_SAT: f64 = 5.0;
/// Cost of leaving the envelope (plus the same times the fraction not flown).
const DIVERGED: f64 = 1000.0;
/// State delay of the delay-margin flight, s.
const STRESS_DELAY_S: f64 = 0.020;
/// Rate-loop gain factor of the gain-margin flight.
const STRESS_GAIN: f64 = 2.0;

/// Names of the 12 searched gains, in `get`/`set` order.
const NAMES: [&str; 12] = [
    "angle_p.alpha",
    "angle_p.beta",
    "angle_p.mu",
    "rate_p.p",
    "rate_p.q",
    "rate_p.r",
    "rate_i.p",
    "rate_i.q",
    "rate_i.r",
    "rate_ff.p",
    "rate_ff.q",
    "rate_ff.r",
];

fn get(s: &PidSettings, k: usize) -> f64 {
    let arr = [&s.angle_p, &s.rate_p, &s.rate_i, &s.rate_ff][k / 3];
    arr[k % 3]
}

fn set(s: &mut PidSettings, k: usize, v: f64) {
    let arr = match k / 3 {
        0 => &mut s.angle_p,
        1 => &mut s.rate_p,
        2 => &mut s.rate_i,
        _ => &mut s.rate_ff,
    };
    arr[k % 3] = v;
}

/// A setpoint program: (α offset from trim, μ) in degrees as a function of time.
#[derive(Debug, Clone, Copy)]
enum Program {
    /// The tuning manoeuvre.
    Tuning,
    /// The paper scenario (held out; α absolute: 0.5° → 3° at 1 s → 0.5° at 10 s).
    Paper,
}

impl Program {
    fn setpoint(self, t: f64, alpha0: f64) -> Setpoint {
        let (alpha, mu): (f64, f64) = match self {
            Program::Tuning => {
                let da: f64 = if t < 1.5 {
                    0.0
                } else if t < 8.5 {
                    2.0
                } else if t < 13.0 {
                    -1.5
                } else {
                    0.0
                };
                let mu = if t < 3.0 {
                    0.0
                } else if t < 6.0 {
                    30.0
                } else if t < 11.0 {
                    -30.0
                } else if t < 15.0 {
                    15.0
                } else {
                    0.0
                };
                (alpha0 + da.to_radians(), mu)
            }
            Program::Paper => {
                let a: f64 = if (1.0..10.0).contains(&t) { 3.0 } else { 0.5 };
                let mu = if t < 2.0 {
                    0.0
                } else if t < 8.0 {
                    20.0
                } else if t < 14.0 {
                    -20.0
                } else {
                    0.0
                };
                (a.to_radians(), mu)
            }
        };
        Setpoint { alpha_rad: alpha, beta_rad: 0.0, mu_rad: mu.to_radians(), airspeed_mps: SPEED_MPS }
    }
}

#[derive(Debug, Clone, Copy)]
struct Eval {
    rms_deg: [f64; 3],
    sat_frac: f64,
    diverged_at: Option<f64>,
    cost: f64,
}

/// A candidate's score: the mean J of the three flights.
#[derive(Debug, Clone, Copy)]
struct Score {
    cost: f64,
    nominal: Eval,
    delay: Eval,
    gain: Eval,
}

struct Plant {
    airframe: Airframe,
    trim: Trim,
    config: SimConfig,
}

impl Plant {
    fn new() -> Self {
        let airframe = Airframe::f16();
        let trim = trim(
            &airframe,
            &TrimRequest { speed_mps: SPEED_MPS, altitude_m: ALT_M, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level },
        )
        .expect("level trim at 238.9 m/s, 3048 m");
        let config = SimConfig { state_delay_s: 0.005, ..SimConfig::default() };
        Plant { airframe, trim, config }
    }

    /// Flies `program` with `settings` on the nominal plant and scores it.
    fn evaluate(&self, settings: &PidSettings, program: Program) -> Eval {
        self.fly(settings, program, &self.config, false)
    }

    /// The candidate cost: nominal, delay-margin and gain-margin flights of `program`.
    fn score(&self, settings: &PidSettings, program: Program) -> Score {
        let nominal = self.evaluate(settings, program);
        let delayed = SimConfig { state_delay_s: STRESS_DELAY_S, ..self.config };
        let delay = self.fly(settings, program, &delayed, false);
        let mut hot = *settings;
        for i in 0..3 {
            hot.rate_p[i] *= STRESS_GAIN;
            hot.rate_i[i] *= STRESS_GAIN;
            hot.rate_ff[i] *= STRESS_GAIN;
        }
        let gain = self.evaluate(&hot, program);
        Score { cost: (nominal.cost + delay.cost + gain.cost) / 3.0, nominal, delay, gain }
    }

    /// Flies `program` with `settings`, scores it and (with `trace`) prints a CSV row every 50 ms.
    fn fly(&self, settings: &PidSettings, program: Program, config: &SimConfig, trace: bool) -> Eval {
        let cmd = self.trim.command();
        let trim_point = TrimPoint { surfaces: cmd.surfaces, throttle: cmd.throttle };
        let mut sim = Simulator::new(self.airframe.clone(), *config, self.trim.body_state(), cmd)
            .expect("default simulator settings");
        let Ok(mut pid) = PidController::new(*settings, trim_point) else {
            return Eval { rms_deg: [f64::NAN; 3], sat_frac: 1.0, diverged_at: Some(0.0), cost: 2.0 * DIVERGED };
        };
        let dt = config.frame_s;
        let steps = (DURATION_S / dt).round() as usize;
        let rate_lim = config.actuators.rate_limit_radps;
        let alpha0 = self.trim.alpha_rad;
        let mut seen = sim.observe();
        let mut sq = [0.0; 3];
        let mut sat = 0usize;
        let mut diverged_at = None;
        let mut prev_surf = seen.surfaces.to_vector();
        for k in 0..steps {
            let t = k as f64 * dt;
            let truth = sim.observe();
            if out_of_envelope(&truth) {
                diverged_at = Some(t);
                break;
            }
            let out = pid.update(&measure(&seen), &program.setpoint(t, alpha0), dt);
            if out.fault {
                diverged_at = Some(t);
                break;
            }
            let st = pid.status();
            let x1 = [truth.wind.alpha_rad, truth.wind.beta_rad, truth.wind.mu_rad];
            for i in 0..3 {
                let mut e = x1[i] - st.yc[i];
                if i == 2 {
                    e = wrap_pi(e);
                }
                sq[i] += e.to_degrees().powi(2);
            }
            let surf = truth.surfaces.to_vector();
            let rate_sat = (0..3).any(|i| (surf[i] - prev_surf[i]).abs() >= 0.99 * rate_lim[i] * dt);
            prev_surf = surf;
            if out.saturated.iter().any(|s| *s) || rate_sat {
                sat += 1;
            }
            if trace && k % 10 == 0 {
                let d = |v: f64| v.to_degrees();
                println!(
                    "{t:.3},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.2}",
                    d(x1[0]), d(st.yc[0]), d(x1[1]), d(st.yc[1]), d(x1[2]), d(st.yc[2]),
                    d(st.rate_sp[0]), d(truth.body.omega_b_radps[0]), d(st.rate_sp[1]), d(truth.body.omega_b_radps[1]),
                    d(st.rate_sp[2]), d(truth.body.omega_b_radps[2]),
                    d(surf[0]), d(surf[1]), d(surf[2]), truth.air.vt_mps
                );
            }
            seen = sim.step(&sim_bridge::sim::Command { throttle: out.throttle, surfaces: out.surfaces });
        }
        let rms_deg = sq.map(|s| (s / steps as f64).sqrt());
        let sat_frac = sat as f64 / steps as f64;
        let mut cost = (0..3).map(|i| W_RMS[i] * rms_deg[i]).sum::<f64>() + W_SAT * sat_frac;
        if let Some(t) = diverged_at {
            cost = DIVERGED * (1.0 + (1.0 - t / DURATION_S));
        }
        Eval { rms_deg, sat_frac, diverged_at, cost }
    }
}

/// What produced a candidate.
#[derive(Debug, Clone, Copy)]
enum Step {
    Seed,
    /// Stage 1 grid point (1 = pitch, 2 = lateral).
    Grid(u8),
    /// Stage 2 coordinate step: pass, gain index, new value.
    Coord(usize, usize),
}

#[derive(Debug, Clone, Copy)]
struct Row {
    id: usize,
    step: Step,
    settings: PidSettings,
    eval: Score,
}

fn gains(s: &PidSettings) -> String {
    (0..12).map(|k| format!("{:.4}", get(s, k))).collect::<Vec<_>>().join(" ")
}

fn header() {
    println!(
        "{:>4} {:<20} {:>9} | {:>8} {:>8} {:>8} | {:>7} {:>7} {:>7} {:>6} | gains ({})",
        "id",
        "step",
        "cost",
        "J_nom",
        "J_delay",
        "J_gain",
        "rmsA",
        "rmsB",
        "rmsM",
        "sat",
        NAMES.join(" ")
    );
}

fn diverged_note(e: &Score) -> String {
    let mut s = String::new();
    for (name, f) in [("nominal", &e.nominal), ("delay", &e.delay), ("gain", &e.gain)] {
        if let Some(t) = f.diverged_at {
            s += &format!("  {name} DIVERGED at {t:.2} s");
        }
    }
    s
}

fn print_row(r: &Row) {
    let what = match r.step {
        Step::Seed => "seed".to_string(),
        Step::Grid(1) => "grid pitch".to_string(),
        Step::Grid(_) => "grid lateral".to_string(),
        Step::Coord(pass, k) => format!("p{pass} {}", NAMES[k]),
    };
    let e = &r.eval;
    println!(
        "{:4} {:<20} {:9.4} | {:8.4} {:8.4} {:8.4} | {:7.4} {:7.4} {:7.4} {:6.3} | {}{}",
        r.id,
        what,
        e.cost,
        e.nominal.cost,
        e.delay.cost,
        e.gain.cost,
        e.nominal.rms_deg[0],
        e.nominal.rms_deg[1],
        e.nominal.rms_deg[2],
        e.nominal.sat_frac,
        gains(&r.settings),
        diverged_note(e)
    );
}

fn key(s: &PidSettings) -> [u64; 12] {
    std::array::from_fn(|k| get(s, k).to_bits())
}

/// The search state: every evaluated candidate (deduplicated) and the best so far.
struct Search<'a> {
    plant: &'a Plant,
    cache: HashMap<[u64; 12], Score>,
    rows: Vec<Row>,
    best: Row,
}

impl<'a> Search<'a> {
    fn new(plant: &'a Plant, seed: PidSettings) -> Self {
        let eval = plant.score(&seed, Program::Tuning);
        let best = Row { id: 0, step: Step::Seed, settings: seed, eval };
        print_row(&best);
        Search { plant, cache: HashMap::from([(key(&seed), eval)]), rows: vec![best], best }
    }

    /// Evaluates the candidates not seen before on the available cores, prints and records
    /// them, updates the best, and returns every candidate's evaluation.
    fn batch(&mut self, cands: &[(Step, PidSettings)]) -> Vec<Score> {
        let mut fresh: Vec<(Step, PidSettings)> = Vec::new();
        for c in cands {
            if !self.cache.contains_key(&key(&c.1)) && !fresh.iter().any(|f| key(&f.1) == key(&c.1)) {
                fresh.push(*c);
            }
        }
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, fresh.len().max(1));
        let plant = self.plant;
        let mut evals: Vec<Option<Score>> = vec![None; fresh.len()];
        std::thread::scope(|sc| {
            let fresh = &fresh;
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    sc.spawn(move || {
                        (t..fresh.len())
                            .step_by(threads)
                            .map(|i| (i, plant.score(&fresh[i].1, Program::Tuning)))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            for h in handles {
                for (i, e) in h.join().expect("evaluation thread") {
                    evals[i] = Some(e);
                }
            }
        });
        for ((step, settings), e) in fresh.iter().zip(evals) {
            let eval = e.expect("every candidate evaluated");
            self.cache.insert(key(settings), eval);
            let r = Row { id: self.rows.len(), step: *step, settings: *settings, eval };
            print_row(&r);
            self.rows.push(r);
            if eval.cost < self.best.eval.cost {
                self.best = r;
            }
        }
        cands.iter().map(|c| self.cache[&key(&c.1)]).collect()
    }

    /// A full grid over the gains `ks` with the listed values, the others at the best.
    fn grid(&mut self, tag: u8, ks: &[usize], values: &[&[f64]]) {
        let base = self.best.settings;
        let mut cands = vec![(Step::Grid(tag), base)];
        for (k, vals) in ks.iter().zip(values) {
            cands = cands
                .iter()
                .flat_map(|c| {
                    vals.iter().map(move |v| {
                        let mut s = c.1;
                        set(&mut s, *k, *v);
                        (c.0, s)
                    })
                })
                .collect();
        }
        self.batch(&cands);
    }

    /// One coordinate-descent pass: per gain, the current value times each factor (from
    /// zero: the seed's value times each factor; in the first pass, zero too for I and FF),
    /// then a line extension while an extreme factor keeps improving.
    fn coordinate_pass(&mut self, pass: usize, factors: &[f64], seed: &PidSettings) {
        for k in 0..12 {
            let base = get(&self.best.settings, k);
            let from = if base == 0.0 { get(seed, k) } else { base };
            let mut values: Vec<f64> = factors.iter().map(|f| from * f).collect();
            if pass == 1 && k >= 6 {
                values.push(0.0);
            }
            let cands: Vec<(Step, PidSettings)> = values
                .iter()
                .map(|v| {
                    let mut s = self.best.settings;
                    set(&mut s, k, *v);
                    (Step::Coord(pass, k), s)
                })
                .collect();
            let before = self.best.eval.cost;
            let evals = self.batch(&cands);
            let Some((j, _)) = evals.iter().enumerate().min_by(|a, b| a.1.cost.total_cmp(&b.1.cost)) else {
                continue;
            };
            if self.best.eval.cost < before && (j == 0 || j == factors.len() - 1) {
                let f = factors[j];
                for _ in 0..4 {
                    let cost = self.best.eval.cost;
                    let mut s = self.best.settings;
                    let v = get(&s, k) * f;
                    set(&mut s, k, v);
                    self.batch(&[(Step::Coord(pass, k), s)]);
                    if self.best.eval.cost >= cost {
                        break;
                    }
                }
            }
        }
    }
}

fn main() {
    let start = Instant::now();
    let plant = Plant::new();
    if std::env::args().any(|a| a == "--trace") {
        println!("t,alpha,yc_alpha,beta,yc_beta,mu,yc_mu,p_sp,p,q_sp,q,r_sp,r,da,de,dr,vt");
        let program = if std::env::args().any(|a| a == "--paper") { Program::Paper } else { Program::Tuning };
        plant.fly(&PidSettings::default(), program, &plant.config, true);
        return;
    }
    println!(
        "trim: alpha {:.3} deg, elevator {:.3} deg, throttle {:.4}",
        plant.trim.alpha_rad.to_degrees(),
        plant.trim.elevator_deg,
        plant.trim.throttle
    );
    let d = PidSettings::default();
    println!(
        "prefilter {:?}, tau {} s; rate_sp_limit {:?} rad/s; surface_limit {:?} rad",
        d.prefilter, d.prefilter_tau, d.rate_sp_limit, d.surface_limit
    );
    println!("J = {W_RMS:?}·RMS[α,β,μ](deg) + {W_SAT}·sat_frac (+{DIVERGED}·(1 + unflown) if diverged)");
    println!(
        "cost = mean J of: nominal (5 ms delay), {:.0} ms delay, rate-loop gains x{STRESS_GAIN}; rms/sat columns: nominal",
        STRESS_DELAY_S * 1e3
    );
    header();

    let seed = PidSettings::seed();
    let mut search = Search::new(&plant, seed);
    let report = |search: &Search<'_>, what: &str| {
        println!(
            "-- {what}: best cost {:.4} (id {}), {} evaluations, {:.1} s",
            search.best.eval.cost,
            search.best.id,
            search.rows.len(),
            start.elapsed().as_secs_f64()
        );
    };

    // Stage 1a: pitch grid (angle_p.alpha, rate_p.q, rate_i.q, rate_ff.q), lateral at the seed.
    search.grid(
        1,
        &[0, 4, 7, 10],
        &[&[4.0, 6.0, 8.0, 11.0, 15.0], &[0.15, 0.25, 0.35, 0.5, 0.7], &[0.0, 0.3, 1.0, 3.0], &[0.0, 0.1, 0.2, 0.4]],
    );
    report(&search, "stage 1a (pitch grid)");
    // Stage 1b: lateral grid (angle_p.beta, angle_p.mu, rate_p.p, rate_p.r), pitch at 1a's best.
    search.grid(
        2,
        &[1, 2, 3, 5],
        &[
            &[2.0, 4.0, 6.0, 9.0, 13.0],
            &[1.0, 1.5, 2.5, 4.0, 6.0],
            &[0.04, 0.07, 0.1, 0.15, 0.22],
            &[0.4, 0.7, 1.0, 1.5, 2.2],
        ],
    );
    report(&search, "stage 1b (lateral grid)");
    // Stage 2: coordinate descent over all 12 gains.
    let passes: [&[f64]; 4] =
        [&[0.25, 0.5, 0.7, 1.4, 2.0, 4.0], &[0.6, 0.8, 1.25, 1.6], &[0.8, 0.9, 1.1, 1.25], &[0.9, 0.95, 1.05, 1.1]];
    for (p, factors) in passes.iter().enumerate() {
        search.coordinate_pass(p + 1, factors, &seed);
        report(&search, &format!("stage 2 pass {}", p + 1));
    }

    let mut sorted = search.rows.clone();
    sorted.sort_by(|a, b| a.eval.cost.total_cmp(&b.eval.cost));
    println!("\nTop 10 of {} evaluated candidates:", sorted.len());
    header();
    for r in sorted.iter().take(10) {
        print_row(r);
    }

    let w = &search.best.settings;
    println!("\nWinner (id {}): cost {:.4}", search.best.id, search.best.eval.cost);
    println!("    angle_p: {:?},", w.angle_p);
    println!("    rate_p: {:?},", w.rate_p);
    println!("    rate_i: {:?},", w.rate_i);
    println!("    rate_ff: {:?},", w.rate_ff);
    println!("\nChecks (the paper scenario is held out; J per flight, cost = their mean):");
    for (name, s) in
        [("seed", seed), ("winner", search.best.settings), ("PidSettings::default()", PidSettings::default())]
    {
        for prog in [Program::Tuning, Program::Paper] {
            let e = plant.score(&s, prog);
            println!(
                "  {name:<24} {:<8} cost {:8.4}  J nom/delay/gain {:.4}/{:.4}/{:.4}  nominal rms [{:.4}, {:.4}, {:.4}] deg  sat {:.3}{}",
                format!("{prog:?}"),
                e.cost,
                e.nominal.cost,
                e.delay.cost,
                e.gain.cost,
                e.nominal.rms_deg[0],
                e.nominal.rms_deg[1],
                e.nominal.rms_deg[2],
                e.nominal.sat_frac,
                diverged_note(&e)
            );
        }
    }
    println!("\nDelay margin of the winner (tuning manoeuvre, state delay varied):");
    for delay_ms in [5.0, 10.0, 20.0, 30.0, 40.0, 60.0] {
        let c = SimConfig { state_delay_s: delay_ms * 1e-3, ..plant.config };
        let e = plant.fly(&search.best.settings, Program::Tuning, &c, false);
        println!(
            "  {delay_ms:4.0} ms: cost {:8.4}  rms [{:.4}, {:.4}, {:.4}] deg  sat {:.3}{}",
            e.cost,
            e.rms_deg[0],
            e.rms_deg[1],
            e.rms_deg[2],
            e.sat_frac,
            e.diverged_at.map_or(String::new(), |t| format!("  DIVERGED at {t:.2} s"))
        );
    }
    println!("\nGain margin of the winner (tuning manoeuvre, rate-loop P, I, FF scaled):");
    for g in [0.5, 0.7, 1.5, 2.0, 2.5, 3.0] {
        let mut hot = search.best.settings;
        for i in 0..3 {
            hot.rate_p[i] *= g;
            hot.rate_i[i] *= g;
            hot.rate_ff[i] *= g;
        }
        let e = plant.evaluate(&hot, Program::Tuning);
        println!(
            "  x{g:.1}: cost {:8.4}  rms [{:.4}, {:.4}, {:.4}] deg  sat {:.3}{}",
            e.cost,
            e.rms_deg[0],
            e.rms_deg[1],
            e.rms_deg[2],
            e.sat_frac,
            e.diverged_at.map_or(String::new(), |t| format!("  DIVERGED at {t:.2} s"))
        );
    }
    println!("\n{} candidates evaluated in {:.1} s", search.rows.len(), start.elapsed().as_secs_f64());
}
