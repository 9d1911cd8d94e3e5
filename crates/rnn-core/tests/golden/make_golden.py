"""Golden values for rnn-core from torch.nn.GRU / torch.nn.LSTM.

Set-up, in a scratch virtual environment, and run from this directory:

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install torch safetensors
    /tmp/venv/bin/python make_golden.py   # writes {gru,lstm}_weights.safetensors and {gru,lstm}_io.safetensors

Each model is `rnn = nn.GRU|nn.LSTM(n_u, H, num_layers=2, batch_first=True)` plus
`head = nn.Linear(H, n_y)`, in float64, with PyTorch's default initialisation under a fixed
seed. The io file holds the input u [B, T, n_u], the output y [B, T, n_y], a target, the loss
mean((y[:, washout:] - target[:, washout:])**2) and its gradient w.r.t. every parameter
(`grad.<name>`). PyTorch is not a dependency of the project; these files are committed.
"""
import torch
import torch.nn as nn
from safetensors.torch import save_file

B, T, NU, NY, WASH = 2, 7, 3, 2, 2


class Std(nn.Module):
    def __init__(self, kind, hidden, layers):
        super().__init__()
        cls = nn.GRU if kind == "gru" else nn.LSTM
        setattr(self, kind, cls(NU, hidden, num_layers=layers, batch_first=True))
        self.kind = kind
        self.head = nn.Linear(hidden, NY)

    def forward(self, u):
        h, _ = getattr(self, self.kind)(u)
        return self.head(h)


for kind, seed, hidden in [("gru", 1, 4), ("lstm", 2, 3)]:
    torch.manual_seed(seed)
    model = Std(kind, hidden, 2).double()
    u = torch.randn(B, T, NU, dtype=torch.float64)
    target = torch.randn(B, T, NY, dtype=torch.float64)
    y = model(u)
    loss = ((y[:, WASH:] - target[:, WASH:]) ** 2).mean()
    model.zero_grad()
    loss.backward()
    weights = {k: v.detach().contiguous() for k, v in model.state_dict().items()}
    save_file(weights, f"{kind}_weights.safetensors")
    io = {"u": u, "y": y.detach(), "target": target, "loss": loss.detach().reshape(1)}
    for name, p in model.named_parameters():
        io["grad." + name] = p.grad.detach().contiguous()
    save_file(io, f"{kind}_io.safetensors")
    print(kind, "loss", float(loss), "params", list(weights))
