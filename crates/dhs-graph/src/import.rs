//! Import of network descriptions in the formats utilities and planning tools already have,
//! into a [`Network`] and its TOML text (`docs/formats.md` §2) with every assumed value
//! written as a comment ([`Imported`]).
//!
//! Two sources (the caller reads the files and passes their texts):
//!
//! - [`from_dhnx`]: a DHNx-style CSV folder. `producers.csv`, `consumers.csv` and `forks.csv`,
//!   each with the columns `id, lat, lon` (consumers also `P_heat_max`, the design heat demand
//!   in kW); `pipes.csv` with `from_node` and `to_node` naming nodes as `<table>-<id>`
//!   (`producers-0`, `forks-3`, `consumers-12`) and the optional `length` (m), `diameter`
//!   (inner, mm), `heat_transfer_coeff` (W/(m K), per m of pipe) and `roughness` (mm).
//! - [`from_geojson`]: a GeoJSON FeatureCollection. Point features with the properties `id`
//!   (string or number), `kind` (`station`; `building` or `load`; `junction`) and, for loads,
//!   `design_power_kw` (and optionally the load fields of the network TOML that `export`
//!   writes: `substation`, `building_class`, `building_age_class`, `return_setpoint_c`,
//!   `delta_t_k`, `secondary_supply_c`,
//!   `secondary_return_c`, `ua_kw_k`, `max_flow_kg_s`, `min_flow_kg_s`, taken over as given);
//!   LineString features for pipes, with `from` and `to` naming Point ids
//!   (without them the line's end points snap to the nearest Point within
//!   [`ImportOptions::snap_tolerance_m`]) and the optional `length_m` and `diameter_m`.
//!   Coordinates are longitude/latitude in degrees (RFC 7946) or projected metres
//!   ([`Coordinates`]).
//!
//! What is assumed when the source does not say it, each written as a comment beside the value:
//!
//! - **Length**: from the coordinates of the end nodes (DHNx) or the line's geometry (GeoJSON):
//!   the haversine distance on a sphere of radius 6 371 008.8 m for longitude/latitude,
//!   Euclidean for projected metres.
//! - **Orientation**: pipes point away from the station along shortest paths (Dijkstra on the
//!   lengths). A pipe that lies on a cycle of the undirected network (not a bridge) is marked
//!   `bidirectional`, since its flow direction depends on the loads; the hydraulics finds it.
//! - **Design flow** of a pipe: the design heat of the loads it serves, `m = P / (c_w ΔT)`,
//!   with [`ImportOptions::design_delta_t_k`]. For a pipe of the shortest-path tree, the loads
//!   below it in the tree; for a pipe closing a cycle, the larger of its two end nodes' tree
//!   flows (a conservative size for a ring closure).
//! - **Diameter**: the smallest inner diameter of the EN 253 steel series ([`DN_SERIES`]) at
//!   which the design flow runs at most [`ImportOptions::max_velocity_m_s`] and with a friction
//!   gradient of at most [`ImportOptions::max_pressure_gradient_pa_m`] (the usual design rule
//!   of distribution networks, 100-200 Pa/m): Darcy-Weisbach `dp/dx = f ρ v² / (2 d)` with the
//!   friction factor of Swamee and Jain, `f = 0.25 / log10(ε / (3.7 d) + 5.74 / Re^0.9)²`
//!   (`64 / Re` below Re = 2300), roughness ε = 0.1 mm and the default fluid. The largest of
//!   the series when even that is too small, which the comment says.
//! - **Heat transfer coefficient**: of a series-1 pre-insulated single pipe of that DN buried
//!   0.6 m deep (to the top of the casing): polyurethane insulation between the steel pipe and
//!   the casing (λ = 0.027 W/(m K)) in series with the ground (λ = 1.5 W/(m K)),
//!
//!   ```text
//!   U' = 1 / ( ln(D_c / D_s) / (2π λ_PUR) + ln(4 H / D_c) / (2π λ_soil) )    W/(m K),
//!   u  = U' / (π d)                                                          W/(m² K),
//!   ```
//!
//!   with D_s the steel outer diameter, D_c the casing diameter, H the depth of the pipe
//!   axis and d the inner diameter (the TOML's `u_w_m2k` is per m² of inner wall). A given
//!   DHNx `heat_transfer_coeff` is converted by the same `u = U' / (π d)`.
//! - **Loads**: a return-controlled substation with the return set-point
//!   [`ImportOptions::return_setpoint_c`] and no valve limit, where the source gives none.
//!
//! Node ids are assigned in the order station, then the source's nodes in file order; each
//! node's `name` is its id in the source and its position is kept (`lon`/`lat`, or `x_m`/`y_m`
//! for projected coordinates). Several producers are an error: the model of the
//! paper has one heating station.

