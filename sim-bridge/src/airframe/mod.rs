//! The airframe: the F-16 of Stevens & Lewis (data from NASA TP-1538) as loaded from
//! an airframe file, with atmosphere, engine, aerodynamic forces and moments, the
//! wind-axis quantities and the strict-feedback form used by the controller.
//!
//! SI units and radians at every public interface; the tables are looked up in
//! degrees inside. Body axes: x forward, y right wing, z down.
//!
//! | file | job |
//! |---|---|
//! | `file` | parse and validate `params/airframes/*.toml` (file:line errors) |
//! | `table` | uniform-breakpoint tables, the book's interpolation rule |
//! | `atmosphere` | density, temperature, Mach, dynamic pressure |
//! | `engine` | throttle gearing, power lag, thrust |
//! | `aero` | total aerodynamic coefficients |
//! | `wind` | α, β, μ, γ, q̄, L, D, Y and the exact wind-axis rates |
//! | `strict_feedback` | f1, g1, g1⁻¹, f2, g2 (with an aerodynamic scale) |

pub mod aero;
pub mod atmosphere;
pub mod engine;
pub mod file;
pub mod strict_feedback;
pub mod table;
pub mod wind;

use std::path::Path;

use nalgebra::Vector3;

pub use aero::{AeroCoefficients, AeroData, AeroInput, AeroScale};
pub use atmosphere::{AirData, Atmosphere};
pub use engine::Engine;
pub use file::AirframeError;
pub use strict_feedback::StrictFeedback;
pub use wind::WindAxes;

/// The project's F-16 airframe file, embedded so that the defaults need no file system.
pub const F16_TOML: &str = include_str!("../../../params/airframes/f16.toml");

/// Mass and inertia (SI). `ixz` enters the moment equations as +Ixz (the book's sign).
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(missing_docs)]
pub struct MassProperties {
    pub mass_kg: f64,
    /// Gravity used by the model, m/s² (the book's 32.17 ft/s²).
    pub gravity_mps2: f64,
    pub ixx_kg_m2: f64,
    pub iyy_kg_m2: f64,
    pub izz_kg_m2: f64,
    pub ixz_kg_m2: f64,
}

/// Reference geometry (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Wing reference area, m².
    pub wing_area_m2: f64,
    /// Wing span, m.
    pub span_m: f64,
    /// Mean aerodynamic chord, m.
    pub chord_m: f64,
    /// Reference c.g. of the aerodynamic data, fraction of the chord, positive aft.
    pub xcg_ref_chord: f64,
    /// Engine angular momentum along body +x, kg·m²/s.
    pub engine_momentum_kg_m2ps: f64,
}

/// The inertia coefficients c1…c9 of Stevens & Lewis (SI), from the inertias.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(missing_docs)]
pub struct InertiaCoefficients {
    pub c1: f64,
    pub c2: f64,
    pub c3: f64,
    pub c4: f64,
    pub c5: f64,
    pub c6: f64,
    pub c7: f64,
    pub c8: f64,
    pub c9: f64,
}

impl InertiaCoefficients {
    /// c1…c9 from the mass properties.
    pub fn new(m: &MassProperties) -> Self {
        let (ixx, iyy, izz, ixz) = (m.ixx_kg_m2, m.iyy_kg_m2, m.izz_kg_m2, m.ixz_kg_m2);
        let gamma = ixx * izz - ixz * ixz;
        InertiaCoefficients {
            c1: ((iyy - izz) * izz - ixz * ixz) / gamma,
            c2: (ixx - iyy + izz) * ixz / gamma,
            c3: izz / gamma,
            c4: ixz / gamma,
            c5: (izz - ixx) / iyy,
            c6: ixz / iyy,
            c7: 1.0 / iyy,
            c8: (ixx * (ixx - iyy) + ixz * ixz) / gamma,
            c9: ixx / gamma,
        }
    }
}

