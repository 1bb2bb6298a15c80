//! The book's air-data computer: a linear-temperature troposphere with a
//! density power law, an isothermal temperature above the tropopause.

/// Atmosphere constants (SI).
#[derive(Debug, Clone, PartialEq)]
pub struct Atmosphere {
    /// Sea-level density ρ0, kg/m³.
    pub sea_level_density_kg_m3: f64,
    /// Sea-level temperature, K.
    pub sea_level_temperature_k: f64,
    /// Temperature-factor slope: tfac = 1 − lapse·h, 1/m.
    pub temperature_lapse_per_m: f64,
    /// ρ = ρ0 · tfac^exponent.
    pub density_exponent: f64,
    /// Altitude above which the temperature is constant, m.
    pub tropopause_m: f64,
    /// Temperature above the tropopause, K.
    pub stratosphere_temperature_k: f64,
    /// Ratio of specific heats.
    pub gamma_air: f64,
    /// Gas constant of air, J/(kg·K).
    pub gas_constant_j_per_kg_k: f64,
}

/// Air data at one flight condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirData {
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Static temperature, K.
    pub temperature_k: f64,
    /// Speed of sound, m/s.
    pub speed_of_sound_mps: f64,
    /// Mach number.
    pub mach: f64,
    /// Dynamic pressure ½ρV², Pa.
    pub qbar_pa: f64,
}

impl Atmosphere {
    /// Air data at altitude `alt_m` (above sea level) and true airspeed `vt_mps`.
    pub fn air_data(&self, alt_m: f64, vt_mps: f64) -> AirData {
        let tfac = 1.0 - self.temperature_lapse_per_m * alt_m;
        let temperature_k = if alt_m >= self.tropopause_m {
            self.stratosphere_temperature_k
        } else {
            self.sea_level_temperature_k * tfac
        };
        // tfac^n as e^(n ln tfac): `powf` costs three times as much (the frame takes it 4 times);
        // the same at tfac = 0 (0) and below (NaN), within 1e-14 elsewhere (test)
        let density_kg_m3 = self.sea_level_density_kg_m3 * (self.density_exponent * tfac.ln()).exp();
        let speed_of_sound_mps = (self.gamma_air * self.gas_constant_j_per_kg_k * temperature_k).sqrt();
        AirData {
            density_kg_m3,
            temperature_k,
            speed_of_sound_mps,
            mach: vt_mps / speed_of_sound_mps,
            qbar_pa: 0.5 * density_kg_m3 * vt_mps * vt_mps,
        }
    }
}
