//! `Simulator::truth` (the truth the last step recorded, no evaluation) is exactly
//! `Simulator::observe` (evaluated now): after construction, after every step of an excited
//! flight with a state delay, and after the state is replaced.
use sim_bridge::airframe::{Airframe, Surfaces};
use sim_bridge::sim::{Command, DisturbanceConfig, SimConfig, Simulator};
use sim_bridge::trim::{trim, Manoeuvre, TrimRequest};

#[test]
fn the_recorded_truth_is_the_evaluated_one() {
    let t = trim(
        &Airframe::f16(),
        &TrimRequest { speed_mps: 238.9, altitude_m: 3048.0, xcg_chord: 0.35, manoeuvre: Manoeuvre::Level },
    )
    .expect("trim");
    let config = SimConfig {
        state_delay_s: 0.01,
        disturbance: DisturbanceConfig { enabled: true, ..DisturbanceConfig::default() },
        ..SimConfig::default()
    };
    let mut sim = Simulator::new(Airframe::f16(), config, t.body_state(), t.command()).expect("sim");
    assert_eq!(sim.truth(), sim.observe());
    for k in 0..400 {
        let d = if (k / 50) % 2 == 0 { 0.03 } else { -0.03 };
        let c = Command {
            throttle: t.throttle,
            surfaces: Surfaces {
                aileron_rad: t.command().surfaces.aileron_rad + d,
                elevator_rad: t.command().surfaces.elevator_rad - d,
                rudder_rad: t.command().surfaces.rudder_rad + 0.5 * d,
            },
        };
        let seen = sim.step(&c);
        let (truth, now) = (sim.truth(), sim.observe());
        assert_eq!(truth, now, "frame {k}");
        // with 2 frames of delay what the step returns is older than the truth
        if k > 2 {
            assert!(seen.t_s < truth.t_s);
        }
    }
    let mut body = sim.truth().body;
    body.omega_b_radps[0] += 0.1;
    sim.set_body(body);
    assert_eq!(sim.truth(), sim.observe());
    assert_eq!(sim.truth().body.omega_b_radps[0], body.omega_b_radps[0]);
}
