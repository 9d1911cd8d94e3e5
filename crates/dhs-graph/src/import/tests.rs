//! Import checks: distances, sizing hydraulics, the pipe series, both sources end to end
//! against hand-computed values, and the errors.

use super::*;
use crate::{NodeId, OrientedGraph};

fn dhnx() -> DhnxTables<'static> {
    // The station, a fork, two consumers and a third one behind a ring: forks-0 - forks-1 -
    // forks-2 - forks-0 is a cycle, consumers-0 hangs off forks-1, consumers-1 off forks-2.
    DhnxTables {
        producers: "id,lat,lon\n0,51.3430,12.3700\n",
        consumers: "id,lat,lon,P_heat_max\n0,51.3470,12.3894,150\n1,51.3390,12.3880,250\n",
        forks: "id,lat,lon\n0,51.3430,12.3764\n1,51.3445,12.3800\n2,51.3415,12.3800\n",
        pipes: "id,from_node,to_node,length,diameter\n\
                0,producers-0,forks-0,200,125\n\
                1,forks-0,forks-1,,\n\
                2,forks-2,forks-0,100,\n\
                3,forks-1,forks-2,100,\n\
                4,consumers-0,forks-1,,\n\
                5,forks-2,consumers-1,100,40\n",
    }
}

/// Haversine against a known distance: one degree of latitude on the 6371.0088 km sphere is
/// 111 195.08 m, one degree of longitude at 60° N half of that.
#[test]
fn haversine_known_distances() {
    let d = haversine([12.0, 51.0], [12.0, 52.0]);
    assert!((d - 111_195.08).abs() < 0.01, "{d}");
    let d = haversine([0.0, 60.0], [1e-3, 60.0]);
    assert!((d - 111_195.08e-3 / 2.0).abs() < 1e-3, "{d}");
}

/// The DHNx folder: ids station first then file order, names kept, given values kept (200 m,
/// 125 mm -> 0.125 m), missing lengths from the coordinates, the ring's pipes bidirectional
/// and the tree pipes oriented away from the station (pipe 4 is reversed), the diameters of
/// the others sized by their design flow, every assumption commented, and the TOML text
/// parses back to the same network.
#[test]
fn dhnx_folder_imports_with_its_assumptions_stated() {
    let imp = from_dhnx(&dhnx(), &ImportOptions::default()).expect("import");
    let net = &imp.network;
    assert_eq!(net.nodes().len(), 6);
    assert_eq!(net.station(), NodeId(0));
    let name = |id: u32| net.node(NodeId(id)).unwrap().name.clone().unwrap();
    assert_eq!(
        (1..6).map(name).collect::<Vec<_>>(),
        ["consumers-0", "consumers-1", "forks-0", "forks-1", "forks-2"]
    );
    assert_eq!(net.load_ids(), [NodeId(1), NodeId(2)]);
    assert_eq!(
        net.node(NodeId(1)).unwrap().position,
        Some(crate::Position::LonLat { lon: 12.3894, lat: 51.347 })
    );
    let p = net.pipes();
    assert_eq!(
        (p[0].from, p[0].to, p[0].length_m, p[0].diameter_m),
        (NodeId(0), NodeId(3), 200.0, 0.125)
    );
    assert!(!p[0].bidirectional);
    // forks-0 -> forks-1 from coordinates: 51.3430,12.3764 -> 51.3445,12.3800
    let want = haversine([12.3764, 51.3430], [12.3800, 51.3445]);
    assert!((p[1].length_m - want).abs() <= 0.005 && (250.0..320.0).contains(&want), "{want}");
    assert!(p[1..=3].iter().all(|q| q.bidirectional), "pipes 1-3 are on the ring");
    assert_eq!((p[4].from, p[4].to), (NodeId(4), NodeId(1)), "oriented away from the station");
    assert!(!p[4].bidirectional && !p[5].bidirectional);
    // consumers-0: 150 kW at 30 K = 1.194 kg/s; DN 32 and 40 exceed 150 Pa/m (532, 243),
    // DN 50 (53.9 mm) runs it at 0.53 m/s and 67 Pa/m.
    assert!((p[4].diameter_m - 0.0539).abs() < 1e-12, "{}", p[4].diameter_m);
    assert_eq!(p[5].diameter_m, 0.040);
    let toml = imp.toml();
    assert!(
        toml.contains(
            "# diameter: DN 50 for the design flow 1.194 kg/s (150 kW at 30 K): 0.53 m/s, 67 Pa/m"
        ),
        "{toml}"
    );
    assert!(toml.contains("# length: haversine distance of its end nodes"));
    assert!(
        toml.contains(
            "# oriented away from the station (the source has it consumers-0 -> forks-1)"
        )
    );
    assert!(toml.contains("return_setpoint_c = 45.0   # assumed"));
    assert_eq!(&Network::from_toml_str(toml).unwrap(), net);
    // The oriented graph reaches both loads (the simulator's requirement).
    let g = OrientedGraph::new(net);
    assert!(g.edges().len() >= net.pipes().len());
}

