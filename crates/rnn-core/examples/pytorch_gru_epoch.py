"""PyTorch CPU time of one TBPTT training epoch, for side-by-side comparison with our benches.

Times, in PyTorch on the CPU, exactly the training epoch that `cargo bench -p rnn-core --bench
main` (`epoch/gru54`, `epoch/gru30`) and `cargo bench -p pi-rnn --bench main`
(`pi_gru_epoch/pi_gru_54`, `pi_gru_epoch/pi_gru_30`) time in Rust:

- standard GRU: 6 stacked GRU layers of equal width (9 for 54 states, 5 for 30) and a linear
  read-out of the 17 outputs;
- PI-GRU with the AROMA wiring of the paper (Section 3.2, `sec:pbrnn`, and Figure
  `fig:pbrnntot`): 5 load GRUs and 1 return GRU of one layer each, wired like the reduced graph
  (0->1, 0->2, 1->3, {2,3}->4, {2,3}->5); load inputs [upstream Ts..., P_i, sum of the other
  P], the return GRU fed with every (Tc_i, qc_i); state sizes [6,6,6,8,12,16] (54 states) and
  [3,3,3,4,8,9] (30 states).

One epoch = 36 random windows of 300 steps (70 % of 15690 samples / 300), washout 36, batches
of 16, Adam (lr 0.003), mean squared error after the washout. The data are random numbers of
the paper's size (15690 samples, 6 inputs, 17 outputs): only the time is measured. Prints the
median of 3 epochs per model, in s, then all four as one JSON object.

Set-up, in a scratch virtual environment (PyTorch is not a dependency of the project; the
CPU-only wheel, `--index-url https://download.pytorch.org/whl/cpu`, is much smaller than the
default one):

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install torch

Run (argument: number of PyTorch threads, default 2):

    /tmp/venv/bin/python crates/rnn-core/examples/pytorch_gru_epoch.py 2

Absolute times on a shared machine are noisy: run it on the same machine and in the same
sitting as the Rust benches, and compare the ratio. `docs/training.md` gives the measurements.
"""
import sys, time, json
import torch, torch.nn as nn

torch.manual_seed(0)
N, NU, NY = 15690, 6, 17
SEQ, WASH, BATCH = 300, 36, 16


class StdGRU(nn.Module):
    def __init__(self, width, layers=6):
        super().__init__()
        self.gru = nn.GRU(NU, width, num_layers=layers, batch_first=True)
        self.out = nn.Linear(width, NY)

    def forward(self, u):
        h, _ = self.gru(u)
        return self.out(h)


class Block(nn.Module):
    def __init__(self, nin, nx, nout):
        super().__init__()
        self.cell = nn.GRUCell(nin, nx)
        self.out = nn.Linear(nx, nout)


class PIGRU(nn.Module):
    # upstream load indices (0 = station input T0s), AROMA reduced graph
    UP = {1: [0], 2: [0], 3: [1], 4: [2, 3], 5: [2, 3]}

    def __init__(self, sizes):
        super().__init__()
        self.loads = nn.ModuleList(
            [Block(len(self.UP[i]) + 2, sizes[i - 1], 3) for i in range(1, 6)])
        self.ret = Block(10, sizes[5], 2)
        self.sizes = sizes

    def forward(self, u):  # u: B x T x 6 = [T0s, P1..P5]
        B, T, _ = u.shape
        hs = [torch.zeros(B, s) for s in self.sizes]
        ys = []
        for t in range(T):
            ts = {0: u[:, t, 0:1]}
            ptot = u[:, t, 1:6].sum(1, keepdim=True)
            yr_in, yall = [], []
            for i in range(1, 6):
                p = u[:, t, i:i + 1]
                inp = torch.cat([ts[j] for j in self.UP[i]] + [p, ptot - p], 1)
                hs[i - 1] = self.loads[i - 1].cell(inp, hs[i - 1])
                y = self.loads[i - 1].out(hs[i - 1])  # Ts, Tc, qc
                ts[i] = y[:, 0:1]
                yr_in.append(y[:, 1:3]); yall.append(y)
            hs[5] = self.ret.cell(torch.cat(yr_in, 1), hs[5])
            yall.insert(0, self.ret.out(hs[5]))
            ys.append(torch.cat(yall, 1))
        return torch.stack(ys, 1)


def epoch_time(model, u, y, epochs=3):
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    n_train = int(0.7 * N)
    n_seq = n_train // SEQ
    times = []
    for e in range(epochs):
        t0 = time.perf_counter()
        starts = torch.randint(0, n_train - SEQ, (n_seq,))
        for b in range(0, n_seq, BATCH):
            idx = starts[b:b + BATCH]
            ub = torch.stack([u[s:s + SEQ] for s in idx])
            yb = torch.stack([y[s:s + SEQ] for s in idx])
            opt.zero_grad()
            loss = ((model(ub)[:, WASH:] - yb[:, WASH:]) ** 2).mean()
            loss.backward()
            opt.step()
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


if __name__ == "__main__":
    torch.set_num_threads(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
    u, y = torch.randn(N, NU), torch.randn(N, NY)
    res = {}
    for name, model in [("gru54", StdGRU(9)), ("pigru54", PIGRU([6, 6, 6, 8, 12, 16])),
                        ("gru30", StdGRU(5)), ("pigru30", PIGRU([3, 3, 3, 4, 8, 9]))]:
        res[name] = epoch_time(model, u, y)
        print(name, "s/epoch", round(res[name], 3), flush=True)
    print(json.dumps(res))
