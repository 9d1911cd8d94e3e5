//! The physics-informed RNN of `sec:pbrnn` (`eq:rnni`): sub-networks wired by signal names.
//!
//! A [`PiRnn`] is built from the `subnets` of a [`ModelFile`] (made from a network by
//! [`crate::model_file`], or read from `model.json`), so that what is trained, what is saved
//! and what PyTorch re-implements are one and the same description. It works on normalised
//! signals (`docs/formats.md` §5); wrap it in [`rnn_core::Scaled`] for physical units.

use dhs_signals::Signal;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rnn_core::{
    Cell, CellKind, Linear, ModelDims, NodeId, ParamStore, RnnError, SequenceModel, StepJacobians,
    Tangents, Tape, TrainableModel, WindowInputs, axpy, madd_rows,
};

use crate::error::PiRnnError;
use crate::model_file::{ModelFile, ModelKind, file_err};

/// Where one input of a sub-network comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Src {
    /// Entry of the extended input vector `[u | Ptot...]`.
    Ext(usize),
    /// Output `col` of sub-network `sub`, same step (`sub` is evaluated earlier).
    Sub { sub: usize, col: usize },
    /// Output `col` of sub-network `sub` at the previous step, held in delayed slot `slot`.
    Delayed { sub: usize, col: usize, slot: usize },
}

/// A run of consecutive columns of one tape node (merged sources, for fewer tape nodes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Run {
    Ext { start: usize, len: usize },
    Sub { sub: usize, start: usize, len: usize },
    Delayed { sub: usize, start: usize, len: usize },
}

/// `Ptot_<id>` in normalised units as an affine map of the normalised model inputs:
/// `Ptot_n = Σ_{j ∈ S} (σ_j / σ_t) u_n[j] + (Σ_{j ∈ S} μ_j - μ_t) / σ_t`, S = the other
/// loads' demand inputs. The f64 paths evaluate it as
/// `offset + (Σ_{j ∈ D} σ_j u_n[j] − σ_own u_n[own]) / σ_t` (D = every demand input, `own` the
/// load's own demand if it is an input): one sum shared by all loads, O(n) per step instead
/// of O(n²) on networks of many loads; the tape path of the identification sums term by term.
#[derive(Debug, Clone, PartialEq)]
struct Ptot {
    coef: Vec<f64>,
    offset: f64,
    /// 1 / σ_t.
    inv_std: f64,
    /// The input index of the load's own demand, if it is a model input.
    own: Option<usize>,
}

#[derive(Debug, Clone, PartialEq)]
struct Subnet {
    cell: Cell,
    head: Linear,
    sources: Vec<Src>,
    runs: Vec<Run>,
    state_off: usize,
    out_off: usize,
}

/// The PI-RNN: one single-layer GRU (or LSTM) with a linear head per sub-network, evaluated
/// in the order of `model.json`'s `subnets` inside each step.
///
/// # State order (as a [`SequenceModel`])
///
/// `x = [x^[1] | … | x^[n_RNN] | δ]`: the sub-networks' cell states in evaluation order
/// (`h`, or `[h | c]` for the LSTM; for AROMA loads 1-5, then return), then one entry per
/// distinct delayed signal (the previous step's value of a delayed input, zero before the
/// first step; none for an acyclic reduced graph such as AROMA's).
///
/// # Jacobians
///
/// Per step, for each sub-network s in order, with `M = ∂(·)/∂[x | u]` rows:
/// `M(u_s) = rows of the sources` (unit rows for model inputs, the affine `Ptot` rows, rows
/// of earlier outputs, unit rows of delayed slots), `M(x_s') = Js_s E_s + Jx_s M(u_s)`,
/// `M(y_s) = W_s M(h_s')`; then `[A | B] = M(x')` and `[C | D] = M(y)`.
#[derive(Debug, Clone, PartialEq)]
pub struct PiRnn {
    kind: CellKind,
    params: ParamStore,
    subnets: Vec<Subnet>,
    n_u: usize,
    ptot: Vec<Ptot>,
    /// σ_j of every demand input j that some Ptot sums (0 elsewhere).
    demand_std: Vec<f64>,
    /// `(sub, col)` of each delayed slot.
    delayed: Vec<(usize, usize)>,
    /// Flat index into the concatenated sub-network outputs of each model output.
    out_map: Vec<usize>,
    out_runs: Vec<Run>,
    n_cell_x: usize,
    total_out: usize,
}

