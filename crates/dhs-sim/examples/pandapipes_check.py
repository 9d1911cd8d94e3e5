"""Steady-state cross-check of our plant simulator (`dhs-sim`) against pandapipes.

Builds each network twice, once as a pandapipes net and once as our network TOML
(`docs/formats.md` §2), solves pandapipes' steady pipe flow with heat transfer
(`pipeflow(mode="sequential")`: hydraulics, then temperatures) and our steady state
(`Simulator::init_steady` through the `steady_state` example next to this file, the call
`cargo xtask export --steady` makes), and prints Markdown tables of pipe mass flows, pressure
drops per pipe, pipe outlet and load supply temperatures, ours against pandapipes'.

Networks:

- pandapipes' own heat-transfer test networks converted from OpenModelica
  (`pandapipes.networks.simple_heat_transfer_networks`: `one_pipe`, `two_pipes`, `t_cross`,
  `delta`, `delta_2sinks`): one `ext_grid` (fixed pressure and temperature) and `sink`s with
  fixed mass flow, constant fluid properties. Their stored OpenModelica results (`p_om`,
  `v_om`) are printed beside them;
- three networks defined here with district-heating pipe sizes: a single 1.5 km pipe
  (`single`), a tree with five sinks (`tree`) and a meshed network with two loops (`meshed`),
  with constant fluid properties equal to our defaults, and the tree once more with
  pandapipes' temperature-dependent `"water"` (`tree_water`).

Mapping: the `ext_grid` junction is our station, its `t_k` our supply temperature T0s; each
sink is one of our loads whose flow is pinned at `max_flow_kg_s` = the sink's mass flow by
`min_flow_fraction = 1` (`docs/formats.md` §8: the valve's lower limit equals its upper
limit, so the controller holds q = q_max whatever the demand); every other junction is our
junction; pipe length, inner diameter, roughness `k_mm`, `u_w_per_m2k` and `text_k` map to
`length_m`, `diameter_m`, `roughness_m`, `u_w_m2k` and the ground temperature (pandapipes
computes the loss with the outer diameter, which defaults to the inner one and is left so).
A pipe on a cycle, or one whose declared direction points towards the station, is
`bidirectional` in our TOML. Fluid: our `[fluid]` gets pandapipes' constant density,
heat capacity and viscosity; for `tree_water` it gets pandapipes' water at T0s. Only the
supply network is compared (pandapipes solves one pipe network; ours adds the return twin).
pandapipes runs with `friction_model="swamee-jain"` (our turbulent correlation) and once more
with `"colebrook"` to show the spread between correlations.

Set-up, in a scratch virtual environment (pandapipes is not a dependency of the project):

    python3 -m venv /tmp/venv-pp && /tmp/venv-pp/bin/pip install pandapipes==0.16.0

Run from the workspace root (builds and runs the `steady_state` example in release mode):

    /tmp/venv-pp/bin/python crates/dhs-sim/examples/pandapipes_check.py > /tmp/pandapipes_check.md

`--cells 10,1,0.1` (the default) lists the cell lengths (m, `cell_length_m`) of our runs: the
steady temperatures of our implicit-upwind scheme converge to the exponential profile at
first order in the cell length. `--bin PATH` runs an already built `steady_state` binary
instead of `cargo run`. `docs/validation.md` gives the results.
"""
import argparse, json, math, os, subprocess, sys, tempfile, warnings

import networkx as nx
import pandapipes as pp
import pandapipes.networks.simple_heat_transfer_networks as htn
from pandapipes.idx_branch import IdxBranch
from pandapipes.properties.fluids import create_constant_fluid, get_fluid

warnings.filterwarnings("ignore")
K0 = 273.15


