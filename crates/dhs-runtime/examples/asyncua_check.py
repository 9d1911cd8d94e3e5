"""Interoperability check of our OPC UA transport against an OPC UA stack that is not ours
(Python `asyncua`, FreeOpcUa's pure-Python client and server).

Two parts, both on localhost with a free port, with the runtime TOML given (the AROMA tag map
`configs/runtime/aroma.toml` by default):

1. **asyncua client -> our emulator.** Starts `cargo xtask emulate --lockstep` on the network
   and scenario given, for two samples after the pre-run. asyncua reads every measurement tag
   of the map and the clock tag (value, status code, source time stamp) and checks: every
   value is a finite Double with status Good and a source time stamp equal to the clock;
   then it writes set-point, mode and heartbeat (Double, UInt32, UInt32) for each sample,
   waits for the clock to advance one sample time, and reads the set-point back. When the
   emulator has finished, its `plant.csv` must show every set-point asyncua wrote, sample by
   sample, and the T0r asyncua read after each sample equal to the plant's T0r of that
   sample to the last bit.
2. **our runtime -> asyncua server.** asyncua serves every tag of the map (namespace index 2,
   the same string node ids), constant plant values time-stamped with its clock tag, the
   three written tags writable. `cargo xtask serve` runs against it for a few cycles; asyncua
   advances its clock by one sample time whenever a new heartbeat arrives (lock-step). One
   tag is served with status Bad from the third cycle on, and one tag of the map is not
   served at all. Checked: the heartbeats asyncua received are 0, 1, 2, ... in order, each
   with the warm-up's set-point (the site's fixed fallback) and mode code 0, and the
   runtime's log names the missing tag `missing` in every cycle and the bad one `bad` from
   the third cycle on.

Set-up, in a scratch virtual environment (asyncua is not a dependency of the project):

    python3 -m venv /tmp/venv-ua && /tmp/venv-ua/bin/pip install asyncua==2.1.0

Run from the workspace root (builds xtask in debug mode with `cargo run -p xtask`):

    /tmp/venv-ua/bin/python crates/dhs-runtime/examples/asyncua_check.py \\
        --network configs/aroma.toml --scenario configs/control/aroma_day.toml \\
        --model MODEL_DIR [--config configs/runtime/aroma.toml]

It prints what it checked and exits non-zero on the first failed check.
"""

import argparse
import asyncio
import csv
import json
import math
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
from datetime import datetime, timedelta, timezone

from asyncua import Client, Server, ua

TAU_S = 300.0


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def check(cond, what):
    if not cond:
        print(f"FAILED: {what}")
        sys.exit(1)
    print(f"ok: {what}")


def config_with_port(path, port, tmp):
    """The runtime TOML with its endpoint on `port` (text edit, the rest unchanged)."""
    text = open(path, encoding="utf-8").read()
    text = re.sub(r'endpoint = "[^"]*"', f'endpoint = "opc.tcp://127.0.0.1:{port}/"', text, count=1)
    out = os.path.join(tmp, "runtime.toml")
    open(out, "w", encoding="utf-8").write(text)
    return out, tomllib.loads(text)


def cargo(*args):
    return ["cargo", "run", "-q", "-p", "xtask", "--", *args]


async def wait_port(port, timeout=600.0):
    t = time.time()
    while time.time() - t < timeout:
        try:
            _, w = await asyncio.open_connection("127.0.0.1", port)
            w.close()
            return
        except OSError:
            await asyncio.sleep(0.2)
    raise TimeoutError(f"nothing listens on {port}")


async def client_part(args, tmp):
    port = free_port()
    cfg_path, cfg = config_with_port(args.config, port, tmp)
    out = os.path.join(tmp, "emulate")
    emu = subprocess.Popen(cargo(
        "emulate", "--config", cfg_path, "--network", args.network, "--scenario",
        args.scenario, "--speed", "inf", "--lockstep", "--cycles", "2", "--out", out))
    await wait_port(port)
    url = f"opc.tcp://127.0.0.1:{port}/"
    tags = cfg["tags"]
    written = []
    t0r_read = []
    async with Client(url=url, timeout=10) as c:
        clock = c.get_node(cfg["opcua"]["clock"])
        sp = c.get_node(cfg["write"]["setpoint"])
        mode = c.get_node(cfg["write"]["mode"])
        hb = c.get_node(cfg["write"]["heartbeat"])
        sc = tomllib.loads(open(args.scenario, encoding="utf-8").read())
        samples = sc["prerun"]["steps"] + 2
        for k in range(samples):
            now = await clock.read_value()
            dvs = {name: await c.get_node(node).read_data_value() for name, node in tags.items()}
            if k in (0, samples - 1):
                for name, dv in dvs.items():
                    v = dv.Value.Value
                    check(dv.Value.VariantType == ua.VariantType.Double and math.isfinite(v),
                          f"sample {k}: {name} = {v} is a finite Double")
                    check(dv.StatusCode.is_good(), f"sample {k}: {name} status Good")
                    check(dv.SourceTimestamp == now,
                          f"sample {k}: {name} source time stamp {dv.SourceTimestamp} = clock {now}")
            t0r_read.append(dvs["T0r"].Value.Value)
            setpoint = 70.0 + 0.25 * (k % 8)
            await sp.write_value(ua.DataValue(ua.Variant(setpoint, ua.VariantType.Double)))
            if k in (0, samples - 1):
                check(await sp.read_value() == setpoint, f"sample {k}: set-point {setpoint} reads back")
            await mode.write_value(ua.DataValue(ua.Variant(1, ua.VariantType.UInt32)))
            # The heartbeat last: the emulator takes the command with it.
            await hb.write_value(ua.DataValue(ua.Variant(k, ua.VariantType.UInt32)))
            written.append(setpoint)
            if k + 1 < samples:
                t = time.time()
                while await clock.read_value() < now + timedelta(seconds=TAU_S):
                    if time.time() - t > 30:
                        check(False, f"sample {k}: the clock advanced")
                    await asyncio.sleep(0.001)
    check(emu.wait(timeout=120) == 0, "the emulator finished its samples")
    rows = list(csv.DictReader(open(os.path.join(out, "plant.csv"), encoding="utf-8")))
    check(len(rows) == len(written), f"{len(rows)} samples, {len(written)} commands")
    check(all(float(r["T0s"]) == w and int(r["heartbeat"]) == k
              for k, (r, w) in enumerate(zip(rows, written))),
          "every sample ran with the set-point and heartbeat asyncua wrote for it")
    check(all(float(rows[k]["T0r"]) == t0r_read[k + 1] for k in range(len(rows) - 1)),
          "the T0r asyncua read after each sample is the plant's, to the bit")


