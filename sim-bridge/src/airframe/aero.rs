//! Aerodynamic coefficient build-up (the book's CX, CY, CZ, CL, CM, CN, DLDA, DLDR,
//! DNDA, DNDR and DAMP functions, assembled as in its subroutine F).

use super::table::{Bracket, Query, Table1, Table2};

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

/// The aerodynamic tables of an [`AeroData`] whose axes are shared
/// ([`AeroData::shared_axes`]), interleaved so that one bracket per query reads every table
/// of a group from adjacent memory. Each lane is interpolated exactly as its table would be:
/// the values are bit-identical to [`AeroData::coefficients`]. Built once (by the simulator,
/// whose airframe cannot change).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PackedAero {
    alpha: super::table::Axis,
    beta: super::table::Axis,
    abs_beta: super::table::Axis,
    el: super::table::Axis,
    /// Per α breakpoint: cxq, cyr, cyp, czq, clr, clp, cmq, cnr, cnp, cz0.
    a1: Vec<[f64; 10]>,
    /// Per (β, α), row-major: dlda, dldr, dnda, dndr.
    ba: Vec<[f64; 4]>,
    /// Per (|β|, α): cl, cn.
    aba: Vec<[f64; 2]>,
    /// Per (elevator, α): cx, cm.
    ea: Vec<[f64; 2]>,
}

impl PackedAero {
    /// The packed tables, when every table shares its query's axis.
    pub(crate) fn new(a: &AeroData) -> Option<Self> {
        if !a.shared_axes() {
            return None;
        }
        let d = &a.damping;
        let one = [&d.cxq, &d.cyr, &d.cyp, &d.czq, &d.clr, &d.clp, &d.cmq, &d.cnr, &d.cnp, &a.cz0];
        let a1 = (0..a.cx.cols.len).map(|i| std::array::from_fn(|j| one[j].values[i])).collect();
        fn pack<const N: usize>(t: [&Table2; N]) -> Vec<[f64; N]> {
            (0..t[0].values.len()).map(|i| std::array::from_fn(|j| t[j].values[i])).collect()
        }
        let packed = PackedAero {
            alpha: a.cx.cols,
            beta: a.dlda.rows,
            abs_beta: a.cl.rows,
            el: a.cx.rows,
            a1,
            ba: pack([&a.dlda, &a.dldr, &a.dnda, &a.dndr]),
            aba: pack([&a.cl, &a.cn]),
            ea: pack([&a.cx, &a.cm]),
        };
        let complete = [&a.dlda, &a.dldr, &a.dnda, &a.dndr, &a.cl, &a.cn, &a.cx, &a.cm]
            .iter()
            .all(|t| t.values.len() == t.rows.len * t.cols.len)
            && one.iter().all(|t| t.values.len() == t.axis.len);
        complete.then_some(packed)
    }

    #[inline(always)]
    fn lerp1<const N: usize>(v: &[[f64; N]], b: &Bracket) -> [f64; N] {
        let (t, l) = (&v[b.k], &v[b.l]);
        std::array::from_fn(|i| t[i] + b.w * (l[i] - t[i]))
    }

    /// Table2::eval_at, lane by lane.
    #[inline(always)]
    fn lerp2<const N: usize>(v: &[[f64; N]], ncols: usize, r: &Bracket, c: &Bracket) -> [f64; N] {
        let (t, u) = (&v[r.k * ncols + c.k], &v[r.k * ncols + c.l]);
        let (tl, ul) = (&v[r.l * ncols + c.k], &v[r.l * ncols + c.l]);
        std::array::from_fn(|i| {
            let vv = t[i] + r.w * (tl[i] - t[i]);
            let ww = u[i] + r.w * (ul[i] - u[i]);
            vv + (ww - vv) * c.w
        })
    }
}

