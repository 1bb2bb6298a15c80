//! `cfbs tune`, run as a user would: the real binary on a tiny campaign in a temporary folder
//! (one 3 s scenario, 3 draws), one round over one parameter, so each case takes well under a
//! second.

use std::path::{Path, PathBuf};
use std::process::Command;

/// A short scenario with steps on every channel.
const SCENARIO: &str = r#"
name = "short"
duration_s = 3.0
[plant]
controller_aero_scale = 1.0
[[command]]
t = 0.0
alpha_deg = 0.5
beta_deg = 0.0
mu_deg = 0.0
[[command]]
t = 0.5
alpha_deg = 3.0
beta_deg = 1.0
mu_deg = 20.0
"#;

/// 3 runs over the nominal model's error, delay and noise.
const CAMPAIGN: &str = r#"
name = "tiny"
seed = 3
draws = 3
scenarios = ["short.toml"]
controllers = ["cfbs", "pid"]
[vary]
controller_aero_scale = { log_uniform = [0.5, 2.0] }
state_delay_s = { uniform = [0.0, 0.02], step = 0.005 }
noise_rate_degps = { uniform = [0.0, 0.2] }
"#;

fn setup() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(dir.path().join("short.toml"), SCENARIO).expect("write scenario");
    let path = dir.path().join("tiny.toml");
    std::fs::write(&path, CAMPAIGN).expect("write campaign");
    (dir, path)
}