fn merge_runs(sources: &[Src]) -> Vec<Run> {
    let mut runs: Vec<Run> = Vec::new();
    for &s in sources {
        let next = match s {
            Src::Ext(i) => Run::Ext { start: i, len: 1 },
            Src::Sub { sub, col } => Run::Sub { sub, start: col, len: 1 },
            Src::Delayed { sub, col, .. } => Run::Delayed { sub, start: col, len: 1 },
        };
        let merged = match (runs.last_mut(), next) {
            (Some(Run::Ext { start, len }), Run::Ext { start: s2, .. }) if *start + *len == s2 => {
                *len += 1;
                true
            }
            (Some(Run::Sub { sub, start, len }), Run::Sub { sub: b, start: s2, .. })
            | (Some(Run::Delayed { sub, start, len }), Run::Delayed { sub: b, start: s2, .. })
                if *sub == b && *start + *len == s2 =>
            {
                *len += 1;
                true
            }
            _ => false,
        };
        if !merged {
            runs.push(next);
        }
    }
    runs
}

impl PiRnn {
    /// Builds the wiring of a PI model (`kind` pi_gru or pi_lstm) from its `model.json`
    /// description, with zero parameters. The statistics in `signals` define the `Ptot`
    /// maps, so they must be final.
    pub fn from_file(file: &ModelFile) -> Result<PiRnn, PiRnnError> {
        let kind = match file.kind() {
            ModelKind::PiGru => CellKind::Gru,
            ModelKind::PiLstm => CellKind::Lstm,
            other => return Err(file_err("kind", format!("{other:?} is not a PI model"))),
        };
        file.validate()?;
        let n_u = file.inputs.len();
        let wiring = |prefix: &str, input: &str, reason: String| PiRnnError::Wiring {
            prefix: prefix.to_string(),
            input: input.to_string(),
            reason,
        };
        let producer = |name: &str| -> Option<(usize, usize)> {
            file.subnets()
                .iter()
                .enumerate()
                .find_map(|(t, sp)| sp.outputs.iter().position(|o| o == name).map(|c| (t, c)))
        };
        let stat = |prefix: &str, name: &str| -> Result<[f64; 2], PiRnnError> {
            file.signals
                .get(name)
                .copied()
                .ok_or_else(|| wiring(prefix, name, "no statistics in `signals`".into()))
        };
        // Every output is produced once.
        let mut seen: Vec<&str> = Vec::new();
        for sp in file.subnets() {
            for o in &sp.outputs {
                if seen.contains(&o.as_str()) || file.inputs.contains(o) {
                    return Err(wiring(&sp.prefix, o, "produced twice".into()));
                }
                seen.push(o);
                stat(&sp.prefix, o)?;
            }
            if sp.layers != 1 {
                return Err(wiring(&sp.prefix, "layers", format!("{} layers, need 1", sp.layers)));
            }
            if sp.outputs.is_empty() || sp.inputs.is_empty() {
                return Err(wiring(&sp.prefix, "", "needs inputs and outputs".into()));
            }
            if !sp.loads.is_empty() {
                // All three signals of every member, or their supply temperatures only (the
                // members' substations being sub-networks of their own).
                let want: Vec<String> = sp
                    .loads
                    .iter()
                    .flat_map(|&id| Signal::load_outputs(id))
                    .map(|s| s.to_string())
                    .collect();
                let ts: Vec<String> =
                    sp.loads.iter().map(|&id| Signal::Ts(id).to_string()).collect();
                if sp.outputs != want && sp.outputs != ts {
                    return Err(wiring(
                        &sp.prefix,
                        "loads",
                        format!("loads {:?} need the outputs {want:?} or {ts:?}", sp.loads),
                    ));
                }
            }
        }
        let mut params = ParamStore::new();
        let mut subnets = Vec::with_capacity(file.subnets().len());
        let mut ptot_names: Vec<String> = Vec::new();
        let mut ptot = Vec::new();
        let mut demand_std = vec![0.0; n_u];
        let mut delayed: Vec<(usize, usize)> = Vec::new();
        let (mut state_off, mut out_off) = (0, 0);
        for (s, sp) in file.subnets().iter().enumerate() {
            for d in &sp.delayed_inputs {
                if !sp.inputs.contains(d) {
                    return Err(wiring(&sp.prefix, d, "delayed but not an input".into()));
                }
            }
            let mut sources = Vec::with_capacity(sp.inputs.len());
            for name in &sp.inputs {
                let src = if sp.delayed_inputs.contains(name) {
                    let (sub, col) = producer(name).ok_or_else(|| {
                        wiring(&sp.prefix, name, "delayed input is no sub-network output".into())
                    })?;
                    let slot = match delayed.iter().position(|&d| d == (sub, col)) {
                        Some(p) => p,
                        None => {
                            delayed.push((sub, col));
                            delayed.len() - 1
                        }
                    };
                    Src::Delayed { sub, col, slot }
                } else if let Some(i) = file.inputs.iter().position(|n| n == name) {
                    Src::Ext(i)
                } else if let Some(Signal::Ptot(id)) = Signal::parse(name) {
                    let k = match ptot_names.iter().position(|n| n == name) {
                        Some(k) => k,
                        None => {
                            let [mt, st] = stat(&sp.prefix, name)?;
                            let mut coef = vec![0.0; n_u];
                            let mut offset = -mt / st;
                            let mut any = false;
                            for (j, inp) in file.inputs.iter().enumerate() {
                                if Signal::demand_id(inp).is_some_and(|other| other != id) {
                                    let [mj, sj] = stat(&sp.prefix, inp)?;
                                    coef[j] = sj / st;
                                    demand_std[j] = sj;
                                    offset += mj / st;
                                    any = true;
                                }
                            }
                            if !any {
                                return Err(wiring(
                                    &sp.prefix,
                                    name,
                                    "no other demand input to sum".into(),
                                ));
                            }
                            ptot_names.push(name.clone());
                            let own =
                                file.inputs.iter().position(|n| Signal::demand_id(n) == Some(id));
                            ptot.push(Ptot { coef, offset, inv_std: 1.0 / st, own });
                            ptot.len() - 1
                        }
                    };
                    Src::Ext(n_u + k)
                } else if let Some((sub, col)) = producer(name) {
                    if sub >= s {
                        return Err(wiring(
                            &sp.prefix,
                            name,
                            "produced by a later sub-network; list it in `delayed_inputs`".into(),
                        ));
                    }
                    Src::Sub { sub, col }
                } else {
                    return Err(wiring(
                        &sp.prefix,
                        name,
                        "neither a model input, a `Ptot_<id>` nor a sub-network output".into(),
                    ));
                };
                sources.push(src);
            }
            let cell = Cell::new(
                kind,
                &mut params,
                &format!("{}{}", sp.prefix, kind.prefix()),
                0,
                sp.inputs.len(),
                sp.hidden,
            )?;
            let head = Linear::new(
                &mut params,
                &format!("{}head.", sp.prefix),
                sp.hidden,
                sp.outputs.len(),
            )?;
            let runs = merge_runs(&sources);
            let st = cell.state_size();
            subnets.push(Subnet { cell, head, sources, runs, state_off, out_off });
            state_off += st;
            out_off += sp.outputs.len();
        }
        let mut out_map = Vec::with_capacity(file.outputs.len());
        let mut out_src = Vec::with_capacity(file.outputs.len());
        for name in &file.outputs {
            let (sub, col) = producer(name).ok_or_else(|| {
                wiring("(model)", name, "model output produced by no sub-network".into())
            })?;
            out_map.push(subnets[sub].out_off + col);
            out_src.push(Src::Sub { sub, col });
        }
        Ok(PiRnn {
            kind,
            params,
            subnets,
            n_u,
            ptot,
            demand_std,
            delayed,
            out_map,
            out_runs: merge_runs(&out_src),
            n_cell_x: state_off,
            total_out: out_off,
        })
    }

