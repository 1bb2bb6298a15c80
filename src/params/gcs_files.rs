//! Ground-station parameter files: QGroundControl `.params`, MAVProxy `param save` files and
//! ArduPilot `.parm`.
//!
//! - QGC `.params`: `#` comment lines, then one tab-separated line per parameter,
//!   `Vehicle-Id Component-Id Name Value Type` (type 9 = `MAV_PARAM_TYPE_REAL32`).
//! - MAVProxy `param save`: `"%-16.16s %f"` lines, `NAME` padded with spaces, then the value.
//! - ArduPilot `.parm`: `NAME VALUE` separated by any of `,` `=` space or tab; `#` comments.
//!
//! Every value is a REAL32 on the vehicle, so the exports print each value with the shortest
//! decimal text that reads back as the same `f32` (QGC itself prints up to 18 significant
//! digits; MAVProxy's `%f` keeps only 6 decimals, which loses small values such as 1e-7, so
//! [`export_parm`] keeps MAVProxy's layout but not its `%f`). On import, a REAL32 value is
//! read as the shortest decimal of its `f32` (so QGC's `0.100000001490116119` becomes `0.1`,
//! and an `f32` rounding of a range bound stays inside the range).

use std::collections::HashMap;

use super::{check_consistent, find, suggestion, table, ParamError};
use crate::control::aircraft::AircraftSettings;

/// `MAV_PARAM_TYPE_REAL32`, the type of every cfbs parameter on the wire.
pub const MAV_PARAM_TYPE_REAL32: u8 = 9;
/// `MAV_PARAM_TYPE_REAL64`.
const MAV_PARAM_TYPE_REAL64: u8 = 10;

/// A ground-station parameter file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GcsFormat {
    /// QGroundControl `.params`: `sysid compid NAME value type`, tab-separated.
    Qgc,
    /// MAVProxy `param save`: `NAME` padded with spaces, then the value.
    MavProxy,
    /// ArduPilot `.parm`: `NAME,VALUE` (or `=`, space, tab).
    Parm,
}

/// The shortest decimal text that reads back as the same `f32` as `v` (how the exports print).
pub fn real32_text(v: f64) -> String {
    format!("{}", v as f32)
}

/// `v` as the `f64` of its shortest `f32` decimal: what a ground station shows for a REAL32.
/// For a PARAM_SET value this gives `0.1` rather than `0.10000000149011612`.
pub fn real32_to_f64(v: f32) -> f64 {
    if v.is_finite() {
        format!("{v}").parse().unwrap_or(f64::from(v))
    } else {
        f64::from(v)
    }
}

/// Rounds `v` through REAL32 ([`real32_to_f64`]) when it fits one; otherwise keeps it (the
/// range check then reports the value as written).
fn through_real32(v: f64) -> f64 {
    let f = v as f32;
    if f.is_finite() {
        real32_to_f64(f)
    } else {
        v
    }
}

/// A QGroundControl `.params` file for `s`: QGC's header comments, then one line per
/// parameter in table order, `sysid\tcompid\tNAME\tvalue\t9`.
pub fn export_qgc(s: &AircraftSettings, sysid: u8, compid: u8) -> String {
    let mut out = format!(
        "# Onboard parameters for Vehicle {sysid}\n\
         #\n\
         # Stack: cfbs\n\
         # Vehicle: Fixed Wing\n\
         # Version: {}\n\
         #\n\
         # Vehicle-Id Component-Id Name Value Type\n",
        env!("CARGO_PKG_VERSION")
    );
    for d in table() {
        out.push_str(&format!("{sysid}\t{compid}\t{}\t{}\t{MAV_PARAM_TYPE_REAL32}\n", d.name, real32_text(d.get(s))));
    }
    out
}

