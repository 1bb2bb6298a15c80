//! Campaigns: determinism across jobs, shards and merges, `show --run K`, resume, bad files.
//! Real files in a temporary folder, the real runner, the real binary for the CLI paths.

use std::path::{Path, PathBuf};
use std::process::Command;

use cfbs::campaign::{self, Campaign, CampaignOptions, Shard};
use cfbs::control::aircraft::AircraftSettings;

/// A short scenario (3 s) so a campaign of a dozen runs takes seconds.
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
mu_deg = 20.0
"#;

/// 1 scenario x a 2-point grid x 3 draws = 6 runs over grid, uniform, log-uniform and normal axes.
const CAMPAIGN: &str = r#"
name = "test"
seed = 7
draws = 3
scenarios = ["short.toml"]
controllers = ["cfbs", "pid"]
[vary]
controller_aero_scale = [0.75, 1.5]
state_delay_s = { uniform = [0.0, 0.02], step = 0.005 }
actuator_bandwidth_radps = { log_uniform = [10.0, 40.0] }
noise_rate_degps = { normal = [0.1, 0.05], min = 0.0, max = 0.2 }
speed_scale = { uniform = [0.9, 1.1] }
command_scale = { uniform = [0.8, 1.2] }
"#;

fn setup() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(dir.path().join("short.toml"), SCENARIO).expect("write scenario");
    let path = dir.path().join("test.toml");
    std::fs::write(&path, CAMPAIGN).expect("write campaign");
    (dir, path)
}