    /// PyTorch's default initialisation drawn from `ChaCha8Rng::seed_from_u64(seed)`:
    /// sub-networks in evaluation order, each cell then its head.
    pub fn init(&mut self, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for s in &self.subnets {
            s.cell.init_pytorch(&mut self.params, &mut rng);
            s.head.init_pytorch(&mut self.params, &mut rng);
        }
    }

    /// GRU or LSTM sub-networks.
    pub fn cell_kind(&self) -> CellKind {
        self.kind
    }

    /// Number of sub-networks.
    pub fn n_subnets(&self) -> usize {
        self.subnets.len()
    }

    /// The state range of sub-network `s` (evaluation order) within the model state.
    pub fn state_range(&self, s: usize) -> std::ops::Range<usize> {
        let sub = &self.subnets[s];
        sub.state_off..sub.state_off + sub.cell.state_size()
    }

    /// Number of delayed-signal state entries (zero for an acyclic reduced graph).
    pub fn n_delayed(&self) -> usize {
        self.delayed.len()
    }

    /// Writes the input vector of sub-network `s` (normalised units) into `dst`: entries of
    /// the extended inputs `ext`, outputs `outs` of the sub-networks evaluated earlier in this
    /// step (concatenated), or delayed slots of the state `x`.
    fn gather(&self, s: usize, ext: &[f64], outs: &[f64], x: &[f64], dst: &mut [f64]) {
        for (d, src) in dst.iter_mut().zip(&self.subnets[s].sources) {
            *d = match *src {
                Src::Ext(i) => ext[i],
                Src::Sub { sub, col } => outs[self.subnets[sub].out_off + col],
                Src::Delayed { slot, .. } => x[self.n_cell_x + slot],
            };
        }
    }