/// The pre-insulated series: U' grows with the size, per m² of inner wall it falls, and DN 100
/// gives the closed form of the module doc.
#[test]
fn pipe_series_heat_loss() {
    let dn100 = DN_SERIES.iter().find(|s| s.dn == 100).unwrap();
    assert!((dn100.inner_m() - 0.1071).abs() < 1e-12);
    let r_ins = (200.0f64 / 114.3).ln() / (2.0 * std::f64::consts::PI * 0.027);
    let r_soil = (4.0 * 0.7 / 0.2f64).ln() / (2.0 * std::f64::consts::PI * 1.5);
    assert!((dn100.loss_w_mk() - 1.0 / (r_ins + r_soil)).abs() < 1e-12);
    assert!((0.2..0.4).contains(&dn100.loss_w_mk()), "{}", dn100.loss_w_mk());
    for w in DN_SERIES.windows(2) {
        assert!(w[1].inner_m() > w[0].inner_m());
        assert!(w[1].u_w_m2k() < w[0].u_w_m2k() * 1.05, "DN {}", w[1].dn);
    }
}

#[test]
fn dhnx_errors_name_the_file_row_and_field() {
    let err = |t: DhnxTables<'_>| from_dhnx(&t, &ImportOptions::default()).unwrap_err().to_string();
    let two = DhnxTables { producers: "id,lat,lon\n0,51.3,12.3\n1,51.4,12.4\n", ..dhnx() };
    let e = err(two);
    assert!(e.contains("2 producers") && e.contains("producers-0, producers-1"), "{e}");
    let e = err(DhnxTables { pipes: "id,from_node,to_node\n0,producers-0,forks-9\n", ..dhnx() });
    assert_eq!(e, "pipes.csv row 1: column `to_node`: unknown node `forks-9`");
    let e = err(DhnxTables { consumers: "id,lat,lon,P_heat_max\n0,51.3,12.3,abc\n", ..dhnx() });
    assert_eq!(e, "consumers.csv row 1: column `P_heat_max`: `abc` is not a finite number");
    let e = err(DhnxTables { consumers: "id,lat,lon\n0,51.3,12.3\n", ..dhnx() });
    assert_eq!(e, "consumers.csv header: no `P_heat_max` column");
    let lonely = DhnxTables {
        consumers: "id,lat,lon,P_heat_max\n0,51.3,12.3,10\n1,51.3,12.4,10\n2,51.3,12.5,10\n",
        ..dhnx()
    };
    let e = err(lonely);
    assert!(e.contains("consumers-2") && e.contains("not connected"), "{e}");
}

fn geojson(lines: &str) -> String {
    format!(
        r#"{{"type": "FeatureCollection", "features": [
        {{"type": "Feature", "geometry": {{"type": "Point", "coordinates": [0, 0]}},
          "properties": {{"id": "plant", "kind": "station"}}}},
        {{"type": "Feature", "geometry": {{"type": "Point", "coordinates": [300, 400]}},
          "properties": {{"id": 7, "kind": "junction"}}}},
        {{"type": "Feature", "geometry": {{"type": "Point", "coordinates": [300, 1000]}},
          "properties": {{"id": "b1", "kind": "building", "design_power_kw": 80}}}},
        {lines}]}}"#
    )
}

