//! The fused recurrent cell steps (`torch.nn.GRUCell`, `torch.nn.LSTMCell`), each with its
//! adjoint rule.

use super::{Adjoint, Node, NodeId, Op, Tape, shape_str};
use crate::error::{RnnError, shape_err};
use crate::kernels::{add_colsum, gemm_nn, gemm_nt, gemm_tn, sigmoid, tanh};

impl Tape {
    fn check_cell(
        &self,
        op: &'static str,
        gates: usize,
        x: NodeId,
        state: NodeId,
        state_mult: usize,
        w: [NodeId; 4],
    ) -> Result<[Node; 6], RnnError> {
        let (nx, ns) = (*self.node(x)?, *self.node(state)?);
        let [w_ih, w_hh, b_ih, b_hh] =
            [*self.node(w[0])?, *self.node(w[1])?, *self.node(w[2])?, *self.node(w[3])?];
        let h = w_hh.cols;
        let want = [
            (w_ih, (gates * h, nx.cols)),
            (w_hh, (gates * h, h)),
            (b_ih, (1, gates * h)),
            (b_hh, (1, gates * h)),
            (ns, (nx.rows, state_mult * h)),
        ];
        for (n, (r, c)) in want {
            if (n.rows, n.cols) != (r, c) {
                return Err(shape_err(op, shape_str(r, c), shape_str(n.rows, n.cols)));
            }
        }
        Ok([nx, ns, w_ih, w_hh, b_ih, b_hh])
    }

    /// Fused `torch.nn.GRUCell` step on a batch: `x: [B, I]`, `h: [B, H]`,
    /// `w_ih: [3H, I]`, `w_hh: [3H, H]`, `b_ih, b_hh: [1, 3H]` (gate rows r, z, n);
    /// returns `h': [B, H]`:
    ///
    /// ```text
    /// r = σ(W_ir x + b_ir + W_hr h + b_hr)
    /// z = σ(W_iz x + b_iz + W_hz h + b_hz)
    /// n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
    /// h' = (1 - z) ⊙ n + z ⊙ h
    /// ```
    pub fn gru_step(
        &mut self,
        x: NodeId,
        h: NodeId,
        w_ih: NodeId,
        w_hh: NodeId,
        b_ih: NodeId,
        b_hh: NodeId,
    ) -> Result<NodeId, RnnError> {
        let [nx, nh, nwi, nwh, nbi, nbh] =
            self.check_cell("gru_step", 3, x, h, 1, [w_ih, w_hh, b_ih, b_hh])?;
        let (bsz, ni, hd) = (nx.rows, nx.cols, nh.cols);
        let g3 = 3 * hd;
        let bh = bsz * hd;
        let off = self.alloc(bsz, hd);
        let aux = self.alloc_saved(4 * bh);
        let Tape { vals, tmp, saved, .. } = self;
        tmp.clear();
        tmp.resize(2 * bsz * g3, 0.0);
        let (gi, gh) = tmp.split_at_mut(bsz * g3);
        let (inp, out) = vals.split_at_mut(off);
        for b in 0..bsz {
            gi[b * g3..(b + 1) * g3].copy_from_slice(&inp[nbi.range()]);
            gh[b * g3..(b + 1) * g3].copy_from_slice(&inp[nbh.range()]);
        }
        gemm_nt(gi, &inp[nx.range()], &inp[nwi.range()], bsz, g3, ni);
        gemm_nt(gh, &inp[nh.range()], &inp[nwh.range()], bsz, g3, hd);
        let hv = &inp[nh.range()];
        let hn = &mut out[..bh];
        let (r_s, rest) = saved[aux..aux + 4 * bh].split_at_mut(bh);
        let (z_s, rest) = rest.split_at_mut(bh);
        let (n_s, ghn_s) = rest.split_at_mut(bh);
        for b in 0..bsz {
            let (gib, ghb) = (&gi[b * g3..(b + 1) * g3], &gh[b * g3..(b + 1) * g3]);
            for j in 0..hd {
                let q = b * hd + j;
                let r = sigmoid(gib[j] + ghb[j]);
                let z = sigmoid(gib[hd + j] + ghb[hd + j]);
                let ghn = ghb[2 * hd + j];
                let n = tanh(gib[2 * hd + j] + r * ghn);
                hn[q] = (1.0 - z) * n + z * hv[q];
                r_s[q] = r;
                z_s[q] = z;
                n_s[q] = n;
                ghn_s[q] = ghn;
            }
        }
        let ng = [nx, nh, nwi, nwh, nbi, nbh].iter().any(|n| n.needs_grad);
        Ok(self.push_saved_node(
            Op::GruStep { x, h, w_ih, w_hh, b_ih, b_hh },
            bsz,
            hd,
            off,
            aux,
            ng,
        ))
    }