def run_ours(bin_cmd, toml_text, t0s_c, cell_m, tmp):
    net_path = os.path.join(tmp, "net.toml")
    cfg_path = os.path.join(tmp, "sim.toml")
    with open(net_path, "w") as f:
        f.write(toml_text)
    with open(cfg_path, "w") as f:
        f.write(f"[sim]\nmin_flow_fraction = 1.0\ncell_length_m = {cell_m!r}\n")
    out = subprocess.run(bin_cmd + [net_path, repr(t0s_c), cfg_path], check=True,
                         capture_output=True, text=True).stdout
    res = json.loads(out)
    assert res["hydraulics_converged"], "our loop hydraulics did not converge"
    return res


def run_pp(net, friction_model, mode):
    pp.pipeflow(net, mode=mode, friction_model=friction_model, stop_condition="tol",
                tol_p=1e-9, tol_m=1e-9, tol_T=1e-9, tol_res=1e-9, max_iter_hyd=100,
                max_iter_therm=100, max_iter_bidirect=100, max_iter_colebrook=100,
                tolerance_colebrook=1e-12)
    rj, rp = net.res_junction.copy(), net.res_pipe.copy()
    # The temperature leaving each pipe: TOUTINIT of the pipe's last section in the flow
    # direction, from the internal branch table (sections in declared order). res_pipe's
    # t_outlet_k is the declared-last section's, which for a reversed flow through several
    # sections is the first one downstream of the inlet; t_to_k is the mixed node temperature.
    branch = net["_pit"]["branch"]
    elem = branch[:, IdxBranch.ELEMENT_IDX].astype(int)
    assert len(branch) == int(net.pipe.sections.sum()), "pipes are the only branches"
    pipes = []
    for i in net.pipe.index:
        m = float(rp.mdot_from_kg_per_s[i])
        rows = branch[elem == i]
        t_out = rows[-1 if m >= 0 else 0, IdxBranch.TOUTINIT]
        pipes.append(dict(flow=m, dp=(rp.p_from_bar[i] - rp.p_to_bar[i]) * 1e5,
                          t_out=float(t_out) - K0, t_outlet_k=float(rp.t_outlet_k[i]) - K0,
                          re=float(rp.reynolds[i]), v=float(rp.v_mean_m_per_s[i])))
    return dict(pipes=pipes, t_node={j: float(rj.t_k[j]) - K0 for j in net.junction.index})


def to_toml(net, name, fluid_t_k):
    """Our network description of a pandapipes net with one ext_grid and sinks."""
    fl = get_fluid(net)
    rho = float(fl.get_density(fluid_t_k))
    cp = float(fl.get_heat_capacity(fluid_t_k))
    mu = float(fl.get_viscosity(fluid_t_k))
    text = set(float(t) for t in net.pipe.text_k)
    assert len(text) == 1, "one ground temperature for all pipes"
    assert (net.junction.height_m == net.junction.height_m.iloc[0]).all(), "no height differences"
    assert len(net.ext_grid) == 1 and ("source" not in net or len(net.source) == 0)
    assert (net.pipe.loss_coefficient == 0).all() and net.pipe.outer_diameter_mm.isna().all()
    station = int(net.ext_grid.junction.iloc[0])
    sinks = {int(j): float(m) for j, m in zip(net.sink.junction, net.sink.mdot_kg_per_s)}
    assert len(sinks) == len(net.sink), "one sink per junction"
    g = nx.Graph()
    g.add_edges_from((int(a), int(b)) for a, b in zip(net.pipe.from_junction, net.pipe.to_junction))
    bridges = set(frozenset(e) for e in nx.bridges(g))
    dist = nx.shortest_path_length(g, station)
    lines = [f'name = "{name}"', "", "[fluid]", f"density_kg_m3 = {rho!r}",
             f"specific_heat_j_kgk = {cp!r}", f"viscosity_pa_s = {mu!r}", "", "[ground]",
             f"temperature_c = {text.pop() - K0!r}", ""]
    for j in net.junction.index:
        lines += ["[[node]]", f"id = {j}", f"x_m = {10.0 * j}", "y_m = 0.0"]
        if j == station:
            lines.append('kind = "station"')
        elif j in sinks:
            # design power: the sink's flow cooled by 30 K; the flow is pinned at max_flow_kg_s
            lines += ['kind = "load"', f"design_power_kw = {sinks[j] * cp * 30.0 / 1000.0!r}",
                      "return_setpoint_c = 45.0", f"max_flow_kg_s = {sinks[j]!r}"]
        else:
            lines.append('kind = "junction"')
        lines.append("")
    for _, p in net.pipe.iterrows():
        a, b = int(p.from_junction), int(p.to_junction)
        bidir = frozenset((a, b)) not in bridges or dist[a] > dist[b]
        lines += ["[[pipe]]", f"from = {a}", f"to = {b}", f"length_m = {p.length_km * 1000.0!r}",
                  f"diameter_m = {p.inner_diameter_mm / 1000.0!r}",
                  f"roughness_m = {p.k_mm / 1000.0!r}", f"u_w_m2k = {float(p.u_w_per_m2k)!r}",
                  f"bidirectional = {'true' if bidir else 'false'}", ""]
    return "\n".join(lines)


