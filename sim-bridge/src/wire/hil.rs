//! Hardware-in-the-loop messages, PX4 SITL conventions: the simulator sends HIL_STATE_QUATERNION
//! (ground truth) and HIL_SENSOR; the controller answers HIL_ACTUATOR_CONTROLS.
//!
//! Position: a flat Earth whose NED origin sits at a [`GeoOrigin`]; north/east metres map to
//! latitude/longitude on a sphere of radius [`EARTH_RADIUS_M`] (equirectangular about the
//! origin). Altitude AMSL = `origin.alt_m` + the simulator's altitude (−down).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::dialect::{
    HilActuatorControlsFlags, HilSensorUpdatedFlags, MavModeFlag, HIL_ACTUATOR_CONTROLS_DATA, HIL_SENSOR_DATA,
    HIL_STATE_QUATERNION_DATA,
};
use super::WireError;
use crate::airframe::{wind, Surfaces};
use crate::dynamics::euler_angles;
use crate::sim::Observation;

/// Radius of the spherical Earth used to map NED metres to latitude/longitude, m.
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;
/// Standard gravity (the unit of mG), m/s².
pub const STANDARD_GRAVITY_MPS2: f64 = 9.806_65;
/// Largest |quaternion norm − 1| accepted from the wire.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;
/// Earth magnetic field used for the simulated magnetometer (NED, gauss): roughly Zürich
/// (0.48 G, inclination 63.5°, declination 3°), constant everywhere.
pub const EARTH_FIELD_NED_GAUSS: [f64; 3] = [0.2138, 0.0112, 0.4296];

/// The geodetic position of the flat Earth's NED origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
    /// Altitude AMSL of the NED origin, m. Keep 0 to make AMSL altitude equal the simulator's
    /// altitude (the one its atmosphere uses).
    pub alt_m: f64,
}

impl Default for GeoOrigin {
    /// PX4 SITL's default home (Zürich), at sea level.
    fn default() -> Self {
        GeoOrigin { lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 0.0 }
    }
}

impl GeoOrigin {
    /// Latitude and longitude (deg) of the point `north_m`, `east_m` from the origin.
    pub fn lat_lon_deg(&self, north_m: f64, east_m: f64) -> (f64, f64) {
        let lat = self.lat_deg + (north_m / EARTH_RADIUS_M).to_degrees();
        let lon = self.lon_deg + (east_m / (EARTH_RADIUS_M * self.lat_deg.to_radians().cos())).to_degrees();
        (lat, wrap_deg(lon))
    }

    /// North and east (m) of the point at `lat_deg`, `lon_deg` from the origin.
    pub fn north_east_m(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let north = (lat_deg - self.lat_deg).to_radians() * EARTH_RADIUS_M;
        let east = wrap_deg(lon_deg - self.lon_deg).to_radians() * EARTH_RADIUS_M * self.lat_deg.to_radians().cos();
        (north, east)
    }
}

/// An angle in degrees wrapped to [−180, 180).
fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