    /// One step of sub-network `s` on its gathered inputs `uin`: its cell from its slice of
    /// `x` into its slice of `x_next`, and its head from the new hidden state into its slice
    /// of the step's outputs `outs`.
    fn step_subnet(
        &self,
        s: usize,
        uin: &[f64],
        x: &[f64],
        x_next: &mut [f64],
        outs: &mut [f64],
        scratch: &mut [f64],
    ) {
        let sub = &self.subnets[s];
        let r = self.state_range(s);
        sub.cell.step(&self.params, uin, &x[r.clone()], &mut x_next[r.clone()], scratch);
        let h = sub.cell.hidden_size();
        let n_out = sub.head.output_size();
        sub.head.forward(
            &self.params,
            &x_next[r.start..r.start + h],
            &mut outs[sub.out_off..sub.out_off + n_out],
        );
    }

    /// The extended inputs [u, Ptot...] of the f64 paths (the shared-sum form of [`Ptot`]).
    fn fill_ext(&self, u: &[f64], ext: &mut [f64]) {
        ext[..self.n_u].copy_from_slice(u);
        let total: f64 = self.demand_std.iter().zip(u).map(|(s, v)| s * v).sum();
        for (k, p) in self.ptot.iter().enumerate() {
            let own = p.own.map_or(0.0, |o| self.demand_std[o] * u[o]);
            ext[self.n_u + k] = p.offset + p.inv_std * (total - own);
        }
    }

    /// The extended inputs of the tape path: every Ptot summed term by term.
    fn fill_ext_terms(&self, u: &[f64], ext: &mut [f64]) {
        ext[..self.n_u].copy_from_slice(u);
        for (k, p) in self.ptot.iter().enumerate() {
            ext[self.n_u + k] = p.offset + p.coef.iter().zip(u).map(|(c, v)| c * v).sum::<f64>();
        }
    }

