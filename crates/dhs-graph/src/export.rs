//! A network (and optionally a state of it) as a GeoJSON FeatureCollection for GIS viewers
//! ([`to_geojson`]).
//!
//! One Point feature per node (properties `id`, `kind`, `name`, and for loads
//! `design_power_kw`) and one LineString feature per pipe from its `from` to its `to` node
//! (properties `pipe`, `from`, `to`, `length_m`, `diameter_m`, `u_w_m2k`, `bidirectional`),
//! plus the numbers of a [`State`] as further properties. The properties `id`, `kind`,
//! `design_power_kw`, `from`, `to`, `length_m` and `diameter_m` are those that
//! [`crate::import::from_geojson`] reads, so an exported network imports back.
//!
//! Every node needs a position (`lon`/`lat` or `x_m`/`y_m`, all of one kind). Longitude and
//! latitude are written as GeoJSON (RFC 7946) wants them; projected metres are written as
//! they are, which GIS viewers accept when told the coordinate system.

use std::collections::BTreeMap;

use serde_json::{Map, Value, json};

use crate::{Network, NodeKind, Position, Substation};

/// Values attached to the features: per node id, per pipe (by index), name → value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct State {
    /// Extra properties of the nodes, by node id.
    pub nodes: BTreeMap<u32, Vec<(String, f64)>>,
    /// Extra properties of the pipes, by pipe index.
    pub pipes: BTreeMap<usize, Vec<(String, f64)>>,
}

/// Why a network cannot be exported.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    /// A node has no position.
    #[error(
        "node {0} has no position (`lon`/`lat` or `x_m`/`y_m`); export needs one on every node"
    )]
    NoPosition(u32),
    /// Nodes mix longitude/latitude and projected coordinates.
    #[error(
        "node {0}: its position is of another kind than node {1}'s (lon/lat and x_m/y_m mixed)"
    )]
    MixedPositions(u32, u32),
}

