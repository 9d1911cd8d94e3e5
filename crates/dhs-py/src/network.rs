//! `Network`: a validated network description (`dhs_graph::Network`), from TOML text, a DHNx
//! CSV folder's texts or GeoJSON (`dhs_graph::import`), and its GeoJSON export
//! (`dhs_graph::export`).

use std::collections::BTreeMap;

use dhs_graph::Network;
use dhs_graph::export::{State, to_geojson};
use dhs_graph::import::{Coordinates, DhnxTables, ImportOptions, from_dhnx, from_geojson};
use pyo3::prelude::*;

use crate::convert::{DhsError, dhs_err};

/// A validated district heating network (`docs/formats.md` §2).
#[pyclass(frozen, name = "Network", module = "dhs_pirnn")]
pub(crate) struct PyNetwork {
    pub(crate) inner: Network,
}

/// Import options; every value as `cargo xtask import`'s defaults when not given.
fn options(
    name: Option<String>,
    return_setpoint_c: Option<f64>,
    coordinates: &str,
) -> PyResult<ImportOptions> {
    let d = ImportOptions::default();
    let coordinates = match coordinates {
        "auto" => Coordinates::Auto,
        "lonlat" => Coordinates::LonLat,
        "planar" => Coordinates::Planar,
        other => {
            return Err(DhsError::new_err(format!(
                "coordinates = `{other}`: expected `auto`, `lonlat` or `planar`"
            )));
        }
    };
    Ok(ImportOptions {
        name: name.unwrap_or(d.name),
        return_setpoint_c: return_setpoint_c.unwrap_or(d.return_setpoint_c),
        coordinates,
        ..d
    })
}

#[pymethods]
impl PyNetwork {
    /// Parses and validates a network TOML text (`docs/formats.md` §2).
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<PyNetwork> {
        // The network's own message, as `cargo xtask graph` prints it after the file name.
        Network::from_toml_str(text)
            .map(|inner| PyNetwork { inner })
            .map_err(|e| DhsError::new_err(e.to_string()))
    }

    /// A network from the texts of a DHNx CSV folder; returns the network and its TOML text
    /// with every assumed value commented (`cargo xtask import`).
    #[staticmethod]
    #[pyo3(signature = (producers, consumers, forks, pipes, name=None, return_setpoint_c=None))]
    fn from_dhnx(
        producers: &str,
        consumers: &str,
        forks: &str,
        pipes: &str,
        name: Option<String>,
        return_setpoint_c: Option<f64>,
    ) -> PyResult<(PyNetwork, String)> {
        let opts = options(name, return_setpoint_c, "auto")?;
        let tables = DhnxTables { producers, consumers, forks, pipes };
        let imported = from_dhnx(&tables, &opts).map_err(dhs_err)?;
        let toml = imported.toml().to_string();
        Ok((PyNetwork { inner: imported.network }, toml))
    }

    /// A network from a GeoJSON FeatureCollection text; returns the network and its TOML
    /// text (`cargo xtask import`).
    #[staticmethod]
    #[pyo3(signature = (text, name=None, return_setpoint_c=None, coordinates="auto"))]
    fn from_geojson(
        text: &str,
        name: Option<String>,
        return_setpoint_c: Option<f64>,
        coordinates: &str,
    ) -> PyResult<(PyNetwork, String)> {
        let opts = options(name, return_setpoint_c, coordinates)?;
        let imported = from_geojson(text, &opts).map_err(dhs_err)?;
        let toml = imported.toml().to_string();
        Ok((PyNetwork { inner: imported.network }, toml))
    }

    /// The network as a GeoJSON text, with extra numeric properties per node id and per pipe
    /// index (`cargo xtask export`).
    #[pyo3(signature = (node_properties=None, pipe_properties=None))]
    fn to_geojson(
        &self,
        node_properties: Option<BTreeMap<u32, BTreeMap<String, f64>>>,
        pipe_properties: Option<BTreeMap<usize, BTreeMap<String, f64>>>,
    ) -> PyResult<String> {
        let state = State {
            nodes: node_properties
                .unwrap_or_default()
                .into_iter()
                .map(|(k, v)| (k, v.into_iter().collect()))
                .collect(),
            pipes: pipe_properties
                .unwrap_or_default()
                .into_iter()
                .map(|(k, v)| (k, v.into_iter().collect()))
                .collect(),
        };
        to_geojson(&self.inner, &state).map_err(dhs_err)
    }

    /// The network's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// The load ids, ascending.
    #[getter]
    fn load_ids(&self) -> Vec<u32> {
        self.inner.load_ids().iter().map(|id| id.0).collect()
    }

    /// The station's node id.
    #[getter]
    fn station_id(&self) -> u32 {
        self.inner.station().0
    }

    /// Number of nodes.
    #[getter]
    fn n_nodes(&self) -> usize {
        self.inner.nodes().len()
    }

    /// Number of pipes (supply pipes; each has its return twin).
    #[getter]
    fn n_pipes(&self) -> usize {
        self.inner.pipes().len()
    }

    /// The input columns of a plant simulation: `time_s, T0s, P_<id>` (`docs/formats.md` §4).
    fn input_columns(&self) -> Vec<String> {
        dhs_sim::input_columns(&self.inner)
    }

    /// The standard output columns of a plant simulation (`docs/formats.md` §4).
    fn output_columns(&self) -> Vec<String> {
        dhs_sim::output_columns(&self.inner)
    }

    fn __repr__(&self) -> String {
        format!(
            "Network(name={:?}, nodes={}, pipes={}, loads={})",
            self.inner.name(),
            self.inner.nodes().len(),
            self.inner.pipes().len(),
            self.inner.load_ids().len()
        )
    }
}
