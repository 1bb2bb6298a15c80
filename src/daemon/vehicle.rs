//! The vehicle loop's pure core: one HIL_STATE_QUATERNION in, one HIL_ACTUATOR_CONTROLS out.
//!
//! [`VehicleCore`] owns the controller and everything that turns wire messages into its inputs
//! and its outputs into wire messages: the state decoding ([`measurement`]), the time base
//! ([`StepClock`]: dt from `time_usec`, resets on jumps and gaps), the setpoint in force, and
//! the answer. It does no I/O and reads no clock, so the daemon's socket loop and the in-process
//! scenario runner drive the very same code — they differ only by transport.

use nalgebra::Vector3;
use sim_bridge::airframe::Surfaces;
use sim_bridge::wire::dialect::{HIL_ACTUATOR_CONTROLS_DATA, HIL_STATE_QUATERNION_DATA};
use sim_bridge::wire::{hil_actuator_controls, surfaces_from_actuator_controls, vehicle_state, GeoOrigin, WireError};

use crate::control::aircraft::{AircraftController, AircraftOutput, Measurement, Setpoint, TrimPoint};
use crate::control::pid::PidController;

/// The controller that flies.
#[derive(Debug, Clone)]
pub enum Flier {
    /// The adaptive command-filtered backstepping controller.
    Cfbs(Box<AircraftController>),
    /// The PX4-style PID cascade (a baseline).
    Pid(Box<PidController>),
}

impl Flier {
    /// One control step.
    pub fn update(&mut self, m: &Measurement, sp: &Setpoint, dt: f64) -> AircraftOutput {
        match self {
            Flier::Cfbs(c) => c.update(m, sp, dt),
            Flier::Pid(c) => c.update(m, sp, dt),
        }
    }

    /// Resets the filters (keeping learnt weights) after a jump or a gap in time.
    pub fn reset_filters(&mut self) {
        match self {
            Flier::Cfbs(c) => c.reset_filters(),
            Flier::Pid(c) => c.reset(),
        }
    }

    /// Freezes or releases adaptation (no-op for the PID).
    pub fn set_adaptation_frozen(&mut self, frozen: bool) {
        if let Flier::Cfbs(c) = self {
            c.set_adaptation_frozen(frozen);
        }
    }

    /// Surface limits [δa, δe, δr], rad.
    pub fn surface_limit(&self) -> [f64; 3] {
        match self {
            Flier::Cfbs(c) => c.settings().surface_limit,
            Flier::Pid(c) => c.settings().surface_limit,
        }
    }
}

/// The controller's measurement from a decoded HIL_STATE_QUATERNION: V, α and β from the NED
/// velocity turned into body axes, φ and θ from the quaternion (μ follows inside the controller).
pub fn measurement(msg: &HIL_STATE_QUATERNION_DATA, origin: &GeoOrigin) -> Result<Measurement, WireError> {
    let v = vehicle_state(msg, origin)?;
    let (phi, theta, _) = v.euler();
    Ok(Measurement {
        vt_mps: v.airspeed_mps(),
        alpha_rad: v.alpha_rad(),
        beta_rad: v.beta_rad(),
        phi_rad: phi,
        theta_rad: theta,
        omega_b_radps: v.omega_b_radps,
        alt_m: v.alt_m,
    })
}

/// What [`StepClock::tick`] made of a state's time stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tick {
    /// The next state: step with this dt, s.
    Step(f64),
    /// The same time stamp as the last state (a resend): answer it again, do not step.
    Repeat,
    /// Time went backwards or jumped by more than the gap limit: reset the filters, pause
    /// adaptation, step with the nominal dt.
    Jump {
        /// The time difference seen, s (negative: backwards).
        dt_s: f64,
    },
    /// The first state.
    First,
}