    /// Fused `torch.nn.LSTMCell` step on a batch with the packed state `s = [h | c]: [B, 2H]`,
    /// `x: [B, I]`, `w_ih: [4H, I]`, `w_hh: [4H, H]`, `b_ih, b_hh: [1, 4H]` (gate rows
    /// i, f, g, o); returns `s' = [h' | c']: [B, 2H]`:
    ///
    /// ```text
    /// (i, f, g, o) = (σ, σ, tanh, σ)(W_ih x + b_ih + W_hh h + b_hh)
    /// c' = f ⊙ c + i ⊙ g
    /// h' = o ⊙ tanh(c')
    /// ```
    pub fn lstm_step(
        &mut self,
        x: NodeId,
        s: NodeId,
        w_ih: NodeId,
        w_hh: NodeId,
        b_ih: NodeId,
        b_hh: NodeId,
    ) -> Result<NodeId, RnnError> {
        let [nx, ns, nwi, nwh, nbi, nbh] =
            self.check_cell("lstm_step", 4, x, s, 2, [w_ih, w_hh, b_ih, b_hh])?;
        let (bsz, ni, hd) = (nx.rows, nx.cols, nwh.cols);
        let g4 = 4 * hd;
        let bh = bsz * hd;
        let off = self.alloc(bsz, 2 * hd);
        let aux = self.alloc_saved(5 * bh);
        let Tape { vals, tmp, tmp2, saved: saved_arena, .. } = self;
        tmp.clear();
        tmp.resize(bsz * g4, 0.0);
        tmp2.clear();
        tmp2.resize(bh, 0.0);
        let (inp, out) = vals.split_at_mut(off);
        let sv = &inp[ns.range()];
        for b in 0..bsz {
            tmp2[b * hd..(b + 1) * hd].copy_from_slice(&sv[b * 2 * hd..b * 2 * hd + hd]);
            let row = &mut tmp[b * g4..(b + 1) * g4];
            for ((t, bi), bh_) in row.iter_mut().zip(&inp[nbi.range()]).zip(&inp[nbh.range()]) {
                *t = bi + bh_;
            }
        }
        gemm_nt(tmp, &inp[nx.range()], &inp[nwi.range()], bsz, g4, ni);
        gemm_nt(tmp, tmp2, &inp[nwh.range()], bsz, g4, hd);
        let sn = &mut out[..2 * bh];
        let saved = &mut saved_arena[aux..aux + 5 * bh];
        for b in 0..bsz {
            let a = &tmp[b * g4..(b + 1) * g4];
            for j in 0..hd {
                let q = b * hd + j;
                let i = sigmoid(a[j]);
                let f = sigmoid(a[hd + j]);
                let g = tanh(a[2 * hd + j]);
                let o = sigmoid(a[3 * hd + j]);
                let c = f * sv[b * 2 * hd + hd + j] + i * g;
                let tc = tanh(c);
                sn[b * 2 * hd + j] = o * tc;
                sn[b * 2 * hd + hd + j] = c;
                saved[q] = i;
                saved[bh + q] = f;
                saved[2 * bh + q] = g;
                saved[3 * bh + q] = o;
                saved[4 * bh + q] = tc;
            }
        }
        let ng = [nx, ns, nwi, nwh, nbi, nbh].iter().any(|n| n.needs_grad);
        Ok(self.push_saved_node(
            Op::LstmStep { x, s, w_ih, w_hh, b_ih, b_hh },
            bsz,
            2 * hd,
            off,
            aux,
            ng,
        ))
    }
}

