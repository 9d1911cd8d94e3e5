//! Where an NMPC solve spends its time at city scale: the PI-GRU of a synthetic district
//! (`src/bench_models.rs`, `city_pi_gru`) on the synthetic scenario of the benches, N = 72,
//! N_b = 6; a cold solve and the warm solve of the next step, each with its SQP iterations, QP statistics and
//! the time of every phase. A developer tool (`docs/nmpc.md`); the optional second argument
//! is a number of load clusters:
//!
//! ```text
//! cargo run --release -p nmpc --example scale_profile -- 150
//! cargo run --release -p nmpc --example scale_profile -- 1000 50
//! ```

#![allow(clippy::print_stdout)]

use nmpc::test_support::BenchSetup;

#[path = "../src/bench_models.rs"]
#[allow(dead_code)]
mod bench_models;

fn main() {
    let mut args = std::env::args().skip(1).map(|a| a.parse::<usize>().ok());
    let n_loads = args.next().flatten().unwrap_or(150);
    let clusters = args.next().flatten();
    let model = bench_models::city_pi_gru(n_loads, clusters);
    let dims = rnn_core::SequenceModel::dims(&model);
    println!(
        "{n_loads} loads, clusters {clusters:?}: n_x {}, n_u {}, n_y {}",
        dims.n_x, dims.n_u, dims.n_y
    );
    let mut setup = BenchSetup::with_loads(model, 72, n_loads);
    let cold = setup.solve_cold();
    let x1 = setup.next_state(cold.applied_t0s_c);
    let warm = setup.solve_warm(&x1, cold.applied_t0s_c);
    for (name, report) in [("cold", &cold), ("warm", &warm)] {
        let t = &report.timings;
        let q = &report.qp;
        println!(
            "{name}: {:?}, {:.3} s, {} SQP iterations, {} QPs; simulation {:.3} s, jacobians \
             {:.3} s, condensing {:.3} s, qp {:.3} s; clarabel {} solves, {} IP iterations, \
             mean working set {:.0} soft rows, {} builds",
            report.status,
            report.solve_time_s,
            report.iterations,
            report.qp_solves,
            t.simulation_s,
            t.jacobians_s,
            t.condensing_s,
            t.qp_s,
            q.clarabel_solves,
            q.interior_point_iterations,
            q.soft_rows as f64 / q.clarabel_solves.max(1) as f64,
            q.solver_builds,
        );
    }
}
