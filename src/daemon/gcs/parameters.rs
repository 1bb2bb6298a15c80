//! The parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET over the one
//! parameter table, REAL32 for every value, the table's fixed index order.
//!
//! Every PARAM_SET is answered with a PARAM_VALUE (the unchanged value when refused, plus a
//! STATUSTEXT naming the cause), whatever its param_type: values travel as REAL32, so a
//! PARAM_SET whose param_type is 0 or 255 (which the dialect cannot decode) is read as REAL32 by
//! [`raw_param_set`] and handled the same way.

use sim_bridge::wire::dialect::*;

use crate::control::aircraft::AircraftSettings;
use crate::daemon::vehicle::{Flier, VehicleCore};
use crate::params::{self, Apply};

/// The outcome of a PARAM_SET.
#[derive(Debug, Clone, PartialEq)]
pub enum SetOutcome {
    /// Applied: the value is in force (and is the one to persist).
    Applied {
        /// Table index.
        index: usize,
        /// The value, table units.
        value: f64,
    },
    /// The value already in force (nothing to do).
    Unchanged {
        /// Table index.
        index: usize,
    },
    /// Refused, with the reason; `index` is the parameter's when it exists.
    Refused {
        /// Table index, if the name is known.
        index: Option<usize>,
        /// Why.
        reason: String,
    },
}

/// PARAM_VALUE for table entry `index` with the value in `settings`.
pub fn value(index: usize, settings: &AircraftSettings) -> MavMessage {
    let t = params::table();
    let d = &t[index];
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: d.get(settings) as f32,
        param_count: t.len() as u16,
        param_index: index as u16,
        param_id: mavlink_core::types::CharArray::from(d.name),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// The whole list, in index order.
pub fn list(settings: &AircraftSettings, out: &mut Vec<MavMessage>) {
    out.extend((0..params::table().len()).map(|i| value(i, settings)));
}

/// PARAM_REQUEST_READ: by index when `param_index` ≥ 0, else by name. Err: the reason.
pub fn read(m: &PARAM_REQUEST_READ_DATA, settings: &AircraftSettings) -> Result<MavMessage, String> {
    let index = if m.param_index >= 0 {
        Some(m.param_index as usize).filter(|i| *i < params::table().len())
    } else {
        m.param_id.to_str().ok().and_then(params::find).map(|(i, _)| i)
    };
    match index {
        Some(i) => Ok(value(i, settings)),
        None => Err(format!("no parameter {} / index {}", m.param_id.to_str().unwrap_or("?"), m.param_index)),
    }
}

/// Applies a PARAM_SET named `name` with the REAL32 `value` to the core (the table's range and
/// consistency checked, restart-only parameters refused unless unchanged).
pub fn set(name: &str, value: f32, core: &mut VehicleCore) -> SetOutcome {
    let Some((index, def)) = params::find(name) else {
        return SetOutcome::Refused { index: None, reason: format!("no parameter {name}") };
    };
    let refused = |reason: String| SetOutcome::Refused { index: Some(index), reason };
    // REAL32 on the wire: take the f32's shortest decimal (0.1, not 0.10000000149), so a
    // value at the edge of the range is not refused for its f32 rounding.
    let v = params::gcs_files::real32_to_f64(value);
    let mut s = settings_of(core);
    if def.apply == Apply::Restart {
        if (def.get(&s) as f32) == value {
            return SetOutcome::Unchanged { index };
        }
        return refused(format!("{name} needs a restart: set it in the file"));
    }
    // Checked against the nominal airframe the controller already holds (no re-parse).
    let consistent = |s: &AircraftSettings| match core.flier() {
        Flier::Cfbs(c) => params::check_consistent_with(s, c.nominal()),
        Flier::Pid(_) => Ok(()),
    };
    if let Err(e) = def.set(&mut s, v).and_then(|()| consistent(&s)) {
        return refused(e);
    }
    if let Err(e) = set_settings(core, s) {
        return refused(e);
    }
    SetOutcome::Applied { index, value: v }
}

/// A PARAM_SET the dialect could not decode (its param_type is not a MAV_PARAM_TYPE, e.g. 0 or
/// 255), read from the raw payload: (value, target system, target component, name).
pub fn raw_param_set(payload: &[u8; 255]) -> (f32, u8, u8, String) {
    // Wire order: param_value f32, target_system, target_component, param_id[16], param_type.
    let value = f32::from_le_bytes([payload[0], payload[1], payload[2], payload[3]]);
    let id = &payload[6..22];
    let end = id.iter().position(|b| *b == 0).unwrap_or(id.len());
    (value, payload[4], payload[5], String::from_utf8_lossy(&id[..end]).into_owned())
}

/// The controller's live settings (the PID baseline has none: the defaults are shown).
pub fn settings_of(core: &VehicleCore) -> AircraftSettings {
    match core.flier() {
        Flier::Cfbs(c) => *c.settings(),
        Flier::Pid(_) => Default::default(),
    }
}

fn set_settings(core: &mut VehicleCore, s: AircraftSettings) -> Result<(), String> {
    match core.flier_mut() {
        Flier::Cfbs(c) => c.set_settings(s).map_err(|e| e.to_string()),
        Flier::Pid(_) => Err("the PID baseline has no live parameters".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::gcs::tests::core;

    #[test]
    fn set_applies_in_range_and_refuses_with_the_cause() {
        let mut c = core();
        let (i, _) = params::find("CFBS_K1_A").expect("K1_A");
        assert_eq!(set("CFBS_K1_A", 12.5, &mut c), SetOutcome::Applied { index: i, value: 12.5 });
        assert_eq!(settings_of(&c).k1[0], 12.5);
        let SetOutcome::Refused { index: Some(j), reason } = set("CFBS_K1_A", 1e6, &mut c) else { panic!() };
        assert_eq!(j, i);
        assert!(reason.contains("outside its range"), "{reason}");
        let SetOutcome::Refused { reason, .. } = set("CFBS_K1_A", f32::NAN, &mut c) else { panic!() };
        assert!(reason.contains("finite"), "{reason}");
        let SetOutcome::Refused { index: None, reason } = set("NOPE", 1.0, &mut c) else { panic!() };
        assert!(reason.contains("no parameter NOPE"), "{reason}");
        let SetOutcome::Refused { reason, .. } = set("CFBS_NN_INPUT", 0.0, &mut c) else { panic!() };
        assert!(reason.contains("restart"), "{reason}");
        assert_eq!(settings_of(&c).k1[0], 12.5, "refusals keep the value");
    }

    #[test]
    fn raw_param_set_reads_the_wire_layout() {
        let mut p = [0u8; 255];
        p[..4].copy_from_slice(&3.5f32.to_le_bytes());
        p[4] = 1;
        p[5] = 1;
        p[6..15].copy_from_slice(b"CFBS_K1_B");
        p[22] = 255;
        assert_eq!(raw_param_set(&p), (3.5, 1, 1, "CFBS_K1_B".to_string()));
    }
}
