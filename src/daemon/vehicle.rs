//! The vehicle loop's pure core: one HIL_STATE_QUATERNION in, one HIL_ACTUATOR_CONTROLS out.
//!
//! [`VehicleCore`] owns the controller and everything that turns wire messages into its inputs
//! and its outputs into wire messages: the state decoding ([`measurement`]), the link guard (the
//! time base [`StepClock`] and the plausibility check [`check_plausible`]), the setpoint in force,
//! and the answer. It does no I/O and reads no clock, so the daemon's socket loop and the
//! in-process scenario runner drive the very same code — they differ only by transport.
//!
//! # The vehicle-link guard
//! Per state, in order (the daemon has already dropped datagrams from any sender but the locked
//! simulator peer, see [`PeerLock`]):
//! 1. **Time order** ([`StepClock::tick`], sim time only — no wall clock, so a lockstep flight is
//!    deterministic under loss): a state older than the newest accepted one is dropped and
//!    counted (`stale`), never answered and never a reset; the same `time_usec` again is a resend,
//!    answered with the same answer and no step (`repeats`). Only a forward gap above
//!    [`GuardConfig::max_gap_s`] since the last step, or a step back of more than
//!    [`GuardConfig::max_backstep_s`] (a restarted simulator), resets the filters and pauses
//!    adaptation (`time_resets`). After a link loss the next state is taken as a first state
//!    whatever its time (a new simulator).
//! 2. **Plausibility** ([`check_plausible`]): finite fields and a unit quaternion (decoding),
//!    airspeed, altitude, |α| and body rates within ranges, and the change of α, β, V and the
//!    rates since the last good state within what the airframe can do in that sim time. An
//!    implausible state (`implausible`, or `bad_states` when it does not even decode) is answered
//!    with the last good command for [`GuardConfig::hold_s`] of sim time (`held`), then with the
//!    trim (`trimmed`); adaptation freezes until [`CoreConfig::adaptation_pause_s`] after the last
//!    implausible state. The controller never sees the state, so its learnt weights are kept.
//!    Change checks run over normal steps only: after a jump (a fault longer than the gap bound
//!    included) the next in-range state is the new baseline, after a filter reset.
//! 3. The controller steps (dt from the sim time since its last step).
//!
//! What the daemon tells the ground stations after each state is decided by
//! [`Notices::after_step`]: one STATUSTEXT per cause (re-armed when the link comes back).

use std::net::SocketAddr;

use nalgebra::Vector3;
use sim_bridge::airframe::Surfaces;
use sim_bridge::dynamics::roll_pitch;
use sim_bridge::wire::dialect::{MavSeverity, HIL_ACTUATOR_CONTROLS_DATA, HIL_STATE_QUATERNION_DATA};
use sim_bridge::wire::{
    hil_actuator_controls, surfaces_from_actuator_controls, vehicle_state, GeoOrigin, WireError, SURFACE_SCALE_RAD,
};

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
    let (phi, theta) = roll_pitch(&v.q_ned_from_body);
    let (vt_mps, alpha_rad, beta_rad) = v.airspeed_alpha_beta();
    Ok(Measurement {
        vt_mps,
        alpha_rad,
        beta_rad,
        phi_rad: phi,
        theta_rad: theta,
        omega_b_radps: v.omega_b_radps,
        alt_m: v.alt_m,
    })
}

/// What [`StepClock::tick`] made of a state's time stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tick {
    /// The first state: step with the nominal dt.
    First,
    /// Newer than any accepted state: step. `dt_s` is the time since the last step (or, before
    /// any step, since the newest accepted state), s.
    Step {
        /// Sim time since the last step, s.
        dt_s: f64,
    },
    /// The newest accepted time stamp again (a resend): answer it again, do not step.
    Repeat,
    /// Older than the newest accepted state, by at most the backstep bound: drop it.
    Stale {
        /// How far behind the newest accepted state, s.
        behind_s: f64,
    },
    /// A gap beyond [`GuardConfig::max_gap_s`] since the last step, or a step back beyond
    /// [`GuardConfig::max_backstep_s`]: reset the filters, pause adaptation, step with the
    /// nominal dt.
    Jump {
        /// The time difference seen, s (negative: backwards).
        dt_s: f64,
    },
}