fn sat_i16(x: f64) -> i16 {
    // `as` saturates (and maps NaN to 0); the clamp makes the intent explicit.
    x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

fn sat_u16(x: f64) -> u16 {
    x.round().clamp(0.0, f64::from(u16::MAX)) as u16
}

fn sat_i32(x: f64) -> i32 {
    x.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// International Standard Atmosphere (troposphere and lower stratosphere) at geometric
/// altitude `alt_m`: (pressure Pa, temperature K). Used for the simulated air-data sensors
/// only; the flight model has its own atmosphere.
pub fn isa_pressure_temperature(alt_m: f64) -> (f64, f64) {
    const P0: f64 = 101_325.0;
    const T0: f64 = 288.15;
    const LAPSE: f64 = 0.0065;
    const R: f64 = 287.052_87;
    const H11: f64 = 11_000.0;
    let exponent = STANDARD_GRAVITY_MPS2 / (R * LAPSE);
    if alt_m <= H11 {
        let t = T0 - LAPSE * alt_m;
        (P0 * (t / T0).powf(exponent), t)
    } else {
        let t11 = T0 - LAPSE * H11;
        let p11 = P0 * (t11 / T0).powf(exponent);
        (p11 * (-STANDARD_GRAVITY_MPS2 * (alt_m - H11) / (R * t11)).exp(), t11)
    }
}

const GAMMA_AIR: f64 = 1.4;
const R_AIR: f64 = 287.052_87;
const ISA_P0: f64 = 101_325.0;
const ISA_A0: f64 = 340.294;

/// Pitot impact pressure qc (Pa) at static pressure `p_pa` and Mach `mach` (isentropic below
/// Mach 1, Rayleigh pitot formula above).
pub fn impact_pressure_pa(p_pa: f64, mach: f64) -> f64 {
    let m2 = mach * mach;
    if mach < 1.0 {
        p_pa * ((1.0 + 0.2 * m2).powf(3.5) - 1.0)
    } else {
        p_pa * (166.921_58 * m2.powi(3) * mach / (7.0 * m2 - 1.0).powf(2.5) - 1.0)
    }
}

/// Calibrated airspeed (m/s) of impact pressure `qc_pa` (the sea-level ISA inversion).
pub fn calibrated_airspeed_mps(qc_pa: f64) -> f64 {
    let r = qc_pa.max(0.0) / ISA_P0 + 1.0;
    let m_sub = (5.0 * (r.powf(2.0 / 7.0) - 1.0)).sqrt();
    if m_sub <= 1.0 {
        return ISA_A0 * m_sub;
    }
    // Supersonic: solve the Rayleigh pitot formula for the equivalent sea-level Mach.
    let mut m = m_sub;
    for _ in 0..30 {
        m = 0.881_285 * (r * (1.0 - 1.0 / (7.0 * m * m)).powf(2.5)).sqrt();
    }
    ISA_A0 * m
}

/// The ground truth of `obs` as HIL_STATE_QUATERNION at sim time `time_usec`:
/// attitude quaternion (w, x, y, z) of `q_ned_from_body`, body rates rad/s, lat/lon degE7,
/// alt mm AMSL, NED velocity cm/s (int16, saturating at ±327.67 m/s), calibrated
/// (`ind_airspeed`) and true airspeed cm/s (uint16, saturating), specific force in body
/// axes mG (int16, saturating).
pub fn hil_state_quaternion(obs: &Observation, time_usec: u64, origin: &GeoOrigin) -> HIL_STATE_QUATERNION_DATA {
    state_with(obs, time_usec, origin, &AirData::of(obs))
}

/// [`hil_state_quaternion`] and [`hil_sensor`] of the same observation (a simulator frame's
/// pair), the air data (ISA pressure and temperature, Mach, impact pressure) computed once.
pub fn hil_state_and_sensor(
    obs: &Observation,
    time_usec: u64,
    origin: &GeoOrigin,
) -> (HIL_STATE_QUATERNION_DATA, HIL_SENSOR_DATA) {
    let air = AirData::of(obs);
    (state_with(obs, time_usec, origin, &air), sensor_with(obs, time_usec, &air))
}

/// What both HIL messages derive from the altitude and the airspeed.
struct AirData {
    /// ISA static pressure, Pa.
    p_pa: f64,
    /// ISA temperature, K.
    t_k: f64,
    /// Impact pressure, Pa.
    qc_pa: f64,
}

impl AirData {
    fn of(obs: &Observation) -> Self {
        let b = &obs.body;
        let (p_pa, t_k) = isa_pressure_temperature(b.alt_m());
        let mach = b.vt_mps() / (GAMMA_AIR * R_AIR * t_k).sqrt();
        AirData { p_pa, t_k, qc_pa: impact_pressure_pa(p_pa, mach) }
    }
}

fn state_with(obs: &Observation, time_usec: u64, origin: &GeoOrigin, air: &AirData) -> HIL_STATE_QUATERNION_DATA {
    let b = &obs.body;
    let q = b.q_ned_from_body.into_inner();
    let (lat, lon) = origin.lat_lon_deg(b.pos_ned_m[0], b.pos_ned_m[1]);
    let alt_m = b.alt_m();
    let v_ned = b.q_ned_from_body.transform_vector(&b.v_body_mps);
    let vt = b.vt_mps();
    let cas = calibrated_airspeed_mps(air.qc_pa);
    let acc_mg = obs.specific_force_b_mps2 * (1000.0 / STANDARD_GRAVITY_MPS2);
    HIL_STATE_QUATERNION_DATA {
        time_usec,
        attitude_quaternion: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        rollspeed: b.omega_b_radps[0] as f32,
        pitchspeed: b.omega_b_radps[1] as f32,
        yawspeed: b.omega_b_radps[2] as f32,
        lat: sat_i32(lat * 1e7),
        lon: sat_i32(lon * 1e7),
        alt: sat_i32((origin.alt_m + alt_m) * 1000.0),
        vx: sat_i16(v_ned[0] * 100.0),
        vy: sat_i16(v_ned[1] * 100.0),
        vz: sat_i16(v_ned[2] * 100.0),
        ind_airspeed: sat_u16(cas * 100.0),
        true_airspeed: sat_u16(vt * 100.0),
        xacc: sat_i16(acc_mg[0]),
        yacc: sat_i16(acc_mg[1]),
        zacc: sat_i16(acc_mg[2]),
    }
}

/// The sensors of `obs` as HIL_SENSOR at sim time `time_usec`: accelerometer = specific force
/// (m/s², body), gyro = body rates (rad/s), magnetometer = [`EARTH_FIELD_NED_GAUSS`] in body
/// axes, ISA static pressure and temperature at the altitude, impact pressure as
/// `diff_pressure` (hPa), `pressure_alt` = the altitude (m). All fields flagged updated.
pub fn hil_sensor(obs: &Observation, time_usec: u64) -> HIL_SENSOR_DATA {
    sensor_with(obs, time_usec, &AirData::of(obs))
}

fn sensor_with(obs: &Observation, time_usec: u64, air: &AirData) -> HIL_SENSOR_DATA {
    let b = &obs.body;
    let f = obs.specific_force_b_mps2;
    let w = b.omega_b_radps;
    let e = EARTH_FIELD_NED_GAUSS;
    let mag_b = b.q_ned_from_body.inverse_transform_vector(&Vector3::new(e[0], e[1], e[2]));
    let alt_m = b.alt_m();
    let (p, t) = (air.p_pa, air.t_k);
    HIL_SENSOR_DATA {
        time_usec,
        xacc: f[0] as f32,
        yacc: f[1] as f32,
        zacc: f[2] as f32,
        xgyro: w[0] as f32,
        ygyro: w[1] as f32,
        zgyro: w[2] as f32,
        xmag: mag_b[0] as f32,
        ymag: mag_b[1] as f32,
        zmag: mag_b[2] as f32,
        abs_pressure: (p / 100.0) as f32,
        diff_pressure: (air.qc_pa / 100.0) as f32,
        pressure_alt: alt_m as f32,
        temperature: (t - 273.15) as f32,
        fields_updated: HilSensorUpdatedFlags::from_bits_retain(0x1FFF),
        id: 0,
    }
}

/// The vehicle state a controller reads from HIL_STATE_QUATERNION.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Sim time of the state, µs.
    pub time_usec: u64,
    /// Attitude (normalised): rotates body-axis vectors into NED.
    pub q_ned_from_body: UnitQuaternion<f64>,
    /// Body rates [p, q, r], rad/s.
    pub omega_b_radps: Vector3<f64>,
    /// Velocity, NED, m/s (1 cm/s resolution).
    pub v_ned_mps: Vector3<f64>,
    /// True if a velocity component sat at the int16 limit (±327.67 m/s): `v_ned_mps`, α and β
    /// are then wrong, and [`VehicleState::airspeed_mps`] falls back to `true_airspeed_mps`.
    pub velocity_saturated: bool,
    /// True airspeed field, m/s (1 cm/s resolution, saturates at 655.35 m/s).
    pub true_airspeed_mps: f64,
    /// Indicated (calibrated) airspeed field, m/s.
    pub indicated_airspeed_mps: f64,
    /// Altitude AMSL, m.
    pub alt_m: f64,
    /// Latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
    /// Position relative to the NED origin, m (down = −(alt − origin alt)).
    pub pos_ned_m: Vector3<f64>,
    /// Specific force, body axes, m/s² (from the mG fields).
    pub specific_force_b_mps2: Vector3<f64>,
}

/// Decodes HIL_STATE_QUATERNION. Refuses a non-finite quaternion or rate and a quaternion whose
/// norm is off 1 by more than [`QUATERNION_NORM_TOLERANCE`]; normalises the quaternion otherwise.
pub fn vehicle_state(msg: &HIL_STATE_QUATERNION_DATA, origin: &GeoOrigin) -> Result<VehicleState, WireError> {
    const M: &str = "HIL_STATE_QUATERNION";
    let [w, x, y, z] = msg.attitude_quaternion.map(f64::from);
    if ![w, x, y, z].iter().all(|c| c.is_finite()) {
        return Err(WireError::NonFinite { message: M, field: "attitude_quaternion" });
    }
    let q = Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(WireError::NonUnitQuaternion { message: M, norm });
    }
    let omega = Vector3::new(f64::from(msg.rollspeed), f64::from(msg.pitchspeed), f64::from(msg.yawspeed));
    if !omega.iter().all(|c| c.is_finite()) {
        return Err(WireError::NonFinite { message: M, field: "rollspeed/pitchspeed/yawspeed" });
    }
    let lat_deg = f64::from(msg.lat) * 1e-7;
    let lon_deg = f64::from(msg.lon) * 1e-7;
    let alt_m = f64::from(msg.alt) * 1e-3;
    let (north, east) = origin.north_east_m(lat_deg, lon_deg);
    let saturated = |v: i16| v == i16::MAX || v == i16::MIN;
    let g = STANDARD_GRAVITY_MPS2 / 1000.0;
    Ok(VehicleState {
        time_usec: msg.time_usec,
        q_ned_from_body: UnitQuaternion::new_normalize(q),
        omega_b_radps: omega,
        v_ned_mps: Vector3::new(f64::from(msg.vx), f64::from(msg.vy), f64::from(msg.vz)) * 0.01,
        velocity_saturated: saturated(msg.vx) || saturated(msg.vy) || saturated(msg.vz),
        true_airspeed_mps: f64::from(msg.true_airspeed) * 0.01,
        indicated_airspeed_mps: f64::from(msg.ind_airspeed) * 0.01,
        alt_m,
        lat_deg,
        lon_deg,
        pos_ned_m: Vector3::new(north, east, -(alt_m - origin.alt_m)),
        specific_force_b_mps2: Vector3::new(f64::from(msg.xacc), f64::from(msg.yacc), f64::from(msg.zacc)) * g,
    })
}

