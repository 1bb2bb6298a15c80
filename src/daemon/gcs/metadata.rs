//! Component metadata and the packed parameter file, generated from the one parameter table and
//! served over MAVLink FTP ([`super::ftp`]).
//!
//! - [`GENERAL_URI`]: the general metadata JSON (COMP_METADATA_TYPE_GENERAL), which points at
//!   [`PARAMETER_URI`]: the parameter metadata JSON (name, type, default, range, units, short and
//!   long description, reboot-required, group) that QGroundControl's parameter editor shows.
//!   Both follow the MAVLink repository's `component_metadata/*.schema.json`. COMPONENT_METADATA
//!   (and the deprecated COMPONENT_INFORMATION) point at the general file, with its CRC32.
//! - [`PARAM_PCK`]: every parameter in the packed format ArduPilot serves and MAVProxy reads
//!   (`@PARAM/param.pck`, with `?withdefaults=1` the defaults too).

// COMPONENT_INFORMATION is deprecated, and still asked for by QGroundControl 4.x.
#![allow(deprecated)]

use sim_bridge::wire::dialect::*;

use crate::control::aircraft::AircraftSettings;
use crate::params::{self, Apply};

/// FTP path of the general metadata JSON.
pub const GENERAL_PATH: &str = "@META/general.json";
/// FTP path of the parameter metadata JSON.
pub const PARAMETER_PATH: &str = "@META/parameter.json";
/// FTP path of the packed parameter file.
pub const PARAM_PCK: &str = "@PARAM/param.pck";
/// MAVLink FTP URI of the general metadata JSON.
pub const GENERAL_URI: &str = "mftp://@META/general.json";
/// MAVLink FTP URI of the parameter metadata JSON.
pub const PARAMETER_URI: &str = "mftp://@META/parameter.json";

/// The static metadata files (built once: they depend on the table only) and their CRC32s.
#[derive(Debug, Clone)]
pub struct Metadata {
    /// The general metadata JSON.
    pub general: Vec<u8>,
    /// The parameter metadata JSON.
    pub parameter: Vec<u8>,
    /// CRC32 of `general`.
    pub general_crc: u32,
}

impl Default for Metadata {
    fn default() -> Self {
        Self::new()
    }
}

impl Metadata {
    /// Builds both files from the parameter table.
    pub fn new() -> Self {
        let parameter = serde_json::to_vec_pretty(&parameter_json()).unwrap_or_default();
        let general = serde_json::to_vec_pretty(&general_json(crc32fast::hash(&parameter))).unwrap_or_default();
        Metadata { general_crc: crc32fast::hash(&general), general, parameter }
    }

    /// COMPONENT_METADATA pointing at the general file.
    pub fn component_metadata(&self, time_boot_ms: u32) -> MavMessage {
        MavMessage::COMPONENT_METADATA(COMPONENT_METADATA_DATA {
            time_boot_ms,
            file_crc: self.general_crc,
            uri: mavlink_core::types::CharArray::from(GENERAL_URI),
        })
    }

    /// The deprecated COMPONENT_INFORMATION, for ground stations that still ask for it.
    pub fn component_information(&self, time_boot_ms: u32) -> MavMessage {
        MavMessage::COMPONENT_INFORMATION(COMPONENT_INFORMATION_DATA {
            time_boot_ms,
            general_metadata_file_crc: self.general_crc,
            peripherals_metadata_file_crc: 0,
            general_metadata_uri: mavlink_core::types::CharArray::from(GENERAL_URI),
            peripherals_metadata_uri: mavlink_core::types::CharArray::from(""),
        })
    }
}

/// The general metadata (COMP_METADATA_TYPE_GENERAL): who we are and where the parameter
/// metadata is.
pub fn general_json(parameter_crc: u32) -> serde_json::Value {
    serde_json::json!({
        "version": 1,
        "vendorName": "cfbs",
        "modelName": "cfbs adaptive command-filtered backstepping (F-16 inner loop)",
        "firmwareVersion": env!("CARGO_PKG_VERSION"),
        "metadataTypes": [
            { "type": 1, "uri": PARAMETER_URI, "fileCrc": parameter_crc },
        ],
    })
}

/// The parameter metadata (COMP_METADATA_TYPE_PARAMETER) of every parameter in the table.
pub fn parameter_json() -> serde_json::Value {
    let rows: Vec<serde_json::Value> = params::table()
        .iter()
        .map(|d| {
            let effect = match d.apply {
                Apply::Live => "Takes effect at the next control step, without resetting the controller.",
                Apply::Restart => "Takes effect when cfbs restarts: set it in the parameter file.",
            };
            let unit = if d.unit.is_empty() { String::new() } else { format!(" {}", d.unit) };
            let mut row = serde_json::json!({
                "name": d.name,
                "type": "Float",
                "shortDesc": d.doc,
                "longDesc": format!("{}. Range {}..{}{unit}. {effect}", d.doc, d.min, d.max),
                "default": d.default_value(),
                "min": d.min,
                "max": d.max,
                "rebootRequired": d.apply == Apply::Restart,
                "group": d.group(),
            });
            if !d.unit.is_empty() {
                row["units"] = d.unit.into();
            }
            if d.integer {
                row["decimalPlaces"] = 0.into();
                row["increment"] = 1.0.into();
            }
            row
        })
        .collect();
    serde_json::json!({ "version": 3, "parameters": rows })
}

