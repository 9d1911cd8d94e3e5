//! The matching rule of `train --init-from` on small hand-made networks (a load added, a load
//! removed, a pipe changed, nothing left), the exact reproduction of the old model on the
//! unchanged network, frozen sub-networks, and the kinds that cannot be adapted.

use dhs_graph::Network;
use rnn_core::{SequenceModel, TrainConfig, TrainableModel};

use super::*;
use crate::config::{HiddenSizes, ModelConfig, SplitConfig};
use crate::identify::{Identified, IdentifyConfig};
use crate::{Identification, free_run_metrics};

/// A pipe line of the TOML schema.
fn pipe(from: u32, to: u32, length_m: f64, diameter_m: f64) -> String {
    format!(
        "[[pipe]]\nfrom = {from}\nto = {to}\nlength_m = {length_m}\ndiameter_m = {diameter_m}\n"
    )
}

/// The base network: station 0 feeds junction 10, which feeds loads 1 and 2; load 2 feeds
/// load 3. Reduced graph (0,1), (0,2), (2,3). `extra` adds TOML text (nodes, pipes);
/// `skip_load3` leaves load 3 and its pipe out; `d_10_2`, `l_2_3` set those pipes.
fn network(extra: &str, skip_load3: bool, d_10_2: f64, l_2_3: f64) -> Network {
    let load = |id: u32, p: f64| {
        format!(
            "[[node]]\nid = {id}\nkind = \"load\"\ndesign_power_kw = {p}\nreturn_setpoint_c = 45.0\n"
        )
    };
    let mut s = String::from("name = \"t\"\n[[node]]\nid = 0\nkind = \"station\"\n");
    s += "[[node]]\nid = 10\nkind = \"junction\"\n";
    s += &load(1, 100.0);
    s += &load(2, 150.0);
    if !skip_load3 {
        s += &load(3, 120.0);
    }
    s += &pipe(0, 10, 300.0, 0.1);
    s += &pipe(10, 1, 200.0, 0.08);
    s += &pipe(10, 2, 250.0, d_10_2);
    if !skip_load3 {
        s += &pipe(2, 3, l_2_3, 0.07);
    }
    s += extra;
    Network::from_toml_str(&s).unwrap()
}

fn base() -> Network {
    network("", false, 0.08, 180.0)
}

/// Load 4 fed by load 3.
fn added() -> Network {
    let extra =
        "[[node]]\nid = 4\nkind = \"load\"\ndesign_power_kw = 80.0\nreturn_setpoint_c = 45.0\n"
            .to_string()
            + &pipe(3, 4, 150.0, 0.06);
    network(&extra, false, 0.08, 180.0)
}

/// A data table with the columns of `net` (deterministic, smooth, not physical: the tests
/// check the bookkeeping, not the fit).
fn table(net: &Network, n: usize, phase: f64) -> Table {
    let ids: Vec<u32> = net.load_ids().iter().map(|id| id.0).collect();
    let mut cols = vec!["time_s".to_string(), "T0s".into()];
    cols.extend(ids.iter().map(|i| format!("P_{i}")));
    cols.extend(["T0r".to_string(), "q0".into()]);
    for i in &ids {
        cols.extend([format!("Ts_{i}"), format!("Tc_{i}"), format!("qc_{i}")]);
    }
    let mut data = Vec::with_capacity(n * cols.len());
    for k in 0..n {
        let t = k as f64 + phase;
        data.push(300.0 * k as f64);
        data.push(75.0 + 5.0 * (0.05 * t).sin());
        for &i in &ids {
            data.push(100.0 + 30.0 * (0.03 * t + i as f64).cos());
        }
        data.extend([46.0 + (0.04 * t).sin(), 8.0 + (0.02 * t).cos()]);
        for &i in &ids {
            let s = (0.05 * t - 0.3 * i as f64).sin();
            data.extend([74.0 + 5.0 * s, 45.0 + s, 1.0 + 0.2 * (0.03 * t + i as f64).cos()]);
        }
    }
    Table::new(cols, data).unwrap()
}