impl VehicleState {
    /// Velocity in body axes, m/s (still air: also the air-relative velocity).
    pub fn v_body_mps(&self) -> Vector3<f64> {
        self.q_ned_from_body.inverse_transform_vector(&self.v_ned_mps)
    }

    /// Angle of attack atan2(w, u), rad.
    pub fn alpha_rad(&self) -> f64 {
        alpha_of(&self.v_body_mps())
    }

    /// Sideslip asin(v / |v_b|), rad (0 at rest).
    pub fn beta_rad(&self) -> f64 {
        beta_of(&self.v_body_mps())
    }

    /// Airspeed, m/s: |v_body| (from the NED velocity, still air), so that α, β and V come from
    /// one vector; both it and the `true_airspeed` field have 1 cm/s resolution. When the
    /// velocity saturated (see `velocity_saturated`), the `true_airspeed` field instead.
    pub fn airspeed_mps(&self) -> f64 {
        self.airspeed_of(&self.v_body_mps())
    }

    /// ([`VehicleState::airspeed_mps`], [`VehicleState::alpha_rad`], [`VehicleState::beta_rad`]),
    /// the same values from one turn of the velocity into body axes.
    pub fn airspeed_alpha_beta(&self) -> (f64, f64, f64) {
        let v = self.v_body_mps();
        (self.airspeed_of(&v), alpha_of(&v), beta_of(&v))
    }

