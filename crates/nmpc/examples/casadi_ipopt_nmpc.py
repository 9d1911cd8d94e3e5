"""The paper's economic NMPC in CasADi + Ipopt on a random-weight model, for timing.

Builds and solves, with CasADi's `Opti` and Ipopt, an NMPC problem of the structure and size of
the paper's (eq. (17), `eq:mpc`): multiple shooting over the states, input blocking with
N_b = 6 (eq. (17k), `eq:blocking`) over a horizon of N = 72 steps of 5 min, hard bounds
65-85 °C on T0s and a rate limit of 5 K between consecutive blocks, soft bounds on T0r
(40-70 °C), P0 (0.1-10 MW) and every load supply temperature Ts_i (at most 85 °C; at least
70 °C on steps 84-228 and 65 °C otherwise, so 65 °C over the whole horizon of steps 0-71),
economic cost sum c_el P0 tau_s / eta in € with eta = 2.5, and the terminal cost
10 €/K² sum_i (Ts_i - 75 °C)^2 at the last step. The slacks have a linear penalty only
(1000 € per K or MW and step): one slack shared by the two bounds of T0r, one shared by those
of P0, one per bound of each Ts_i.

The model is a GRU in the PyTorch convention (gates r, z, n) with seeded random weights:
`--arch gru` a stack of GRU layers and a linear read-out, `--arch pigru` the AROMA PI-GRU
wiring (5 load sub-networks and one return sub-network, Section 3.2, `sec:pbrnn`); `--sizes`
lists the states per layer or per sub-network. The price (€/MWh) and the demands (kW) are
synthetic sinusoids; the model signals are normalised with fixed plausible statistics (T0s
75 +- 5 °C, demands 800 +- 300 kW, ...). The problem is solved `--solves` times (default 3),
solve s with seed s for the initial state and the demands' phases; each solve prints its wall
time (s), Ipopt iterations, status and objective J (€), then the median solve time (s).

This is not the same problem as ours (other weights, other slacks, no rate limit from the last
applied input): it times a problem of the same structure and size. For the same problem on a
trained model see `same_problem_casadi.py` next to this file.

Set-up, in a scratch virtual environment (CasADi is not a dependency of the project):

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install numpy casadi

Run, e.g. for the PI-GRU with 30 states and the standard GRUs with 54 and 90 states:

    /tmp/venv/bin/python crates/nmpc/examples/casadi_ipopt_nmpc.py --arch pigru --sizes 3,3,3,4,8,9
    /tmp/venv/bin/python crates/nmpc/examples/casadi_ipopt_nmpc.py --arch gru --sizes 9,9,9,9,9,9
    /tmp/venv/bin/python crates/nmpc/examples/casadi_ipopt_nmpc.py --arch gru --sizes 15,15,15,15,15,15

and, on the same machine and in the same sitting, `cargo bench -p nmpc --bench main`
(`solve/pigru30/cold`, `solve/gru54/cold`, `solve/gru90/cold`); compare the ratio.
`docs/nmpc.md` gives the measurements.
"""
import argparse, json, time
import numpy as np
import casadi as ca

NC = 5
UP = {1: [0], 2: [0], 3: [1], 4: [2, 3], 5: [2, 3]}


def rand_gru(rng, nin, nx, scale=0.5):
    k = scale / np.sqrt(nx)
    return dict(Wi=rng.uniform(-k, k, (3 * nx, nin)), Wh=rng.uniform(-k, k, (3 * nx, nx)),
                bi=rng.uniform(-k, k, 3 * nx), bh=rng.uniform(-k, k, 3 * nx))


def gru_step(p, x, u):
    nx = x.shape[0]
    gi = ca.mtimes(p["Wi"], u) + p["bi"]
    gh = ca.mtimes(p["Wh"], x) + p["bh"]
    r = 1 / (1 + ca.exp(-(gi[0:nx] + gh[0:nx])))
    z = 1 / (1 + ca.exp(-(gi[nx:2 * nx] + gh[nx:2 * nx])))
    n = ca.tanh(gi[2 * nx:] + r * gh[2 * nx:])
    return (1 - z) * n + z * x


