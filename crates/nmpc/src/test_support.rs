//! Test support (feature `test-support`, and this crate's own tests): seeded models that
//! implement [`SequenceModel`] with analytic Jacobians, the anchor's synthetic scenario, and the
//! bench bodies. Not part of the controller's API.
//!
//! The GRU models here are stand-ins written for the controller's tests and benches; they
//! should be replaced by `rnn-core`'s GRU and `pi-rnn`'s PI-GRU once those land.
//!
//! - [`LinearModel`]: `x+ = A x + B u + e`, `y = C x + D u + f` (known-optimum tests).
//! - [`WiredGru`]: sub-networks with PyTorch GRU cells (`torch.nn.GRU` gate order r, z, n)
//!   and linear read-outs, wired by signal sources: a stacked GRU ([`WiredGru::stacked`]) or
//!   the AROMA PI-GRU of `casadi_nmpc.py` ([`WiredGru::aroma_pigru`]). Inputs and outputs are
//!   normalised as in the anchor (`(u − umu)/usd`, `y = ysd ⊙ head + ymu`).

use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{ModelDims, SequenceModel, StepJacobians};

use crate::config::{NmpcConfig, SignalMap};
use crate::controller::{Controller, SolveReport};
use crate::problem::SolveInput;
use crate::qp::QpOutcome;

/// An affine state-space model `x+ = A x + B u + e`, `y = C x + D u + f`.
#[derive(Debug, Clone)]
pub struct LinearModel {
    /// A, n_x × n_x.
    pub a: Mat<f64>,
    /// B, n_x × n_u.
    pub b: Mat<f64>,
    /// C, n_y × n_x.
    pub c: Mat<f64>,
    /// D, n_y × n_u.
    pub d: Mat<f64>,
    /// State offset e, length n_x.
    pub e: Vec<f64>,
    /// Output offset f, length n_y.
    pub f: Vec<f64>,
}

impl SequenceModel for LinearModel {
    fn dims(&self) -> ModelDims {
        ModelDims { n_x: self.a.nrows(), n_u: self.b.ncols(), n_y: self.c.nrows() }
    }
    fn scratch_len(&self) -> usize {
        0
    }
    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], _scratch: &mut [f64]) {
        let d = self.dims();
        for i in 0..d.n_x {
            let mut acc = self.e[i];
            for j in 0..d.n_x {
                acc += self.a[(i, j)] * x[j];
            }
            for j in 0..d.n_u {
                acc += self.b[(i, j)] * u[j];
            }
            x_next[i] = acc;
        }
        for i in 0..d.n_y {
            let mut acc = self.f[i];
            for j in 0..d.n_x {
                acc += self.c[(i, j)] * x[j];
            }
            for j in 0..d.n_u {
                acc += self.d[(i, j)] * u[j];
            }
            y[i] = acc;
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
        self.step(x, u, x_next, y, scratch);
        jac.a.copy_from(&self.a);
        jac.b.copy_from(&self.b);
        jac.c.copy_from(&self.c);
        jac.d.copy_from(&self.d);
    }
}

/// Where a sub-network input comes from (all values normalised).
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// A linear combination Σ c · u_norm[j] of the normalised model inputs.
    Input(Vec<(usize, f64)>),
    /// Element `idx` of the new hidden state of an earlier sub-network.
    Hidden {
        /// Sub-network.
        net: usize,
        /// Element.
        idx: usize,
    },
    /// Row `row` of the read-out of an earlier sub-network.
    Head {
        /// Sub-network.
        net: usize,
        /// Row.
        row: usize,
    },
}

/// One GRU sub-network with its read-out.
#[derive(Debug, Clone)]
struct GruNet {
    nx: usize,
    n_in: usize,
    n_head: usize,
    /// W_ih, 3nx × n_in row-major (gates r, z, n).
    wi: Vec<f64>,
    /// W_hh, 3nx × nx row-major.
    wh: Vec<f64>,
    bi: Vec<f64>,
    bh: Vec<f64>,
    /// Read-out, n_head × nx row-major (no bias, as in the anchor).
    wo: Vec<f64>,
    inputs: Vec<Source>,
    /// Offset of the net's state in x.
    x_off: usize,
    /// Offset of the net's region in the scratch.
    s_off: usize,
}