/// A MAVProxy `param save` / ArduPilot `.parm` file for `s`: a `#` header, then
/// `"%-16.16s value"` lines in table order. The value is [`real32_text`] rather than
/// MAVProxy's `%f` (6 decimals do not round-trip every REAL32); `param load`, Mission Planner
/// and [`import`] all read it.
pub fn export_parm(s: &AircraftSettings) -> String {
    let mut out = format!(
        "# cfbs {} parameters (MAVProxy param save layout, also an ArduPilot .parm)\n\
         # NAME value; values are REAL32, with the shortest digits that read back exactly\n",
        env!("CARGO_PKG_VERSION")
    );
    for d in table() {
        out.push_str(&format!("{:<16.16} {}\n", d.name, real32_text(d.get(s))));
    }
    out
}

/// The data lines of `text`: (1-based line, content without comment or surrounding blanks).
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    text.lines().enumerate().filter_map(|(i, line)| {
        let content = line.split_once('#').map_or(line, |(before, _)| before).trim();
        (!content.is_empty()).then_some((i + 1, content))
    })
}

fn is_parm_separator(c: char) -> bool {
    matches!(c, ',' | '=' | ' ' | '\t')
}

/// Which format `text` is in: QGC when it has QGC's column header or its first data line
/// starts with a number (a vehicle id: parameter names never do), MAVProxy when every data
/// line separates with blanks only, ArduPilot `.parm` otherwise.
pub fn detect(text: &str) -> GcsFormat {
    let qgc_header = text.lines().any(|l| {
        let l = l.trim_start_matches(['#', ' ', '\u{feff}']);
        l.starts_with("Vehicle-Id") || l.starts_with("Onboard parameters")
    });
    let first_is_number = data_lines(text)
        .next()
        .and_then(|(_, l)| l.split(is_parm_separator).next())
        .is_some_and(|t| t.parse::<u64>().is_ok());
    if qgc_header || first_is_number {
        GcsFormat::Qgc
    } else if data_lines(text).all(|(_, l)| !l.contains([',', '='])) {
        GcsFormat::MavProxy
    } else {
        GcsFormat::Parm
    }
}

/// Applies a ground-station parameter file (format auto-detected by [`detect`]) on top of
/// `base`; `origin` names it in errors.
///
/// Refused with `origin:line` and the reason: an unknown name (with a did-you-mean), a value
/// that is not a number, non-finite, out of range or not whole for a flag/choice, a name set
/// twice, a line that is not `NAME VALUE`, a QGC line without 5 columns, a QGC type outside
/// 1..=10 (integer types 1-8 and REAL64 are accepted and converted; REAL32 is read through
/// `f32`), or a file without any parameter line. Then the result must pass
/// [`check_consistent`]. Nothing is half-applied: `base` is only read.
pub fn import(text: &str, origin: &str, base: &AircraftSettings) -> Result<AircraftSettings, ParamError> {
    let format = detect(text);
    let invalid = |line: usize, reason: String| ParamError::Invalid { path: origin.into(), line, reason };
    let mut s = *base;
    let mut seen: HashMap<&'static str, usize> = HashMap::new();
    for (line, content) in data_lines(text) {
        let (name, value) = match format {
            GcsFormat::Qgc => qgc_entry(content).map_err(|r| invalid(line, r))?,
            GcsFormat::MavProxy | GcsFormat::Parm => parm_entry(content).map_err(|r| invalid(line, r))?,
        };
        let Some((_, def)) = find(name) else {
            return Err(invalid(line, format!("unknown parameter {name}{}", suggestion(name))));
        };
        if let Some(first) = seen.insert(def.name, line) {
            return Err(invalid(line, format!("{name} is set twice (first on line {first})")));
        }
        def.set(&mut s, value).map_err(|r| invalid(line, r))?;
    }
    if seen.is_empty() {
        return Err(invalid(
            1,
            "no parameter lines (expected a QGC .params, MAVProxy param save or ArduPilot .parm file)".into(),
        ));
    }
    check_consistent(&s).map_err(|reason| ParamError::Inconsistent { path: origin.into(), reason })?;
    Ok(s)
}

/// A number, or the reason it is not one.
fn number(name: &str, text: &str) -> Result<f64, String> {
    text.parse::<f64>().map_err(|_| format!("{name}: {text:?} is not a number"))
}

