//! MAVLink 2 signing keys (`--signing-key <file>`).
//!
//! The file holds either the 32-byte key as 64 hex digits, or a passphrase whose SHA-256 is
//! the key (how MAVProxy's `signing setup <passphrase>` and pymavlink users derive it).
//! Surrounding whitespace is ignored.

use std::path::Path;

use sha2::{Digest, Sha256};
use sim_bridge::wire::{SigningConfig, SigningData};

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