// Offsets within a net's scratch region.
impl GruNet {
    fn o_h(&self) -> usize {
        0
    }
    fn o_head(&self) -> usize {
        self.nx
    }
    fn o_in(&self) -> usize {
        self.nx + self.n_head
    }
    fn o_r(&self) -> usize {
        self.o_in() + self.n_in
    }
    fn o_z(&self) -> usize {
        self.o_r() + self.nx
    }
    fn o_n(&self) -> usize {
        self.o_z() + self.nx
    }
    fn o_ghn(&self) -> usize {
        self.o_n() + self.nx
    }
    fn o_din(&self) -> usize {
        self.o_ghn() + self.nx
    }
    fn o_t(&self, nz: usize) -> usize {
        self.o_din() + self.n_in * nz
    }
    fn o_dh(&self, nz: usize) -> usize {
        self.o_t(nz) + 3 * self.nx * nz
    }
    fn o_dhead(&self, nz: usize) -> usize {
        self.o_dh(nz) + self.nx * nz
    }
    fn len(&self, nz: usize) -> usize {
        self.o_dhead(nz) + self.n_head * nz
    }
}

/// GRU sub-networks wired by [`Source`]s, evaluated in order within each step; the state is the
/// concatenation of the sub-networks' hidden states.
#[derive(Debug, Clone)]
pub struct WiredGru {
    nets: Vec<GruNet>,
    n_x: usize,
    n_u: usize,
    /// Output j is row `outputs[j].1` of the read-out of net `outputs[j].0`.
    outputs: Vec<(usize, usize)>,
    umu: Vec<f64>,
    usd: Vec<f64>,
    ymu: Vec<f64>,
    ysd: Vec<f64>,
    scratch_len: usize,
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn uniform(rng: &mut ChaCha8Rng, k: f64, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-k..k)).collect()
}

/// The anchor's normalisation for `n` loads: (umu, usd, ymu, ysd).
fn anchor_normalisation(n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut umu = vec![75.0];
    let mut usd = vec![5.0];
    let mut ymu = vec![50.0, 30.0];
    let mut ysd = vec![5.0, 5.0];
    for _ in 0..n {
        umu.push(800.0);
        usd.push(300.0);
        ymu.extend([75.0, 45.0, 6.0]);
        ysd.extend([5.0, 3.0, 1.5]);
    }
    (umu, usd, ymu, ysd)
}

/// The AROMA upstream map of `casadi_nmpc.py`: load i takes the supply temperatures of these
/// (0 = the station's T0s, j >= 1 = load j).
const AROMA_UP: [&[usize]; 5] = [&[0], &[0], &[1], &[2, 3], &[2, 3]];

impl WiredGru {
    /// Builds the model from (hidden size, inputs, read-out rows) per sub-network, drawing the
    /// weights in the anchor's order (per net W_ih, W_hh, b_ih, b_hh, then its read-out if it
    /// has one) from `draw(len, k)`.
    fn build(
        specs: Vec<(usize, Vec<Source>, usize)>,
        n_u: usize,
        outputs: Vec<(usize, usize)>,
        norm: (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>),
        draw: &mut dyn FnMut(usize, f64) -> Option<Vec<f64>>,
    ) -> Option<WiredGru> {
        let n_x: usize = specs.iter().map(|s| s.0).sum();
        let nz = n_x + n_u;
        let mut nets = Vec::new();
        let mut x_off = 0;
        let mut s_off = n_u;
        let mut take = |len: usize, k: f64| draw(len, k).filter(|v| v.len() == len);
        for (nx, inputs, n_head) in specs {
            let n_in = inputs.len();
            let k = 0.5 / (nx as f64).sqrt();
            let wi = take(3 * nx * n_in, k)?;
            let wh = take(3 * nx * nx, k)?;
            let bi = take(3 * nx, k)?;
            let bh = take(3 * nx, k)?;
            let wo = if n_head > 0 { take(n_head * nx, 0.5)? } else { Vec::new() };
            let net = GruNet { nx, n_in, n_head, wi, wh, bi, bh, wo, inputs, x_off, s_off };
            x_off += nx;
            s_off += net.len(nz);
            nets.push(net);
        }
        let (umu, usd, ymu, ysd) = norm;
        Some(WiredGru { nets, n_x, n_u, outputs, umu, usd, ymu, ysd, scratch_len: s_off })
    }

