//! The 6-DOF model against its strict-feedback form, conservation laws and open-loop flight.
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim_bridge::airframe::{AirState, Airframe, Surfaces};
use sim_bridge::dynamics::{self, BookState, ChannelDisturbance, Physics};
use sim_bridge::sim::{Command, DisturbanceConfig, Integrator, SimConfig, Simulator};
use sim_bridge::trim::{trim, Manoeuvre, TrimRequest};

const FT: f64 = 0.3048;

/// A random state across the envelope of f16-checks.md §2.2 (β kept to ±25°, θ to ±60°).
fn random_state(rng: &mut StdRng) -> (BookState, Surfaces, f64) {
    let book = BookState {
        vt_mps: rng.random_range(300.0..900.0) * FT,
        alpha_rad: rng.random_range(-8f64..40.0).to_radians(),
        beta_rad: rng.random_range(-25f64..25.0).to_radians(),
        phi_rad: rng.random_range(-170f64..170.0).to_radians(),
        theta_rad: rng.random_range(-60f64..60.0).to_radians(),
        psi_rad: rng.random_range(-3.0..3.0),
        p_radps: rng.random_range(-1.0..1.0),
        q_radps: rng.random_range(-0.5..0.5),
        r_radps: rng.random_range(-0.5..0.5),
        north_m: rng.random_range(-1e4..1e4),
        east_m: rng.random_range(-1e4..1e4),
        alt_m: rng.random_range(0.0..30_000.0) * FT,
        power_pct: rng.random_range(0.0..100.0),
    };
    let u = Surfaces {
        aileron_rad: rng.random_range(-21.5f64..21.5).to_radians(),
        elevator_rad: rng.random_range(-25f64..25.0).to_radians(),
        rudder_rad: rng.random_range(-30f64..30.0).to_radians(),
    };
    (book, u, rng.random_range(0.2..0.45))
}

fn air(b: &BookState) -> AirState {
    AirState {
        vt_mps: b.vt_mps,
        alpha_rad: b.alpha_rad,
        beta_rad: b.beta_rad,
        phi_rad: b.phi_rad,
        theta_rad: b.theta_rad,
        p_radps: b.p_radps,
        q_radps: b.q_radps,
        r_radps: b.r_radps,
        alt_m: b.alt_m,
        power_pct: b.power_pct,
    }
}

fn rel(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-3)
}

#[test]
fn strict_feedback_form_reproduces_the_6dof_derivatives_at_random_states() {
    let a = Airframe::f16();
    let mut rng = StdRng::seed_from_u64(0x5eed);
    let mut worst = [0.0f64; 2];
    for _ in 0..200 {
        let (book, u, xcg) = random_state(&mut rng);
        let body = book.to_body();
        let d = dynamics::derivative(&a, &Physics::default(), xcg, &body, &u, 0.5, &ChannelDisturbance::default());
        let (rates, mu_dot) = BookState::rates(&body, &d);
        let x1_dot = Vector3::new(rates.alpha_rad, rates.beta_rad, mu_dot);
        let x2_dot = d.omega_b_dot;
        let sf = a.strict_feedback(&air(&book), &u, xcg);
        let x2 = Vector3::new(book.p_radps, book.q_radps, book.r_radps);
        let e1 = rel(&(sf.f1 + sf.g1 * x2), &x1_dot);
        let e2 = rel(&(sf.f2 + sf.g2 * u.to_vector()), &x2_dot);
        worst[0] = worst[0].max(e1);
        worst[1] = worst[1].max(e2);
        assert!(e1 <= 1e-9, "x1: relative error {e1} at {book:?}");
        assert!(e2 <= 1e-9, "x2: relative error {e2} at {book:?}");
        // g1⁻¹ is the inverse of g1 there
        assert!((sf.g1 * sf.g1_inv - nalgebra::Matrix3::identity()).norm() < 1e-12);
    }
    eprintln!("worst relative errors: x1 {:.2e}, x2 {:.2e}", worst[0], worst[1]);
}

