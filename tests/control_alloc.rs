//! The controller core allocates nothing per step: a counting global allocator observes
//! 10 000 steps of the aircraft-sized configuration (2 blocks, N = 3, L = 8), with every
//! feature on (command-filter limits, saturation compensation, angle wrap, adaptation),
//! plus the prefilter.

// A `GlobalAlloc` implementation needs `unsafe impl`; the workspace denies `unsafe_code`,
// so it is allowed in this test file only. The impl just forwards to `System`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use cfbs::control::{
    AdaptationConfig, BlockConfig, BlockModel, Cfbs, CfbsConfig, CfbsInput, CommandFilterConfig, Prefilter,
    PrefilterKind, Rbf, UpdateLaw,
};
use nalgebra::{Matrix3, Vector3};

struct Counting;

thread_local! {
    // only the measuring thread counts (tests run in parallel on other threads)
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
    }
}

/// Allocations made by `f` on this thread.
fn count(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get) - before
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

type V3 = Vector3<f64>;

/// A toy 2-block, 3-channel strict-feedback plant (aircraft-shaped, not an aircraft).
fn model(x: &[V3; 2]) -> BlockModel<2, 3> {
    let g1 = Matrix3::new(1.0 + 0.2 * x[0][0].cos(), 0.1, 0.0, 0.0, 1.0, 0.1 * x[0][1].sin(), 0.05, 0.0, 1.2);
    let g2 = Matrix3::from_diagonal(&V3::new(3.0, 2.0 + 0.5 * x[0][0].sin(), 1.5));
    let f1 = V3::new(-0.5 * x[0][0], 0.2 * x[0][2].sin(), -0.1 * x[0][1]);
    let f2 = V3::new(-x[1][0], -0.5 * x[1][1] + 0.3 * x[0][0].cos(), -0.4 * x[1][2]);
    let inv = |g: Matrix3<f64>| g.try_inverse().unwrap_or_else(Matrix3::identity);
    BlockModel { f: [f1, f2], g: [g1, g2], g_inv: [inv(g1), inv(g2)] }
}

fn deriv(x: &[V3; 2], u: &V3) -> [V3; 2] {
    let m = model(x);
    // an unmodelled part for the networks to chew on
    let d = [V3::new(0.1, -0.05, 0.02), V3::new(0.2 * x[1][1].sin(), 0.1, -0.1)];
    [m.f[0] + m.g[0] * x[1] + d[0], m.f[1] + m.g[1] * u + d[1]]
}

#[test]
fn ten_thousand_steps_allocate_nothing() {
    let rbf = Rbf::<3, 8>::paper_diagonal(-0.5, 0.5).expect("valid RBF");
    let block = |k: f64| BlockConfig {
        k: V3::repeat(k),
        rbf,
        adaptation: AdaptationConfig { gain: nalgebra::SVector::repeat(0.5), sigma: 0.01, w_max: 10.0 },
        filter: CommandFilterConfig {
            omega: 40.0,
            zeta: 0.7,
            mag_limit: V3::repeat(2.0),
            rate_limit: V3::repeat(20.0),
            feedforward_lowpass: V3::new(0.0, 30.0, 0.0),
        },
    };
    let cfg = CfbsConfig {
        blocks: [block(3.0), block(8.0)],
        update_law: UpdateLaw::Compensated,
        wrap_mask: [false, false, true],
        saturation_compensation: true,
    };
    let mut ctrl = Cfbs::new(cfg).expect("valid controller");
    let mut pre = Prefilter::new(PrefilterKind::SecondOrder, V3::repeat(0.3)).expect("valid");
    let dt = 0.005;
    let mut x = [V3::new(0.05, 0.0, 0.0), V3::zeros()];
    let mut u_applied = V3::zeros();
    let mut faults = 0usize;

    let mut run = |steps: usize, k0: usize| {
        for k in k0..k0 + steps {
            let t = k as f64 * dt;
            let r = V3::new(0.1 * (0.5 * t).sin(), 0.0, 0.3 * (0.2 * t).sin());
            let (yc, yc_dot) = pre.step(&r, dt);
            let input = CfbsInput { x, yc, yc_dot, nn_input: [x[0] - yc, x[1]], u_applied };
            match ctrl.step(dt, &model(&x), &input) {
                Ok(u) => u_applied = u.map(|v| v.clamp(-0.4, 0.4)),
                Err(_) => faults += 1,
            }
            let status = ctrl.status();
            std::hint::black_box(status);
            // plant: RK4, 5 sub-steps
            let h = dt / 5.0;
            for _ in 0..5 {
                let add = |a: &[V3; 2], b: &[V3; 2], s: f64| [a[0] + b[0] * s, a[1] + b[1] * s];
                let k1 = deriv(&x, &u_applied);
                let k2 = deriv(&add(&x, &k1, 0.5 * h), &u_applied);
                let k3 = deriv(&add(&x, &k2, 0.5 * h), &u_applied);
                let k4 = deriv(&add(&x, &k3, h), &u_applied);
                for i in 0..2 {
                    x[i] += (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * (h / 6.0);
                }
            }
        }
    };

    run(100, 0); // warm up
    let n = count(|| run(10_000, 100));
    assert_eq!(n, 0, "{n} allocations in 10 000 steps");
    assert_eq!(faults, 0, "the closed loop should stay finite");
    // the counter itself works
    assert!(
        count(|| drop(std::hint::black_box(Vec::<u8>::with_capacity(16)))) > 0,
        "the counting allocator saw nothing"
    );
    assert!(ctrl.status().w_norm[0] > 0.0, "adaptation was exercised");
    assert!(x[0].iter().all(|v| v.is_finite() && v.abs() < 1.0), "plant stayed bounded: {:?}", x[0]);
}

/// The aircraft controller (nominal F-16 model, prefilter, airspeed hold included)
/// allocates nothing per step either.
#[test]
fn aircraft_controller_steps_allocate_nothing() {
    use cfbs::control::aircraft::{AircraftController, AircraftSettings, Measurement, Setpoint, TrimPoint};
    let airframe = sim_bridge::airframe::Airframe::f16();
    for settings in [AircraftSettings::default(), AircraftSettings::paper()] {
        let mut ctl = AircraftController::new(settings, &airframe, TrimPoint::default()).expect("controller");
        let mut m = Measurement {
            vt_mps: 238.9,
            alpha_rad: 0.01,
            beta_rad: 0.0,
            phi_rad: 0.0,
            theta_rad: 0.01,
            omega_b_radps: Vector3::zeros(),
            alt_m: 3048.0,
        };
        let sp = Setpoint { alpha_rad: 0.05, beta_rad: 0.0, mu_rad: 0.3, airspeed_mps: 240.0 };
        ctl.update(&m, &sp, 0.005);
        let n = count(|| {
            for k in 0..10_000 {
                m.alpha_rad = 0.01 + 0.01 * (f64::from(k) * 0.01).sin();
                m.phi_rad = 0.2 * (f64::from(k) * 0.003).sin();
                std::hint::black_box(ctl.update(&m, &sp, 0.005));
            }
        });
        assert_eq!(n, 0, "{n} allocations in 10 000 aircraft-controller steps");
        assert!(ctl.status().core.w_norm[0] > 0.0, "adaptation was exercised");
    }
}