def const_fluid(rho, cp, mu):
    return create_constant_fluid("constant_water", "liquid", density=rho, viscosity=mu,
                                 heat_capacity=cp, compressibility=1.0, der_compressibility=0.0)


def build(name, pipes, sinks, t0s_c, t_ground_c, fluid):
    """A pandapipes net: junction 0 the ext_grid at 5 bar and t0s_c, pipes (from, to, L m,
    D m, k m, U W/m2K), sinks {junction: kg/s}."""
    net = pp.create_empty_network(name, fluid=fluid)
    n = 1 + max(max(a, b) for a, b, *_ in pipes)
    for _ in range(n):
        pp.create_junction(net, pn_bar=5.0, tfluid_k=t0s_c + K0)
    pp.create_ext_grid(net, 0, p_bar=5.0, t_k=t0s_c + K0)
    for a, b, length, d, k, u in pipes:
        pp.create_pipe_from_parameters(net, a, b, length_km=length / 1000.0,
                                       inner_diameter_mm=d * 1000.0, k_mm=k * 1000.0,
                                       u_w_per_m2k=u, text_k=t_ground_c + K0, sections=1)
    for j, m in sinks.items():
        pp.create_sink(net, j, mdot_kg_per_s=m)
    return net


# Our defaults (docs/formats.md §2), used as constant properties in the networks defined here.
RHO, CP, MU = 983.0, 4186.0, 4.7e-4


def custom_nets():
    single = ([(0, 1, 1500.0, 0.1071, 1e-4, 0.5)], {1: 3.0})
    tree = ([(0, 1, 400.0, 0.1603, 1e-4, 0.4), (1, 2, 300.0, 0.1325, 1e-4, 0.4),
             (2, 3, 250.0, 0.1071, 1e-4, 0.4), (1, 4, 150.0, 0.0703, 1e-4, 0.6),
             (2, 5, 120.0, 0.0545, 1e-4, 0.6), (3, 6, 200.0, 0.0825, 1e-4, 0.6),
             (3, 7, 100.0, 0.0545, 1e-4, 0.6), (6, 8, 80.0, 0.0431, 1e-4, 0.8)],
            {4: 0.8, 5: 0.6, 6: 1.2, 7: 0.5, 8: 0.4})
    meshed = ([(0, 1, 500.0, 0.1603, 1e-4, 0.4), (1, 2, 300.0, 0.1071, 1e-4, 0.5),
               (2, 3, 250.0, 0.1071, 1e-4, 0.5), (3, 4, 350.0, 0.1071, 1e-4, 0.5),
               (4, 1, 280.0, 0.1071, 1e-4, 0.5), (2, 4, 400.0, 0.0703, 1e-4, 0.6),
               (3, 5, 60.0, 0.0545, 1e-4, 0.8)],
              {2: 1.5, 3: 1.0, 4: 0.8, 5: 0.7})
    t0s, tg = 80.0, 10.0
    c = lambda: const_fluid(RHO, CP, MU)
    return [("single", build("single", *single, t0s, tg, c()), None),
            ("tree", build("tree", *tree, t0s, tg, c()), None),
            ("meshed", build("meshed", *meshed, t0s, tg, c()), None),
            ("tree_water", build("tree_water", *tree, t0s, tg, "water"), t0s + K0)]


