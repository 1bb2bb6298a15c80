//! `.tlog` telemetry logs: every record is an 8-byte big-endian Unix timestamp in
//! microseconds followed by one raw MAVLink packet (what pymavlink's `mavlogdump.py`
//! and MAVProxy read).
//!
//! The writer buffers in memory (no allocation per record once the buffer exists) and
//! is flushed and synced on [`TlogWriter::finish`]; the daemon calls that on shutdown.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Buffer size: about 1000 HIL packets between writes to the file.
const BUFFER_BYTES: usize = 128 * 1024;

/// Why the tlog could not be written.
#[derive(Debug, thiserror::Error)]
#[error("tlog {path}: {source}")]
pub struct TlogError {
    /// The file.
    pub path: String,
    /// The I/O error.
    #[source]
    pub source: std::io::Error,
}

/// A `.tlog` writer.
#[derive(Debug)]
pub struct TlogWriter {
    out: BufWriter<File>,
    path: PathBuf,
    records: u64,
    failed: bool,
}

impl TlogWriter {
    /// Creates (truncates) `path`, creating its folder if needed.
    pub fn create(path: &Path) -> Result<Self, TlogError> {
        let err = |source| TlogError { path: path.display().to_string(), source };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(err)?;
        }
        let file = File::create(path).map_err(err)?;
        Ok(TlogWriter {
            out: BufWriter::with_capacity(BUFFER_BYTES, file),
            path: path.to_path_buf(),
            records: 0,
            failed: false,
        })
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records written.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Appends one packet stamped `unix_us`. After the first I/O error the log stops
    /// (the error is returned once; the flight goes on).
    pub fn record(&mut self, unix_us: u64, packet: &[u8]) -> Result<(), TlogError> {
        if self.failed {
            return Ok(());
        }
        let r = self.out.write_all(&unix_us.to_be_bytes()).and_then(|()| self.out.write_all(packet));
        match r {
            Ok(()) => {
                self.records += 1;
                Ok(())
            }
            Err(source) => {
                self.failed = true;
                Err(TlogError { path: self.path.display().to_string(), source })
            }
        }
    }

    /// Flushes the buffer and syncs the file to disk.
    pub fn finish(&mut self) -> Result<(), TlogError> {
        let err = |source| TlogError { path: self.path.display().to_string(), source };
        self.out.flush().map_err(err)?;
        self.out.get_ref().sync_all().map_err(err)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_timestamp_then_packet_and_survive_finish() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("sub/flight.tlog");
        let mut t = TlogWriter::create(&p).expect("create");
        t.record(0x0102_0304_0506_0708, &[0xFD, 1, 2]).expect("record");
        t.record(42, &[0xFD]).expect("record");
        t.finish().expect("finish");
        let bytes = std::fs::read(&p).expect("read");
        assert_eq!(bytes, [1, 2, 3, 4, 5, 6, 7, 8, 0xFD, 1, 2, 0, 0, 0, 0, 0, 0, 0, 42, 0xFD]);
        assert_eq!(t.records(), 2);
    }

    #[test]
    fn an_unwritable_path_is_an_error_naming_it() {
        let dir = tempfile::tempdir().expect("tempdir");
        let file = dir.path().join("f");
        std::fs::write(&file, b"x").expect("write");
        let e = TlogWriter::create(&file.join("x.tlog")).expect_err("under a file");
        assert!(e.to_string().contains("x.tlog"));
    }
}
