//! Trim against the published Stevens & Lewis values.
use sim_bridge::airframe::Airframe;
use sim_bridge::trim::{trim, Manoeuvre, TrimRequest};

const FT: f64 = 0.3048;

#[test]
fn trim_502_fps_sea_level_matches_stevens_lewis_table_3_6_3() {
    let a = Airframe::f16();
    let t =
        trim(&a, &TrimRequest { speed_mps: 502.0 * FT, altitude_m: 0.0, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level })
            .expect("trim converges");
    // f16-checks.md: |Δthtl| ≤ 1e-4, |Δδe| ≤ 3e-4 deg, |Δα| ≤ 5e-5 rad
    assert!((t.throttle - 0.1385).abs() <= 1e-4, "throttle {}", t.throttle);
    assert!((t.elevator_deg - -0.7588).abs() <= 3e-4, "elevator {}", t.elevator_deg);
    assert!((t.alpha_rad - 0.03691).abs() <= 5e-5, "alpha {}", t.alpha_rad);
    assert!(t.beta_rad.abs() < 1e-8 && t.aileron_deg.abs() < 1e-6 && t.rudder_deg.abs() < 1e-6);
    assert!((t.theta_rad - t.alpha_rad).abs() < 1e-12);
    assert!(t.residual < 1e-9);
}

#[test]
fn coordinated_turn_and_pull_up_trims_converge_with_consistent_kinematics() {
    let a = Airframe::f16();
    let w = 0.1; // rad/s heading rate
    let t = trim(
        &a,
        &TrimRequest {
            speed_mps: 200.0,
            altitude_m: 3048.0,
            xcg_chord: 0.35,
            manoeuvre: Manoeuvre::Turn { rate_radps: w },
        },
    )
    .expect("turn trim converges");
    assert!(t.residual < 1e-9);
    // A coordinated level turn: bank close to atan(V ψ̇ / g), right wing down for a right turn.
    let phi_approx = (200.0 * w / a.mass.gravity_mps2).atan();
    assert!((t.phi_rad - phi_approx).abs() < 0.05, "phi {} vs {}", t.phi_rad, phi_approx);
    // body rates are the heading rate resolved in body axes
    let rate = (t.p_radps.powi(2) + t.q_radps.powi(2) + t.r_radps.powi(2)).sqrt();
    assert!((rate - w).abs() < 1e-12);

    let p = trim(
        &a,
        &TrimRequest {
            speed_mps: 200.0,
            altitude_m: 3048.0,
            xcg_chord: 0.35,
            manoeuvre: Manoeuvre::PullUp { rate_radps: 0.05 },
        },
    )
    .expect("pull-up trim converges");
    let l =
        trim(&a, &TrimRequest { speed_mps: 200.0, altitude_m: 3048.0, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level })
            .expect("level trim");
    assert!(p.residual < 1e-9);
    assert!(p.alpha_rad > l.alpha_rad, "a pull-up needs more alpha than level flight");
    assert!(p.elevator_deg < l.elevator_deg, "and more nose-up (negative) elevator");
}

#[test]
fn impossible_or_invalid_trims_are_refused_with_a_reason() {
    let a = Airframe::f16();
    let slow =
        trim(&a, &TrimRequest { speed_mps: 10.0, altitude_m: 0.0, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level });
    assert!(slow.unwrap_err().to_string().contains("speed"));
    let nan =
        trim(&a, &TrimRequest { speed_mps: f64::NAN, altitude_m: 0.0, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level });
    assert!(nan.is_err());
}

#[test]
fn trim_refuses_a_solution_beyond_full_throttle_and_trim_unconstrained_returns_it() {
    use sim_bridge::trim::{trim_unconstrained, TrimError};
    let a = Airframe::f16();
    let req = TrimRequest {
        speed_mps: 502.0 * FT,
        altitude_m: 0.0,
        xcg_chord: 0.3,
        manoeuvre: Manoeuvre::PullUp { rate_radps: 0.3 },
    };
    // what the simulator, the daemon and the scenarios call: still an error
    match trim(&a, &req) {
        Err(TrimError::NoConvergence { reason, residual, .. }) => {
            assert!(reason.contains("throttle outside 0..1"), "{reason}");
            assert!(residual < 1e-9);
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    let t = trim_unconstrained(&a, &req).expect("the equilibrium exists");
    assert!(!t.feasible);
    assert!((t.throttle - 1.023).abs() <= 2e-3, "throttle {} (the book prints 1.023)", t.throttle);
    // a feasible one is the same either way
    let level = TrimRequest { manoeuvre: Manoeuvre::Level, ..req };
    assert_eq!(trim(&a, &level).expect("level"), trim_unconstrained(&a, &level).expect("level"));
    assert!(trim(&a, &level).expect("level").feasible);
}
