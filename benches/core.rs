//! Criterion benchmarks of the pure-Rust core (no Python involved).
//!
//! `cargo bench` runs them; `cargo test --benches` runs each once as a smoke test.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

use mares_ea_core::antiwindup::{self, AntiWindup, Law};
use mares_ea_core::bottom::{follow, Follow, Profile};
use mares_ea_core::lanes::{Lanes, LANES};
use mares_ea_core::metrics::MetricsAccumulator;
use mares_ea_core::montecarlo::{
    Distribution, Family, GainMode, MaresFamily, Plan, SweepSaturation, Tracking, VehicleFamily,
};
use mares_ea_core::reference::{GridReference, Signal};
use mares_ea_core::sampled::Sampling;
use mares_ea_core::simulate::{simulate, ClosedLoop, RunOptions, Saturation};
use mares_ea_core::spectrum::Eigensolver;
use mares_ea_core::truth::{simulate_truth, Truth};
use mares_ea_core::vehicle::{Model, Vehicle, HULL_PARAMETERS, N_LINEAR_STATES};
use mares_ea_core::{mares, Complex, Designer, ErrorKind, Free, Method, Problem};

fn paper_problem<'a>(
    a: &'a [f64],
    b: &'a [f64],
    lams: &'a [Complex],
    desired: &'a [Complex],
    method: Method,
    free: Free,
) -> Problem<'a> {
    Problem {
        n: 7,
        m: 3,
        a,
        b,
        eigenvalues: lams,
        desired: Some(desired),
        weights: None,
        method,
        free,
        state_names: &[],
    }
}

fn paper_specification() -> (Vec<Complex>, Vec<Complex>) {
    (
        mares::PAPER_EIGENVALUES
            .map(|r| Complex::new(r, 0.0))
            .to_vec(),
        mares::paper_eigenvectors(),
    )
}

fn bench_design(c: &mut Criterion) {
    let (a, b, _, _) = mares::paper_plant();
    let (lams, desired) = paper_specification();
    let mut group = c.benchmark_group("ea_mares_7state");
    for (name, method, free) in [
        ("cls", Method::Cls, Free::MinNorm),
        ("projection", Method::Projection, Free::MinNorm),
        ("cls_robust", Method::Cls, Free::Robust),
    ] {
        let problem = paper_problem(&a, &b, &lams, &desired, method, free);
        let mut designer = Designer::new();
        let mut out = Default::default();
        group.bench_function(name, |bench| {
            bench.iter(|| designer.design_into(black_box(&problem), &mut out).unwrap())
        });
    }
    // What a redesign sweep's sample pays: the gain without the report.
    let problem = paper_problem(&a, &b, &lams, &desired, Method::Cls, Free::MinNorm);
    let mut designer = Designer::new();
    let mut out = Default::default();
    group.bench_function("cls_gain_only", |bench| {
        bench.iter(|| {
            designer
                .design_gain_into(black_box(&problem), &mut out)
                .unwrap()
        })
    });
    group.finish();
}

/// What each sweep sample pays for its spectral metrics: the eigenvalues of the paper's
/// closed loop `A - B K` (7 x 7).
fn bench_spectrum(c: &mut Criterion) {
    let (a, b, _, _) = mares::paper_plant();
    let (lams, desired) = paper_specification();
    let problem = paper_problem(&a, &b, &lams, &desired, Method::Cls, Free::MinNorm);
    let design = Designer::new().design(&problem).unwrap();
    let (n, m) = (7, 3);
    let mut closed = a.clone();
    for j in 0..n {
        for i in 0..n {
            closed[i + j * n] -= (0..m)
                .map(|r| b[i + r * n] * design.k[r + j * m])
                .sum::<f64>();
        }
    }
    let mut solver = Eigensolver::new(n);
    let mut out = vec![Complex::default(); n];
    c.bench_function("spectrum/mares_closed_loop_7", |bench| {
        bench.iter(|| {
            solver
                .eigenvalues(black_box(&closed), &mut out, ErrorKind::Sweep)
                .unwrap()
        })
    });
}

/// The paper's slope scenario (40 s): pitch step to 15 deg at 5 s, depth ramp 5..20 s.
fn slope_signals() -> [Signal; 2] {
    let angle = 15f64.to_radians();
    let pitch = Signal::new(vec![5.0], vec![0.0], vec![angle], 0.0).unwrap();
    let depth_end = -angle.sin() * 15.0;
    let depth = Signal::new(
        vec![5.0, 20.0],
        vec![0.0, depth_end],
        vec![0.0, depth_end],
        0.0,
    )
    .unwrap();
    [pitch, depth]
}