/// The flight state the airframe model needs (the book's state without position
/// and heading), SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirState {
    /// True airspeed, m/s.
    pub vt_mps: f64,
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// Roll (Euler, NED), rad.
    pub phi_rad: f64,
    /// Pitch (Euler, NED), rad.
    pub theta_rad: f64,
    /// Body roll rate, rad/s.
    pub p_radps: f64,
    /// Body pitch rate, rad/s.
    pub q_radps: f64,
    /// Body yaw rate, rad/s.
    pub r_radps: f64,
    /// Altitude above sea level, m.
    pub alt_m: f64,
    /// Engine power state, %.
    pub power_pct: f64,
}

impl AirState {
    /// Body rates [p, q, r], rad/s.
    pub fn omega_b(&self) -> Vector3<f64> {
        Vector3::new(self.p_radps, self.q_radps, self.r_radps)
    }

    /// Body-axis velocity [u, v, w], m/s.
    pub fn v_body_mps(&self) -> Vector3<f64> {
        let (sa, ca) = self.alpha_rad.sin_cos();
        let (sb, cb) = self.beta_rad.sin_cos();
        self.vt_mps * Vector3::new(ca * cb, sb, sa * cb)
    }
}

/// Control-surface deflections, rad, in the controller's order u = [δa, δe, δr].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Surfaces {
    /// Aileron, rad.
    pub aileron_rad: f64,
    /// Elevator, rad.
    pub elevator_rad: f64,
    /// Rudder, rad.
    pub rudder_rad: f64,
}

impl Surfaces {
    /// [δa, δe, δr], rad.
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.aileron_rad, self.elevator_rad, self.rudder_rad)
    }

    /// From [δa, δe, δr], rad.
    pub fn from_vector(u: &Vector3<f64>) -> Self {
        Surfaces { aileron_rad: u[0], elevator_rad: u[1], rudder_rad: u[2] }
    }
}

/// Forces and moments on the aircraft at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loads {
    /// Air data.
    pub air: AirData,
    /// Total aerodynamic coefficients (scaled).
    pub coefficients: AeroCoefficients,
    /// Thrust along body +x, N.
    pub thrust_n: f64,
    /// Aerodynamic force in body axes, N.
    pub aero_force_b_n: Vector3<f64>,
    /// Aerodynamic moment about the c.g. in body axes, N·m.
    pub moment_b_nm: Vector3<f64>,
}

/// What the hot path may assume about an airframe's tables, worked out once
/// ([`Airframe::table_cache`]) by an owner that keeps the airframe unchanged (the simulator):
/// the aerodynamic tables interleaved when their axes are shared, and whether the thrust
/// tables share theirs. The default assumes nothing. The numbers are the same either way.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct TableCache {
    pub(crate) aero: Option<aero::PackedAero>,
    pub(crate) engine_shared: bool,
}

/// An airframe with its tables prepared once ([`Airframe::table_cache`]) for evaluation in a
/// loop: a controller's nominal model. Every figure is the airframe's own, bit for bit; the
/// aerodynamic scale may change (it does not enter the prepared tables), the data may not.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedAirframe {
    airframe: Airframe,
    cache: TableCache,
}

impl PreparedAirframe {
    /// `airframe`, its tables prepared.
    pub fn new(airframe: Airframe) -> Self {
        let cache = airframe.table_cache();
        PreparedAirframe { airframe, cache }
    }

    /// The airframe.
    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    /// The aerodynamic scales, to change (the prepared tables do not depend on them).
    pub fn aero_scale_mut(&mut self) -> &mut AeroScale {
        &mut self.airframe.aero_scale
    }

    /// [`Airframe::loads`].
    pub fn loads(&self, s: &AirState, u: &Surfaces, xcg_chord: f64) -> Loads {
        self.airframe.loads_with(s, u, xcg_chord, &self.cache)
    }

    /// [`Airframe::strict_feedback`].
    pub fn strict_feedback(&self, s: &AirState, u: &Surfaces, xcg_chord: f64) -> StrictFeedback {
        self.airframe.strict_feedback_with(s, u, xcg_chord, &self.cache)
    }
}