    /// Runs one step (normalised units) and returns the input vector each sub-network saw,
    /// in evaluation order. Allocates; for tests and inspection of the wiring.
    pub fn subnet_inputs(&self, x: &[f64], u: &[f64]) -> Vec<Vec<f64>> {
        let d = SequenceModel::dims(self);
        assert_eq!(x.len(), d.n_x, "subnet_inputs: x length");
        assert_eq!(u.len(), d.n_u, "subnet_inputs: u length");
        let mut ext = vec![0.0; self.n_u + self.ptot.len()];
        self.fill_ext(u, &mut ext);
        let mut outs = vec![0.0; self.total_out];
        let mut x_next = vec![0.0; d.n_x];
        let mut scratch = vec![0.0; self.cell_scratch()];
        let mut res = Vec::with_capacity(self.subnets.len());
        for (s, sub) in self.subnets.iter().enumerate() {
            let mut uin = vec![0.0; sub.sources.len()];
            self.gather(s, &ext, &outs, x, &mut uin);
            self.step_subnet(s, &uin, x, &mut x_next, &mut outs, &mut scratch);
            res.push(uin);
        }
        res
    }

    fn cell_scratch(&self) -> usize {
        self.subnets.iter().map(|s| s.cell.scratch_len()).max().unwrap_or(0)
    }

    fn max_in(&self) -> usize {
        self.subnets.iter().map(|s| s.sources.len()).max().unwrap_or(0)
    }

    fn ext_len(&self) -> usize {
        self.n_u + self.ptot.len()
    }

    fn step_scratch_len(&self) -> usize {
        self.ext_len() + self.total_out + self.max_in() + self.cell_scratch()
    }

    fn run_node(
        &self,
        tape: &mut Tape,
        run: Run,
        ext: NodeId,
        cur: &[Option<NodeId>],
        prev: &[NodeId],
    ) -> Result<NodeId, RnnError> {
        let (node, start, len) = match run {
            Run::Ext { start, len } => (ext, start, len),
            Run::Sub { sub, start, len } => {
                (cur[sub].expect("wiring: producer evaluated earlier"), start, len)
            }
            Run::Delayed { sub, start, len } => (prev[sub], start, len),
        };
        if start == 0 && tape.shape(node).1 == len {
            Ok(node)
        } else {
            tape.slice(node, start, len)
        }
    }
}

impl TrainableModel for PiRnn {
    fn n_inputs(&self) -> usize {
        self.n_u
    }

    fn n_outputs(&self) -> usize {
        self.out_map.len()
    }

    fn params(&self) -> &ParamStore {
        &self.params
    }

    fn params_mut(&mut self) -> &mut ParamStore {
        &mut self.params
    }

    fn forward_window(
        &self,
        tape: &mut Tape,
        window: &WindowInputs<'_>,
        outputs: &mut Vec<NodeId>,
    ) -> Result<(), RnnError> {
        window.check(self.n_u)?;
        let bsz = window.batch();
        let n_ext = self.ext_len();
        let mut states: Vec<NodeId> =
            self.subnets.iter().map(|s| tape.zeros(bsz, s.cell.state_size())).collect();
        let mut prev: Vec<NodeId> =
            self.subnets.iter().map(|s| tape.zeros(bsz, s.head.output_size())).collect();
        let mut cur: Vec<Option<NodeId>> = vec![None; self.subnets.len()];
        let mut ext_buf = vec![0.0; bsz * n_ext];
        let mut parts: Vec<NodeId> = Vec::new();
        outputs.clear();
        for k in 0..window.steps() {
            let uk = window.step(k);
            for b in 0..bsz {
                self.fill_ext_terms(
                    &uk[b * self.n_u..(b + 1) * self.n_u],
                    &mut ext_buf[b * n_ext..(b + 1) * n_ext],
                );
            }
            let ext = tape.constant(bsz, n_ext, &ext_buf)?;
            cur.iter_mut().for_each(|c| *c = None);
            for (s, sub) in self.subnets.iter().enumerate() {
                parts.clear();
                for &run in &sub.runs {
                    parts.push(self.run_node(tape, run, ext, &cur, &prev)?);
                }
                let inp = if parts.len() == 1 { parts[0] } else { tape.concat(&parts)? };
                states[s] = sub.cell.step_tape(tape, inp, states[s])?;
                let h = sub.cell.output_tape(tape, states[s])?;
                cur[s] = Some(sub.head.forward_tape(tape, h)?);
            }
            parts.clear();
            for &run in &self.out_runs {
                parts.push(self.run_node(tape, run, ext, &cur, &prev)?);
            }
            outputs.push(if parts.len() == 1 { parts[0] } else { tape.concat(&parts)? });
            for (p, c) in prev.iter_mut().zip(&cur) {
                *p = c.expect("every sub-network evaluated");
            }
        }
        Ok(())
    }
}