    /// The anchor's random weights: GRU weights and biases U(−k, k), k = 0.5/√nx, read-out
    /// U(−0.5, 0.5), from a seeded ChaCha8 stream.
    fn random_draw(seed: u64) -> impl FnMut(usize, f64) -> Option<Vec<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        move |len, k| Some(uniform(&mut rng, k, len))
    }

    /// Weights given as flat row-major arrays in the anchor's draw order.
    fn array_draw(arrays: Vec<Vec<f64>>) -> impl FnMut(usize, f64) -> Option<Vec<f64>> {
        let mut it = arrays.into_iter();
        move |_, _| it.next()
    }

    /// A stacked GRU (`torch.nn.GRU` with `num_layers = sizes.len()`) and a linear read-out of
    /// the last layer, for `n_loads` loads: inputs `[T0s, P_1..P_n]`, outputs
    /// `[T0r, q0, (Ts_i, Tc_i, qc_i)]` (CONTRACT §5).
    pub fn stacked(sizes: &[usize], n_loads: usize, seed: u64) -> WiredGru {
        Self::stacked_with(sizes, n_loads, &mut Self::random_draw(seed))
            .expect("random weights fit")
    }

    /// [`WiredGru::stacked`] with given weights: per layer `W_ih` (3h × n_in), `W_hh` (3h × h),
    /// `b_ih`, `b_hh`, then the read-out (n_y × h), flat row-major, in the order
    /// `casadi_nmpc.py` draws them; `None` if the arrays do not fit.
    pub fn stacked_from_arrays(
        sizes: &[usize],
        n_loads: usize,
        arrays: Vec<Vec<f64>>,
    ) -> Option<WiredGru> {
        Self::stacked_with(sizes, n_loads, &mut Self::array_draw(arrays))
    }

    fn stacked_with(
        sizes: &[usize],
        n_loads: usize,
        draw: &mut dyn FnMut(usize, f64) -> Option<Vec<f64>>,
    ) -> Option<WiredGru> {
        let n_u = 1 + n_loads;
        let n_y = 2 + 3 * n_loads;
        let mut specs = Vec::new();
        for (l, &nx) in sizes.iter().enumerate() {
            let inputs = if l == 0 {
                (0..n_u).map(|j| Source::Input(vec![(j, 1.0)])).collect()
            } else {
                (0..sizes[l - 1]).map(|idx| Source::Hidden { net: l - 1, idx }).collect()
            };
            let n_head = if l + 1 == sizes.len() { n_y } else { 0 };
            specs.push((nx, inputs, n_head));
        }
        let last = sizes.len() - 1;
        let outputs = (0..n_y).map(|r| (last, r)).collect();
        WiredGru::build(specs, n_u, outputs, anchor_normalisation(n_loads), draw)
    }

    /// The AROMA PI-GRU of `casadi_nmpc.py` (`build_model`, arch `pigru`): five load
    /// sub-networks of sizes `sizes[0..5]` fed with the upstream supply temperatures, their own
    /// demand and the sum of the other demands, each reading out (Ts_i, Tc_i, qc_i); a return
    /// sub-network of size `sizes[5]` fed with all (Tc_i, qc_i), reading out (T0r, q0).
    pub fn aroma_pigru(sizes: [usize; 6], seed: u64) -> WiredGru {
        Self::aroma_pigru_with(sizes, &mut Self::random_draw(seed)).expect("random weights fit")
    }

    /// [`WiredGru::aroma_pigru`] with given weights (per sub-network, loads then return:
    /// `W_ih`, `W_hh`, `b_ih`, `b_hh`, read-out; flat row-major, the draw order of
    /// `casadi_nmpc.py`); `None` if the arrays do not fit.
    pub fn aroma_pigru_from_arrays(sizes: [usize; 6], arrays: Vec<Vec<f64>>) -> Option<WiredGru> {
        Self::aroma_pigru_with(sizes, &mut Self::array_draw(arrays))
    }

    fn aroma_pigru_with(
        sizes: [usize; 6],
        draw: &mut dyn FnMut(usize, f64) -> Option<Vec<f64>>,
    ) -> Option<WiredGru> {
        let n = 5;
        let mut specs = Vec::new();
        for i in 1..=n {
            let mut inputs: Vec<Source> = AROMA_UP[i - 1]
                .iter()
                .map(|&j| {
                    if j == 0 {
                        Source::Input(vec![(0, 1.0)])
                    } else {
                        Source::Head { net: j - 1, row: 0 }
                    }
                })
                .collect();
            inputs.push(Source::Input(vec![(i, 1.0)]));
            inputs.push(Source::Input((1..=n).filter(|&l| l != i).map(|l| (l, 1.0)).collect()));
            specs.push((sizes[i - 1], inputs, 3));
        }
        let ret_in = (0..n)
            .flat_map(|i| [Source::Head { net: i, row: 1 }, Source::Head { net: i, row: 2 }])
            .collect();
        specs.push((sizes[5], ret_in, 2));
        let mut outputs = vec![(5, 0), (5, 1)];
        for i in 0..n {
            outputs.extend([(i, 0), (i, 1), (i, 2)]);
        }
        WiredGru::build(specs, 1 + n, outputs, anchor_normalisation(n), draw)
    }

    /// Forward pass of all nets into the scratch (values only).
    fn forward(&self, x: &[f64], u: &[f64], scratch: &mut [f64]) {
        for j in 0..self.n_u {
            scratch[j] = (u[j] - self.umu[j]) / self.usd[j];
        }
        for net in &self.nets {
            let (before, rest) = scratch.split_at_mut(net.s_off);
            let cur = &mut rest[..net.len(self.n_x + self.n_u)];
            for (i, src) in net.inputs.iter().enumerate() {
                cur[net.o_in() + i] = match src {
                    Source::Input(lin) => lin.iter().map(|&(j, c)| c * before[j]).sum(),
                    Source::Hidden { net: m, idx } => {
                        before[self.nets[*m].s_off + self.nets[*m].o_h() + idx]
                    }
                    Source::Head { net: m, row } => {
                        before[self.nets[*m].s_off + self.nets[*m].o_head() + row]
                    }
                };
            }
            let nx = net.nx;
            let h = &x[net.x_off..net.x_off + nx];
            for i in 0..nx {
                let mut g = [0.0f64; 3];
                let mut gh = [0.0f64; 3];
                for (gate, (gv, ghv)) in g.iter_mut().zip(gh.iter_mut()).enumerate() {
                    let row = gate * nx + i;
                    let mut a = net.bi[row];
                    let wi = &net.wi[row * net.n_in..(row + 1) * net.n_in];
                    for (w, v) in wi.iter().zip(&cur[net.o_in()..net.o_in() + net.n_in]) {
                        a += w * v;
                    }
                    let mut b = net.bh[row];
                    let wh = &net.wh[row * nx..(row + 1) * nx];
                    for (w, v) in wh.iter().zip(h) {
                        b += w * v;
                    }
                    *gv = a;
                    *ghv = b;
                }
                let r = sigmoid(g[0] + gh[0]);
                let z = sigmoid(g[1] + gh[1]);
                let nn = (g[2] + r * gh[2]).tanh();
                cur[net.o_r() + i] = r;
                cur[net.o_z() + i] = z;
                cur[net.o_n() + i] = nn;
                cur[net.o_ghn() + i] = gh[2];
                cur[net.o_h() + i] = (1.0 - z) * nn + z * h[i];
            }
            for r in 0..net.n_head {
                let w = &net.wo[r * nx..(r + 1) * nx];
                cur[net.o_head() + r] = w.iter().zip(&cur[..nx]).map(|(a, b)| a * b).sum();
            }
        }
    }

    fn write_outputs(&self, x_next: &mut [f64], y: &mut [f64], scratch: &[f64]) {
        for net in &self.nets {
            let h = &scratch[net.s_off + net.o_h()..net.s_off + net.o_h() + net.nx];
            x_next[net.x_off..net.x_off + net.nx].copy_from_slice(h);
        }
        for (j, &(m, row)) in self.outputs.iter().enumerate() {
            let net = &self.nets[m];
            y[j] = self.ysd[j] * scratch[net.s_off + net.o_head() + row] + self.ymu[j];
        }
    }
}