/// An airframe: data plus the derived constants, and the aerodynamic scale of this
/// instance (1 for the true aircraft).
#[derive(Debug, Clone, PartialEq)]
pub struct Airframe {
    /// Airframe name from the file.
    pub name: String,
    /// Free text from the file.
    pub description: String,
    /// Mass and inertia.
    pub mass: MassProperties,
    /// Reference geometry.
    pub geometry: Geometry,
    /// Aerodynamic data.
    pub aero: AeroData,
    /// Engine data.
    pub engine: Engine,
    /// Atmosphere.
    pub atmosphere: Atmosphere,
    /// c1…c9.
    pub inertia: InertiaCoefficients,
    /// Scales on the aerodynamic coefficients, overall and per group (1 = the data as filed).
    pub aero_scale: AeroScale,
}

impl Airframe {
    pub(crate) fn from_parts(
        name: String,
        description: String,
        mass: MassProperties,
        geometry: Geometry,
        aero: AeroData,
        engine: Engine,
        atmosphere: Atmosphere,
    ) -> Self {
        let inertia = InertiaCoefficients::new(&mass);
        Airframe {
            name,
            description,
            mass,
            geometry,
            aero,
            engine,
            atmosphere,
            inertia,
            aero_scale: AeroScale::default(),
        }
    }

    /// The bundled F-16 (`params/airframes/f16.toml`, embedded at build time).
    pub fn f16() -> Self {
        file::parse(F16_TOML, "params/airframes/f16.toml").expect("the embedded F-16 airframe file is valid")
    }

    /// Reads and validates an airframe file.
    pub fn load(path: &Path) -> Result<Self, AirframeError> {
        file::load(path)
    }