#[test]
fn disturbance_adds_exactly_to_the_strict_feedback_channels() {
    let a = Airframe::f16();
    let mut rng = StdRng::seed_from_u64(7);
    for _ in 0..100 {
        let (book, u, xcg) = random_state(&mut rng);
        let body = book.to_body();
        let dist = ChannelDisturbance {
            x1: Vector3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)),
            x2: Vector3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)),
        };
        let clean = dynamics::derivative(&a, &Physics::default(), xcg, &body, &u, 0.5, &ChannelDisturbance::default());
        let dist_d = dynamics::derivative(&a, &Physics::default(), xcg, &body, &u, 0.5, &dist);
        let (r0, mu0) = BookState::rates(&body, &clean);
        let (r1, mu1) = BookState::rates(&body, &dist_d);
        let dx1 = Vector3::new(r1.alpha_rad - r0.alpha_rad, r1.beta_rad - r0.beta_rad, mu1 - mu0);
        assert!((dx1 - dist.x1).norm() < 1e-9 * (1.0 + r0.alpha_rad.abs() + r0.beta_rad.abs() + mu0.abs()));
        assert!((dist_d.omega_b_dot - clean.omega_b_dot - dist.x2).norm() < 1e-12);
        // the speed is kept: the α/β disturbance only turns the velocity vector
        assert!((r1.vt_mps - r0.vt_mps).abs() < 1e-9);
    }
}

fn bare_sim(body: sim_bridge::dynamics::BodyState) -> Simulator {
    let config = SimConfig {
        frame_s: 0.005,
        substep_s: 0.001,
        integrator: Integrator::Rk4,
        physics: Physics { aerodynamics: false, thrust: false, gravity: true },
        ..SimConfig::default()
    };
    Simulator::new(Airframe::f16(), config, body, Command::default()).expect("valid config")
}

#[test]
fn torque_free_spinning_body_keeps_its_angular_momentum() {
    let a = Airframe::f16();
    let m = &a.mass;
    let inertia =
        nalgebra::Matrix3::new(m.ixx_kg_m2, 0.0, -m.ixz_kg_m2, 0.0, m.iyy_kg_m2, 0.0, -m.ixz_kg_m2, 0.0, m.izz_kg_m2);
    let mut body = BookState { vt_mps: 0.0, alt_m: 5000.0, ..BookState::default() }.to_body();
    body.omega_b_radps = Vector3::new(0.9, -0.4, 0.3);
    let h0 = body.q_ned_from_body.transform_vector(&(inertia * body.omega_b_radps));
    let e0 = 0.5 * body.omega_b_radps.dot(&(inertia * body.omega_b_radps));
    let mut sim = bare_sim(body);
    for _ in 0..2000 {
        sim.step(&Command::default());
    }
    assert!((sim.time_s() - 10.0).abs() < 1e-12);
    let b = sim.observe().body;
    let h = b.q_ned_from_body.transform_vector(&(inertia * b.omega_b_radps));
    let e = 0.5 * b.omega_b_radps.dot(&(inertia * b.omega_b_radps));
    let err = (h - h0).norm() / h0.norm();
    assert!(err <= 1e-9, "angular momentum drift {err:e}");
    assert!((e - e0).abs() / e0 <= 1e-9, "rotational energy drift {:e}", (e - e0).abs() / e0);
    // and it really did tumble
    assert!((b.omega_b_radps - body.omega_b_radps).norm() > 0.1);
}

#[test]
fn falling_body_follows_half_g_t_squared() {
    let a = Airframe::f16();
    let body = BookState { vt_mps: 0.0, alt_m: 5000.0, ..BookState::default() }.to_body();
    let mut sim = bare_sim(body);
    for _ in 0..2000 {
        sim.step(&Command::default());
    }
    let t = sim.time_s();
    let fall = 5000.0 - sim.observe().body.alt_m();
    let expected = 0.5 * a.mass.gravity_mps2 * t * t;
    assert!((fall - expected).abs() / expected <= 1e-9, "fell {fall} m, expected {expected} m");
}

