//! The benchmarked model structures built with the real model crates: the AROMA PI-GRU of
//! `pi-rnn` (sub-network sizes [3, 3, 3, 4, 8, 9], 30 states) and stacked GRUs of `rnn-core`
//! (built through `pi-rnn`'s model file: 6 layers of 9, 54 states, or of 15, 90 states), each
//! freshly initialised (PyTorch defaults, seed 1) and wrapped in physical units with the
//! normalisation of the CasADi comparison script (`examples/casadi_ipopt_nmpc.py`: T0s
//! 75 ± 5 °C, demands 800 ± 300 kW, …).
//!
//! Compiled into this crate's unit tests (`#[cfg(test)]`, pi-rnn and dhs-graph being
//! dev-dependencies) and included by `benches/main.rs` with `#[path]`, so that the benches and
//! the unit test that runs their bodies use the same models.

use pi_rnn::{HiddenSizes, Model, ModelConfig, ModelKind, model_file, signal_names};
use rnn_core::{CellKind, Normalization, Scaled, StackedDims, StackedRnn};

/// The benchmarked model structures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BenchModel {
    /// AROMA PI-GRU with sub-network sizes [3, 3, 3, 4, 8, 9] (30 states).
    PiGru30,
    /// Stacked GRU of 6 layers of 9 (54 states).
    Gru54,
    /// Stacked GRU of 6 layers of 15 (90 states).
    Gru90,
}

/// The comparison script's normalisation of a signal by its name: (mean, std).
fn script_stat(name: &str) -> (f64, f64) {
    let stem = name.split('_').next().unwrap_or(name);
    match stem {
        "T0s" | "Ts" => (75.0, 5.0),
        "T0r" => (50.0, 5.0),
        "q0" => (30.0, 5.0),
        "Tc" => (45.0, 3.0),
        "qc" => (6.0, 1.5),
        "P" => (800.0, 300.0),
        "Ptot" => (3200.0, 600.0),
        _ => (0.0, 1.0),
    }
}

impl BenchModel {
    /// The model in physical units, inputs `[T0s, P_1..P_5]` and outputs
    /// `[T0r, q0, (Ts_i, Tc_i, qc_i)]` (`docs/formats.md` §5).
    pub(crate) fn build(self) -> Scaled<Model> {
        let net = dhs_graph::aroma();
        let reduced = dhs_graph::reduce(&net);
        let (kind, hidden, layers) = match self {
            BenchModel::PiGru30 => {
                (ModelKind::PiGru, HiddenSizes::List(vec![3, 3, 3, 4, 8, 9]), None)
            }
            BenchModel::Gru54 => (ModelKind::Gru, HiddenSizes::Uniform(9), Some(6)),
            BenchModel::Gru90 => (ModelKind::Gru, HiddenSizes::Uniform(15), Some(6)),
        };
        let cfg = ModelConfig {
            kind,
            hidden,
            layers,
            total_power_input: true,
            clusters: None,
            substation_hidden: None,
        };
        let mut file = model_file(&net, &reduced, &cfg, 300.0, 1).expect("AROMA model file");
        let names = signal_names(&file);
        let (mean, std): (Vec<f64>, Vec<f64>) = names.iter().map(|n| script_stat(n)).unzip();
        let norm = Normalization::new(mean, std).expect("positive std");
        file.set_signals(&names, &norm).expect("one statistic per signal");
        Model::new(&file, 1).and_then(|m| m.into_physical(&file)).expect("valid model")
    }
}

/// The comparison script's statistics scaled to a network of `n_loads` loads: a demand of
/// 800 ± 300 kW per load, so the sum of the others `Ptot_i` is (n − 1) 800 ± √(n − 1) 300 kW;
/// the rest as [`script_stat`].
fn city_stat(name: &str, n_loads: usize) -> (f64, f64) {
    let others = n_loads.saturating_sub(1).max(1) as f64;
    match name.split('_').next().unwrap_or(name) {
        "Ptot" => (800.0 * others, 300.0 * others.sqrt()),
        "q0" => (6.0 * n_loads as f64, 1.5 * (n_loads as f64).sqrt()),
        _ => script_stat(name),
    }
}

/// A PI-GRU on a synthetic district of `n_loads` loads (`dhs_graph::generate::district`, 4
/// rings from 100 loads, a tree below; seed 1), freshly initialised (seed 1), in physical units with [`city_stat`]: one
/// sub-network per load sized by the distance rule from 2 to 4 states (450 states at 150
/// loads), or with `clusters` = K one per load cluster (`[model] clusters`) from 4 to 12
/// states; a return sub-network of 16. Inputs `[T0s, P_1..P_n]`, outputs
/// `[T0r, q0, (Ts_i, Tc_i, qc_i)]` with the loads renumbered 1..n in id order.
#[allow(dead_code)] // used by the benches, not by every unit test build
pub(crate) fn city_pi_gru(n_loads: usize, clusters: Option<usize>) -> Scaled<Model> {
    use dhs_graph::generate::{DistrictConfig, district};
    let cfg = DistrictConfig {
        loads: n_loads,
        loops: if n_loads >= 100 { 4 } else { 0 },
        seed: 1,
        options: dhs_graph::import::ImportOptions::default(),
    };
    let net = district(&cfg).expect("a valid district").network;
    let reduced = dhs_graph::reduce(&net);
    let (min, max) = if clusters.is_some() { (4, 12) } else { (2, 4) };
    let rule = pi_rnn::HiddenRule { min, max, return_hidden: 16 };
    let cfg = ModelConfig {
        kind: ModelKind::PiGru,
        hidden: HiddenSizes::DistanceRule(rule),
        layers: None,
        total_power_input: true,
        clusters,
        substation_hidden: None,
    };
    let mut file = model_file(&net, &reduced, &cfg, 300.0, 1).expect("district model file");
    let names = signal_names(&file);
    let (mean, std): (Vec<f64>, Vec<f64>) = names.iter().map(|n| city_stat(n, n_loads)).unzip();
    let norm = Normalization::new(mean, std).expect("positive std");
    file.set_signals(&names, &norm).expect("one statistic per signal");
    Model::new(&file, 1).and_then(|m| m.into_physical(&file)).expect("valid model")
}

/// A stacked GRU of rnn-core (`layers` × `hidden`, PyTorch initialisation from `seed`) for
/// `n_loads` loads in physical units with the comparison script's normalisation: inputs
/// `[T0s, P_1..P_n]`, outputs `[T0r, q0, (Ts_i, Tc_i, qc_i)]`.
#[allow(dead_code)] // used by the unit tests, not by the benches that include this file
pub(crate) fn stacked_gru(
    hidden: usize,
    layers: usize,
    n_loads: usize,
    seed: u64,
) -> Scaled<StackedRnn> {
    let dims = StackedDims { n_u: 1 + n_loads, hidden, layers, n_y: 2 + 3 * n_loads };
    let inner = StackedRnn::new(CellKind::Gru, dims, seed).expect("valid dimensions");
    let mut inputs = vec!["T0s".to_string()];
    let mut outputs = vec!["T0r".to_string(), "q0".to_string()];
    for i in 1..=n_loads {
        inputs.push(format!("P_{i}"));
        outputs.extend([format!("Ts_{i}"), format!("Tc_{i}"), format!("qc_{i}")]);
    }
    let norm = |names: &[String]| {
        let (m, s): (Vec<f64>, Vec<f64>) = names.iter().map(|n| script_stat(n)).unzip();
        Normalization::new(m, s).expect("positive std")
    };
    Scaled::new(inner, norm(&inputs), norm(&outputs)).expect("statistics fit")
}
