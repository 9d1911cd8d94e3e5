//! Where an NMPC solve spends its time at city scale: the PI-GRU of a synthetic district
//! (`src/bench_models.rs`, `city_pi_gru`) on the synthetic scenario of the benches, N = 72,
//! N_b = 6; a cold solve and the warm solve of the next step, each with its SQP iterations, QP statistics and
//! the time of every phase. A developer tool (`docs/nmpc.md`); the optional second argument
//! is a number of load clusters (0: none), the optional third `structured` for the structured
//! QP method (`qp_solver = "structured"`):
//!
//! ```text
//! cargo run --release -p nmpc --example scale_profile -- 150
//! cargo run --release -p nmpc --example scale_profile -- 1000 50
//! cargo run --release -p nmpc --example scale_profile -- 1000 50 structured
//! ```

#![allow(clippy::print_stdout)]

use nmpc::test_support::BenchSetup;
use nmpc::{QpMethod, SqpSettings};

#[path = "../src/bench_models.rs"]
#[allow(dead_code)]
mod bench_models;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n_loads = args.first().and_then(|a| a.parse().ok()).unwrap_or(150);
    let clusters = args.get(1).and_then(|a| a.parse::<usize>().ok()).filter(|&k| k > 0);
    let method = match args.get(2).map(String::as_str) {
        Some("structured") => QpMethod::Structured,
        _ => QpMethod::Clarabel,
    };
    let model = bench_models::city_pi_gru(n_loads, clusters);
    let dims = rnn_core::SequenceModel::dims(&model);
    println!(
        "{n_loads} loads, clusters {clusters:?}: n_x {}, n_u {}, n_y {}",
        dims.n_x, dims.n_u, dims.n_y
    );
    let mut setup = BenchSetup::with_loads(model, 72, n_loads);
    let sqp = SqpSettings { qp_solver: method, ..SqpSettings::default() };
    setup.controller.set_sqp_settings(sqp).expect("valid settings");
    let cold = setup.solve_cold();
    let x1 = setup.next_state(cold.applied_t0s_c);
    let warm = setup.solve_warm(&x1, cold.applied_t0s_c);
    for (name, report) in [("cold", &cold), ("warm", &warm)] {
        let t = &report.timings;
        let q = &report.qp;
        println!(
            "{name}: {:?}, {:.3} s, {} SQP iterations, {} QPs; simulation {:.3} s, jacobians \
             {:.3} s, condensing {:.3} s, qp {:.3} s ({:?}); clarabel {} solves, structured \
             {} ({} fallbacks), {} IP iterations, mean working set {:.0} soft rows, {} builds",
            report.status,
            report.solve_time_s,
            report.iterations,
            report.qp_solves,
            t.simulation_s,
            t.jacobians_s,
            t.condensing_s,
            t.qp_s,
            method,
            q.clarabel_solves,
            q.structured_solves,
            q.structured_fallbacks,
            q.interior_point_iterations,
            q.mean_soft_rows(),
            q.solver_builds,
        );
    }
}
