//! One NMPC problem on a trained model, solved by this crate, written out for the side-by-side
//! check against CasADi + Ipopt on the same model and data (`same_problem_casadi.py`, next to
//! this file).
//!
//! ```text
//! cargo run --release -p nmpc --example same_problem -- MODEL_DIR OUT.json [DAY_STEP]
//! python crates/nmpc/examples/same_problem_casadi.py OUT.json
//! ```
//!
//! MODEL_DIR holds `model.json` and `model.safetensors` (`docs/formats.md` §5; a standard GRU/LSTM or a
//! PI model). The data are those of the comparison script `casadi_ipopt_nmpc.py` (price 60 + 40 sin, demands
//! 800 + 300 sin with seeded phases; `nmpc::test_support::SyntheticScenario`), the demands moved
//! onto each load's training mean ± std (`model.json` `signals`), the horizon starts
//! at DAY_STEP (default 48, 04:00, so that the 70 °C day bound begins inside it), and the
//! initial state is the model's after a washout of one day at T0s = 75 °C and the first
//! sample's demands. Every number of the OCP is the default `NmpcConfig` (that of
//! `configs/control/aroma_day.toml`). The cold solve is repeated and its median time kept.
//! OUT.json holds the problem (per-step inputs, bounds, weights, x0) and our solution (block
//! values, objective by part, status, iterations, times).

// A developer tool outside the library: it reads the model files and writes the problem, the
// file I/O that `clippy.toml` forbids in the library itself.
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use std::error::Error;
use std::time::Instant;

use nmpc::test_support::SyntheticScenario;
use nmpc::{Controller, DayNightBound, NmpcConfig, SignalMap, SolveInput};
use rnn_core::SequenceModel;