async def server_part(args, tmp):
    port = free_port()
    cfg_path, cfg = config_with_port(args.config, port, tmp)
    url = f"opc.tcp://127.0.0.1:{port}/"
    server = Server()
    await server.init()
    server.set_endpoint(url)
    server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
    ns = await server.register_namespace("urn:asyncua:plant")
    check(ns == 2, f"asyncua's namespace index is {ns}")
    plant = await server.nodes.objects.add_folder(ua.NodeId("Plant", ns), "Plant")
    epoch = datetime(2026, 1, 1, tzinfo=timezone.utc)
    clock_id = ua.NodeId.from_string(cfg["opcua"]["clock"])
    clock = await plant.add_variable(clock_id, "clock", epoch, ua.VariantType.DateTime)
    names = sorted(cfg["tags"])
    missing = names[-1]
    bad = "T0r"
    values = {}
    for name in names:
        if name == missing:
            continue
        v = 45.0 if name.startswith(("T0r", "Tc_")) else 75.0 if name.startswith("Ts_") else 1.0 if name.startswith(("q0", "qc_")) else 100.0
        node_id = ua.NodeId.from_string(cfg["tags"][name])
        values[name] = (await plant.add_variable(node_id, name, v, ua.VariantType.Double), v)
    written = {}
    for key, vt in [("setpoint", ua.VariantType.Double), ("mode", ua.VariantType.UInt32),
                    ("heartbeat", ua.VariantType.UInt32)]:
        node = await plant.add_variable(ua.NodeId.from_string(cfg["write"][key]), key,
                                        ua.Variant(0, vt) if vt != ua.VariantType.Double else 0.0, vt)
        await node.set_writable()
        written[key] = node
    cycles = 6

    async def publish(now, k):
        await clock.write_value(ua.DataValue(ua.Variant(now, ua.VariantType.DateTime),
                                             SourceTimestamp=now, ServerTimestamp=now))
        for name, (node, v) in values.items():
            status = ua.StatusCode(ua.StatusCodes.Bad) if name == bad and k >= 2 else ua.StatusCode(ua.StatusCodes.Good)
            await node.write_value(ua.DataValue(ua.Variant(v, ua.VariantType.Double), status,
                                                SourceTimestamp=now, ServerTimestamp=now))

    received = []
    async with server:
        now = epoch
        await publish(now, 0)
        out = os.path.join(tmp, "serve")
        proc = await asyncio.create_subprocess_exec(*cargo(
            "serve", "--config", cfg_path, "--network", args.network, "--scenario", args.scenario,
            "--model", args.model, "--out", out, "--until-cycle", str(cycles), "--poll-ms", "5"))
        last = None
        t = time.time()
        done = False
        while not done and time.time() - t < 900:
            # One more look at the written tags after serve has exited (its last write).
            done = proc.returncode is not None
            hb = await written["heartbeat"].read_value()
            sp = await written["setpoint"].read_value()
            md = await written["mode"].read_value()
            if (received or sp != 0.0) and hb != last:
                received.append((hb, sp, md))
                last = hb
                now = now + timedelta(seconds=TAU_S)
                await publish(now, len(received))
            try:
                await asyncio.wait_for(proc.wait(), 0.005)
            except asyncio.TimeoutError:
                pass
        check(proc.returncode == 0, f"serve exited with {proc.returncode}")
    fallback = cfg["modes"]["fallback_t0s_c"]
    check([r[0] for r in received] == list(range(cycles)), f"heartbeats {[r[0] for r in received]}")
    check(all(r[1] == fallback and r[2] == 0 for r in received),
          f"every cycle wrote the warm-up's set-point {fallback} and mode 0: {received}")
    log = [json.loads(l) for l in open(os.path.join(out, "log.jsonl"), encoding="utf-8")]
    check(len(log) == cycles, f"{len(log)} log lines")
    check(all(r["checks"][missing] == "missing" for r in log), f"{missing} is missing in every cycle")
    check([r["checks"][bad] for r in log] == ["ok", "ok"] + ["bad"] * (cycles - 2),
          f"{bad} is bad from the third cycle on: {[r['checks'][bad] for r in log]}")
    others = [n for n in names if n not in (missing, bad)]
    check(all(r["checks"][n] in ("ok", "stuck") for r in log for n in others),
          "every other tag passes its checks (constant values)")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--config", default="configs/runtime/aroma.toml")
    p.add_argument("--network", default="configs/aroma.toml")
    p.add_argument("--scenario", default="configs/control/aroma_day.toml")
    p.add_argument("--model", required=True)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        print("## asyncua client -> our emulator")
        asyncio.run(client_part(args, tmp))
        print("## our runtime -> asyncua server")
        asyncio.run(server_part(args, tmp))
    print("all checks passed")


if __name__ == "__main__":
    main()
