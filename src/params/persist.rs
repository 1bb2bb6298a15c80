//! Writing accepted parameter values back into the active parameter file.
//!
//! [`persist`] edits the file in place at the byte level: the value text of a key that is
//! already there is replaced (its trailing comment stays, at the same column when only
//! spaces separate them), missing keys are appended as new lines at the very end, and every
//! other byte (comments, blank lines, order, alignment, CRLF line ends) is kept. The file is
//! parsed with `toml_edit`'s span-carrying [`toml_edit::Document`] to locate the values;
//! `DocumentMut` re-serialisation is not used because it rewrites CRLF line ends and would
//! put appended keys above trailing comments (or above the header of a comment-only file).
//!
//! Values are written as [`render`](super::render) writes them: whole numbers for the
//! table's integer (flag and choice) parameters, otherwise the shortest text that reads
//! back as the same `f64`.
//!
//! The write is atomic: a temporary file in the same folder is written and fsynced, renamed
//! over the target (a symlinked target is resolved, so the link stays) and the folder is
//! fsynced. Calls within one process are serialised; concurrent writers in other processes
//! are not coordinated (the last rename wins). A read-only target (no write permission bit,
//! e.g. mode 444) is refused, not replaced. [`remove_stale_temps`] deletes the temporary
//! files a killed process left behind.
//!
//! The daemon saves through a [`Persister`]: a writer thread that takes values from a channel
//! and coalesces everything queued while it was writing (the last value of a name wins) into
//! one [`persist`] call, so a parameter write costs the vehicle loop one channel send.

use std::fs::{self, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Mutex};
use std::thread::JoinHandle;

use super::{find, format_real, parse_onto, suggestion, ParamDef, ParamError};
use crate::control::aircraft::AircraftSettings;

/// The first lines of a parameter file that [`persist`] creates.
pub const NEW_FILE_HEADER: &str = "# cfbs controller parameters, created by cfbs when a parameter change was saved.\n\
                                   # Any subset of the table; see `cfbs params list` for names, units and ranges.\n\
                                   # NAME = value   # unit: doc [min..max]\n\n";

/// Serialises read-modify-write cycles within this process.
static LOCK: Mutex<()> = Mutex::new(());

/// Writes `updates` (table names and units) into the TOML parameter file at `path`,
/// keeping its comments, order and layout, atomically.
///
/// Every update is checked against the table first (unknown name, non-finite, out of range
/// or not a whole number for a flag/choice): on any refusal the file is left untouched. A
/// file that does not parse, or whose result would not load back with
/// [`load`](super::load) (an unrelated invalid entry, inconsistent values), is refused and
/// not overwritten. A missing file is created with [`NEW_FILE_HEADER`]; its folder must
/// exist. A name given twice takes its last value.
pub fn persist(path: &Path, updates: &[(&str, f64)]) -> Result<(), ParamError> {
    let shown = path.display().to_string();
    let refuse = |reason: String| ParamError::Assignment(format!("{shown}: not saved: {reason}"));

    // Validate, and collapse repeated names (last value wins, first position kept).
    let mut wanted: Vec<(&'static ParamDef, f64)> = Vec::with_capacity(updates.len());
    for &(name, v) in updates {
        let Some((_, def)) = find(name) else {
            return Err(refuse(format!("unknown parameter {name}{}", suggestion(name))));
        };
        def.check(v).map_err(refuse)?;
        match wanted.iter_mut().find(|(d, _)| d.name == def.name) {
            Some(slot) => slot.1 = v,
            None => wanted.push((def, v)),
        }
    }

    let _guard = LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let target = resolve(path).map_err(|source| ParamError::Io { path: shown.clone(), source })?;
    let (old, created) = match fs::read_to_string(&target) {
        Ok(text) => (text, false),
        Err(e) if e.kind() == io::ErrorKind::NotFound => (NEW_FILE_HEADER.to_string(), true),
        Err(source) => return Err(ParamError::Io { path: shown, source }),
    };
    let new = edit(&old, &shown, &wanted)?;
    // Never write a file that would not load back.
    parse_onto(&new, &shown, &AircraftSettings::default())?;
    if new == old && !created {
        return Ok(());
    }
    let permissions = if created { None } else { fs::metadata(&target).ok().map(|m| m.permissions()) };
    if permissions.as_ref().is_some_and(fs::Permissions::readonly) {
        let source = io::Error::new(io::ErrorKind::PermissionDenied, "the file is read-only: not overwritten");
        return Err(ParamError::Write { path: shown, source });
    }
    write_atomic(&target, new.as_bytes(), permissions).map_err(|source| ParamError::Write { path: shown, source })
}

/// The file a write should replace: symlinks are followed so the link survives the rename.
fn resolve(path: &Path) -> io::Result<PathBuf> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => match fs::canonicalize(path) {
            Ok(p) => Ok(p),
            // A dangling link: write where it points.
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                let link = fs::read_link(path)?;
                Ok(path.parent().map_or(link.clone(), |dir| dir.join(&link)))
            }
            Err(e) => Err(e),
        },
        _ => Ok(path.to_path_buf()),
    }
}

