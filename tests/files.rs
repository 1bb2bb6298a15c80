//! Scenario and parameter files: refusals with file and line, and the setpoint program.
use cfbs::control::aircraft::AircraftSettings;
use cfbs::params;
use cfbs::scenario::Scenario;

const PAPER: &str = include_str!("../params/scenarios/paper.toml");

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).expect("needle") + 1
}

#[test]
fn the_paper_scenario_program_holds_each_channel_until_changed() {
    let s = Scenario::parse(PAPER, "paper.toml").expect("valid");
    assert_eq!(s.duration_s, 20.0);
    assert_eq!(s.plant.controller_aero_scale, 2.0);
    let at = |t: f64| s.setpoint_at(t);
    let deg = f64::to_degrees;
    assert!((deg(at(0.5).alpha_rad) - 0.5).abs() < 1e-12);
    assert!((deg(at(1.0).alpha_rad) - 3.0).abs() < 1e-12);
    assert!((deg(at(5.0).mu_rad) - 20.0).abs() < 1e-12 && (deg(at(5.0).alpha_rad) - 3.0).abs() < 1e-12);
    assert!((deg(at(9.0).mu_rad) + 20.0).abs() < 1e-12);
    assert!((deg(at(12.0).alpha_rad) - 0.5).abs() < 1e-12);
    assert_eq!(at(15.0).mu_rad, 0.0);
    assert_eq!(at(15.0).beta_rad, 0.0);
    assert_eq!(at(15.0).airspeed_mps, 238.9);
}

fn refused(text: &str) -> (usize, String) {
    let e = Scenario::parse(text, "s.toml").expect_err("refused");
    (e.line().expect("line"), e.to_string())
}

#[test]
fn bad_scenarios_are_refused_with_file_and_line() {
    // unknown key
    let bad = PAPER.replacen("alpha_deg = 3.0", "alpha_dg = 3.0", 1);
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "alpha_dg"));
    assert!(msg.starts_with("s.toml:") && msg.contains("alpha_dg"), "{msg}");
    // non-increasing time
    let bad = PAPER.replacen("t = 8.0", "t = 1.5", 1);
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "t = 1.5"));
    assert!(msg.contains("increase"), "{msg}");
    // non-finite value
    let bad = PAPER.replacen("mu_deg = 20.0", "mu_deg = nan", 1);
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "mu_deg = nan"));
    assert!(msg.contains("finite"), "{msg}");
    // a wrong type
    let bad = PAPER.replacen("disturbance = true", "disturbance = \"yes\"", 1);
    let (line, _) = refused(&bad);
    assert_eq!(line, line_of(&bad, "disturbance = \"yes\""));
    // out of range
    let bad = PAPER.replacen("alpha_deg = 3.0", "alpha_deg = 60.0", 1);
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "alpha_deg = 60.0"));
    assert!(msg.contains("outside"), "{msg}");
}

#[test]
fn parameter_files_are_refused_with_file_line_and_reason() {
    let base = AircraftSettings::default();
    // a typo, with a suggestion
    let text = "CFBS_K1_A = 9.0\nCFBS_K2_QQ = 20.0\n";
    let e = params::parse_onto(text, "p.toml", &base).expect_err("typo");
    assert_eq!(e.line(), Some(2));
    assert!(e.to_string().contains("did you mean CFBS_K2_Q"), "{e}");
    // a wrong type
    let e = params::parse_onto("CFBS_K1_A = \"fast\"\n", "p.toml", &base).expect_err("type");
    assert_eq!(e.line(), Some(1));
    assert!(e.to_string().contains("takes a number"), "{e}");
    // out of range
    let e = params::parse_onto("\n\nCFBS_K2_Q = 1000.0\n", "p.toml", &base).expect_err("range");
    assert_eq!(e.line(), Some(3));
    assert!(e.to_string().contains("outside its range"), "{e}");
    // a choice that is not a whole number
    let e = params::parse_onto("CFBS_PF_ORDER = 1.5\n", "p.toml", &base).expect_err("integer");
    assert!(e.to_string().contains("whole number"), "{e}");
    // each value valid, together not
    let e =
        params::parse_onto("ENV_VEL_MIN = 250.0\nENV_VEL_MAX = 200.0\n", "p.toml", &base).expect_err("inconsistent");
    assert!(e.to_string().contains("ENV_VEL_MIN"), "{e}");
    // a good file applies exactly what it says and keeps the rest
    let s = params::parse_onto("CFBS_K1_A = 9.0\nSURF_LIM_AIL = 20\nCFBS_SAT_COMP = false\n", "p.toml", &base)
        .expect("valid");
    assert_eq!(s.k1[0], 9.0);
    assert!((s.surface_limit[0] - 20f64.to_radians()).abs() < 1e-15);
    assert!(!s.saturation_compensation);
    assert_eq!(s.k2, base.k2);
}

#[test]
fn set_assignments_are_validated_like_the_file() {
    let mut s = AircraftSettings::default();
    params::assign(&mut s, "CFBS_K1_A=7.5").expect("valid");
    assert_eq!(s.k1[0], 7.5);
    for bad in ["CFBS_K1_A", "CFBS_K1_A=abc", "CFBS_K1_A=nan", "NOPE=1", "CFBS_K1_A=-1"] {
        let before = s;
        assert!(params::assign(&mut s, bad).is_err(), "{bad}");
        assert_eq!(s, before, "nothing half-applied by {bad}");
    }
}

#[test]
fn the_table_is_well_formed() {
    let t = params::table();
    let mut names = std::collections::HashSet::new();
    for d in t {
        assert!(d.name.len() <= 16, "{} is longer than a MAVLink param_id", d.name);
        assert!(names.insert(d.name), "duplicate {}", d.name);
        assert!(d.min <= d.max, "{}", d.name);
        let v = d.default_value();
        assert!(d.check(v).is_ok(), "default of {} is out of its own range: {v}", d.name);
        assert!(!d.doc.is_empty());
    }
    // every Ξ diagonal entry of both networks is a parameter
    assert_eq!(t.iter().filter(|d| d.name.starts_with("CFBS_XI1_")).count(), cfbs::control::aircraft::NODES);
    assert_eq!(t.iter().filter(|d| d.name.starts_with("CFBS_XI2_")).count(), cfbs::control::aircraft::NODES);
    // round trip through the rendered file
    let text = params::render(&AircraftSettings::paper(), "test");
    assert_eq!(params::parse_onto(&text, "x", &AircraftSettings::default()).expect("valid"), AircraftSettings::paper());
}