const REPEATS: usize = 21;

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(dir), Some(out)) = (args.first(), args.get(1)) else {
        return Err("usage: same_problem MODEL_DIR OUT.json [DAY_STEP]".into());
    };
    let day_step: usize = match args.get(2) {
        Some(s) => s.parse().map_err(|e| format!("DAY_STEP `{s}`: {e}"))?,
        None => 48,
    };
    let dir = std::path::Path::new(dir);
    let text = std::fs::read_to_string(dir.join("model.json"))?;
    let bytes = std::fs::read(dir.join("model.safetensors"))?;
    // pi-rnn's loader takes every kind (PI models and standard GRU/LSTM).
    let loaded = pi_rnn::LoadedModel::from_bytes(&text, &bytes)?;
    let model = loaded.model();
    let map = SignalMap::from_names(loaded.inputs(), loaded.outputs())?;
    let cfg = NmpcConfig::default();
    let n_steps = cfg.horizon_steps;
    let n = map.n_loads();
    let d = model.dims();
    // Data over the day, the horizon taken from `day_step` on; the script's demand shape
    // (800 ± 300 kW) is moved onto each load's training statistics (mean ± std), since a trained
    // model extrapolates poorly outside them.
    let mut day = SyntheticScenario::new(day_step + n_steps, n, d.n_x, 0);
    let p_names: Vec<String> = map.u_demand.iter().map(|&iu| loaded.inputs()[iu].clone()).collect();
    let stats = loaded.normalization(&p_names)?;
    for (i, p) in day.demand_kw.iter_mut().enumerate() {
        let slot = i % n;
        *p = stats.mean()[slot] + stats.std()[slot] * (*p - 800.0) / 300.0;
    }
    let price = &day.price_eur_mwh[day_step..];
    let demand = &day.demand_kw[day_step * n..];
    // Washout: one day at 75 °C and the first sample's demands, from the zero state.
    let mut u_wash = vec![0.0; d.n_u];
    u_wash[map.u_t0s] = 75.0;
    for (slot, &iu) in map.u_demand.iter().enumerate() {
        u_wash[iu] = day.demand_kw[slot];
    }
    let (mut x0, mut xn) = (vec![0.0; d.n_x], vec![0.0; d.n_x]);
    let mut y = vec![0.0; d.n_y];
    let mut scratch = vec![0.0; model.scratch_len()];
    for _ in 0..288 {
        model.step(&x0, &u_wash, &mut xn, &mut y, &mut scratch);
        std::mem::swap(&mut x0, &mut xn);
    }
    let ts_lo = DayNightBound::default().horizon(day_step, n_steps);
    let input = SolveInput {
        x0: &x0,
        last_t0s_c: 75.0,
        price_eur_mwh: price,
        demand_kw: &demand[..n_steps * n],
        ts_min_c: &ts_lo,
    };
    let mut ctl = Controller::new(model, cfg.clone(), map.clone())?;
    let mut times = Vec::with_capacity(REPEATS);
    let mut report = None;
    for _ in 0..REPEATS {
        ctl.reset();
        let t = Instant::now();
        let r = ctl.solve(model, &input)?;
        times.push(t.elapsed().as_secs_f64());
        report = Some(r);
    }
    let report = report.ok_or("no solve")?;
    times.sort_by(f64::total_cmp);
    // Per-step inputs without T0s (the solver's), in the model's input order.
    let u_base: Vec<Vec<f64>> = (0..n_steps)
        .map(|k| {
            let mut u = vec![0.0; d.n_u];
            for (slot, &iu) in map.u_demand.iter().enumerate() {
                u[iu] = demand[k * n + slot];
            }
            u
        })
        .collect();
    let o = &report.objective;
    let json = serde_json::json!({
        "model_dir": dir.canonicalize()?.display().to_string(),
        "day_step": day_step,
        "config": {
            "horizon_steps": n_steps, "block_steps": cfg.block_steps, "tau_s": cfg.tau_s,
            "eta": cfg.eta, "c_w_j_kgk": cfg.c_w_j_kgk,
            "terminal_weight_eur_per_k2": cfg.terminal_weight_eur_per_k2, "t_star_c": cfg.t_star_c,
            "t0s_min_c": cfg.t0s_min_c, "t0s_max_c": cfg.t0s_max_c, "dt0s_max_k": cfg.dt0s_max_k,
            "t0r_min_c": cfg.t0r_min_c, "t0r_max_c": cfg.t0r_max_c,
            "p0_min_mw": cfg.p0_min_kw * 1e-3, "p0_max_mw": cfg.p0_max_kw * 1e-3,
            "ts_max_c": cfg.ts_max_c,
            "slack_temp": [cfg.slack_temp_linear_eur_per_k, cfg.slack_temp_quadratic_eur_per_k2],
            "slack_power": [cfg.slack_power_linear_eur_per_mw, cfg.slack_power_quadratic_eur_per_mw2],
        },
        "signals": { "u_t0s": map.u_t0s, "y_t0r": map.y_t0r, "y_q0": map.y_q0, "y_ts": map.y_ts },
        "x0": x0,
        "last_t0s_c": 75.0,
        "price_eur_mwh": &price[..n_steps],
        "u_base": u_base,
        "ts_lo_c": ts_lo,
        "ours": {
            "status": format!("{:?}", report.status),
            "iterations": report.iterations,
            "blocks_t0s_c": report.plan_blocks_t0s_c,
            "economic_eur": o.economic_eur,
            "terminal_eur": o.terminal_eur,
            "slack_eur": o.slack_eur,
            "objective_eur": o.total(),
            "solve_s_median": times[times.len() / 2],
            "solve_s_min": times[0],
            "repeats": REPEATS,
        },
    });
    std::fs::write(out, serde_json::to_string_pretty(&json)? + "\n")?;
    eprintln!(
        "{}: {:?} in {} iterations, objective {:.4} EUR, median cold solve {:.2} ms -> {out}",
        dir.display(),
        report.status,
        report.iterations,
        o.total(),
        1e3 * times[times.len() / 2]
    );
    Ok(())
}
