//! Campaigns: many scenario runs — grids and Monte Carlo draws over the plant — flown in process
//! on all cores, sharded for clusters, merged, and summarised per controller.
//!
//! - [`file`]: the campaign file format and run K's scenario file (depends only on seed and K);
//! - [`run_campaign`]: flies a shard's runs on `jobs` threads, appending one `runs.jsonl` line per
//!   (run, controller) as it finishes, so `--resume` skips what is done; at the end it rewrites
//!   `runs.jsonl` sorted and writes `summary.json`, `summary.md` and the plots;
//! - [`merge`]: joins shard folders into the same outputs a single process writes (byte-identical),
//!   refusing overlaps, missing runs and mixed campaigns;
//! - [`summary`]: records and statistics; [`plots`]: the distribution plots;
//! - [`tune`]: `cfbs tune`, a coordinate search over one controller's parameters scored on a
//!   campaign (in memory, no output folder per candidate).
//!
//! Every output folder holds `campaign.json` (name, fingerprint of the campaign, its scenarios and
//! the controller settings, run count, shard), so a resume or a merge can tell whether it is
//! looking at the same campaign.

pub mod file;
pub mod plots;
pub mod summary;
pub mod tune;

use std::collections::BTreeSet;
use std::fs;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use sim_bridge::airframe::Airframe;

pub use file::{Campaign, CampaignFileError, RunSpec};
pub use summary::{RunRecord, Summary};

use crate::control::aircraft::AircraftSettings;
use crate::control::pid::PidSettings;
use crate::scenario::report::ReportError;
use crate::scenario::runner::{self, Baseline, RunOptions};

/// Why a campaign command failed.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// The campaign or one of its scenarios was refused.
    #[error(transparent)]
    File(#[from] CampaignFileError),
    /// Reading or writing an output failed.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// An output file holds something else than this tool writes.
    #[error("{}:{line}: {reason}", .path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// Why.
        reason: String,
    },
    /// The shard setting is invalid.
    #[error("shard: {0}")]
    Shard(String),
    /// Resume or merge found outputs that do not belong together.
    #[error("{0}")]
    Mismatch(String),
    /// A plot could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CampaignError + '_ {
    move |source| CampaignError::Io { path: path.to_path_buf(), source }
}

/// Which runs a process flies: those with K mod `count` = `index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Every run.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `I/N`.
    pub fn parse(s: &str) -> Result<Shard, CampaignError> {
        let bad = || CampaignError::Shard(format!("`{s}`: expected I/N with 0 <= I < N, e.g. 0/4"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) =
            (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        Shard::new(index, count).ok_or_else(bad)
    }

    fn new(index: usize, count: usize) -> Option<Shard> {
        (count > 0 && index < count).then_some(Shard { index, count })
    }

    /// The shard to fly: `--shard` if given; else Slurm's array (`SLURM_ARRAY_TASK_ID`,
    /// `SLURM_ARRAY_TASK_COUNT`, offset by `SLURM_ARRAY_TASK_MIN`); else Kubernetes'
    /// `JOB_COMPLETION_INDEX` with `--shard-count N`; else every run. `env` reads a variable.
    pub fn resolve(
        explicit: Option<Shard>,
        shard_count: Option<usize>,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Shard, CampaignError> {
        if let Some(s) = explicit {
            return Ok(s);
        }
        let num = |name: &str| -> Result<Option<usize>, CampaignError> {
            env(name)
                .map(|v| {
                    v.trim().parse::<usize>().map_err(|_| CampaignError::Shard(format!("{name}={v} is not a count")))
                })
                .transpose()
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
                CampaignError::Shard("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not".into())
            })?;
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let index = id.checked_sub(min).ok_or_else(|| {
                CampaignError::Shard(format!("SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"))
            })?;
            return Shard::new(index, count).ok_or_else(|| {
                CampaignError::Shard(format!(
                    "Slurm task {id} (min {min}) is not one of {count} tasks: use a contiguous --array=M-N"
                ))
            });
        }
        if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let count = shard_count.ok_or_else(|| {
                CampaignError::Shard(
                    "JOB_COMPLETION_INDEX is set: give the Job's completions as --shard-count N".into(),
                )
            })?;
            return Shard::new(index, count).ok_or_else(|| {
                CampaignError::Shard(format!("JOB_COMPLETION_INDEX {index} is not below --shard-count {count}"))
            });
        }
        if shard_count.is_some() {
            return Err(CampaignError::Shard("--shard-count needs JOB_COMPLETION_INDEX in the environment".into()));
        }
        Ok(Shard::ALL)
    }

    /// Whether run K is this shard's.
    pub fn owns(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

/// `campaign.json`: what an output folder holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignMeta {
    /// Campaign name.
    pub campaign: String,
    /// SHA-256 (hex, 16 digits) of the campaign file, its scenarios and the controller settings.
    pub fingerprint: String,
    /// Runs in the whole campaign.
    pub runs: usize,
    /// Controllers, in report order.
    pub controllers: Vec<String>,
    /// The shard this folder holds (`null` = every run).
    pub shard: Option<Shard>,
}