fn config(net: &Network, kind: ModelKind, epochs: usize) -> IdentifyConfig {
    let n = net.load_ids().len();
    let hidden = if kind == ModelKind::Gru {
        HiddenSizes::Uniform(3)
    } else {
        // Loads ascending, then return: load 4 (when present) gets 2 states.
        let mut h: Vec<usize> = net.load_ids().iter().map(|id| 2 + (id.0 as usize % 2)).collect();
        h.push(4);
        debug_assert_eq!(h.len(), n + 1);
        HiddenSizes::List(h)
    };
    IdentifyConfig {
        model: ModelConfig {
            kind,
            hidden,
            layers: None,
            total_power_input: true,
            clusters: None,
            substation_hidden: None,
        },
        split: SplitConfig::default(),
        train: TrainConfig {
            epochs,
            window_len: 30,
            windows_per_epoch: Some(4),
            washout: 8,
            batch_size: 2,
            ..TrainConfig::default()
        },
    }
}

/// The old model: trained a few epochs on the base network.
fn old_model(kind: ModelKind) -> (Identified, LoadedModel) {
    let net = base();
    let t = table(&net, 400, 0.0);
    let cfg = config(&net, kind, 2);
    let id = crate::identify(&net, &t, &cfg, 1, &mut |_| {}).unwrap();
    let loaded =
        LoadedModel::from_bytes(&id.model_json().unwrap(), &id.safetensors().unwrap()).unwrap();
    (id, loaded)
}

/// The plan of adapting the base model to `net` (new data of 300 rows).
fn plan_for(init: &InitFrom, net: &Network) -> Result<AdaptationReport, PiRnnError> {
    let t = table(net, 300, 7.0);
    let cfg = config(net, ModelKind::PiGru, 2);
    let ident = Identification::prepare(net, &t, &cfg)?.init_from(&t, init)?;
    Ok(ident.adaptation().unwrap().clone())
}

#[track_caller]
fn check(plan: &AdaptationReport, expected: &[(&str, SubnetStart)]) {
    let got: Vec<(&str, SubnetStart)> =
        plan.subnets.iter().map(|a| (a.prefix.as_str(), a.start)).collect();
    assert_eq!(got, expected, "{:#?}", plan.lines());
}

use SubnetStart::{Fresh, Matched, Reused};

/// Load 4 hung below load 3: the inlet regions of 1, 2, 3 are unchanged (the new pipe 3-4
/// leaves load 3, not a junction), so they match; load 4 is new; the return network gains
/// `Tc_4`, `qc_4` (8 inputs, 6 from the old model).
#[test]
fn added_load_keeps_the_others() {
    let (_, old) = old_model(ModelKind::PiGru);
    let init = InitFrom::new(&old, false).unwrap();
    let plan = plan_for(&init, &added()).unwrap();
    check(
        &plan,
        &[
            ("load1.", Matched),
            ("load2.", Matched),
            ("load3.", Matched),
            ("load4.", Fresh),
            ("return.", Reused),
        ],
    );
    assert!(plan.subnets[4].reason.contains("6 of 8"), "{}", plan.subnets[4].reason);
    assert_eq!(plan.new_statistics, ["P_4", "Ptot_4", "Tc_4", "Ts_4", "qc_4"]);
    assert!(plan.kept_statistics.contains(&"Ptot_1".to_string()));
}

/// Load 3 removed: loads 1 and 2 keep their predecessors and regions and match; the return
/// network loses two inputs and is reused.
#[test]
fn removed_load_keeps_the_others() {
    let (_, old) = old_model(ModelKind::PiGru);
    let init = InitFrom::new(&old, true).unwrap();
    let plan = plan_for(&init, &network("", true, 0.08, 180.0)).unwrap();
    check(&plan, &[("load1.", Matched), ("load2.", Matched), ("return.", Reused)]);
    assert!(plan.subnets[..2].iter().all(|a| a.frozen) && !plan.subnets[2].frozen);
    assert!(plan.new_statistics.is_empty());
}

/// Changed pipes. Pipe 10-2 (diameter 0.08 -> 0.1): it is in load 2's inlet region and, as a
/// branch at junction 10, in load 1's: both fresh, load 3 (region: pipe 2-3) matched. A change
/// within the tolerance (0.05 %) changes nothing. Pipe 2-3 (length +10 %): only load 3.
#[test]
fn changed_pipe_refreshes_the_loads_of_its_region() {
    let (_, old) = old_model(ModelKind::PiGru);
    let init = InitFrom::new(&old, false).unwrap();
    let plan = plan_for(&init, &network("", false, 0.1, 180.0)).unwrap();
    check(&plan, &[("load1.", Fresh), ("load2.", Fresh), ("load3.", Matched), ("return.", Reused)]);
    assert!(plan.subnets[1].reason.contains("pipe 10-2"), "{}", plan.subnets[1].reason);
    let plan = plan_for(&init, &network("", false, 0.08 * 1.0005, 180.0)).unwrap();
    check(
        &plan,
        &[("load1.", Matched), ("load2.", Matched), ("load3.", Matched), ("return.", Matched)],
    );
    let plan = plan_for(&init, &network("", false, 0.08, 198.0)).unwrap();
    check(
        &plan,
        &[("load1.", Matched), ("load2.", Matched), ("load3.", Fresh), ("return.", Reused)],
    );
}

