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

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::catalogue::nearest_size;
pub use crate::catalogue::{DN_SERIES, PipeSize};
use crate::network::{Fluid, Network, Pipe};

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

/// A CSV table as header → column index and rows of fields.
struct Table<'a> {
    file: &'a str,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl<'a> Table<'a> {
    fn parse(file: &'a str, text: &str) -> Result<Table<'a>, ImportError> {
        let mut rd = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
        let header = rd
            .headers()
            .map_err(|e| source_err(format!("{file} header"), e.to_string()))?
            .iter()
            .map(String::from)
            .collect();
        let mut rows = Vec::new();
        for (i, rec) in rd.records().enumerate() {
            let rec =
                rec.map_err(|e| source_err(format!("{file} row {}", i + 1), e.to_string()))?;
            if rec.iter().all(str::is_empty) {
                continue;
            }
            rows.push(rec.iter().map(String::from).collect());
        }
        Ok(Table { file, header, rows })
    }

    fn col(&self, names: &[&str]) -> Option<usize> {
        self.header.iter().position(|h| names.iter().any(|n| h == n))
    }

    fn required(&self, names: &[&str]) -> Result<usize, ImportError> {
        self.col(names).ok_or_else(|| {
            source_err(format!("{} header", self.file), format!("no `{}` column", names[0]))
        })
    }

    fn number(&self, row: usize, col: usize) -> Result<Option<f64>, ImportError> {
        let s = self.rows[row][col].as_str();
        if s.is_empty() {
            return Ok(None);
        }
        s.parse::<f64>().ok().filter(|v| v.is_finite()).map(Some).ok_or_else(|| {
            source_err(
                format!("{} row {}", self.file, row + 1),
                format!("column `{}`: `{s}` is not a finite number", self.header[col]),
            )
        })
    }
}

/// Imports a DHNx-style CSV folder (module doc).
pub fn from_dhnx(t: &DhnxTables<'_>, opts: &ImportOptions) -> Result<Imported, ImportError> {
    opts.validate()?;
    let mut nodes = Vec::new();
    let mut index = BTreeMap::new();
    for (file, text, prefix, kind) in [
        ("producers.csv", t.producers, "producers", Kind::Station),
        ("consumers.csv", t.consumers, "consumers", Kind::Load),
        ("forks.csv", t.forks, "forks", Kind::Junction),
    ] {
        if text.trim().is_empty() && kind == Kind::Junction {
            continue;
        }
        let tab = Table::parse(file, text)?;
        let id = tab.required(&["id", "node_id"])?;
        let (lat, lon) = (tab.col(&["lat"]), tab.col(&["lon"]));
        match (lat, lon) {
            (Some(_), None) => {
                return Err(source_err(format!("{file} header"), "`lat` without `lon`"));
            }
            (None, Some(_)) => {
                return Err(source_err(format!("{file} header"), "`lon` without `lat`"));
            }
            _ => {}
        }
        let power = if kind == Kind::Load { Some(tab.required(&["P_heat_max"])?) } else { None };
        for r in 0..tab.rows.len() {
            let key = format!("{prefix}-{}", tab.rows[r][id]);
            let place = format!("{file} row {}", r + 1);
            let pos = match (lat, lon) {
                (Some(a), Some(o)) => match (tab.number(r, o)?, tab.number(r, a)?) {
                    (Some(x), Some(y)) if x.abs() <= 180.0 && y.abs() <= 90.0 => Some([x, y]),
                    (Some(x), Some(y)) => {
                        return Err(source_err(
                            &place,
                            format!("lon = {x}, lat = {y}: outside ±180 / ±90 degrees"),
                        ));
                    }
                    (None, None) => None,
                    _ => return Err(source_err(&place, "only one of `lat` and `lon` is given")),
                },
                _ => None,
            };
            let power_kw = match power {
                Some(c) => Some(tab.number(r, c)?.ok_or_else(|| {
                    source_err(&place, "column `P_heat_max` is empty (the design heat, kW)")
                })?),
                None => None,
            };
            if index.insert(key.clone(), nodes.len()).is_some() {
                return Err(source_err(place, format!("duplicate id `{key}`")));
            }
            nodes.push(RawNode { key, place, kind, pos, power_kw, load_fields: Vec::new() });
        }
    }
    let tab = Table::parse("pipes.csv", t.pipes)?;
    let (from, to) = (tab.required(&["from_node"])?, tab.required(&["to_node"])?);
    let length = tab.col(&["length", "length_m", "length[m]"]);
    let diameter = tab.col(&["diameter", "diameter_mm"]);
    let htc = tab.col(&["heat_transfer_coeff"]);
    let rough = tab.col(&["roughness"]);
    let mut pipes = Vec::new();
    for r in 0..tab.rows.len() {
        let place = format!("pipes.csv row {}", r + 1);
        let end = |c: usize| {
            let name = &tab.rows[r][c];
            index.get(name.as_str()).copied().ok_or_else(|| {
                source_err(&place, format!("column `{}`: unknown node `{name}`", tab.header[c]))
            })
        };
        let (a, b) = (end(from)?, end(to)?);
        let opt = |c: Option<usize>| c.map(|c| tab.number(r, c)).transpose().map(Option::flatten);
        let geometry_m = match (nodes[a].pos, nodes[b].pos) {
            (Some(p), Some(q)) => Some((haversine(p, q), "haversine distance of its end nodes")),
            _ => None,
        };
        pipes.push(RawPipe {
            place,
            a,
            b,
            length_m: opt(length)?,
            geometry_m,
            diameter_m: opt(diameter)?.map(|mm| mm * 1e-3),
            loss_w_mk: opt(htc)?,
            roughness_m: opt(rough)?.map(|mm| mm * 1e-3),
        });
    }
    build(nodes, pipes, opts, "a DHNx CSV folder", true)
}