use crate::catalogue::nearest_size;
pub use crate::catalogue::{DN_SERIES, PipeSize};
use crate::network::{Fluid, Network, Pipe};

mod dhnx;
mod geojson;
mod output;
mod paths;

pub use dhnx::from_dhnx;
pub use geojson::from_geojson;
use output::write_toml;
use paths::{bridges, dijkstra};

/// Mean Earth radius, m.
const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// Errors of an import; each names the file (or feature), row and field at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ImportError {
    /// A row or feature of the source is invalid.
    #[error("{place}: {reason}")]
    Source {
        /// `consumers.csv row 3`, `feature 7`, ...
        place: String,
        /// What is wrong.
        reason: String,
    },
    /// Not exactly one producer / station.
    #[error("{0}")]
    Station(String),
    /// The network as built does not validate (an error that names no node or pipe).
    #[error("the imported network: {0}")]
    Network(crate::GraphError),
}

fn source_err(place: impl Into<String>, reason: impl Into<String>) -> ImportError {
    ImportError::Source { place: place.into(), reason: reason.into() }
}

/// How the coordinates of a GeoJSON source are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Coordinates {
    /// Longitude/latitude when every coordinate lies within ±180 / ±90, else projected.
    #[default]
    Auto,
    /// Longitude, latitude in degrees (RFC 7946).
    LonLat,
    /// Projected coordinates in metres.
    Planar,
}

/// The assumptions of an import (each with its default).
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    /// The network's `name` (default "imported").
    pub name: String,
    /// Return set-point of every load, °C (default 45).
    pub return_setpoint_c: f64,
    /// Design temperature difference supply − return, K (default 30).
    pub design_delta_t_k: f64,
    /// Velocity limit at the design flow, m/s (default 2.5).
    pub max_velocity_m_s: f64,
    /// Limit of the friction pressure gradient at the design flow, Pa/m (default 150).
    pub max_pressure_gradient_pa_m: f64,
    /// Largest distance at which a GeoJSON line end snaps to a Point, m (default 1).
    pub snap_tolerance_m: f64,
    /// How GeoJSON coordinates are read (default auto).
    pub coordinates: Coordinates,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            name: "imported".into(),
            return_setpoint_c: 45.0,
            design_delta_t_k: 30.0,
            max_velocity_m_s: 2.5,
            max_pressure_gradient_pa_m: 150.0,
            snap_tolerance_m: 1.0,
            coordinates: Coordinates::Auto,
        }
    }
}

impl ImportOptions {
    fn validate(&self) -> Result<(), ImportError> {
        for (field, v, max) in [
            ("design_delta_t_k", self.design_delta_t_k, crate::limits::DELTA_T_K),
            ("max_velocity_m_s", self.max_velocity_m_s, crate::limits::CAPACITY_VELOCITY_M_S),
            ("max_pressure_gradient_pa_m", self.max_pressure_gradient_pa_m, 10_000.0),
            ("snap_tolerance_m", self.snap_tolerance_m, 10_000.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= max) {
                return Err(source_err("options", format!("{field} = {v}: must be in (0, {max}]")));
            }
        }
        let t = self.return_setpoint_c;
        if !crate::limits::is_water_temperature(t) {
            return Err(source_err(
                "options",
                format!("return_setpoint_c = {t}: must be a water temperature in [0, 200] °C"),
            ));
        }
        Ok(())
    }
}