def om_nets():
    out = []
    for n in ["one_pipe", "two_pipes", "t_cross", "delta", "delta_2sinks"]:
        net = getattr(htn, "heat_transfer_" + n)()
        out.append(("om_" + n, net, None))
    return out


def rel(a, b):
    return (a - b) / abs(b) if b != 0 else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", default="10,1,0.1")
    ap.add_argument("--bin", default=None)
    args = ap.parse_args()
    cells = [float(c) for c in args.cells.split(",")]
    bin_cmd = [args.bin] if args.bin else [
        "cargo", "run", "--quiet", "--release", "-p", "dhs-sim", "--example", "steady_state", "--"]
    print(f"pandapipes {pp.__version__}; our cell lengths {cells} m\n")
    summary = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, net, fluid_t in om_nets() + custom_nets():
            t0s_c = float(net.ext_grid.t_k.iloc[0]) - K0
            # Constant fluids: any temperature gives the same properties.
            toml_text = to_toml(net, name, fluid_t if fluid_t is not None else t0s_c + K0)
            # Constant properties: the hydraulics do not depend on the temperatures, and
            # "sequential" (hydraulics, then heat) is the mode of pandapipes' own tests. With
            # temperature-dependent water, "sequential" evaluates density and viscosity at the
            # junctions' initial tfluid_k; "bidirectional" iterates both to the coupled solution.
            mode = "sequential" if fluid_t is None else "bidirectional"
            ref = run_pp(net, "swamee-jain", mode)
            cw = run_pp(net, "colebrook", mode)
            ours = {c: run_ours(bin_cmd, toml_text, t0s_c, c, tmp) for c in cells}
            o0 = ours[cells[0]]
            fl = get_fluid(net)
            tg = float(net.pipe.text_k.iloc[0]) - K0
            print(f"## {name}\n")
            print(f"pandapipes mode {mode}; T0s {t0s_c:.2f} °C, ground {tg:.2f} °C, fluid rho "
                  f"{o0_f(toml_text, 'density_kg_m3')} kg/m³, c_w "
                  f"{o0_f(toml_text, 'specific_heat_j_kgk')} J/(kg K), mu "
                  f"{o0_f(toml_text, 'viscosity_pa_s')} Pa s\n")
            has_om = "p_om" in net.junction
            hdr = ("| pipe | L m | D mm | U W/m²K | Re | flow ours kg/s | flow pp | rel | "
                   "dp ours Pa | dp pp (SJ) | rel | dp pp (CW) | rel ours-CW |")
            if has_om:
                hdr += " dp OpenModelica | v OpenModelica / v pp |"
            print(hdr)
            print("|" + "---|" * (hdr.count("|") - 1))
            dmax = dict(flow=0.0, dp=0.0, dp_cw=0.0, dt={c: 0.0 for c in cells}, tload={c: 0.0 for c in cells})
            for k, (pi, p) in enumerate(net.pipe.iterrows()):
                a, b = int(p.from_junction), int(p.to_junction)
                q, dp = o0["pipes"][k]["flow_kg_s"], o0["pipes"][k]["dp_pa"]
                r = ref["pipes"][k]
                row = (f"| {a}→{b} | {p.length_km * 1000:.0f} | {p.inner_diameter_mm:.1f} | "
                       f"{p.u_w_per_m2k:g} | {r['re']:.0f} | {q:.5f} | {r['flow']:.5f} | "
                       f"{rel(q, r['flow']):.1e} | {dp:.1f} | {r['dp']:.1f} | {rel(dp, r['dp']):.1e} | "
                       f"{cw['pipes'][k]['dp']:.1f} | {rel(dp, cw['pipes'][k]['dp']):.1e} |")
                if has_om:
                    p_om = net.junction.p_om
                    dp_om = (p_om[a] - p_om[b]) * 1e5
                    row += f" {dp_om:.1f} | {float(p.v_om) / r['v']:.4f} |"
                print(row)
                dmax["flow"] = max(dmax["flow"], abs(rel(q, r["flow"])))
                dmax["dp"] = max(dmax["dp"], abs(rel(dp, r["dp"])))
                dmax["dp_cw"] = max(dmax["dp_cw"], abs(rel(dp, cw["pipes"][k]["dp"])))
            print()
            hdr = "| pipe | T_out pp °C | " + " | ".join(f"ours dx={c:g} m | diff K" for c in cells) + " |"
            single = len(net.pipe) == 1
            notes = []
            if single:
                hdr += " analytic °C |"
            print(hdr)
            print("|" + "---|" * (hdr.count("|") - 1))
            for k, (pi, p) in enumerate(net.pipe.iterrows()):
                a, b = int(p.from_junction), int(p.to_junction)
                r = ref["pipes"][k]
                cols = []
                for c in cells:
                    t = ours[c]["pipes"][k]["t_out_c"]
                    cols.append(f"{t:.4f} | {t - r['t_out']:+.4f}")
                    dmax["dt"][c] = max(dmax["dt"][c], abs(t - r["t_out"]))
                row = f"| {a}→{b} | {r['t_out']:.4f} | " + " | ".join(cols) + " |"
                if abs(r["t_outlet_k"] - r["t_out"]) > 1e-6:
                    notes.append(f"pipe {a}→{b}: pandapipes' `res_pipe.t_outlet_k` is "
                                 f"{r['t_outlet_k']:.4f} °C (its declared-last section; the flow "
                                 f"is reversed), the pipe's outlet {r['t_out']:.4f} °C")
                if single:
                    m = abs(r["flow"])
                    cpv = float(fl.get_heat_capacity(t0s_c + K0))
                    ana = tg + (t0s_c - tg) * math.exp(-p.u_w_per_m2k * math.pi * p.inner_diameter_mm / 1000 * p.length_km * 1000 / (cpv * m))
                    row += f" {ana:.4f} |"
                print(row)
            print()
            for n in notes:
                print(f"- {n}")
            if notes:
                print()
            hdr = "| load (sink junction) | T_s pp °C | " + " | ".join(f"ours dx={c:g} m | diff K" for c in cells) + " |"
            print(hdr)
            print("|" + "---|" * (hdr.count("|") - 1))
            for i, ld in enumerate(o0["loads"]):
                tpp = ref["t_node"][ld["id"]]
                cols = []
                for c in cells:
                    t = ours[c]["loads"][i]["ts_c"]
                    cols.append(f"{t:.4f} | {t - tpp:+.4f}")
                    dmax["tload"][c] = max(dmax["tload"][c], abs(t - tpp))
                print(f"| {ld['id']} | {tpp:.4f} | " + " | ".join(cols) + " |")
            print()
            summary.append((name, dmax))
        print("## Summary (largest differences over the network's pipes and loads)\n")
        hdr = ("| network | flow rel | dp rel vs pp SJ | dp rel vs pp CW | " +
               " | ".join(f"T_out K dx={c:g}" for c in cells) + " | " +
               " | ".join(f"T_s load K dx={c:g}" for c in cells) + " |")
        print(hdr)
        print("|" + "---|" * (hdr.count("|") - 1))
        for name, d in summary:
            print(f"| {name} | {d['flow']:.1e} | {d['dp']:.1e} | {d['dp_cw']:.1e} | " +
                  " | ".join(f"{d['dt'][c]:.4f}" for c in cells) + " | " +
                  " | ".join(f"{d['tload'][c]:.4f}" for c in cells) + " |")


def o0_f(toml_text, key):
    for line in toml_text.splitlines():
        if line.startswith(key + " ="):
            return f"{float(line.split('=')[1]):.6g}"
    return "?"


if __name__ == "__main__":
    main()