/// The adjoint rule of [`Tape::gru_step`]: h' = (1-z) n + z h, n = tanh(a_n),
/// a_n = gi_n + r ghn, r = σ(a_r), z = σ(a_z):
///   dn = dh' (1-z), dz = dh' (h - n), dh|direct = dh' z,
///   da_n = dn (1 - n²), dr = da_n ghn, dghn = da_n r,
///   da_r = dr r (1-r), da_z = dz z (1-z);
///   Gi = [da_r, da_z, da_n], Gh = [da_r, da_z, da_n r] (rows of a batch):
///   dx += Gi W_ih, dh += Gh W_hh, dW_ih += Giᵀ x, dW_hh += Ghᵀ h,
///   db_ih += 1ᵀ Gi, db_hh += 1ᵀ Gh.
pub(super) fn backward_gru_step(
    adj: Adjoint<'_>,
    x: NodeId,
    h: NodeId,
    w_ih: NodeId,
    w_hh: NodeId,
    b_ih: NodeId,
    b_hh: NodeId,
) {
    let Adjoint { node, g, lo, nodes, vals, saved, tmp, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let (nx, nh) = (nd(x), nd(h));
    let (bsz, hd) = (nx.rows, nh.cols);
    let (g3, bh) = (3 * hd, bsz * hd);
    let sv = &saved[node.aux..node.aux + 4 * bh];
    let (r_s, z_s, n_s, ghn_s) = (&sv[..bh], &sv[bh..2 * bh], &sv[2 * bh..3 * bh], &sv[3 * bh..]);
    let hv = &vals[nh.range()];
    tmp.clear();
    tmp.resize(2 * bsz * g3, 0.0);
    let (gi, gh) = tmp.split_at_mut(bsz * g3);
    for b in 0..bsz {
        for j in 0..hd {
            let q = b * hd + j;
            let (r, z, n) = (r_s[q], z_s[q], n_s[q]);
            let dhn = g[q];
            let dn = dhn * (1.0 - z);
            let dz = dhn * (hv[q] - n);
            let dan = dn * (1.0 - n * n);
            let dar = dan * ghn_s[q] * r * (1.0 - r);
            let daz = dz * z * (1.0 - z);
            gi[b * g3 + j] = dar;
            gi[b * g3 + hd + j] = daz;
            gi[b * g3 + 2 * hd + j] = dan;
            gh[b * g3 + j] = dar;
            gh[b * g3 + hd + j] = daz;
            gh[b * g3 + 2 * hd + j] = dan * r;
        }
    }
    if nh.needs_grad {
        let dh = &mut lo[nh.range()];
        for (q, d) in dh.iter_mut().enumerate() {
            *d += g[q] * z_s[q];
        }
        gemm_nn(dh, gh, &vals[nd(w_hh).range()], bsz, hd, g3);
    }
    add_cell_grads(lo, vals, nodes, [x, w_ih, w_hh, b_ih, b_hh], gi, gh, hv);
}

/// The adjoint rule of [`Tape::lstm_step`]: c' = f c + i g, h' = o tanh(c'), gates from
/// a = W_ih x + b_ih + W_hh h + b_hh:
///   do = dh' tanh(c'), dc~ = dc' + dh' o (1 - tanh²(c')),
///   di = dc~ g, dg = dc~ i, df = dc~ c, dc += dc~ f;
///   G = [di i(1-i), df f(1-f), dg (1-g²), do o(1-o)]:
///   dx += G W_ih, dh += G W_hh, dW_ih += Gᵀ x, dW_hh += Gᵀ h, db_* += 1ᵀ G.
pub(super) fn backward_lstm_step(
    adj: Adjoint<'_>,
    x: NodeId,
    s: NodeId,
    w_ih: NodeId,
    w_hh: NodeId,
    b_ih: NodeId,
    b_hh: NodeId,
) {
    let Adjoint { node, g, lo, nodes, vals, saved, tmp, tmp2, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let (nx, ns) = (nd(x), nd(s));
    let (bsz, hd) = (nx.rows, node.cols / 2);
    let (g4, bh) = (4 * hd, bsz * hd);
    let sv = &saved[node.aux..node.aux + 5 * bh];
    let sp = &vals[ns.range()];
    tmp.clear();
    tmp.resize(bsz * g4, 0.0);
    tmp2.clear();
    tmp2.resize(2 * bh, 0.0);
    let (hprev, dhprev) = tmp2.split_at_mut(bh);
    let ds_prev_needed = ns.needs_grad;
    for b in 0..bsz {
        hprev[b * hd..(b + 1) * hd].copy_from_slice(&sp[b * 2 * hd..b * 2 * hd + hd]);
        for j in 0..hd {
            let q = b * hd + j;
            let (i, f, gg, o, tc) =
                (sv[q], sv[bh + q], sv[2 * bh + q], sv[3 * bh + q], sv[4 * bh + q]);
            let dh = g[b * 2 * hd + j];
            let dc = g[b * 2 * hd + hd + j];
            let dout = dh * tc;
            let dct = dc + dh * o * (1.0 - tc * tc);
            let c_prev = sp[b * 2 * hd + hd + j];
            let a = &mut tmp[b * g4..(b + 1) * g4];
            a[j] = dct * gg * i * (1.0 - i);
            a[hd + j] = dct * c_prev * f * (1.0 - f);
            a[2 * hd + j] = dct * i * (1.0 - gg * gg);
            a[3 * hd + j] = dout * o * (1.0 - o);
            if ds_prev_needed {
                lo[ns.off + b * 2 * hd + hd + j] += dct * f;
            }
        }
    }
    let gm = &tmp[..bsz * g4];
    if ds_prev_needed {
        gemm_nn(dhprev, gm, &vals[nd(w_hh).range()], bsz, hd, g4);
        for b in 0..bsz {
            for j in 0..hd {
                lo[ns.off + b * 2 * hd + j] += dhprev[b * hd + j];
            }
        }
    }
    add_cell_grads(lo, vals, nodes, [x, w_ih, w_hh, b_ih, b_hh], gm, gm, hprev);
}

/// The gradients of a fused cell step's input and weights from its gate gradients `gi` (input
/// side) and `gh` (hidden side, `gi` again for the LSTM), both `[B, G]`, with `h: [B, H]` the
/// previous hidden state: `dx += Gi W_ih`, `dW_ih += Giᵀ x`, `dW_hh += Ghᵀ h`,
/// `db_ih += 1ᵀ Gi`, `db_hh += 1ᵀ Gh`.
fn add_cell_grads(
    lo: &mut [f64],
    vals: &[f64],
    nodes: &[Node],
    [x, w_ih, w_hh, b_ih, b_hh]: [NodeId; 5],
    gi: &[f64],
    gh: &[f64],
    h: &[f64],
) {
    let nd = |id: NodeId| nodes[id.ix()];
    let (nx, nwi, nwh) = (nd(x), nd(w_ih), nd(w_hh));
    let (bsz, ni, hd, gates) = (nx.rows, nx.cols, nwh.cols, nwi.rows);
    if nx.needs_grad {
        gemm_nn(&mut lo[nx.range()], gi, &vals[nwi.range()], bsz, ni, gates);
    }
    if nwi.needs_grad {
        gemm_tn(&mut lo[nwi.range()], gi, &vals[nx.range()], gates, ni, bsz);
    }
    if nwh.needs_grad {
        gemm_tn(&mut lo[nwh.range()], gh, h, gates, hd, bsz);
    }
    if nd(b_ih).needs_grad {
        add_colsum(&mut lo[nd(b_ih).range()], gi, bsz, gates);
    }
    if nd(b_hh).needs_grad {
        add_colsum(&mut lo[nd(b_hh).range()], gh, bsz, gates);
    }
}