fn slope_references(h: f64) -> GridReference {
    GridReference::sample(&slope_signals(), h, (40.0 / h).round() as usize).0
}

/// The paper's plant states `u, w, q, theta, z` are the vehicle's first five.
const PAPER_STATES: [usize; N_LINEAR_STATES] = [0, 1, 2, 3, 4];

fn bench_simulate(c: &mut Criterion) {
    let refs = slope_references(0.01);
    let mut group = c.benchmark_group("simulate_slope_40s_dt0.01");
    let mut acc = MetricsAccumulator::default();
    let opts = RunOptions {
        x0: &[0.0; 7],
        divergence_limit: 1e10,
    };
    for (name, sat) in [
        ("linear", Saturation::None),
        ("thruster_saturation", thrusters()),
    ] {
        let cl = mares::paper_closed_loop(sat);
        group.bench_function(name, |bench| {
            bench.iter(|| simulate(black_box(&cl), &refs, &opts, None, &mut acc).unwrap())
        });
    }
    // The same controller flown on the nonlinear MARES about its trim at the paper's speed.
    let cl = mares::paper_closed_loop(Saturation::None);
    let vehicle = Vehicle::nominal(Model::Mares);
    let trim = vehicle.trim(Model::Mares.nominal_speed()).unwrap();
    let truth = Truth {
        plant: &vehicle,
        x_trim: &trim.state,
        u_trim: &trim.inputs,
        states: &PAPER_STATES,
    };
    group.bench_function("nonlinear_mares", |bench| {
        bench.iter(|| simulate_truth(black_box(&cl), &truth, &refs, &opts, None, &mut acc).unwrap())
    });
    // The time-stepping kernel of a sweep: 8 loops (the paper's with its gain scaled by
    // 1.00..1.07) one after another, and together in the lanes (`lanes::Backend::detected`);
    // linear, and saturated by the 10 N thrusters (the four-stage step).
    for (name, sat) in [("linear", Saturation::None), ("thrusters", thrusters())] {
        let loops: Vec<ClosedLoop> = (0..LANES)
            .map(|i| {
                let mut cl = mares::paper_closed_loop(sat.clone());
                cl.k.iter_mut().for_each(|v| *v *= 1.0 + 0.01 * i as f64);
                cl
            })
            .collect();
        let loops: Vec<&ClosedLoop> = loops.iter().collect();
        let mut accs = vec![MetricsAccumulator::default(); LANES];
        group.bench_function(format!("{name}_8_loops/alone"), |bench| {
            bench.iter(|| {
                for (cl, acc) in loops.iter().zip(&mut accs) {
                    simulate(black_box(cl), &refs, &opts, None, acc).unwrap();
                }
            })
        });
        let (mut lanes, mut results) = (Lanes::new(), Vec::new());
        group.bench_function(format!("{name}_8_loops/lanes"), |bench| {
            bench.iter(|| lanes.simulate(black_box(&loops), &refs, &opts, &mut accs, &mut results))
        });
    }
    group.finish();
}

/// Samples per sweep: 10,000 under `cargo bench`, a few under `cargo test --benches` (which
/// runs each benchmark once, and a nonlinear sweep of 10,000 would take minutes there).
/// Criterion tells the two apart by the same `--bench` flag.
fn sweep_samples() -> usize {
    if std::env::args().any(|a| a == "--bench") {
        10_000
    } else {
        50
    }
}

/// Uniform `+/- relative` about `v` (a zero coefficient stays zero).
fn spread(v: f64, relative: f64) -> Distribution {
    let (a, b) = ((1.0 - relative) * v, (1.0 + relative) * v);
    Distribution::Uniform {
        low: a.min(b),
        high: a.max(b),
    }
}

/// `+/- relative` on each hydrodynamic coefficient of `model` (added mass, damping, lift and
/// cross terms), the rigid body, restoring, actuator and current parameters at nominal: the
/// default of `Vehicle.uncertainty` in Python.
fn hydrodynamic_spread(model: Model, relative: f64) -> Vec<Distribution> {
    // Everything in the hull vector from the added masses on is hydrodynamic.
    let hydrodynamic =
        &HULL_PARAMETERS[HULL_PARAMETERS.iter().position(|&n| n == "X_udot").unwrap()..];
    model
        .parameter_names()
        .iter()
        .zip(model.nominal())
        .map(|(name, v)| {
            if hydrodynamic.contains(name) {
                spread(v, relative)
            } else {
                Distribution::Fixed(v)
            }
        })
        .collect()
}

