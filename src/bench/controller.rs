//! The controller step: ns per step and per part, allocations per step.
//!
//! The steps are a replay of a real flight: the paper scenario flown in process by the
//! defaults records each frame's (measurement, setpoint); a fresh copy of the controller
//! then steps through the recording, so branches, saturation and the networks' inputs are
//! those of flight, not of one frozen state.

use std::hint::black_box;
use std::time::Instant;

use nalgebra::SVector;
use serde::Serialize;
use sim_bridge::airframe::Airframe;
use sim_bridge::scenario::Scenario;
use sim_bridge::sim::Command;
use sim_bridge::wire::sim_time_usec;

use super::{alloc, median, BenchError};
use crate::control::aircraft::{AircraftController, AircraftSettings, Measurement, Setpoint};
use crate::control::{CommandFilter, Prefilter};
use crate::scenario::runner::{measure, plant_for, setpoint_at};

/// The controller's figures.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerFigures {
    /// One `AircraftController::update` (nominal model included), median over the rounds, ns.
    pub step_ns: f64,
    /// The fastest round's step, ns: the machine uncontended (a shared VM's neighbours can
    /// double `step_ns` for a while; see the README's benchmark section).
    pub step_ns_best: f64,
    /// Heap allocations per step (must be 0); `None` when the counting allocator is not
    /// installed (a library caller: only the `cfbs` binary installs it).
    pub allocations_per_step: Option<f64>,
    /// The parts, each timed on its own over the same replay in the same rounds, ns (medians).
    pub parts_ns: Parts,
    /// Steps in the replay.
    pub replay_steps: usize,
}

/// ns per step of each part of the controller.
#[derive(Debug, Clone, Serialize)]
pub struct Parts {
    /// The nominal model's strict-feedback terms f1, g1, g1⁻¹, f2, g2 (aerodynamic tables,
    /// atmosphere, wind axes).
    pub model: f64,
    /// Both RBF networks: basis, estimate and weight update.
    pub networks: f64,
    /// The reference prefilter and the command filter.
    pub filters: f64,
    /// The rest of the step (backstepping algebra, compensators, inverses, envelope, airspeed
    /// hold, status): `step_ns` less the three parts above.
    pub rest: f64,
}

/// The recorded flight.
struct Replay {
    rows: Vec<(Measurement, Setpoint)>,
    dt: f64,
    controller: AircraftController,
}

fn record(scenario: &Scenario, airframe: &Airframe, settings: AircraftSettings) -> Result<Replay, BenchError> {
    let (mut sim, trim) = plant_for(scenario, airframe).map_err(|e| BenchError::Setup(e.to_string()))?;
    let mut settings = settings;
    settings.aero_scale = scenario.plant.controller_aero_scale;
    let nominal = airframe.clone().with_aero_scales(scenario.plant.controller_aero());
    let fresh = AircraftController::new(settings, &nominal, trim).map_err(|e| BenchError::Setup(e.to_string()))?;
    let mut ctl = fresh.clone();
    let dt = scenario.plant.sample_time_s;
    let steps = (scenario.duration_s / dt).round() as usize;
    let mut rows = Vec::with_capacity(steps);
    let mut obs = sim.observe();
    for _ in 0..steps {
        let m = measure(&obs);
        let sp = setpoint_at(scenario, sim_time_usec(obs.t_s));
        let out = ctl.update(&m, &sp, dt);
        rows.push((m, sp));
        obs = sim.step(&Command { throttle: out.throttle, surfaces: out.surfaces });
    }
    Ok(Replay { rows, dt, controller: fresh })
}

/// One timed pass of `n` calls of `f`, ns per call.
fn pass_ns(n: usize, f: &mut impl FnMut(usize)) -> f64 {
    let t = Instant::now();
    for i in 0..n {
        f(i);
    }
    t.elapsed().as_nanos() as f64 / n as f64
}

