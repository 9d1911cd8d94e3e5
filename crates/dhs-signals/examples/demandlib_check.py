"""Hourly cross-check of our BDEW heat demand (`cargo xtask demand`, `dhs_signals::demand`)
against demandlib's own implementation (`demandlib.bdew.HeatBuilding`) on the same weather.

For each committed weather file (`datasets/weather/try2010_*.csv`) and both wind classes, the
script writes a star network of eight loads of different building classes (EFH and MFH of
several age classes, and the commercial GHD, GKO, GBA, GMK), runs `xtask demand` over the
whole year (`--start 01-01 --days 365`) and over a heating season that wraps the year's end
(`--start 10-01 --days 212`), without per-building variation (`--variation 0`), and compares
every hour with demandlib's profile on the same inputs:

- weather: demandlib reads its own TRY 2010 file (`demandlib.vdi.dwd_try
  .read_dwd_weather_file`) and the script checks that its temperatures equal the CSV's;
- the calendar: the hourly index of 2010 from 1 January 00:00 (the CSV's labelling), no
  holidays (demandlib's default), hot water included (`ww_incl=True`);
- scaling: demandlib takes an annual demand; the script gives it the annual demand that makes
  each load's `design_power_kw` its mean demand on a day at the design temperature
  (A = 24 · P_design · Σ_days h(T_geo) F / h(T_design), with demandlib's own h, F and T_geo),
  T_design the one our run used (its `.meta.json`), checked against demandlib's coldest
  weighted day.

It prints, per case, the largest and the mean relative hourly deviation |ours − demandlib| /
demandlib, the hour and load of the largest, and the hours where both are zero (an hour
factor of 0: GBA in the warmest temperature interval; counted as no deviation). Set-up, in a scratch virtual environment
(demandlib is not a dependency of the project):

    python3 -m venv /tmp/venv-dl && /tmp/venv-dl/bin/pip install demandlib==0.2.2

Run from the workspace root (`cargo run -p xtask` builds the command; `--bin PATH` runs an
already built xtask binary instead):

    /tmp/venv-dl/bin/python crates/dhs-signals/examples/demandlib_check.py

`docs/demand.md` gives the result.
"""
import argparse, json, os, pathlib, subprocess, sys, tempfile

import numpy as np
import pandas as pd
from demandlib.bdew.heat_building import HeatBuilding
from demandlib.vdi.dwd_try import read_dwd_weather_file
import demandlib

ROOT = pathlib.Path(__file__).resolve().parents[3]
WEATHER = {10: "try2010_10_hof.csv", 12: "try2010_12_mannheim.csv"}
# (id, design kW, BDEW type, age class or None)
LOADS = [(1, 120.0, "EFH", 1), (2, 80.0, "EFH", 7), (3, 400.0, "MFH", None), (4, 250.0, "MFH", 3),
         (5, 300.0, "GHD", None), (6, 150.0, "GKO", None), (7, 60.0, "GBA", None),
         (8, 500.0, "GMK", None)]


def network_toml():
    lines = ['name = "demandlib_check"', "", "[[node]]", "id = 0", 'kind = "station"']
    for i, kw, kind, age in LOADS:
        lines += ["", "[[node]]", f"id = {i}", 'kind = "load"', f"design_power_kw = {kw}",
                  "return_setpoint_c = 45.0", f'building_class = "{kind}"']
        if age is not None:
            lines.append(f"building_age_class = {age}")
    for i, *_ in LOADS:
        lines += ["", "[[pipe]]", "from = 0", f"to = {i}", "length_m = 100.0", "diameter_m = 0.1"]
    return "\n".join(lines) + "\n"


def run_ours(xtask, net, weather, start, days, windy, out):
    cmd = xtask + ["demand", "--network", str(net), "--weather", str(weather), "--start", start,
                   "--days", str(days), "--seed", "1", "--variation", "0", "--out", str(out)]
    if windy:
        cmd.append("--windy")
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    meta = json.loads(out.with_name(out.stem + ".meta.json").read_text())
    return pd.read_csv(out), meta


