//! PI-GRU identification end to end on a small generated network: dhs-graph generator ->
//! dhs-sim MPRBS data -> pi-rnn model + rnn-core trainer -> free-run FIT on the test block.

use std::time::Instant;

use dhs_graph::generate::{GenConfig, random_network};
use pi_rnn::{Hidden, Model, ModelConfig, ModelKind, SplitConfig, Table};
use rnn_core::{SeqData, TrainConfig};

#[track_caller]
fn check(kind: ModelKind, hidden: Hidden, epochs: usize, min_fit: f64) -> f64 {
    let net = random_network(&GenConfig {
        n_nodes: 6,
        n_loads: 3,
        n_extra_loops: 0,
        n_bidirectional: 0,
        seed: 3,
    });
    let reduced = dhs_graph::reduce(&net);
    let mut mprbs: dhs_sim::MprbsConfig =
        toml::from_str(include_str!("../../configs/data/aroma_mprbs.toml")).unwrap();
    mprbs.sim.cell_length_m = 25.0;
    let ds = dhs_sim::generate_mprbs(&net, &mprbs, 1200, 5).unwrap();
    let table = Table::new(ds.columns.clone(), ds.values.clone()).unwrap();
    pi_rnn::check_loads(&net, table.columns()).unwrap();
    let split =
        SplitConfig { samples: None, train: 0.7, val: 0.15 }.split(table.n_rows(), 60).unwrap();
    let cfg = ModelConfig {
        kind,
        hidden: Some(hidden),
        hidden_rule: None,
        layers: None,
        total_power_input: true,
    };
    let mut file = pi_rnn::model_file(&net, &reduced, &cfg, 300.0, 1).unwrap();
    let names = pi_rnn::signal_names(&file);
    let r = |b: [usize; 2]| b[0]..b[1];
    pi_rnn::fill_signals(&mut file, &names, &table, r(split.train)).unwrap();
    let (ut, yt) = pi_rnn::normalised_io(&file, &table, r(split.train)).unwrap();
    let (uv, yv) = pi_rnn::normalised_io(&file, &table, r(split.val)).unwrap();
    let (ue, ye) = pi_rnn::normalised_io(&file, &table, r(split.test)).unwrap();
    let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
    let mut model = Model::new(&file, 1).unwrap();
    let washout = 20;
    let (before, _) = pi_rnn::free_run_metrics(&model, &file.outputs, &ue, &ye, washout).unwrap();
    let tcfg = TrainConfig {
        epochs,
        window_len: 100,
        windows_per_epoch: Some(16),
        washout,
        batch_size: 8,
        seed: 1,
        ..TrainConfig::default()
    };
    let train = SeqData::new("train", &ut, &yt, n_u, n_y).unwrap();
    let val = SeqData::new("val", &uv, &yv, n_u, n_y).unwrap();
    let report = rnn_core::train(&mut model, &train, &val, &tcfg, &mut |_| {}).unwrap();
    let (after, _) = pi_rnn::free_run_metrics(&model, &file.outputs, &ue, &ye, washout).unwrap();
    assert!(report.best_epoch > 0);
    assert!(
        after.fit_mean >= min_fit && after.fit_mean > before.fit_mean + 20.0,
        "{kind:?}: test FIT {:.1} % (untrained {:.1} %), want >= {min_fit} %",
        after.fit_mean,
        before.fit_mean
    );
    after.fit_mean
}

/// A PI-GRU of 4 × 4 states learns the plant's response to MPRBS steps within 200 short
/// epochs (2 mini-batches of 8 windows of 100 samples each; about 4 s in the dev profile):
/// its free-run FIT on the unseen test block reaches at least 50 % (measured 59.8 %; the
/// untrained model is near 0 %).
#[test]
fn pi_gru_learns_a_generated_network() {
    let t0 = Instant::now();
    let fit = check(ModelKind::PiGru, Hidden::Uniform(4), 200, 50.0);
    eprintln!("PI-GRU small network: test FIT {fit:.1} % in {:.1} s", t0.elapsed().as_secs_f64());
}
