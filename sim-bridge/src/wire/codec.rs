//! Datagram codec: MAVLink frames in and out of UDP datagrams, as pure functions.
//!
//! A datagram may carry several frames back to back (MAVLink 2, `0xFD`, or MAVLink 1, `0xFE`).
//! The decoder walks it once: every byte that is not part of an accepted frame is counted in
//! [`CodecStats::garbage_bytes`] and skipped, and a rejected candidate frame (bad CRC,
//! unsupported incompatibility flags, truncated) is retried from its second byte, so a frame
//! marker hidden in garbage never costs a real frame. Nothing here panics on any input.
//!
//! Signatures (MAVLink 2 signing) are carried, not checked: [`frame_is_signed`] and
//! [`signature_valid`] let the caller apply its policy; [`encode_signed`] writes signed frames.

use mavlink_core::error::ParserError;
use mavlink_core::{calculate_crc, consts, MAVLinkV2MessageRaw, SigningData, MAV_STX, MAV_STX_V2};

use super::dialect::{MavHeader, MavMessage, MavlinkVersion, Message, MessageData, COMMAND_LONG_DATA};

/// Largest MAVLink frame (MAVLink 2, 32-bit system id, 255-byte payload, signed): 280 bytes.
pub const MAX_FRAME_LEN: usize = consts::MAX_FRAME_SIZE;

const V2_SIGNED: u8 = consts::v2::IFLAG_SIGNED;
const V2_SYSID32: u8 = consts::v2::IFLAG_SYSID32;

/// Counters kept by [`decode_datagram`] and [`decode_frames`]; add them up over a link's life.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CodecStats {
    /// Frames decoded into a [`MavMessage`] (MAVLink 1 and 2).
    pub frames: u64,
    /// Of `frames`, MAVLink 1 frames.
    pub v1_frames: u64,
    /// Of `frames` and `unsupported_command`, frames carrying a MAVLink 2 signature (not checked).
    pub signed_frames: u64,
    /// Bytes that belonged to no accepted frame (they were skipped).
    pub garbage_bytes: u64,
    /// Candidates of a known message id whose CRC did not match (then rescanned as garbage).
    pub bad_crc: u64,
    /// Well-delimited frames of a message id this dialect does not know (skipped whole; the CRC
    /// of an unknown message cannot be checked).
    pub unknown_id: u64,
    /// COMMAND_LONG frames with a good CRC whose command number is not in `MavCmd`
    /// (reported as [`Frame::UnsupportedCommand`] so they can be answered with UNSUPPORTED).
    pub unsupported_command: u64,
    /// Frames with a good CRC whose payload could not be decoded (typically an enum value this
    /// dialect does not know, e.g. a new `MAV_TYPE` in a HEARTBEAT); reported as [`Frame::Invalid`].
    pub invalid_payload: u64,
    /// Candidates cut off by the end of the datagram.
    pub truncated: u64,
    /// MAVLink 2 candidates with incompatibility flags this codec does not understand.
    pub bad_flags: u64,
}

/// One accepted frame of a datagram; `raw` is the complete frame (STX to CRC or signature),
/// ready for a `.tlog` record or a router.
#[derive(Debug)]
// Passed by value to a callback, never stored: boxing the message would allocate per frame.
#[allow(clippy::large_enum_variant)]
pub enum Frame<'a> {
    /// A decoded message.
    Message {
        /// Sender and sequence.
        header: MavHeader,
        /// The message.
        msg: MavMessage,
        /// The raw frame.
        raw: &'a [u8],
    },
    /// A COMMAND_LONG whose command number is not in this dialect's `MavCmd`: answer it with
    /// COMMAND_ACK `MAV_RESULT_UNSUPPORTED`.
    UnsupportedCommand {
        /// Sender and sequence.
        header: MavHeader,
        /// The command number.
        command: u16,
        /// Addressed system.
        target_system: u8,
        /// Addressed component.
        target_component: u8,
        /// Confirmation counter (0 for the first transmission).
        confirmation: u8,
        /// The raw frame.
        raw: &'a [u8],
    },
    /// A well-delimited frame of an unknown message id (its CRC cannot be checked).
    Unknown {
        /// Sender and sequence, as written in the frame.
        header: MavHeader,
        /// Message id.
        msg_id: u32,
        /// The raw frame.
        raw: &'a [u8],
    },
    /// A frame of a known id with a good CRC whose payload does not decode.
    Invalid {
        /// Sender and sequence.
        header: MavHeader,
        /// Message id.
        msg_id: u32,
        /// The raw frame.
        raw: &'a [u8],
    },
}

