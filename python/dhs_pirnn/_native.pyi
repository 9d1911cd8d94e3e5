"""Type stubs of the native module ``dhs_pirnn._native`` (crates/dhs-py)."""

from typing import Any, Callable, Optional

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
_Table = tuple[list[str], FloatArray, dict[str, Any]]

class DhsError(ValueError):
    """Invalid input to a dhs_pirnn function: the message the command line prints."""

class Network:
    """A validated district heating network (``docs/formats.md`` §2)."""

    @staticmethod
    def from_toml(text: str) -> Network:
        """Parses and validates a network TOML text."""
    @staticmethod
    def from_dhnx(
        producers: str,
        consumers: str,
        forks: str,
        pipes: str,
        name: Optional[str] = None,
        return_setpoint_c: Optional[float] = None,
    ) -> tuple[Network, str]:
        """A network and its TOML text from the texts of a DHNx CSV folder."""
    @staticmethod
    def from_geojson(
        text: str,
        name: Optional[str] = None,
        return_setpoint_c: Optional[float] = None,
        coordinates: str = "auto",
    ) -> tuple[Network, str]:
        """A network and its TOML text from a GeoJSON FeatureCollection text."""
    def to_geojson(
        self,
        node_properties: Optional[dict[int, dict[str, float]]] = None,
        pipe_properties: Optional[dict[int, dict[str, float]]] = None,
    ) -> str:
        """The network as GeoJSON, with extra numeric properties per node id and pipe index."""
    @property
    def name(self) -> str:
        """The network's name."""
    @property
    def load_ids(self) -> list[int]:
        """The load ids, ascending."""
    @property
    def station_id(self) -> int:
        """The station's node id."""
    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
    @property
    def n_pipes(self) -> int:
        """Number of (supply) pipes."""
    def input_columns(self) -> list[str]:
        """``time_s, T0s, P_<id>``."""
    def output_columns(self) -> list[str]:
        """The standard output columns of a simulation."""

def simulate(
    network: Network,
    time_s: FloatArray,
    t0s_c: FloatArray,
    demand_kw: FloatArray,
    *,
    outputs: str = "standard",
    sim: Optional[str] = None,
) -> _Table:
    """The plant driven by the inputs: column names, values ``(rows, columns)``, summary."""

def generate_mprbs(
    network: Network,
    samples: int,
    seed: int,
    *,
    config: Optional[str] = None,
    outputs: str = "standard",
) -> _Table:
    """The MPRBS data set: column names, values ``(rows, columns)``, summary."""

class Model:
    """A trained model in physical units (``docs/formats.md`` §5)."""

    @staticmethod
    def from_files(model_json: str, safetensors: bytes) -> Model:
        """Loads a model from ``model.json`` text and ``model.safetensors`` bytes."""
    @property
    def inputs(self) -> list[str]:
        """Input names, model order."""
    @property
    def outputs(self) -> list[str]:
        """Output names, model order."""
    @property
    def kind(self) -> str:
        """``pi_gru``, ``gru``, ``lstm``, ``arx``, ..."""
    @property
    def tau_s(self) -> float:
        """Sample time, s."""
    @property
    def seed(self) -> int:
        """Training seed."""
    @property
    def n_x(self) -> int:
        """Number of states."""
    @property
    def n_u(self) -> int:
        """Number of inputs."""
    @property
    def n_y(self) -> int:
        """Number of outputs."""
    def model_json(self) -> str:
        """The ``model.json`` text."""
    def simulate(
        self, u: FloatArray, x0: Optional[FloatArray] = None
    ) -> tuple[FloatArray, FloatArray]:
        """Free run over ``u`` ``(steps, n_u)`` from ``x0``: outputs ``(steps, n_y)``, final state."""
    def step(self, x: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One step: next state and outputs."""
    def step_jacobians(
        self, x: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """A, B, C, D of one step at (x, u)."""

class Identified:
    """An identified model: its two files' contents, test metrics and history."""

    @property
    def model_json(self) -> str:
        """The ``model.json`` text."""
    @property
    def safetensors(self) -> bytes:
        """The ``model.safetensors`` bytes."""
    @property
    def test_json(self) -> str:
        """Free-run test metrics (``docs/formats.md`` §6), JSON text."""
    @property
    def best_epoch(self) -> int:
        """Epoch of the kept parameters."""
    @property
    def best_val_fit(self) -> float:
        """Its validation FIT, %."""
    @property
    def history(self) -> list[tuple[int, float, float, float, float]]:
        """Per epoch: epoch, train loss, validation loss, validation FIT, wall time."""
    def model(self) -> Model:
        """The identified model."""

def identify(
    network: Network,
    columns: list[str],
    values: FloatArray,
    config: str,
    *,
    seed: int = 1,
    epochs: Optional[int] = None,
    progress: Optional[Callable[[int, float, float], object]] = None,
) -> Identified:
    """Identifies one model from a table with a training config text."""

class Scenario:
    """A closed-loop scenario (``configs/control/*.toml``)."""

    @staticmethod
    def from_toml(text: str) -> Scenario:
        """Parses and validates a scenario TOML text."""
    @property
    def day(self) -> str:
        """The day profile's path as written."""
    steps: int
    @property
    def tau_s(self) -> float:
        """Sample time, s."""
    @property
    def steps_per_hour(self) -> int:
        """Samples per hour."""
    @property
    def steps_per_day(self) -> int:
        """Samples per day."""
    @property
    def horizon_steps(self) -> int:
        """NMPC horizon, samples."""
    @property
    def rule_t0s_c(self) -> float:
        """The rule-based policy's supply temperature, °C."""
    def ts_min_schedule(self) -> list[float]:
        """Lower bound of the load supply temperatures per sample of the day, °C."""

class DayProfile:
    """The day's prices and per-load demands."""

    def __init__(self, price_eur_mwh: FloatArray, demand_kw: FloatArray) -> None: ...
    @staticmethod
    def from_csv(text: str, network: Network, steps_per_hour: int) -> DayProfile:
        """Parses a ``day.csv`` text for the loads of ``network``."""
    def __len__(self) -> int: ...
    @property
    def n_loads(self) -> int:
        """Number of loads."""

class Nmpc:
    """The economic NMPC of a scenario on a model, for single solves."""

    def __init__(self, model: Model, network: Network, scenario: Scenario) -> None: ...
    @property
    def horizon_steps(self) -> int:
        """Horizon N, samples."""
    @property
    def demand_inputs(self) -> list[str]:
        """Demand inputs, in the order of ``solve``'s demand columns."""
    def reset(self) -> None:
        """Forgets the previous plan."""
    def solve(
        self,
        x0: FloatArray,
        last_t0s_c: float,
        price_eur_mwh: FloatArray,
        demand_kw: FloatArray,
        ts_min_c: FloatArray,
    ) -> dict[str, Any]:
        """One solve from the state ``x0``: status, plan, objective, timings."""

def run_day(
    network: Network,
    scenario: Scenario,
    profile: DayProfile,
    policy: str,
    *,
    model: Optional[Model] = None,
    scenario_hash: str = "",
    progress: Optional[Callable[[int, float], object]] = None,
) -> tuple[str, str, list[str], FloatArray]:
    """The closed-loop day: summary JSON, trajectory CSV, statuses, per-sample values."""
