//! Ground-station interop with real clients: the `cfbs run` binary and a real-time simulator
//! (sim-bridge's HIL endpoint, in a thread), driven by real pymavlink scripts from the test
//! venv (tests/interop/pymavlink_client.py; `./scripts/test.sh` makes the venv and the pymavlink
//! cfbs dialect).

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use sim_bridge::airframe::Airframe;
use sim_bridge::hil::{self, HilConfig, Pacing};
use sim_bridge::scenario::Scenario;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> PathBuf {
    let p = std::env::var_os("CFBS_PYTHON").map_or_else(|| root().join(".venv/bin/python"), PathBuf::from);
    assert!(p.exists(), "{} missing: run the tests with ./scripts/test.sh, which creates the venv", p.display());
    p
}

/// A running `cfbs run`.
struct Daemon {
    child: Child,
    vehicle: SocketAddr,
    gcs_port: u16,
    stdout: std::io::Lines<BufReader<ChildStdout>>,
}

impl Daemon {
    fn start(args: &[&str]) -> Daemon {
        let mut child = Command::new(env!("CARGO_BIN_EXE_cfbs"))
            .args(["run", "--vehicle", "127.0.0.1:0", "--gcs", "udpin:127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn cfbs run");
        let mut stdout = BufReader::new(child.stdout.take().expect("stdout")).lines();
        let mut vehicle = None;
        let mut gcs_port = None;
        while vehicle.is_none() || gcs_port.is_none() {
            let line = stdout.next().expect("cfbs run printed its addresses").expect("utf-8");
            let addr = || line.rsplit(' ').next().and_then(|a| a.parse::<SocketAddr>().ok());
            if line.starts_with("cfbs: vehicle link on") {
                vehicle = addr();
            } else if line.starts_with("cfbs: ground station udpin:") {
                gcs_port = addr().map(|a| a.port());
            }
        }
        Daemon { child, vehicle: vehicle.expect("vehicle"), gcs_port: gcs_port.expect("gcs"), stdout }
    }

    /// SIGTERM; returns the exit status and the rest of stdout.
    fn stop(mut self) -> (std::process::ExitStatus, Vec<String>) {
        let ok = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status().expect("kill");
        assert!(ok.success());
        let status = self.child.wait().expect("wait");
        (status, self.stdout.by_ref().map_while(Result::ok).collect())
    }
}

impl Drop for Daemon {
    /// A failed test does not leave its daemon behind (holding the test's stderr open).
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A real-time simulator flying against `target` until dropped.
struct Sim {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<u64>>,
}

impl Sim {
    fn start(target: SocketAddr) -> Sim {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
            rt.block_on(async move {
                let scenario = Scenario::load(&root().join("params/scenarios/paper.toml")).expect("scenario");
                let (mut sim, trim) = scenario.plant_sim(&Airframe::f16()).expect("sim");
                let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("bind");
                let config = HilConfig::for_sim(target, Pacing::Realtime, &sim);
                let stopped = async {
                    while !flag.load(Ordering::Relaxed) {
                        tokio::time::sleep(Duration::from_millis(10)).await;
                    }
                };
                hil::run(&sock, &mut sim, trim, &config, stopped, &mut |_, _| {}).await.expect("sim").frames
            })
        });
        Sim { stop, thread: Some(thread) }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn client(args: &[&str]) -> String {
    let out = Command::new(python())
        .arg(root().join("tests/interop/pymavlink_client.py"))
        .args(args)
        .output()
        .expect("run the pymavlink client");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success() && text.contains("\nOK"), "pymavlink client {args:?} failed:\n{text}");
    text
}

fn params_list_json(params: &Path, out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_cfbs"))
        .args(["params", "list", "--json", "--params"])
        .arg(params)
        .output()
        .expect("cfbs params list");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(out, &o.stdout).expect("write list");
}

#[test]
fn pymavlink_sees_a_fixed_wing_tunes_it_flies_setpoints_and_the_tuning_survives_a_restart() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = dir.path().join("tuned.toml");
    std::fs::copy(root().join("params/default.toml"), &params).expect("copy defaults");
    let before = std::fs::read_to_string(&params).expect("read");
    let expected = dir.path().join("list.json");
    params_list_json(&params, &expected);

    let daemon = Daemon::start(&["--params", params.to_str().expect("utf-8 path")]);
    let sim = Sim::start(daemon.vehicle);
    let port = daemon.gcs_port.to_string();
    let out = client(&["basic", &port, expected.to_str().expect("utf-8")]);
    println!("{out}");
    drop(sim);
    let (status, rest) = daemon.stop();
    assert!(status.success(), "{status:?} {rest:?}");
    assert!(rest.iter().any(|l| l.contains("parameter writes")), "{rest:?}");

    // Persisted: the file has the new value, its comments kept, and it loads.
    let after = std::fs::read_to_string(&params).expect("read");
    assert_ne!(before, after);
    let s = cfbs::params::load(&params).expect("the persisted file loads");
    assert_eq!(s.k1[0], 12.5);
    let comments = |t: &str| t.lines().filter(|l| l.trim_start().starts_with('#')).count();
    assert_eq!(comments(&before), comments(&after), "comments kept");

    let daemon = Daemon::start(&["--params", params.to_str().expect("utf-8 path")]);
    let out = client(&["read", &daemon.gcs_port.to_string(), "CFBS_K1_A", "12.5"]);
    println!("{out}");
    let (status, _) = daemon.stop();
    assert!(status.success());
}