/// The link's time base: every decision is taken on the states' `time_usec` (sim time), never on
/// the wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepClock {
    newest_usec: Option<u64>,
    last_step_usec: Option<u64>,
    /// The link was lost: the next state is not dropped as stale (a restarted simulator).
    relock: bool,
    /// Largest gap since the last step taken as a normal step, s.
    pub max_gap_s: f64,
    /// Largest step back dropped as stale; beyond it the simulator restarted, s.
    pub max_backstep_s: f64,
}

impl StepClock {
    /// A clock that has seen no state.
    pub fn new(max_gap_s: f64, max_backstep_s: f64) -> Self {
        StepClock { newest_usec: None, last_step_usec: None, relock: false, max_gap_s, max_backstep_s }
    }

    /// Classifies the state stamped `time_usec` (and takes it as the newest unless it is stale).
    pub fn tick(&mut self, time_usec: u64) -> Tick {
        let Some(newest) = self.newest_usec else {
            self.newest_usec = Some(time_usec);
            return Tick::First;
        };
        let relock = std::mem::take(&mut self.relock);
        if time_usec == newest {
            return Tick::Repeat;
        }
        if time_usec < newest {
            let behind_s = (newest - time_usec) as f64 / 1e6;
            if behind_s <= self.max_backstep_s && !relock {
                return Tick::Stale { behind_s };
            }
            self.newest_usec = Some(time_usec);
            return Tick::Jump { dt_s: -behind_s };
        }
        self.newest_usec = Some(time_usec);
        let since = self.last_step_usec.unwrap_or(newest);
        let dt_s = time_usec.saturating_sub(since) as f64 / 1e6;
        if dt_s > self.max_gap_s {
            Tick::Jump { dt_s }
        } else {
            Tick::Step { dt_s }
        }
    }

    /// The controller stepped on the state stamped `time_usec`.
    pub fn stepped(&mut self, time_usec: u64) {
        self.last_step_usec = Some(time_usec);
    }

    /// The link was lost: the next state is taken even if it is older (a restarted simulator:
    /// a jump); the same or a newer one is classified as usual, so a stalled lockstep flight
    /// resumes exactly where it was.
    pub fn forget(&mut self) {
        self.relock = true;
    }
}

/// Bounds of the link guard (see the module docs). The defaults are generous for an F-16 class
/// airframe: they catch absurd values and jumps, not manoeuvres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardConfig {
    /// Largest sim-time gap since the last step taken as a normal step, s.
    pub max_gap_s: f64,
    /// Largest step back in time dropped as a late state; beyond it the simulator restarted, s.
    pub max_backstep_s: f64,
    /// Airspeed range, m/s.
    pub airspeed_mps: (f64, f64),
    /// Altitude range, m.
    pub alt_m: (f64, f64),
    /// Largest |α|, rad.
    pub max_alpha_rad: f64,
    /// Largest |p|, |q|, |r|, rad/s.
    pub max_rate_radps: f64,
    /// Largest rate of change of α and β, rad/s (plus `angle_slack_rad`).
    pub max_angle_rate_radps: f64,
    /// Largest angular acceleration, rad/s² (plus `rate_slack_radps`).
    pub max_angular_accel_radps2: f64,
    /// Largest rate of change of airspeed, m/s² (plus `airspeed_slack_mps`).
    pub max_accel_mps2: f64,
    /// Allowance on α, β changes whatever the dt (noise, quantisation), rad.
    pub angle_slack_rad: f64,
    /// Allowance on rate changes, rad/s.
    pub rate_slack_radps: f64,
    /// Allowance on airspeed changes, m/s.
    pub airspeed_slack_mps: f64,
    /// An implausible state is answered with the last good command for this long (sim time from
    /// the first implausible state of the episode), then with the trim, s.
    pub hold_s: f64,
}