/// `NAME VALUE` of a MAVProxy / ArduPilot line.
fn parm_entry(content: &str) -> Result<(&str, f64), String> {
    let fields: Vec<&str> = content.split(is_parm_separator).filter(|f| !f.is_empty()).collect();
    let [name, value] = fields[..] else {
        return Err(format!("expected NAME VALUE (separated by ',', '=', spaces or a tab), got {content:?}"));
    };
    Ok((name, through_real32(number(name, value)?)))
}

/// `sysid compid NAME value type` of a QGC line (tab-separated; any blanks accepted).
fn qgc_entry(content: &str) -> Result<(&str, f64), String> {
    let fields: Vec<&str> = content.split_whitespace().collect();
    let [sysid, compid, name, value, kind] = fields[..] else {
        return Err(format!(
            "expected 5 tab-separated columns (Vehicle-Id Component-Id Name Value Type), got {}",
            fields.len()
        ));
    };
    for (what, id) in [("vehicle id", sysid), ("component id", compid)] {
        if id.parse::<u8>().is_err() {
            return Err(format!("{what} {id:?} is not a number 0-255"));
        }
    }
    let kind: u8 = match kind.parse() {
        Ok(k @ 1..=10) => k,
        _ => {
            return Err(format!(
            "{name}: type {kind:?} is not a MAVLink parameter type 1-10 (cfbs writes {MAV_PARAM_TYPE_REAL32} = REAL32)"
        ))
        }
    };
    let v = number(name, value)?;
    let v = match kind {
        MAV_PARAM_TYPE_REAL32 => through_real32(v),
        MAV_PARAM_TYPE_REAL64 => v,
        _ if v.is_finite() && v.fract() != 0.0 => {
            return Err(format!("{name}: {value} is not a whole number, but its type {kind} is an integer type"))
        }
        _ => v,
    };
    Ok((name, v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_the_three_formats() {
        assert_eq!(detect("# Vehicle-Id Component-Id Name Value Type\n1\t1\tCFBS_K1_A\t10\t9\n"), GcsFormat::Qgc);
        assert_eq!(detect("1\t1\tCFBS_K1_A\t10\n"), GcsFormat::Qgc);
        assert_eq!(detect("CFBS_K1_A        10.000000\n"), GcsFormat::MavProxy);
        assert_eq!(detect("# x\nCFBS_K1_A,10\nCFBS_K1_B=3\n"), GcsFormat::Parm);
    }

    #[test]
    fn real32_values_read_as_their_shortest_decimal() {
        assert_eq!(real32_to_f64(0.1), 0.1);
        assert_eq!(through_real32(f64::from(0.1f32)), 0.1);
        assert_eq!(real32_text(0.6), "0.6");
        assert_eq!(real32_text(1.0), "1");
        // f32(0.6) is above 0.6, the top of CFBS_XCG: read through f32 it stays in range.
        let s = import("1\t1\tCFBS_XCG\t0.60000002384185791\t9\n", "t", &AircraftSettings::default()).unwrap();
        assert_eq!(s.xcg, 0.6);
    }

    #[test]
    fn integer_types_are_converted() {
        let s = import("1\t1\tCFBS_SAT_COMP\t1\t6\n", "t", &AircraftSettings::default()).unwrap();
        assert!(s.saturation_compensation);
        let err = import("1\t1\tCFBS_K1_A\t1.5\t6\n", "t", &AircraftSettings::default()).unwrap_err();
        assert!(err.to_string().contains("integer type"), "{err}");
        let err = import("1\t1\tCFBS_K1_A\t1.5\t11\n", "t", &AircraftSettings::default()).unwrap_err();
        assert!(err.to_string().contains("type \"11\""), "{err}");
    }

    #[test]
    fn duplicates_and_empty_files_are_refused() {
        let err = import("CFBS_K1_A 1\n\nCFBS_K1_A 2\n", "f.parm", &AircraftSettings::default()).unwrap_err();
        assert_eq!(err.to_string(), "f.parm:3: CFBS_K1_A is set twice (first on line 1)");
        assert_eq!(import("# nothing\n", "f", &AircraftSettings::default()).unwrap_err().line(), Some(1));
    }
}