/// Settings of a campaign flight.
#[derive(Debug, Clone)]
pub struct CampaignOptions {
    /// The controller under test's settings (baselines derive from them).
    pub settings: AircraftSettings,
    /// The PID baseline's settings.
    pub pid: PidSettings,
    /// Worker threads.
    pub jobs: usize,
    /// Which runs.
    pub shard: Shard,
    /// Output folder.
    pub out: PathBuf,
    /// Skip the (run, controller) pairs already in `out/runs.jsonl`.
    pub resume: bool,
    /// Show a progress bar on stderr (hidden when stderr is not a terminal).
    pub progress: bool,
}

/// The fingerprint of a campaign flown with these settings.
pub fn fingerprint(c: &Campaign, settings: &AircraftSettings, pid: &PidSettings) -> String {
    let mut h = Sha256::new();
    h.update(c.text.as_bytes());
    for s in &c.scenarios {
        h.update(s.path.as_bytes());
        h.update(s.text.as_bytes());
    }
    h.update(crate::params::render(settings, "").as_bytes());
    h.update(format!("{pid:?}").as_bytes());
    let d = h.finalize();
    d.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// Flies run `spec` with one controller.
pub fn fly_one(
    c: &Campaign,
    spec: &RunSpec,
    controller: Baseline,
    airframe: &Airframe,
    settings: &AircraftSettings,
    pid: &PidSettings,
) -> RunRecord {
    let scenario_name = c.scenarios[spec.scenario].scenario.name.clone();
    let result = c.scenario(spec).map_err(|e| e.to_string()).and_then(|sc| {
        runner::run(&sc, airframe, &RunOptions { settings: *settings, pid: *pid, baseline: controller })
            .map_err(|e| e.to_string())
    });
    let (metrics, error) = match result {
        Ok(r) => (Some((&r.metrics).into()), None),
        Err(e) => (None, Some(e)),
    };
    RunRecord {
        run: spec.index,
        controller: controller.label().to_string(),
        scenario: scenario_name,
        values: spec.values.clone(),
        metrics,
        error,
    }
}

/// Reads `runs.jsonl`. With `repair`, a torn last line (a killed writer) is cut off the file;
/// otherwise any line that does not parse is an error.
pub fn read_records(path: &Path, repair: bool) -> Result<Vec<RunRecord>, CampaignError> {
    let f = match fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && repair => return Ok(Vec::new()),
        Err(e) => return Err(io_err(path)(e)),
    };
    let mut records = Vec::new();
    let mut good_bytes = 0u64;
    let lines: Vec<String> = BufReader::new(f).lines().collect::<Result<_, _>>().map_err(io_err(path))?;
    let n = lines.len();
    for (i, line) in lines.iter().enumerate() {
        match serde_json::from_str::<RunRecord>(line) {
            Ok(r) => {
                records.push(r);
                good_bytes += line.len() as u64 + 1;
            }
            Err(e) if repair && i + 1 == n => {
                tracing::warn!(file = %path.display(), line = i + 1, error = %e, "dropping a torn last line");
                let f = fs::OpenOptions::new().write(true).open(path).map_err(io_err(path))?;
                f.set_len(good_bytes).map_err(io_err(path))?;
            }
            Err(e) => {
                return Err(CampaignError::Corrupt { path: path.to_path_buf(), line: i + 1, reason: e.to_string() })
            }
        }
    }
    Ok(records)
}

