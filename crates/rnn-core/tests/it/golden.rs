//! Forward values and gradients against `torch.nn.GRU` / `torch.nn.LSTM` (float64).
//!
//! `tests/golden/make_golden.py` built `nn.GRU(3, 4, num_layers=2, batch_first=True)` and
//! `nn.LSTM(3, 3, num_layers=2, batch_first=True)` with a `nn.Linear` head, seeded, and saved
//! weights, inputs, outputs, a target, the loss `mean((y[:, 2:] - target[:, 2:])²)` and its
//! gradient w.r.t. every parameter. The same computation here must agree to rounding.

use rnn_core::{
    CellKind, ParamStore, SequenceModel, StackedDims, StackedRnn, Tape, TrainableModel,
    WindowInputs,
};
use safetensors::SafeTensors;

const WASH: usize = 2;

fn tensor(st: &SafeTensors<'_>, name: &str) -> (Vec<usize>, Vec<f64>) {
    let v = st.tensor(name).unwrap();
    let data =
        v.data().chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    (v.shape().to_vec(), data)
}

#[track_caller]
fn check(kind: CellKind, hidden: usize, weights: &[u8], io: &[u8]) {
    let io = SafeTensors::deserialize(io).unwrap();
    let (ushape, u) = tensor(&io, "u");
    let (yshape, y_ref) = tensor(&io, "y");
    let (_, target) = tensor(&io, "target");
    let (bsz, t, n_u, n_y) = (ushape[0], ushape[1], ushape[2], yshape[2]);
    let mut model = StackedRnn::zeros(kind, StackedDims { n_u, hidden, layers: 2, n_y }).unwrap();
    model.load_safetensors_bytes(weights).unwrap();

    // Tape forward on the batch (time-major layout), then loss and gradients.
    let mut u_tm = Vec::new();
    for k in 0..t {
        for b in 0..bsz {
            u_tm.extend_from_slice(&u[(b * t + k) * n_u..(b * t + k + 1) * n_u]);
        }
    }
    let mut tape = Tape::new();
    tape.begin(model.params());
    let mut outs = Vec::new();
    model
        .forward_window(&mut tape, &WindowInputs::new(&u_tm, bsz, t, n_u).unwrap(), &mut outs)
        .unwrap();
    let mut tgt = Vec::new();
    for k in 0..t {
        let yk = tape.value(outs[k]);
        for b in 0..bsz {
            for j in 0..n_y {
                let r = y_ref[(b * t + k) * n_y + j];
                assert!(
                    (yk[b * n_y + j] - r).abs() < 1e-12,
                    "{kind:?} y[b={b}, k={k}, j={j}]: {} vs torch {r}",
                    yk[b * n_y + j]
                );
            }
            if k >= WASH {
                tgt.extend_from_slice(&target[(b * t + k) * n_y..(b * t + k + 1) * n_y]);
            }
        }
    }
    let loss = tape.mse(&outs[WASH..], &tgt, None).unwrap();
    let (_, loss_ref) = tensor(&io, "loss");
    assert!((tape.value(loss)[0] - loss_ref[0]).abs() < 1e-12);
    tape.backward(loss).unwrap();
    let grads = tape.param_grads();
    let params = model.params();
    for id in params.ids() {
        let (_, g_ref) = tensor(&io, &format!("grad.{}", params.name(id)));
        let g = &grads[params.offset(id)..params.offset(id) + g_ref.len()];
        for (i, (a, b)) in g.iter().zip(&g_ref).enumerate() {
            assert!(
                (a - b).abs() < 1e-12,
                "{kind:?} grad {}[{i}]: {a} vs torch {b}",
                params.name(id)
            );
        }
    }

    // f64 SequenceModel free run of batch item 0 gives the same outputs.
    let dims = model.dims();
    let mut y = vec![0.0; t * n_y];
    let mut x_final = vec![0.0; dims.n_x];
    model.simulate(&vec![0.0; dims.n_x], &u[..t * n_u], &mut y, &mut x_final);
    for (a, b) in y.iter().zip(&y_ref[..t * n_y]) {
        assert!((a - b).abs() < 1e-12, "{kind:?} simulate: {a} vs torch {b}");
    }

    // Exact safetensors round trip.
    let bytes = model.to_safetensors_bytes().unwrap();
    let back = ParamStore::from_safetensors_bytes(&bytes).unwrap();
    for id in params.ids() {
        let bid = back.id(params.name(id)).unwrap();
        assert_eq!(back.get(bid), params.get(id));
        assert_eq!(back.shape(bid), params.shape(id));
    }
    let mut again = StackedRnn::zeros(kind, model.stacked_dims()).unwrap();
    again.load_safetensors_bytes(&bytes).unwrap();
    assert_eq!(again, model);
}

#[test]
fn gru_matches_torch() {
    check(
        CellKind::Gru,
        4,
        include_bytes!("../golden/gru_weights.safetensors"),
        include_bytes!("../golden/gru_io.safetensors"),
    );
}

#[test]
fn lstm_matches_torch() {
    check(
        CellKind::Lstm,
        3,
        include_bytes!("../golden/lstm_weights.safetensors"),
        include_bytes!("../golden/lstm_io.safetensors"),
    );
}