impl Default for GuardConfig {
    fn default() -> Self {
        GuardConfig {
            max_gap_s: 0.1,
            max_backstep_s: 1.0,
            airspeed_mps: (20.0, 700.0),
            alt_m: (-500.0, 25_000.0),
            max_alpha_rad: std::f64::consts::FRAC_PI_2,
            max_rate_radps: 10.0,
            max_angle_rate_radps: 5.0,
            max_angular_accel_radps2: 50.0,
            max_accel_mps2: 100.0,
            angle_slack_rad: 0.02,
            rate_slack_radps: 0.2,
            airspeed_slack_mps: 2.0,
            hold_s: 0.1,
        }
    }
}

/// Why a state was found implausible.
#[derive(Debug, Clone, PartialEq)]
pub enum Implausible {
    /// The state does not decode (non-finite field, quaternion off unit norm).
    Decode(WireError),
    /// A value outside its range.
    Range {
        /// Which value.
        what: &'static str,
        /// Its value (SI).
        value: f64,
    },
    /// A change since the last good state beyond what the airframe can do in that time.
    Change {
        /// Which value.
        what: &'static str,
        /// The change seen (SI).
        change: f64,
        /// The largest change allowed over that dt.
        bound: f64,
    },
}

impl std::fmt::Display for Implausible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Implausible::Decode(e) => write!(f, "{e}"),
            Implausible::Range { what, value } => write!(f, "{what} {value:.4} out of range"),
            Implausible::Change { what, change, bound } => write!(f, "{what} changed {change:.4} (bound {bound:.4})"),
        }
    }
}

impl Implausible {
    /// A short name of the value at fault.
    pub fn what(&self) -> &'static str {
        match self {
            Implausible::Decode(_) => "undecodable state",
            Implausible::Range { what, .. } | Implausible::Change { what, .. } => what,
        }
    }
}

/// Checks `m` against the ranges of `g`, and, if `last` = (last good measurement, sim time since
/// it, s) is given with dt > 0, its change since then. Pure.
pub fn check_plausible(m: &Measurement, last: Option<(&Measurement, f64)>, g: &GuardConfig) -> Result<(), Implausible> {
    let range = |what: &'static str, value: f64, lo: f64, hi: f64| {
        if (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(Implausible::Range { what, value })
        }
    };
    range("airspeed", m.vt_mps, g.airspeed_mps.0, g.airspeed_mps.1)?;
    range("altitude", m.alt_m, g.alt_m.0, g.alt_m.1)?;
    range("alpha", m.alpha_rad, -g.max_alpha_rad, g.max_alpha_rad)?;
    for (what, v) in ["p", "q", "r"].into_iter().zip(m.omega_b_radps.iter()) {
        range(what, *v, -g.max_rate_radps, g.max_rate_radps)?;
    }
    let Some((l, dt)) = last.filter(|(_, dt)| *dt > 0.0) else {
        return Ok(());
    };
    let change = |what: &'static str, now: f64, then: f64, rate: f64, slack: f64| {
        let (change, bound) = ((now - then).abs(), rate * dt + slack);
        if change <= bound {
            Ok(())
        } else {
            Err(Implausible::Change { what, change, bound })
        }
    };
    change("alpha change", m.alpha_rad, l.alpha_rad, g.max_angle_rate_radps, g.angle_slack_rad)?;
    change("beta change", m.beta_rad, l.beta_rad, g.max_angle_rate_radps, g.angle_slack_rad)?;
    change("airspeed change", m.vt_mps, l.vt_mps, g.max_accel_mps2, g.airspeed_slack_mps)?;
    for (i, what) in ["p change", "q change", "r change"].into_iter().enumerate() {
        change(what, m.omega_b_radps[i], l.omega_b_radps[i], g.max_angular_accel_radps2, g.rate_slack_radps)?;
    }
    Ok(())
}

/// The output that flies `trim` (no saturation, no fault).
fn trim_output(trim: &TrimPoint) -> AircraftOutput {
    AircraftOutput { surfaces: trim.surfaces, throttle: trim.throttle, saturated: [false; 3], fault: false }
}

