//! The DHNx-style CSV folder reader ([`from_dhnx`], the module doc of [`crate::import`]).

use std::collections::BTreeMap;

use super::{
    DhnxTables, ImportError, ImportOptions, Imported, Kind, RawNode, RawPipe, build, haversine,
    source_err,
};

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
