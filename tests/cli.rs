//! The `cfbs` binary, run as a user would.
use std::process::Command;

fn cfbs(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cfbs"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("run cfbs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn scenario_run_json_has_the_documented_fields_and_baselines() {
    let (code, out, err) = cfbs(&["scenario", "run", "params/scenarios/paper.toml", "--json", "--baseline", "all"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("one JSON object");
    assert_eq!(v["scenario"], "paper");
    assert_eq!(v["duration_s"], 20.0);
    for k in ["alpha", "beta", "mu"] {
        assert!(v["rms_deg"][k].as_f64().expect("rms") > 0.0);
        assert!(v["max_abs_deg"][k].is_f64());
        assert!(v["delta1_nrmse_channels"][k].is_f64());
    }
    assert!(v["saturation_fraction"].is_f64() && v["delta1_nrmse"].is_f64());
    assert_eq!(v["diverged"], false);
    for b in ["no-nn", "exact-model", "pid"] {
        assert!(v["baselines"][b]["rms_deg"]["alpha"].is_f64(), "baseline {b} in {out}");
    }
    // --set changes the run; the paper file reproduces the paper
    let (_, out2, _) = cfbs(&["scenario", "run", "params/scenarios/paper.toml", "--json", "--set", "CFBS_K1_A=6"]);
    let v2: serde_json::Value = serde_json::from_str(&out2).expect("json");
    assert_ne!(v2["rms_deg"]["alpha"], v["rms_deg"]["alpha"]);
    assert_eq!(v2["baselines"], serde_json::json!({}));
}

#[test]
fn scenario_run_out_writes_the_csv_and_the_plots() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out_dir = dir.path().join("run");
    let (code, out, err) = cfbs(&[
        "scenario",
        "run",
        "params/scenarios/paper.toml",
        "--params",
        "params/paper.toml",
        "--out",
        out_dir.to_str().expect("utf8"),
        "--baseline",
        "no-nn",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("no-nn"), "{out}");
    let csv = std::fs::read_to_string(out_dir.join("trace.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 4001, "header + 4000 steps");
    for png in ["tracking.png", "error_delta1.png", "delta1_estimate.png", "surfaces.png"] {
        let bytes = std::fs::read(out_dir.join(png)).expect(png);
        assert!(bytes.starts_with(b"\x89PNG"), "{png}");
        assert!(out_dir.join("no-nn").join(png).exists(), "baseline {png}");
    }
}

#[test]
fn bad_input_exits_1_with_a_clear_message() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("bad.toml");
    std::fs::write(&p, "CFBS_K1_A = 8.0\nCFBS_K2_Q = -3.0\n").expect("write");
    let (code, _, err) = cfbs(&["params", "check", p.to_str().expect("utf8")]);
    assert_eq!(code, 1);
    assert!(err.contains("bad.toml:2:") && err.contains("CFBS_K2_Q"), "{err}");
    let (code, out, _) = cfbs(&["params", "check", "params/default.toml"]);
    assert_eq!(code, 0);
    assert!(out.contains("ok"));

    let (code, _, err) = cfbs(&["scenario", "run", "params/scenarios/paper.toml", "--set", "CFBS_K9=1"]);
    assert_eq!(code, 1);
    assert!(err.contains("unknown parameter CFBS_K9"), "{err}");
    let (code, _, err) = cfbs(&["scenario", "run", "/nonexistent.toml"]);
    assert_eq!(code, 1);
    assert!(err.contains("/nonexistent.toml"), "{err}");
    let (code, _, err) =
        cfbs(&["scenario", "run", "params/scenarios/paper.toml", "--params", p.to_str().expect("utf8")]);
    assert_eq!(code, 1);
    assert!(err.contains("bad.toml:2:"), "{err}");
}

#[test]
fn params_list_shows_every_parameter() {
    let (code, out, err) = cfbs(&["params", "list", "--json"]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<serde_json::Value> = serde_json::from_str(&out).expect("json");
    assert_eq!(rows.len(), cfbs::params::table().len());
    let k1 = rows.iter().find(|r| r["name"] == "CFBS_K1_A").expect("CFBS_K1_A");
    assert_eq!(k1["value"], k1["default"]);
    let (_, out, _) = cfbs(&["params", "list", "--params", "params/paper.toml", "--json"]);
    let rows: Vec<serde_json::Value> = serde_json::from_str(&out).expect("json");
    let k1 = rows.iter().find(|r| r["name"] == "CFBS_K1_A").expect("CFBS_K1_A");
    assert_eq!(k1["value"], 8.0);
}

#[test]
fn params_export_and_import_round_trip_through_ground_station_files() {
    let dir = tempfile::tempdir().expect("tempdir");
    for format in ["qgc", "mavproxy"] {
        let (code, text, err) = cfbs(&["params", "export", "--format", format, "--params", "params/paper.toml"]);
        assert_eq!(code, 0, "{err}");
        let gcs_file = dir.path().join(format!("paper.{format}"));
        std::fs::write(&gcs_file, &text).expect("write");
        // Into a copy of the defaults: afterwards it holds the paper's values, comments kept.
        let target = dir.path().join(format!("into-{format}.toml"));
        std::fs::copy(concat!(env!("CARGO_MANIFEST_DIR"), "/params/default.toml"), &target).expect("copy");
        let (code, _, err) =
            cfbs(&["params", "import", gcs_file.to_str().expect("utf-8"), "--into", target.to_str().expect("utf-8")]);
        assert_eq!(code, 0, "{err}");
        let imported = cfbs::params::load(&target).expect("loads");
        let paper = cfbs::params::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper.toml")))
            .expect("paper");
        for d in cfbs::params::table() {
            assert_eq!(d.get(&imported) as f32, d.get(&paper) as f32, "{format}: {}", d.name);
        }
    }
    // A typo in a QGC file: refused with its line, nothing written.
    let bad = dir.path().join("bad.params");
    std::fs::write(&bad, "# Onboard parameters\n1\t1\tCFBS_K1_AA\t3.0\t9\n").expect("write");
    let (code, _, err) = cfbs(&["params", "import", bad.to_str().expect("utf-8")]);
    assert_eq!(code, 1);
    assert!(err.contains("bad.params:2") && err.contains("CFBS_K1_A"), "{err}");
}