/// MARES's four thrusters through the allocation, 10 N each (the paper's estimate).
fn thrusters() -> Saturation {
    let mut p = vec![0.0; 12];
    mares::allocation(0.45, &mut p);
    Saturation::allocation(3, p, vec![-10.0; 4], vec![10.0; 4]).unwrap()
}

/// A fixed-seed sweep of the paper's loop (augmented structure of `cl`) over `family`, slope
/// scenario, dt 0.01 s.
fn slope_sweep(
    cl: &ClosedLoop,
    family: Box<dyn Family>,
    distributions: Vec<Distribution>,
    gain: GainMode,
    saturation: SweepSaturation,
    anti_windup: Option<AntiWindup>,
    sampling: Option<Sampling>,
) -> Plan {
    Plan::new(Plan {
        family,
        distributions,
        seed: 0,
        n_aug: 7,
        a_aug: cl.a.clone(),
        g: cl.g.clone(),
        e: cl.e.clone(),
        p: 2,
        gain,
        scenario: Box::new(
            Tracking::new(
                &slope_signals(),
                vec!["theta".into(), "z".into()],
                0.01,
                4000,
                1e10,
            )
            .unwrap(),
        ),
        saturation,
        sampling,
        anti_windup,
        feedforward: None,
    })
    .unwrap()
}

fn bench_montecarlo(c: &mut Criterion) {
    let cl = mares::paper_closed_loop(Saturation::None);
    let (lams, desired) = paper_specification();
    let samples = sweep_samples();
    let mut group = c.benchmark_group(format!("montecarlo_slope_{samples}_samples"));
    group.sample_size(10);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let linear = || -> (Box<dyn Family>, Vec<Distribution>) {
        (
            Box::new(MaresFamily::default()),
            mares::nominal().iter().map(|&v| spread(v, 0.2)).collect(),
        )
    };
    let nonlinear = || -> (Box<dyn Family>, Vec<Distribution>) {
        // The nominal controller on every vehicle, as monte_carlo's fixed mode flies it.
        let u0 = Model::Mares.nominal_speed();
        let trim = Vehicle::nominal(Model::Mares).trim(u0).unwrap();
        let family = VehicleFamily::new(Model::Mares, u0, Some(trim)).unwrap();
        (Box::new(family), hydrodynamic_spread(Model::Mares, 0.2))
    };
    let redesign = GainMode::Redesign {
        eigenvalues: lams,
        desired: Some(desired),
        weights: None,
        method: Method::Cls,
        free: Free::MinNorm,
    };
    let none = || SweepSaturation::None;
    let limited = || SweepSaturation::Fixed(thrusters());
    let fixed = || GainMode::Fixed(cl.k.clone());
    // Back-calculation with the default gain on the paper's two integrators.
    let back_calculation = AntiWindup {
        law: Law::BackCalculation {
            gain: antiwindup::DEFAULT_GAIN,
        },
        measured: 5,
    };
    // The on-board controller: sampled at 0.1 s.
    let on_board = Sampling {
        period: 0.1,
        delay: 0,
        measured: 5,
    };
    let sweeps = [
        ("fixed", linear(), fixed(), none(), None, None),
        ("redesign", linear(), redesign, none(), None, None),
        ("thrusters_fixed", linear(), fixed(), limited(), None, None),
        (
            "thrusters_back_calculation_fixed",
            linear(),
            fixed(),
            limited(),
            Some(back_calculation.clone()),
            None,
        ),
        (
            "sampled_thrusters_back_calculation_fixed",
            linear(),
            fixed(),
            limited(),
            Some(back_calculation),
            Some(on_board),
        ),
        ("nonlinear_fixed", nonlinear(), fixed(), none(), None, None),
    ];
    let mut threads = vec![1, cores];
    threads.dedup();
    let pools: Vec<_> = threads
        .into_iter()
        .map(|t| {
            (
                t,
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .unwrap(),
            )
        })
        .collect();
    for (name, (family, distributions), gain, saturation, anti_windup, sampling) in sweeps {
        let plan = slope_sweep(
            &cl,
            family,
            distributions,
            gain,
            saturation,
            anti_windup,
            sampling,
        );
        let layout = plan.layout();
        let mut out = vec![0.0; samples * layout.width];
        // A sweep whose samples failed (no trim, no design) or diverged would be fast and
        // wrong: check a few before timing (not the timed output, a filter may skip it).
        let checked = &mut out[..samples.min(50) * layout.width];
        plan.run(0, checked, &pools[0].1);
        assert!(
            checked
                .chunks(layout.width)
                .all(|row| row[layout.design_ok] == 1.0 && row[layout.diverged] == 0.0),
            "{name}: a sample failed or diverged"
        );
        for (threads, pool) in &pools {
            group.bench_function(format!("{name}/{threads}_threads"), |bench| {
                bench.iter(|| plan.run(0, black_box(&mut out), pool))
            });
        }
    }
    group.finish();
}

