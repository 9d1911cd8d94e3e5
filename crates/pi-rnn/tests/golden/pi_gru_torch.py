"""PyTorch re-implementation of a PI model from `model.json` + `model.safetensors`
(docs/formats.md §5).

Set-up, in a scratch virtual environment, and run from this directory:

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install torch safetensors
    /tmp/venv/bin/python pi_gru_torch.py aroma cyclic   # each DIR holds model.json + model.safetensors

For each directory it builds one `nn.GRU` (or `nn.LSTM`, one layer) + `nn.Linear` per entry of
`subnets`, registered under the entry's prefix so that `load_state_dict(strict=True)` checks
every tensor name and shape of the file, draws seeded physical inputs around the training
statistics, runs the forward semantics of docs/formats.md §5 step by step (normalise, sub-networks in
the listed order, same-step outputs of earlier sub-networks, previous-step values for
`delayed_inputs` with zeros before the first step, `Ptot_<id>` = sum of the other `P_*`
inputs, de-normalise) and writes DIR/io.safetensors with `u` [T, n_u] and `y` [T, n_y], both
physical, float64. The Rust test `golden_pytorch_forward` compares its own forward with `y`.
PyTorch is not a dependency of the project; the outputs are committed.
"""
import json
import sys

import torch
import torch.nn as nn
from safetensors.torch import load_file, save_file

T = 40


class Sub(nn.Module):
    def __init__(self, kind, n_in, hidden, n_out):
        super().__init__()
        cls = nn.GRU if kind == "gru" else nn.LSTM
        self.kind = kind
        setattr(self, kind, cls(n_in, hidden, num_layers=1, batch_first=True))
        self.head = nn.Linear(hidden, n_out)

    def step(self, x, state):
        out, state = getattr(self, self.kind)(x.reshape(1, 1, -1), state)
        return self.head(out.reshape(-1)), state


class PiModel(nn.Module):
    def __init__(self, spec):
        super().__init__()
        self.spec = spec
        kind = {"pi_gru": "gru", "pi_lstm": "lstm"}[spec["kind"]]
        self.names = []
        for s in spec["subnets"]:
            name = s["prefix"].rstrip(".")
            setattr(self, name, Sub(kind, len(s["inputs"]), s["hidden"], len(s["outputs"])))
            self.names.append(name)

    def forward(self, u):
        spec, sig = self.spec, self.spec["signals"]
        norm = lambda n, v: (v - sig[n][0]) / sig[n][1]
        inputs = spec["inputs"]
        states = [None] * len(self.names)
        prev = {}
        for s in spec["subnets"]:
            for o in s["outputs"]:
                prev[o] = torch.zeros((), dtype=torch.float64)
        ys = []
        for k in range(u.shape[0]):
            cur = {}
            for j, n in enumerate(inputs):
                cur[n] = norm(n, u[k, j])
            for i, (name, s) in enumerate(zip(self.names, spec["subnets"])):
                parts = []
                for n in s["inputs"]:
                    if n in s.get("delayed_inputs", []):
                        parts.append(prev[n])
                    elif n in cur:
                        parts.append(cur[n])
                    elif n.startswith("Ptot_"):
                        own = "P_" + n[len("Ptot_"):]
                        tot = sum(u[k, j] for j, m in enumerate(inputs) if m.startswith("P_") and m != own)
                        parts.append(norm(n, tot))
                    else:
                        raise KeyError(f"{name}: input {n} not available")
                y, states[i] = getattr(self, name).step(torch.stack(parts), states[i])
                for o, v in zip(s["outputs"], y):
                    cur[o] = v
            for s in spec["subnets"]:
                for o in s["outputs"]:
                    prev[o] = cur[o]
            ys.append(torch.stack([cur[o] * sig[o][1] + sig[o][0] for o in spec["outputs"]]))
        return torch.stack(ys)


for d in sys.argv[1:]:
    spec = json.load(open(f"{d}/model.json"))
    model = PiModel(spec).double()
    model.load_state_dict(load_file(f"{d}/model.safetensors"), strict=True)
    g = torch.Generator().manual_seed(7)
    sig = spec["signals"]
    u = torch.stack(
        [sig[n][0] + sig[n][1] * torch.randn(T, generator=g, dtype=torch.float64) for n in spec["inputs"]], dim=1
    )
    with torch.no_grad():
        y = model(u)
    save_file({"u": u.contiguous(), "y": y.contiguous()}, f"{d}/io.safetensors")
    print(d, "u", tuple(u.shape), "y", tuple(y.shape), "y[5,:3]", y[5, :3].tolist())