/// dt from the states' `time_usec`: the controller's only clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepClock {
    last_usec: Option<u64>,
    /// dt of the first step and after a jump, s.
    pub nominal_dt_s: f64,
    /// Largest dt taken as a normal step, s.
    pub max_gap_s: f64,
}

impl StepClock {
    /// A clock that has seen no state.
    pub fn new(nominal_dt_s: f64, max_gap_s: f64) -> Self {
        StepClock { last_usec: None, nominal_dt_s, max_gap_s }
    }

    /// Classifies the state stamped `time_usec` and remembers it.
    pub fn tick(&mut self, time_usec: u64) -> Tick {
        let last = self.last_usec.replace(time_usec);
        match last {
            None => Tick::First,
            Some(l) if l == time_usec => Tick::Repeat,
            Some(l) => {
                let dt = (time_usec as f64 - l as f64) / 1e6;
                if dt < 0.0 || dt > self.max_gap_s {
                    Tick::Jump { dt_s: dt }
                } else {
                    Tick::Step(dt)
                }
            }
        }
    }

    /// Forgets the last state (the next one is a first state).
    pub fn forget(&mut self) {
        self.last_usec = None;
    }
}

/// The output that flies `trim` (no saturation, no fault).
fn trim_output(trim: &TrimPoint) -> AircraftOutput {
    AircraftOutput { surfaces: trim.surfaces, throttle: trim.throttle, saturated: [false; 3], fault: false }
}

/// Counters of a vehicle core.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CoreStats {
    /// Control steps run.
    pub steps: u64,
    /// States answered again without a step (same time_usec).
    pub repeats: u64,
    /// Time jumps and gaps that reset the filters.
    pub time_resets: u64,
    /// States refused (non-finite, bad quaternion): answered with trim.
    pub bad_states: u64,
    /// Steps whose setpoint was clamped to the envelope.
    pub clamped_setpoints: u64,
    /// Steps the controller faulted on (trim output).
    pub faults: u64,
}

/// What happened on one state, beyond the answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A normal step.
    Stepped,
    /// A resend of the last state, answered again.
    Repeated,
    /// Time jumped: filters reset, adaptation paused.
    TimeReset {
        /// The jump, s.
        dt_s: f64,
    },
    /// The state was refused; trim went out.
    BadState(WireError),
}

/// Settings of a [`VehicleCore`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// Geodetic origin of the flat Earth.
    pub origin: GeoOrigin,
    /// dt of the first step and after a jump, s.
    pub nominal_dt_s: f64,
    /// Largest gap between states taken as a normal step, s.
    pub max_gap_s: f64,
    /// Adaptation stays paused for this long (sim time) after a time reset, s.
    pub adaptation_pause_s: f64,
}

impl Default for CoreConfig {
    fn default() -> Self {
        CoreConfig { origin: GeoOrigin::default(), nominal_dt_s: 0.005, max_gap_s: 0.1, adaptation_pause_s: 1.0 }
    }
}

/// The vehicle loop's core (see the module docs).
#[derive(Debug, Clone)]
pub struct VehicleCore {
    flier: Flier,
    trim: TrimPoint,
    config: CoreConfig,
    clock: StepClock,
    setpoint: Setpoint,
    /// Adaptation paused until this sim time (µs), after a time reset.
    paused_until_usec: Option<u64>,
    /// The user asked for adaptation off (a no-nn baseline, or a parameter).
    frozen: bool,
    /// The link was lost: pause adaptation from the next state on.
    pause_on_next: bool,
    last_answer: Option<HIL_ACTUATOR_CONTROLS_DATA>,
    last_output: AircraftOutput,
    last_measurement: Option<Measurement>,
    last_state: Option<HIL_STATE_QUATERNION_DATA>,
    engaged: bool,
    applied: Vector3<f64>,
    applied_prev: Vector3<f64>,
    stats: CoreStats,
}