fn paper_trim() -> sim_bridge::trim::Trim {
    trim(
        &Airframe::f16(),
        &TrimRequest { speed_mps: 238.9, altitude_m: 3048.0, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level },
    )
    .expect("trim at the paper's initial condition")
}

#[test]
fn trimmed_open_loop_flight_holds_alpha_for_10_s() {
    let t = paper_trim();
    let mut sim = Simulator::new(Airframe::f16(), SimConfig::default(), t.body_state(), t.command()).expect("sim");
    let mut worst = 0.0f64;
    for _ in 0..2000 {
        let o = sim.step(&t.command());
        worst = worst.max((o.air.alpha_rad - t.alpha_rad).abs());
    }
    assert!(worst.to_degrees() <= 0.1, "alpha wandered {:.4} deg", worst.to_degrees());
    let o = sim.observe();
    assert!((o.air.vt_mps - 238.9).abs() < 1.0, "speed {}", o.air.vt_mps);
    assert!((o.air.alt_m - 3048.0).abs() < 10.0, "altitude {}", o.air.alt_m);
}

#[test]
fn euler_integrator_is_less_accurate_than_rk4_on_the_same_flight() {
    let t = paper_trim();
    let mut err = vec![];
    let reference = {
        let cfg = SimConfig { substep_s: 0.000_25, ..SimConfig::default() };
        let mut sim = Simulator::new(Airframe::f16(), cfg, t.body_state(), t.command()).expect("sim");
        let mut cmd = t.command();
        cmd.surfaces.elevator_rad -= 2f64.to_radians();
        for _ in 0..400 {
            sim.step(&cmd);
        }
        sim.observe().air
    };
    for integ in [Integrator::Rk4, Integrator::Euler] {
        let cfg = SimConfig { integrator: integ, ..SimConfig::default() };
        let mut sim = Simulator::new(Airframe::f16(), cfg, t.body_state(), t.command()).expect("sim");
        let mut cmd = t.command();
        cmd.surfaces.elevator_rad -= 2f64.to_radians();
        for _ in 0..400 {
            sim.step(&cmd);
        }
        err.push((sim.observe().air.alpha_rad - reference.alpha_rad).abs());
    }
    assert!(err[0] < 1e-6, "rk4 error {}", err[0]);
    assert!(err[1] > 10.0 * err[0], "euler {} vs rk4 {}", err[1], err[0]);
}

#[test]
fn actuators_respect_rate_and_position_limits_and_lag() {
    let t = paper_trim();
    let cfg = SimConfig::default();
    let mut sim = Simulator::new(Airframe::f16(), cfg, t.body_state(), t.command()).expect("sim");
    let start = sim.observe().surfaces.aileron_rad;
    let mut cmd = t.command();
    cmd.surfaces.aileron_rad = 40f64.to_radians(); // beyond the 25° limit
    let mut prev = start;
    let mut max_rate = 0.0f64;
    for _ in 0..400 {
        let o = sim.step(&cmd);
        max_rate = max_rate.max((o.surfaces.aileron_rad - prev) / cfg.frame_s);
        prev = o.surfaces.aileron_rad;
    }
    assert!(max_rate <= 60f64.to_radians() * (1.0 + 1e-9), "rate {} deg/s", max_rate.to_degrees());
    assert!(max_rate >= 59f64.to_radians(), "the rate limit is reached on a large step");
    let final_ail = sim.observe().surfaces.aileron_rad;
    assert!(final_ail <= 25f64.to_radians() + 1e-12 && final_ail > 24.9f64.to_radians());

    // small step: first-order lag with 20.2 rad/s bandwidth (63 % after τ = 1/20.2 s)
    let cfg = SimConfig { frame_s: 0.001, ..SimConfig::default() };
    let mut sim = Simulator::new(Airframe::f16(), cfg, t.body_state(), t.command()).expect("sim");
    let mut cmd = t.command();
    let e0 = cmd.surfaces.elevator_rad;
    cmd.surfaces.elevator_rad = e0 + 0.5f64.to_radians();
    let steps = (1.0 / 20.2 / 0.001_f64).round() as usize;
    for _ in 0..steps {
        sim.step(&cmd);
    }
    let frac = (sim.observe().surfaces.elevator_rad - e0) / 0.5f64.to_radians();
    let expected = 1.0 - (-(steps as f64 * 0.001) * 20.2).exp();
    assert!((frac - expected).abs() < 1e-3, "lag response {frac} vs {expected}");
}

