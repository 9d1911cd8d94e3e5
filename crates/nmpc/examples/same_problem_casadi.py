"""The NMPC problem written by `cargo run --release -p nmpc --example same_problem`, solved with
CasADi + Ipopt on the same model (model.json + model.safetensors, docs/formats.md §5) and data.

Set-up, in a scratch virtual environment (CasADi is not a dependency of the project), and run:

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install numpy casadi safetensors
    /tmp/venv/bin/python crates/nmpc/examples/same_problem_casadi.py OUT.json [OUT2.json ...]

The OCP is ours (crate doc of `nmpc`), written as `casadi_ipopt_nmpc.py` (next to this file)
writes the paper's:
multiple shooting over (X, V, S), input blocking, hard box and rate limits on the blocks (also
from the last applied input), one slack per signal and step shared by its two bounds with
penalty w1 s + w2 s^2, economic term sum c_el P0 tau / eta, terminal c_t sum (Ts_i(N-1) - T*)^2.
The model is rebuilt in CasADi from the weights: PyTorch GRU cells (gates r, z, n) and linear
heads, normalised inputs and de-normalised outputs, states concatenated in the order of the
layers (standard GRU) or of `subnets` (PI-GRU).

Prints, per file: our objective and the one the CasADi model gives our block values (the model
check: equal to rounding), Ipopt's objective, their relative difference, our median cold solve
and Ipopt's median solve, and the ratio. Ipopt starts where ours does (all blocks at the
fallback 75 C, states simulated).
"""
import json
import sys
import time

import casadi as ca
import numpy as np
from safetensors.numpy import load_file


def gru_cell(w, prefix, layer, x, u):
    nx = x.shape[0]
    wi, wh = w[f"{prefix}weight_ih_l{layer}"], w[f"{prefix}weight_hh_l{layer}"]
    bi, bh = w[f"{prefix}bias_ih_l{layer}"], w[f"{prefix}bias_hh_l{layer}"]
    gi = ca.mtimes(ca.DM(wi), u) + ca.DM(bi)
    gh = ca.mtimes(ca.DM(wh), x) + ca.DM(bh)
    r = 1 / (1 + ca.exp(-(gi[0:nx] + gh[0:nx])))
    z = 1 / (1 + ca.exp(-(gi[nx:2 * nx] + gh[nx:2 * nx])))
    n = ca.tanh(gi[2 * nx:] + r * gh[2 * nx:])
    return (1 - z) * n + z * x


def linear(w, prefix, h):
    return ca.mtimes(ca.DM(w[f"{prefix}weight"]), h) + ca.DM(w[f"{prefix}bias"])


def build_model(model_dir):
    """f(x, u_phys) -> (x+, y_phys) as a CasADi Function, and n_x."""
    spec = json.load(open(f"{model_dir}/model.json"))
    w = load_file(f"{model_dir}/model.safetensors")
    sig = spec["signals"]
    inputs, outputs = spec["inputs"], spec["outputs"]
    norm = lambda name, v: (v - sig[name][0]) / sig[name][1]
    if spec["kind"] == "gru":
        sizes = [spec["hidden"]] * spec["layers"]
    elif spec["kind"] == "pi_gru":
        sizes = [s["hidden"] for s in spec["subnets"]]
    else:
        raise SystemExit(f"{model_dir}: kind {spec['kind']} not supported here")
    nx = sum(sizes)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", len(inputs))
    un = {n: norm(n, u[j]) for j, n in enumerate(inputs)}
    offs = np.cumsum([0] + sizes)
    xs = []
    if spec["kind"] == "gru":
        h = ca.vertcat(*[un[n] for n in inputs])
        for layer in range(spec["layers"]):
            h = gru_cell(w, "gru.", layer, x[offs[layer]:offs[layer + 1]], h)
            xs.append(h)
        yn = linear(w, "head.", h)
        cur = {o: yn[i] for i, o in enumerate(outputs)}
    else:
        cur = dict(un)
        for i, s in enumerate(spec["subnets"]):
            if s.get("delayed_inputs"):
                raise SystemExit(f"{model_dir}: delayed inputs not supported here")
            parts = []
            for n in s["inputs"]:
                if n.startswith("Ptot_"):
                    own = "P_" + n[len("Ptot_"):]
                    tot = sum(u[j] for j, m in enumerate(inputs) if m.startswith("P_") and m != own)
                    parts.append(norm(n, tot))
                else:
                    parts.append(cur[n])
            xi = gru_cell(w, s["prefix"] + "gru.", 0, x[offs[i]:offs[i + 1]], ca.vertcat(*parts))
            xs.append(xi)
            yi = linear(w, s["prefix"] + "head.", xi)
            for j, o in enumerate(s["outputs"]):
                cur[o] = yi[j]
    y = ca.vertcat(*[cur[o] * sig[o][1] + sig[o][0] for o in outputs])
    return ca.Function("f", [x, u], [ca.vertcat(*xs), y]), nx


