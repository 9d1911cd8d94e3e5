//! PI-GRU identification end to end on a small generated network: dhs-graph generator ->
//! dhs-sim MPRBS data -> `pi_rnn::identify` (model, rnn-core trainer, free-run FIT on the test
//! block) -> the model reloaded from its bytes.

use std::time::Instant;

use dhs_graph::generate::{GenConfig, random_network};
use pi_rnn::{HiddenSizes, IdentifyConfig, LoadedModel, Model, ModelConfig, ModelKind, Table};
use rnn_core::TrainConfig;

#[track_caller]
fn check(kind: ModelKind, hidden: HiddenSizes, epochs: usize, min_fit: f64) -> f64 {
    let net = random_network(&GenConfig {
        n_nodes: 6,
        n_loads: 3,
        n_extra_loops: 0,
        n_bidirectional: 0,
        seed: 3,
    });
    let mut mprbs = dhs_sim::MprbsConfig::aroma();
    mprbs.sim.cell_length_m = 25.0;
    let ds = dhs_sim::generate_mprbs(&net, &mprbs, 1200, 5).unwrap();
    // The table takes the data set's columns and values without copying.
    let table = Table::new(ds.columns, ds.values).unwrap();
    let washout = 20;
    let cfg = IdentifyConfig {
        model: ModelConfig {
            kind,
            hidden,
            layers: None,
            total_power_input: true,
            clusters: None,
            substation_hidden: None,
        },
        split: pi_rnn::SplitConfig::default(),
        train: TrainConfig {
            epochs,
            window_len: 100,
            windows_per_epoch: Some(16),
            washout,
            batch_size: 8,
            seed: 1,
            ..TrainConfig::default()
        },
    };
    let prep = pi_rnn::Identification::prepare(&net, &table, &cfg).unwrap();
    assert_eq!(prep.file().tau_s, 300.0);
    let rows = prep.split().block("test").unwrap();
    let (ue, ye) = pi_rnn::normalised_io(prep.file(), &table, rows).unwrap();
    let untrained = Model::new(prep.file(), 1).unwrap();
    let (before, _) =
        pi_rnn::free_run_metrics(&untrained, &prep.file().outputs, &ue, &ye, washout).unwrap();
    let out = prep.train(1, &mut |_| {}).unwrap();
    assert!(out.report.best_epoch > 0);
    assert!(
        out.test.fit_mean >= min_fit && out.test.fit_mean > before.fit_mean + 20.0,
        "{kind:?}: test FIT {:.1} % (untrained {:.1} %), want >= {min_fit} %",
        out.test.fit_mean,
        before.fit_mean
    );
    // The written files give the same model and metrics back.
    let loaded =
        LoadedModel::from_bytes(&out.model_json().unwrap(), &out.safetensors().unwrap()).unwrap();
    let (again, _) =
        pi_rnn::free_run_metrics(loaded.normalised(), loaded.outputs(), &ue, &ye, washout).unwrap();
    assert_eq!(again, out.test);
    out.test.fit_mean
}

/// A PI-GRU of 4 × 4 states learns the plant's response to MPRBS steps within 200 short
/// epochs (2 mini-batches of 8 windows of 100 samples each; about 4 s in the dev profile):
/// its free-run FIT on the unseen test block reaches at least 50 % (the untrained model is
/// near 0 %).
#[test]
fn pi_gru_learns_a_generated_network() {
    let t0 = Instant::now();
    let fit = check(ModelKind::PiGru, HiddenSizes::Uniform(4), 200, 50.0);
    eprintln!("PI-GRU small network: test FIT {fit:.1} % in {:.1} s", t0.elapsed().as_secs_f64());
}
