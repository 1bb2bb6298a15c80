//! The mission protocol, for a vehicle that flies no missions: every request a ground station
//! makes gets the reference answer instead of a timeout.
//!
//! - MISSION_REQUEST_LIST for missions: MISSION_COUNT 0 (PX4's answer; QGroundControl requests
//!   the mission list on every connect and pops up an error for anything else, or retries 7
//!   times over 10 s without an answer). For fence and rally: MISSION_ACK
//!   MAV_MISSION_UNSUPPORTED, as ArduPilot answers (QGroundControl only asks when the
//!   capability bits say so, which ours do not).
//! - Uploads (MISSION_COUNT, MISSION_ITEM_INT): MISSION_ACK MAV_MISSION_UNSUPPORTED.
//! - MISSION_CLEAR_ALL for missions: MISSION_ACK ACCEPTED (there is nothing to clear).
//! - MISSION_REQUEST(_INT) for an item: MISSION_ACK MAV_MISSION_INVALID_SEQUENCE (there is none).
//! - MISSION_ACK from the ground station (closing a download): accepted, no answer.

// Ground stations still send MISSION_ITEM and MISSION_REQUEST (deprecated): answer them too.
#![allow(deprecated)]

use sim_bridge::wire::dialect::*;

fn ack(from: &MavHeader, mission_type: MavMissionType, result: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: from.system_id as u8,
        target_component: from.component_id,
        mavtype: result,
        mission_type,
        opaque_id: 0,
    })
}

fn unsupported_unless_mission(
    from: &MavHeader,
    t: MavMissionType,
    for_missions: MavMissionResult,
) -> Option<MavMessage> {
    Some(if t == MavMissionType::MAV_MISSION_TYPE_MISSION {
        ack(from, t, for_missions)
    } else {
        ack(from, t, MavMissionResult::MAV_MISSION_UNSUPPORTED)
    })
}

/// True for the mission-protocol messages this handler answers.
pub fn is_mission(msg: &MavMessage) -> bool {
    matches!(
        msg,
        MavMessage::MISSION_REQUEST_LIST(_)
            | MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_ITEM_INT(_)
            | MavMessage::MISSION_ITEM(_)
            | MavMessage::MISSION_CLEAR_ALL(_)
            | MavMessage::MISSION_REQUEST_INT(_)
            | MavMessage::MISSION_REQUEST(_)
            | MavMessage::MISSION_ACK(_)
    )
}

/// The answer to one mission-protocol message from `from` (None: nothing to answer).
pub fn handle(from: &MavHeader, msg: &MavMessage) -> Option<MavMessage> {
    match msg {
        MavMessage::MISSION_REQUEST_LIST(m) if m.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION => {
            Some(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: 0,
                target_system: from.system_id as u8,
                target_component: from.component_id,
                mission_type: m.mission_type,
                opaque_id: 0,
            }))
        }
        MavMessage::MISSION_REQUEST_LIST(m) => {
            Some(ack(from, m.mission_type, MavMissionResult::MAV_MISSION_UNSUPPORTED))
        }
        MavMessage::MISSION_COUNT(m) => Some(ack(from, m.mission_type, MavMissionResult::MAV_MISSION_UNSUPPORTED)),
        MavMessage::MISSION_ITEM_INT(m) => Some(ack(from, m.mission_type, MavMissionResult::MAV_MISSION_UNSUPPORTED)),
        MavMessage::MISSION_ITEM(m) => Some(ack(from, m.mission_type, MavMissionResult::MAV_MISSION_UNSUPPORTED)),
        MavMessage::MISSION_CLEAR_ALL(m) => {
            unsupported_unless_mission(from, m.mission_type, MavMissionResult::MAV_MISSION_ACCEPTED)
        }
        MavMessage::MISSION_REQUEST_INT(m) => {
            unsupported_unless_mission(from, m.mission_type, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)
        }
        MavMessage::MISSION_REQUEST(m) => {
            unsupported_unless_mission(from, m.mission_type, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const QGC: MavHeader = MavHeader { system_id: 255, component_id: 190, sequence: 0 };

    fn list(t: MavMissionType) -> MavMessage {
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: t,
        })
    }

    #[test]
    fn a_mission_list_is_empty_and_fence_and_rally_are_unsupported() {
        let Some(MavMessage::MISSION_COUNT(c)) = handle(&QGC, &list(MavMissionType::MAV_MISSION_TYPE_MISSION)) else {
            panic!("no MISSION_COUNT")
        };
        assert_eq!((c.count, c.target_system, c.target_component), (0, 255, 190));
        for t in [MavMissionType::MAV_MISSION_TYPE_FENCE, MavMissionType::MAV_MISSION_TYPE_RALLY] {
            let Some(MavMessage::MISSION_ACK(a)) = handle(&QGC, &list(t)) else { panic!("no MISSION_ACK") };
            assert_eq!((a.mavtype, a.mission_type), (MavMissionResult::MAV_MISSION_UNSUPPORTED, t));
        }
    }

    #[test]
    fn uploads_are_unsupported_clear_is_accepted_and_the_closing_ack_needs_no_answer() {
        let up = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: 3, target_system: 1, ..Default::default() });
        let Some(MavMessage::MISSION_ACK(a)) = handle(&QGC, &up) else { panic!() };
        assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_UNSUPPORTED);
        let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA { target_system: 1, ..Default::default() });
        let Some(MavMessage::MISSION_ACK(a)) = handle(&QGC, &clear) else { panic!() };
        assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
        let item = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA { seq: 0, ..Default::default() });
        let Some(MavMessage::MISSION_ACK(a)) = handle(&QGC, &item) else { panic!() };
        assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
        let done = MavMessage::MISSION_ACK(MISSION_ACK_DATA::default());
        assert!(is_mission(&done) && handle(&QGC, &done).is_none());
    }
}