/// Measures the defaults on the paper scenario: `rounds` rounds over its 4000 frames, each
/// round one pass of the whole step and one of each part, so that the step and its parts see
/// the same machine (on a shared VM, a neighbour halves the speed for seconds or minutes:
/// passes timed back to back at different moments disagreed by 2x).
pub fn measure_controller(
    scenario: &Scenario,
    airframe: &Airframe,
    rounds: usize,
) -> Result<ControllerFigures, BenchError> {
    let settings = AircraftSettings::default();
    let replay = record(scenario, airframe, settings)?;
    let rows = &replay.rows;
    let n = rows.len();
    let dt = replay.dt;

    // the nominal model, at each recorded state (with the surfaces of the last step)
    let ctl = replay.controller.clone();
    let mut model = |i: usize| {
        black_box(ctl.nominal_model(black_box(&rows[i].0)));
    };

    // the two networks: basis, estimate and update, with the recorded inputs
    let s = ctl.settings();
    let mut nets = [*ctl.core().adaptation(0), *ctl.core().adaptation(1)];
    let rbfs = [*ctl.core().rbf(0), *ctl.core().rbf(1)];
    let input = |m: &Measurement| s.reference.envelope.normalise(m.alpha_rad, m.beta_rad, m.vt_mps);
    let mut networks = |i: usize| {
        let x = input(&rows[i].0);
        let e = SVector::<f64, 3>::new(rows[i].0.alpha_rad - rows[i].1.alpha_rad, 0.0, 0.0) * 1e-3;
        for b in 0..2 {
            let zeta = rbfs[b].basis(black_box(&x));
            black_box(nets[b].estimate(&zeta));
            nets[b].update(&zeta, &e, dt);
        }
    };

    // the prefilter and the command filter, on the recorded commands and rates
    let tau = SVector::<f64, 3>::repeat(s.reference.prefilter_tau_s);
    let mut pre = Prefilter::new(s.reference.prefilter, tau).map_err(|e| BenchError::Setup(e.to_string()))?;
    let mut cf = CommandFilter::new(s.command_filter()).map_err(|e| BenchError::Setup(e.to_string()))?;
    let mut filters = |i: usize| {
        let (m, sp) = &rows[i];
        black_box(pre.step(&SVector::<f64, 3>::new(sp.alpha_rad, sp.beta_rad, sp.mu_rad), dt));
        cf.advance(black_box(&m.omega_b_radps), dt);
        black_box(cf.xc());
    };

    // round 0 warms up and is not counted; the whole step flies a fresh copy per pass (the
    // copy is made outside the timed and counted region)
    let mut per = [(); 4].map(|_| Vec::with_capacity(rounds));
    let mut allocs = 0u64;
    let mut counted = 0u64;
    for round in 0..=rounds {
        let mut ctl = replay.controller.clone();
        let before = alloc::allocations();
        let step = pass_ns(n, &mut |i| {
            let (m, sp) = &rows[i];
            black_box(ctl.update(black_box(m), black_box(sp), dt));
        });
        let made = alloc::allocations() - before;
        drop(ctl);
        let parts = [pass_ns(n, &mut model), pass_ns(n, &mut networks), pass_ns(n, &mut filters)];
        if round > 0 {
            per[0].push(step);
            for (v, ns) in per[1..].iter_mut().zip(parts) {
                v.push(ns);
            }
            allocs += made;
            counted += n as u64;
        }
    }
    let step_ns_best = per[0].iter().copied().fold(f64::INFINITY, f64::min);
    let [step_ns, model, networks, filters] = per.map(|mut v| median(&mut v));
    let allocations_per_step = alloc::counting().then(|| allocs as f64 / counted as f64);

    Ok(ControllerFigures {
        step_ns,
        step_ns_best,
        allocations_per_step,
        parts_ns: Parts { model, networks, filters, rest: step_ns - model - networks - filters },
        replay_steps: n,
    })
}
