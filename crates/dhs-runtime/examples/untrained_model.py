"""Writes a seeded, untrained one-layer GRU model directory (`docs/formats.md` §5) for any
network: inputs `T0s, P_<id>...`, outputs `T0r, q0, Ts_<id>, Tc_<id>, qc_<id>...` of the
network TOML's loads, small random weights, the signal statistics of a plausible plant.

It is not a model of the plant: it lets the runtime start on a network for which no trained
model is at hand (the cycle-latency measurement at 150 loads of `docs/runtime.md`, where the
NMPC is held to the fallback by its deadline). Standard library only:

    python3 crates/dhs-runtime/examples/untrained_model.py configs/city150.toml OUT_DIR [HIDDEN]
"""

import json
import os
import random
import struct
import sys
import tomllib


def main():
    net = tomllib.loads(open(sys.argv[1], encoding="utf-8").read())
    out = sys.argv[2]
    hidden = int(sys.argv[3]) if len(sys.argv) > 3 else 8
    loads = sorted(n["id"] for n in net["node"] if n["kind"] == "load")
    inputs = ["T0s"] + [f"P_{i}" for i in loads]
    outputs = ["T0r", "q0"] + [f"{s}_{i}" for i in loads for s in ("Ts", "Tc", "qc")]
    rng = random.Random(1)
    tensors = {}

    def tensor(name, shape, scale):
        n = 1
        for d in shape:
            n *= d
        tensors[name] = (shape, [rng.uniform(-scale, scale) for _ in range(n)])

    g = 3 * hidden
    tensor("gru.weight_ih_l0", [g, len(inputs)], 0.1)
    tensor("gru.weight_hh_l0", [g, hidden], 0.1)
    tensor("gru.bias_ih_l0", [g], 0.1)
    tensor("gru.bias_hh_l0", [g], 0.1)
    tensor("head.weight", [len(outputs), hidden], 0.1)
    tensor("head.bias", [len(outputs)], 0.1)
    header, blob, off = {}, b"", 0
    for name in sorted(tensors):
        shape, data = tensors[name]
        raw = struct.pack(f"<{len(data)}d", *data)
        header[name] = {"dtype": "F64", "shape": shape, "data_offsets": [off, off + len(raw)]}
        blob += raw
        off += len(raw)
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    stats = {"T0s": [75.0, 5.0], "T0r": [45.0, 2.0], "q0": [20.0, 5.0]}
    for i in loads:
        stats[f"P_{i}"] = [50.0, 15.0]
        stats[f"Ts_{i}"] = [73.0, 5.0]
        stats[f"Tc_{i}"] = [45.0, 1.0]
        stats[f"qc_{i}"] = [0.3, 0.1]
    model = {"format": "dhs-rnn/1", "kind": "gru", "tau_s": 300.0, "inputs": inputs,
             "outputs": outputs, "signals": stats, "hidden": hidden, "layers": 1, "seed": 1}
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "model.safetensors"), "wb") as f:
        f.write(struct.pack("<Q", len(h)) + h + blob)
    with open(os.path.join(out, "model.json"), "w", encoding="utf-8") as f:
        json.dump(model, f)
    print(f"{out}: GRU of {hidden} states, {len(inputs)} inputs, {len(outputs)} outputs")


if __name__ == "__main__":
    main()
