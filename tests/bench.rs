//! `cfbs bench --quick --json`, the real binary: every section runs, the JSON has the shape
//! issue 13 gives, the control step allocates nothing, and the figures are physically sane.
//! (Speeds are not asserted here: the benchmark measures them; tests only check behaviour.)

use std::process::Command;

use serde_json::Value;

fn bench(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_cfbs"))
        .arg("bench")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cfbs bench");
    assert!(out.status.success(), "cfbs bench failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn num(v: &Value, path: &str) -> f64 {
    v.pointer(path).and_then(Value::as_f64).unwrap_or_else(|| panic!("{path} missing or not a number in {v}"))
}

#[test]
fn quick_bench_measures_every_section_with_its_anchor() {
    let r = bench(&["--quick", "--json"]);
    // machine
    assert!(num(&r, "/machine/cpus") >= 1.0);
    assert_eq!(r.pointer("/machine/quick"), Some(&Value::Bool(true)));
    // simulator, and JSBSim or the reason it is absent
    assert!(num(&r, "/sim/frames_per_s") > 100.0);
    match r.pointer("/sim/jsbsim_frames_per_s") {
        Some(Value::Null) => {
            assert!(r.pointer("/sim/ratio").is_some_and(Value::is_null));
            assert!(r.pointer("/sim/jsbsim_note").and_then(Value::as_str).is_some_and(|s| !s.is_empty()));
        }
        Some(j) => {
            let j = j.as_f64().expect("jsbsim frames/s");
            assert!(j > 0.0);
            let ratio = num(&r, "/sim/ratio");
            assert!((ratio - num(&r, "/sim/frames_per_s") / j).abs() < 1e-9 * ratio);
        }
        None => panic!("no sim.jsbsim_frames_per_s key"),
    }
    // the controller: no allocation per step, parts that add up to the step
    assert_eq!(num(&r, "/controller/allocations_per_step"), 0.0, "the control step allocates");
    let step = num(&r, "/controller/step_ns");
    assert!(step > 0.0);
    let parts: f64 =
        ["model", "networks", "filters", "rest"].iter().map(|p| num(&r, &format!("/controller/parts_ns/{p}"))).sum();
    assert!((parts - step).abs() < 1e-6 * step);
    assert!(num(&r, "/controller/parts_ns/model") > 0.0);
    assert_eq!(num(&r, "/controller/replay_steps"), 4000.0);
    // in process: the paper scenario's 4000 frames
    assert_eq!(num(&r, "/in_process/frames"), 4000.0);
    assert!(num(&r, "/in_process/sim_s_per_cpu_s") > 1.0);
    // lockstep against the ping-pong of the same datagrams
    let ratio = num(&r, "/lockstep/ratio");
    assert!(ratio > 0.0 && ratio < 1.5, "lockstep/ping-pong {ratio}");
    assert!(num(&r, "/lockstep/datagram_bytes") > num(&r, "/lockstep/answer_bytes"));
    // real time: 2 s at each rate, every frame answered
    for (hz, frames) in [("200", 400.0), ("1000", 2000.0)] {
        assert_eq!(num(&r, &format!("/realtime/{hz}/frames")), frames);
        let p50 = num(&r, &format!("/realtime/{hz}/lateness_us/p50"));
        let max = num(&r, &format!("/realtime/{hz}/lateness_us/max"));
        assert!(p50 >= 0.0 && max >= p50);
        assert!(num(&r, &format!("/realtime/{hz}/answer_us/p99")) >= num(&r, &format!("/realtime/{hz}/answer_us/p50")));
        assert!(r.pointer(&format!("/realtime/{hz}/drift_us")).is_some_and(Value::is_f64));
    }
    // a real `cfbs run` process with two ground stations attached (the bench fails otherwise)
    let rss = num(&r, "/rss_mb");
    assert!(rss > 0.5 && rss < 500.0, "rss {rss} MB");
    // the targets, each with its figure
    let targets = r.pointer("/targets").and_then(Value::as_array).expect("targets");
    assert_eq!(targets.len(), 7);
    assert!(targets.iter().all(|t| t.get("name").and_then(Value::as_str).is_some() && t.get("met").is_some()));
}

#[test]
fn only_runs_the_chosen_sections_and_refuses_unknown_ones() {
    let r = bench(&["--quick", "--json", "--only", "controller"]);
    assert!(r.pointer("/controller/step_ns").is_some_and(Value::is_f64));
    for absent in ["/sim", "/in_process", "/lockstep", "/realtime", "/rss_mb"] {
        assert_eq!(r.pointer(absent), Some(&Value::Null), "{absent} ran");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_cfbs")).args(["bench", "--only", "nonsense"]).output().expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nonsense"));
}