/// Imports a GeoJSON FeatureCollection (module doc).
pub fn from_geojson(text: &str, opts: &ImportOptions) -> Result<Imported, ImportError> {
    opts.validate()?;
    // A byte-order mark is accepted, as by every other reader.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let root: serde_json::Value =
        serde_json::from_str(text).map_err(|e| source_err("GeoJSON", e.to_string()))?;
    let features = root
        .get("features")
        .and_then(|f| f.as_array())
        .ok_or_else(|| source_err("GeoJSON", "not a FeatureCollection (no `features` array)"))?;
    let (lonlat, coordinates_note) = detect_coordinates(features, opts.coordinates)?;
    let dist = |p: [f64; 2], q: [f64; 2]| {
        if lonlat {
            haversine(p, q)
        } else {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
        }
    };
    let how =
        if lonlat { "haversine length of its geometry" } else { "planar length of its geometry" };
    let mut nodes = Vec::new();
    let mut index = BTreeMap::new();
    let mut lines = Vec::new();
    for (i, f) in features.iter().enumerate() {
        let place = format!("feature {i}");
        let props = &f["properties"];
        match f["geometry"]["type"].as_str() {
            Some("Point") => {
                let key = id_string(&props["id"])
                    .ok_or_else(|| source_err(&place, "Point without an `id` property"))?;
                let kind = match props["kind"].as_str() {
                    Some("station") => Kind::Station,
                    Some("building" | "load") => Kind::Load,
                    Some("junction") => Kind::Junction,
                    other => {
                        return Err(source_err(
                            &place,
                            format!(
                                "property `kind` = {other:?}: expected station, building, load or \
                                 junction"
                            ),
                        ));
                    }
                };
                let c = point(&f["geometry"]["coordinates"])
                    .ok_or_else(|| source_err(&place, "Point coordinates are not [x, y]"))?;
                let power_kw = props["design_power_kw"].as_f64();
                if kind == Kind::Load && power_kw.is_none_or(|p| !p.is_finite()) {
                    return Err(source_err(&place, "load without a numeric `design_power_kw`"));
                }
                let mut load_fields = Vec::new();
                if kind == Kind::Load {
                    for name in LOAD_PROPERTIES {
                        let value = &props[name];
                        if value.is_null() {
                            continue;
                        }
                        let is_str = name == "substation" || name == "building_class";
                        let text = match (name, value.as_str(), value.as_f64()) {
                            (_, Some(s), _) if is_str => toml_str(s),
                            ("building_age_class", None, Some(_)) => value.to_string(),
                            (_, None, Some(x)) if !is_str => format!("{x:?}"),
                            _ => {
                                return Err(source_err(
                                    &place,
                                    format!(
                                        "property `{name}` is not a {}",
                                        if is_str { "string" } else { "number" }
                                    ),
                                ));
                            }
                        };
                        load_fields.push(format!("{name} = {text}"));
                    }
                }
                if index.insert(key.clone(), nodes.len()).is_some() {
                    return Err(source_err(place, format!("duplicate id `{key}`")));
                }
                nodes.push(RawNode { key, place, kind, pos: Some(c), power_kw, load_fields });
            }
            Some("LineString") => lines.push(i),
            other => {
                return Err(source_err(
                    place,
                    format!("geometry {other:?}: expected Point or LineString"),
                ));
            }
        }
    }
    let mut pipes = Vec::new();
    for i in lines {
        let f = &features[i];
        let place = format!("feature {i}");
        let props = &f["properties"];
        let coords: Vec<[f64; 2]> = f["geometry"]["coordinates"]
            .as_array()
            .map(|a| a.iter().filter_map(point).collect())
            .unwrap_or_default();
        if coords.len() < 2 {
            return Err(source_err(&place, "LineString with fewer than two points"));
        }
        let end = |prop: &str, at: [f64; 2]| -> Result<usize, ImportError> {
            if let Some(key) = id_string(&props[prop]) {
                return index.get(&key).copied().ok_or_else(|| {
                    source_err(&place, format!("property `{prop}` names unknown Point `{key}`"))
                });
            }
            let nearest = nodes
                .iter()
                .enumerate()
                .filter_map(|(j, n)| n.pos.map(|p| (j, dist(p, at))))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match nearest {
                Some((j, d)) if d <= opts.snap_tolerance_m => Ok(j),
                Some((j, d)) => Err(source_err(
                    &place,
                    format!(
                        "no `{prop}` property and the nearest Point (`{}`) is {d:.1} m from the \
                         line's end (snap tolerance {} m)",
                        nodes[j].key, opts.snap_tolerance_m
                    ),
                )),
                None => Err(source_err(&place, "no Points to snap the line to")),
            }
        };
        let a = end("from", coords[0])?;
        let b = end("to", coords[coords.len() - 1])?;
        let geometry: f64 = coords.windows(2).map(|w| dist(w[0], w[1])).sum();
        let num = |name: &str| props[name].as_f64();
        pipes.push(RawPipe {
            place,
            a,
            b,
            length_m: num("length_m"),
            geometry_m: Some((geometry, how)),
            diameter_m: num("diameter_m"),
            loss_w_mk: None,
            roughness_m: None,
        });
    }
    let mut imported = build(nodes, pipes, opts, "a GeoJSON FeatureCollection", lonlat)?;
    imported.notes.push(coordinates_note);
    Ok(imported)
}

