//! The airframe file: loading, table look-ups at breakpoints, and refusals with line numbers.
use std::io::Write;

use sim_bridge::airframe::{Airframe, F16_TOML};

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).expect("needle present") + 1
}

#[test]
fn the_bundled_file_loads_from_disk_and_equals_the_embedded_copy() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/airframes/f16.toml");
    let a = Airframe::load(&path).expect("bundled airframe loads");
    assert_eq!(a, Airframe::f16());
    assert_eq!(a.name, "f16");
}

#[test]
fn table_lookups_at_breakpoints_return_the_filed_values() {
    let a = Airframe::f16();
    let ad = &a.aero;
    // CX(el = -24, alpha = -10) = -0.099 and CX(el = 12, alpha = 45) = 0.091 (the file's corners)
    assert_eq!(ad.cx.eval(-24.0, -10.0), -0.099);
    assert_eq!(ad.cx.eval(12.0, 45.0), 0.091);
    // CM(el = 0, alpha = 20) = 0.006
    assert_eq!(ad.cm.eval(0.0, 20.0), 0.006);
    // CZ0(alpha = 5) = -0.416 (the transcription check of f16-checks.md)
    assert_eq!(ad.cz0.eval(5.0), -0.416);
    // Morelli corrections
    assert_eq!(ad.damping.cyp.eval(45.0), -0.227);
    assert_eq!(ad.damping.cmq.eval(-5.0), -5.40);
    // every breakpoint of every 2-D table returns its entry
    for t in [&ad.cx, &ad.cm, &ad.cl, &ad.cn, &ad.dlda, &ad.dldr, &ad.dnda, &ad.dndr] {
        for r in 0..t.rows.len {
            for c in 0..t.cols.len {
                assert_eq!(t.eval(t.rows.at(r), t.cols.at(c)), t.values[r * t.cols.len + c]);
            }
        }
    }
    // thrust: mil at 10000 ft (3048 m), Mach 0.6 = 9839 lbf
    let mil = a.engine.mil_n.eval(3048.0, 0.6);
    assert!((mil - 9839.0 * 4.448_221_615_260_5).abs() < 1e-5);
}

fn refused(text: &str) -> (usize, String) {
    let e = Airframe::parse(text, "bad.toml").expect_err("refused");
    let msg = e.to_string();
    assert!(msg.starts_with("bad.toml:"), "{msg}");
    (e.line().expect("a line number"), msg)
}

#[test]
fn a_row_of_the_wrong_length_is_refused_with_its_line() {
    let row = "[-0.048, -0.038, -0.040, -0.021, 0.016, 0.083, 0.127, 0.137, 0.162, 0.177, 0.179, 0.167],";
    assert!(F16_TOML.contains(row), "the CX row of el = -12");
    let bad = F16_TOML.replacen(row, "[-0.048, -0.038, -0.040, -0.021, 0.016],", 1);
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "[-0.048, -0.038, -0.040, -0.021, 0.016],"));
    assert!(msg.contains("cx") && msg.contains("row 1 has 5 values"), "{msg}");
}

#[test]
fn non_monotone_or_non_uniform_breakpoints_are_refused_with_their_line() {
    let axis = "elevator_deg = [-24.0, -12.0, 0.0, 12.0, 24.0]";
    let bad = F16_TOML.replacen(axis, "elevator_deg = [-24.0, -12.0, 12.0, 0.0, 24.0]", 1);
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "elevator_deg = [-24.0"));
    assert!(msg.contains("strictly increasing"), "{msg}");

    let bad = F16_TOML.replacen(axis, "elevator_deg = [-24.0, -12.0, 0.0, 10.0, 24.0]", 1);
    let (_, msg) = refused(&bad);
    assert!(msg.contains("uniformly spaced"), "{msg}");
}

#[test]
fn syntax_errors_unknown_keys_bad_values_and_unknown_axes_are_refused_with_their_line() {
    // TOML syntax
    let bad = F16_TOML.replacen("span_m = 9.144", "span_m = 9.144.1", 1);
    let (line, _) = refused(&bad);
    assert_eq!(line, line_of(&bad, "span_m = 9.144.1"));
    // unknown key (a typo)
    let bad = F16_TOML.replacen("span_m = 9.144", "spam_m = 9.144", 1);
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "spam_m"));
    assert!(msg.contains("spam_m"), "{msg}");
    // a negative mass
    let bad = F16_TOML.replacen("mass_kg = 9299", "mass_kg = -9299", 1);
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "mass_kg = -9299"));
    assert!(msg.contains("mass_kg must be > 0"), "{msg}");
    // a table naming an axis that does not exist
    let cm_at = F16_TOML.find("[aero.cm]").expect("cm table");
    let mut bad = F16_TOML.to_string();
    let off = cm_at + bad[cm_at..].find("rows = \"elevator_deg\"").expect("rows");
    bad.replace_range(off..off + "rows = \"elevator_deg\"".len(), "rows = \"elevatr_deg\"");
    let (line, msg) = refused(&bad);
    assert_eq!(line, line_of(&bad, "elevatr_deg"));
    assert!(msg.contains("unknown axis \"elevatr_deg\""), "{msg}");
    // a missing table
    let bad = F16_TOML.replacen("[aero.dndr]", "[aero.dndr_old]", 1);
    let (_, msg) = refused(&bad);
    assert!(msg.contains("dndr"), "{msg}");
}

#[test]
fn a_missing_file_is_an_io_error_naming_the_path() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("nope.toml");
    let e = Airframe::load(&p).expect_err("missing");
    assert!(e.to_string().contains("nope.toml") && e.line().is_none());
    // and a real broken file on disk reports its own path and line
    let p = dir.path().join("broken.toml");
    let mut f = std::fs::File::create(&p).expect("create");
    f.write_all(F16_TOML.replacen("gamma_air = 1.4", "gamma_air = \"1.4\"", 1).as_bytes()).expect("write");
    let e = Airframe::load(&p).expect_err("broken");
    assert!(e.to_string().contains("broken.toml:"), "{e}");
}