/// The GeoJSON text of `network` with `state`'s properties (module doc).
pub fn to_geojson(network: &Network, state: &State) -> Result<String, ExportError> {
    let mut coords = BTreeMap::new();
    let mut first: Option<(u32, bool)> = None;
    for n in network.nodes() {
        let (xy, geo) = match n.position {
            Some(Position::LonLat { lon, lat }) => ([lon, lat], true),
            Some(Position::Planar { x_m, y_m }) => ([x_m, y_m], false),
            None => return Err(ExportError::NoPosition(n.id.0)),
        };
        match first {
            None => first = Some((n.id.0, geo)),
            Some((id, g)) if g != geo => return Err(ExportError::MixedPositions(n.id.0, id)),
            Some(_) => {}
        }
        coords.insert(n.id, xy);
    }
    let extra = |props: &mut Map<String, Value>, values: Option<&Vec<(String, f64)>>| {
        for (k, v) in values.into_iter().flatten() {
            props.insert(k.clone(), json!(v));
        }
    };
    let mut features = Vec::new();
    for n in network.nodes() {
        let mut props = Map::new();
        props.insert("id".into(), json!(n.id.0));
        let kind = match n.kind {
            NodeKind::Station => "station",
            NodeKind::Load(_) => "load",
            NodeKind::Junction => "junction",
        };
        props.insert("kind".into(), json!(kind));
        if let Some(name) = &n.name {
            props.insert("name".into(), json!(name));
        }
        if let Some(spec) = n.load_spec() {
            props.insert("design_power_kw".into(), json!(spec.design_power_kw));
            match spec.substation {
                Substation::ReturnControl { setpoint_c } => {
                    props.insert("return_setpoint_c".into(), json!(setpoint_c));
                }
                Substation::FixedDeltaT { delta_t_k } => {
                    props.insert("substation".into(), json!(spec.substation.as_str()));
                    props.insert("delta_t_k".into(), json!(delta_t_k));
                }
                Substation::HeatExchanger { secondary_supply_c, secondary_return_c, ua_kw_k } => {
                    props.insert("substation".into(), json!(spec.substation.as_str()));
                    props.insert("secondary_supply_c".into(), json!(secondary_supply_c));
                    props.insert("secondary_return_c".into(), json!(secondary_return_c));
                    if let Some(ua) = ua_kw_k {
                        props.insert("ua_kw_k".into(), json!(ua));
                    }
                }
            }
            if let Some(b) = spec.building {
                props.insert("building_class".into(), json!(b.profile));
                if let Some(a) = b.age_class {
                    props.insert("building_age_class".into(), json!(a));
                }
            }
            if let Some(q) = spec.max_flow_kg_s {
                props.insert("max_flow_kg_s".into(), json!(q));
            }
            if let Some(q) = spec.min_flow_kg_s {
                props.insert("min_flow_kg_s".into(), json!(q));
            }
        }
        extra(&mut props, state.nodes.get(&n.id.0));
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": coords[&n.id]},
            "properties": props,
        }));
    }
    for (i, p) in network.pipes().iter().enumerate() {
        let mut props = Map::new();
        props.insert("pipe".into(), json!(i));
        props.insert("from".into(), json!(p.from.0));
        props.insert("to".into(), json!(p.to.0));
        props.insert("length_m".into(), json!(p.length_m));
        props.insert("diameter_m".into(), json!(p.diameter_m));
        props.insert("u_w_m2k".into(), json!(p.u_w_m2k));
        props.insert("bidirectional".into(), json!(p.bidirectional));
        extra(&mut props, state.pipes.get(&i));
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [coords[&p.from], coords[&p.to]]},
            "properties": props,
        }));
    }
    let fc = json!({"type": "FeatureCollection", "name": network.name(), "features": features});
    Ok(serde_json::to_string_pretty(&fc).expect("a JSON value serialises") + "\n")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::import::{DhnxTables, ImportOptions, from_dhnx, from_geojson};
    use crate::{LoadBuilding, LoadSpec, NodeKind};

    /// Export then import: the same nodes (kinds, design powers, positions) and pipes (ends,
    /// lengths, diameters) come back; state values appear as properties; a node without a
    /// position is an error naming it.
    #[test]
    fn exported_network_imports_back() {
        let tables = DhnxTables {
            producers: "id,lat,lon\n0,51.3430,12.3700\n",
            consumers: "id,lat,lon,P_heat_max\n0,51.3470,12.3894,150\n1,51.3390,12.3880,250\n",
            forks: "id,lat,lon\n0,51.3430,12.3764\n",
            pipes: "id,from_node,to_node,length\n0,producers-0,forks-0,200\n\
                    1,forks-0,consumers-0,\n2,forks-0,consumers-1,\n",
        };
        let net = from_dhnx(&tables, &ImportOptions::default()).unwrap().network;
        // Loads of every substation type, with valve limits, come back as they were.
        let mut nodes = net.nodes().to_vec();
        let specs = [
            LoadSpec {
                design_power_kw: 150.0,
                max_flow_kg_s: Some(2.0),
                min_flow_kg_s: Some(0.05),
                substation: Substation::FixedDeltaT { delta_t_k: 25.0 },
                building: Some(LoadBuilding { profile: "EFH", age_class: Some(3) }),
            },
            LoadSpec {
                design_power_kw: 250.0,
                max_flow_kg_s: None,
                min_flow_kg_s: None,
                substation: Substation::HeatExchanger {
                    secondary_supply_c: 60.0,
                    secondary_return_c: 40.0,
                    ua_kw_k: Some(12.5),
                },
                building: Some(LoadBuilding { profile: "GHD", age_class: None }),
            },
        ];
        let mut k = 0;
        for node in &mut nodes {
            if let NodeKind::Load(spec) = &mut node.kind {
                *spec = specs[k];
                k += 1;
            }
        }
        assert_eq!(k, 2);
        let mixed =
            Network::new("m", *net.fluid(), *net.ground(), nodes, net.pipes().to_vec()).unwrap();
        let text = to_geojson(&mixed, &State::default()).unwrap();
        let back = from_geojson(&text, &ImportOptions::default()).unwrap().network;
        for (a, b) in mixed.nodes().iter().zip(back.nodes()) {
            assert_eq!(a.kind, b.kind);
        }
        let bad = text.replace("\"delta_t_k\": 25.0", "\"delta_t_k\": \"25\"");
        let e = from_geojson(&bad, &ImportOptions::default()).unwrap_err().to_string();
        assert!(e.contains("delta_t_k") && e.contains("not a number"), "{e}");
        let mut state = State::default();
        state.pipes.insert(1, vec![("flow_kg_s".into(), 1.25)]);
        state.nodes.insert(1, vec![("ts_c".into(), 71.5)]);
        let text = to_geojson(&net, &state).unwrap();
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["features"][1]["properties"]["ts_c"], 71.5);
        assert_eq!(v["features"][5]["properties"]["flow_kg_s"], 1.25);
        let back = from_geojson(&text, &ImportOptions::default()).unwrap().network;
        assert_eq!(back.nodes().len(), net.nodes().len());
        for (a, b) in net.nodes().iter().zip(back.nodes()) {
            assert_eq!((a.id, a.kind, a.position), (b.id, b.kind, b.position));
        }
        for (a, b) in net.pipes().iter().zip(back.pipes()) {
            assert_eq!(
                (a.from, a.to, a.length_m, a.diameter_m),
                (b.from, b.to, b.length_m, b.diameter_m)
            );
        }
        let mut nodes = net.nodes().to_vec();
        nodes[2].position = None;
        let bare =
            Network::new("b", *net.fluid(), *net.ground(), nodes, net.pipes().to_vec()).unwrap();
        assert_eq!(to_geojson(&bare, &State::default()), Err(ExportError::NoPosition(2)));
    }
}