/// Nothing matches: every load's region changed (pipes 10-2 and 2-3), or the ground
/// temperature; and a standard GRU or a file without its network record cannot be adapted.
#[test]
fn nothing_matches_is_an_error() {
    let (_, old) = old_model(ModelKind::PiGru);
    let init = InitFrom::new(&old, false).unwrap();
    let err = plan_for(&init, &network("", false, 0.1, 198.0)).unwrap_err();
    assert!(
        matches!(&err, PiRnnError::Adapt { reason } if reason.starts_with("no sub-network")),
        "{err}"
    );
    let err = plan_for(&init, &with_ground(12.0)).unwrap_err();
    assert!(matches!(&err, PiRnnError::Adapt { reason } if reason.contains("ground")), "{err}");
    let (_, gru) = old_model(ModelKind::Gru);
    let err = InitFrom::new(&gru, false).unwrap_err();
    assert!(matches!(&err, PiRnnError::Adapt { reason } if reason.contains("gru model")), "{err}");
    // A model.json without the network record.
    let (id, _) = old_model(ModelKind::PiGru);
    let mut file = id.file.clone();
    file.network = None;
    let bare = LoadedModel::from_bytes(&file.to_json_string().unwrap(), &id.safetensors().unwrap())
        .unwrap();
    let err = InitFrom::new(&bare, false).unwrap_err();
    assert!(matches!(&err, PiRnnError::Adapt { reason } if reason.contains("`network`")), "{err}");
}

/// The base network with the ground at `t_c`.
fn with_ground(t_c: f64) -> Network {
    assert_eq!(NetworkRecord::new(&base()).ground_c, 10.0);
    let mut s = format!("name = \"t\"\n[ground]\ntemperature_c = {t_c}\n");
    s += "[[node]]\nid = 0\nkind = \"station\"\n[[node]]\nid = 10\nkind = \"junction\"\n";
    for (id, p) in [(1, 100.0), (2, 150.0), (3, 120.0)] {
        s += &format!(
            "[[node]]\nid = {id}\nkind = \"load\"\ndesign_power_kw = {p}\nreturn_setpoint_c = 45.0\n"
        );
    }
    s += &pipe(0, 10, 300.0, 0.1);
    s += &pipe(10, 1, 200.0, 0.08);
    s += &pipe(10, 2, 250.0, 0.08);
    s += &pipe(2, 3, 180.0, 0.07);
    Network::from_toml_str(&s).unwrap()
}

/// On the unchanged network, from other data, the initial model is the old model to the bit:
/// the same parameters, the same statistics, the same free-run predictions; and the
/// untrained identification (zero epochs) records it with every sub-network matched.
#[test]
fn unchanged_network_reproduces_the_old_model() {
    let (old_id, old) = old_model(ModelKind::PiGru);
    let init = InitFrom::new(&old, false).unwrap();
    let net = base();
    let t = table(&net, 300, 11.0);
    let cfg = config(&net, ModelKind::PiGru, 2);
    let ident = Identification::prepare(&net, &t, &cfg).unwrap().init_from(&t, &init).unwrap();
    assert!(ident.adaptation().unwrap().subnets.iter().all(|a| a.start == Matched));
    assert!(ident.adaptation().unwrap().new_statistics.is_empty());
    let out = ident.untrained(9).unwrap();
    assert_eq!(out.file.file.signals, old.file().signals);
    let bits = |m: &Model| m.params().values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&out.model), bits(&old_id.model));
    assert_eq!(out.report.history.len(), 0);
    assert_eq!(out.file.adaptation.as_ref().unwrap().counts(), [4, 0, 0]);
    // Free-run predictions in physical units over the new data, old against new model.
    let (a, b) = (old.model(), out.model.clone().into_physical(&out.file.file).unwrap());
    let u = t.select(&old.file().inputs, 0..t.n_rows()).unwrap();
    let run = |m: &rnn_core::Scaled<Model>| {
        let n_x = m.dims().n_x;
        let (mut x, mut xn) = (vec![0.0; n_x], vec![0.0; n_x]);
        let mut y = vec![0.0; m.dims().n_y];
        let mut scratch = vec![0.0; m.scratch_len()];
        let mut out = Vec::new();
        for uk in u.chunks(m.dims().n_u) {
            m.step(&x, uk, &mut xn, &mut y, &mut scratch);
            std::mem::swap(&mut x, &mut xn);
            out.extend(y.iter().map(|v| v.to_bits()));
        }
        out
    };
    assert_eq!(run(a), run(&b));
    // The test metrics on normalised data agree to the bit as well.
    let te = &ident.io[2];
    let m_old = free_run_metrics(&old_id.model, &old.file().outputs, &te.0, &te.1, 8).unwrap().0;
    assert_eq!(m_old.fit_mean.to_bits(), out.test.fit_mean.to_bits());
}