impl SequenceModel for WiredGru {
    fn dims(&self) -> ModelDims {
        ModelDims { n_x: self.n_x, n_u: self.n_u, n_y: self.outputs.len() }
    }

    fn scratch_len(&self) -> usize {
        self.scratch_len
    }

    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], scratch: &mut [f64]) {
        self.forward(x, u, scratch);
        self.write_outputs(x_next, y, scratch);
    }

    // Forward-mode Jacobians with respect to z = (x, u) (n_x + n_u columns). For one GRU cell
    // with gi = W_i in + b_i, gh = W_h h + b_h, r = σ(gi_r + gh_r), z = σ(gi_z + gh_z),
    // n = tanh(gi_n + r ⊙ gh_n), h' = (1 − z) ⊙ n + z ⊙ h:
    //   dh' = z ⊙ dh + (h − n) ⊙ dz + (1 − z) ⊙ dn,
    //   dz = z(1 − z) ⊙ (W_iz din + W_hz dh),   dr = r(1 − r) ⊙ (W_ir din + W_hr dh),
    //   dn = (1 − n²) ⊙ (W_in din + gh_n ⊙ dr + r ⊙ W_hn dh),
    // with dh the selector of the net's own state and din the derivative of its inputs
    // (d u_norm = du / usd, or rows of earlier nets' dh' and d head = W_o dh').
    fn step_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        jac: &mut StepJacobians,
        scratch: &mut [f64],
    ) {
        self.forward(x, u, scratch);
        let nz = self.n_x + self.n_u;
        for net in &self.nets {
            let (before, rest) = scratch.split_at_mut(net.s_off);
            let cur = &mut rest[..net.len(nz)];
            let (nx, n_in) = (net.nx, net.n_in);
            // din
            let o_din = net.o_din();
            cur[o_din..o_din + n_in * nz].fill(0.0);
            for (i, src) in net.inputs.iter().enumerate() {
                let row = &mut cur[o_din + i * nz..o_din + (i + 1) * nz];
                match src {
                    Source::Input(lin) => {
                        for &(j, c) in lin {
                            row[self.n_x + j] += c / self.usd[j];
                        }
                    }
                    Source::Hidden { net: m, idx } => {
                        let o = self.nets[*m].s_off + self.nets[*m].o_dh(nz) + idx * nz;
                        row.copy_from_slice(&before[o..o + nz]);
                    }
                    Source::Head { net: m, row: r } => {
                        let o = self.nets[*m].s_off + self.nets[*m].o_dhead(nz) + r * nz;
                        row.copy_from_slice(&before[o..o + nz]);
                    }
                }
            }
            // T = W_i din, 3nx × nz
            let (head_part, tail) = cur.split_at_mut(net.o_t(nz));
            let din = &head_part[o_din..o_din + n_in * nz];
            let (t, tail2) = tail.split_at_mut(3 * nx * nz);
            t.fill(0.0);
            for row in 0..3 * nx {
                let trow = &mut t[row * nz..(row + 1) * nz];
                for (kk, &w) in net.wi[row * n_in..(row + 1) * n_in].iter().enumerate() {
                    if w != 0.0 {
                        for (tv, dv) in trow.iter_mut().zip(&din[kk * nz..(kk + 1) * nz]) {
                            *tv += w * dv;
                        }
                    }
                }
            }
            // dh'
            let h = &x[net.x_off..net.x_off + nx];
            let dh = &mut tail2[..nx * nz];
            for i in 0..nx {
                let r = head_part[net.o_r() + i];
                let z = head_part[net.o_z() + i];
                let nn = head_part[net.o_n() + i];
                let ghn = head_part[net.o_ghn() + i];
                let alpha = (h[i] - nn) * z * (1.0 - z);
                let beta = (1.0 - z) * (1.0 - nn * nn);
                let gamma = ghn * r * (1.0 - r);
                let row = &mut dh[i * nz..(i + 1) * nz];
                let tr = &t[i * nz..(i + 1) * nz];
                let tz = &t[(nx + i) * nz..(nx + i + 1) * nz];
                let tn = &t[(2 * nx + i) * nz..(2 * nx + i + 1) * nz];
                for c in 0..nz {
                    row[c] = alpha * tz[c] + beta * (gamma * tr[c] + tn[c]);
                }
                let whr = &net.wh[i * nx..(i + 1) * nx];
                let whz = &net.wh[(nx + i) * nx..(nx + i + 1) * nx];
                let whn = &net.wh[(2 * nx + i) * nx..(2 * nx + i + 1) * nx];
                for c in 0..nx {
                    row[net.x_off + c] += alpha * whz[c] + beta * (gamma * whr[c] + r * whn[c]);
                }
                row[net.x_off + i] += z;
            }
            // d head = W_o dh'
            let (dh, dhead) = tail2.split_at_mut(nx * nz);
            let dhead = &mut dhead[..net.n_head * nz];
            dhead.fill(0.0);
            for r in 0..net.n_head {
                let out = &mut dhead[r * nz..(r + 1) * nz];
                for (kk, &w) in net.wo[r * nx..(r + 1) * nx].iter().enumerate() {
                    for (o, d) in out.iter_mut().zip(&dh[kk * nz..(kk + 1) * nz]) {
                        *o += w * d;
                    }
                }
            }
        }
        self.write_outputs(x_next, y, scratch);
        for net in &self.nets {
            let o = net.s_off + net.o_dh(nz);
            for i in 0..net.nx {
                let row = &scratch[o + i * nz..o + (i + 1) * nz];
                for c in 0..self.n_x {
                    jac.a[(net.x_off + i, c)] = row[c];
                }
                for c in 0..self.n_u {
                    jac.b[(net.x_off + i, c)] = row[self.n_x + c];
                }
            }
        }
        for (j, &(m, r)) in self.outputs.iter().enumerate() {
            let net = &self.nets[m];
            let o = net.s_off + net.o_dhead(nz) + r * nz;
            let row = &scratch[o..o + nz];
            for c in 0..self.n_x {
                jac.c[(j, c)] = self.ysd[j] * row[c];
            }
            for c in 0..self.n_u {
                jac.d[(j, c)] = self.ysd[j] * row[self.n_x + c];
            }
        }
    }
}

