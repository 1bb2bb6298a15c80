//! The paper's experiment (params/scenarios/paper.toml), flown in process: the
//! faithful reproduction with the paper's settings, and our defaults against the
//! baselines.
use std::path::Path;

use cfbs::control::aircraft::AircraftSettings;
use cfbs::scenario::runner::{run, Baseline, Metrics, RunOptions};
use cfbs::scenario::Scenario;
use sim_bridge::airframe::Airframe;

fn root(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn fly(settings: AircraftSettings, baseline: Baseline) -> Metrics {
    let sc = Scenario::load(&root("params/scenarios/paper.toml")).expect("paper scenario");
    let r = run(&sc, &Airframe::f16(), &RunOptions { settings, pid: Default::default(), baseline }).expect("run");
    assert_eq!(r.trace.rows.len(), 4000, "20 s at 200 Hz");
    r.metrics
}

#[test]
fn the_shipped_parameter_files_are_the_presets() {
    let paper = cfbs::params::load(&root("params/paper.toml")).expect("paper.toml");
    assert_eq!(paper, AircraftSettings::paper());
    let default = cfbs::params::load(&root("params/default.toml")).expect("default.toml");
    assert_eq!(default, AircraftSettings::default());
    let tuned = cfbs::params::load(&root("params/paper-tuned.toml")).expect("paper-tuned.toml");
    assert_eq!(tuned, AircraftSettings::paper_tuned());
}

/// The robust defaults on the paper's case: they meet its α and μ targets (README "The paper's
/// experiment": 0.161° / 0.047° / 0.252°), and their networks still earn something over the
/// estimators alone.
#[test]
fn robust_defaults_fly_the_paper_case_and_the_network_helps() {
    let s = AircraftSettings::default();
    let m = fly(s, Baseline::None);
    eprintln!("defaults: {m:?}");
    assert!(!m.diverged);
    // the targets α ≤ 0.2°, μ ≤ 0.6°; β misses its 0.04° (measured 0.047°)
    assert!(m.rms_deg.alpha <= 0.2 && m.rms_deg.beta <= 0.06 && m.rms_deg.mu <= 0.6, "{m:?}");
    let nets_off =
        fly(AircraftSettings { nn1_channel_gain: [0.0; 3], nn2_channel_gain: [0.0; 3], ..s }, Baseline::None);
    let gain = 1.0 - m.rms_deg.alpha / nets_off.rms_deg.alpha;
    assert!(gain >= 0.03, "the networks lower RMS alpha by {:.1} % over the estimators alone", 100.0 * gain);
    assert!(m.delta1_nrmse_channels.alpha < 0.3, "delta1 nrmse alpha {}", m.delta1_nrmse_channels.alpha);
}

/// The paper's case is a nominal model at twice the true aerodynamics: the aero-scale estimate
/// finds the half, and with the two observers the defaults' Δ1 estimate approximates Δ1 on α
/// and μ (the networks alone do not: NRMSE near 1).
#[test]
fn the_aero_scale_estimate_finds_the_papers_model_error_and_the_observers_approximate_delta1() {
    let estimators = AircraftSettings {
        aero_scale_gain: 0.3,
        observer1_bandwidth_radps: [10.0, 0.0, 20.0],
        observer2_bandwidth_radps: [2.0; 3],
        ..AircraftSettings::default()
    };
    let sc = Scenario::load(&root("params/scenarios/paper.toml")).expect("paper scenario");
    let r = run(
        &sc,
        &Airframe::f16(),
        &RunOptions { settings: estimators, pid: Default::default(), baseline: Baseline::None },
    )
    .expect("run");
    let m = &r.metrics;
    eprintln!("estimators: {m:?}");
    assert!(!m.diverged);
    let s_hat: Vec<f64> = r.trace.rows.iter().map(|row| row.aero_scale_estimate).collect();
    assert_eq!(s_hat[0], 1.0);
    let late = &s_hat[s_hat.len() / 2..];
    assert!(late.iter().all(|s| (s - 0.5).abs() < 0.1), "ŝ over the last 10 s: {:?}", (late.first(), late.last()));
    assert!(m.delta1_nrmse_channels.alpha < 0.5 && m.delta1_nrmse_channels.mu < 0.5, "{m:?}");
    let none = AircraftSettings {
        aero_scale_gain: 0.0,
        observer1_bandwidth_radps: [0.0; 3],
        observer2_bandwidth_radps: [0.0; 3],
        ..estimators
    };
    let plain = fly(none, Baseline::None);
    assert!(m.rms_deg.alpha < 0.5 * plain.rms_deg.alpha, "{} against {}", m.rms_deg.alpha, plain.rms_deg.alpha);
}

/// The bumpless start: engaged at trim with the paper's 2× aerodynamic model, the observers
/// start at the model's residual, so the first rate command carries no step from the model
/// error, and α stays closer to its reference in the first second.
#[test]
fn a_bumpless_start_takes_the_model_errors_step_out_of_the_first_commands() {
    let sc = Scenario::load(&root("params/scenarios/paper.toml")).expect("paper scenario");
    let first = |warm: bool| {
        let settings = AircraftSettings { observer_warm_start: warm, ..AircraftSettings::default() };
        let opts = RunOptions { settings, pid: Default::default(), baseline: Baseline::None };
        let r = run(&sc, &Airframe::f16(), &opts).expect("run");
        assert!(!r.metrics.diverged);
        let q0 = r.trace.rows[0].x2c[1];
        let alpha_err =
            r.trace.rows.iter().filter(|row| row.t_s < 1.0).map(|row| row.x1_tilde[0].abs()).fold(0.0, f64::max);
        (q0, alpha_err)
    };
    let (q_warm, a_warm) = first(true);
    let (q_cold, a_cold) = first(false);
    assert!(q_warm.abs() < 1e-9, "first q command with the bumpless start: {q_warm} rad/s");
    assert!(q_cold.abs() > 1f64.to_radians(), "and the model error's step without it: {q_cold} rad/s");
    assert!(a_warm < 0.85 * a_cold, "max |α − y_c| over the first second: {a_warm} against {a_cold} rad");
}

/// INDI flies the CFBS's outer loop with its model estimators (ŝ learns) but no network.
#[test]
fn indi_keeps_the_outer_loops_estimators_and_no_network() {
    let sc = Scenario::load(&root("params/scenarios/paper.toml")).expect("paper scenario");
    let opts = RunOptions { settings: AircraftSettings::default(), pid: Default::default(), baseline: Baseline::Indi };
    let r = run(&sc, &Airframe::f16(), &opts).expect("run");
    eprintln!("indi: {:?}", r.metrics);
    assert!(!r.metrics.diverged);
    let last = r.trace.rows.last().expect("rows");
    assert!((last.aero_scale_estimate - 0.5).abs() < 0.15, "ŝ {}", last.aero_scale_estimate);
    assert!(r.trace.rows.iter().all(|row| row.delta2_hat == [0.0; 3]), "NN2 never learns");
}

#[test]
fn faithful_reproduction_with_the_papers_settings() {
    let paper = cfbs::params::load(&root("params/paper.toml")).expect("paper.toml");
    let m = fly(paper, Baseline::None);
    eprintln!("paper: {m:?}");
    assert!(!m.diverged);
    assert!(m.rms_deg.alpha <= 0.6, "alpha {}", m.rms_deg.alpha);
    assert!(m.rms_deg.beta <= 0.1, "beta {}", m.rms_deg.beta);
    assert!(m.rms_deg.mu <= 2.0, "mu {}", m.rms_deg.mu);
    assert!(m.saturation_fraction <= 0.02);
    let no_nn = fly(paper, Baseline::NoNn);
    let gain = 1.0 - m.rms_deg.alpha / no_nn.rms_deg.alpha;
    assert!(gain >= 0.20, "the network lowers RMS alpha by {:.1} % against no-nn", 100.0 * gain);
}

#[test]
fn paper_tuned_preset_beats_the_paper_and_the_baselines_on_its_case() {
    let s = AircraftSettings::paper_tuned();
    let m = fly(s, Baseline::None);
    eprintln!("defaults: {m:?}");
    assert!(!m.diverged);
    assert!(m.rms_deg.alpha <= 0.2, "alpha {}", m.rms_deg.alpha);
    assert!(m.rms_deg.beta <= 0.04, "beta {}", m.rms_deg.beta);
    assert!(m.rms_deg.mu <= 0.6, "mu {}", m.rms_deg.mu);
    assert!(m.delta1_nrmse_channels.alpha <= 0.5, "delta1 nrmse alpha {}", m.delta1_nrmse_channels.alpha);
    assert!(m.saturation_fraction <= 0.02);

    let no_nn = fly(s, Baseline::NoNn);
    assert!(m.rms_deg.alpha < no_nn.rms_deg.alpha && m.rms_deg.beta < no_nn.rms_deg.beta);
    assert!(m.rms_deg.mu < no_nn.rms_deg.mu, "mu {} vs no-nn {}", m.rms_deg.mu, no_nn.rms_deg.mu);
    // ... and on μ because it learns Δ1μ (with its faster σ leak), not by luck.
    assert!(m.delta1_nrmse_channels.mu < 1.0, "delta1 nrmse mu {}", m.delta1_nrmse_channels.mu);

    let exact = fly(s, Baseline::ExactModel);
    assert!(!exact.diverged);
    assert!(m.rms_deg.alpha < exact.rms_deg.alpha, "alpha {} vs exact-model {}", m.rms_deg.alpha, exact.rms_deg.alpha);

    let pid = fly(s, Baseline::Pid);
    assert!(m.rms_deg.alpha < pid.rms_deg.alpha, "alpha {} vs pid {}", m.rms_deg.alpha, pid.rms_deg.alpha);
    assert!(m.rms_deg.beta < pid.rms_deg.beta, "beta {} vs pid {}", m.rms_deg.beta, pid.rms_deg.beta);
    assert!(m.rms_deg.mu < pid.rms_deg.mu, "mu {} vs pid {}", m.rms_deg.mu, pid.rms_deg.mu);
}

#[test]
fn runs_are_deterministic() {
    let a = fly(AircraftSettings::default(), Baseline::None);
    let b = fly(AircraftSettings::default(), Baseline::None);
    assert_eq!(a, b);
}