    fn airspeed_of(&self, v_body: &Vector3<f64>) -> f64 {
        if self.velocity_saturated {
            self.true_airspeed_mps
        } else {
            v_body.norm()
        }
    }

    /// Euler angles (φ, θ, ψ), rad (3-2-1).
    pub fn euler(&self) -> (f64, f64, f64) {
        euler_angles(&self.q_ned_from_body)
    }

    /// Wind-axis bank angle μ, rad, from α, β, φ, θ.
    pub fn mu_rad(&self) -> f64 {
        let (phi, theta, _) = self.euler();
        wind::mu(self.alpha_rad(), self.beta_rad(), phi, theta)
    }
}

fn alpha_of(v_body: &Vector3<f64>) -> f64 {
    v_body[2].atan2(v_body[0])
}

fn beta_of(v_body: &Vector3<f64>) -> f64 {
    let vt = v_body.norm();
    if vt > 0.0 {
        (v_body[1] / vt).clamp(-1.0, 1.0).asin()
    } else {
        0.0
    }
}

/// The link's surface normalisation: HIL_ACTUATOR_CONTROLS `controls[0..3]` are the aileron,
/// elevator and rudder deflections divided by this full scale (±1 = ±30°, π/6 rad, on every
/// surface). It is a property of the wire, agreed by both ends and independent of either side's
/// limits: the controller clamps to its own `SURF_LIM_*` before encoding, the simulator clamps
/// the decoded deflection to its actuators' limits. 30° is the largest `SURF_LIM_*` allowed.
pub const SURFACE_SCALE_RAD: [f64; 3] = [std::f64::consts::FRAC_PI_6; 3];