#[test]
fn two_ground_stations_at_once_both_get_telemetry() {
    let daemon = Daemon::start(&[]);
    let sim = Sim::start(daemon.vehicle);
    println!("{}", client(&["two-clients", &daemon.gcs_port.to_string()]));
    drop(sim);
    assert!(daemon.stop().0.success());
}

#[test]
fn with_a_signing_key_signed_clients_write_and_unsigned_ones_cannot() {
    let dir = tempfile::tempdir().expect("tempdir");
    let key_hex = "0f1e2d3c4b5a69788796a5b4c3d2e1f00f1e2d3c4b5a69788796a5b4c3d2e1f0";
    let key = dir.path().join("key");
    std::fs::write(&key, format!("{key_hex}\n")).expect("key");
    let daemon = Daemon::start(&["--signing-key", key.to_str().expect("utf-8")]);
    println!("{}", client(&["signing", &daemon.gcs_port.to_string(), key_hex]));
    let (status, rest) = daemon.stop();
    assert!(status.success());
    let refused: u64 = rest
        .iter()
        .find_map(|l| l.split(", ").find_map(|p| p.strip_suffix(" unsigned refused")?.parse().ok()))
        .unwrap_or_else(|| panic!("no unsigned count in {rest:?}"));
    assert!(refused >= 1, "{rest:?}");
}

#[test]
fn the_daemon_does_not_start_on_a_bad_parameter_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (text, line, why) in [
        ("CFBS_K1_A = 10.0\nCFBS_K1_AA = 3.0\n", 2, "did you mean"),
        ("CFBS_K1_A = 10.0\nCFBS_SIGMA1 = \"big\"\n", 2, "CFBS_SIGMA1"),
        ("# gains\n\nCFBS_K2_P = 1e9\n", 3, "outside its range"),
    ] {
        let f = dir.path().join("bad.toml");
        std::fs::write(&f, text).expect("write");
        let o = Command::new(env!("CARGO_BIN_EXE_cfbs"))
            .args(["run", "--vehicle", "127.0.0.1:0", "--gcs", "udpin:127.0.0.1:0", "--params"])
            .arg(&f)
            .output()
            .expect("cfbs run");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(&format!("bad.toml:{line}")) && err.contains(why), "{err}");
        assert!(!String::from_utf8_lossy(&o.stdout).contains("vehicle link on"), "it started");
    }
}

#[test]
fn mavproxy_fetches_every_parameter_and_sets_one() {
    use std::io::Write;
    let dir = tempfile::tempdir().expect("tempdir");
    let params = dir.path().join("tuned.toml");
    std::fs::copy(root().join("params/default.toml"), &params).expect("copy defaults");
    let daemon = Daemon::start(&["--params", params.to_str().expect("utf-8 path")]);
    let mavproxy = python().parent().expect("venv bin").join("mavproxy.py");
    let state = dir.path().join("mavproxy");
    std::fs::create_dir_all(&state).expect("state dir");
    let mut child = Command::new(python())
        .arg(&mavproxy)
        .arg(format!("--master=udpout:127.0.0.1:{}", daemon.gcs_port))
        .arg(format!("--state-basedir={}", state.display()))
        .arg("--cmd=set param_ftp false")
        .current_dir(&state)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn mavproxy.py");
    let mut stdin = child.stdin.take().expect("stdin");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let stdout = child.stdout.take().expect("stdout");
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let n = table_len();
    // MAVProxy fetches the whole list on connect and saves it as mav.parm.
    let saved = format!("Saved {n} parameters");
    let mut seen = Vec::new();
    let fetched = loop {
        match rx.recv_timeout(Duration::from_secs(30)) {
            Ok(l) if l.contains(&saved) => break true,
            Ok(l) => seen.push(l),
            Err(_) => break false,
        }
    };
    assert!(fetched, "MAVProxy did not fetch {n} parameters: {seen:?}");
    let parm = std::fs::read_to_string(state.join("mav.parm")).expect("mav.parm");
    assert_eq!(parm.lines().filter(|l| !l.trim().is_empty()).count(), n);
    // Then a command on its console: param set, retried by MAVProxy until the echo matches.
    writeln!(stdin, "param set CFBS_K1_B 11").expect("write to mavproxy");
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let mut written = false;
    while std::time::Instant::now() < deadline && !written {
        written = cfbs::params::load(&params).is_ok_and(|s| s.k1[1] == 11.0);
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = writeln!(stdin, "exit");
    drop(stdin);
    if child.wait_timeout_or_kill(Duration::from_secs(10)).is_none() {
        panic!("mavproxy.py did not exit");
    }
    assert!(written, "CFBS_K1_B not written by MAVProxy");
    assert!(daemon.stop().0.success());
}

fn table_len() -> usize {
    cfbs::params::table().len()
}

trait WaitTimeout {
    fn wait_timeout_or_kill(&mut self, d: Duration) -> Option<std::process::ExitStatus>;
}

impl WaitTimeout for Child {
    fn wait_timeout_or_kill(&mut self, d: Duration) -> Option<std::process::ExitStatus> {
        let deadline = std::time::Instant::now() + d;
        while std::time::Instant::now() < deadline {
            if let Ok(Some(s)) = self.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.kill();
        let _ = self.wait();
        None
    }
}