/// Counters of a vehicle core (and of its link, which the daemon reports through it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CoreStats {
    /// Control steps run.
    pub steps: u64,
    /// States answered again without a step (same time_usec).
    pub repeats: u64,
    /// States older than the newest accepted one: dropped, not answered.
    pub stale: u64,
    /// Time jumps and gaps that reset the filters.
    pub time_resets: u64,
    /// States that did not decode (non-finite, bad quaternion): held or trimmed.
    pub bad_states: u64,
    /// Decoded states that failed the plausibility check: held or trimmed.
    pub implausible: u64,
    /// Answers holding the last good command (after a bad or implausible state).
    pub held: u64,
    /// Answers with the trim because a fault outlasted the hold time.
    pub trimmed: u64,
    /// Steps whose setpoint was clamped to the envelope.
    pub clamped_setpoints: u64,
    /// Steps the controller faulted on (trim output).
    pub faults: u64,
    /// Datagrams from other senders than the locked simulator peer (ignored).
    pub foreign: u64,
    /// Times the vehicle link was declared lost (no state for the link timeout, wall clock).
    pub link_losses: u64,
}

/// What happened on one state, beyond the answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A normal step.
    Stepped,
    /// A resend of the last state, answered again.
    Repeated,
    /// A state older than the newest accepted one: dropped, no answer.
    Stale {
        /// How far behind, s.
        behind_s: f64,
    },
    /// Time jumped: filters reset, adaptation paused, then a step.
    TimeReset {
        /// The jump, s.
        dt_s: f64,
    },
    /// A bad or implausible state: the last good command was held.
    Held(Implausible),
    /// A bad or implausible state beyond the hold time: trim went out.
    Trimmed(Implausible),
}

/// Settings of a [`VehicleCore`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// Geodetic origin of the flat Earth.
    pub origin: GeoOrigin,
    /// dt of the first step and after a jump, s.
    pub nominal_dt_s: f64,
    /// Adaptation stays paused for this long (sim time) after a time reset or an implausible
    /// state, s.
    pub adaptation_pause_s: f64,
    /// The link guard's bounds.
    pub guard: GuardConfig,
}

