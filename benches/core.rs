//! Criterion benchmarks of the pure-Rust core (no Python involved).
//!
//! `cargo bench` runs them; `cargo test --benches` runs each once as a smoke test.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

use mares_ea_core::{mares, Complex, Designer, Method, Problem};

/// The paper's 7-state tracking plant, column-major.
fn paper_plant() -> (Vec<f64>, Vec<f64>) {
    let (n, np) = (7, mares::N_STATES);
    let mut a5 = [0.0; 25];
    let mut b5 = [0.0; 15];
    mares::diving_model(&mares::nominal(), &mut a5, &mut b5);
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n * mares::N_INPUTS];
    for j in 0..np {
        for i in 0..np {
            a[i + j * n] = a5[i + j * np];
        }
    }
    for j in 0..mares::N_INPUTS {
        for i in 0..np {
            b[i + j * n] = b5[i + j * np];
        }
    }
    a[5 + 3 * n] = -1.0; // xi_theta' = r_theta - theta
    a[6 + 4 * n] = -1.0; // xi_z' = r_z - z
    (a, b)
}

fn paper_specification() -> (Vec<Complex>, Vec<Complex>) {
    let lams = [-2.0, -5.0, -3.0, -2.5, -3.5, -1.5, -1.7]
        .map(|r| Complex::new(r, 0.0))
        .to_vec();
    let x = f64::NAN;
    let table3 = [
        [x, 1.0, 0.0, x, 1.0, 0.0, 0.0],
        [x, x, x, 0.0, x, x, x],
        [x, x, x, x, x, x, x],
        [0.0, x, x, 1.0, x, 0.0, x],
        [x, 0.0, x, x, x, x, 0.0],
        [1.0, x, 1.0, x, x, 1.0, x],
        [x, 1.0, 1.0, x, x, 0.0, 1.0],
    ];
    let mut desired = vec![Complex::default(); 49];
    for i in 0..7 {
        for j in 0..7 {
            desired[i + j * 7] = Complex::new(table3[i][j], 0.0);
        }
    }
    (lams, desired)
}

fn bench_design(c: &mut Criterion) {
    let (a, b) = paper_plant();
    let (lams, desired) = paper_specification();
    let mut group = c.benchmark_group("ea_mares_7state");
    for (name, method) in [("cls", Method::Cls), ("projection", Method::Projection)] {
        let problem = Problem {
            n: 7,
            m: 3,
            a: &a,
            b: &b,
            eigenvalues: &lams,
            desired: Some(&desired),
            weights: None,
            method,
            state_names: &[],
        };
        let mut designer = Designer::new();
        let mut out = Default::default();
        group.bench_function(name, |bench| {
            bench.iter(|| designer.design_into(black_box(&problem), &mut out).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_design);
criterion_main!(benches);
