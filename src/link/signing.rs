//! MAVLink 2 signing keys (`--signing-key <file>`).
//!
//! The file holds either the 32-byte key as 64 hex digits, or a passphrase whose SHA-256 is
//! the key (how MAVProxy's `signing setup <passphrase>` and pymavlink users derive it).
//! Surrounding whitespace is ignored.

use std::path::Path;

use sha2::{Digest, Sha256};
use sim_bridge::wire::{frame_is_signed, signature_valid, SigningConfig, SigningData};

/// Why a key file was refused.
#[derive(Debug, thiserror::Error)]
pub enum SigningKeyError {
    /// The file could not be read.
    #[error("{path}: cannot read signing key: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is empty.
    #[error("{path}: empty signing key file (64 hex digits or a passphrase)")]
    Empty {
        /// The file.
        path: String,
    },
}

/// The key of a key file's text: 64 hex digits as bytes, anything else hashed with SHA-256.
pub fn key_from_text(text: &str) -> Option<[u8; 32]> {
    let t = text.trim();
    if t.is_empty() {
        return None;
    }
    if t.len() == 64 && t.bytes().all(|b| b.is_ascii_hexdigit()) {
        let mut key = [0u8; 32];
        for (i, k) in key.iter_mut().enumerate() {
            *k = u8::from_str_radix(&t[2 * i..2 * i + 2], 16).ok()?;
        }
        return Some(key);
    }
    Some(Sha256::digest(t.as_bytes()).into())
}

/// Reads a key file.
pub fn load_key(path: &Path) -> Result<[u8; 32], SigningKeyError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SigningKeyError::Io { path: p.clone(), source })?;
    key_from_text(&text).ok_or(SigningKeyError::Empty { path: p })
}

/// Signing state for the ground-station link: outgoing frames signed, link id 0.
pub fn signing_data(key: [u8; 32]) -> SigningData {
    SigningData::from_config(SigningConfig::new(key, 0, true, false))
}

/// A signed timestamp may be at most this far ahead of our clock (10 µs units: one minute).
pub const MAX_AHEAD_10US: u64 = 60 * 100_000;

/// MAVLink 2 signing timestamps count 10 µs since 2015-01-01 00:00 UTC.
const SIGNING_EPOCH_UNIX_US: u64 = 1_420_070_400 * 1_000_000;

/// The signing timestamp (10 µs units since 2015) of a signed frame: the 6 bytes after the
/// link id in the 13-byte signature block at its end.
pub fn signature_timestamp(frame: &[u8]) -> Option<u64> {
    if !frame_is_signed(frame) || frame.len() < 13 {
        return None;
    }
    let at = frame.len() - 12;
    let mut b = [0u8; 8];
    b[..6].copy_from_slice(&frame[at..at + 6]);
    Some(u64::from_le_bytes(b))
}

/// What [`check_signature`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signature {
    /// Not signed (or MAVLink 1).
    Unsigned,
    /// Signed, verified, and its timestamp is accepted (and adopted by the replay check).
    Valid,
    /// Signed but refused.
    Refused(Refusal),
}

/// Why a signed frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The timestamp is more than [`MAX_AHEAD_10US`] ahead of our clock (never adopted).
    Future,
    /// Wrong key, a replayed or old timestamp, or a malformed frame.
    Invalid,
}

/// Checks a frame's signature with `signing` at wall time `now_unix_us`. A timestamp more than
/// a minute ahead of our clock is refused before the replay check sees it, so a signer whose
/// clock is wrong can never push the accepted timestamps into the future and lock out correctly
/// clocked signers.
pub fn check_signature(frame: &[u8], signing: &SigningData, now_unix_us: u64) -> Signature {
    let Some(ts) = signature_timestamp(frame) else { return Signature::Unsigned };
    let now = now_unix_us.saturating_sub(SIGNING_EPOCH_UNIX_US) / 10;
    if ts > now.saturating_add(MAX_AHEAD_10US) {
        return Signature::Refused(Refusal::Future);
    }
    if signature_valid(frame, signing) {
        Signature::Valid
    } else {
        Signature::Refused(Refusal::Invalid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_keys_are_bytes_and_passphrases_are_hashed() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF\n";
        let k = key_from_text(hex).expect("hex");
        assert_eq!(k[..4], [0x00, 0x11, 0x22, 0x33]);
        assert_eq!(k[31], 0xFF);
        // sha256("secret")
        let k = key_from_text("  secret \n").expect("passphrase");
        assert_eq!(k[..4], [0x2b, 0xb8, 0x0d, 0x53]);
        assert!(key_from_text(" \n").is_none());
    }
}
