//! The GeoJSON FeatureCollection reader ([`from_geojson`], the module doc of
//! [`crate::import`]) and its coordinate detection.

use std::collections::BTreeMap;

use super::output::toml_str;
use super::{
    Coordinates, ImportError, ImportOptions, Imported, Kind, LOAD_PROPERTIES, RawNode, RawPipe,
    build, haversine, source_err,
};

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