fn opts(out: &Path, jobs: usize, shard: Shard) -> CampaignOptions {
    CampaignOptions {
        settings: AircraftSettings::default(),
        pid: Default::default(),
        jobs,
        shard,
        out: out.to_path_buf(),
        resume: false,
        progress: false,
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn jobs_shards_and_merges_give_identical_outputs() {
    let (dir, path) = setup();
    let c = Campaign::load(&path).expect("campaign");
    assert_eq!(c.runs(), 6);
    let one = dir.path().join("jobs1");
    let two = dir.path().join("jobs2");
    campaign::run_campaign(&c, &opts(&one, 1, Shard::ALL)).expect("jobs 1");
    campaign::run_campaign(&c, &opts(&two, 2, Shard::ALL)).expect("jobs 2");
    for f in ["runs.jsonl", "summary.json", "summary.md"] {
        assert_eq!(read(&one.join(f)), read(&two.join(f)), "{f} differs between --jobs 1 and 2");
    }
    let records = campaign::read_records(&one.join("runs.jsonl"), false).expect("records");
    assert_eq!(records.len(), 12, "6 runs x 2 controllers");
    // the draws moved: six different delays/bandwidths, within their bounds
    let bw: Vec<f64> = records.iter().map(|r| r.values["actuator_bandwidth_radps"]).collect();
    assert!(bw.iter().all(|b| (10.0..=40.0).contains(b)));
    assert!(bw.windows(2).any(|w| w[0] != w[1]));
    for r in &records {
        let d = r.values["state_delay_s"];
        assert!((d / 0.005 - (d / 0.005).round()).abs() < 1e-9, "delay {d} not on its step");
        assert!(r.metrics.is_some(), "{r:?}");
    }

    // shards 0/2 and 1/2 on their own, merged: byte-identical to the single process
    let s0 = dir.path().join("s0");
    let s1 = dir.path().join("s1");
    campaign::run_campaign(&c, &opts(&s0, 1, Shard { index: 0, count: 2 })).expect("shard 0");
    campaign::run_campaign(&c, &opts(&s1, 2, Shard { index: 1, count: 2 })).expect("shard 1");
    let shard_runs: Vec<usize> =
        campaign::read_records(&s0.join("runs.jsonl"), false).expect("s0").iter().map(|r| r.run).collect();
    assert_eq!(shard_runs, vec![0, 0, 2, 2, 4, 4]);
    let merged = dir.path().join("merged");
    campaign::merge(&[s1.clone(), s0.clone()], &merged).expect("merge");
    for f in ["runs.jsonl", "summary.json", "summary.md"] {
        assert_eq!(read(&one.join(f)), read(&merged.join(f)), "{f}: merge differs from the single process");
    }

    // a missing shard, an overlap and another campaign are refused
    let e = campaign::merge(std::slice::from_ref(&s0), &dir.path().join("m2")).expect_err("missing runs");
    assert!(e.to_string().contains("3 of 6 runs are missing: 1, 3, 5"), "{e}");
    let e = campaign::merge(&[s0.clone(), s0.clone(), s1.clone()], &dir.path().join("m3")).expect_err("overlap");
    assert!(e.to_string().contains("more than one folder"), "{e}");
    let mut other = opts(&dir.path().join("other"), 2, Shard { index: 1, count: 2 });
    other.settings.k1 = [9.0; 3];
    campaign::run_campaign(&c, &other).expect("other settings");
    let e = campaign::merge(&[s0, dir.path().join("other")], &dir.path().join("m4")).expect_err("mixed");
    assert!(e.to_string().contains("not the same campaign"), "{e}");
}

#[test]
fn resume_flies_only_what_is_missing_and_refuses_another_campaign() {
    let (dir, path) = setup();
    let c = Campaign::load(&path).expect("campaign");
    let full = dir.path().join("full");
    campaign::run_campaign(&c, &opts(&full, 2, Shard::ALL)).expect("full");
    let all = read(&full.join("runs.jsonl"));

    // a killed run: 5 lines and a torn sixth
    let part = dir.path().join("part");
    std::fs::create_dir_all(&part).expect("dir");
    std::fs::copy(full.join("campaign.json"), part.join("campaign.json")).expect("meta");
    let lines: Vec<&str> = all.lines().collect();
    let mut torn = lines[..5].join("\n");
    torn.push('\n');
    torn.push_str(&lines[5][..lines[5].len() / 2]);
    std::fs::write(part.join("runs.jsonl"), &torn).expect("torn file");

    // without --resume an existing runs.jsonl is not overwritten
    let e = campaign::run_campaign(&c, &opts(&part, 2, Shard::ALL)).expect_err("exists");
    assert!(e.to_string().contains("--resume"), "{e}");
    let mut o = opts(&part, 2, Shard::ALL);
    o.resume = true;
    campaign::run_campaign(&c, &o).expect("resume");
    assert_eq!(read(&part.join("runs.jsonl")), all, "resumed output differs");
    assert_eq!(read(&part.join("summary.json")), read(&full.join("summary.json")));

    // resuming with other settings is refused
    let mut o = opts(&part, 2, Shard::ALL);
    o.resume = true;
    o.settings.k2 = [20.0; 3];
    let e = campaign::run_campaign(&c, &o).expect_err("other settings");
    assert!(e.to_string().contains("resume needs the same campaign"), "{e}");
}

fn cfbs(args: &[&str], envs: &[(&str, &str)]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cfbs"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .envs(envs.iter().copied())
        .output()
        .expect("run cfbs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn show_prints_a_scenario_file_that_flies_to_the_same_figures() {
    let (dir, path) = setup();
    let out = dir.path().join("out");
    let p = path.to_str().expect("utf-8 path");
    let o = out.to_str().expect("utf-8 path");
    // the shard from Slurm's environment, as an array task 11 of 10..12 sets it
    let slurm = [("SLURM_ARRAY_TASK_ID", "11"), ("SLURM_ARRAY_TASK_COUNT", "3"), ("SLURM_ARRAY_TASK_MIN", "10")];
    let (code, json, err) = cfbs(&["campaign", "run", p, "--out", o, "--json"], &slurm);
    assert_eq!(code, 0, "{err}");
    let summary: serde_json::Value = serde_json::from_str(&json).expect("summary JSON");
    assert_eq!(summary["runs"], 2, "shard 1/3 of 6 runs: {json}");
    assert!(summary["controllers"]["cfbs"]["rms_deg"]["alpha"]["median"].is_f64(), "{json}");
    assert!(summary["controllers"]["pid"]["saturation_fraction"]["p95"].is_f64(), "{json}");
    let records = campaign::read_records(&out.join("runs.jsonl"), false).expect("records");
    let runs: Vec<usize> = records.iter().map(|r| r.run).collect();
    assert_eq!(runs, vec![1, 1, 4, 4]);

    let rec = records.iter().find(|r| r.run == 4 && r.controller == "cfbs").expect("run 4");
    let (code, text, err) = cfbs(&["campaign", "show", p, "--run", "4"], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(text.contains("noise_seed"), "{text}");
    let file = dir.path().join("run4.toml");
    std::fs::write(&file, &text).expect("write run 4");
    let (code, json, err) = cfbs(&["scenario", "run", file.to_str().expect("utf-8"), "--json"], &[]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).expect("scenario JSON");
    let m = rec.metrics.as_ref().expect("metrics");
    for (k, want) in [("alpha", m.rms_deg.alpha), ("beta", m.rms_deg.beta), ("mu", m.rms_deg.mu)] {
        assert_eq!(v["rms_deg"][k].as_f64(), Some(want), "{k}: {json}");
    }
    assert_eq!(v["rms_ref_deg"]["alpha"].as_f64(), Some(m.rms_ref_deg.alpha));

    let (code, _, err) = cfbs(&["campaign", "show", p, "--run", "6"], &[]);
    assert_eq!(code, 1);
    assert!(err.contains("run 6 does not exist") && err.contains("6 runs"), "{err}");
}

#[test]
fn bad_campaign_files_are_refused_with_file_and_line() {
    let (dir, _) = setup();
    let cases: &[(&str, &str, usize)] = &[
        ("[vary]\ncontroller_aero_scal = [1.0]\n", "unknown key `controller_aero_scal`", 7),
        ("[vary]\nstate_delay_s = []\n", "empty list", 7),
        ("[vary]\nstate_delay_s = { uniform = [0.02, 0.01] }\n", "bounds must increase", 7),
        ("[vary]\nstate_delay_s = { normal = [0.01, 0.005] }\n", "needs bounds", 7),
        ("[vary]\nstate_delay_s = { log_uniform = [0.0, 0.01] }\n", "must be > 0", 7),
        ("[vary]\nstate_delay_s = { uniform = [0.0, 0.01], sigma = 1 }\n", "unknown key `sigma`", 7),
        ("[vary]\nstate_delay_s = [0.0, 0.9]\n", "refused by short.toml", 7),
        ("[vary]\nsample_time_s = [0.005, 0.0055]\n", "whole number of milliseconds", 7),
        ("[vary]\ncontroller_aero_scale = \"big\"\n", "expected a list", 7),
    ];
    let head = "name = \"bad\"\nseed = 1\nscenarios = [\"short.toml\"]\ncontrollers = [\"cfbs\"]\n\n";
    for (tail, want, line) in cases {
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, format!("{head}{tail}")).expect("write");
        let e = Campaign::load(&path).expect_err(tail).to_string();
        assert!(e.contains(want), "{tail}: {e}");
        assert!(e.contains(&format!("bad.toml:{line}:")), "{tail}: no line {line} in {e}");
    }
    let top: &[(&str, &str)] = &[
        (
            "name = \"b\"\nseed = 1\nscenarios = [\"short.toml\"]\ncontrollers = [\"cfbs\", \"lqr\"]\n",
            "unknown controller `lqr`",
        ),
        ("name = \"b\"\nseed = 1\nscenarios = [\"short.toml\"]\ncontrollers = [\"pid\", \"pid\"]\n", "listed twice"),
        ("name = \"b\"\nseed = 1\nscenarios = []\ncontrollers = [\"cfbs\"]\n", "at least one scenario"),
        ("name = \"b\"\nseed = 1\nscenarios = [\"nope.toml\"]\ncontrollers = [\"cfbs\"]\n", "cannot read scenario"),
        ("name = \"b\"\nseed = -1\nscenarios = [\"short.toml\"]\ncontrollers = [\"cfbs\"]\n", "seed must be >= 0"),
        (
            "name = \"b\"\nseed = 1\ndraws = 0\nscenarios = [\"short.toml\"]\ncontrollers = [\"cfbs\"]\n",
            "draws must be",
        ),
        (
            "name = \"b\"\nseed = 1\nscenarios = [\"short.toml\"]\ncontrollers = [\"cfbs\"]\nrepeat = 3\n",
            "unknown field",
        ),
    ];
    for (text, want) in top {
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, text).expect("write");
        let e = Campaign::load(&path).expect_err(text).to_string();
        assert!(e.contains(want) && e.contains("bad.toml:"), "{text}: {e}");
    }
}

#[test]
fn shipped_campaigns_are_valid_and_the_quick_one_has_30_runs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("params/campaigns");
    let quick = Campaign::load(&root.join("quick.toml")).expect("quick");
    assert_eq!(quick.runs(), 30);
    let robust = Campaign::load(&root.join("robustness.toml")).expect("robustness");
    assert!(robust.runs() >= 500);
    assert!(robust.scenarios.len() >= 4);
    let tuning = Campaign::load(&root.join("tuning.toml")).expect("tuning");
    assert_ne!(tuning.seed, robust.seed, "tune and report on different draws");
    for s in &tuning.scenarios {
        assert!(robust.scenarios.iter().all(|r| r.text != s.text), "tuning scenario {} is also reported on", s.path);
    }
    // validation and the diagnostics: their own draws, and no manoeuvre the report flies
    let validation = Campaign::load(&root.join("validation.toml")).expect("validation");
    let mut seeds = vec![robust.seed, tuning.seed, validation.seed];
    for name in ["diagnostic.toml", "diagnostic-roll.toml"] {
        let d = Campaign::load(&root.join(name)).expect(name);
        assert_eq!(d.runs(), 300, "{name}");
        seeds.push(d.seed);
        for s in &d.scenarios {
            assert!(robust.scenarios.iter().all(|r| r.text != s.text), "{name}: {} is also reported on", s.path);
            assert!(tuning.scenarios.iter().all(|r| r.text != s.text), "{name}: {} is also tuned on", s.path);
        }
    }
    let distinct: std::collections::BTreeSet<u64> = seeds.iter().copied().collect();
    assert_eq!(distinct.len(), seeds.len(), "every campaign draws its own runs: {seeds:?}");
}