impl Default for CoreConfig {
    fn default() -> Self {
        CoreConfig {
            origin: GeoOrigin::default(),
            nominal_dt_s: 0.005,
            adaptation_pause_s: 1.0,
            guard: GuardConfig::default(),
        }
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
    /// Adaptation paused until this sim time (µs), after a time reset or a fault.
    paused_until_usec: Option<u64>,
    /// The user asked for adaptation off (a no-nn baseline, or a parameter).
    frozen: bool,
    last_answer: Option<HIL_ACTUATOR_CONTROLS_DATA>,
    last_output: AircraftOutput,
    /// The last good measurement and its sim time.
    last_good: Option<(Measurement, u64)>,
    /// The first implausible state of the current episode (sim time, µs).
    fault_since_usec: Option<u64>,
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
            clock: StepClock::new(config.guard.max_gap_s, config.guard.max_backstep_s),
            config,
            setpoint,
            paused_until_usec: None,
            frozen: false,
            last_answer: None,
            last_output: trim_output(&trim),
            last_good: None,
            fault_since_usec: None,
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

    /// Turns adaptation off (or back on) for good, apart from the pauses after faults.
    pub fn set_adaptation_frozen(&mut self, frozen: bool) {
        self.frozen = frozen;
        self.flier.set_adaptation_frozen(frozen || self.paused_until_usec.is_some());
    }

    /// True while adaptation is paused after a time reset or a fault.
    pub fn adaptation_paused(&self) -> bool {
        self.paused_until_usec.is_some()
    }

    /// True while the guard holds the last good command or flies the trim (bad states).
    pub fn holding(&self) -> bool {
        self.fault_since_usec.is_some()
    }

    /// The last step's output.
    pub fn last_output(&self) -> &AircraftOutput {
        &self.last_output
    }

    /// The last good measurement.
    pub fn last_measurement(&self) -> Option<&Measurement> {
        self.last_good.as_ref().map(|(m, _)| m)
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

    /// The link was lost (wall clock): counted; the next state is taken as a first state whatever
    /// its time (it may come from a restarted simulator). Nothing else changes, so a lockstep
    /// flight whose link stalls resumes exactly where it was: a resend is a repeat, the next
    /// frame a normal step.
    pub fn link_lost(&mut self) {
        self.stats.link_losses += 1;
        self.clock.forget();
    }

    /// Counts a datagram from a sender that is not the locked simulator peer.
    pub fn note_foreign(&mut self) {
        self.stats.foreign += 1;
    }

    /// Answers one state (see the module docs): `None` for a stale state (dropped). `lockstep`
    /// is echoed in the answer's flags.
    pub fn on_state(
        &mut self,
        msg: &HIL_STATE_QUATERNION_DATA,
        lockstep: bool,
    ) -> (Option<HIL_ACTUATOR_CONTROLS_DATA>, Event) {
        let t = msg.time_usec;
        let tick = self.clock.tick(t);
        let first = match tick {
            Tick::Stale { behind_s } => {
                self.stats.stale += 1;
                return (None, Event::Stale { behind_s });
            }
            Tick::Repeat => {
                if let Some(a) = &self.last_answer {
                    self.stats.repeats += 1;
                    return (Some(a.clone()), Event::Repeated);
                }
                true
            }
            Tick::First | Tick::Jump { .. } => true,
            Tick::Step { .. } => false,
        };
        self.last_state = Some(msg.clone());
        let g = self.config.guard;
        // Change checks only over a normal step: after a first state, a jump or a long fault
        // (longer than the gap bound: a jump) the next in-range state is the new baseline.
        let verdict = measurement(msg, &self.config.origin).map_err(Implausible::Decode).and_then(|m| {
            let last = if first {
                None
            } else {
                self.last_good.as_ref().map(|(l, lt)| (l, t.saturating_sub(*lt) as f64 / 1e6))
            };
            check_plausible(&m, last, &g).map(|()| m)
        });
        let m = match verdict {
            Ok(m) => m,
            Err(why) => return self.refuse(t, why, lockstep),
        };
        self.fault_since_usec = None;
        let (dt, event) = match tick {
            Tick::Step { dt_s } => (dt_s, Event::Stepped),
            Tick::Jump { dt_s } => {
                self.stats.time_resets += 1;
                self.flier.reset_filters();
                self.pause_adaptation(t);
                (self.config.nominal_dt_s, Event::TimeReset { dt_s })
            }
            _ => (self.config.nominal_dt_s, Event::Stepped),
        };
        if let Some(until) = self.paused_until_usec {
            if t >= until {
                self.paused_until_usec = None;
                self.flier.set_adaptation_frozen(self.frozen);
            }
        }
        self.last_good = Some((m, t));
        self.clock.stepped(t);
        if !self.engaged {
            self.last_output = trim_output(&self.trim);
            let answer = self.answer(t, &self.trim.surfaces, self.trim.throttle, lockstep);
            return (Some(self.remember(answer)), event);
        }
        let out = self.flier.update(&m, &self.setpoint, dt);
        self.stats.steps += 1;
        self.stats.faults += u64::from(out.fault);
        if self.clamped() {
            self.stats.clamped_setpoints += 1;
        }
        self.last_output = out;
        let answer = self.answer(t, &out.surfaces, out.throttle, lockstep);
        (Some(self.remember(answer)), event)
    }

    /// A bad or implausible state: hold the last good command for the hold time, then trim;
    /// adaptation frozen; the controller does not step.
    fn refuse(&mut self, t: u64, why: Implausible, lockstep: bool) -> (Option<HIL_ACTUATOR_CONTROLS_DATA>, Event) {
        match why {
            Implausible::Decode(_) => self.stats.bad_states += 1,
            _ => self.stats.implausible += 1,
        }
        self.pause_adaptation(t);
        let since = *self.fault_since_usec.get_or_insert(t);
        let within = t.saturating_sub(since) as f64 / 1e6 <= self.config.guard.hold_s;
        let hold = within && self.engaged && self.clock.last_step_usec.is_some();
        let (surfaces, throttle, event) = if hold {
            self.stats.held += 1;
            (self.last_output.surfaces, self.last_output.throttle, Event::Held(why))
        } else {
            self.stats.trimmed += 1;
            self.last_output = trim_output(&self.trim);
            (self.trim.surfaces, self.trim.throttle, Event::Trimmed(why))
        };
        let answer = self.answer(t, &surfaces, throttle, lockstep);
        (Some(self.remember(answer)), event)
    }

    fn remember(&mut self, answer: HIL_ACTUATOR_CONTROLS_DATA) -> HIL_ACTUATOR_CONTROLS_DATA {
        self.applied_prev = self.applied;
        if let Ok((s, _)) = surfaces_from_actuator_controls(&answer, SURFACE_SCALE_RAD) {
            self.applied = s.to_vector();
        }
        self.last_answer = Some(answer.clone());
        answer
    }

    fn pause_adaptation(&mut self, from_usec: u64) {
        let pause = (self.config.adaptation_pause_s * 1e6).round() as u64;
        let until = from_usec.saturating_add(pause);
        self.paused_until_usec = Some(self.paused_until_usec.map_or(until, |u| u.max(until)));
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
        hil_actuator_controls(time_usec, surfaces, SURFACE_SCALE_RAD, throttle, lockstep, MODE)
    }
}

/// Which simulator the vehicle link answers: the first sender of a state, or a peer fixed on the
/// command line (`--vehicle-peer`). Pure: the caller gives the wall-clock instants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerLock {
    peer: Option<SocketAddr>,
    pinned: bool,
}

impl PeerLock {
    /// Locks to the first sender.
    pub fn first_sender() -> Self {
        PeerLock { peer: None, pinned: false }
    }