/// The packed parameter file (magic 0x671b, or 0x671c with defaults): a header (magic, count,
/// total count; u16 little-endian), then per parameter a type byte (4 = float; bit 4 set when a
/// default follows), a byte (name length − 1) << 4 | (characters shared with the previous
/// name), the rest of the name, the f32 value and, with defaults, the f32 default when it
/// differs from the value.
pub fn param_pck(settings: &AircraftSettings, with_defaults: bool) -> Vec<u8> {
    let t = params::table();
    let mut out = Vec::with_capacity(16 * t.len());
    let magic: u16 = if with_defaults { 0x671c } else { 0x671b };
    out.extend_from_slice(&magic.to_le_bytes());
    out.extend_from_slice(&(t.len() as u16).to_le_bytes());
    out.extend_from_slice(&(t.len() as u16).to_le_bytes());
    let mut last: &[u8] = &[];
    for d in t {
        let name = d.name.as_bytes();
        // At most 15 shared characters, and at least one of the name's own.
        let common = name.iter().zip(last).take_while(|(a, b)| a == b).count().min(15).min(name.len() - 1);
        let tail = &name[common..];
        let value = d.get(settings) as f32;
        let default = d.default_value() as f32;
        let has_default = with_defaults && default.to_bits() != value.to_bits();
        out.push(4 | if has_default { 0x10 } else { 0 });
        out.push((((tail.len() - 1) as u8) << 4) | common as u8);
        out.extend_from_slice(tail);
        out.extend_from_slice(&value.to_le_bytes());
        if has_default {
            out.extend_from_slice(&default.to_le_bytes());
        }
        last = name;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A decoder written from MAVProxy's `param_ftp.ftp_param_decode`, to check the layout.
    fn decode(data: &[u8]) -> Vec<(String, f32, Option<f32>)> {
        let magic = u16::from_le_bytes([data[0], data[1]]);
        let total = u16::from_le_bytes([data[4], data[5]]) as usize;
        let mut rest = &data[6..];
        let mut last = Vec::new();
        let mut out = Vec::new();
        while !rest.is_empty() {
            let (ptype, plen) = (rest[0], rest[1]);
            assert_eq!(ptype & 0x0f, 4);
            let has_default = magic == 0x671c && ptype & 0x10 != 0;
            let name_len = usize::from(plen >> 4) + 1;
            let common = usize::from(plen & 0x0f);
            let mut name = last[..common].to_vec();
            name.extend_from_slice(&rest[2..2 + name_len]);
            let at = 2 + name_len;
            let v = f32::from_le_bytes(rest[at..at + 4].try_into().expect("4 bytes"));
            let d = has_default.then(|| f32::from_le_bytes(rest[at + 4..at + 8].try_into().expect("4 bytes")));
            rest = &rest[at + 4 + if has_default { 4 } else { 0 }..];
            out.push((String::from_utf8(name.clone()).expect("ascii"), v, d));
            last = name;
        }
        assert_eq!(out.len(), total);
        out
    }

    #[test]
    fn param_pck_holds_every_parameter_with_its_value_and_changed_defaults() {
        let mut s = AircraftSettings::default();
        s.k1[0] = 12.5;
        let t = params::table();
        let plain = decode(&param_pck(&s, false));
        assert_eq!(plain.len(), t.len());
        for ((name, v, d), def) in plain.iter().zip(t) {
            assert_eq!((name.as_str(), *v, *d), (def.name, def.get(&s) as f32, None));
        }
        let with = decode(&param_pck(&s, true));
        let changed: Vec<_> = with.iter().filter(|(_, _, d)| d.is_some()).collect();
        assert_eq!(changed.len(), 1);
        assert_eq!(changed[0].0, "CFBS_K1_A");
        assert_eq!(changed[0].2, Some(t[0].default_value() as f32));
    }

    #[test]
    fn parameter_metadata_matches_the_table() {
        let m = Metadata::new();
        let p: serde_json::Value = serde_json::from_slice(&m.parameter).expect("json");
        let rows = p["parameters"].as_array().expect("array");
        assert_eq!(rows.len(), params::table().len());
        let nn = rows.iter().find(|r| r["name"] == "CFBS_NN_INPUT").expect("NN_INPUT");
        assert_eq!(nn["rebootRequired"], true);
        assert_eq!(nn["decimalPlaces"], 0);
        let g: serde_json::Value = serde_json::from_slice(&m.general).expect("json");
        assert_eq!(g["metadataTypes"][0]["uri"], PARAMETER_URI);
        assert_eq!(g["metadataTypes"][0]["fileCrc"], crc32fast::hash(&m.parameter));
    }
}
