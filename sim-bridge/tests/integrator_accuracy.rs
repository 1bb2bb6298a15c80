//! The default integration step against a fine reference, on 20 s open-loop flights that
//! excite every axis.
//!
//! The default is one RK4 step per 5 ms frame (`SimConfig::default().substep_s = 0.005`).
//! Reference: RK4 at 0.1 ms (50 steps per frame). Two flights from a level trim at the paper's
//! 238.9 m/s and 3048 m:
//! - doublets: on top of the trim command, an elevator doublet −2°/+2° (1–2 s, 2–3 s), an
//!   aileron doublet +3°/−3° (5–6 s, 6–7 s), a rudder doublet +3°/−3° (9–10 s, 10–11 s) and a
//!   throttle step +0.15 at 13 s, every step through the 20.2 rad/s actuator lag and its
//!   60°/s rate limit. Flown at c.g. 0.30: at the paper's 0.35 the open-loop airframe is
//!   unstable in pitch and the elevator doublet ends in a tumble (measured: the 1 ms and 0.1 ms
//!   steps end tumbling differently, p thousands of °/s apart), so the comparison would say
//!   nothing about the step.
//! - the paper's plant (c.g. 0.35) with its disturbance sin(πt)·[0.05, 0.01, 0.05] on both
//!   channels, the trim command held: α ±0.8°, β ±0.5°, p ±5°/s, φ and θ drifting.
//!
//! Bounds, over every frame of the 20 s: α, β, φ, θ within 0.01°; p, q, r within 0.01°/s; VT
//! within 0.01 m/s — far below what a sensor or the controller resolves (the paper's α error
//! figures are tenths of a degree). Measured worst errors (printed with `--nocapture`):
//! doublets 1.1e-4° α, 2.9e-5° β, 3.8e-4° φ, 1.9e-4° θ, 8.9e-4 °/s p, 4.7e-4 °/s q,
//! 1.0e-4 °/s r, 2.7e-4 m/s VT (the rate-limit and table kinks dominate); the paper's plant
//! below 3e-8 in every unit. The old 1 ms step: below 1.3e-4 in every unit.
use sim_bridge::airframe::Airframe;
use sim_bridge::sim::{Command, DisturbanceConfig, Integrator, Observation, SimConfig, Simulator};
use sim_bridge::trim::{trim, Manoeuvre, TrimRequest};

/// The command at time `t_s` on top of the trim `c`.
fn scripted(c: Command, t_s: f64) -> Command {
    let mut c = c;
    let step = |a: f64, b: f64| if t_s >= a && t_s < b { 1.0 } else { 0.0 };
    c.surfaces.elevator_rad += (-2f64).to_radians() * step(1.0, 2.0) + 2f64.to_radians() * step(2.0, 3.0);
    c.surfaces.aileron_rad += 3f64.to_radians() * step(5.0, 6.0) - 3f64.to_radians() * step(6.0, 7.0);
    c.surfaces.rudder_rad += 3f64.to_radians() * step(9.0, 10.0) - 3f64.to_radians() * step(10.0, 11.0);
    if t_s >= 13.0 {
        c.throttle += 0.15;
    }
    c
}

fn fly(config: SimConfig, doublets: bool) -> Vec<Observation> {
    let t = trim(
        &Airframe::f16(),
        &TrimRequest { speed_mps: 238.9, altitude_m: 3048.0, xcg_chord: config.xcg_chord, manoeuvre: Manoeuvre::Level },
    )
    .expect("trim");
    let mut sim = Simulator::new(Airframe::f16(), config, t.body_state(), t.command()).expect("sim");
    let frames = (20.0 / config.frame_s).round() as u64;
    let command = |k: u64| if doublets { scripted(t.command(), k as f64 * config.frame_s) } else { t.command() };
    (0..frames).map(|k| sim.step(&command(k))).collect()
}

/// Worst |difference| over the flight: [α, β, φ, θ] in deg, [p, q, r] in deg/s, VT in m/s.
fn worst(a: &[Observation], b: &[Observation]) -> ([f64; 4], [f64; 3], f64) {
    let (mut ang, mut rate, mut vt) = ([0.0f64; 4], [0.0f64; 3], 0.0f64);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.frame, y.frame);
        let d = [
            x.air.alpha_rad - y.air.alpha_rad,
            x.air.beta_rad - y.air.beta_rad,
            x.book.phi_rad - y.book.phi_rad,
            x.book.theta_rad - y.book.theta_rad,
        ];
        for i in 0..4 {
            ang[i] = ang[i].max(d[i].abs().to_degrees());
        }
        let dw = x.body.omega_b_radps - y.body.omega_b_radps;
        for i in 0..3 {
            rate[i] = rate[i].max(dw[i].abs().to_degrees());
        }
        vt = vt.max((x.air.vt_mps - y.air.vt_mps).abs());
    }
    (ang, rate, vt)
}

fn check(name: &str, candidate: SimConfig, doublets: bool) {
    let reference = SimConfig { substep_s: 0.000_1, integrator: Integrator::Rk4, ..candidate };
    let fine = fly(reference, doublets);
    let coarse = fly(candidate, doublets);
    let (ang, rate, vt) = worst(&coarse, &fine);
    eprintln!(
        "{name}: worst |error| alpha {:.2e} beta {:.2e} phi {:.2e} theta {:.2e} deg; p {:.2e} q {:.2e} r {:.2e} deg/s; VT {:.2e} m/s",
        ang[0], ang[1], ang[2], ang[3], rate[0], rate[1], rate[2], vt
    );
    // the flight really excited every axis
    let span = |f: &dyn Fn(&Observation) -> f64| {
        let v: Vec<f64> = fine.iter().map(f).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(span(&|o| o.air.alpha_rad).to_degrees() > 0.5, "alpha moved");
    assert!(span(&|o| o.book.phi_rad).to_degrees() > 2.0, "phi moved");
    assert!(span(&|o| o.air.beta_rad).to_degrees() > 0.2, "beta moved");
    assert!(span(&|o| o.air.vt_mps) > 1.0, "speed moved");
    for (i, n) in ["alpha", "beta", "phi", "theta"].iter().enumerate() {
        assert!(ang[i] <= 0.01, "{name}: {n} error {} deg", ang[i]);
    }
    for (i, n) in ["p", "q", "r"].iter().enumerate() {
        assert!(rate[i] <= 0.01, "{name}: {n} error {} deg/s", rate[i]);
    }
    assert!(vt <= 0.01, "{name}: VT error {vt} m/s");
}

#[test]
fn default_step_tracks_a_0_1_ms_rk4_reference_on_an_all_axis_doublet_flight() {
    assert_eq!(SimConfig::default().substep_s, SimConfig::default().frame_s, "one RK4 step per frame by default");
    check("doublets, xcg 0.30", SimConfig { xcg_chord: 0.30, ..SimConfig::default() }, true);
}

#[test]
fn default_step_tracks_the_reference_in_the_papers_plant_with_its_disturbance() {
    let d = DisturbanceConfig { enabled: true, ..DisturbanceConfig::default() };
    check("paper's disturbance, xcg 0.35", SimConfig { disturbance: d, ..SimConfig::default() }, false);
}

#[test]
fn the_old_1_ms_step_remains_selectable_and_tracks_the_reference_too() {
    check("1 ms, doublets, xcg 0.30", SimConfig { substep_s: 0.001, xcg_chord: 0.30, ..SimConfig::default() }, true);
}