def solve(path):
    pb = json.load(open(path))
    c, sg = pb["config"], pb["signals"]
    f, nx = build_model(pb["model_dir"])
    N, Nb = c["horizon_steps"], c["block_steps"]
    nb = -(-N // Nb)
    ts_rows = sg["y_ts"]
    n = len(ts_rows)
    w_eco = [p * c["tau_s"] / 3600.0 / c["eta"] for p in pb["price_eur_mwh"]]
    ub = [np.array(v, float) for v in pb["u_base"]]

    def u_at(k, t0s):
        parts = [t0s if j == sg["u_t0s"] else float(ub[k][j]) for j in range(len(ub[k]))]
        return ca.vertcat(*parts)

    def terms(k, y, t0s, s):
        """economic, slack penalty and soft rows (g >= 0) of step k."""
        t0r, q0 = y[sg["y_t0r"]], y[sg["y_q0"]]
        p0 = c["c_w_j_kgk"] * q0 * (t0s - t0r) / 1e6
        eco = w_eco[k] * p0
        sig = [t0r, p0] + [y[r] for r in ts_rows]
        lo = [c["t0r_min_c"], c["p0_min_mw"]] + [pb["ts_lo_c"][k]] * n
        hi = [c["t0r_max_c"], c["p0_max_mw"]] + [c["ts_max_c"]] * n
        wts = [c["slack_temp"], c["slack_power"]] + [c["slack_temp"]] * n
        rows, pen = [], 0
        for t in range(2 + n):
            rows += [sig[t] - lo[t] + s[t], hi[t] - sig[t] + s[t]]
            pen += wts[t][0] * s[t] + wts[t][1] * s[t] ** 2
        return eco, pen, rows

    def terminal(y):
        return c["terminal_weight_eur_per_k2"] * sum((y[r] - c["t_star_c"]) ** 2 for r in ts_rows)

    # Objective of given block values by simulation, slacks at their optimum max(0, violation).
    def evaluate(blocks):
        x = np.array(pb["x0"], float)
        total = 0.0
        for k in range(N):
            t0s = blocks[k // Nb]
            xn, y = f(x, u_at(k, t0s))
            y = np.array(y).ravel()
            eco, _, _ = terms(k, y, t0s, [0.0] * (2 + n))
            total += float(eco)
            sig = [y[sg["y_t0r"]], c["c_w_j_kgk"] * y[sg["y_q0"]] * (t0s - y[sg["y_t0r"]]) / 1e6]
            sig += [y[r] for r in ts_rows]
            lo = [c["t0r_min_c"], c["p0_min_mw"]] + [pb["ts_lo_c"][k]] * n
            hi = [c["t0r_max_c"], c["p0_max_mw"]] + [c["ts_max_c"]] * n
            wts = [c["slack_temp"], c["slack_power"]] + [c["slack_temp"]] * n
            for t in range(2 + n):
                v = max(0.0, lo[t] - sig[t], sig[t] - hi[t])
                total += wts[t][0] * v + wts[t][1] * v * v
            if k == N - 1:
                total += float(terminal(y))
            x = np.array(xn).ravel()
        return total

    opti = ca.Opti()
    X = opti.variable(nx, N + 1)
    V = opti.variable(nb)
    S = opti.variable(2 + n, N)
    opti.subject_to(X[:, 0] == ca.DM(pb["x0"]))
    J = 0
    for k in range(N):
        t0s = V[k // Nb]
        xn, y = f(X[:, k], u_at(k, t0s))
        opti.subject_to(X[:, k + 1] == xn)
        eco, pen, rows = terms(k, y, t0s, S[:, k])
        J += eco + pen
        for g in rows:
            opti.subject_to(g >= 0)
        opti.subject_to(S[:, k] >= 0)
        if k == N - 1:
            J += terminal(y)
    opti.subject_to(opti.bounded(c["t0s_min_c"], V, c["t0s_max_c"]))
    dt = c["dt0s_max_k"]
    opti.subject_to(opti.bounded(-dt, V[0] - pb["last_t0s_c"], dt))
    for j in range(nb - 1):
        opti.subject_to(opti.bounded(-dt, V[j + 1] - V[j], dt))
    opti.minimize(J)
    # Start where ours starts: blocks at 75 C, states simulated, slacks zero.
    v0 = np.clip(np.full(nb, 75.0), c["t0s_min_c"], c["t0s_max_c"])
    x = np.array(pb["x0"], float)
    xs0 = [x]
    for k in range(N):
        x = np.array(f(x, u_at(k, v0[k // Nb]))[0]).ravel()
        xs0.append(x)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 500})
    times, sol = [], None
    for _ in range(3):
        opti.set_initial(V, v0)
        opti.set_initial(X, np.array(xs0).T)
        opti.set_initial(S, 0)
        t = time.perf_counter()
        sol = opti.solve_limited()
        times.append(time.perf_counter() - t)
    st = opti.stats()
    j_ipopt = float(sol.value(J))
    ours = pb["ours"]
    j_ours_here = evaluate(ours["blocks_t0s_c"])
    j_ipopt_here = evaluate(list(np.array(sol.value(V)).ravel()))
    t_ipopt = sorted(times)[1]
    print(f"{path}")
    print(f"  ours:  {ours['status']} in {ours['iterations']} SQP iterations, J = {ours['objective_eur']:.6f} EUR")
    print(f"         our blocks through the CasADi model: J = {j_ours_here:.6f} EUR "
          f"(model check, rel. diff {abs(j_ours_here / ours['objective_eur'] - 1):.1e})")
    print(f"  ipopt: {st['return_status']} in {st['iter_count']} iterations, J = {j_ipopt:.6f} EUR "
          f"(its blocks simulated: {j_ipopt_here:.6f})")
    print(f"  objective: ours / ipopt - 1 = {ours['objective_eur'] / j_ipopt - 1:+.2e}")
    print(f"  blocks ours:  {np.round(ours['blocks_t0s_c'], 3).tolist()}")
    print(f"  blocks ipopt: {np.round(np.array(sol.value(V)).ravel(), 3).tolist()}")
    print(f"  time: ours {1e3 * ours['solve_s_median']:.2f} ms (median of {ours['repeats']} cold solves), "
          f"ipopt {t_ipopt:.3f} s (median of 3) -> {t_ipopt / ours['solve_s_median']:.0f}x")


for p in sys.argv[1:]:
    solve(p)