impl VehicleCore {
    /// A core flying `flier`, falling back to `trim`, holding `setpoint` until told otherwise.
    pub fn new(flier: Flier, trim: TrimPoint, setpoint: Setpoint, config: CoreConfig) -> Self {
        let u = trim.surfaces.to_vector();
        VehicleCore {
            flier,
            trim,
            clock: StepClock::new(config.nominal_dt_s, config.max_gap_s),
            config,
            setpoint,
            paused_until_usec: None,
            frozen: false,
            pause_on_next: false,
            last_answer: None,
            last_output: trim_output(&trim),
            last_measurement: None,
            last_state: None,
            engaged: true,
            applied: u,
            applied_prev: u,
            stats: CoreStats::default(),
        }
    }

    /// The controller.
    pub fn flier(&self) -> &Flier {
        &self.flier
    }

    /// The controller, to change its settings (applied at the next step).
    pub fn flier_mut(&mut self) -> &mut Flier {
        &mut self.flier
    }

    /// Counters.
    pub fn stats(&self) -> &CoreStats {
        &self.stats
    }

    /// The setpoint in force.
    pub fn setpoint(&self) -> &Setpoint {
        &self.setpoint
    }

    /// Sets the setpoint (the controller clamps it to its envelope).
    pub fn set_setpoint(&mut self, sp: Setpoint) {
        self.setpoint = sp;
    }

    /// Turns adaptation off (or back on) for good, apart from the pauses after time resets.
    pub fn set_adaptation_frozen(&mut self, frozen: bool) {
        self.frozen = frozen;
        self.flier.set_adaptation_frozen(frozen || self.paused_until_usec.is_some());
    }

    /// True while adaptation is paused after a time reset.
    pub fn adaptation_paused(&self) -> bool {
        self.paused_until_usec.is_some()
    }

    /// The last step's output.
    pub fn last_output(&self) -> &AircraftOutput {
        &self.last_output
    }

    /// The last accepted measurement.
    pub fn last_measurement(&self) -> Option<&Measurement> {
        self.last_measurement.as_ref()
    }

    /// The controller drives the surfaces (true) or the trim goes out (false).
    pub fn engaged(&self) -> bool {
        self.engaged
    }

    /// Engages (filters restart from the next state, weights kept) or disengages (trim).
    pub fn set_engaged(&mut self, engaged: bool) {
        if engaged && !self.engaged {
            self.flier.reset_filters();
        }
        self.engaged = engaged;
    }

    /// The last state received (decodable or not).
    pub fn last_state(&self) -> Option<&HIL_STATE_QUATERNION_DATA> {
        self.last_state.as_ref()
    }

    /// The link was lost: the next state starts afresh (filters reset, weights kept, adaptation
    /// paused from that state on for `adaptation_pause_s`).
    pub fn link_lost(&mut self) {
        self.clock.forget();
        self.flier.reset_filters();
        self.pause_on_next = true;
    }

