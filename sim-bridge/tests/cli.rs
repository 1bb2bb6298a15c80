//! The `sim-bridge` binary, run as a user would.
use std::process::Command;

fn sim_bridge(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sim-bridge")).args(args).output().expect("run sim-bridge");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s).expect("valid JSON")
}

#[test]
fn trim_json_prints_the_published_trim() {
    let (code, out, err) = sim_bridge(&["trim", "--speed", "153.0096", "--altitude", "0", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    for k in [
        "throttle",
        "elevator_deg",
        "aileron_deg",
        "rudder_deg",
        "alpha_rad",
        "beta_rad",
        "phi_rad",
        "theta_rad",
        "p_radps",
        "q_radps",
        "r_radps",
        "power_pct",
        "residual",
    ] {
        assert!(v[k].is_f64(), "missing {k} in {out}");
    }
    assert!((v["throttle"].as_f64().unwrap_or(0.0) - 0.1385).abs() <= 1e-4);
    assert!((v["elevator_deg"].as_f64().unwrap_or(0.0) + 0.7588).abs() <= 3e-4);
    assert!((v["alpha_rad"].as_f64().unwrap_or(0.0) - 0.03691).abs() <= 5e-5);
}

#[test]
fn derivatives_at_the_trim_point_are_zero_and_bad_input_is_refused() {
    let (_, out, _) = sim_bridge(&["trim", "--speed", "153.0096", "--altitude", "0", "--json"]);
    let t = json(&out);
    let dir = tempfile::tempdir().expect("tempdir");
    let input = dir.path().join("state.json");
    let f = |k: &str| t[k].as_f64().expect("number");
    let state = serde_json::json!({
        "vt_mps": 153.0096, "alpha_rad": f("alpha_rad"), "beta_rad": f("beta_rad"),
        "phi_rad": 0.0, "theta_rad": f("theta_rad"), "psi_rad": 0.0,
        "p_radps": 0.0, "q_radps": 0.0, "r_radps": 0.0,
        "north_m": 0.0, "east_m": 0.0, "alt_m": 0.0, "power_pct": f("power_pct"),
        "throttle": f("throttle"), "elevator_deg": f("elevator_deg"),
        "aileron_deg": f("aileron_deg"), "rudder_deg": f("rudder_deg"), "xcg": 0.35
    });
    std::fs::write(&input, state.to_string()).expect("write");
    let (code, out, err) = sim_bridge(&["derivatives", "--input", input.to_str().expect("utf8")]);
    assert_eq!(code, 0, "{err}");
    let d = json(&out);
    for k in [
        "vt_mps_dot",
        "alpha_rad_dot",
        "beta_rad_dot",
        "p_radps_dot",
        "q_radps_dot",
        "r_radps_dot",
        "alt_m_dot",
        "power_pct_dot",
    ] {
        assert!(d[k].as_f64().expect(k).abs() < 1e-9, "{k} = {}", d[k]);
    }
    assert!((d["north_m_dot"].as_f64().expect("north") - 153.0096).abs() < 1e-9);

    // an elevator step pitches the nose: q̇ responds with the right sign (positive el = nose down)
    let mut s2 = state.clone();
    s2["elevator_deg"] = serde_json::json!(f("elevator_deg") + 1.0);
    std::fs::write(&input, s2.to_string()).expect("write");
    let (_, out, _) = sim_bridge(&["derivatives", "--input", input.to_str().expect("utf8")]);
    assert!(json(&out)["q_radps_dot"].as_f64().expect("q") < -0.1);

    // a typo in a key: refused with the file and a line
    let bad = state.to_string().replace("\"xcg\"", "\"xgc\"");
    std::fs::write(&input, bad).expect("write");
    let (code, _, err) = sim_bridge(&["derivatives", "--input", input.to_str().expect("utf8")]);
    assert_eq!(code, 1);
    assert!(err.contains("state.json") && err.contains("xgc") && err.contains("line 1"), "{err}");
    // a missing file
    let (code, _, err) = sim_bridge(&["derivatives", "--input", "/nonexistent/state.json"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read"), "{err}");
}

#[test]
fn fly_json_holds_the_trim_and_bad_arguments_fail_with_a_message() {
    let (code, out, err) = sim_bridge(&["fly", "--seconds", "2", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    assert!((v["t_s"].as_f64().expect("t") - 2.0).abs() < 1e-9);
    assert!((v["state"]["vt_mps"].as_f64().expect("vt") - 238.9).abs() < 0.1);
    assert!((v["state"]["alt_m"].as_f64().expect("alt") - 3048.0).abs() < 1.0);

    let (code, _, err) = sim_bridge(&["fly", "--seconds", "-1"]);
    assert_eq!(code, 1);
    assert!(err.contains("--seconds"), "{err}");
    let (code, _, err) = sim_bridge(&["trim", "--speed", "abc", "--altitude", "0"]);
    assert_eq!(code, 2, "clap usage error");
    assert!(err.contains("invalid value"), "{err}");
    let (code, _, err) = sim_bridge(&["--airframe", "/nonexistent.toml", "trim", "--speed", "150", "--altitude", "0"]);
    assert_eq!(code, 1);
    assert!(err.contains("/nonexistent.toml"), "{err}");
}

#[test]
fn an_infeasible_trim_prints_its_solution_marked_infeasible_and_exits_3() {
    // Stevens & Lewis Table 3.6-3, pull-up column: 502 ft/s at sea level, c.g. 0.3, pitch
    // rate 0.3 rad/s; the book prints throttle 1.023 (beyond full throttle).
    let args = ["trim", "--speed", "153.0096", "--altitude", "0", "--xcg", "0.3", "--pull-up-rate", "0.3"];
    let (code, out, err) = sim_bridge(&[&args[..], &["--json"]].concat());
    assert_eq!(code, 3, "{err}");
    let v = json(&out);
    assert_eq!(v["feasible"], serde_json::Value::Bool(false), "{out}");
    let throttle = v["throttle"].as_f64().expect("throttle");
    // 1.0240 here against the printed 1.023 (the level trim, too, differs from the book in the
    // last printed digit: tests/trim.rs)
    assert!((throttle - 1.023).abs() <= 2e-3, "throttle {throttle}");
    assert!(v["residual"].as_f64().expect("residual") < 1e-9);
    assert!((v["q_radps"].as_f64().expect("q") - 0.3).abs() < 1e-12);
    assert!(err.contains("infeasible"), "{err}");
    // the text form says so too, with the same exit code
    let (code, out, _) = sim_bridge(&args);
    assert_eq!(code, 3);
    assert!(out.contains("INFEASIBLE: throttle 1.02"), "{out}");
    // a feasible trim says "feasible": true and exits 0
    let (code, out, err) = sim_bridge(&["trim", "--speed", "153.0096", "--altitude", "0", "--json"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(json(&out)["feasible"], serde_json::Value::Bool(true));
}