impl SequenceModel for PiRnn {
    fn dims(&self) -> ModelDims {
        ModelDims {
            n_x: self.n_cell_x + self.delayed.len(),
            n_u: self.n_u,
            n_y: self.out_map.len(),
        }
    }

    fn scratch_len(&self) -> usize {
        let d = SequenceModel::dims(self);
        let ncol = d.n_x + d.n_u;
        self.forward_rows_len(ncol) + d.n_x * ncol
    }

    fn tangent_scratch_len(&self, width: usize) -> usize {
        self.forward_rows_len(width)
    }

    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], scratch: &mut [f64]) {
        let d = SequenceModel::dims(self);
        assert_eq!(x.len(), d.n_x, "PiRnn::step: x length");
        assert_eq!(u.len(), d.n_u, "PiRnn::step: u length");
        assert_eq!(y.len(), d.n_y, "PiRnn::step: y length");
        let (ext, rest) = scratch.split_at_mut(self.ext_len());
        let (outs, rest) = rest.split_at_mut(self.total_out);
        let (uin, cs) = rest.split_at_mut(self.max_in());
        self.fill_ext(u, ext);
        for (s, sub) in self.subnets.iter().enumerate() {
            let uin = &mut uin[..sub.sources.len()];
            self.gather(s, ext, outs, x, uin);
            self.step_subnet(s, uin, x, x_next, outs, cs);
        }
        for (slot, &(sub, col)) in self.delayed.iter().enumerate() {
            x_next[self.n_cell_x + slot] = outs[self.subnets[sub].out_off + col];
        }
        for (yj, &m) in y.iter_mut().zip(&self.out_map) {
            *yj = outs[m];
        }
    }

    fn step_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        jac: &mut StepJacobians,
        scratch: &mut [f64],
    ) {
        let d = SequenceModel::dims(self);
        let ncol = d.n_x + d.n_u;
        let (dxn, rest) = scratch.split_at_mut(d.n_x * ncol);
        let dout = self.forward_rows(x, u, x_next, y, Seed::Identity, ncol, dxn, rest);
        for i in 0..d.n_x {
            for j in 0..d.n_x {
                jac.a[(i, j)] = dxn[i * ncol + j];
            }
            for j in 0..d.n_u {
                jac.b[(i, j)] = dxn[i * ncol + d.n_x + j];
            }
        }
        for (o, &m) in self.out_map.iter().enumerate() {
            for j in 0..d.n_x {
                jac.c[(o, j)] = dout[m * ncol + j];
            }
            for j in 0..d.n_u {
                jac.d[(o, j)] = dout[m * ncol + d.n_x + j];
            }
        }
    }

    fn step_tangents(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        tan: Tangents<'_>,
        scratch: &mut [f64],
    ) {
        tan.check(SequenceModel::dims(self));
        let w = tan.width;
        let seed = Seed::Directions { dx: tan.dx, du: tan.du };
        let dout = self.forward_rows(x, u, x_next, y, seed, w, tan.dx_next, scratch);
        for (row, &m) in tan.dy.chunks_exact_mut(w).zip(&self.out_map) {
            row.copy_from_slice(&dout[m * w..(m + 1) * w]);
        }
    }
}

