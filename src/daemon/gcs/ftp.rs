//! MAVLink FTP, server side, read-only (FILE_TRANSFER_PROTOCOL; <https://mavlink.io/en/services/ftp.html>).
//!
//! Files are virtual, produced by the caller when opened (a snapshot per session): the packed
//! parameters `@PARAM/param.pck` and the component metadata `@META/*.json`. Implemented: None,
//! TerminateSession, ResetSessions, ListDirectory, OpenFileRO, ReadFile, BurstReadFile,
//! CalcFileCRC32. Writes are NAKed FileProtected, unknown opcodes UnknownCommand.
//!
//! The session is the one the request names (as ArduPilot does; MAVProxy picks its own and
//! QGroundControl takes the one the ACK returns), kept per client, so a resent OpenFileRO reopens
//! the same session; ResetSessions closes the client's own sessions, and a session idle for
//! [`SESSION_IDLE`] is closed. Replies carry the request's sequence number + 1; every request is answered, and a
//! resent request gets the same answer again (reads are idempotent).

use std::time::{Duration, Instant};

/// Payload header length.
pub const HEADER_LEN: usize = 12;
/// Largest data part of a payload.
pub const MAX_DATA: usize = 251 - HEADER_LEN;
/// Open sessions at most.
pub const MAX_SESSIONS: usize = 4;
/// Packets per BurstReadFile request at most (the client asks for the next burst).
pub const BURST_PACKETS: usize = 32;
/// A session unused this long is closed (a client that went away without TerminateSession).
pub const SESSION_IDLE: Duration = Duration::from_secs(30);

/// FTP opcodes.
pub mod op {
    /// Ignored, always ACKed.
    pub const NONE: u8 = 0;
    /// Closes a session.
    pub const TERMINATE_SESSION: u8 = 1;
    /// Closes every session.
    pub const RESET_SESSIONS: u8 = 2;
    /// Lists a directory from an entry index.
    pub const LIST_DIRECTORY: u8 = 3;
    /// Opens a file for reading.
    pub const OPEN_FILE_RO: u8 = 4;
    /// Reads from an offset.
    pub const READ_FILE: u8 = 5;
    /// First of the write opcodes (CreateFile).
    pub const CREATE_FILE: u8 = 6;
    /// Last of the write opcodes (Rename).
    pub const RENAME: u8 = 13;
    /// CRC32 of a file.
    pub const CALC_FILE_CRC32: u8 = 14;
    /// Streams a file from an offset.
    pub const BURST_READ_FILE: u8 = 15;
    /// Success.
    pub const ACK: u8 = 128;
    /// Failure, with an error code.
    pub const NAK: u8 = 129;
}

/// FTP NAK error codes.
pub mod err {
    /// The session is not open.
    pub const INVALID_SESSION: u8 = 4;
    /// Every session is in use.
    pub const NO_SESSIONS_AVAILABLE: u8 = 5;
    /// Offset past the end of a file or directory.
    pub const EOF: u8 = 6;
    /// Unknown opcode.
    pub const UNKNOWN_COMMAND: u8 = 7;
    /// Write-protected (this server is read-only).
    pub const FILE_PROTECTED: u8 = 9;
    /// No such file or directory.
    pub const FILE_NOT_FOUND: u8 = 10;
}

/// One FTP payload (header + data), as carried by FILE_TRANSFER_PROTOCOL.payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// Sequence number.
    pub seq: u16,
    /// Session id.
    pub session: u8,
    /// Opcode.
    pub opcode: u8,
    /// Size of the data (requests: path length or read size).
    pub size: u8,
    /// In replies: the request's opcode.
    pub req_opcode: u8,
    /// In burst replies: the last packet of this burst.
    pub burst_complete: u8,
    /// Offset (file bytes, or directory entries).
    pub offset: u32,
    /// The data part (only `size` bytes are meaningful in requests).
    pub data: Vec<u8>,
}