    /// Answers only `peer`, for good.
    pub fn pinned(peer: SocketAddr) -> Self {
        PeerLock { peer: Some(peer), pinned: true }
    }

    /// The locked peer, if any.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// True if a state from `from` is to be answered (locks to it if nobody is locked).
    pub fn admit(&mut self, from: SocketAddr) -> bool {
        match self.peer {
            Some(p) => p == from,
            None => {
                self.peer = Some(from);
                true
            }
        }
    }

    /// The locked peer has been silent for the link timeout: the next sender may take over
    /// (unless pinned).
    pub fn release(&mut self) {
        if !self.pinned {
            self.peer = None;
        }
    }
}

/// Why the daemon tells the ground stations something (one STATUSTEXT per cause until
/// [`Notices::rearm`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cause {
    /// Late or reordered states dropped.
    Stale,
    /// A time jump reset the filters.
    TimeReset,
    /// A bad or implausible state: last command held.
    Held,
    /// A fault outlasted the hold: trim.
    Trimmed,
    /// Another sender on the vehicle port.
    Foreign,
}

/// One warning for the ground stations (and the log).
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    /// Its severity.
    pub severity: MavSeverity,
    /// Its cause (`None`: the setpoint clamp, edge-triggered).
    pub cause: Option<Cause>,
    /// The text (≤ 50 bytes fit a STATUSTEXT).
    pub text: String,
}

/// Which warnings follow a step: each guard cause is announced once (until [`Notices::rearm`]),
/// the setpoint clamp on each rising edge. Pure: no clock, no I/O.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Notices {
    announced: u8,
    was_clamped: bool,
}

impl Notices {
    fn once(&mut self, cause: Cause) -> bool {
        let bit = 1u8 << (cause as u8);
        let new = self.announced & bit == 0;
        self.announced |= bit;
        new
    }

    /// The link came back: every cause may be announced again.
    pub fn rearm(&mut self) {
        self.announced = 0;
    }