/// `text` with the `wanted` values written in: existing root keys edited in place, the
/// others appended as lines at the end.
fn edit(text: &str, origin: &str, wanted: &[(&'static ParamDef, f64)]) -> Result<String, ParamError> {
    let line_of = |off: usize| text.as_bytes()[..off.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1;
    let doc = toml_edit::Document::parse(text).map_err(|e| ParamError::Invalid {
        path: origin.into(),
        line: e.span().map_or(1, |s| line_of(s.start)),
        reason: format!("not valid TOML, not overwritten: {}", e.message().trim_end()),
    })?;

    // (byte range to replace, replacement), for values already in the file.
    let mut splices: Vec<(std::ops::Range<usize>, String)> = Vec::new();
    let mut appended: Vec<String> = Vec::new();
    for &(def, v) in wanted {
        let repr = value_text(def, v);
        let span = doc.as_table().get(def.name).filter(|item| item.is_value()).and_then(toml_edit::Item::span);
        match span {
            Some(span) => splices.push(splice(text, span, repr)),
            None => appended.push(new_line(def, &repr)),
        }
    }

    splices.sort_by_key(|(r, _)| r.start);
    let mut out = String::with_capacity(text.len() + 80 * appended.len());
    let mut at = 0;
    for (range, replacement) in splices {
        out.push_str(&text[at..range.start]);
        out.push_str(&replacement);
        at = range.end;
    }
    out.push_str(&text[at..]);

    if !appended.is_empty() {
        let eol = if text.contains("\r\n") { "\r\n" } else { "\n" };
        if !out.is_empty() && !out.ends_with('\n') {
            out.push_str(eol);
        }
        for line in appended {
            out.push_str(&line);
            out.push_str(eol);
        }
    }
    Ok(out)
}

/// The value text the table's canonical form gives `v` (as [`render`](super::render)).
fn value_text(def: &ParamDef, v: f64) -> String {
    if def.integer {
        format!("{v:.0}")
    } else {
        format_real(v)
    }
}

/// Replaces the value at `span` by `repr`; when only spaces separate it from a trailing
/// `#` comment, their count is adjusted so the comment keeps its column (at least one space).
fn splice(text: &str, span: std::ops::Range<usize>, repr: String) -> (std::ops::Range<usize>, String) {
    let rest = &text[span.end..];
    let spaces = rest.len() - rest.trim_start_matches(' ').len();
    if spaces > 0 && rest[spaces..].starts_with('#') {
        let old_len = text[span.clone()].chars().count();
        let width = (old_len + spaces).saturating_sub(repr.chars().count()).max(1);
        (span.start..span.end + spaces, format!("{repr}{}", " ".repeat(width)))
    } else {
        (span, repr)
    }
}

/// An appended `NAME = value  # unit: doc [min..max]` line, laid out as `render` does.
fn new_line(def: &ParamDef, repr: &str) -> String {
    let unit = if def.unit.is_empty() { String::new() } else { format!("{}: ", def.unit) };
    format!("{:<16} = {:<12} # {unit}{} [{}..{}]", def.name, repr, def.doc, def.min, def.max)
}

/// Writes `bytes` to a fresh temporary file beside `target`, fsyncs it, renames it over
/// `target` and fsyncs the folder. The temporary file is removed on failure.
fn write_atomic(target: &Path, bytes: &[u8], permissions: Option<fs::Permissions>) -> io::Result<()> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = target.file_name().map_or_else(|| "params".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.{}.{}.tmp", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed)));
    let result = (|| {
        let mut file = OpenOptions::new().write(true).create_new(true).open(&tmp)?;
        file.write_all(bytes)?;
        if let Some(p) = permissions {
            file.set_permissions(p)?;
        }
        file.sync_all()?;
        drop(file);
        fs::rename(&tmp, target)?;
        sync_dir(&dir)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Removes the temporary files (`.<name>.<pid>.<n>.tmp` beside `path`) that a process killed
/// while saving left behind: those of processes that are no longer running (on Linux; elsewhere
/// those of every other process). Returns the files removed.
pub fn remove_stale_temps(path: &Path) -> io::Result<Vec<PathBuf>> {
    let target = resolve(path)?;
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let Some(name) = target.file_name().map(|n| n.to_string_lossy().into_owned()) else { return Ok(Vec::new()) };
    let prefix = format!(".{name}.");
    let me = std::process::id();
    let mut removed = Vec::new();
    for entry in fs::read_dir(&dir)? {
        let entry = entry?;
        let file = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file.strip_prefix(&prefix).and_then(|r| r.strip_suffix(".tmp")) else { continue };
        let Some((pid, n)) = rest.split_once('.') else { continue };
        let (Ok(pid), true) = (pid.parse::<u32>(), n.bytes().all(|b| b.is_ascii_digit())) else { continue };
        if pid == me || process_alive(pid) {
            continue;
        }
        fs::remove_file(entry.path())?;
        removed.push(entry.path());
    }
    Ok(removed)
}

fn process_alive(pid: u32) -> bool {
    cfg!(target_os = "linux") && Path::new(&format!("/proc/{pid}")).exists()
}

/// Saves parameter values on a writer thread (see the module docs). Dropping it writes what is
/// still queued and joins the thread.
#[derive(Debug)]
pub struct Persister {
    tx: Option<mpsc::Sender<(&'static str, f64)>>,
    outcomes: mpsc::Receiver<Result<usize, ParamError>>,
    thread: Option<JoinHandle<()>>,
}

impl Persister {
    /// Starts the writer for the parameter file `path`, after removing stale temporary files
    /// (a failure to list them is only logged).
    pub fn start(path: PathBuf) -> io::Result<Self> {
        match remove_stale_temps(&path) {
            Ok(removed) => {
                for f in removed {
                    tracing::warn!("removed {}, left behind by a killed process", f.display());
                }
            }
            Err(e) => tracing::warn!("{}: cannot look for stale temporary files: {e}", path.display()),
        }
        let (tx, rx) = mpsc::channel::<(&'static str, f64)>();
        let (done_tx, outcomes) = mpsc::channel();
        let thread = std::thread::Builder::new().name("cfbs-params-writer".into()).spawn(move || {
            while let Ok(first) = rx.recv() {
                // Everything queued meanwhile goes into the same write; persist keeps the last
                // value of a name.
                let mut batch = vec![first];
                batch.extend(rx.try_iter());
                let outcome = persist(&path, &batch).map(|()| batch.len());
                if done_tx.send(outcome).is_err() {
                    break;
                }
            }
        })?;
        Ok(Persister { tx: Some(tx), outcomes, thread: Some(thread) })
    }

    /// Queues `name = value` (a table name) for saving; never blocks.
    pub fn save(&self, name: &'static str, value: f64) {
        if let Some(tx) = &self.tx {
            // The thread only ends when the sender is dropped: a send cannot fail before.
            let _ = tx.send((name, value));
        }
    }

    /// The outcomes of the writes finished since the last call: the number of values written,
    /// or why a write failed.
    pub fn outcomes(&self) -> impl Iterator<Item = Result<usize, ParamError>> + '_ {
        self.outcomes.try_iter()
    }

    /// Writes what is queued, waits for the thread, and returns the outcomes not yet taken.
    pub fn finish(&mut self) -> Vec<Result<usize, ParamError>> {
        drop(self.tx.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.outcomes.try_iter().collect()
    }
}

impl Drop for Persister {
    fn drop(&mut self) {
        for outcome in self.finish() {
            if let Err(e) = outcome {
                tracing::warn!("{e}");
            }
        }
    }
}

#[cfg(unix)]
fn sync_dir(dir: &Path) -> io::Result<()> {
    fs::File::open(dir)?.sync_all()
}

#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> io::Result<()> {
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn def(name: &str) -> &'static ParamDef {
        find(name).unwrap().1
    }

    #[test]
    fn edits_in_place_and_keeps_the_comment_column() {
        let text = "# h\r\nCFBS_K1_A        = 10.0         # gain\r\nCFBS_SAT_COMP = 0\r\n# tail\r\n";
        let out = edit(text, "t", &[(def("CFBS_K1_A"), 12.345), (def("CFBS_SAT_COMP"), 1.0), (def("CFBS_K1_B"), 7.0)])
            .unwrap();
        assert_eq!(
            out,
            "# h\r\nCFBS_K1_A        = 12.345       # gain\r\nCFBS_SAT_COMP = 1\r\n# tail\r\n\
             CFBS_K1_B        = 7.0          # 1/s: Outer-loop backstepping gain k1 on beta [0.1..100]\r\n"
        );
    }

    #[test]
    fn a_longer_value_keeps_one_space_before_the_comment() {
        let out = edit("CFBS_K1_A = 1.0 # c", "t", &[(def("CFBS_K1_A"), 0.123_456_789)]).unwrap();
        assert_eq!(out, "CFBS_K1_A = 0.123456789 # c");
        let out = edit("CFBS_K1_A = 1.0\t# c\n", "t", &[(def("CFBS_K1_A"), 22.5)]).unwrap();
        assert_eq!(out, "CFBS_K1_A = 22.5\t# c\n");
    }

    #[test]
    fn appends_after_a_last_line_without_newline() {
        let out = edit("CFBS_K1_A = 1.0", "t", &[(def("CFBS_K1_B"), 2.0)]).unwrap();
        assert!(out.starts_with("CFBS_K1_A = 1.0\nCFBS_K1_B        = 2.0 "), "{out}");
    }

    #[test]
    fn stale_temps_of_dead_processes_go_and_a_read_only_file_is_not_replaced() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("p.toml");
        fs::write(&file, "CFBS_K1_A = 10.0\n").unwrap();
        // pid 0 is never a user process; our own pid is ours
        let dead = dir.path().join(".p.toml.4000000000.3.tmp");
        let dead2 = dir.path().join(".p.toml.0.0.tmp");
        let ours = dir.path().join(format!(".p.toml.{}.0.tmp", std::process::id()));
        let other = dir.path().join(".q.toml.0.0.tmp");
        for f in [&dead, &dead2, &ours, &other] {
            fs::write(f, "x").unwrap();
        }
        let mut removed = remove_stale_temps(&file).unwrap();
        removed.sort();
        assert_eq!(removed, [dead2, dead]);
        assert!(ours.exists() && other.exists());

        fs::set_permissions(&file, fs::Permissions::from_mode(0o444)).unwrap();
        let e = persist(&file, &[("CFBS_K1_A", 12.0)]).unwrap_err();
        assert!(e.to_string().contains("read-only") && e.to_string().contains("p.toml"), "{e}");
        assert_eq!(fs::read_to_string(&file).unwrap(), "CFBS_K1_A = 10.0\n");
    }

    #[test]
    fn the_writer_thread_coalesces_and_the_last_value_wins() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("p.toml");
        fs::write(&file, "CFBS_K1_A = 10.0\n").unwrap();
        let mut w = Persister::start(file.clone()).unwrap();
        for i in 0..50 {
            w.save("CFBS_K1_A", 1.0 + f64::from(i));
        }
        w.save("CFBS_K1_B", 7.0);
        let outcomes = w.finish();
        let written: usize = outcomes.iter().map(|o| *o.as_ref().unwrap()).sum();
        assert_eq!(written, 51, "every value went into some write");
        assert!(outcomes.len() < 51, "writes were coalesced: {} writes", outcomes.len());
        let text = fs::read_to_string(&file).unwrap();
        assert!(text.starts_with("CFBS_K1_A = 50.0\n") && text.contains("CFBS_K1_B"), "{text}");
    }

    #[test]
    fn refuses_text_that_is_not_toml() {
        let err = edit("A = 1\nB = = 2\n", "t", &[(def("CFBS_K1_A"), 2.0)]).unwrap_err();
        assert_eq!(err.line(), Some(2), "{err}");
    }
}