/// Frozen matched sub-networks keep their weights through training (load 4 added); the fresh
/// and reused ones change; the matched ones without `freeze` change too.
#[test]
fn frozen_matched_subnets_do_not_change() {
    let (old_id, old) = old_model(ModelKind::PiGru);
    let net = added();
    let t = table(&net, 400, 3.0);
    let cfg = config(&net, ModelKind::PiGru, 3);
    let tensors = |m: &Model, prefix: &str| {
        let p = m.params();
        p.ids()
            .filter(|&id| p.name(id).starts_with(prefix))
            .map(|id| (p.name(id).to_string(), p.get(id).iter().map(|v| v.to_bits()).collect()))
            .collect::<Vec<(String, Vec<u64>)>>()
    };
    for freeze in [true, false] {
        let init = InitFrom::new(&old, freeze).unwrap();
        let ident = Identification::prepare(&net, &t, &cfg).unwrap().init_from(&t, &init).unwrap();
        let trained = ident.train(2, &mut |_| {}).unwrap();
        assert!(trained.report.best_epoch > 0);
        for prefix in ["load1.", "load2.", "load3."] {
            let same = tensors(&trained.model, prefix) == tensors(&old_id.model, prefix);
            assert_eq!(same, freeze, "{prefix} freeze {freeze}");
        }
        assert_ne!(tensors(&trained.model, "return."), tensors(&old_id.model, "return."));
        let untrained = ident.untrained(2).unwrap();
        assert_ne!(tensors(&trained.model, "load4."), tensors(&untrained.model, "load4."));
    }
}

/// The reused return network: the columns of the old inputs are the old ones, the new
/// inputs' columns the seeded initialisation of a fresh model.
#[test]
fn reused_return_network_copies_old_columns() {
    let (old_id, old) = old_model(ModelKind::PiGru);
    let net = added();
    let t = table(&net, 300, 5.0);
    let cfg = config(&net, ModelKind::PiGru, 2);
    let init = InitFrom::new(&old, false).unwrap();
    let ident = Identification::prepare(&net, &t, &cfg).unwrap().init_from(&t, &init).unwrap();
    let adapted = ident.untrained(4).unwrap().model;
    let fresh = Model::new(&ident.file, 4).unwrap();
    let name = "return.gru.weight_ih_l0";
    let get = |m: &Model| {
        let p = m.params();
        let id = p.id(name).unwrap();
        (p.get(id).to_vec(), p.shape(id))
    };
    let ((a, (rows, cols)), (f, _), (o, (_, old_cols))) =
        (get(&adapted), get(&fresh), get(&old_id.model));
    let new_inputs = &ident.file.subnets().iter().find(|s| s.prefix == "return.").unwrap().inputs;
    let old_inputs = &old.file().subnets().iter().find(|s| s.prefix == "return.").unwrap().inputs;
    assert_eq!((cols, old_cols), (8, 6));
    for (j, input) in new_inputs.iter().enumerate() {
        for r in 0..rows {
            let expect = match old_inputs.iter().position(|i| i == input) {
                Some(k) => o[r * old_cols + k],
                None => f[r * cols + j],
            };
            assert_eq!(a[r * cols + j].to_bits(), expect.to_bits(), "{input} row {r}");
        }
    }
}