    /// The warnings that follow a state whose event was `event` and after which the controller's
    /// setpoint is (`clamped`) or is not clamped.
    pub fn after_step(&mut self, event: &Event, clamped: bool) -> impl Iterator<Item = Warning> {
        use MavSeverity::{MAV_SEVERITY_ERROR as ERROR, MAV_SEVERITY_WARNING as WARNING};
        let guard = match event {
            Event::Stepped | Event::Repeated => None,
            Event::Stale { .. } => {
                self.once(Cause::Stale).then(|| (WARNING, Cause::Stale, "late vehicle states dropped".to_string()))
            }
            Event::TimeReset { dt_s } => self
                .once(Cause::TimeReset)
                .then(|| (WARNING, Cause::TimeReset, format!("vehicle time jumped {dt_s:.3} s: filters reset"))),
            Event::Held(why) => self
                .once(Cause::Held)
                .then(|| (ERROR, Cause::Held, format!("bad state ({}): command held", why.what()))),
            Event::Trimmed(why) => {
                self.once(Cause::Trimmed).then(|| (ERROR, Cause::Trimmed, format!("bad state ({}): trim", why.what())))
            }
        }
        .map(|(severity, cause, text)| Warning { severity, cause: Some(cause), text });
        let clamp = (clamped && !self.was_clamped).then(|| Warning {
            severity: WARNING,
            cause: None,
            text: "setpoint outside the envelope: clamped".into(),
        });
        if !matches!(event, Event::Stale { .. }) {
            self.was_clamped = clamped;
        }
        guard.into_iter().chain(clamp)
    }