fn read_meta(dir: &Path) -> Result<CampaignMeta, CampaignError> {
    let path = dir.join("campaign.json");
    let text = fs::read_to_string(&path).map_err(io_err(&path))?;
    serde_json::from_str(&text).map_err(|e| CampaignError::Corrupt { path, line: e.line(), reason: e.to_string() })
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CampaignError> {
    let tmp = path.with_extension("tmp");
    fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    fs::rename(&tmp, path).map_err(io_err(path))
}

fn sort_records(records: &mut [RunRecord], controllers: &[String]) {
    let order = |name: &str| controllers.iter().position(|c| c == name).unwrap_or(usize::MAX);
    records.sort_by_key(|r| (r.run, order(&r.controller)));
}

/// Writes the sorted `runs.jsonl`, `summary.json`, `summary.md` and the plots of `records` into
/// `dir`; returns the summary.
pub fn write_outputs(
    dir: &Path,
    meta: &CampaignMeta,
    records: &mut [RunRecord],
) -> Result<(Summary, Vec<PathBuf>), CampaignError> {
    sort_records(records, &meta.controllers);
    let mut jsonl = Vec::new();
    for r in records.iter() {
        serde_json::to_writer(&mut jsonl, r).map_err(|e| CampaignError::Mismatch(e.to_string()))?;
        jsonl.push(b'\n');
    }
    let runs = dir.join("runs.jsonl");
    write_atomic(&runs, &jsonl)?;
    // figures from the records as they read back: the same bytes whoever wrote them
    let records = read_records(&runs, false)?;
    let summary = Summary::of(&meta.campaign, &meta.controllers, &records);
    let mut json = serde_json::to_string_pretty(&summary).map_err(|e| CampaignError::Mismatch(e.to_string()))?;
    json.push('\n');
    let sj = dir.join("summary.json");
    write_atomic(&sj, json.as_bytes())?;
    let md = dir.join("summary.md");
    write_atomic(&md, summary.markdown(&records).as_bytes())?;
    let mut written = vec![runs, sj, md];
    written.extend(plots::write(dir, &meta.controllers, &records)?);
    Ok((summary, written))
}

/// Flies the runs of `opts.shard` (all but those already recorded, with `resume`) and writes the
/// outputs into `opts.out`.
pub fn run_campaign(c: &Campaign, opts: &CampaignOptions) -> Result<(Summary, Vec<PathBuf>), CampaignError> {
    let out = &opts.out;
    fs::create_dir_all(out).map_err(io_err(out))?;
    let meta = CampaignMeta {
        campaign: c.name.clone(),
        fingerprint: fingerprint(c, &opts.settings, &opts.pid),
        runs: c.runs(),
        controllers: c.controllers.iter().map(|b| b.label().to_string()).collect(),
        shard: (opts.shard != Shard::ALL).then_some(opts.shard),
    };
    let runs_path = out.join("runs.jsonl");
    let mut records = Vec::new();
    if opts.resume {
        if out.join("campaign.json").exists() {
            let old = read_meta(out)?;
            if old != meta {
                return Err(CampaignError::Mismatch(format!(
                    "{}: holds campaign `{}` (fingerprint {}, shard {:?}); this is `{}` ({}, shard {:?}): \
                     resume needs the same campaign, settings and shard",
                    out.display(),
                    old.campaign,
                    old.fingerprint,
                    old.shard,
                    meta.campaign,
                    meta.fingerprint,
                    meta.shard
                )));
            }
        }
        records = read_records(&runs_path, true)?;
    } else if runs_path.exists() {
        return Err(CampaignError::Mismatch(format!(
            "{} exists: pass --resume to continue it, or another --out",
            runs_path.display()
        )));
    }
    let meta_json = serde_json::to_string_pretty(&meta).map_err(|e| CampaignError::Mismatch(e.to_string()))?;
    write_atomic(&out.join("campaign.json"), meta_json.as_bytes())?;

    let done: BTreeSet<(usize, String)> = records.iter().map(|r| (r.run, r.controller.clone())).collect();
    let work: Vec<(usize, Baseline)> = (0..c.runs())
        .filter(|k| opts.shard.owns(*k))
        .flat_map(|k| c.controllers.iter().map(move |b| (k, *b)))
        .filter(|(k, b)| !done.contains(&(*k, b.label().to_string())))
        .collect();

    let bar = progress_bar(opts.progress, work.len());
    let mut diverged: Vec<(String, usize)> = meta.controllers.iter().map(|n| (n.clone(), 0)).collect();
    let count_diverged = |diverged: &mut Vec<(String, usize)>, r: &RunRecord| {
        if r.metrics.as_ref().is_some_and(|m| m.diverged) {
            if let Some(d) = diverged.iter_mut().find(|d| d.0 == r.controller) {
                d.1 += 1;
            }
        }
    };
    for r in &records {
        count_diverged(&mut diverged, r);
    }
    let mut file = fs::OpenOptions::new().create(true).append(true).open(&runs_path).map_err(io_err(&runs_path))?;
    let airframe = Airframe::f16();
    let next = AtomicUsize::new(0);
    let jobs = opts.jobs.max(1).min(work.len().max(1));
    let written: Result<(), CampaignError> = std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<RunRecord>();
        for _ in 0..jobs {
            let tx = tx.clone();
            let (work, next, airframe) = (&work, &next, &airframe);
            scope.spawn(move || loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(k, b)) = work.get(i) else { break };
                let Some(spec) = c.run(k) else { break };
                let record = fly_one(c, &spec, b, airframe, &opts.settings, &opts.pid);
                if tx.send(record).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        for record in rx {
            let mut line = serde_json::to_vec(&record).map_err(|e| CampaignError::Mismatch(e.to_string()))?;
            line.push(b'\n');
            file.write_all(&line).map_err(io_err(&runs_path))?;
            count_diverged(&mut diverged, &record);
            records.push(record);
            bar.inc(1);
            let msg: Vec<String> = diverged.iter().map(|(n, d)| format!("{n} {d}")).collect();
            bar.set_message(format!("diverged: {}", msg.join(", ")));
        }
        Ok(())
    });
    written?;
    file.sync_all().map_err(io_err(&runs_path))?;
    bar.finish_and_clear();
    write_outputs(out, &meta, &mut records)
}

