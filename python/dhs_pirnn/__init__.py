"""District heating networks in Python: the dhs-pirnn crates on numpy arrays.

Networks (TOML, DHNx CSV, GeoJSON), the finite-volume plant simulator and its MPRBS
identification data, physics-informed RNN models (identify, load, predict, step Jacobians)
and the economic NMPC (one solve, the closed-loop day). Every function is a thin wrapper over
the Rust crates: the same inputs give the same numbers as ``cargo xtask``. Column names are
those of ``docs/formats.md``. This module reads and writes the files; the native module
``dhs_pirnn._native`` takes texts, bytes and float64 arrays.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Union

import numpy as np
import numpy.typing as npt

from ._native import (
    DayProfile,
    DhsError,
    Identified,
    Model,
    Network,
    Nmpc,
    Scenario,
)
from . import _native

__all__ = [
    "DayProfile",
    "DhsError",
    "Identified",
    "Model",
    "Network",
    "Nmpc",
    "Scenario",
    "DayRun",
    "load_network",
    "import_dhnx",
    "import_geojson",
    "simulate",
    "generate_mprbs",
    "load_model",
    "save_model",
    "predict",
    "identify",
    "load_scenario",
    "run_day",
    "to_dataframe",
]

PathLike = Union[str, "os.PathLike[str]"]
FloatArray = npt.NDArray[np.float64]
Columns = dict[str, FloatArray]


def _read(path: PathLike) -> str:
    with open(path, encoding="utf-8") as f:
        return f.read()


def _columns(names: list[str], values: FloatArray) -> Columns:
    # Column views of the row-major result: no copy.
    return {name: values[:, j] for j, name in enumerate(names)}


def _one_line(message: str) -> str:
    # As the command line prints a parser message: the drawn source lines dropped, the rest
    # joined by ": ".
    lines = [l.strip() for l in message.splitlines()]
    kept = [
        l
        for l in lines
        if l and not all(c in "|^ " for c in l) and " | " not in l and not l.startswith("|")
    ]
    return ": ".join(kept)


def load_network(path: PathLike) -> Network:
    """Reads and validates a network TOML file (``docs/formats.md`` §2).

    Raises ``DhsError`` with the message ``cargo xtask graph`` prints after ``error:``.
    """
    text = _read(path)
    try:
        return Network.from_toml(text)
    except DhsError as e:
        raise DhsError(f"{os.fspath(path)}: {_one_line(str(e))}") from None


def import_dhnx(
    folder: PathLike, name: Optional[str] = None, return_setpoint_c: Optional[float] = None
) -> tuple[Network, str]:
    """A network from a DHNx CSV folder; returns it and its TOML text (``cargo xtask import``)."""
    d = Path(folder)
    forks = d / "forks.csv"
    return Network.from_dhnx(
        _read(d / "producers.csv"),
        _read(d / "consumers.csv"),
        _read(forks) if forks.exists() else "",
        _read(d / "pipes.csv"),
        name=name if name is not None else d.name,
        return_setpoint_c=return_setpoint_c,
    )


def import_geojson(
    path: PathLike,
    name: Optional[str] = None,
    return_setpoint_c: Optional[float] = None,
    coordinates: str = "auto",
) -> tuple[Network, str]:
    """A network from a GeoJSON FeatureCollection file; returns it and its TOML text."""
    p = Path(path)
    return Network.from_geojson(
        _read(p),
        name=name if name is not None else p.stem,
        return_setpoint_c=return_setpoint_c,
        coordinates=coordinates,
    )


def simulate(
    network: Network,
    time_s: FloatArray,
    t0s_c: FloatArray,
    demand_kw: FloatArray,
    *,
    outputs: str = "standard",
    sim: Optional[str] = None,
) -> Columns:
    """Simulates the plant as ``cargo xtask simulate``: returns the output columns of
    ``docs/formats.md`` §4 by name (float64 arrays, views of one row-major block).

    ``t0s_c`` has shape ``(n,)`` (°C), ``demand_kw`` shape ``(n, loads)`` (kW, ascending load
    id), ``time_s`` shape ``(n,)`` (s, increasing); ``sim`` is the TOML text of a ``[sim]``
    table's keys.
    """
    names, values, _ = _native.simulate(
        network, time_s, t0s_c, demand_kw, outputs=outputs, sim=sim
    )
    return _columns(names, values)


def generate_mprbs(
    network: Network,
    samples: int,
    seed: int,
    *,
    config: Optional[PathLike] = None,
    outputs: str = "standard",
) -> Columns:
    """The MPRBS identification data set (``cargo xtask generate-data``) by column.

    ``config`` is an MPRBS config file (default: the AROMA experiment's values, those of
    ``configs/data/aroma_mprbs.toml``).
    """
    text = _read(config) if config is not None else None
    names, values, _ = _native.generate_mprbs(
        network, samples, seed, config=text, outputs=outputs
    )
    return _columns(names, values)


def load_model(directory: PathLike) -> Model:
    """Loads a model directory (``model.json`` + ``model.safetensors``, ``docs/formats.md`` §5)."""
    d = Path(directory)
    return Model.from_files(_read(d / "model.json"), (d / "model.safetensors").read_bytes())


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def save_model(identified: Identified, directory: PathLike) -> None:
    """Writes ``model.json`` and ``model.safetensors`` of an identified model (atomically),
    the directory ``cargo xtask evaluate``, ``predict`` and ``control`` read."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    _write_atomic(d / "model.safetensors", identified.safetensors)
    _write_atomic(d / "model.json", identified.model_json.encode("utf-8"))