/// The seed of [`PiRnn::forward_rows`]: unit directions (every column of x and u, for the
/// Jacobians) or given ones.
#[derive(Clone, Copy)]
enum Seed<'a> {
    /// `ncol = n_x + n_u` directions [I 0; 0 I].
    Identity,
    /// `ncol` directions: dx (n_x × ncol) and du (n_u × ncol), row-major.
    Directions { dx: &'a [f64], du: &'a [f64] },
}

impl PiRnn {
    /// The largest local Jacobians of a sub-network cell: (state × inputs, state × state).
    fn cell_jacobian_lens(&self) -> (usize, usize) {
        self.subnets.iter().fold((0, 0), |(jx, js), s| {
            let st = s.cell.state_size();
            (jx.max(st * s.sources.len()), js.max(st * st))
        })
    }

    /// Scratch of [`PiRnn::forward_rows`] with `ncol` directions.
    fn forward_rows_len(&self, ncol: usize) -> usize {
        let (jx, js) = self.cell_jacobian_lens();
        let rows = self.ext_len() + 1 + self.total_out + self.max_in();
        self.step_scratch_len() + jx + js + rows * ncol
    }

    /// Forward-mode directional derivatives of one step along `ncol` directions: the step's
    /// `x_next` and `y`, the directions of the next state in `dxn` (n_x × ncol, row-major),
    /// and returns those of every sub-network output (`total_out` × ncol, in `scratch`).
    ///
    /// Sub-network by sub-network in evaluation order, with M(·) the direction rows of a
    /// signal: M(u_s) gathered from the extended inputs (unit or given rows of u, affine rows
    /// of Ptot), the outputs of the sub-networks evaluated before and the delayed slots of x;
    /// M(x_s') = Js M(x_s) + Jx M(u_s) from the cell's step Jacobians; M(y_s) = W M(h_s').
    /// Only the rows a sub-network touches are visited, so the cost is the sum over the
    /// sub-networks of their local Jacobian sizes times `ncol`.
    #[allow(clippy::too_many_arguments)] // slices in, slices out: the allocation-free hot path
    fn forward_rows<'s>(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        seed: Seed<'_>,
        ncol: usize,
        dxn: &mut [f64],
        scratch: &'s mut [f64],
    ) -> &'s [f64] {
        let d = SequenceModel::dims(self);
        assert_eq!(x.len(), d.n_x, "PiRnn::forward_rows: x length");
        assert_eq!(u.len(), d.n_u, "PiRnn::forward_rows: u length");
        assert_eq!(y.len(), d.n_y, "PiRnn::forward_rows: y length");
        assert_eq!(dxn.len(), d.n_x * ncol, "PiRnn::forward_rows: dxn length");
        let n_ext = self.ext_len();
        let (ext, rest) = scratch.split_at_mut(n_ext);
        let (outs, rest) = rest.split_at_mut(self.total_out);
        let (uin, rest) = rest.split_at_mut(self.max_in());
        let (cs, rest) = rest.split_at_mut(self.cell_scratch());
        let (jx_len, js_len) = self.cell_jacobian_lens();
        let (jxb, rest) = rest.split_at_mut(jx_len);
        let (jsb, rest) = rest.split_at_mut(js_len);
        // The rows of the extended inputs, and one for the shared sum of the Ptot rows.
        let (dext, rest) = rest.split_at_mut((n_ext + 1) * ncol);
        let (dout, rest) = rest.split_at_mut(self.total_out * ncol);
        let din = &mut rest[..self.max_in() * ncol];
        self.fill_ext(u, ext);
        // Rows of the extended inputs: the rows of u, then the affine rows of Ptot.
        dext.fill(0.0);
        match seed {
            Seed::Identity => {
                for i in 0..self.n_u {
                    dext[i * ncol + d.n_x + i] = 1.0;
                }
                for (k, p) in self.ptot.iter().enumerate() {
                    let row = &mut dext[(self.n_u + k) * ncol..(self.n_u + k + 1) * ncol];
                    row[d.n_x..].copy_from_slice(&p.coef);
                }
            }
            Seed::Directions { du, .. } => {
                let (du_rows, rest) = dext.split_at_mut(self.n_u * ncol);
                let (ptot_rows, total) = rest.split_at_mut(self.ptot.len() * ncol);
                du_rows.copy_from_slice(du);
                // The directions of the shared sum, then of each Ptot.
                let total = &mut total[..ncol];
                total.fill(0.0);
                for (&s, du_j) in self.demand_std.iter().zip(du.chunks_exact(ncol)) {
                    axpy(s, du_j, total);
                }
                for (p, row) in self.ptot.iter().zip(ptot_rows.chunks_exact_mut(ncol)) {
                    row.copy_from_slice(total);
                    if let Some(o) = p.own {
                        axpy(-self.demand_std[o], &du[o * ncol..(o + 1) * ncol], row);
                    }
                    row.iter_mut().for_each(|v| *v *= p.inv_std);
                }
            }
        }
        let x_row = |i: usize, row: &mut [f64]| match seed {
            Seed::Identity => {
                row.fill(0.0);
                row[i] = 1.0;
            }
            Seed::Directions { dx, .. } => row.copy_from_slice(&dx[i * ncol..(i + 1) * ncol]),
        };
        for (s, sub) in self.subnets.iter().enumerate() {
            let ni = sub.sources.len();
            let st = sub.cell.state_size();
            let h = sub.cell.hidden_size();
            let n_out = sub.head.output_size();
            let uin = &mut uin[..ni];
            self.gather(s, ext, outs, x, uin);
            // M(u_s): the rows of the sources.
            let din = &mut din[..ni * ncol];
            for (i, src) in sub.sources.iter().enumerate() {
                let row = &mut din[i * ncol..(i + 1) * ncol];
                match *src {
                    Src::Ext(e) => row.copy_from_slice(&dext[e * ncol..(e + 1) * ncol]),
                    Src::Sub { sub: t, col } => {
                        let o = self.subnets[t].out_off + col;
                        row.copy_from_slice(&dout[o * ncol..(o + 1) * ncol]);
                    }
                    Src::Delayed { slot, .. } => x_row(self.n_cell_x + slot, row),
                }
            }
            let r = self.state_range(s);
            let (jx, js) = (&mut jxb[..st * ni], &mut jsb[..st * st]);
            sub.cell.step_jacobians(
                &self.params,
                uin,
                &x[r.clone()],
                &mut x_next[r.clone()],
                jx,
                js,
                cs,
            );
            // M(x_s') = Js M(x_s) + Jx M(u_s).
            let block = &mut dxn[r.start * ncol..r.end * ncol];
            block.fill(0.0);
            match seed {
                Seed::Identity => {
                    for (i, row) in block.chunks_exact_mut(ncol).enumerate() {
                        row[r.clone()].copy_from_slice(&js[i * st..(i + 1) * st]);
                    }
                }
                Seed::Directions { dx, .. } => {
                    madd_rows(block, js, &dx[r.start * ncol..r.end * ncol], ncol);
                }
            }
            madd_rows(block, jx, din, ncol);
            sub.head.forward(
                &self.params,
                &x_next[r.start..r.start + h],
                &mut outs[sub.out_off..sub.out_off + n_out],
            );
            // M(y_s) = W M(h_s').
            let w = sub.head.weight(&self.params);
            let rows = &mut dout[sub.out_off * ncol..(sub.out_off + n_out) * ncol];
            rows.fill(0.0);
            madd_rows(rows, &w[..n_out * h], &dxn[r.start * ncol..(r.start + h) * ncol], ncol);
        }
        for (slot, &(sub, col)) in self.delayed.iter().enumerate() {
            let o = self.subnets[sub].out_off + col;
            x_next[self.n_cell_x + slot] = outs[o];
            let i = self.n_cell_x + slot;
            let (dst, src) = (i * ncol, o * ncol);
            dxn[dst..dst + ncol].copy_from_slice(&dout[src..src + ncol]);
        }
        for (yj, &m) in y.iter_mut().zip(&self.out_map) {
            *yj = outs[m];
        }
        dout
    }
}
