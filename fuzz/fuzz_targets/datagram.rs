//! The MAVLink datagram decoder on arbitrary bytes: every frame it reports must lie inside the
//! datagram, and decoding never panics.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut stats = sim_bridge::wire::CodecStats::default();
    sim_bridge::wire::decode_frames(
        data,
        &mut |f| {
            let raw = f.raw();
            let at = raw.as_ptr() as usize - data.as_ptr() as usize;
            assert!(at + raw.len() <= data.len());
        },
        &mut stats,
    );
});