def predict(model: Model, data: Mapping[str, FloatArray]) -> Columns:
    """Free-run prediction from a zero state (``cargo xtask predict``): the model's input
    columns are taken from ``data`` by name; returns the outputs by name."""
    missing = [n for n in model.inputs if n not in data]
    if missing:
        raise DhsError(f"missing column `{missing[0]}` (the model's inputs are {model.inputs})")
    u = np.column_stack([np.asarray(data[n], dtype=np.float64) for n in model.inputs])
    y, _ = model.simulate(u)
    return _columns(model.outputs, y)


def identify(
    network: Network,
    data: Mapping[str, FloatArray],
    config: PathLike,
    *,
    seed: int = 1,
    epochs: Optional[int] = None,
    progress: Optional[Callable[[int, float, float], object]] = None,
) -> Identified:
    """Identifies one model as ``cargo xtask train --config CONFIG --seed SEED``: ``data`` is
    the data table by column (with ``time_s``), ``config`` a training config file
    (``configs/train/*.toml``; ``network`` replaces its ``network`` entry).
    ``progress(epoch, train_loss, val_fit)`` is called after each epoch; Ctrl-C stops it."""
    names = list(data)
    values = np.column_stack([np.asarray(data[n], dtype=np.float64) for n in names])
    return _native.identify(
        network, names, values, _read(config), seed=seed, epochs=epochs, progress=progress
    )


def load_scenario(path: PathLike, network: Network) -> tuple[Scenario, DayProfile]:
    """Reads a scenario file and its day profile (path relative to the scenario)."""
    p = Path(path)
    sc = Scenario.from_toml(_read(p))
    day_path = p.parent / sc.day
    try:
        day = DayProfile.from_csv(_read(day_path), network, sc.steps_per_hour)
    except DhsError as e:
        raise DhsError(f"{day_path}: {e}") from None
    return sc, day


class DayRun:
    """The result of ``run_day``: ``summary`` (the ``summary.json`` fields), ``trajectory_csv``
    (the ``trajectory.csv`` text), ``status`` per sample and the per-sample arrays
    ``t0s_c``, ``price_eur_mwh``, ``ts_min_c`` and ``solve_s``."""

    def __init__(self, summary: str, csv: str, status: list[str], values: FloatArray) -> None:
        self.summary: dict[str, Any] = json.loads(summary)
        self.trajectory_csv = csv
        self.status = status
        self.t0s_c: FloatArray = values[:, 0]
        self.price_eur_mwh: FloatArray = values[:, 1]
        self.ts_min_c: FloatArray = values[:, 2]
        self.solve_s: FloatArray = values[:, 3]


def run_day(
    network: Network,
    scenario: Scenario,
    profile: DayProfile,
    policy: str,
    *,
    model: Optional[Model] = None,
    progress: Optional[Callable[[int, float], object]] = None,
) -> DayRun:
    """The closed-loop day (``cargo xtask control``): ``policy`` is ``"nmpc"`` (with
    ``model``), ``"rule"`` or ``"heating_curve"`` (the scenario's ``[heating_curve]`` on the
    profile's ``T_out``). ``progress(samples_done, cost_eur)`` is called after every
    sample; Ctrl-C stops the day."""
    return DayRun(
        *_native.run_day(network, scenario, profile, policy, model=model, progress=progress)
    )


def to_dataframe(columns: Mapping[str, FloatArray]) -> Any:
    """The columns as a pandas DataFrame (needs pandas)."""
    import pandas as pd  # type: ignore[import-untyped, unused-ignore]

    return pd.DataFrame(dict(columns))