fn check_limits(limits: &[f64; 3]) -> Result<(), WireError> {
    match limits.iter().position(|l| !(l.is_finite() && *l > 0.0)) {
        Some(index) => Err(WireError::BadLimit { index, value: limits[index] }),
        None => Ok(()),
    }
}

/// HIL_ACTUATOR_CONTROLS for surfaces `surfaces` (rad) and throttle `throttle` (0..1):
/// `controls[0..3]` = aileron, elevator, rudder divided by `limits` (rad, > 0) and clamped to ±1,
/// `controls[3]` = throttle clamped to 0..1, the rest 0; `flags` bit 0 = `lockstep`;
/// `mode` = MAV_MODE_FLAG bits. A non-finite input (or a limit that is not positive) gives a
/// non-finite control, which [`surfaces_from_actuator_controls`] refuses.
pub fn hil_actuator_controls(
    time_usec: u64,
    surfaces: &Surfaces,
    limits: [f64; 3],
    throttle: f64,
    lockstep: bool,
    mode: u8,
) -> HIL_ACTUATOR_CONTROLS_DATA {
    let u = surfaces.to_vector();
    let mut controls = [0.0f32; 16];
    for i in 0..3 {
        let lim = if limits[i] > 0.0 { limits[i] } else { f64::NAN };
        controls[i] = (u[i] / lim).clamp(-1.0, 1.0) as f32;
    }
    controls[3] = throttle.clamp(0.0, 1.0) as f32;
    HIL_ACTUATOR_CONTROLS_DATA {
        time_usec,
        flags: if lockstep {
            HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
        } else {
            HilActuatorControlsFlags::empty()
        },
        controls,
        mode: MavModeFlag::from_bits_retain(mode),
    }
}

/// The surfaces (rad) and throttle (0..1) of HIL_ACTUATOR_CONTROLS: `controls[0..3]` × `limits`,
/// `controls[3]`; out-of-range values are clamped (±1, 0..1). Refuses non-finite controls and
/// limits that are not finite and positive.
pub fn surfaces_from_actuator_controls(
    msg: &HIL_ACTUATOR_CONTROLS_DATA,
    limits: [f64; 3],
) -> Result<(Surfaces, f64), WireError> {
    check_limits(&limits)?;
    if let Some(i) = msg.controls[..4].iter().position(|c| !c.is_finite()) {
        return Err(WireError::NonFinite { message: "HIL_ACTUATOR_CONTROLS", field: CONTROL_NAMES[i] });
    }
    let c = |i: usize| f64::from(msg.controls[i]);
    let u = Vector3::new(
        c(0).clamp(-1.0, 1.0) * limits[0],
        c(1).clamp(-1.0, 1.0) * limits[1],
        c(2).clamp(-1.0, 1.0) * limits[2],
    );
    Ok((Surfaces::from_vector(&u), c(3).clamp(0.0, 1.0)))
}

const CONTROL_NAMES: [&str; 4] =
    ["controls[0] (aileron)", "controls[1] (elevator)", "controls[2] (rudder)", "controls[3] (throttle)"];