impl<'a> Frame<'a> {
    /// The complete raw frame, whatever its kind.
    pub fn raw(&self) -> &'a [u8] {
        match self {
            Frame::Message { raw, .. }
            | Frame::UnsupportedCommand { raw, .. }
            | Frame::Unknown { raw, .. }
            | Frame::Invalid { raw, .. } => raw,
        }
    }
}

/// Decodes every frame of `buf`, calling `out` with each decoded message, its header and its raw
/// frame bytes, in order; everything else is counted in `stats` and skipped.
pub fn decode_datagram<'a>(
    buf: &'a [u8],
    out: &mut impl FnMut(MavHeader, MavMessage, &'a [u8]),
    stats: &mut CodecStats,
) {
    decode_frames(
        buf,
        &mut |f| {
            if let Frame::Message { header, msg, raw } = f {
                out(header, msg, raw);
            }
        },
        stats,
    );
}

/// Like [`decode_datagram`], but reports every accepted frame, including unsupported commands,
/// unknown ids and undecodable payloads, so a daemon can answer and log them.
pub fn decode_frames<'a>(buf: &'a [u8], out: &mut impl FnMut(Frame<'a>), stats: &mut CodecStats) {
    let mut i = 0;
    while i < buf.len() {
        let b = buf[i];
        if b != MAV_STX_V2 && b != MAV_STX {
            stats.garbage_bytes += 1;
            i += 1;
            continue;
        }
        match candidate(buf, i) {
            Ok((len, frame)) => {
                match &frame {
                    Frame::Message { raw, .. } => {
                        stats.frames += 1;
                        if raw[0] == MAV_STX {
                            stats.v1_frames += 1;
                        }
                        if frame_is_signed(raw) {
                            stats.signed_frames += 1;
                        }
                    }
                    Frame::UnsupportedCommand { raw, .. } => {
                        stats.unsupported_command += 1;
                        if frame_is_signed(raw) {
                            stats.signed_frames += 1;
                        }
                    }
                    Frame::Unknown { .. } => stats.unknown_id += 1,
                    Frame::Invalid { .. } => stats.invalid_payload += 1,
                }
                out(frame);
                i += len;
            }
            Err(reject) => {
                match reject {
                    Reject::Truncated => stats.truncated += 1,
                    Reject::BadFlags => stats.bad_flags += 1,
                    Reject::BadCrc => stats.bad_crc += 1,
                    Reject::Unverifiable => {}
                }
                stats.garbage_bytes += 1;
                i += 1;
            }
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reject {
    Truncated,
    BadFlags,
    BadCrc,
    /// Unknown id and not cleanly delimited: treated as garbage.
    Unverifiable,
}

/// The layout of a frame candidate starting at an STX byte.
#[derive(Debug, Clone, Copy)]
struct Layout {
    version: MavlinkVersion,
    header: MavHeader,
    msg_id: u32,
    /// Offset of the payload.
    payload_at: usize,
    /// Offset of the CRC (= end of the payload).
    crc_at: usize,
    /// Whole frame length.
    len: usize,
}

/// Reads the header of the candidate frame at the start of `b` (b[0] is an STX).
fn layout(b: &[u8]) -> Result<Layout, Reject> {
    let stx = *b.first().ok_or(Reject::Truncated)?;
    let plen = usize::from(*b.get(consts::PAYLOAD_LEN_OFFSET).ok_or(Reject::Truncated)?);
    let (version, header_len, sig_len) = match stx {
        MAV_STX_V2 => {
            let iflags = *b.get(consts::v2::INCOMPAT_FLAGS_OFFSET).ok_or(Reject::Truncated)?;
            if iflags & !consts::v2::SUPPORTED_IFLAGS != 0 {
                return Err(Reject::BadFlags);
            }
            let h = consts::v2::MIN_HEADER_SIZE
                + if iflags & V2_SYSID32 != 0 { consts::v2::SYSID32_EXTRA_HEADER_SIZE } else { 0 };
            let s = if iflags & V2_SIGNED != 0 { consts::v2::SIGNATURE_SIZE } else { 0 };
            (MavlinkVersion::V2, h, s)
        }
        MAV_STX => (MavlinkVersion::V1, consts::v1::HEADER_SIZE, 0),
        _ => return Err(Reject::Unverifiable),
    };
    let payload_at = consts::STX_SIZE + header_len;
    let crc_at = payload_at + plen;
    let len = crc_at + consts::CHECKSUM_SIZE + sig_len;
    if b.len() < len {
        return Err(Reject::Truncated);
    }
    let (header, msg_id) = match version {
        MavlinkVersion::V1 => {
            (MavHeader { sequence: b[2], system_id: u32::from(b[3]), component_id: b[4] }, u32::from(b[5]))
        }
        MavlinkVersion::V2 if b[consts::v2::INCOMPAT_FLAGS_OFFSET] & V2_SYSID32 != 0 => (
            MavHeader { sequence: b[4], system_id: u32::from_le_bytes([b[5], b[6], b[7], b[8]]), component_id: b[9] },
            u32::from_le_bytes([b[10], b[11], b[12], 0]),
        ),
        MavlinkVersion::V2 => (
            MavHeader { sequence: b[4], system_id: u32::from(b[5]), component_id: b[6] },
            u32::from_le_bytes([b[7], b[8], b[9], 0]),
        ),
    };
    Ok(Layout { version, header, msg_id, payload_at, crc_at, len })
}

fn is_known_id(id: u32) -> bool {
    MavMessage::all_ids().contains(&id)
}

fn crc_ok(frame: &[u8], l: &Layout, extra_crc: u8) -> bool {
    let crc = u16::from_le_bytes([frame[l.crc_at], frame[l.crc_at + 1]]);
    calculate_crc(&frame[consts::STX_SIZE..l.crc_at], extra_crc) == crc
}

/// True if a frame of a known id with a good CRC starts at `b[0]`.
fn good_known_frame_at(b: &[u8]) -> bool {
    match layout(b) {
        Ok(l) => is_known_id(l.msg_id) && crc_ok(b, &l, MavMessage::extra_crc(l.msg_id)),
        Err(_) => false,
    }
}

fn candidate(buf: &[u8], at: usize) -> Result<(usize, Frame<'_>), Reject> {
    let b = &buf[at..];
    let l = layout(b)?;
    let raw = &b[..l.len];
    let payload = &raw[l.payload_at..l.crc_at];
    if crc_ok(raw, &l, MavMessage::extra_crc(l.msg_id)) {
        let frame = match MavMessage::parse(l.version, l.msg_id, payload) {
            Ok(msg) => Frame::Message { header: l.header, msg, raw },
            Err(ParserError::UnknownMessage { .. }) => Frame::Unknown { header: l.header, msg_id: l.msg_id, raw },
            Err(ParserError::InvalidEnum { .. }) if l.msg_id == COMMAND_LONG_DATA::ID => match raw_command_long(raw) {
                Some((command, target_system, target_component, confirmation)) => Frame::UnsupportedCommand {
                    header: l.header,
                    command,
                    target_system,
                    target_component,
                    confirmation,
                    raw,
                },
                None => Frame::Invalid { header: l.header, msg_id: l.msg_id, raw },
            },
            Err(_) => Frame::Invalid { header: l.header, msg_id: l.msg_id, raw },
        };
        return Ok((l.len, frame));
    }
    if is_known_id(l.msg_id) {
        return Err(Reject::BadCrc);
    }
    // Unknown id: the CRC cannot be checked. Accept the frame only if it is cleanly delimited
    // (the datagram ends, or another frame marker follows) and hides no good frame inside.
    let delimited = matches!(buf.get(at + l.len), None | Some(&MAV_STX_V2) | Some(&MAV_STX));
    let hides_frame = (1..l.len).any(|k| (raw[k] == MAV_STX_V2 || raw[k] == MAV_STX) && good_known_frame_at(&b[k..]));
    if delimited && !hides_frame {
        Ok((l.len, Frame::Unknown { header: l.header, msg_id: l.msg_id, raw }))
    } else {
        Err(Reject::Unverifiable)
    }
}

/// The message id and payload of a complete raw frame (MAVLink 1 or 2) whose CRC is good for a
/// message id this dialect knows, zero-padded to the longest payload (MAVLink 2 truncates trailing
/// zero bytes). For frames `MavMessage::parse` refuses (an enum value the dialect does not know),
/// so that a daemon can still read the fields it needs and answer. `None` otherwise.
pub fn raw_payload(frame: &[u8]) -> Option<(u32, [u8; 255])> {
    let l = layout(frame).ok()?;
    if !is_known_id(l.msg_id) || !crc_ok(frame, &l, MavMessage::extra_crc(l.msg_id)) {
        return None;
    }
    let mut p = [0u8; 255];
    let payload = &frame[l.payload_at..l.crc_at];
    p[..payload.len()].copy_from_slice(payload);
    Some((l.msg_id, p))
}

/// The command number, target system, target component and confirmation of a raw COMMAND_LONG
/// frame (MAVLink 1 or 2, CRC checked), read from the payload directly, so that a command this
/// dialect's `MavCmd` does not know (which `MavMessage::parse` refuses with `InvalidEnum`) can
/// still be answered. `None` if `frame` is not a complete COMMAND_LONG frame with a good CRC.
pub fn raw_command_long(frame: &[u8]) -> Option<(u16, u8, u8, u8)> {
    let (id, p) = raw_payload(frame)?;
    if id != COMMAND_LONG_DATA::ID {
        return None;
    }
    // Wire order (sorted by size): param1..param7 (7 × f32), command u16, target_system,
    // target_component, confirmation.
    Some((u16::from_le_bytes([p[28], p[29]]), p[30], p[31], p[32]))
}

/// True if `frame` is a MAVLink 2 frame with the signed incompatibility flag.
pub fn frame_is_signed(frame: &[u8]) -> bool {
    frame.first() == Some(&MAV_STX_V2)
        && frame.get(consts::v2::INCOMPAT_FLAGS_OFFSET).is_some_and(|f| f & V2_SIGNED != 0)
}

/// True only for a complete, signed MAVLink 2 frame whose signature verifies with `signing`
/// (and whose timestamp passes its replay check, which this call updates). Unsigned and
/// MAVLink 1 frames give `false`: the caller decides what unsigned traffic may do.
pub fn signature_valid(frame: &[u8], signing: &SigningData) -> bool {
    if !frame_is_signed(frame) || frame.len() > MAX_FRAME_LEN {
        return false;
    }
    match layout(frame) {
        Ok(l) if l.len == frame.len() => {
            let mut bytes = [0u8; MAX_FRAME_LEN];
            bytes[..frame.len()].copy_from_slice(frame);
            signing.verify_signature(&MAVLinkV2MessageRaw::from_bytes_unparsed(bytes))
        }
        _ => false,
    }
}

fn copy_out(raw: &MAVLinkV2MessageRaw, buf: &mut [u8; MAX_FRAME_LEN]) -> usize {
    let bytes = raw.raw_bytes();
    buf[..bytes.len()].copy_from_slice(bytes);
    bytes.len()
}

/// Writes `msg` as one MAVLink 2 frame (unsigned) into `buf` and returns its length.
/// `header.sequence` is written as given. No allocation.
pub fn encode(header: &MavHeader, msg: &MavMessage, buf: &mut [u8; MAX_FRAME_LEN]) -> usize {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(*header, msg);
    copy_out(&raw, buf)
}

/// Writes `msg` as one signed MAVLink 2 frame (link id and timestamp from `signing`, which
/// advances its timestamp) into `buf` and returns its length.
pub fn encode_signed(
    header: &MavHeader,
    msg: &MavMessage,
    signing: &SigningData,
    buf: &mut [u8; MAX_FRAME_LEN],
) -> usize {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(*header, msg);
    signing.sign_message(&mut raw);
    copy_out(&raw, buf)
}