fn progress_bar(show: bool, len: usize) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len as u64);
    let style = indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:30}] {pos}/{len} flights, {per_sec}, ETA {eta} | {msg}",
    )
    .map(|s| s.progress_chars("=> "));
    if let Ok(style) = style {
        bar.set_style(style);
    }
    bar
}

/// Joins shard folders into `out`: the same outputs a single process writes. Refuses folders of
/// different campaigns or settings, a (run, controller) recorded twice, and missing runs (listed).
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(Summary, Vec<PathBuf>), CampaignError> {
    let Some(first) = dirs.first() else {
        return Err(CampaignError::Mismatch("merge needs at least one folder".into()));
    };
    let meta0 = read_meta(first)?;
    let mut records: Vec<RunRecord> = Vec::new();
    let mut seen = BTreeSet::new();
    for d in dirs {
        let m = read_meta(d)?;
        if (&m.campaign, &m.fingerprint, m.runs, &m.controllers)
            != (&meta0.campaign, &meta0.fingerprint, meta0.runs, &meta0.controllers)
        {
            return Err(CampaignError::Mismatch(format!(
                "{} holds campaign `{}` ({}), {} holds `{}` ({}): not the same campaign and settings",
                d.display(),
                m.campaign,
                m.fingerprint,
                first.display(),
                meta0.campaign,
                meta0.fingerprint
            )));
        }
        for r in read_records(&d.join("runs.jsonl"), false)? {
            if !seen.insert((r.run, r.controller.clone())) {
                return Err(CampaignError::Mismatch(format!(
                    "run {} ({}) is in more than one folder (again in {})",
                    r.run,
                    r.controller,
                    d.display()
                )));
            }
            records.push(r);
        }
    }
    let missing: Vec<usize> =
        (0..meta0.runs).filter(|k| meta0.controllers.iter().any(|c| !seen.contains(&(*k, c.clone())))).collect();
    if !missing.is_empty() {
        return Err(CampaignError::Mismatch(format!(
            "{} of {} runs are missing: {}",
            missing.len(),
            meta0.runs,
            ranges(&missing)
        )));
    }
    fs::create_dir_all(out).map_err(io_err(out))?;
    let meta = CampaignMeta { shard: None, ..meta0 };
    let meta_json = serde_json::to_string_pretty(&meta).map_err(|e| CampaignError::Mismatch(e.to_string()))?;
    write_atomic(&out.join("campaign.json"), meta_json.as_bytes())?;
    write_outputs(out, &meta, &mut records)
}

/// `0-3, 7, 9-12`.
fn ranges(v: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        parts.push(if i == j { v[i].to_string() } else { format!("{}-{}", v[i], v[j]) });
        i = j + 1;
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
    }

    #[test]
    fn shards_come_from_the_flag_slurm_or_kubernetes() {
        assert_eq!(Shard::parse("1/4").ok(), Some(Shard { index: 1, count: 4 }));
        for bad in ["4/4", "1", "a/2", "0/0", "-1/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(Shard::resolve(None, None, env(&[])).ok(), Some(Shard::ALL));
        let slurm = [("SLURM_ARRAY_TASK_ID", "7"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_MIN", "5")];
        assert_eq!(Shard::resolve(None, None, env(&slurm)).ok(), Some(Shard { index: 2, count: 4 }));
        // the flag wins
        let explicit = Some(Shard { index: 0, count: 2 });
        assert_eq!(Shard::resolve(explicit, None, env(&slurm)).ok(), explicit);
        let k8s = [("JOB_COMPLETION_INDEX", "3")];
        assert_eq!(Shard::resolve(None, Some(5), env(&k8s)).ok(), Some(Shard { index: 3, count: 5 }));
        assert!(Shard::resolve(None, None, env(&k8s)).is_err(), "an index without a count");
        assert!(Shard::resolve(None, Some(3), env(&k8s)).is_err(), "index 3 of 3");
        assert!(Shard::resolve(None, Some(3), env(&[])).is_err(), "a count without an index");
        assert!(Shard::resolve(None, None, env(&[("SLURM_ARRAY_TASK_ID", "1")])).is_err());
    }

    #[test]
    fn missing_runs_are_listed_as_ranges() {
        assert_eq!(ranges(&[0, 1, 2, 3, 7, 9, 10]), "0-3, 7, 9-10");
    }
}
