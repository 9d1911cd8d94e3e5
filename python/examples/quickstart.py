"""The library path end to end from Python, as crates/dhs-control/examples/quickstart.rs:
read the AROMA network, simulate a short MPRBS identification data set on the plant,
identify a small PI-GRU, and run six hours of the paper's control day with the economic NMPC
on the plant, beside the rule-based policy.

    python python/examples/quickstart.py [--epochs 300]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import dhs_pirnn as dp

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=300, help="training epochs")
    args = parser.parse_args()
    network = dp.load_network(ROOT / "configs" / "aroma.toml")
    # Two weeks of MPRBS data (seed 1).
    data = dp.generate_mprbs(network, 4032, 1)
    # The 30-state PI-GRU of configs/train/pi_gru_30.toml, split 70/15/15.
    identified = dp.identify(
        network,
        data,
        ROOT / "configs" / "train" / "pi_gru_30.toml",
        seed=1,
        epochs=args.epochs,
    )
    test = json.loads(identified.test_json)
    print(f"PI-GRU: test FIT {test['fit_mean']:.1f} %, best epoch {identified.best_epoch}")
    # Six hours of the control day from midnight, after a day of rule-based operation.
    scenario, day = dp.load_scenario(ROOT / "configs" / "control" / "aroma_day.toml", network)
    scenario.steps = 72
    model = identified.model()
    for policy in ("nmpc", "rule"):
        run = dp.run_day(network, scenario, day, policy, model=model)
        s = run.summary
        print(
            f"{policy:>4}: cost {s['cost_eur']:.2f} EUR (corrected for storage "
            f"{s['cost_corrected_eur']:.2f} EUR), violation {s['violation_kh']:.3f} K h"
        )


if __name__ == "__main__":
    main()