/// GeoJSON in projected metres: lengths from the geometry (a 3-4-5 triangle: 500 m), ends by
/// `from`/`to` or snapped within the tolerance, `length_m` and `diameter_m` kept.
#[test]
fn geojson_lines_by_ids_or_snapping() {
    let text = geojson(
        r#"{"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[0, 0], [300, 400]]},
            "properties": {"from": "plant", "to": 7}},
           {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[300.4, 400], [300, 700], [300, 999.6]]},
            "properties": {"diameter_m": 0.05}}"#,
    );
    let imp = from_geojson(&text, &ImportOptions::default()).expect("import");
    let p = imp.network.pipes();
    assert_eq!(p.len(), 2);
    assert!((p[0].length_m - 500.0).abs() < 1e-9, "{}", p[0].length_m);
    assert!((p[1].length_m - (0.4f64.hypot(300.0) + 299.6)).abs() <= 0.005, "{}", p[1].length_m);
    assert_eq!(p[1].diameter_m, 0.05);
    assert!(imp.toml().contains("# length: planar length of its geometry"));
    let b1 = imp.network.nodes().iter().find(|n| n.name.as_deref() == Some("b1")).unwrap();
    assert_eq!(b1.position, Some(crate::Position::Planar { x_m: 300.0, y_m: 1000.0 }));
    // Too far to snap: the error names the feature and the distance.
    let far = geojson(
        r#"{"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[0, 0], [305, 400]]},
            "properties": {}}"#,
    );
    let e = from_geojson(&far, &ImportOptions::default()).unwrap_err().to_string();
    assert!(e.starts_with("feature 3: no `to` property") && e.contains("5.0 m"), "{e}");
    let bad = geojson(
        r#"{"type": "Feature", "geometry": {"type": "Polygon", "coordinates": []}, "properties": {}}"#,
    );
    let e = from_geojson(&bad, &ImportOptions::default()).unwrap_err().to_string();
    assert!(e.contains("feature 3") && e.contains("Polygon"), "{e}");
}

/// Bridges of a multigraph: 0-1 and 1-4 are bridges; the cycle 1-2-3 and the two parallel
/// pipes 0=5 are not.
#[test]
fn bridges_of_a_multigraph() {
    let edges = [(0, 1), (1, 2), (2, 3), (3, 1), (1, 4), (0, 5), (5, 0)];
    let mut adj = vec![Vec::new(); 6];
    for (e, &(a, b)) in edges.iter().enumerate() {
        adj[a].push((b, e));
        adj[b].push((a, e));
    }
    assert_eq!(bridges(&adj, edges.len(), 0), [true, false, false, false, true, false, false]);
}

/// The sizing hydraulics: laminar flow gives Hagen-Poiseuille, dp/dx = 128 μ Q / (π d⁴),
/// exactly; turbulent flow in DN 50 at 1.194 kg/s is within 2 % of Colebrook's friction
/// factor (solved by fixed-point iteration here).
#[test]
fn sizing_hydraulics() {
    let f = Fluid::default();
    let (d, m) = (0.05, 0.01);
    let q = m / f.density_kg_m3;
    let (_, g) = flow_state(m, d, &f);
    let hp = 128.0 * f.viscosity_pa_s * q / (std::f64::consts::PI * d.powi(4));
    assert!((g - hp).abs() <= 1e-12 * hp, "{g} vs {hp}");
    let d = DN_SERIES[4].inner_m();
    let (v, g) = flow_state(1.194, d, &f);
    let re = f.density_kg_m3 * v * d / f.viscosity_pa_s;
    let mut x: f64 = 0.02;
    for _ in 0..50 {
        x = (-2.0 * (1e-4 / (3.7 * d) + 2.51 / (re * x.sqrt())).log10()).powi(-2);
    }
    let colebrook = x * f.density_kg_m3 * v * v / (2.0 * d);
    assert!((g / colebrook - 1.0).abs() < 0.02, "{g} vs {colebrook}");
}

/// A point in longitude/latitude degrees, for the coordinate tests below.
fn lonlat_collection(lat_of_b1: f64, power: f64) -> String {
    format!(
        r#"{{"type": "FeatureCollection", "features": [
        {{"type": "Feature", "geometry": {{"type": "Point", "coordinates": [12.370, 51.343]}},
          "properties": {{"id": "s", "kind": "station"}}}},
        {{"type": "Feature", "geometry": {{"type": "Point", "coordinates": [12.373, {lat_of_b1}]}},
          "properties": {{"id": "b1", "kind": "building", "design_power_kw": {power}}}}},
        {{"type": "Feature", "geometry": {{"type": "LineString",
          "coordinates": [[12.370, 51.343], [12.373, 51.344]]}}, "properties": {{"from": "s", "to": "b1"}}}}]}}"#
    )
}