    /// The warning for a datagram from `from` while the link is locked to `locked`.
    pub fn foreign(&mut self, from: SocketAddr, locked: Option<SocketAddr>) -> Option<Warning> {
        self.once(Cause::Foreign).then(|| Warning {
            severity: MavSeverity::MAV_SEVERITY_WARNING,
            cause: Some(Cause::Foreign),
            text: match locked {
                Some(p) => format!("ignoring {from}: locked to {p}"),
                None => format!("ignoring {from}"),
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_steps_repeats_drops_late_states_and_resets_only_on_big_jumps() {
        let mut c = StepClock::new(0.1, 1.0);
        assert_eq!(c.tick(1_000_000), Tick::First);
        c.stepped(1_000_000);
        assert_eq!(c.tick(1_005_000), Tick::Step { dt_s: 0.005 });
        c.stepped(1_005_000);
        assert_eq!(c.tick(1_005_000), Tick::Repeat);
        // late and reordered: dropped, never a reset
        assert_eq!(c.tick(1_000_000), Tick::Stale { behind_s: 0.005 });
        assert_eq!(c.tick(1_015_000), Tick::Step { dt_s: 0.01 });
        assert_eq!(c.tick(1_010_000), Tick::Stale { behind_s: 0.005 });
        // no step on 1_015_000: the next dt counts from the last step
        assert_eq!(c.tick(1_020_000), Tick::Step { dt_s: 0.015 });
        c.stepped(1_020_000);
        assert_eq!(c.tick(1_120_001), Tick::Jump { dt_s: 0.100001 });
        c.stepped(1_120_001);
        // a restarted simulator: beyond the backstep bound
        assert_eq!(c.tick(5_000), Tick::Jump { dt_s: -1.115001 });
        c.stepped(5_000);
        assert_eq!(c.tick(10_000), Tick::Step { dt_s: 0.005 });
        c.stepped(10_000);
        // after a link loss an older state is a restart, a newer one a normal step
        c.forget();
        assert_eq!(c.tick(15_000), Tick::Step { dt_s: 0.005 });
        c.forget();
        assert_eq!(c.tick(0), Tick::Jump { dt_s: -0.015 });
    }

    fn level() -> Measurement {
        Measurement {
            vt_mps: 238.9,
            alpha_rad: 0.05,
            beta_rad: 0.0,
            phi_rad: 0.0,
            theta_rad: 0.05,
            omega_b_radps: Vector3::zeros(),
            alt_m: 3048.0,
        }
    }

    #[test]
    fn plausibility_catches_absurd_values_and_jumps_not_manoeuvres() {
        let g = GuardConfig::default();
        let m = level();
        assert_eq!(check_plausible(&m, None, &g), Ok(()));
        let with = |f: &dyn Fn(&mut Measurement)| {
            let mut x = level();
            f(&mut x);
            x
        };
        let rates = with(&|x| x.omega_b_radps = Vector3::new(1000.0, 0.0, 0.0));
        assert!(matches!(check_plausible(&rates, None, &g), Err(Implausible::Range { what: "p", .. })));
        let stopped = with(&|x| x.vt_mps = 0.0);
        assert!(matches!(check_plausible(&stopped, None, &g), Err(Implausible::Range { what: "airspeed", .. })));
        let space = with(&|x| x.alt_m = 2.0e6);
        assert!(matches!(check_plausible(&space, None, &g), Err(Implausible::Range { what: "altitude", .. })));
        // 5 rad/s once, in range, but not reachable from rest in 5 ms
        let kick = with(&|x| x.omega_b_radps[1] = 5.0);
        assert_eq!(check_plausible(&kick, None, &g), Ok(()));
        assert!(matches!(
            check_plausible(&kick, Some((&m, 0.005)), &g),
            Err(Implausible::Change { what: "q change", .. })
        ));
        let alpha_jump = with(&|x| x.alpha_rad += 0.2);
        assert!(matches!(
            check_plausible(&alpha_jump, Some((&m, 0.005)), &g),
            Err(Implausible::Change { what: "alpha change", .. })
        ));
        // a hard manoeuvre: 20°/s of α and 3 rad/s² of pitch acceleration over 5 ms
        let pull = with(&|x| {
            x.alpha_rad += 20f64.to_radians() * 0.005;
            x.omega_b_radps[1] = 3.0 * 0.005;
        });
        assert_eq!(check_plausible(&pull, Some((&m, 0.005)), &g), Ok(()));
    }

    #[test]
    fn the_peer_lock_takes_the_first_sender_until_released_and_a_pinned_peer_for_good() {
        let a: SocketAddr = "127.0.0.1:1000".parse().expect("addr");
        let b: SocketAddr = "127.0.0.1:2000".parse().expect("addr");
        let mut l = PeerLock::first_sender();
        assert!(l.admit(a));
        assert!(!l.admit(b));
        assert!(l.admit(a));
        l.release();
        assert!(l.admit(b));
        assert!(!l.admit(a));
        let mut p = PeerLock::pinned(a);
        assert!(!p.admit(b));
        p.release();
        assert!(!p.admit(b));
        assert!(p.admit(a));
    }

    #[test]
    fn each_cause_is_announced_once_until_rearmed_and_the_clamp_on_its_rising_edge() {
        let mut n = Notices::default();
        let texts = |n: &mut Notices, e: &Event, clamped: bool| n.after_step(e, clamped).collect::<Vec<_>>();
        assert!(texts(&mut n, &Event::Stepped, false).is_empty());
        let stale = Event::Stale { behind_s: 0.01 };
        let w = texts(&mut n, &stale, false);
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].cause, Some(Cause::Stale));
        assert!(texts(&mut n, &stale, false).is_empty(), "once");
        let bad = Implausible::Range { what: "p", value: 1000.0 };
        let w = texts(&mut n, &Event::Held(bad.clone()), false);
        assert_eq!((w[0].cause, w[0].severity), (Some(Cause::Held), MavSeverity::MAV_SEVERITY_ERROR));
        assert!(w[0].text.contains("(p)"), "{}", w[0].text);
        assert!(w[0].text.len() <= 50);
        assert_eq!(texts(&mut n, &Event::Trimmed(bad.clone()), false)[0].cause, Some(Cause::Trimmed));
        assert!(texts(&mut n, &Event::Held(bad), false).is_empty());
        // the clamp: rising edges only, both warnings after one state
        let w = texts(&mut n, &Event::TimeReset { dt_s: 0.2 }, true);
        assert_eq!(w.iter().map(|w| w.cause).collect::<Vec<_>>(), [Some(Cause::TimeReset), None]);
        assert!(texts(&mut n, &Event::Stepped, true).is_empty());
        assert!(texts(&mut n, &Event::Stepped, false).is_empty());
        assert_eq!(texts(&mut n, &Event::Stepped, true).len(), 1);
        let a: SocketAddr = "127.0.0.1:1000".parse().expect("addr");
        assert!(n.foreign(a, None).is_some());
        assert!(n.foreign(a, None).is_none());
        n.rearm();
        assert_eq!(texts(&mut n, &stale, true).len(), 1, "re-armed; still clamped: no clamp warning");
        assert!(n.foreign(a, Some(a)).is_some_and(|w| w.text.contains("locked to")));
    }
}