def build_model(arch, sizes, rng):
    """returns f(x,u)->(x+, y) on normalised signals; u=[T0s,P1..P5], y=[T0r,q0,(Ts,Tc,qc)_i]."""
    nx = sum(sizes)
    x = ca.SX.sym("x", nx); u = ca.SX.sym("u", 1 + NC)
    if arch == "gru":
        layers, nin, off, h = [], 1 + NC, 0, u
        xs = []
        for s in sizes:
            p = rand_gru(rng, nin, s)
            hn = gru_step(p, x[off:off + s], h)
            xs.append(hn); h = hn; nin = s; off += s
        Wo = rng.uniform(-0.5, 0.5, (2 + 3 * NC, sizes[-1]))
        y = ca.mtimes(Wo, h)
        xn = ca.vertcat(*xs)
    else:
        offs = np.cumsum([0] + sizes)
        ts = {0: u[0]}; ptot = ca.sum1(u[1:]); xs = [None] * 6; yl = {}
        for i in range(1, NC + 1):
            inp = ca.vertcat(*[ts[j] for j in UP[i]], u[i], ptot - u[i])
            p = rand_gru(rng, inp.shape[0], sizes[i - 1])
            xs[i - 1] = gru_step(p, x[offs[i - 1]:offs[i]], inp)
            Wo = rng.uniform(-0.5, 0.5, (3, sizes[i - 1]))
            yl[i] = ca.mtimes(Wo, xs[i - 1]); ts[i] = yl[i][0]
        rin = ca.vertcat(*[yl[i][1:3] for i in range(1, NC + 1)])
        p = rand_gru(rng, 2 * NC, sizes[5])
        xs[5] = gru_step(p, x[offs[5]:offs[6]], rin)
        Wo = rng.uniform(-0.5, 0.5, (2, sizes[5]))
        y = ca.vertcat(ca.mtimes(Wo, xs[5]), *[yl[i] for i in range(1, NC + 1)])
        xn = ca.vertcat(*xs)
    return ca.Function("f", [x, u], [xn, y]), nx


def solve(f, nx, N=72, Nb=6, seed=0):
    rng = np.random.default_rng(seed)
    # de-normalisation of outputs / normalisation of inputs (plausible physical ranges)
    ymu = np.array([50, 30] + [75, 45, 6] * NC, float); ysd = np.array([5, 5] + [5, 3, 1.5] * NC, float)
    umu = np.array([75] + [800] * NC, float); usd = np.array([5] + [300] * NC, float)
    k = np.arange(N)
    price = 60 + 40 * np.sin(2 * np.pi * (k * 5 / 60 - 8) / 24)  # EUR/MWh
    Pd = 800 + 300 * np.sin(2 * np.pi * (k[:, None] * 5 / 60 - 6) / 24 + rng.uniform(0, 1, NC))
    lb_ts = np.where((k >= 84) & (k <= 228), 70.0, 65.0)
    opti = ca.Opti()
    X = opti.variable(nx, N + 1); V = opti.variable(1, N // Nb); S = opti.variable(2 + 2 * NC, N)
    opti.subject_to(X[:, 0] == rng.uniform(-0.3, 0.3, nx))
    J = 0
    for kk in range(N):
        T0s = V[0, kk // Nb]
        un = ca.vertcat((T0s - umu[0]) / usd[0], (Pd[kk] - umu[1:]) / usd[1:])
        xn, yn = f(X[:, kk], un)
        opti.subject_to(X[:, kk + 1] == xn)
        y = yn * ysd + ymu
        P0 = 4186 * y[1] * (T0s - y[0]) / 1e6
        J += price[kk] * P0 / 2.5 * (5 / 60)
        s = S[:, kk]
        opti.subject_to(s >= 0)
        opti.subject_to(y[0] >= 40 - s[0]); opti.subject_to(y[0] <= 70 + s[0])
        opti.subject_to(P0 >= 0.1 - s[1]); opti.subject_to(P0 <= 10 + s[1])
        for i in range(NC):
            ts = y[2 + 3 * i]
            opti.subject_to(ts >= lb_ts[kk] - s[2 + i]); opti.subject_to(ts <= 85 + s[2 + NC + i])
        J += 1e3 * ca.sum1(s)
        if kk == N - 1:
            J += 10 * ca.sum1((ca.vertcat(*[y[2 + 3 * i] for i in range(NC)]) - 75) ** 2)
    opti.subject_to(opti.bounded(65, V, 85))
    for j in range(N // Nb - 1):
        opti.subject_to(opti.bounded(-5, V[0, j + 1] - V[0, j], 5))
    opti.minimize(J)
    opti.set_initial(V, 75)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 500})
    t0 = time.perf_counter()
    sol = opti.solve_limited()
    dt = time.perf_counter() - t0
    st = opti.stats()
    return dt, st["iter_count"], st["return_status"], float(sol.value(J))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", default="pigru")
    ap.add_argument("--sizes", default="3,3,3,4,8,9")
    ap.add_argument("--solves", type=int, default=3)
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")]
    f, nx = build_model(a.arch, sizes, np.random.default_rng(1))
    rows = [solve(f, nx, seed=s) for s in range(a.solves)]
    for r in rows:
        print("solve_s %.3f iters %d %s J=%.2f" % r)
    print("median_solve_s", sorted(r[0] for r in rows)[len(rows) // 2])
