//! The airframe file (`params/airframes/*.toml`): parsing and validation.
//!
//! Every error names the file, the line and the reason; nothing is half-loaded.
//! Validation covers unknown keys, table shapes against their named axes,
//! strictly increasing uniform breakpoints, finite numbers and physically
//! positive constants.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use super::aero::{AeroData, Damping};
use super::atmosphere::Atmosphere;
use super::engine::Engine;
use super::table::{Axis, Table1, Table2};
use super::{Airframe, Geometry, MassProperties};

/// Why an airframe file was refused.
#[derive(Debug, thiserror::Error)]
pub enum AirframeError {
    /// The file could not be read.
    #[error("{path}: cannot read airframe file: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file was read but its content is invalid.
    #[error("{path}:{line}: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// 1-based line of the offending item (0 when unknown).
        line: usize,
        /// What is wrong.
        reason: String,
    },
}

impl AirframeError {
    /// The 1-based line number of an `Invalid` error.
    pub fn line(&self) -> Option<usize> {
        match self {
            AirframeError::Invalid { line, .. } => Some(*line),
            AirframeError::Io { .. } => None,
        }
    }
}

type Sf = Spanned<f64>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Root {
    schema_version: Spanned<i64>,
    name: String,
    #[serde(default)]
    description: String,
    mass: MassFile,
    geometry: GeometryFile,
    axes: BTreeMap<String, Spanned<Vec<f64>>>,
    aero: AeroFile,
    engine: EngineFile,
    atmosphere: AtmosphereFile,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MassFile {
    mass_kg: Sf,
    gravity_mps2: Sf,
    ixx_kg_m2: Sf,
    iyy_kg_m2: Sf,
    izz_kg_m2: Sf,
    ixz_kg_m2: Sf,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GeometryFile {
    wing_area_m2: Sf,
    span_m: Sf,
    chord_m: Sf,
    xcg_ref_chord: Sf,
    engine_momentum_kg_m2ps: Sf,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Table1File {
    axis: Spanned<String>,
    values: Spanned<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Table2File {
    rows: Spanned<String>,
    cols: Spanned<String>,
    #[serde(default)]
    odd_in_beta: bool,
    values: Spanned<Vec<Spanned<Vec<f64>>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DampingFile {
    axis: Spanned<String>,
    cxq: Spanned<Vec<f64>>,
    cyr: Spanned<Vec<f64>>,
    cyp: Spanned<Vec<f64>>,
    czq: Spanned<Vec<f64>>,
    clr: Spanned<Vec<f64>>,
    clp: Spanned<Vec<f64>>,
    cmq: Spanned<Vec<f64>>,
    cnr: Spanned<Vec<f64>>,
    cnp: Spanned<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AeroFile {
    cz_beta_scale_deg: Sf,
    cz_elevator: Sf,
    cz_elevator_norm_deg: Sf,
    cy_beta_per_deg: Sf,
    cy_aileron: Sf,
    cy_rudder: Sf,
    aileron_norm_deg: Sf,
    rudder_norm_deg: Sf,
    damping: DampingFile,
    cz0: Table1File,
    cx: Table2File,
    cm: Table2File,
    cl: Table2File,
    cn: Table2File,
    dlda: Table2File,
    dldr: Table2File,
    dnda: Table2File,
    dndr: Table2File,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ThrustFile {
    rows: Spanned<String>,
    cols: Spanned<String>,
    idle_n: Spanned<Vec<Spanned<Vec<f64>>>>,
    mil_n: Spanned<Vec<Spanned<Vec<f64>>>>,
    max_n: Spanned<Vec<Spanned<Vec<f64>>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EngineFile {
    throttle_break: Sf,
    gearing_low_slope_pct: Sf,
    gearing_high_slope_pct: Sf,
    gearing_high_offset_pct: Sf,
    afterburner_threshold_pct: Sf,
    fast_rate_per_s: Sf,
    target_up_pct: Sf,
    target_down_pct: Sf,
    dp_low_pct: Sf,
    dp_high_pct: Sf,
    rate_low_per_s: Sf,
    rate_high_per_s: Sf,
    rate_mid_intercept_per_s: Sf,
    rate_mid_slope_per_s_per_pct: Sf,
    thrust: ThrustFile,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AtmosphereFile {
    sea_level_density_kg_m3: Sf,
    sea_level_temperature_k: Sf,
    temperature_lapse_per_m: Sf,
    density_exponent: Sf,
    tropopause_m: Sf,
    stratosphere_temperature_k: Sf,
    gamma_air: Sf,
    gas_constant_j_per_kg_k: Sf,
}

/// Validation context: the file name, its text (for line numbers) and the axes.
struct Ctx<'a> {
    path: &'a str,
    text: &'a str,
    axes: BTreeMap<String, Axis>,
}

impl Ctx<'_> {
    fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.text.len());
        self.text.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
    }

    fn err<T>(&self, span: std::ops::Range<usize>, reason: impl Into<String>) -> Result<T, AirframeError> {
        Err(AirframeError::Invalid {
            path: self.path.to_string(),
            line: self.line_of(span.start),
            reason: reason.into(),
        })
    }

    /// Any finite number.
    fn finite(&self, v: &Sf, what: &str) -> Result<f64, AirframeError> {
        let x = *v.get_ref();
        if !x.is_finite() {
            return self.err(v.span(), format!("{what} must be a finite number, got {x}"));
        }
        Ok(x)
    }

    /// A finite number > 0.
    fn positive(&self, v: &Sf, what: &str) -> Result<f64, AirframeError> {
        let x = self.finite(v, what)?;
        if x <= 0.0 {
            return self.err(v.span(), format!("{what} must be > 0, got {x}"));
        }
        Ok(x)
    }

    fn axis(&self, name: &Spanned<String>) -> Result<Axis, AirframeError> {
        match self.axes.get(name.get_ref()) {
            Some(a) => Ok(*a),
            None => self.err(
                name.span(),
                format!(
                    "unknown axis \"{}\" (the [axes] table has: {})",
                    name.get_ref(),
                    self.axes.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            ),
        }
    }

    fn finite_row(&self, row: &[f64], span: std::ops::Range<usize>, what: &str) -> Result<(), AirframeError> {
        if let Some((i, x)) = row.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return self.err(span, format!("{what}: entry {i} is not finite ({x})"));
        }
        Ok(())
    }

    fn table1(&self, axis: &Spanned<String>, values: &Spanned<Vec<f64>>, what: &str) -> Result<Table1, AirframeError> {
        let a = self.axis(axis)?;
        let v = values.get_ref();
        if v.len() != a.len {
            return self.err(
                values.span(),
                format!("{what}: {} values, but axis \"{}\" has {} breakpoints", v.len(), axis.get_ref(), a.len),
            );
        }
        self.finite_row(v, values.span(), what)?;
        Ok(Table1 { axis: a, values: v.clone() })
    }

    fn table2_values(
        &self,
        rows_name: &Spanned<String>,
        cols_name: &Spanned<String>,
        values: &Spanned<Vec<Spanned<Vec<f64>>>>,
        what: &str,
    ) -> Result<Table2, AirframeError> {
        let rows = self.axis(rows_name)?;
        let cols = self.axis(cols_name)?;
        let v = values.get_ref();
        if v.len() != rows.len {
            return self.err(
                values.span(),
                format!(
                    "{what}: {} rows, but row axis \"{}\" has {} breakpoints",
                    v.len(),
                    rows_name.get_ref(),
                    rows.len
                ),
            );
        }
        let mut flat = Vec::with_capacity(rows.len * cols.len);
        for (i, row) in v.iter().enumerate() {
            if row.get_ref().len() != cols.len {
                return self.err(
                    row.span(),
                    format!(
                        "{what}: row {i} has {} values, but column axis \"{}\" has {} breakpoints",
                        row.get_ref().len(),
                        cols_name.get_ref(),
                        cols.len
                    ),
                );
            }
            self.finite_row(row.get_ref(), row.span(), &format!("{what} row {i}"))?;
            flat.extend_from_slice(row.get_ref());
        }
        Ok(Table2 { rows, cols, values: flat })
    }

    fn table2(&self, t: &Table2File, what: &str, odd: bool) -> Result<Table2, AirframeError> {
        if t.odd_in_beta != odd {
            let reason = if odd {
                format!("{what} must be declared odd_in_beta = true (it is tabulated against |beta|)")
            } else {
                format!("{what} is not odd in beta; remove odd_in_beta")
            };
            return self.err(t.rows.span(), reason);
        }
        self.table2_values(&t.rows, &t.cols, &t.values, what)
    }
}

fn parse_axis(path: &str, text: &str, name: &str, v: &Spanned<Vec<f64>>) -> Result<Axis, AirframeError> {
    let ctx = Ctx { path, text, axes: BTreeMap::new() };
    let xs = v.get_ref();
    if xs.len() < 2 {
        return ctx.err(v.span(), format!("axis \"{name}\" needs at least 2 breakpoints, got {}", xs.len()));
    }
    ctx.finite_row(xs, v.span(), &format!("axis \"{name}\""))?;
    if let Some(i) = (1..xs.len()).find(|&i| xs[i] <= xs[i - 1]) {
        return ctx.err(
            v.span(),
            format!("axis \"{name}\": breakpoints must be strictly increasing ({} then {})", xs[i - 1], xs[i]),
        );
    }
    let step = xs[1] - xs[0];
    if let Some(i) = (1..xs.len()).find(|&i| ((xs[i] - xs[i - 1]) - step).abs() > 1e-9 * step.abs().max(1.0)) {
        return ctx.err(
            v.span(),
            format!(
                "axis \"{name}\": breakpoints must be uniformly spaced (step {step}, but {} between entries {} and {i})",
                xs[i] - xs[i - 1],
                i - 1
            ),
        );
    }
    Ok(Axis { x0: xs[0], step, len: xs.len() })
}

/// Parses and validates an airframe file's text. `path` is used in messages only.
pub fn parse(text: &str, path: &str) -> Result<Airframe, AirframeError> {
    let root: Root = toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text.as_bytes()[..s.start.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1)
            .unwrap_or(0);
        AirframeError::Invalid { path: path.to_string(), line, reason: e.message().to_string() }
    })?;
    let mut ctx = Ctx { path, text, axes: BTreeMap::new() };
    if *root.schema_version.get_ref() != 1 {
        return ctx.err(
            root.schema_version.span(),
            format!("unsupported schema_version {} (this build reads 1)", root.schema_version.get_ref()),
        );
    }
    for (name, v) in &root.axes {
        let a = parse_axis(path, text, name, v)?;
        ctx.axes.insert(name.clone(), a);
    }

    let m = &root.mass;
    let mass = MassProperties {
        mass_kg: ctx.positive(&m.mass_kg, "mass_kg")?,
        gravity_mps2: ctx.positive(&m.gravity_mps2, "gravity_mps2")?,
        ixx_kg_m2: ctx.positive(&m.ixx_kg_m2, "ixx_kg_m2")?,
        iyy_kg_m2: ctx.positive(&m.iyy_kg_m2, "iyy_kg_m2")?,
        izz_kg_m2: ctx.positive(&m.izz_kg_m2, "izz_kg_m2")?,
        ixz_kg_m2: ctx.finite(&m.ixz_kg_m2, "ixz_kg_m2")?,
    };
    if mass.ixx_kg_m2 * mass.izz_kg_m2 - mass.ixz_kg_m2.powi(2) <= 0.0 {
        return ctx.err(m.ixz_kg_m2.span(), "inertia tensor is not positive definite (ixx izz - ixz^2 <= 0)");
    }
    let g = &root.geometry;
    let geometry = Geometry {
        wing_area_m2: ctx.positive(&g.wing_area_m2, "wing_area_m2")?,
        span_m: ctx.positive(&g.span_m, "span_m")?,
        chord_m: ctx.positive(&g.chord_m, "chord_m")?,
        xcg_ref_chord: ctx.finite(&g.xcg_ref_chord, "xcg_ref_chord")?,
        engine_momentum_kg_m2ps: ctx.finite(&g.engine_momentum_kg_m2ps, "engine_momentum_kg_m2ps")?,
    };

    let a = &root.aero;
    let d = &a.damping;
    let damping = Damping {
        cxq: ctx.table1(&d.axis, &d.cxq, "damping cxq")?,
        cyr: ctx.table1(&d.axis, &d.cyr, "damping cyr")?,
        cyp: ctx.table1(&d.axis, &d.cyp, "damping cyp")?,
        czq: ctx.table1(&d.axis, &d.czq, "damping czq")?,
        clr: ctx.table1(&d.axis, &d.clr, "damping clr")?,
        clp: ctx.table1(&d.axis, &d.clp, "damping clp")?,
        cmq: ctx.table1(&d.axis, &d.cmq, "damping cmq")?,
        cnr: ctx.table1(&d.axis, &d.cnr, "damping cnr")?,
        cnp: ctx.table1(&d.axis, &d.cnp, "damping cnp")?,
    };
    let aero = AeroData {
        cz_beta_scale_deg: ctx.positive(&a.cz_beta_scale_deg, "cz_beta_scale_deg")?,
        cz_elevator: ctx.finite(&a.cz_elevator, "cz_elevator")?,
        cz_elevator_norm_deg: ctx.positive(&a.cz_elevator_norm_deg, "cz_elevator_norm_deg")?,
        cy_beta_per_deg: ctx.finite(&a.cy_beta_per_deg, "cy_beta_per_deg")?,
        cy_aileron: ctx.finite(&a.cy_aileron, "cy_aileron")?,
        cy_rudder: ctx.finite(&a.cy_rudder, "cy_rudder")?,
        aileron_norm_deg: ctx.positive(&a.aileron_norm_deg, "aileron_norm_deg")?,
        rudder_norm_deg: ctx.positive(&a.rudder_norm_deg, "rudder_norm_deg")?,
        damping,
        cz0: ctx.table1(&a.cz0.axis, &a.cz0.values, "cz0")?,
        cx: ctx.table2(&a.cx, "cx", false)?,
        cm: ctx.table2(&a.cm, "cm", false)?,
        cl: ctx.table2(&a.cl, "cl", true)?,
        cn: ctx.table2(&a.cn, "cn", true)?,
        dlda: ctx.table2(&a.dlda, "dlda", false)?,
        dldr: ctx.table2(&a.dldr, "dldr", false)?,
        dnda: ctx.table2(&a.dnda, "dnda", false)?,
        dndr: ctx.table2(&a.dndr, "dndr", false)?,
    };

    let e = &root.engine;
    let t = &e.thrust;
    let engine = Engine {
        throttle_break: ctx.positive(&e.throttle_break, "throttle_break")?,
        gearing_low_slope_pct: ctx.finite(&e.gearing_low_slope_pct, "gearing_low_slope_pct")?,
        gearing_high_slope_pct: ctx.finite(&e.gearing_high_slope_pct, "gearing_high_slope_pct")?,
        gearing_high_offset_pct: ctx.finite(&e.gearing_high_offset_pct, "gearing_high_offset_pct")?,
        afterburner_threshold_pct: ctx.positive(&e.afterburner_threshold_pct, "afterburner_threshold_pct")?,
        fast_rate_per_s: ctx.positive(&e.fast_rate_per_s, "fast_rate_per_s")?,
        target_up_pct: ctx.finite(&e.target_up_pct, "target_up_pct")?,
        target_down_pct: ctx.finite(&e.target_down_pct, "target_down_pct")?,
        dp_low_pct: ctx.finite(&e.dp_low_pct, "dp_low_pct")?,
        dp_high_pct: ctx.finite(&e.dp_high_pct, "dp_high_pct")?,
        rate_low_per_s: ctx.positive(&e.rate_low_per_s, "rate_low_per_s")?,
        rate_high_per_s: ctx.positive(&e.rate_high_per_s, "rate_high_per_s")?,
        rate_mid_intercept_per_s: ctx.finite(&e.rate_mid_intercept_per_s, "rate_mid_intercept_per_s")?,
        rate_mid_slope_per_s_per_pct: ctx.finite(&e.rate_mid_slope_per_s_per_pct, "rate_mid_slope_per_s_per_pct")?,
        idle_n: ctx.table2_values(&t.rows, &t.cols, &t.idle_n, "thrust idle_n")?,
        mil_n: ctx.table2_values(&t.rows, &t.cols, &t.mil_n, "thrust mil_n")?,
        max_n: ctx.table2_values(&t.rows, &t.cols, &t.max_n, "thrust max_n")?,
    };
    if engine.dp_high_pct <= engine.dp_low_pct {
        return ctx.err(e.dp_high_pct.span(), "dp_high_pct must be greater than dp_low_pct");
    }

    let at = &root.atmosphere;
    let atmosphere = Atmosphere {
        sea_level_density_kg_m3: ctx.positive(&at.sea_level_density_kg_m3, "sea_level_density_kg_m3")?,
        sea_level_temperature_k: ctx.positive(&at.sea_level_temperature_k, "sea_level_temperature_k")?,
        temperature_lapse_per_m: ctx.finite(&at.temperature_lapse_per_m, "temperature_lapse_per_m")?,
        density_exponent: ctx.finite(&at.density_exponent, "density_exponent")?,
        tropopause_m: ctx.positive(&at.tropopause_m, "tropopause_m")?,
        stratosphere_temperature_k: ctx.positive(&at.stratosphere_temperature_k, "stratosphere_temperature_k")?,
        gamma_air: ctx.positive(&at.gamma_air, "gamma_air")?,
        gas_constant_j_per_kg_k: ctx.positive(&at.gas_constant_j_per_kg_k, "gas_constant_j_per_kg_k")?,
    };

    Ok(Airframe::from_parts(root.name, root.description, mass, geometry, aero, engine, atmosphere))
}

/// Reads and validates an airframe file.
pub fn load(path: &Path) -> Result<Airframe, AirframeError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| AirframeError::Io { path: shown.clone(), source })?;
    parse(&text, &shown)
}