/// A controllable test plant of `n` states and 3 inputs: a chain of integrators with light
/// damping, every third state driven (deterministic, so runs compare).
fn chain_plant(n: usize) -> (Vec<f64>, Vec<f64>) {
    let m = 3;
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n * m];
    for i in 0..n {
        a[i + i * n] = -0.1 * (i as f64 + 1.0);
        if i + 1 < n {
            a[i + (i + 1) * n] = 1.0;
        }
    }
    for j in 0..m {
        b[(n - 1 - j * (n / m)) + j * n] = 1.0;
    }
    (a, b)
}

fn bench_scaling(c: &mut Criterion) {
    let mut group = c.benchmark_group("scaling_with_n");
    for n in [5, 7, 10] {
        let (a, b) = chain_plant(n);
        let lams: Vec<Complex> = (0..n)
            .map(|i| Complex::new(-1.0 - 0.5 * i as f64, 0.0))
            .collect();
        let problem = Problem {
            n,
            m: 3,
            a: &a,
            b: &b,
            eigenvalues: &lams,
            desired: None,
            weights: None,
            method: Method::Cls,
            free: Free::MinNorm,
            state_names: &[],
        };
        let mut designer = Designer::new();
        let mut out = Default::default();
        group.bench_function(format!("ea_cls/n{n}"), |bench| {
            bench.iter(|| designer.design_into(black_box(&problem), &mut out).unwrap())
        });
        let design = Designer::new().design(&problem).unwrap();
        let mut e = vec![0.0; n];
        e[0] = 1.0;
        let mut g = vec![0.0; n];
        g[n - 1] = 1.0;
        let cl = ClosedLoop {
            n,
            m: 3,
            p: 1,
            a: a.clone(),
            b: b.clone(),
            g,
            e,
            k: design.k,
            saturation: Saturation::None,
            lag: None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        };
        let step = Signal::new(vec![1.0], vec![0.0], vec![1.0], 0.0).unwrap();
        let refs = GridReference::sample(&[step], 0.01, 4000).0;
        let mut acc = MetricsAccumulator::default();
        let x0 = vec![0.0; n];
        let opts = RunOptions {
            x0: &x0,
            divergence_limit: 1e10,
        };
        group.bench_function(format!("simulate_40s/n{n}"), |bench| {
            bench.iter(|| simulate(black_box(&cl), &refs, &opts, None, &mut acc).unwrap())
        });
    }
    group.finish();
}

/// One 200 s bottom-following run (dt = 0.01 s, 10 Hz altimeter and guidance).
fn bench_follow(c: &mut Criterion) {
    let cl = mares::paper_closed_loop(Saturation::None);
    let mut group = c.benchmark_group("follow_200s");
    let slope = Follow::mares(
        Profile::Slope {
            depth: 30.0,
            angle: 15f64.to_radians(),
            start: 10.0,
        },
        200.0,
    );
    let mut rough = Follow::mares(
        Profile::Random {
            depth: 30.0,
            rms: 0.5,
            wavelength_min: 5.0,
            wavelength_max: 50.0,
            seed: 1.into(),
        },
        200.0,
    );
    rough.altimeter.tilts = vec![0.0, 30f64.to_radians()];
    rough.altimeter.outlier = 0.05;
    for (name, spec) in [("slope15", slope), ("random_2beams_outliers", rough)] {
        group.bench_function(name, |bench| {
            bench.iter(|| follow(black_box(&cl), black_box(&spec), None).unwrap())
        });
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_design,
    bench_spectrum,
    bench_simulate,
    bench_montecarlo,
    bench_follow,
    bench_scaling
);
criterion_main!(benches);