/// An imported network: the validated [`Network`] and its TOML text with the assumptions as
/// comments.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The network, as parsed back from [`Imported::toml`].
    pub network: Network,
    toml: String,
    /// What the import decided for the whole file (e.g. how it read the coordinates, and
    /// why), one line each.
    pub notes: Vec<String>,
}

impl Imported {
    /// The TOML text (`docs/formats.md` §2) with a comment on every assumed value.
    pub fn toml(&self) -> &str {
        &self.toml
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Station,
    Load,
    Junction,
}

#[derive(Debug, Clone)]
pub(crate) struct RawNode {
    pub(crate) key: String,
    /// Where the source defines the node (`consumers.csv row 3`, `feature 7`); empty for
    /// generated nodes, which are named by `key`.
    pub(crate) place: String,
    pub(crate) kind: Kind,
    /// (x or longitude, y or latitude).
    pub(crate) pos: Option<[f64; 2]>,
    pub(crate) power_kw: Option<f64>,
    /// A load's substation and valve fields given by the source, as TOML `name = value`
    /// lines ([`LOAD_PROPERTIES`]).
    pub(crate) load_fields: Vec<String>,
}

/// The load properties a GeoJSON Point may carry besides `design_power_kw` (those `export`
/// writes), taken over into the TOML as they are (`docs/formats.md` §2 validates them):
/// `substation` and `building_class` are strings, the others numbers.
pub(crate) const LOAD_PROPERTIES: [&str; 10] = [
    "substation",
    "building_class",
    "building_age_class",
    "return_setpoint_c",
    "delta_t_k",
    "secondary_supply_c",
    "secondary_return_c",
    "ua_kw_k",
    "max_flow_kg_s",
    "min_flow_kg_s",
];

#[derive(Debug, Clone)]
pub(crate) struct RawPipe {
    pub(crate) place: String,
    pub(crate) a: usize,
    pub(crate) b: usize,
    pub(crate) length_m: Option<f64>,
    /// Length of the geometry, with how it was measured.
    pub(crate) geometry_m: Option<(f64, &'static str)>,
    pub(crate) diameter_m: Option<f64>,
    pub(crate) loss_w_mk: Option<f64>,
    pub(crate) roughness_m: Option<f64>,
}

/// The texts of a DHNx-style CSV folder.
#[derive(Debug, Clone, Copy)]
pub struct DhnxTables<'a> {
    /// `producers.csv`.
    pub producers: &'a str,
    /// `consumers.csv`.
    pub consumers: &'a str,
    /// `forks.csv` (may be empty: no forks).
    pub forks: &'a str,
    /// `pipes.csv`.
    pub pipes: &'a str,
}

/// Great-circle distance of two (longitude, latitude) points in degrees, m.
fn haversine(p: [f64; 2], q: [f64; 2]) -> f64 {
    let (lon1, lat1, lon2, lat2) =
        (p[0].to_radians(), p[1].to_radians(), q[0].to_radians(), q[1].to_radians());
    let h = ((lat2 - lat1) / 2.0).sin().powi(2)
        + lat1.cos() * lat2.cos() * ((lon2 - lon1) / 2.0).sin().powi(2);
    2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}

/// What the import decided for one pipe.
struct PipeOut {
    from: usize,
    to: usize,
    pipe: Pipe,
    notes: Vec<String>,
}

pub(crate) fn build(
    nodes: Vec<RawNode>,
    pipes: Vec<RawPipe>,
    opts: &ImportOptions,
    source: &str,
    lonlat: bool,
) -> Result<Imported, ImportError> {
    let stations: Vec<&RawNode> = nodes.iter().filter(|n| n.kind == Kind::Station).collect();
    let station = match stations.as_slice() {
        [_] => nodes.iter().position(|n| n.kind == Kind::Station).expect("one station"),
        [] => return Err(ImportError::Station("no producer / station node".into())),
        many => {
            return Err(ImportError::Station(format!(
                "{} producers / stations ({}): the model has one heating station (the paper's \
                 assumption)",
                many.len(),
                many.iter().map(|n| n.key.as_str()).collect::<Vec<_>>().join(", ")
            )));
        }
    };
    // Lengths.
    let mut lengths = Vec::with_capacity(pipes.len());
    for p in &pipes {
        if p.a == p.b {
            return Err(source_err(&p.place, format!("joins `{}` to itself", nodes[p.a].key)));
        }
        let (len, note) = match (p.length_m, p.geometry_m) {
            (Some(l), _) => (l, None),
            (None, Some((g, how))) => (g, Some(format!("length: {how}"))),
            (None, None) => {
                return Err(source_err(&p.place, "no length and no coordinates to measure one"));
            }
        };
        if !(len.is_finite() && len > 0.0) {
            return Err(source_err(&p.place, format!("length {len} m: must be > 0")));
        }
        lengths.push((len, note));
    }
    // Adjacency, shortest paths from the station, bridges.
    let n = nodes.len();
    let mut adj: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    for (e, p) in pipes.iter().enumerate() {
        adj[p.a].push((p.b, e));
        adj[p.b].push((p.a, e));
    }
    let (dist, parent_edge) = dijkstra(&adj, &lengths, station);
    if let Some(v) = (0..n).find(|&v| !dist[v].is_finite()) {
        return Err(source_err(
            format!("node `{}`", nodes[v].key),
            "not connected to the station by any pipe",
        ));
    }
    let bridge = bridges(&adj, pipes.len(), station);
    // Design heat below each node in the shortest-path tree.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| dist[b].total_cmp(&dist[a]));
    let mut below: Vec<f64> = nodes
        .iter()
        .map(|nd| if nd.kind == Kind::Load { nd.power_kw.unwrap_or(0.0) } else { 0.0 })
        .collect();
    for &v in &order {
        if let Some(e) = parent_edge[v] {
            let p = &pipes[e];
            let u = if p.a == v { p.b } else { p.a };
            below[u] += below[v];
        }
    }
    let fluid = Fluid::default();
    let mut out = Vec::with_capacity(pipes.len());
    for (e, p) in pipes.iter().enumerate() {
        let (near, far) = if dist[p.a] <= dist[p.b] { (p.a, p.b) } else { (p.b, p.a) };
        let heat_kw =
            if parent_edge[far] == Some(e) { below[far] } else { below[p.a].max(below[p.b]) };
        let flow = heat_kw * 1e3 / (fluid.specific_heat_j_kgk * opts.design_delta_t_k);
        let mut notes = Vec::new();
        if let Some(note) = &lengths[e].1 {
            notes.push(note.clone());
        }
        if p.a != near {
            notes.push(format!(
                "oriented away from the station (the source has it {} -> {})",
                nodes[p.a].key, nodes[p.b].key
            ));
        }
        let bidirectional = !bridge[e];
        if bidirectional {
            notes.push("bidirectional: on a cycle of the network".into());
        }
        let diameter_m = match p.diameter_m {
            Some(d) => d,
            None => {
                let (size, fits) = sized(flow, &fluid, opts);
                let (velocity, gradient) = flow_state(flow, size.inner_m(), &fluid);
                let largest = if fits { "" } else { " (the largest of the series: over a limit)" };
                notes.push(format!(
                    "diameter: DN {}{largest} for the design flow {flow:.3} kg/s ({heat_kw:.0} kW \
                     at {} K): {velocity:.2} m/s, {gradient:.0} Pa/m",
                    size.dn, opts.design_delta_t_k
                ));
                size.inner_m()
            }
        };
        if !(diameter_m.is_finite() && diameter_m > 0.0) {
            return Err(source_err(&p.place, format!("diameter {diameter_m} m: must be > 0")));
        }
        let u_w_m2k = match p.loss_w_mk {
            Some(l) => l / (std::f64::consts::PI * diameter_m),
            None => {
                let s = nearest_size(diameter_m);
                notes.push(format!(
                    "u_w_m2k: series-1 pre-insulated DN {} buried, {:.3} W/(m K)",
                    s.dn,
                    s.loss_w_mk()
                ));
                s.loss_w_mk() / (std::f64::consts::PI * diameter_m)
            }
        };
        let mut pipe = Pipe::new(0, 0, lengths[e].0, diameter_m);
        pipe.u_w_m2k = u_w_m2k;
        if let Some(r) = p.roughness_m {
            pipe.roughness_m = r;
        }
        pipe.bidirectional = bidirectional;
        out.push(PipeOut { from: near, to: far, pipe, notes });
    }
    // Ids: the station 0, then file order.
    let mut ids = vec![0u32; n];
    let mut next = 1u32;
    for (v, id) in ids.iter_mut().enumerate() {
        if v != station {
            *id = next;
            next += 1;
        }
    }
    let text = write_toml(&nodes, &ids, &out, opts, source, lonlat);
    let network = Network::from_toml_str(&text).map_err(|e| at_source(&e, &nodes, &ids, &pipes))?;
    Ok(Imported { network, toml: text, notes: Vec::new() })
}

/// A validation error of the built network, re-addressed from the ids the import assigned
/// (`node 5`, `pipe 3 (1 -> 4)`) to the source's row or feature.
fn at_source(
    e: &crate::GraphError,
    nodes: &[RawNode],
    ids: &[u32],
    pipes: &[RawPipe],
) -> ImportError {
    let msg = e.to_string();
    let number = |rest: &str| -> Option<(usize, usize)> {
        let digits = rest.chars().take_while(char::is_ascii_digit).count();
        rest[..digits].parse().ok().map(|k| (k, digits))
    };
    if let Some(rest) = msg.strip_prefix("node ")
        && let Some((id, len)) = number(rest)
        && let Some(v) = ids.iter().position(|&i| i as usize == id)
    {
        let nd = &nodes[v];
        let place = if nd.place.is_empty() {
            format!("node `{}`", nd.key)
        } else {
            format!("{} (`{}`)", nd.place, nd.key)
        };
        let reason = rest[len..].trim_start_matches(':').trim_start();
        return source_err(place, reason);
    }
    if let Some(rest) = msg.strip_prefix("pipe ")
        && let Some((k, len)) = number(rest)
        && let Some(p) = pipes.get(k)
    {
        let rest = &rest[len..];
        let rest = match rest.strip_prefix(" (") {
            Some(r) => r.split_once(')').map_or(r, |(_, after)| after),
            None => rest,
        };
        return source_err(&p.place, rest.trim_start_matches(':').trim_start());
    }
    ImportError::Network(e.clone())
}

/// Roughness assumed for sizing, m.
const SIZING_ROUGHNESS_M: f64 = 1e-4;

/// Velocity (m/s) and friction gradient (Pa/m) of `flow` in a pipe of inner diameter `d`.
fn flow_state(flow_kg_s: f64, d: f64, fluid: &Fluid) -> (f64, f64) {
    let v = flow_kg_s / fluid.density_kg_m3 / (std::f64::consts::PI * d * d / 4.0);
    let re = fluid.density_kg_m3 * v * d / fluid.viscosity_pa_s;
    if re <= 0.0 {
        return (v, 0.0);
    }
    let f = if re < 2300.0 {
        64.0 / re
    } else {
        0.25 / (SIZING_ROUGHNESS_M / (3.7 * d) + 5.74 / re.powf(0.9)).log10().powi(2)
    };
    (v, f * fluid.density_kg_m3 * v * v / (2.0 * d))
}

/// The smallest size within both limits and `true`, or the largest and `false`.
fn sized(flow_kg_s: f64, fluid: &Fluid, opts: &ImportOptions) -> (PipeSize, bool) {
    DN_SERIES
        .iter()
        .copied()
        .find(|s| {
            let (v, g) = flow_state(flow_kg_s, s.inner_m(), fluid);
            v <= opts.max_velocity_m_s && g <= opts.max_pressure_gradient_pa_m
        })
        .map_or((DN_SERIES[DN_SERIES.len() - 1], false), |s| (s, true))
}

#[cfg(test)]
mod tests;