impl Packet {
    /// Parses a payload.
    pub fn parse(p: &[u8; 251]) -> Packet {
        let size = p[4];
        Packet {
            seq: u16::from_le_bytes([p[0], p[1]]),
            session: p[2],
            opcode: p[3],
            size,
            req_opcode: p[5],
            burst_complete: p[6],
            offset: u32::from_le_bytes([p[8], p[9], p[10], p[11]]),
            data: p[HEADER_LEN..HEADER_LEN + usize::from(size).min(MAX_DATA)].to_vec(),
        }
    }

    /// Writes the payload (size = the data's length).
    pub fn encode(&self) -> [u8; 251] {
        let mut p = [0u8; 251];
        p[0..2].copy_from_slice(&self.seq.to_le_bytes());
        p[2] = self.session;
        p[3] = self.opcode;
        let n = self.data.len().min(MAX_DATA);
        p[4] = n as u8;
        p[5] = self.req_opcode;
        p[6] = self.burst_complete;
        p[8..12].copy_from_slice(&self.offset.to_le_bytes());
        p[HEADER_LEN..HEADER_LEN + n].copy_from_slice(&self.data[..n]);
        p
    }

    /// The path in a request's data (up to `size` bytes or the first NUL).
    fn path(&self) -> String {
        let end = self.data.iter().position(|b| *b == 0).unwrap_or(self.data.len());
        String::from_utf8_lossy(&self.data[..end]).into_owned()
    }
}

/// What the server can serve: the files of each directory and their contents.
pub trait Files {
    /// The entries of directory `dir` ("" is the root): (name, Some(size) for a file, None for a
    /// directory); None if there is no such directory.
    fn list(&self, dir: &str) -> Option<Vec<(String, Option<u32>)>>;
    /// The contents of `path` (with its query, e.g. `?withdefaults=1`); None if there is none.
    fn open(&self, path: &str) -> Option<Vec<u8>>;
}

#[derive(Debug, Clone)]
struct Session {
    /// The client (system, component) and its session id.
    id: (Client, u8),
    data: Vec<u8>,
    last_used: Instant,
}

/// A ground station: (system id, component id). Sessions are per client, so two ground
/// stations that pick the same session id do not share a file.
pub type Client = (u8, u8);

/// The FTP server's state: the open sessions.
#[derive(Debug, Clone, Default)]
pub struct FtpServer {
    sessions: Vec<Session>,
    /// Requests answered.
    pub requests: u64,
}

fn normalise(path: &str) -> &str {
    path.trim_start_matches('/').trim_end_matches('/')
}

impl FtpServer {
    /// A server with no open session.
    pub fn new() -> Self {
        Self::default()
    }

    /// Open sessions.
    pub fn open_sessions(&self) -> usize {
        self.sessions.len()
    }