/// The build-up at some deflections and at zero deflection, with the control-derivative
/// tables the strict-feedback form needs ([`AeroData::coefficients_split_with`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ControlSplit {
    /// The coefficients at the deflections.
    pub(crate) at_u: AeroCoefficients,
    /// The coefficients at zero deflection.
    pub(crate) at_zero: AeroCoefficients,
    /// Rolling moment per normalised aileron at (β, α).
    pub(crate) dlda: f64,
    /// Rolling moment per normalised rudder at (β, α).
    pub(crate) dldr: f64,
    /// Yawing moment per normalised aileron at (β, α).
    pub(crate) dnda: f64,
    /// Yawing moment per normalised rudder at (β, α).
    pub(crate) dndr: f64,
    /// The CM table at (elevator, α).
    pub(crate) cm_el: f64,
    /// The CM table at (0, α).
    pub(crate) cm_zero_el: f64,
}

/// The table values one build-up reads.
#[derive(Clone, Copy)]
struct TableValues {
    a1: [f64; 10],
    /// dlda, dldr, dnda, dndr.
    ba: [f64; 4],
    /// cl, cn at |β| (before the odd sign).
    aba: [f64; 2],
    /// cx, cm.
    ea: [f64; 2],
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
        self.coefficients_with(input, span_m, chord_m, xcg_ref_chord, scale, None)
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

    /// [`AeroData::coefficients`], bit for bit; `packed` must be `PackedAero::new(self)` (or
    /// `None`, which reads and checks each table).
    pub(crate) fn coefficients_with(
        &self,
        input: &AeroInput,
        span_m: f64,
        chord_m: f64,
        xcg_ref_chord: f64,
        scale: &AeroScale,
        packed: Option<&PackedAero>,
    ) -> AeroCoefficients {
        let t = self.table_values(input, packed);
        self.build_up(&t, input, span_m, chord_m, xcg_ref_chord, scale)
    }

    /// The build-up at `input` and at `input` with every deflection zero, from one set of
    /// table look-ups (bit for bit the two [`AeroData::coefficients_with`] calls), and the
    /// control-derivative tables at (β, α) with CM at the elevator and at zero elevator.
    pub(crate) fn coefficients_split_with(
        &self,
        input: &AeroInput,
        span_m: f64,
        chord_m: f64,
        xcg_ref_chord: f64,
        scale: &AeroScale,
        packed: Option<&PackedAero>,
    ) -> ControlSplit {
        let t = self.table_values(input, packed);
        let ea0 = self.elevator_tables(input.alpha_rad.to_degrees(), 0.0, packed);
        let at_u = self.build_up(&t, input, span_m, chord_m, xcg_ref_chord, scale);
        let zero = AeroInput { elevator_rad: 0.0, aileron_rad: 0.0, rudder_rad: 0.0, ..*input };
        let t0 = TableValues { ea: ea0, ..t };
        let at_zero = self.build_up(&t0, &zero, span_m, chord_m, xcg_ref_chord, scale);
        let [dlda, dldr, dnda, dndr] = t.ba;
        ControlSplit { at_u, at_zero, dlda, dldr, dnda, dndr, cm_el: t.ea[1], cm_zero_el: ea0[1] }
    }

    /// The tables at `input`. Inlined, so that the simulator's single build-up compiles as one.
    #[inline(always)]
    fn table_values(&self, input: &AeroInput, packed: Option<&PackedAero>) -> TableValues {
        let a = input.alpha_rad.to_degrees();
        let b = input.beta_rad.to_degrees();
        let el = input.elevator_rad.to_degrees();
        let d = &self.damping;
        match packed {
            Some(p) => {
                let (ba, bb) = (p.alpha.bracket(a), p.beta.bracket(b));
                let (bab, be) = (p.abs_beta.bracket(b.abs()), p.el.bracket(el));
                let na = p.alpha.len;
                TableValues {
                    a1: PackedAero::lerp1(&p.a1, &ba),
                    ba: PackedAero::lerp2(&p.ba, na, &bb, &ba),
                    aba: PackedAero::lerp2(&p.aba, na, &bab, &ba),
                    ea: PackedAero::lerp2(&p.ea, na, &be, &ba),
                }
            }
            None => {
                // Each query is bracketed once per distinct axis (the tables of a file usually
                // share their α, β and elevator breakpoints); a table on another axis
                // brackets for itself. Bit-identical to evaluating every table on its own.
                let qa = Query::new(&self.cx.cols, a);
                let qb = Query::new(&self.dlda.rows, b);
                let qab = Query::new(&self.cl.rows, b.abs());
                let qel = Query::new(&self.cx.rows, el);
                let one = [&d.cxq, &d.cyr, &d.cyp, &d.czq, &d.clr, &d.clp, &d.cmq, &d.cnr, &d.cnp, &self.cz0];
                TableValues {
                    a1: std::array::from_fn(|i| one[i].eval_q(&qa)),
                    ba: [&self.dlda, &self.dldr, &self.dnda, &self.dndr].map(|t| t.eval_q(&qb, &qa)),
                    aba: [&self.cl, &self.cn].map(|t| t.eval_q(&qab, &qa)),
                    ea: [&self.cx, &self.cm].map(|t| t.eval_q(&qel, &qa)),
                }
            }
        }
    }

