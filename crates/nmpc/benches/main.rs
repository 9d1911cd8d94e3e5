//! Criterion benches of the NMPC: one solve cold and warm for the PI-GRU30, GRU54 and GRU90
//! structures (pi-rnn's AROMA PI-GRU and rnn-core's stacked GRU, freshly initialised, on the
//! synthetic price and demands of `test_support::SyntheticScenario`, N = 72, N_b = 6), and one SQP iteration split into
//! simulation, Jacobians, condensing and QP.
//!
//! Compare with `python crates/nmpc/examples/casadi_ipopt_nmpc.py --arch pigru --sizes 3,3,3,4,8,9`
//! and `--arch gru --sizes 9,9,9,9,9,9` (CasADi + Ipopt on the same structure and data; the
//! weights differ: the script draws its own). The models come from `src/bench_models.rs`
//! (shared with the unit tests); the bodies are `nmpc::test_support::BenchSetup` methods, also
//! run by a unit test at N = 12.

use criterion::measurement::WallTime;
use criterion::{BatchSize, BenchmarkGroup, Criterion, criterion_group, criterion_main};
use nmpc::test_support::BenchSetup;
use nmpc::{QpMethod, SqpSettings};
use rnn_core::SequenceModel;

#[path = "../src/bench_models.rs"]
mod bench_models;
use bench_models::BenchModel;

const HORIZON: usize = 72;
const MODELS: [(&str, BenchModel); 3] =
    [("pigru30", BenchModel::PiGru30), ("gru54", BenchModel::Gru54), ("gru90", BenchModel::Gru90)];

fn solve(c: &mut Criterion) {
    let mut group = c.benchmark_group("solve");
    group.sample_size(10);
    for (name, which) in MODELS {
        let mut setup = BenchSetup::new(which.build(), HORIZON);
        group.bench_function(format!("{name}/cold"), |b| b.iter(|| setup.solve_cold()));
        group.bench_function(format!("{name}/warm"), |b| {
            b.iter_batched(
                || {
                    let mut s = BenchSetup::new(which.build(), HORIZON);
                    let rep = s.solve_cold();
                    let x1 = s.next_state(rep.applied_t0s_c);
                    (s, x1, rep.applied_t0s_c)
                },
                |(mut s, x1, applied)| s.solve_warm(&x1, applied),
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

/// The phases of one SQP iteration of `setup` (prepared with `prepare_phases`) as
/// `{name}/simulation`, `/jacobians`, `/condensing` and `/qp`.
fn bench_phases<M: SequenceModel>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    setup: &mut BenchSetup<M>,
) {
    group.bench_function(format!("{name}/simulation"), |b| b.iter(|| setup.phase_simulation()));
    group.bench_function(format!("{name}/jacobians"), |b| b.iter(|| setup.phase_jacobians()));
    group.bench_function(format!("{name}/condensing"), |b| b.iter(|| setup.phase_condensing()));
    group.bench_function(format!("{name}/qp"), |b| b.iter(|| setup.phase_qp()));
}

fn sqp_iteration(c: &mut Criterion) {
    let mut group = c.benchmark_group("sqp_iteration");
    for (name, which) in MODELS {
        let mut setup = BenchSetup::new(which.build(), HORIZON);
        setup.solve_cold();
        setup.prepare_phases();
        bench_phases(&mut group, name, &mut setup);
    }
    group.finish();
}

/// City scale: the PI-GRU of a synthetic district of 150 loads (450 states, one sub-network
/// per load) and of 1000 loads in 50 load clusters (452 states), soft T_s bounds on every
/// load: one cold solve and the phases of one SQP iteration, and that iteration's QP solved
/// by the structured method (`{name}/qp_structured`, `qp_solver = "structured"`).
fn scale(c: &mut Criterion) {
    let mut group = c.benchmark_group("scale");
    group.sample_size(10);
    for (n_loads, clusters, name) in [(150, None, "pigru150"), (1000, Some(50), "pigru1000_k50")] {
        let model = bench_models::city_pi_gru(n_loads, clusters);
        let mut setup = BenchSetup::with_loads(model, HORIZON, n_loads);
        group.bench_function(format!("{name}/cold"), |b| b.iter(|| setup.solve_cold()));
        setup.solve_cold();
        setup.prepare_phases();
        bench_phases(&mut group, name, &mut setup);
        let structured = SqpSettings { qp_solver: QpMethod::Structured, ..SqpSettings::default() };
        setup.controller.set_sqp_settings(structured).expect("valid settings");
        group.bench_function(format!("{name}/qp_structured"), |b| b.iter(|| setup.phase_qp()));
    }
    group.finish();
}

criterion_group!(benches, solve, sqp_iteration, scale);
criterion_main!(benches);