#[test]
fn state_delay_returns_the_observation_from_the_configured_age() {
    let t = paper_trim();
    let cfg = SimConfig { state_delay_s: 0.015, ..SimConfig::default() };
    let mut sim = Simulator::new(Airframe::f16(), cfg, t.body_state(), t.command()).expect("sim");
    let mut truth = vec![sim.observe()];
    for k in 1..=20u64 {
        let o = sim.step(&t.command());
        truth.push(sim.observe());
        let expect = k.saturating_sub(3);
        assert_eq!(o.frame, expect);
        assert_eq!(o.body, truth[expect as usize].body);
    }
}

#[test]
fn non_finite_commands_are_refused_and_the_last_one_held() {
    let t = paper_trim();
    let mut sim = Simulator::new(Airframe::f16(), SimConfig::default(), t.body_state(), t.command()).expect("sim");
    let mut bad = t.command();
    bad.surfaces.elevator_rad = f64::NAN;
    let o = sim.step(&bad);
    assert_eq!(sim.rejected_commands(), 1);
    assert_eq!(sim.command(), t.command());
    assert!(o.air.alpha_rad.is_finite());
}

#[test]
fn invalid_simulator_settings_are_refused() {
    let t = paper_trim();
    for cfg in [
        SimConfig { substep_s: 0.0, ..SimConfig::default() },
        SimConfig { substep_s: f64::NAN, ..SimConfig::default() },
        SimConfig { frame_s: f64::NAN, ..SimConfig::default() },
        SimConfig { state_delay_s: -1.0, ..SimConfig::default() },
    ] {
        let e = Simulator::new(Airframe::f16(), cfg, t.body_state(), t.command()).expect_err("refused");
        assert!(e.to_string().contains("invalid simulator setting"));
    }
}

#[test]
fn the_paper_disturbance_is_sin_pi_t_on_both_channels() {
    let d = DisturbanceConfig { enabled: true, ..DisturbanceConfig::default() };
    let v = d.at(0.5);
    assert!((v.x1 - Vector3::new(0.05, 0.01, 0.05)).norm() < 1e-15);
    assert!((v.x2 - Vector3::new(0.05, 0.01, 0.05)).norm() < 1e-15);
    assert!(d.at(1.0).x1.norm() < 1e-15);
    assert_eq!(DisturbanceConfig::default().at(0.5), ChannelDisturbance::default());
}

#[test]
fn every_frame_is_flown_in_the_fewest_equal_steps_no_longer_than_substep_s() {
    let steps = |frame_s: f64, substep_s: f64| {
        SimConfig { frame_s, substep_s, ..SimConfig::default() }.validate().expect("valid")
    };
    assert_eq!(SimConfig::default().validate().expect("valid"), 1, "one RK4 step per default frame");
    assert_eq!(steps(0.005, 0.001), 5, "the earlier 1 ms default");
    assert_eq!(steps(0.001, 0.005), 1, "a frame shorter than the step is one step");
    assert_eq!(steps(0.007, 0.005), 2, "3.5 ms steps");
    assert_eq!(steps(0.005, 0.0015), 4, "1.25 ms steps");
    assert_eq!(steps(1.0, 0.005), 200);
}