def demandlib_year(temperature, kind, age, windy, design_kw, t_design):
    """demandlib's hourly profile of one load over the year, scaled to the design power."""
    idx = pd.date_range("2010-01-01 00:00", periods=8760, freq="h")
    kw = dict(temperature=temperature, shlp_type=kind, building_class=age if age is not None else (11 if kind in ("EFH", "MFH") else 0),
              wind_class=int(windy), ww_incl=True, annual_heat_demand=1.0)
    hb = HeatBuilding(idx, **kw)
    norm = np.asarray(hb.get_normalized_bdew_profile(), dtype=float)
    a, b, c, d = hb.get_sigmoid_parameters()
    h = lambda t: a / (1 + (b / (t - 40)) ** c) + d
    t_geo = np.asarray(hb.df["temperature_geo"], dtype=float)
    f = hb.get_weekday_parameters()
    annual = 24.0 * design_kw * float(np.sum(h(t_geo) * f) / 24.0) / h(t_design)
    return norm * annual, float(t_geo.min())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", help="an already built xtask binary")
    args = ap.parse_args()
    xtask = [args.bin] if args.bin else ["cargo", "run", "-q", "-p", "xtask", "--"]
    res = pathlib.Path(demandlib.__file__).parent / "vdi" / "resources_weather"
    print(f"demandlib {demandlib.__version__}\n")
    print("| weather | windy | period | hours × loads | max rel. dev. | mean rel. dev. | largest at | hours of zero demand (both) |")
    print("|---|---|---|---|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        net = tmp / "net.toml"
        net.write_text(network_toml())
        for region, name in WEATHER.items():
            ours_weather = pd.read_csv(ROOT / "datasets" / "weather" / name)
            dwd = read_dwd_weather_file(str(res / f"TRY2010_{region:02d}_Jahr.dat"))
            t_dl = np.asarray(dwd["TAMB"], dtype=float)
            if not np.array_equal(t_dl, ours_weather["T_out"].to_numpy()):
                sys.exit(f"error: {name}: temperatures differ from demandlib's TRY file")
            temperature = pd.Series(t_dl)
            for windy in (False, True):
                for start, days, first in (("01-01", 365, 0), ("10-01", 212, 273 * 24)):
                    out = tmp / f"d_{region}_{windy}_{start}.csv"
                    ours, meta = run_ours(xtask, net, ROOT / "datasets" / "weather" / name,
                                          start, days, windy, out)
                    t_design = meta["design_t_out_c"]
                    devs, where, zeros = [], None, 0
                    for i, kw, kind, age in LOADS:
                        year, t_min = demandlib_year(temperature, kind, age, windy, kw, t_design)
                        if abs(t_min - t_design) > 1e-6:
                            sys.exit(f"error: design temperature {t_design} vs demandlib's "
                                     f"coldest weighted day {t_min}")
                        hours = (first + np.arange(days * 24)) % 8760
                        ref = year[hours]
                        mine = ours[f"demand_frac_{i}"].to_numpy() * kw
                        # an hour factor of 0 (GBA in the warmest interval) gives 0 in both:
                        # deviation 0 there; ours non-zero where demandlib's is 0 counts as inf
                        pos = ref > 0
                        rel = np.where(pos, np.abs(mine - ref) / np.where(pos, ref, 1.0),
                                       np.where(mine == 0, 0.0, np.inf))
                        zeros += int(np.sum(~pos))
                        k = int(np.argmax(rel))
                        if where is None or rel[k] > where[0]:
                            where = (rel[k], i, kind, k)
                        devs.append(rel)
                    rel = np.concatenate(devs)
                    worst = max(worst, rel.max())
                    print(f"| {name} | {windy} | {start} + {days} d | {rel.size} | "
                          f"{100 * rel.max():.4f} % | {100 * rel.mean():.4f} % | "
                          f"load {where[1]} ({where[2]}), hour {where[3]} | {zeros} |")
    print(f"\nlargest relative hourly deviation over every case: {100 * worst:.4f} %")


if __name__ == "__main__":
    main()