    /// Answers one state: runs a control step (or repeats the last answer for a resend, or
    /// answers trim for a refused state). `lockstep` is echoed in the answer's flags.
    pub fn on_state(&mut self, msg: &HIL_STATE_QUATERNION_DATA, lockstep: bool) -> (HIL_ACTUATOR_CONTROLS_DATA, Event) {
        self.last_state = Some(msg.clone());
        let m = match measurement(msg, &self.config.origin) {
            Ok(m) => m,
            Err(e) => {
                self.stats.bad_states += 1;
                let answer = self.answer(msg.time_usec, &self.trim.surfaces, self.trim.throttle, lockstep);
                return (answer, Event::BadState(e));
            }
        };
        let (dt, event) = match self.clock.tick(msg.time_usec) {
            Tick::Repeat => {
                if let Some(a) = &self.last_answer {
                    self.stats.repeats += 1;
                    return (a.clone(), Event::Repeated);
                }
                (self.config.nominal_dt_s, Event::Stepped)
            }
            Tick::First => {
                if std::mem::take(&mut self.pause_on_next) {
                    self.pause_adaptation(msg.time_usec);
                }
                (self.config.nominal_dt_s, Event::Stepped)
            }
            Tick::Step(dt) => (dt, Event::Stepped),
            Tick::Jump { dt_s } => {
                self.stats.time_resets += 1;
                self.flier.reset_filters();
                self.pause_adaptation(msg.time_usec);
                (self.config.nominal_dt_s, Event::TimeReset { dt_s })
            }
        };
        if let Some(until) = self.paused_until_usec {
            if msg.time_usec >= until {
                self.paused_until_usec = None;
                self.flier.set_adaptation_frozen(self.frozen);
            }
        }
        if !self.engaged {
            self.last_measurement = Some(m);
            self.last_output = trim_output(&self.trim);
            let answer = self.answer(msg.time_usec, &self.trim.surfaces, self.trim.throttle, lockstep);
            self.applied_prev = self.applied;
            self.applied = self.trim.surfaces.to_vector();
            self.last_answer = Some(answer.clone());
            return (answer, event);
        }
        let out = self.flier.update(&m, &self.setpoint, dt);
        self.stats.steps += 1;
        self.stats.faults += u64::from(out.fault);
        if self.clamped() {
            self.stats.clamped_setpoints += 1;
        }
        self.last_output = out;
        self.last_measurement = Some(m);
        let answer = self.answer(msg.time_usec, &out.surfaces, out.throttle, lockstep);
        self.applied_prev = self.applied;
        if let Ok((s, _)) = surfaces_from_actuator_controls(&answer, self.flier.surface_limit()) {
            self.applied = s.to_vector();
        }
        self.last_answer = Some(answer.clone());
        (answer, event)
    }

    fn pause_adaptation(&mut self, from_usec: u64) {
        let pause = (self.config.adaptation_pause_s * 1e6).round() as u64;
        self.paused_until_usec = Some(from_usec.saturating_add(pause));
        self.flier.set_adaptation_frozen(true);
    }

    /// The nominal model's prediction at the last step: (f1 + g1·x2, f2 + g2·u) with x2 the
    /// measured rates and u the surfaces that produced the state answered. `None` for the PID
    /// or before the first step. The simulator's true ẋ1, ẋ2 minus these are Δ1, Δ2.
    pub fn model_prediction(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let Flier::Cfbs(c) = &self.flier else { return None };
        let st = c.status();
        let m = st.model.as_ref()?;
        Some((m.f1 + m.g1 * st.x2, m.f2 + m.g2 * self.applied_prev))
    }

    /// The last step clamped its setpoint to the envelope.
    pub fn clamped(&self) -> bool {
        match &self.flier {
            Flier::Cfbs(c) => c.status().clamped,
            Flier::Pid(c) => c.status().clamped,
        }
    }

    fn answer(&self, time_usec: u64, surfaces: &Surfaces, throttle: f64, lockstep: bool) -> HIL_ACTUATOR_CONTROLS_DATA {
        // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_HIL_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED
        const MODE: u8 = 0x01 | 0x20 | 0x80;
        hil_actuator_controls(time_usec, surfaces, self.flier.surface_limit(), throttle, lockstep, MODE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_steps_repeats_and_resets() {
        let mut c = StepClock::new(0.005, 0.1);
        assert_eq!(c.tick(1_000_000), Tick::First);
        assert_eq!(c.tick(1_005_000), Tick::Step(0.005));
        assert_eq!(c.tick(1_005_000), Tick::Repeat);
        assert_eq!(c.tick(1_105_000), Tick::Step(0.1));
        assert_eq!(c.tick(1_205_001), Tick::Jump { dt_s: 0.100001 });
        assert_eq!(c.tick(5_000), Tick::Jump { dt_s: -1.200001 });
        assert_eq!(c.tick(10_000), Tick::Step(0.005));
        c.forget();
        assert_eq!(c.tick(20_000), Tick::First);
    }
}
