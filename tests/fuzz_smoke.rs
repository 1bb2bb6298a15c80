//! A short, stable, seeded mutation run over the fuzz targets' entry points (fuzz/ holds the
//! coverage-guided cargo-fuzz targets, which need nightly): the MAVLink datagram decoder and the
//! parameter-file, scenario and airframe parsers get thousands of mutants of real inputs each.
//! Every input must be decoded or refused — no panic — and a refusal must name the file it is
//! about. Deterministic (fixed seeds): a failure reproduces.

use std::path::Path;

use cfbs::control::aircraft::AircraftSettings;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use sim_bridge::airframe::Airframe;
use sim_bridge::scenario::Scenario;
use sim_bridge::wire::dialect::{MavHeader, MavMessage, HIL_STATE_QUATERNION_DATA, PARAM_SET_DATA};
use sim_bridge::wire::{decode_frames, encode, CodecStats, MAX_FRAME_LEN};

fn file(rel: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).expect("seed file")
}

/// Tokens that parsers trip on.
const TOKENS: [&[u8]; 14] =
    [b"=", b"[", b"]", b"\"", b"'''", b"\n", b"#", b"1e309", b"nan", b"-inf", b"-0", b"{", b"\\u0000", b"."];

/// One mutant of `seed`: a few random edits (bit flips, byte changes, deletions, insertions of
/// tokens, duplicated or cut chunks).
fn mutate(seed: &[u8], rng: &mut SmallRng) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..rng.random_range(1..=8) {
        let at = if v.is_empty() { 0 } else { rng.random_range(0..v.len()) };
        match rng.random_range(0..7) {
            0 if !v.is_empty() => v[at] ^= 1 << rng.random_range(0..8),
            1 if !v.is_empty() => v[at] = rng.random(),
            2 if !v.is_empty() => {
                let end = (at + rng.random_range(1..64)).min(v.len());
                v.drain(at..end);
            }
            3 => {
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                v.splice(at..at, t.iter().copied());
            }
            4 if !v.is_empty() => {
                let end = (at + rng.random_range(1..256)).min(v.len());
                let chunk = v[at..end].to_vec();
                v.splice(at..at, chunk);
            }
            5 => v.truncate(at),
            _ => v.insert(at, rng.random()),
        }
    }
    v
}

/// Runs `check` on `n` mutants of the seeds (and the seeds themselves).
fn run(seeds: &[Vec<u8>], n: usize, seed: u64, mut check: impl FnMut(&[u8])) {
    let mut rng = SmallRng::seed_from_u64(seed);
    for s in seeds {
        check(s);
    }
    for _ in 0..n {
        let s = &seeds[rng.random_range(0..seeds.len())];
        let m = mutate(s, &mut rng);
        check(&m);
    }
}

#[test]
fn the_datagram_decoder_survives_mutants() {
    let mut seeds = Vec::new();
    let mut buf = [0u8; MAX_FRAME_LEN];
    let header = MavHeader { system_id: 1, component_id: 25, sequence: 3 };
    let state = MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
        time_usec: 5_000_000,
        attitude_quaternion: [1.0, 0.0, 0.0, 0.0],
        true_airspeed: 23_890,
        ..HIL_STATE_QUATERNION_DATA::default()
    });
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA { param_id: "CFBS_K1_A".into(), ..PARAM_SET_DATA::default() });
    let mut datagram = Vec::new();
    for m in [&state, &set] {
        let n = encode(&header, m, &mut buf);
        seeds.push(buf[..n].to_vec());
        datagram.extend_from_slice(&buf[..n]);
    }
    seeds.push(datagram);
    let mut frames = 0u64;
    run(&seeds, 200_000, 1, |d| {
        let mut stats = CodecStats::default();
        decode_frames(
            d,
            &mut |f| {
                let raw = f.raw();
                let at = raw.as_ptr() as usize - d.as_ptr() as usize;
                assert!(at + raw.len() <= d.len(), "a frame outside the datagram");
                frames += 1;
            },
            &mut stats,
        );
    });
    assert!(frames > 10_000, "mutants still decode often enough to reach the message parsers: {frames}");
}

fn text_mutants(rel: &str, n: usize, seed: u64, origin: &str, mut parse: impl FnMut(&str) -> Result<(), String>) {
    let seeds = [file(rel).into_bytes()];
    let (mut ok, mut refused) = (0, 0);
    run(&seeds, n, seed, |d| {
        let Ok(text) = std::str::from_utf8(d) else { return };
        match parse(text) {
            Ok(()) => ok += 1,
            Err(e) => {
                refused += 1;
                assert!(e.contains(origin), "a refusal that does not name the file: {e}");
            }
        }
    });
    assert!(ok >= 1 && refused > n / 4, "{rel}: {ok} accepted, {refused} refused");
}

#[test]
fn the_parameter_file_parser_survives_mutants() {
    let base = AircraftSettings::default();
    text_mutants("params/default.toml", 3_000, 2, "fuzz.toml", |t| {
        cfbs::params::parse_onto(t, "fuzz.toml", &base).map(|_| ()).map_err(|e| e.to_string())
    });
}

#[test]
fn the_scenario_parser_survives_mutants() {
    text_mutants("params/scenarios/paper.toml", 3_000, 3, "fuzz.toml", |t| {
        Scenario::parse(t, "fuzz.toml").map(|_| ()).map_err(|e| e.to_string())
    });
}

#[test]
fn the_airframe_parser_survives_mutants() {
    text_mutants("params/airframes/f16.toml", 500, 4, "fuzz.toml", |t| {
        Airframe::parse(t, "fuzz.toml").map(|_| ()).map_err(|e| e.to_string())
    });
}
