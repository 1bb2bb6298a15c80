//! Aerodynamic coefficient build-up (the book's CX, CY, CZ, CL, CM, CN, DLDA, DLDR,
//! DNDA, DNDR and DAMP functions, assembled as in its subroutine F).

use super::table::{Query, Table1, Table2};

/// Damping derivatives versus α (deg), per radian of the non-dimensional rates.
#[derive(Debug, Clone, PartialEq)]
#[allow(missing_docs)]
pub struct Damping {
    pub cxq: Table1,
    pub cyr: Table1,
    pub cyp: Table1,
    pub czq: Table1,
    pub clr: Table1,
    pub clp: Table1,
    pub cmq: Table1,
    pub cnr: Table1,
    pub cnp: Table1,
}

/// The aerodynamic data of an airframe file. Tables take degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct AeroData {
    /// CZ's sideslip factor (1 − (β/scale)²), deg.
    pub cz_beta_scale_deg: f64,
    /// CZ per unit normalised elevator.
    pub cz_elevator: f64,
    /// Elevator normalisation in CZ, deg.
    pub cz_elevator_norm_deg: f64,
    /// CY per degree of sideslip.
    pub cy_beta_per_deg: f64,
    /// CY per unit normalised aileron.
    pub cy_aileron: f64,
    /// CY per unit normalised rudder.
    pub cy_rudder: f64,
    /// Aileron normalisation in CY, Cl, Cn, deg.
    pub aileron_norm_deg: f64,
    /// Rudder normalisation in CY, Cl, Cn, deg.
    pub rudder_norm_deg: f64,
    /// Damping derivatives.
    pub damping: Damping,
    /// CZ at zero sideslip and elevator, versus α.
    pub cz0: Table1,
    /// CX(el, α).
    pub cx: Table2,
    /// CM(el, α).
    pub cm: Table2,
    /// Rolling moment CL(|β|, α), odd in β.
    pub cl: Table2,
    /// Yawing moment CN(|β|, α), odd in β.
    pub cn: Table2,
    /// Rolling moment per normalised aileron, (β, α).
    pub dlda: Table2,
    /// Rolling moment per normalised rudder, (β, α).
    pub dldr: Table2,
    /// Yawing moment per normalised aileron, (β, α).
    pub dnda: Table2,
    /// Yawing moment per normalised rudder, (β, α).
    pub dndr: Table2,
}

/// Inputs of the coefficient build-up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AeroInput {
    /// True airspeed, m/s.
    pub vt_mps: f64,
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// Body rates, rad/s.
    pub p_radps: f64,
    /// Body rates, rad/s.
    pub q_radps: f64,
    /// Body rates, rad/s.
    pub r_radps: f64,
    /// Elevator, rad (positive trailing edge down).
    pub elevator_rad: f64,
    /// Aileron, rad (positive gives a left-wing-down moment).
    pub aileron_rad: f64,
    /// Rudder, rad (positive gives a nose-left moment).
    pub rudder_rad: f64,
    /// Centre of gravity, fraction of the chord, positive aft.
    pub xcg_chord: f64,
}

/// Total body-axis coefficients (damping and c.g. transfer included).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[allow(missing_docs)]
pub struct AeroCoefficients {
    pub cx: f64,
    pub cy: f64,
    pub cz: f64,
    pub cl: f64,
    pub cm: f64,
    pub cn: f64,
}

/// Scales on the aerodynamic build-up: overall, and per coefficient group (a nominal model's
/// error). 1 everywhere is the data as filed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AeroScale {
    /// Every coefficient.
    pub overall: f64,
    /// The force coefficients' non-control parts (CX, CY, CZ).
    pub force: f64,
    /// The moment coefficients' non-control parts (Cl, Cm, Cn).
    pub moment: f64,
    /// The control derivatives: every term that depends on a deflection.
    pub control: f64,
}

impl Default for AeroScale {
    fn default() -> Self {
        AeroScale { overall: 1.0, force: 1.0, moment: 1.0, control: 1.0 }
    }
}

impl AeroScale {
    /// Only an overall scale.
    pub fn overall(k: f64) -> Self {
        AeroScale { overall: k, ..AeroScale::default() }
    }
}

impl AeroData {
    /// Total coefficients at `input`; `span_m`, `chord_m` and `xcg_ref_chord` come
    /// from the geometry. Every coefficient is multiplied by `scale.overall`, and its force,
    /// moment and control-derivative parts by the group scales (all 1 for the true aircraft;
    /// the controller's nominal model may use others). With every group scale at 1 the result
    /// is bit-identical to the unscaled build-up.
    pub fn coefficients(
        &self,
        input: &AeroInput,
        span_m: f64,
        chord_m: f64,
        xcg_ref_chord: f64,
        scale: &AeroScale,
    ) -> AeroCoefficients {
        self.coefficients_with(input, span_m, chord_m, xcg_ref_chord, scale, false)
    }