fn cfbs(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cfbs")).current_dir(dir).args(args).output().expect("run cfbs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(out: &str) -> serde_json::Value {
    serde_json::from_str(out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn cfbs_tune_writes_a_file_that_loads_costs_no_more_than_the_start_and_repeats_byte_for_byte_whatever_jobs() {
    let (dir, _) = setup();
    let args = |out: &'static str, jobs: &'static str| {
        ["tune", "tiny.toml", "--rounds", "1", "--tune", "CFBS_K2_Q", "--jobs", jobs, "--out", out, "--json"]
    };
    let (code, out, err) = cfbs(dir.path(), &args("a.toml", "2"));
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    let (start, last) = (v["start_cost"].as_f64().expect("start"), v["final_cost"].as_f64().expect("final"));
    let n = v["start"]["runs"].as_f64().expect("runs");
    let d0 = v["start"]["departed"].as_f64().expect("departed");
    assert!((start - (100.0 * d0 / n + 1.0)).abs() < 1e-12, "the start costs 100 d0/n + 1: {start}");
    assert!(last <= start, "{last} > {start}");
    assert_eq!(v["evaluations"], 3, "the start and x2, /2");
    assert_eq!(v["budget"], 3);
    assert_eq!(v["values"]["CFBS_K2_Q"]["start"], 24.0);
    for k in ["alpha", "beta", "mu"] {
        assert!(v["final"]["rms_ref_deg"][k]["p95"].as_f64().expect("p95") > 0.0);
    }
    assert!(err.contains("CFBS_K2_Q = 48") && err.contains("CFBS_K2_Q = 12"), "one line per evaluation: {err}");

    let (code, _, err) = cfbs(dir.path(), &["params", "check", "a.toml"]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(dir.path().join("a.toml")).expect("read");
    let tuned = v["values"]["CFBS_K2_Q"]["final"].as_f64().expect("final value");
    let s = cfbs::params::load(&dir.path().join("a.toml")).expect("loads");
    assert_eq!(s.k2[1], tuned);
    for want in ["campaign `tiny`", "fingerprint ", "cost = 100 x departed/runs", "CFBS_K2_Q: 24 -> "] {
        assert!(text.contains(want), "header lacks {want:?}:\n{text}");
    }

    // the same inputs: the same bytes, whatever --jobs
    let (code, out2, err) = cfbs(dir.path(), &args("b.toml", "1"));
    assert_eq!(code, 0, "{err}");
    let b = std::fs::read_to_string(dir.path().join("b.toml")).expect("read");
    assert_eq!(text, b, "two runs of the same command differ");
    let (code, _, err) = cfbs(dir.path(), &args("b2.toml", "2"));
    assert_eq!(code, 0, "{err}");
    assert_eq!(text, std::fs::read_to_string(dir.path().join("b2.toml")).expect("read"), "--jobs 2 twice differ");
    let mut v2 = json(&out2);
    v2["out"] = v["out"].clone();
    assert_eq!(v, v2);

    // the campaign runner flies it
    let (code, _, err) =
        cfbs(dir.path(), &["campaign", "run", "tiny.toml", "--params", "a.toml", "--jobs", "1", "--out", "c"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn pid_tune_moves_one_gain_and_the_campaign_flies_the_tuned_pid() {
    let (dir, _) = setup();
    let (code, out, err) = cfbs(
        dir.path(),
        &[
            "tune",
            "tiny.toml",
            "--controller",
            "pid",
            "--rounds",
            "1",
            "--tune",
            "PID_RATE_P_Q",
            "--jobs",
            "1",
            "--json",
        ],
    );
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    assert_eq!(v["controller"], "pid");
    assert!(v["final_cost"].as_f64() <= v["start_cost"].as_f64());
    assert_eq!(v["values"]["PID_RATE_P_Q"]["start"], 0.4995);
    let tuned = v["values"]["PID_RATE_P_Q"]["final"].as_f64().expect("final");
    let path = dir.path().join("tuned.toml");
    let (s, pid) = cfbs::params::load_with_pid(&path).expect("the default --out loads");
    assert_eq!(pid.rate_p[1], tuned);
    assert_eq!(s, cfbs::control::aircraft::AircraftSettings::default(), "the cfbs settings are the start's");
    let (code, _, err) = cfbs(dir.path(), &["params", "check", "tuned.toml"]);
    assert_eq!(code, 0, "{err}");

    // --budget caps the evaluations: the start and one candidate
    let (code, out, err) = cfbs(
        dir.path(),
        &[
            "tune",
            "tiny.toml",
            "--controller",
            "pid",
            "--tune",
            "PID_RATE_P_Q",
            "--budget",
            "2",
            "--out",
            "b.toml",
            "--json",
        ],
    );
    assert_eq!(code, 0, "{err}");
    let b = json(&out);
    assert_eq!((b["evaluations"].as_u64(), b["budget"].as_u64()), (Some(2), Some(2)), "{out}");

    // campaign run --params carries the PID gains: the pid figures move, the cfbs ones do not
    let run = |params: Option<&str>, out: &str| {
        let mut args = vec!["campaign", "run", "tiny.toml", "--jobs", "1", "--json", "--out", out];
        args.extend(params.map(|p| ["--params", p]).into_iter().flatten());
        let (code, out, err) = cfbs(dir.path(), &args);
        assert_eq!(code, 0, "{err}");
        json(&out)
    };
    let (base, with) = (run(None, "base"), run(Some("tuned.toml"), "with"));
    assert_eq!(base["controllers"]["cfbs"], with["controllers"]["cfbs"]);
    if tuned != 0.4995 {
        assert_ne!(base["controllers"]["pid"], with["controllers"]["pid"]);
    }
}

#[test]
fn indi_tune_flies_indi_and_its_file_flies_the_indi_baseline() {
    let (dir, _) = setup();
    let tune = |controller: &str, out: &str| {
        let args = [
            "tune",
            "tiny.toml",
            "--controller",
            controller,
            "--rounds",
            "1",
            "--tune",
            "CFBS_K2_Q",
            "--jobs",
            "1",
            "--out",
            out,
            "--json",
        ];
        let (code, out, err) = cfbs(dir.path(), &args);
        assert_eq!(code, 0, "{err}");
        json(&out)
    };
    let (indi, cf) = (tune("indi", "indi.toml"), tune("cfbs", "cfbs.toml"));
    assert_eq!(indi["controller"], "indi");
    assert!(indi["final_cost"].as_f64() <= indi["start_cost"].as_f64());
    // the same start settings, flown by another controller: other figures
    assert_ne!(indi["start"], cf["start"], "indi tuning flew the cfbs");
    let tuned = indi["values"]["CFBS_K2_Q"]["final"].as_f64().expect("final");
    let s = cfbs::params::load_with_pid(&dir.path().join("indi.toml")).expect("the file loads").0;
    assert_eq!(s.k2[1], tuned);

    // the file flies the INDI baseline: with it the indi figures move (when the gain moved)
    let run = |params: Option<&str>, out: &str| {
        let mut args = vec!["scenario", "run", "short.toml", "--baseline", "indi", "--json", "--out", out];
        args.extend(params.map(|p| ["--params", p]).into_iter().flatten());
        let (code, out, err) = cfbs(dir.path(), &args);
        assert_eq!(code, 0, "{err}");
        json(&out)
    };
    if tuned != cfbs::control::aircraft::AircraftSettings::default().k2[1] {
        assert_ne!(run(None, "base")["baselines"], run(Some("indi.toml"), "with")["baselines"]);
    }
}

#[test]
fn refusals_exit_non_zero_and_write_nothing() {
    let (dir, _) = setup();
    std::fs::write(dir.path().join("bad.toml"), "name = \"bad\"\nseed = 1\nscenarios = [\"nope.toml\"]\n")
        .expect("write");
    let before = files_in(dir.path());
    let cases: &[(&[&str], &str)] = &[
        (&["--tune", "CFBS_NOPE"], "CFBS_NOPE"),
        (&["--tune", "PID_RATE_P_Q"], "--controller pid"),
        (&["--controller", "pid", "--tune", "CFBS_K2_Q"], "cfbs controller"),
        (&["--tune", "CFBS_NN_INPUT"], "not a numeric parameter"),
        (&["--controller", "pid", "--tune", "PID_RATE_I_Q"], "cannot leave 0"),
        (&["--rounds", "0"], "--rounds"),
        (&["--budget", "0"], "--budget"),
        (&["--out", "missing/t.toml"], "missing"),
        (&["--out", "short.toml/t.toml"], "short.toml"),
    ];
    for (extra, want) in cases {
        let mut args = vec!["tune", "tiny.toml", "--rounds", "1", "--jobs", "1"];
        args.extend_from_slice(extra);
        let (code, _, err) = cfbs(dir.path(), &args);
        assert_ne!(code, 0, "{extra:?} was accepted");
        assert!(err.contains(want), "{extra:?}: {err}");
    }
    for campaign in ["bad.toml", "absent.toml"] {
        let (code, _, err) = cfbs(dir.path(), &["tune", campaign, "--rounds", "1", "--tune", "CFBS_K2_Q"]);
        assert_ne!(code, 0, "{campaign} was accepted");
        assert!(err.contains(campaign) || err.contains("nope.toml"), "{campaign}: {err}");
    }
    assert_eq!(files_in(dir.path()), before, "a refusal wrote something");

    // a read-only folder (root writes anyway: then there is nothing to refuse)
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).expect("mkdir");
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).expect("chmod");
        if std::fs::write(ro.join("probe"), b"").is_err() {
            let (code, _, err) =
                cfbs(dir.path(), &["tune", "tiny.toml", "--rounds", "1", "--tune", "CFBS_K2_Q", "--out", "ro/t.toml"]);
            assert_ne!(code, 0);
            assert!(err.contains("ro/t.toml"), "{err}");
            assert!(files_in(&ro).is_empty());
        }
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).expect("chmod back");
    }
}

#[test]
fn parameter_files_carry_pid_gains_checked_like_the_table() {
    use cfbs::control::aircraft::AircraftSettings;
    use cfbs::control::pid::PidSettings;
    use cfbs::params;
    let (a, p) = (AircraftSettings::default(), PidSettings::default());
    let (s, pid) =
        params::parse_onto_with_pid("CFBS_K2_Q = 9.0\nPID_RATE_P_Q = 0.3\n", "p.toml", &a, &p).expect("valid");
    assert_eq!((s.k2[1], pid.rate_p[1]), (9.0, 0.3));
    for (text, want) in [
        ("\nPID_RATE_P_Q = -1.0\n", "p.toml:2: PID_RATE_P_Q = -1 is outside its range"),
        ("PID_RATE_P_Q = true\n", "takes a number"),
        ("PID_RATE_P_X = 0.2\n", "did you mean PID_RATE_P_"),
    ] {
        let e = params::parse_onto_with_pid(text, "p.toml", &a, &p).expect_err(text).to_string();
        assert!(e.contains(want), "{text}: {e}");
    }
    // the controller-only reader accepts the same file (the daemon flies the CFBS)
    assert_eq!(params::parse_onto("PID_RATE_P_Q = 0.3\n", "p.toml", &a).expect("accepted"), a);
    let (mut s, mut pid) = (a, p);
    params::assign_with_pid(&mut s, &mut pid, "PID_ANG_P_A=12").expect("--set a PID gain");
    assert_eq!(pid.angle_p[0], 12.0);
    assert!(params::assign_with_pid(&mut s, &mut pid, "PID_ANG_P_A=x").is_err());
    // a complete file with both tables reads back exactly
    let text = params::render_with_pid(&s, &pid, "t");
    assert_eq!(params::parse_onto_with_pid(&text, "r.toml", &a, &p).expect("round trip"), (s, pid));
}