/// How the coordinates of `features` are read, and why (module doc, [`Coordinates`]).
///
/// `Auto` decides per file: longitude/latitude when every coordinate lies within ±180 / ±90,
/// projected metres when at least half of the features have a coordinate outside, and an
/// error naming the first feature outside when fewer do (a mixed file: most likely a typo in
/// a longitude/latitude file). Given longitude/latitude, a coordinate outside is an error.
fn detect_coordinates(
    features: &[serde_json::Value],
    given: Coordinates,
) -> Result<(bool, String), ImportError> {
    let inside = |[x, y]: [f64; 2]| x.abs() <= 180.0 && y.abs() <= 90.0;
    let mut outside = Vec::new();
    let mut n = 0usize;
    for (i, f) in features.iter().enumerate() {
        let mut coords = Vec::new();
        collect_coords(&f["geometry"]["coordinates"], &mut coords);
        if coords.is_empty() {
            continue;
        }
        n += 1;
        if let Some(&c) = coords.iter().find(|&&c| !inside(c)) {
            outside.push((i, c));
        }
    }
    let first = |what: &str| -> ImportError {
        let (i, [x, y]) = outside[0];
        source_err(
            format!("feature {i}"),
            format!(
                "coordinate [{x}, {y}] is outside ±180 / ±90 degrees ({} of {n} features), {what}",
                outside.len()
            ),
        )
    };
    match given {
        Coordinates::Planar => Ok((false, "coordinates: projected metres (as given)".into())),
        Coordinates::LonLat if outside.is_empty() => {
            Ok((true, "coordinates: longitude/latitude (as given)".into()))
        }
        Coordinates::LonLat => Err(first("but longitude/latitude was given")),
        Coordinates::Auto if outside.is_empty() => Ok((
            true,
            format!("coordinates: longitude/latitude (all {n} features within ±180 / ±90)"),
        )),
        Coordinates::Auto if 2 * outside.len() >= n => Ok((
            false,
            format!(
                "coordinates: projected metres ({} of {n} features outside ±180 / ±90)",
                outside.len()
            ),
        )),
        Coordinates::Auto => Err(first(
            "the others within: a mixed file (give the coordinates explicitly to read it anyway)",
        )),
    }
}