/// The anchor's synthetic scenario over `n_steps` steps: price
/// `60 + 40 sin(2π (k·5/60 − 8)/24)` €/MWh, demands `800 + 300 sin(2π (k·5/60 − 6)/24 + φ_i)` kW
/// with φ_i ~ U(0, 1), and x0 ~ U(−0.3, 0.3), all seeded.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorScenario {
    /// Price per step, €/MWh.
    pub price_eur_mwh: Vec<f64>,
    /// Demands, row-major steps × loads, kW.
    pub demand_kw: Vec<f64>,
    /// Initial state.
    pub x0: Vec<f64>,
}

impl AnchorScenario {
    /// The scenario for `n_steps` steps, `n_loads` loads and `n_x` states.
    pub fn new(n_steps: usize, n_loads: usize, n_x: usize, seed: u64) -> AnchorScenario {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let phase: Vec<f64> = (0..n_loads).map(|_| rng.random_range(0.0..1.0)).collect();
        let tau = std::f64::consts::TAU;
        let hours = |k: usize| k as f64 * 5.0 / 60.0;
        let price_eur_mwh =
            (0..n_steps).map(|k| 60.0 + 40.0 * (tau * (hours(k) - 8.0) / 24.0).sin()).collect();
        let mut demand_kw = Vec::with_capacity(n_steps * n_loads);
        for k in 0..n_steps {
            for p in &phase {
                demand_kw.push(800.0 + 300.0 * (tau * (hours(k) - 6.0) / 24.0 + p).sin());
            }
        }
        let x0 = (0..n_x).map(|_| rng.random_range(-0.3..0.3)).collect();
        AnchorScenario { price_eur_mwh, demand_kw, x0 }
    }
}