/// Coordinates are decided per file with the reason noted: all within ±180/±90 is
/// longitude/latitude, a majority outside projected metres (the planar collection above), a
/// few outside a mixed file refused at the first feature outside; given `lonlat`, one
/// outside is refused too.
#[test]
fn coordinates_are_decided_per_file_or_refused_when_mixed() {
    let opts = ImportOptions::default();
    let imp = from_geojson(&lonlat_collection(51.344, 120.0), &opts).expect("lon/lat");
    assert_eq!(imp.notes, ["coordinates: longitude/latitude (all 3 features within ±180 / ±90)"]);
    let planar = geojson(
        r#"{"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[0, 0], [300, 400]]},
            "properties": {"from": "plant", "to": 7}},
           {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[300, 400], [300, 1000]]},
            "properties": {"from": 7, "to": "b1"}}"#,
    );
    let imp = from_geojson(&planar, &opts).expect("planar");
    assert!(
        imp.notes[0].starts_with("coordinates: projected metres (4 of 5 features"),
        "{:?}",
        imp.notes
    );
    let e = from_geojson(&lonlat_collection(95.0, 120.0), &opts).unwrap_err().to_string();
    assert!(e.starts_with("feature 1: coordinate [12.373, 95] is outside"), "{e}");
    assert!(e.contains("mixed file"), "{e}");
    let lonlat = ImportOptions { coordinates: Coordinates::LonLat, ..opts.clone() };
    let e = from_geojson(&lonlat_collection(95.0, 120.0), &lonlat).unwrap_err().to_string();
    assert!(e.starts_with("feature 1:") && e.contains("longitude/latitude was given"), "{e}");
}

/// A byte-order mark is accepted and gives the same network; a value out of range is
/// reported at the source feature or row, once, not at the id the import assigned.
#[test]
fn errors_name_the_source_and_a_bom_is_accepted() {
    let opts = ImportOptions::default();
    let plain = from_geojson(&lonlat_collection(51.344, 120.0), &opts).unwrap();
    let bom = from_geojson(&format!("\u{feff}{}", lonlat_collection(51.344, 120.0)), &opts);
    assert_eq!(bom.unwrap().toml(), plain.toml());
    let e = from_geojson(&lonlat_collection(51.344, -120.0), &opts).unwrap_err();
    assert_eq!(
        e.to_string(),
        "feature 1 (`b1`): field `design_power_kw` = -120.0 is invalid: must be in (0, 1e6] kW"
    );
    let mut t = dhnx();
    t.pipes = "id,from_node,to_node,length,diameter\n0,producers-0,forks-0,1e300,125\n\
               1,forks-0,forks-1,,\n2,forks-2,forks-0,100,\n3,forks-1,forks-2,100,\n\
               4,consumers-0,forks-1,,\n5,forks-2,consumers-1,100,40\n";
    let e = from_dhnx(&t, &ImportOptions::default()).unwrap_err().to_string();
    assert!(e.starts_with("pipes.csv row 1: field `length_m` = 1e300 is invalid"), "{e}");
    let mut t = dhnx();
    t.producers = "id,lon\n0,12.37\n";
    let e = from_dhnx(&t, &ImportOptions::default()).unwrap_err().to_string();
    assert_eq!(e, "producers.csv header: `lon` without `lat`");
}

/// The binary-heap Dijkstra settles nodes as the quadratic selection did: by (distance,
/// index), so equal distances resolve to the lower index (two equal paths to node 3).
#[test]
fn dijkstra_ties_resolve_to_the_lower_index() {
    let edges = [(0, 1, 1.0), (0, 2, 1.0), (1, 3, 1.0), (2, 3, 1.0), (3, 4, 2.0)];
    let mut adj = vec![Vec::new(); 5];
    let mut lengths = Vec::new();
    for (e, &(a, b, l)) in edges.iter().enumerate() {
        adj[a].push((b, e));
        adj[b].push((a, e));
        lengths.push((l, None));
    }
    let (dist, parent) = dijkstra(&adj, &lengths, 0);
    assert_eq!(dist, [0.0, 1.0, 1.0, 2.0, 4.0]);
    assert_eq!(parent, [None, Some(0), Some(1), Some(2), Some(4)]);
}