fn id_string(v: &serde_json::Value) -> Option<String> {
    match v {
        serde_json::Value::String(s) => Some(s.clone()),
        serde_json::Value::Number(n) => Some(n.to_string()),
        _ => None,
    }
}

fn point(v: &serde_json::Value) -> Option<[f64; 2]> {
    let a = v.as_array()?;
    Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?])
}

fn collect_coords(v: &serde_json::Value, out: &mut Vec<[f64; 2]>) {
    if let Some(p) = point(v) {
        out.push(p);
    } else if let Some(a) = v.as_array() {
        for x in a {
            collect_coords(x, out);
        }
    }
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

/// Shortest distances from `source` and the tree edge into each node: Dijkstra with a binary
/// heap, O((n + m) log n). Nodes are settled in the order of (distance, index), so ties
/// resolve to the lower index.
fn dijkstra(
    adj: &[Vec<(usize, usize)>],
    lengths: &[(f64, Option<String>)],
    source: usize,
) -> (Vec<f64>, Vec<Option<usize>>) {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    /// A heap entry ordered by distance, then index (lengths are finite and positive).
    #[derive(PartialEq)]
    struct Key(f64, usize);
    impl Eq for Key {}
    impl PartialOrd for Key {
        fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(other))
        }
    }
    impl Ord for Key {
        fn cmp(&self, other: &Self) -> std::cmp::Ordering {
            self.0.total_cmp(&other.0).then(self.1.cmp(&other.1))
        }
    }
    let n = adj.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut parent = vec![None; n];
    let mut done = vec![false; n];
    dist[source] = 0.0;
    let mut heap = BinaryHeap::from([Reverse(Key(0.0, source))]);
    while let Some(Reverse(Key(d_u, u))) = heap.pop() {
        if done[u] || d_u > dist[u] {
            continue;
        }
        done[u] = true;
        for &(w, e) in &adj[u] {
            let d = dist[u] + lengths[e].0;
            if d < dist[w] {
                dist[w] = d;
                parent[w] = Some(e);
                heap.push(Reverse(Key(d, w)));
            }
        }
    }
    (dist, parent)
}

/// Which edges are bridges of the undirected multigraph (iterative Tarjan from `root`; the
/// graph is connected).
fn bridges(adj: &[Vec<(usize, usize)>], n_edges: usize, root: usize) -> Vec<bool> {
    let n = adj.len();
    let mut disc = vec![usize::MAX; n];
    let mut low = vec![0usize; n];
    let mut bridge = vec![false; n_edges];
    let mut time = 0;
    // (node, edge it was entered by, next neighbour index)
    let mut stack = vec![(root, usize::MAX, 0usize)];
    disc[root] = time;
    low[root] = time;
    while let Some(&mut (u, via, ref mut next)) = stack.last_mut() {
        if *next < adj[u].len() {
            let (w, e) = adj[u][*next];
            *next += 1;
            if e == via {
                continue;
            }
            if disc[w] == usize::MAX {
                time += 1;
                disc[w] = time;
                low[w] = time;
                stack.push((w, e, 0));
            } else {
                low[u] = low[u].min(disc[w]);
            }
        } else {
            stack.pop();
            if let Some(&(p, _, _)) = stack.last() {
                low[p] = low[p].min(low[u]);
                if low[u] > disc[p] {
                    bridge[via] = true;
                }
            }
        }
    }
    bridge
}