/// The benchmarked model structures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchModel {
    /// AROMA PI-GRU with sub-network sizes [3, 3, 3, 4, 8, 9] (30 states).
    PiGru30,
    /// Stacked GRU of 6 layers of 9 (54 states).
    Gru54,
    /// Stacked GRU of 6 layers of 15 (90 states).
    Gru90,
}

impl BenchModel {
    /// The model with seeded anchor-scale weights (seed 1, as the anchor).
    pub fn build(self) -> WiredGru {
        match self {
            BenchModel::PiGru30 => WiredGru::aroma_pigru([3, 3, 3, 4, 8, 9], 1),
            BenchModel::Gru54 => WiredGru::stacked(&[9; 6], 5, 1),
            BenchModel::Gru90 => WiredGru::stacked(&[15; 6], 5, 1),
        }
    }
}

/// A controller on a bench model and the anchor scenario (one step longer than the horizon, for
/// the warm solve of the next step). A bench body.
#[derive(Debug)]
pub struct BenchSetup {
    /// The model.
    pub model: WiredGru,
    /// The controller.
    pub controller: Controller,
    /// The scenario (N + 1 steps).
    pub scenario: AnchorScenario,
    n_loads: usize,
}

impl BenchSetup {
    /// Builds the setup for `which` with horizon `horizon_steps` (blocks of 6).
    pub fn new(which: BenchModel, horizon_steps: usize) -> BenchSetup {
        let model = which.build();
        let cfg = NmpcConfig { horizon_steps, ..NmpcConfig::default() };
        let controller =
            Controller::new(&model, cfg, SignalMap::contract(5)).expect("valid bench setup");
        let scenario = AnchorScenario::new(horizon_steps + 1, 5, model.dims().n_x, 0);
        BenchSetup { model, controller, scenario, n_loads: 5 }
    }

