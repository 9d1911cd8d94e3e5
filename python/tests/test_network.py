"""Networks: loading, validation errors with the command line's message, GeoJSON."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

import dhs_pirnn as dp

from conftest import ROOT, TINY


def test_tiny_network_has_the_files_loads_and_columns(tiny_network: dp.Network) -> None:
    assert tiny_network.name == "tiny"
    assert tiny_network.load_ids == [1, 2]
    assert tiny_network.station_id == 0
    assert (tiny_network.n_nodes, tiny_network.n_pipes) == (3, 2)
    assert tiny_network.input_columns() == ["time_s", "T0s", "P_1", "P_2"]
    out = tiny_network.output_columns()
    assert out[:8] == ["time_s", "T0s", "P_1", "P_2", "T0r", "q0", "P0", "P_loss"]
    assert out[8:] == ["Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"]


def test_aroma_network_has_five_loads() -> None:
    net = dp.load_network(ROOT / "configs" / "aroma.toml")
    assert net.load_ids == [1, 2, 3, 4, 5]


BAD_NETWORKS = {
    "duplicate_id": (TINY / "network.toml").read_text().replace("id = 2", "id = 1"),
    "unknown_pipe_end": (TINY / "network.toml").read_text().replace("to = 2", "to = 7"),
    "unknown_field": (TINY / "network.toml").read_text().replace(
        'name = "tiny"', 'name = "tiny"\ncolour = "red"'
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_NETWORKS))
def test_a_bad_network_raises_with_the_message_of_cargo_xtask_graph(
    case: str, tmp_path: Path, xtask: Path
) -> None:
    path = tmp_path / f"{case}.toml"
    path.write_text(BAD_NETWORKS[case])
    cli = subprocess.run([xtask, "graph", path], capture_output=True, text=True)
    assert cli.returncode != 0
    line = cli.stderr.strip()
    assert line.startswith("error: "), line
    with pytest.raises(dp.DhsError) as err:
        dp.load_network(path)
    assert f"error: {err.value}" == line
    assert isinstance(err.value, ValueError)


def _geojson() -> str:
    def point(i: str, kind: str, x: float, y: float, **props: float) -> dict[str, object]:
        return {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [x, y]},
            "properties": {"id": i, "kind": kind, **props},
        }

    def line(a: str, b: str, coords: list[list[float]]) -> dict[str, object]:
        return {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": coords},
            "properties": {"from": a, "to": b},
        }

    features = [
        point("plant", "station", 0.0, 0.0),
        point("j", "junction", 300.0, 0.0),
        point("a", "building", 300.0, 200.0, design_power_kw=120.0),
        point("b", "building", 600.0, 0.0, design_power_kw=80.0),
        line("plant", "j", [[0.0, 0.0], [300.0, 0.0]]),
        line("j", "a", [[300.0, 0.0], [300.0, 200.0]]),
        line("j", "b", [[300.0, 0.0], [600.0, 0.0]]),
    ]
    return json.dumps({"type": "FeatureCollection", "features": features})


def test_geojson_import_then_export_then_import_keeps_the_network(tmp_path: Path) -> None:
    src = tmp_path / "street.geojson"
    src.write_text(_geojson())
    net, toml = dp.import_geojson(src, coordinates="planar")
    assert net.name == "street"
    assert len(net.load_ids) == 2 and net.n_pipes == 3
    # The TOML text is a network description of its own.
    again = dp.Network.from_toml(toml)
    assert again.load_ids == net.load_ids
    exported = json.loads(net.to_geojson(node_properties={net.load_ids[0]: {"ts_c": 70.5}}))
    assert len(exported["features"]) == net.n_nodes + net.n_pipes
    props = [f["properties"] for f in exported["features"]]
    assert any(p.get("ts_c") == 70.5 for p in props)
    back, _ = dp.Network.from_geojson(json.dumps(exported), coordinates="planar")
    assert (back.n_nodes, back.n_pipes, len(back.load_ids)) == (4, 3, 2)


def test_geojson_without_a_station_raises() -> None:
    text = _geojson().replace('"station"', '"junction"')
    with pytest.raises(dp.DhsError):
        dp.Network.from_geojson(text, coordinates="planar")
