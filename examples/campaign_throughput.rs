//! Campaign throughput: `params/campaigns/quick.toml` flown at `--jobs 1` and `--jobs 2`,
//! printing runs per second and scenario-seconds per CPU-second (CPU time of this process, from
//! /proc/self/stat, so the figure is not flattered by an idle second core).
//!
//! `cargo run --release --example campaign_throughput`
use std::path::Path;
use std::time::Instant;

use cfbs::campaign::{self, Campaign, CampaignOptions, Shard};
use cfbs::control::aircraft::AircraftSettings;

/// This process's user + system CPU time, s (Linux; 0 elsewhere).
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // fields after the command name in parentheses: utime is the 14th field, stime the 15th
    let rest = stat.rsplit_once(')').map_or("", |r| r.1);
    let f: Vec<f64> = rest.split_whitespace().filter_map(|x| x.parse().ok()).collect();
    // rest starts at field 3 (state is not a number, so filtered): utime = field 14 → f[10]
    if f.len() > 12 {
        (f[10] + f[11]) / 100.0
    } else {
        0.0
    }
}

fn main() -> anyhow::Result<()> {
    let c = Campaign::load(Path::new("params/campaigns/quick.toml"))?;
    let flights = c.runs() * c.controllers.len();
    let scenario_s: f64 =
        (0..c.runs()).filter_map(|k| c.run(k)).map(|r| c.scenarios[r.scenario].scenario.duration_s).sum::<f64>()
            * c.controllers.len() as f64;
    println!(
        "campaign {}: {} runs x {} controllers = {flights} flights, {scenario_s:.0} scenario-s",
        c.name,
        c.runs(),
        c.controllers.len()
    );
    for jobs in [1, 2] {
        let dir = tempfile_dir()?;
        let opts = CampaignOptions {
            settings: AircraftSettings::default(),
            pid: Default::default(),
            jobs,
            shard: Shard::ALL,
            out: dir.clone(),
            resume: false,
            progress: false,
        };
        let (cpu0, t0) = (cpu_s(), Instant::now());
        campaign::run_campaign(&c, &opts)?;
        let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - cpu0);
        println!(
            "--jobs {jobs}: {wall:.2} s wall, {cpu:.2} s CPU: {:.2} runs/s, {:.1} flights/s, {:.0} scenario-s per CPU-s",
            c.runs() as f64 / wall,
            flights as f64 / wall,
            scenario_s / cpu.max(1e-9)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}

fn tempfile_dir() -> std::io::Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!(
        "cfbs-campaign-bench-{}-{}",
        std::process::id(),
        Instant::now().elapsed().as_nanos()
    ));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}
