//! The vehicle-link guard in the pure core, state by state on the real controller and plant: a
//! burst of implausible states is answered with the last good command for the hold time, then
//! with the trim; the controller never steps on them and its learnt weights are untouched; the
//! next good state after the burst restarts the filters (a gap in sim time) and flying goes on.

use cfbs::daemon::flight::{core_for, plant_for, setpoint_at, Baseline, RunOptions};
use cfbs::daemon::vehicle::{Event, Flier, VehicleCore};
use cfbs::scenario::Scenario;
use sim_bridge::airframe::Airframe;
use sim_bridge::sim::Command;
use sim_bridge::wire::dialect::HIL_ACTUATOR_CONTROLS_DATA;
use sim_bridge::wire::{
    hil_state_quaternion, sim_time_usec, surfaces_from_actuator_controls, GeoOrigin, SURFACE_SCALE_RAD,
};

fn weights(core: &VehicleCore) -> (f64, f64) {
    let Flier::Cfbs(c) = core.flier() else { panic!("cfbs") };
    (c.core().weights(0).norm(), c.core().weights(1).norm())
}

fn command(a: &HIL_ACTUATOR_CONTROLS_DATA) -> Command {
    let (surfaces, throttle) = surfaces_from_actuator_controls(a, SURFACE_SCALE_RAD).expect("finite");
    Command { throttle, surfaces }
}

#[test]
fn implausible_states_hold_then_trim_and_never_touch_the_weights() {
    let scenario =
        Scenario::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/scenarios/paper.toml"))
            .expect("paper");
    let airframe = Airframe::f16();
    let (mut sim, trim) = plant_for(&scenario, &airframe).expect("plant");
    let opts = RunOptions { settings: Default::default(), pid: Default::default(), baseline: Baseline::None };
    let mut core = core_for(&scenario, &airframe, &opts, trim).expect("core");
    let origin = GeoOrigin::default();
    let mut seen = sim.observe();
    let fly = |core: &mut VehicleCore, sim: &mut sim_bridge::sim::Simulator, seen: &mut _, absurd: bool| {
        let t = sim_time_usec(sim.time_s());
        core.set_setpoint(setpoint_at(&scenario, t));
        let mut state = hil_state_quaternion(seen, t, &origin);
        if absurd {
            state.pitchspeed = 1000.0;
        }
        let (answer, event) = core.on_state(&state, true);
        let answer = answer.expect("answered");
        *seen = sim.step(&command(&answer));
        (answer, event)
    };
    let mut last = None;
    for _ in 0..600 {
        let (a, e) = fly(&mut core, &mut sim, &mut seen, false);
        assert_eq!(e, Event::Stepped);
        last = Some(a);
    }
    let good = command(&last.expect("flew"));
    let w = weights(&core);
    assert!(w.0 > 0.0 && w.1 > 0.0, "learnt something in 3 s: {w:?}");
    let steps = core.stats().steps;
    // 40 implausible states (200 ms): 21 held (0..=100 ms), then trim
    let mut events = Vec::new();
    for _ in 0..40 {
        let (a, e) = fly(&mut core, &mut sim, &mut seen, true);
        let c = command(&a);
        match &e {
            Event::Held(_) => assert_eq!(c.surfaces, good.surfaces, "the last good command is held"),
            Event::Trimmed(_) => assert!((c.surfaces.elevator_rad - trim.surfaces.elevator_rad).abs() < 1e-6),
            other => panic!("{other:?}"),
        }
        assert!(core.holding() && core.adaptation_paused());
        events.push(matches!(e, Event::Held(_)));
    }
    assert_eq!(events.iter().filter(|h| **h).count(), 21, "{events:?}");
    assert!(events[21..].iter().all(|h| !h), "then trim");
    assert_eq!(core.stats().steps, steps, "the controller never stepped on them");
    assert_eq!(weights(&core), w, "the weights are untouched");
    assert_eq!((core.stats().implausible, core.stats().held, core.stats().trimmed), (40, 21, 19));
    // Good states again: 200 ms since the last step is a gap: filters restart, flying goes on.
    let (_, e) = fly(&mut core, &mut sim, &mut seen, false);
    assert!(matches!(e, Event::TimeReset { .. }), "{e:?}");
    assert!(!core.holding());
    for _ in 0..400 {
        let (_, e) = fly(&mut core, &mut sim, &mut seen, false);
        assert_eq!(e, Event::Stepped);
    }
    let alpha = seen.air.alpha_rad.to_degrees();
    assert!(alpha.abs() < 20.0, "still flying: α {alpha}°");
}