    /// Answers one request payload from `client` at `now`: one reply, or several for a burst
    /// read.
    pub fn handle(&mut self, client: Client, now: Instant, payload: &[u8; 251], files: &dyn Files) -> Vec<[u8; 251]> {
        self.requests += 1;
        self.sessions.retain(|s| now.duration_since(s.last_used) < SESSION_IDLE);
        let req = Packet::parse(payload);
        let id = (client, req.session);
        let reply = |opcode: u8, data: Vec<u8>| Packet {
            seq: req.seq.wrapping_add(1),
            session: req.session,
            opcode,
            size: 0,
            req_opcode: req.opcode,
            burst_complete: 0,
            offset: req.offset,
            data,
        };
        let ack = |data: Vec<u8>| reply(op::ACK, data);
        let nak = |code: u8| reply(op::NAK, vec![code]);
        let out = match req.opcode {
            op::NONE => ack(Vec::new()),
            op::TERMINATE_SESSION => match self.sessions.iter().position(|s| s.id == id) {
                Some(i) => {
                    self.sessions.remove(i);
                    ack(Vec::new())
                }
                None => nak(err::INVALID_SESSION),
            },
            op::RESET_SESSIONS => {
                self.sessions.retain(|s| s.id.0 != client);
                ack(Vec::new())
            }
            op::LIST_DIRECTORY => match files.list(normalise(&req.path())) {
                None => nak(err::FILE_NOT_FOUND),
                Some(entries) => {
                    let mut data = Vec::new();
                    for (name, size) in entries.iter().skip(req.offset as usize) {
                        let e = match size {
                            Some(n) => format!("F{name}\t{n}\0"),
                            None => format!("D{name}\0"),
                        };
                        if data.len() + e.len() > MAX_DATA {
                            break;
                        }
                        data.extend_from_slice(e.as_bytes());
                    }
                    if data.is_empty() {
                        nak(err::EOF)
                    } else {
                        ack(data)
                    }
                }
            },
            op::OPEN_FILE_RO => match files.open(normalise(&req.path())) {
                None => nak(err::FILE_NOT_FOUND),
                Some(data) => {
                    self.sessions.retain(|s| s.id != id);
                    if self.sessions.len() >= MAX_SESSIONS {
                        nak(err::NO_SESSIONS_AVAILABLE)
                    } else {
                        let size = data.len() as u32;
                        self.sessions.push(Session { id, data, last_used: now });
                        let mut r = ack(size.to_le_bytes().to_vec());
                        r.offset = 0;
                        r
                    }
                }
            },
            op::READ_FILE | op::BURST_READ_FILE => {
                let Some(s) = self.sessions.iter_mut().find(|s| s.id == id) else {
                    return vec![nak(err::INVALID_SESSION).encode()];
                };
                s.last_used = now;
                let chunk = match usize::from(req.size) {
                    0 => MAX_DATA,
                    n => n.min(MAX_DATA),
                };
                let start = req.offset as usize;
                if start >= s.data.len() {
                    nak(err::EOF)
                } else if req.opcode == op::READ_FILE {
                    ack(s.data[start..(start + chunk).min(s.data.len())].to_vec())
                } else {
                    let mut packets = Vec::new();
                    let mut at = start;
                    while at < s.data.len() && packets.len() < BURST_PACKETS {
                        let end = (at + chunk).min(s.data.len());
                        let mut p = ack(s.data[at..end].to_vec());
                        p.seq = req.seq.wrapping_add(1 + packets.len() as u16);
                        p.offset = at as u32;
                        packets.push(p);
                        at = end;
                    }
                    if let Some(last) = packets.last_mut() {
                        last.burst_complete = 1;
                    }
                    return packets.iter().map(Packet::encode).collect();
                }
            }
            op::CALC_FILE_CRC32 => match files.open(normalise(&req.path())) {
                None => nak(err::FILE_NOT_FOUND),
                Some(data) => ack(crc32fast::hash(&data).to_le_bytes().to_vec()),
            },
            op::CREATE_FILE..=op::RENAME => nak(err::FILE_PROTECTED),
            _ => nak(err::UNKNOWN_COMMAND),
        };
        vec![out.encode()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Two;

    impl Files for Two {
        fn list(&self, dir: &str) -> Option<Vec<(String, Option<u32>)>> {
            match dir {
                "" => Some(vec![("@PARAM".into(), None)]),
                "@PARAM" => Some(vec![("param.pck".into(), Some(500))]),
                _ => None,
            }
        }
        fn open(&self, path: &str) -> Option<Vec<u8>> {
            (path == "@PARAM/param.pck").then(|| (0..500u32).map(|i| i as u8).collect())
        }
    }

    fn request(seq: u16, session: u8, opcode: u8, offset: u32, data: &[u8], size: u8) -> [u8; 251] {
        let mut p =
            Packet { seq, session, opcode, size, req_opcode: 0, burst_complete: 0, offset, data: data.to_vec() }
                .encode();
        p[4] = size;
        p
    }

    const QGC: Client = (255, 190);

    fn one(server: &mut FtpServer, req: [u8; 251]) -> Packet {
        let r = server.handle(QGC, Instant::now(), &req, &Two);
        assert_eq!(r.len(), 1);
        Packet::parse(&r[0])
    }

    #[test]
    fn open_burst_read_and_terminate() {
        let mut s = FtpServer::new();
        let path = b"@PARAM/param.pck";
        let open = one(&mut s, request(7, 226, op::OPEN_FILE_RO, 0, path, path.len() as u8));
        assert_eq!((open.opcode, open.req_opcode, open.seq, open.session), (op::ACK, op::OPEN_FILE_RO, 8, 226));
        assert_eq!(open.data, 500u32.to_le_bytes());
        let burst: Vec<Packet> = s
            .handle(QGC, Instant::now(), &request(8, 226, op::BURST_READ_FILE, 0, &[], 80), &Two)
            .iter()
            .map(Packet::parse)
            .collect();
        assert_eq!(burst.len(), 7, "500 bytes in 80-byte packets");
        let mut file = Vec::new();
        for (i, p) in burst.iter().enumerate() {
            assert_eq!((p.opcode, p.offset as usize, p.burst_complete), (op::ACK, file.len(), u8::from(i == 6)));
            file.extend_from_slice(&p.data);
        }
        assert_eq!(file, Two.open("@PARAM/param.pck").expect("file"));
        let eof = one(&mut s, request(20, 226, op::BURST_READ_FILE, 500, &[], 80));
        assert_eq!((eof.opcode, eof.data.as_slice()), (op::NAK, &[err::EOF][..]));
        let read = one(&mut s, request(21, 226, op::READ_FILE, 490, &[], 80));
        assert_eq!(read.data.len(), 10);
        assert_eq!(one(&mut s, request(22, 226, op::TERMINATE_SESSION, 0, &[], 0)).opcode, op::ACK);
        let gone = one(&mut s, request(23, 226, op::READ_FILE, 0, &[], 80));
        assert_eq!(gone.data, [err::INVALID_SESSION]);
    }

    #[test]
    fn errors_have_the_right_codes() {
        let mut s = FtpServer::new();
        let nak = |s: &mut FtpServer, opcode: u8, data: &[u8]| {
            let r = one(s, request(1, 0, opcode, 0, data, data.len() as u8));
            assert_eq!(r.opcode, op::NAK, "opcode {opcode}");
            r.data[0]
        };
        assert_eq!(nak(&mut s, op::OPEN_FILE_RO, b"@SYS/nope"), err::FILE_NOT_FOUND);
        assert_eq!(nak(&mut s, op::CREATE_FILE, b"x"), err::FILE_PROTECTED);
        assert_eq!(nak(&mut s, 11, b"x"), err::FILE_PROTECTED);
        assert_eq!(nak(&mut s, 99, b""), err::UNKNOWN_COMMAND);
        assert_eq!(nak(&mut s, op::LIST_DIRECTORY, b"nope"), err::FILE_NOT_FOUND);
        let root = one(&mut s, request(1, 0, op::LIST_DIRECTORY, 0, b"/", 1));
        assert_eq!(root.data, b"D@PARAM\0");
        let dir = one(&mut s, request(1, 0, op::LIST_DIRECTORY, 0, b"@PARAM", 6));
        assert_eq!(dir.data, b"Fparam.pck\t500\0");
        assert_eq!(one(&mut s, request(1, 0, op::LIST_DIRECTORY, 1, b"@PARAM", 6)).data, [err::EOF]);
        for session in 0..MAX_SESSIONS as u8 {
            assert_eq!(one(&mut s, request(1, session, op::OPEN_FILE_RO, 0, b"@PARAM/param.pck", 16)).opcode, op::ACK);
        }
        // Reopening a session's id replaces it; a fifth session is refused.
        assert_eq!(one(&mut s, request(2, 0, op::OPEN_FILE_RO, 0, b"@PARAM/param.pck", 16)).opcode, op::ACK);
        let full = one(&mut s, request(3, 9, op::OPEN_FILE_RO, 0, b"@PARAM/param.pck", 16));
        assert_eq!((full.opcode, full.data[0]), (op::NAK, err::NO_SESSIONS_AVAILABLE));
        // Another client's session 0 is its own; idle sessions close.
        let other = s.handle((255, 230), Instant::now(), &request(1, 0, op::READ_FILE, 0, &[], 80), &Two);
        assert_eq!(Packet::parse(&other[0]).data, [err::INVALID_SESSION]);
        let later = Instant::now() + SESSION_IDLE;
        let open = s.handle((255, 230), later, &request(2, 0, op::OPEN_FILE_RO, 0, b"@PARAM/param.pck", 16), &Two);
        assert_eq!(Packet::parse(&open[0]).opcode, op::ACK);
        assert_eq!(s.open_sessions(), 1);
    }
}