    /// A cold solve at step 0 (previous plan forgotten, last input 75 °C).
    pub fn solve_cold(&mut self) -> SolveReport {
        self.controller.reset();
        let n = self.controller.config().horizon_steps;
        let input = input_at(&self.scenario, n, self.n_loads, 0, &self.scenario.x0, 75.0);
        self.controller.solve(&self.model, &input).expect("valid bench data")
    }

    /// The state at step 1 when `applied` was applied at step 0 (the plant is the model).
    pub fn next_state(&self, applied: f64) -> Vec<f64> {
        let n = self.model.dims();
        let mut u = vec![applied];
        u.extend_from_slice(&self.scenario.demand_kw[..self.n_loads]);
        let mut x1 = vec![0.0; n.n_x];
        let mut y = vec![0.0; n.n_y];
        let mut scratch = vec![0.0; self.model.scratch_len()];
        self.model.step(&self.scenario.x0, &u, &mut x1, &mut y, &mut scratch);
        x1
    }

    /// A warm solve at step 1 from `x1` after a solve at step 0 that applied `applied`.
    pub fn solve_warm(&mut self, x1: &[f64], applied: f64) -> SolveReport {
        let n = self.controller.config().horizon_steps;
        let input = input_at(&self.scenario, n, self.n_loads, 1, x1, applied);
        self.controller.solve(&self.model, &input).expect("valid bench data")
    }

    /// Linearises at the current iterate once more, so that the phase functions below can be
    /// timed one at a time on the data of a real SQP iteration.
    pub fn prepare_phases(&mut self) {
        let ws = &mut self.controller.ws;
        ws.linearise(&self.model);
        ws.condense(ws.cfg.sqp.hessian_reg_min);
    }

    /// Phase "simulation": one merit evaluation (N model steps).
    pub fn phase_simulation(&mut self) -> f64 {
        self.controller.ws.evaluate_current(&self.model).objective.total()
    }

    /// Phase "Jacobians": N model steps with Jacobians.
    pub fn phase_jacobians(&mut self) {
        self.controller.ws.linearise(&self.model);
    }

    /// Phase "condensing": sensitivity recursion and QP assembly.
    pub fn phase_condensing(&mut self) {
        let ws = &mut self.controller.ws;
        ws.condense(ws.cfg.sqp.hessian_reg_min);
    }

    /// Phase "QP": one clarabel solve with data update; true when solved.
    pub fn phase_qp(&mut self) -> bool {
        self.controller.ws.solve_qp(f64::INFINITY) == QpOutcome::Solved
    }
}

/// The solve data of step `shift` of the scenario.
fn input_at<'a>(
    sc: &'a AnchorScenario,
    n: usize,
    n_loads: usize,
    shift: usize,
    x0: &'a [f64],
    last: f64,
) -> SolveInput<'a> {
    SolveInput {
        x0,
        last_t0s_c: last,
        price_eur_mwh: &sc.price_eur_mwh[shift..shift + n],
        demand_kw: &sc.demand_kw[shift * n_loads..(shift + n) * n_loads],
        day_step: shift,
    }
}