    /// Whether every table shares its breakpoints with the reference of its query: α with
    /// `cx`'s columns, β with `dlda`'s rows, |β| with `cl`'s rows, the elevator with `cx`'s rows.
    /// Then one bracket per query serves every table.
    pub fn shared_axes(&self) -> bool {
        let d = &self.damping;
        let alpha = self.cx.cols;
        let alpha_1d = [&d.cxq, &d.cyr, &d.cyp, &d.czq, &d.clr, &d.clp, &d.cmq, &d.cnr, &d.cnp, &self.cz0];
        let alpha_2d = [&self.cx, &self.cm, &self.cl, &self.cn, &self.dlda, &self.dldr, &self.dnda, &self.dndr];
        alpha_1d.iter().all(|t| t.axis.identical(&alpha))
            && alpha_2d.iter().all(|t| t.cols.identical(&alpha))
            && [&self.dldr, &self.dnda, &self.dndr].iter().all(|t| t.rows.identical(&self.dlda.rows))
            && self.cn.rows.identical(&self.cl.rows)
            && self.cm.rows.identical(&self.cx.rows)
    }

    /// [`AeroData::coefficients`], bit for bit; `shared` must be [`AeroData::shared_axes`]
    /// (or false, which checks each table's axes).
    pub(crate) fn coefficients_with(
        &self,
        input: &AeroInput,
        span_m: f64,
        chord_m: f64,
        xcg_ref_chord: f64,
        scale: &AeroScale,
        shared: bool,
    ) -> AeroCoefficients {
        debug_assert!(!shared || self.shared_axes());
        let a = input.alpha_rad.to_degrees();
        let b = input.beta_rad.to_degrees();
        let el = input.elevator_rad.to_degrees();
        let dail = input.aileron_rad.to_degrees() / self.aileron_norm_deg;
        let drdr = input.rudder_rad.to_degrees() / self.rudder_norm_deg;
        let d = &self.damping;

        // Each query is bracketed once per distinct axis (the tables of a file usually share
        // their α, β and elevator breakpoints); a table on another axis brackets for itself.
        // The values are bit-identical to evaluating every table on its own.
        let qa = Query::with_shared(&self.cx.cols, a, shared);
        let qb = Query::with_shared(&self.dlda.rows, b, shared);
        let qab = Query::with_shared(&self.cl.rows, b.abs(), shared);
        let qel = Query::with_shared(&self.cx.rows, el, shared);
        let odd = |t: &Table2| {
            let v = t.eval_q(&qab, &qa);
            if b < 0.0 {
                -v
            } else {
                v
            }
        };

        let tvt = 0.5 / input.vt_mps;
        let b2v = span_m * tvt;
        let cq = chord_m * input.q_radps * tvt;
        let dx = xcg_ref_chord - input.xcg_chord;

        // Each coefficient is its full build-up plus (s − 1)·part for a group scale s ≠ 1, so
        // that at s = 1 nothing changes in the last bit.
        let (fs, ms, cs) = (scale.force - 1.0, scale.moment - 1.0, scale.control - 1.0);
        let (dlda, dldr, dnda, dndr) = (
            self.dlda.eval_q(&qb, &qa),
            self.dldr.eval_q(&qb, &qa),
            self.dnda.eval_q(&qb, &qa),
            self.dndr.eval_q(&qb, &qa),
        );
        let cx = self.cx.eval_q(&qel, &qa) + cq * d.cxq.eval_q(&qa);
        let cy_ctrl = self.cy_aileron * dail + self.cy_rudder * drdr;
        let mut cy = self.cy_beta_per_deg * b
            + self.cy_aileron * dail
            + self.cy_rudder * drdr
            + b2v * (d.cyr.eval_q(&qa) * input.r_radps + d.cyp.eval_q(&qa) * input.p_radps);
        let cz_ctrl = self.cz_elevator * (el / self.cz_elevator_norm_deg);
        let mut cz = self.cz0.eval_q(&qa) * (1.0 - (b / self.cz_beta_scale_deg).powi(2))
            + self.cz_elevator * (el / self.cz_elevator_norm_deg)
            + cq * d.czq.eval_q(&qa);
        let cl_ctrl = dlda * dail + dldr * drdr;
        let mut cl = odd(&self.cl)
            + dlda * dail
            + dldr * drdr
            + b2v * (d.clr.eval_q(&qa) * input.r_radps + d.clp.eval_q(&qa) * input.p_radps);
        let cm_table = self.cm.eval_q(&qel, &qa);
        let mut cm_aero = cm_table + cq * d.cmq.eval_q(&qa);
        let cn_ctrl = dnda * dail + dndr * drdr;
        let mut cn_aero = odd(&self.cn)
            + dnda * dail
            + dndr * drdr
            + b2v * (d.cnr.eval_q(&qa) * input.r_radps + d.cnp.eval_q(&qa) * input.p_radps);
        let mut cx = cx;
        if fs != 0.0 || cs != 0.0 || ms != 0.0 {
            let cm_ctrl = cm_table - self.cm.eval(0.0, a);
            cx += fs * cx;
            cy += fs * (cy - cy_ctrl) + cs * cy_ctrl;
            cz += fs * (cz - cz_ctrl) + cs * cz_ctrl;
            cl += ms * (cl - cl_ctrl) + cs * cl_ctrl;
            cm_aero += ms * (cm_aero - cm_ctrl) + cs * cm_ctrl;
            cn_aero += ms * (cn_aero - cn_ctrl) + cs * cn_ctrl;
        }
        // the c.g. offset terms follow the (scaled) forces
        let cm = cm_aero + cz * dx;
        let cn = cn_aero - cy * dx * chord_m / span_m;
        let k = scale.overall;
        AeroCoefficients { cx: k * cx, cy: k * cy, cz: k * cz, cl: k * cl, cm: k * cm, cn: k * cn }
    }
}
