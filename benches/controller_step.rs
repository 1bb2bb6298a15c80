//! One aircraft-controller step (nominal model included) at a representative state.
use std::hint::black_box;

use cfbs::control::aircraft::{AircraftController, AircraftSettings, Measurement, Setpoint, TrimPoint};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use sim_bridge::airframe::Airframe;

fn bench(c: &mut Criterion) {
    let airframe = Airframe::f16();
    for (name, settings) in [("default", AircraftSettings::default()), ("paper", AircraftSettings::paper())] {
        let mut ctl = AircraftController::new(settings, &airframe, TrimPoint::default()).expect("controller");
        let mut m = Measurement {
            vt_mps: 238.9,
            alpha_rad: 0.01,
            beta_rad: 0.002,
            phi_rad: 0.1,
            theta_rad: 0.02,
            omega_b_radps: Vector3::new(0.01, 0.02, -0.003),
            alt_m: 3048.0,
        };
        let sp = Setpoint { alpha_rad: 0.05, beta_rad: 0.0, mu_rad: 0.3, airspeed_mps: 238.9 };
        ctl.update(&m, &sp, 0.005);
        let mut k = 0u32;
        c.bench_function(&format!("controller_step/{name}"), |b| {
            b.iter(|| {
                // vary the state a little so nothing is constant-folded
                k = k.wrapping_add(1);
                m.alpha_rad = 0.01 + 1e-6 * f64::from(k % 100);
                black_box(ctl.update(black_box(&m), black_box(&sp), 0.005))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
