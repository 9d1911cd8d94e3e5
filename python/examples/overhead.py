"""The binding overhead (docs/python.md): the same computation called from Python and timed
by the Rust side.

1. The plant simulation of the 15690 samples of AROMA's MPRBS data set: ``dhs_pirnn.simulate``
   timed around the Python call, against ``cargo xtask simulate`` on the same inputs, which
   prints the wall time of the library call alone (``dhs_sim::simulate_table_with``).
2. One NMPC solve on the AROMA control day: ``Nmpc.solve`` timed around the Python call,
   against the ``solve_time_s`` the controller measures inside ``nmpc::Controller::solve``.

    python python/examples/overhead.py [--repeats 5] [--epochs 50]

Needs the release xtask binary (``cargo build --release -p xtask``).
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import dhs_pirnn as dp

ROOT = Path(__file__).resolve().parents[2]


def simulate_overhead(repeats: int, xtask: Path) -> None:
    net = dp.load_network(ROOT / "configs" / "aroma.toml")
    data = dp.generate_mprbs(net, 15690, 1)
    time_s, t0s = data["time_s"].copy(), data["T0s"].copy()
    demand = np.column_stack([data[f"P_{i}"] for i in net.load_ids])
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "inputs.csv"
        with open(src, "w") as f:
            f.write(",".join(net.input_columns()) + "\n")
            for k in range(len(time_s)):
                row = [time_s[k], t0s[k], *demand[k]]
                f.write(",".join(repr(float(v)) for v in row) + "\n")
        rust, py = [], []
        for _ in range(repeats):
            cmd: list[str | Path] = [xtask, "simulate", "--network", ROOT / "configs" / "aroma.toml"]
            cmd += ["--inputs", src, "--out", Path(tmp) / "out.csv"]
            res = subprocess.run(cmd, check=True, capture_output=True, text=True)
            m = re.search(r"in ([0-9.]+) s", res.stderr)
            assert m, res.stderr
            rust.append(float(m.group(1)))
            start = time.perf_counter()
            dp.simulate(net, time_s, t0s, demand)
            py.append(time.perf_counter() - start)
    report("simulate 15690 samples", rust, py)


def nmpc_overhead(repeats: int, epochs: int) -> None:
    net = dp.load_network(ROOT / "configs" / "aroma.toml")
    data = dp.generate_mprbs(net, 4032, 1)
    ident = dp.identify(
        net, data, ROOT / "configs" / "train" / "pi_gru_30.toml", seed=1, epochs=epochs
    )
    model = ident.model()
    sc, _ = dp.load_scenario(ROOT / "configs" / "control" / "aroma_day.toml", net)
    ctl = dp.Nmpc(model, net, sc)
    n = ctl.horizon_steps
    # The state after a day of the data set's inputs; the day's first horizon of prices.
    u = np.column_stack([data[name] for name in model.inputs])
    _, x0 = model.simulate(u[:288])
    price = np.where(np.arange(n) % 96 < 48, 60.0, 110.0)
    demand = np.column_stack([data[name][288 : 288 + n] for name in ctl.demand_inputs])
    ts_min = np.asarray(sc.ts_min_schedule()[:n], dtype=np.float64)
    rust, py = [], []
    for _ in range(repeats):
        ctl.reset()
        start = time.perf_counter()
        rep = ctl.solve(x0, 75.0, price, demand, ts_min)
        py.append(time.perf_counter() - start)
        rust.append(rep["solve_time_s"])
    report(f"one NMPC solve (cold, N = {n}, status {rep['status']})", rust, py)


def report(what: str, rust: list[float], py: list[float]) -> None:
    r, p = statistics.median(rust), statistics.median(py)
    print(
        f"{what}: Rust {r:.4f} s, Python {p:.4f} s (medians of {len(py)}), "
        f"Python / Rust {p / r:.4f} ({100 * (p / r - 1):+.2f} %); "
        f"Rust {' '.join(f'{v:.4f}' for v in rust)}; Python {' '.join(f'{v:.4f}' for v in py)}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--epochs", type=int, default=50, help="training epochs of the model")
    parser.add_argument("--xtask", type=Path, default=ROOT / "target" / "release" / "xtask")
    args = parser.parse_args()
    simulate_overhead(args.repeats, args.xtask)
    nmpc_overhead(args.repeats, args.epochs)


if __name__ == "__main__":
    main()