/// The shortest decimal of `v` to 10 significant digits (removes the binary noise of a
/// rounding such as 0.053899999999999997).
fn tidy(v: f64) -> f64 {
    format!("{v:.10e}").parse().unwrap_or(v)
}

fn toml_str(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn write_toml(
    nodes: &[RawNode],
    ids: &[u32],
    pipes: &[PipeOut],
    opts: &ImportOptions,
    source: &str,
    lonlat: bool,
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Imported from {source} by `cargo xtask import`. Values the source does not give are \
         assumed\n# and say so in a comment (crate dhs-graph, module `import`): design ΔT {} K, \
         limits {} m/s and\n# {} Pa/m, EN 253 series-1 pipes, return set-point {} °C. Fluid \
         and ground: the defaults.",
        opts.design_delta_t_k,
        opts.max_velocity_m_s,
        opts.max_pressure_gradient_pa_m,
        opts.return_setpoint_c
    );
    let _ = writeln!(s, "name = {}", toml_str(&opts.name));
    let mut order: Vec<usize> = (0..nodes.len()).collect();
    order.sort_by_key(|&v| ids[v]);
    for v in order {
        let nd = &nodes[v];
        let _ = writeln!(s, "\n[[node]]\nid = {}", ids[v]);
        let kind = match nd.kind {
            Kind::Station => "station",
            Kind::Load => "load",
            Kind::Junction => "junction",
        };
        let _ = writeln!(s, "kind = \"{kind}\"\nname = {}", toml_str(&nd.key));
        match nd.pos {
            Some([x, y]) if lonlat => {
                let _ = writeln!(s, "lon = {:?}\nlat = {:?}", x, y);
            }
            Some([x, y]) => {
                let _ = writeln!(s, "x_m = {:?}\ny_m = {:?}", x, y);
            }
            None => {}
        }
        if nd.kind == Kind::Load {
            let _ = writeln!(s, "design_power_kw = {:?}", nd.power_kw.unwrap_or(0.0));
            for line in &nd.load_fields {
                let _ = writeln!(s, "{line}");
            }
            // Only a return-controlled load without its own set-point gets the assumed one.
            let given =
                |name: &str| nd.load_fields.iter().any(|l| l.starts_with(&format!("{name} =")));
            let return_control = nd
                .load_fields
                .iter()
                .all(|l| !l.starts_with("substation =") || l == "substation = \"return_control\"");
            if return_control && !given("return_setpoint_c") {
                let _ = writeln!(s, "return_setpoint_c = {:?}   # assumed", opts.return_setpoint_c);
            }
        }
    }
    for p in pipes {
        let _ = writeln!(s, "\n[[pipe]]");
        for note in &p.notes {
            let _ = writeln!(s, "# {note}");
        }
        // Written to 1 cm, 0.1 mm, 1 µm and 1e-4 W/(m² K).
        let round = |v: f64, step: f64| (v / step).round() * step;
        let _ = writeln!(
            s,
            "from = {}\nto = {}\nlength_m = {:?}\ndiameter_m = {:?}\nroughness_m = {:?}\nu_w_m2k = {:?}",
            ids[p.from],
            ids[p.to],
            tidy(round(p.pipe.length_m, 0.01)),
            tidy(round(p.pipe.diameter_m, 1e-4)),
            tidy(round(p.pipe.roughness_m, 1e-6)),
            tidy(round(p.pipe.u_w_m2k, 1e-4))
        );
        if p.pipe.bidirectional {
            let _ = writeln!(s, "bidirectional = true");
        }
    }
    s
}

#[cfg(test)]
mod tests;