    /// The tables over (elevator, α), cx and cm, at `el_deg` and `alpha_deg`.
    fn elevator_tables(&self, alpha_deg: f64, el_deg: f64, packed: Option<&PackedAero>) -> [f64; 2] {
        match packed {
            Some(p) => PackedAero::lerp2(&p.ea, p.alpha.len, &p.el.bracket(el_deg), &p.alpha.bracket(alpha_deg)),
            None => {
                let (qa, qel) = (Query::new(&self.cx.cols, alpha_deg), Query::new(&self.cx.rows, el_deg));
                [&self.cx, &self.cm].map(|t| t.eval_q(&qel, &qa))
            }
        }
    }

    /// The coefficient arithmetic on the tables `t` read at `input`.
    #[inline(always)]
    fn build_up(
        &self,
        t: &TableValues,
        input: &AeroInput,
        span_m: f64,
        chord_m: f64,
        xcg_ref_chord: f64,
        scale: &AeroScale,
    ) -> AeroCoefficients {
        let a = input.alpha_rad.to_degrees();
        let b = input.beta_rad.to_degrees();
        let el = input.elevator_rad.to_degrees();
        let dail = input.aileron_rad.to_degrees() / self.aileron_norm_deg;
        let drdr = input.rudder_rad.to_degrees() / self.rudder_norm_deg;
        let [cxq, cyr, cyp, czq, clr, clp, cmq, cnr, cnp, cz0] = t.a1;
        let [dlda, dldr, dnda, dndr] = t.ba;
        let odd = |v: f64| if b < 0.0 { -v } else { v };
        let (cl_table, cn_table) = (odd(t.aba[0]), odd(t.aba[1]));
        let [cx_table, cm_table] = t.ea;

        let tvt = 0.5 / input.vt_mps;
        let b2v = span_m * tvt;
        let cq = chord_m * input.q_radps * tvt;
        let dx = xcg_ref_chord - input.xcg_chord;

        // Each coefficient is its full build-up plus (s − 1)·part for a group scale s ≠ 1, so
        // that at s = 1 nothing changes in the last bit.
        let (fs, ms, cs) = (scale.force - 1.0, scale.moment - 1.0, scale.control - 1.0);
        let cx = cx_table + cq * cxq;
        let cy_ctrl = self.cy_aileron * dail + self.cy_rudder * drdr;
        let mut cy = self.cy_beta_per_deg * b
            + self.cy_aileron * dail
            + self.cy_rudder * drdr
            + b2v * (cyr * input.r_radps + cyp * input.p_radps);
        let cz_ctrl = self.cz_elevator * (el / self.cz_elevator_norm_deg);
        let mut cz = cz0 * (1.0 - (b / self.cz_beta_scale_deg).powi(2))
            + self.cz_elevator * (el / self.cz_elevator_norm_deg)
            + cq * czq;
        let cl_ctrl = dlda * dail + dldr * drdr;
        let mut cl = cl_table + dlda * dail + dldr * drdr + b2v * (clr * input.r_radps + clp * input.p_radps);
        let mut cm_aero = cm_table + cq * cmq;
        let cn_ctrl = dnda * dail + dndr * drdr;
        let mut cn_aero = cn_table + dnda * dail + dndr * drdr + b2v * (cnr * input.r_radps + cnp * input.p_radps);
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
