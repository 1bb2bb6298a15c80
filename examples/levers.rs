//! The measurements behind the defaults: each lever of the issue, switched one at a
//! time from the paper preset toward the paper-tuned preset (the defaults before the robustness
//! campaign, `AircraftSettings::paper_tuned`), flown on params/scenarios/paper.toml.
//!
//! `cargo run --release --example levers` prints a Markdown table (README "Tuning").
use cfbs::control::aircraft::AircraftSettings;
use cfbs::params;
use cfbs::scenario::runner::{run, Baseline, RunOptions};
use cfbs::scenario::Scenario;
use sim_bridge::airframe::Airframe;

fn main() -> anyhow::Result<()> {
    let scenario = Scenario::load(std::path::Path::new("params/scenarios/paper.toml"))?;
    let airframe = Airframe::f16();
    let rows: &[(&str, AircraftSettings, &[&str])] = &[
        ("paper preset", AircraftSettings::paper(), &[]),
        ("paper, e = z", AircraftSettings::paper(), &["CFBS_UPDATE_LAW=1"]),
        ("paper, k2 = 25 (> k1)", AircraftSettings::paper(), &["CFBS_K2_P=25", "CFBS_K2_Q=25", "CFBS_K2_R=25"]),
        (
            "paper, k1 = 10, k2 = 25",
            AircraftSettings::paper(),
            &["CFBS_K1_A=10", "CFBS_K1_B=10", "CFBS_K1_M=10", "CFBS_K2_P=25", "CFBS_K2_Q=25", "CFBS_K2_R=25"],
        ),
        (
            "+ second-order prefilter 0.33 s",
            AircraftSettings::paper(),
            &[
                "CFBS_K1_A=10",
                "CFBS_K1_B=10",
                "CFBS_K1_M=10",
                "CFBS_K2_P=25",
                "CFBS_K2_Q=25",
                "CFBS_K2_R=25",
                "CFBS_PF_ORDER=2",
                "CFBS_PF_TAU=0.33",
            ],
        ),
        (
            "+ command filter 80 rad/s",
            AircraftSettings::paper(),
            &[
                "CFBS_K1_A=10",
                "CFBS_K1_B=10",
                "CFBS_K1_M=10",
                "CFBS_K2_P=25",
                "CFBS_K2_Q=25",
                "CFBS_K2_R=25",
                "CFBS_PF_ORDER=2",
                "CFBS_PF_TAU=0.33",
                "CFBS_CF_OMEGA=80",
            ],
        ),
        ("defaults", AircraftSettings::paper_tuned(), &[]),
        (
            "defaults, per-channel k1 = (18, 12, 10), k2 = (30, 25, 30), omega 100",
            AircraftSettings::paper_tuned(),
            &["CFBS_K1_A=18", "CFBS_K1_B=12", "CFBS_K2_P=30", "CFBS_K2_R=30", "CFBS_CF_OMEGA=100"],
        ),
        ("defaults, e = x~ (paper eq. 8)", AircraftSettings::paper_tuned(), &["CFBS_UPDATE_LAW=0"]),
        (
            "defaults, Xi1 = 20 (e = z)",
            AircraftSettings::paper_tuned(),
            &[
                "CFBS_XI1_0=20",
                "CFBS_XI1_1=20",
                "CFBS_XI1_2=20",
                "CFBS_XI1_3=20",
                "CFBS_XI1_4=20",
                "CFBS_XI1_5=20",
                "CFBS_XI1_6=20",
                "CFBS_XI1_7=20",
            ],
        ),
        ("defaults, NN1 off on mu (GAM1_M = 0)", AircraftSettings::paper_tuned(), &["CFBS_GAM1_M=0"]),
        ("defaults, mu with the common sigma (SIG1X_M = 1)", AircraftSettings::paper_tuned(), &["CFBS_SIG1X_M=1"]),
        ("defaults, NN1 beta at 0.3", AircraftSettings::paper_tuned(), &["CFBS_GAM1_B=0.3"]),
        (
            "defaults, Xi1 = 14 (e = z)",
            AircraftSettings::paper_tuned(),
            &[
                "CFBS_XI1_0=14",
                "CFBS_XI1_1=14",
                "CFBS_XI1_2=14",
                "CFBS_XI1_3=14",
                "CFBS_XI1_4=14",
                "CFBS_XI1_5=14",
                "CFBS_XI1_6=14",
                "CFBS_XI1_7=14",
            ],
        ),
        (
            "defaults, Xi1 = 14, e = x~",
            AircraftSettings::paper_tuned(),
            &[
                "CFBS_UPDATE_LAW=0",
                "CFBS_XI1_0=14",
                "CFBS_XI1_1=14",
                "CFBS_XI1_2=14",
                "CFBS_XI1_3=14",
                "CFBS_XI1_4=14",
                "CFBS_XI1_5=14",
                "CFBS_XI1_6=14",
                "CFBS_XI1_7=14",
            ],
        ),
        ("defaults, state inputs (alpha, beta, V)", AircraftSettings::paper_tuned(), &["CFBS_NN_INPUT=1"]),
        ("defaults, no saturation compensation", AircraftSettings::paper_tuned(), &["CFBS_SAT_COMP=0"]),
        (
            "defaults, first-order prefilter 0.5 s",
            AircraftSettings::paper_tuned(),
            &["CFBS_PF_ORDER=1", "CFBS_PF_TAU=0.5"],
        ),
    ];
    println!("| settings | RMS α ° | RMS β ° | RMS μ ° | max μ ° | sat % | Δ1 NRMSE α | no-nn RMS α ° | diverged |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, base, sets) in rows {
        let mut s = *base;
        for a in *sets {
            params::assign(&mut s, a)?;
        }
        let m =
            run(&scenario, &airframe, &RunOptions { settings: s, pid: Default::default(), baseline: Baseline::None })?
                .metrics;
        let n =
            run(&scenario, &airframe, &RunOptions { settings: s, pid: Default::default(), baseline: Baseline::NoNn })?
                .metrics;
        println!(
            "| {name} | {:.3} | {:.4} | {:.3} | {:.2} | {:.1} | {:.2} | {:.3} | {} |",
            m.rms_deg.alpha,
            m.rms_deg.beta,
            m.rms_deg.mu,
            m.max_abs_deg.mu,
            100.0 * m.saturation_fraction,
            m.delta1_nrmse_channels.alpha,
            n.rms_deg.alpha,
            if m.diverged { "yes" } else { "no" }
        );
    }
    Ok(())
}