    /// Parses and validates airframe-file text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, AirframeError> {
        file::parse(text, origin)
    }

    /// The same airframe with every aerodynamic coefficient multiplied by `scale`
    /// (a nominal model with a known error: the paper uses 2, a 100 % error).
    pub fn with_aero_scale(mut self, scale: f64) -> Self {
        self.aero_scale = AeroScale::overall(scale);
        self
    }

    /// The same airframe with the coefficients scaled overall and per group.
    pub fn with_aero_scales(mut self, scale: AeroScale) -> Self {
        self.aero_scale = scale;
        self
    }

    /// Air data at altitude `alt_m` and airspeed `vt_mps`.
    pub fn air_data(&self, alt_m: f64, vt_mps: f64) -> AirData {
        self.atmosphere.air_data(alt_m, vt_mps)
    }

    /// The [`TableCache`] of this airframe as it is now.
    pub(crate) fn table_cache(&self) -> TableCache {
        TableCache { aero: aero::PackedAero::new(&self.aero), engine_shared: self.engine.shared_axes() }
    }

    /// Total aerodynamic coefficients at a state, surfaces and c.g.
    pub fn coefficients(&self, s: &AirState, u: &Surfaces, xcg_chord: f64) -> AeroCoefficients {
        self.coefficients_with(s, u, xcg_chord, &TableCache::default())
    }

    fn coefficients_with(&self, s: &AirState, u: &Surfaces, xcg_chord: f64, cache: &TableCache) -> AeroCoefficients {
        let g = &self.geometry;
        let input = Self::aero_input(s, u, xcg_chord);
        self.aero.coefficients_with(&input, g.span_m, g.chord_m, g.xcg_ref_chord, &self.aero_scale, cache.aero.as_ref())
    }

    fn aero_input(s: &AirState, u: &Surfaces, xcg_chord: f64) -> AeroInput {
        AeroInput {
            vt_mps: s.vt_mps,
            alpha_rad: s.alpha_rad,
            beta_rad: s.beta_rad,
            p_radps: s.p_radps,
            q_radps: s.q_radps,
            r_radps: s.r_radps,
            elevator_rad: u.elevator_rad,
            aileron_rad: u.aileron_rad,
            rudder_rad: u.rudder_rad,
            xcg_chord,
        }
    }

    /// Aerodynamic and propulsive loads at a state, surfaces and c.g.
    pub fn loads(&self, s: &AirState, u: &Surfaces, xcg_chord: f64) -> Loads {
        self.loads_with(s, u, xcg_chord, &TableCache::default())
    }

    /// [`Airframe::loads`], bit for bit; `cache` must be this airframe's
    /// [`Airframe::table_cache`] (or the default, which reads and checks every table).
    pub(crate) fn loads_with(&self, s: &AirState, u: &Surfaces, xcg_chord: f64, cache: &TableCache) -> Loads {
        let c = self.coefficients_with(s, u, xcg_chord, cache);
        self.loads_from(s, c, cache)
    }

    /// The loads at `u` and the moment at zero deflection (bit for bit those of two
    /// [`Airframe::loads`] calls), from one set of table look-ups, atmosphere and thrust, with
    /// the control-derivative tables.
    pub(crate) fn loads_split_with(
        &self,
        s: &AirState,
        u: &Surfaces,
        xcg_chord: f64,
        cache: &TableCache,
    ) -> (Loads, Vector3<f64>, aero::ControlSplit) {
        let g = &self.geometry;
        let input = Self::aero_input(s, u, xcg_chord);
        let split = self.aero.coefficients_split_with(
            &input,
            g.span_m,
            g.chord_m,
            g.xcg_ref_chord,
            &self.aero_scale,
            cache.aero.as_ref(),
        );
        let loads = self.loads_from(s, split.at_u, cache);
        (loads, self.moment(loads.air.qbar_pa, &split.at_zero), split)
    }

    fn loads_from(&self, s: &AirState, c: AeroCoefficients, cache: &TableCache) -> Loads {
        let air = self.air_data(s.alt_m, s.vt_mps);
        let qs = air.qbar_pa * self.geometry.wing_area_m2;
        Loads {
            air,
            coefficients: c,
            thrust_n: self.engine.thrust_n_with(s.power_pct, s.alt_m, air.mach, cache.engine_shared),
            aero_force_b_n: qs * Vector3::new(c.cx, c.cy, c.cz),
            moment_b_nm: self.moment(air.qbar_pa, &c),
        }
    }

    /// The aerodynamic moment about the c.g., body axes, N·m, at dynamic pressure `qbar_pa`.
    fn moment(&self, qbar_pa: f64, c: &AeroCoefficients) -> Vector3<f64> {
        let g = &self.geometry;
        let qs = qbar_pa * g.wing_area_m2;
        Vector3::new(qs * g.span_m * c.cl, qs * g.chord_m * c.cm, qs * g.span_m * c.cn)
    }

    /// Body angular acceleration (rad/s²) from the body rates and the moment about
    /// the c.g. (N·m), with the engine's gyroscopic momentum: the book's moment
    /// equations in c1…c9 form.
    pub fn angular_acceleration(&self, omega_b: &Vector3<f64>, moment_b_nm: &Vector3<f64>) -> Vector3<f64> {
        self.angular_acceleration_with_momentum(omega_b, moment_b_nm, self.geometry.engine_momentum_kg_m2ps)
    }

    /// [`Airframe::angular_acceleration`] with an explicit engine momentum `he`
    /// (kg·m²/s along body +x; 0 with the engine off).
    pub fn angular_acceleration_with_momentum(
        &self,
        omega_b: &Vector3<f64>,
        moment_b_nm: &Vector3<f64>,
        he: f64,
    ) -> Vector3<f64> {
        let c = &self.inertia;
        let (p, q, r) = (omega_b[0], omega_b[1], omega_b[2]);
        let (l, m, n) = (moment_b_nm[0], moment_b_nm[1], moment_b_nm[2]);
        Vector3::new(
            (c.c1 * r + c.c2 * p + c.c4 * he) * q + c.c3 * l + c.c4 * n,
            (c.c5 * p - c.c7 * he) * r - c.c6 * (p * p - r * r) + c.c7 * m,
            (c.c8 * p - c.c2 * r + c.c9 * he) * q + c.c4 * l + c.c9 * n,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A state, deflections and c.g. inside and outside the grids (extrapolation), both signs
    /// of β.
    fn random_point(rng: &mut impl rand::Rng) -> (AirState, Surfaces, f64) {
        let s = AirState {
            vt_mps: rng.random_range(60.0..400.0),
            alpha_rad: rng.random_range(-25f64..60.0).to_radians(),
            beta_rad: rng.random_range(-40f64..40.0).to_radians(),
            phi_rad: 0.0,
            theta_rad: 0.0,
            p_radps: rng.random_range(-2.0..2.0),
            q_radps: rng.random_range(-1.0..1.0),
            r_radps: rng.random_range(-1.0..1.0),
            alt_m: rng.random_range(-300.0..16_000.0),
            power_pct: rng.random_range(0.0..100.0),
        };
        let u = Surfaces {
            aileron_rad: rng.random_range(-30f64..30.0).to_radians(),
            elevator_rad: rng.random_range(-30f64..30.0).to_radians(),
            rudder_rad: rng.random_range(-35f64..35.0).to_radians(),
        };
        let xcg = rng.random_range(0.2..0.45);
        (s, u, xcg)
    }

    #[test]
    fn the_table_cache_gives_the_same_loads_bit_for_bit() {
        use rand::SeedableRng;
        let a = Airframe::f16();
        let cache = a.table_cache();
        assert!(cache.aero.is_some() && cache.engine_shared, "the F-16's tables share their axes");
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for _ in 0..2000 {
            let (s, u, xcg) = random_point(&mut rng);
            assert_eq!(a.loads(&s, &u, xcg), a.loads_with(&s, &u, xcg, &cache), "{s:?} {u:?}");
        }
        // a scaled nominal model too
        let scaled =
            Airframe::f16().with_aero_scales(AeroScale { overall: 2.0, force: 0.7, moment: 1.3, control: 0.9 });
        let s = AirState {
            vt_mps: 200.0,
            alpha_rad: 0.1,
            beta_rad: -0.05,
            phi_rad: 0.0,
            theta_rad: 0.0,
            p_radps: 0.1,
            q_radps: 0.05,
            r_radps: -0.02,
            alt_m: 3000.0,
            power_pct: 40.0,
        };
        let u = Surfaces { aileron_rad: 0.02, elevator_rad: -0.03, rudder_rad: 0.01 };
        assert_eq!(scaled.loads(&s, &u, 0.3), scaled.loads_with(&s, &u, 0.3, &scaled.table_cache()));
        let mut prepared = PreparedAirframe::new(a.clone());
        *prepared.aero_scale_mut() = scaled.aero_scale;
        assert_eq!(prepared.loads(&s, &u, 0.3), scaled.loads(&s, &u, 0.3));
        assert_eq!(prepared.strict_feedback(&s, &u, 0.3), scaled.strict_feedback(&s, &u, 0.3));
    }

    #[test]
    fn the_split_build_up_is_two_loads_calls_bit_for_bit() {
        use rand::SeedableRng;
        let mut rng = rand::rngs::StdRng::seed_from_u64(12);
        let scales = [AeroScale::default(), AeroScale { overall: 2.0, force: 0.7, moment: 1.3, control: 0.9 }];
        for scale in scales {
            let a = Airframe::f16().with_aero_scales(scale);
            for cache in [a.table_cache(), TableCache::default()] {
                for _ in 0..500 {
                    let (s, u, xcg) = random_point(&mut rng);
                    let (loads, zero_moment, split) = a.loads_split_with(&s, &u, xcg, &cache);
                    assert_eq!(loads, a.loads(&s, &u, xcg));
                    assert_eq!(zero_moment, a.loads(&s, &Surfaces::default(), xcg).moment_b_nm);
                    let (ad, el) = (&a.aero, u.elevator_rad.to_degrees());
                    let (bd, al) = (s.beta_rad.to_degrees(), s.alpha_rad.to_degrees());
                    assert_eq!(
                        [split.dlda, split.dldr, split.dnda, split.dndr, split.cm_el, split.cm_zero_el],
                        [
                            ad.dlda.eval(bd, al),
                            ad.dldr.eval(bd, al),
                            ad.dnda.eval(bd, al),
                            ad.dndr.eval(bd, al),
                            ad.cm.eval(el, al),
                            ad.cm.eval(0.0, al)
                        ]
                    );
                }
            }
        }
    }

    #[test]
    fn inertia_coefficients_match_the_reference_values() {
        // f16-checks.md, "exact, from the inertias" column (dimensionless ones are
        // unit-free; c3, c4, c7, c9 are checked in the book's units).
        let a = Airframe::f16();
        let c = a.inertia;
        let slug_ft2 = 14.593_902_937_206_364 * 0.3048 * 0.3048;
        assert!((c.c1 - -0.770_119).abs() < 1e-6);
        assert!((c.c2 - 0.027_547_7).abs() < 1e-7);
        assert!((c.c3 * slug_ft2 - 1.054_772e-4).abs() < 1e-9);
        assert!((c.c4 * slug_ft2 - 1.641_500e-6).abs() < 1e-11);
        assert!((c.c5 - 0.960_404).abs() < 1e-6);
        assert!((c.c6 - 0.017_594_2).abs() < 1e-7);
        assert!((c.c7 * slug_ft2 - 1.791_665e-5).abs() < 1e-10);
        assert!((c.c8 - -0.733_612).abs() < 1e-6);
        assert!((c.c9 * slug_ft2 - 1.587_341e-5).abs() < 1e-10);
    }

    #[test]
    fn the_density_power_law_taken_through_exp_and_ln_is_powf_to_rounding() {
        let atm = &Airframe::f16().atmosphere;
        let n = atm.density_exponent;
        for k in 0..=200 {
            let h = k as f64 * 100.0;
            let tfac: f64 = 1.0 - atm.temperature_lapse_per_m * h;
            let want = atm.sea_level_density_kg_m3 * tfac.powf(n);
            let got = atm.air_data(h, 200.0).density_kg_m3;
            assert!((got - want).abs() <= 1e-14 * want, "{h} m: {got} against {want}");
        }
        // at and beyond the law's end (tfac = 0): 0, then NaN, as powf gives them
        let top = 1.0 / atm.temperature_lapse_per_m;
        assert_eq!(atm.air_data(top, 200.0).density_kg_m3, 0.0);
        assert!(atm.air_data(top * 1.1, 200.0).density_kg_m3.is_nan());
    }

    #[test]
    fn atmosphere_matches_the_book_at_sea_level_and_10000_ft() {
        let a = Airframe::f16();
        let sl = a.air_data(0.0, 502.0 * 0.3048);
        assert!((sl.density_kg_m3 - 1.225_055).abs() < 1e-5);
        // book: rho = 2.377e-3 (1 - 0.703e-5 h)^4.14 slug/ft^3, T = 519 tfac R
        let h_ft = 10_000.0;
        let tfac: f64 = 1.0 - 0.703e-5 * h_ft;
        let rho = 2.377e-3 * tfac.powf(4.14) * 515.378_818_393_2;
        let ten = a.air_data(h_ft * 0.3048, 238.9);
        assert!((ten.density_kg_m3 - rho).abs() < 1e-9 * rho);
        let a_book = (1.4 * 1716.3 * 519.0 * tfac).sqrt() * 0.3048;
        assert!((ten.speed_of_sound_mps - a_book).abs() < 1e-9 * a_book);
    }

    #[test]
    fn engine_gearing_and_thrust_follow_the_book() {
        let a = Airframe::f16();
        let e = &a.engine;
        assert!((e.gearing_pct(0.1385) - 8.994_19).abs() < 1e-4);
        assert!((e.gearing_pct(1.0) - 100.0).abs() < 1e-9);
        // mil thrust at sea level, Mach 0: 12680 lbf
        let t = e.thrust_n(50.0, 0.0, 0.0);
        assert!((t - 12_680.0 * 4.448_221_615_260_5).abs() < 1e-3);
        // power lag: below threshold with a small difference, rate 1/s
        assert!((e.power_rate(10.0, 20.0) - 10.0).abs() < 1e-12);
        // lighting the afterburner from dry power targets 60 %
        // (dp = 20 <= 25: rate 1/s toward 60 %)
        assert!((e.power_rate(40.0, 80.0) - 20.0).abs() < 1e-12);
        // far below the afterburner target: the slow rate 0.1/s (dp = 55 >= 50)
        assert!((e.power_rate(5.0, 80.0) - 0.1 * 55.0).abs() < 1e-12);
        // a mid-size dry step: rate 1.9 - 0.036 dp
        assert!((e.power_rate(0.0, 40.0) - (1.9 - 0.036 * 40.0) * 40.0).abs() < 1e-12);
    }
}
