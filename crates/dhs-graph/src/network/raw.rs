//! The TOML form of a network (`docs/formats.md` §2): the serde DTOs, the only types with
//! serde derives, and their conversion into a validated [`Network`].

use serde::Deserialize;

use super::validate::positive;
use super::{
    Fluid, Ground, LoadBuilding, LoadSpec, Network, Node, NodeId, NodeKind, Pipe, PipeWall,
    Position, Substation,
};
use crate::GraphError;

/// The parser's message on one line, prefixed with the line and column of the offending entry.
pub(super) fn toml_error(text: &str, err: &toml::de::Error) -> GraphError {
    let message = err.message().split_whitespace().collect::<Vec<_>>().join(" ");
    let message = match err.span() {
        Some(span) => {
            let before = text.get(..span.start).unwrap_or(text);
            let line = before.matches('\n').count() + 1;
            let column = before.chars().rev().take_while(|&c| c != '\n').count() + 1;
            format!("line {line}, column {column}: {message}")
        }
        None => message,
    };
    GraphError::Toml { message }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawNetwork {
    name: String,
    #[serde(default)]
    fluid: RawFluid,
    #[serde(default)]
    ground: RawGround,
    #[serde(default, rename = "node")]
    nodes: Vec<RawNode>,
    #[serde(default, rename = "pipe")]
    pipes: Vec<RawPipe>,
    pipe_wall: Option<RawPipeWall>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPipeWall {
    film_coefficient_w_m2k: Option<f64>,
    density_kg_m3: Option<f64>,
    specific_heat_j_kgk: Option<f64>,
}

impl RawPipeWall {
    fn into_pipe_wall(self) -> PipeWall {
        let d = PipeWall::default();
        PipeWall {
            film_coefficient_w_m2k: self.film_coefficient_w_m2k.unwrap_or(d.film_coefficient_w_m2k),
            density_kg_m3: self.density_kg_m3.unwrap_or(d.density_kg_m3),
            specific_heat_j_kgk: self.specific_heat_j_kgk.unwrap_or(d.specific_heat_j_kgk),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFluid {
    #[serde(default = "default_density")]
    density_kg_m3: f64,
    #[serde(default = "default_specific_heat")]
    specific_heat_j_kgk: f64,
    #[serde(default = "default_viscosity")]
    viscosity_pa_s: f64,
}

impl Default for RawFluid {
    fn default() -> Self {
        let f = Fluid::default();
        RawFluid {
            density_kg_m3: f.density_kg_m3,
            specific_heat_j_kgk: f.specific_heat_j_kgk,
            viscosity_pa_s: f.viscosity_pa_s,
        }
    }
}

fn default_density() -> f64 {
    Fluid::default().density_kg_m3
}
fn default_specific_heat() -> f64 {
    Fluid::default().specific_heat_j_kgk
}
fn default_viscosity() -> f64 {
    Fluid::default().viscosity_pa_s
}
fn default_ground_temperature() -> f64 {
    Ground::default().temperature_c
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGround {
    #[serde(default = "default_ground_temperature")]
    temperature_c: f64,
}

impl Default for RawGround {
    fn default() -> Self {
        RawGround { temperature_c: Ground::default().temperature_c }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNode {
    id: u32,
    kind: String,
    name: Option<String>,
    design_power_kw: Option<f64>,
    return_setpoint_c: Option<f64>,
    max_flow_kg_s: Option<f64>,
    min_flow_kg_s: Option<f64>,
    substation: Option<String>,
    building_class: Option<String>,
    building_age_class: Option<i64>,
    delta_t_k: Option<f64>,
    secondary_supply_c: Option<f64>,
    secondary_return_c: Option<f64>,
    ua_kw_k: Option<f64>,
    lon: Option<f64>,
    lat: Option<f64>,
    x_m: Option<f64>,
    y_m: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPipe {
    from: u32,
    to: u32,
    length_m: f64,
    diameter_m: f64,
    roughness_m: Option<f64>,
    u_w_m2k: Option<f64>,
    #[serde(default)]
    bidirectional: bool,
    wall_thickness_m: Option<f64>,
    insulation_thickness_m: Option<f64>,
    insulation_conductivity_w_mk: Option<f64>,
}

impl RawPipe {
    /// The pipe; `pipe_idx` names it in errors. The insulation fields are the alternative to
    /// `u_w_m2k` ([`Pipe::insulated_u_w_m2k`]).
    fn into_pipe(self, pipe_idx: usize) -> Result<Pipe, GraphError> {
        let mut pipe = Pipe {
            from: NodeId(self.from),
            to: NodeId(self.to),
            length_m: self.length_m,
            diameter_m: self.diameter_m,
            roughness_m: self.roughness_m.unwrap_or(Pipe::DEFAULT_ROUGHNESS_M),
            u_w_m2k: self.u_w_m2k.unwrap_or(Pipe::DEFAULT_U_W_M2K),
            bidirectional: self.bidirectional,
            wall_thickness_m: self.wall_thickness_m,
        };
        let entry = || format!("pipe {pipe_idx} ({} -> {})", pipe.from, pipe.to);
        match (self.insulation_thickness_m, self.insulation_conductivity_w_mk) {
            (None, None) => {}
            (None, Some(lambda)) => {
                return Err(GraphError::InvalidValue {
                    entry: entry(),
                    field: "insulation_conductivity_w_mk",
                    value: lambda,
                    expected: "needs insulation_thickness_m",
                });
            }
            (Some(thickness), lambda) => {
                if self.u_w_m2k.is_some() {
                    return Err(GraphError::ConflictingFields {
                        entry: entry(),
                        field: "u_w_m2k",
                        other: "insulation_thickness_m",
                    });
                }
                let lambda = lambda.unwrap_or(crate::catalogue::LAMBDA_PUR);
                positive(thickness, entry, "insulation_thickness_m")?;
                positive(lambda, entry, "insulation_conductivity_w_mk")?;
                // The geometry must be valid before it enters the logarithms.
                positive(pipe.diameter_m, entry, "diameter_m")?;
                if let Some(s) = pipe.wall_thickness_m {
                    positive(s, entry, "wall_thickness_m")?;
                }
                pipe.u_w_m2k = pipe.insulated_u_w_m2k(thickness, lambda);
            }
        }
        Ok(pipe)
    }
}

impl RawNode {
    /// The substation of a load: its type and the fields that type takes (and no others).
    fn parse_substation(&self, id: NodeId) -> Result<Substation, GraphError> {
        let kind = self.substation.as_deref().unwrap_or("return_control");
        let fields: [(&'static str, Option<f64>); 5] = [
            ("return_setpoint_c", self.return_setpoint_c),
            ("delta_t_k", self.delta_t_k),
            ("secondary_supply_c", self.secondary_supply_c),
            ("secondary_return_c", self.secondary_return_c),
            ("ua_kw_k", self.ua_kw_k),
        ];
        let (substation, takes): (&'static str, &[&str]) = match kind {
            "return_control" => ("return_control", &["return_setpoint_c"]),
            "fixed_delta_t" => ("fixed_delta_t", &["delta_t_k"]),
            "heat_exchanger" => {
                ("heat_exchanger", &["secondary_supply_c", "secondary_return_c", "ua_kw_k"])
            }
            other => {
                return Err(GraphError::UnknownSubstation { id, substation: other.to_string() });
            }
        };
        for (field, value) in fields {
            if value.is_some() && !takes.contains(&field) {
                return Err(GraphError::SubstationField { id, field, substation });
            }
        }
        let required = |field: &'static str, value: Option<f64>| {
            value.ok_or(GraphError::MissingField { id, field })
        };
        Ok(match substation {
            "return_control" => Substation::ReturnControl {
                setpoint_c: required("return_setpoint_c", self.return_setpoint_c)?,
            },
            "fixed_delta_t" => {
                Substation::FixedDeltaT { delta_t_k: required("delta_t_k", self.delta_t_k)? }
            }
            _ => Substation::HeatExchanger {
                secondary_supply_c: required("secondary_supply_c", self.secondary_supply_c)?,
                secondary_return_c: required("secondary_return_c", self.secondary_return_c)?,
                ua_kw_k: self.ua_kw_k,
            },
        })
    }

    /// `building_class` (a BDEW profile type) and `building_age_class` (1–11, EFH and MFH
    /// only, and only with a `building_class`).
    fn parse_building(&self, id: NodeId) -> Result<Option<LoadBuilding>, GraphError> {
        let Some(name) = self.building_class.as_deref() else {
            if self.building_age_class.is_some() {
                return Err(GraphError::MissingField { id, field: "building_class" });
            }
            return Ok(None);
        };
        let profile = LoadBuilding::PROFILES
            .iter()
            .find(|p| **p == name)
            .ok_or_else(|| GraphError::UnknownBuildingClass { id, class: name.to_string() })?;
        let age_class = match self.building_age_class {
            None => None,
            Some(a) => {
                let residential = *profile == "EFH" || *profile == "MFH";
                if !residential || !(1..=11).contains(&a) {
                    return Err(GraphError::InvalidValue {
                        entry: format!("node {id}"),
                        field: "building_age_class",
                        value: a as f64,
                        expected: if residential {
                            "must be an integer in 1..=11"
                        } else {
                            "applies to building_class EFH and MFH only"
                        },
                    });
                }
                Some(a as u8)
            }
        };
        Ok(Some(LoadBuilding { profile, age_class }))
    }

    fn into_node(self) -> Result<Node, GraphError> {
        let id = NodeId(self.id);
        let kind = match self.kind.as_str() {
            "load" => {
                let design_power_kw = self
                    .design_power_kw
                    .ok_or(GraphError::MissingField { id, field: "design_power_kw" })?;
                let substation = self.parse_substation(id)?;
                let building = self.parse_building(id)?;
                NodeKind::Load(LoadSpec {
                    design_power_kw,
                    max_flow_kg_s: self.max_flow_kg_s,
                    min_flow_kg_s: self.min_flow_kg_s,
                    substation,
                    building,
                })
            }
            "station" | "junction" => {
                let kind: &'static str =
                    if self.kind == "station" { "station" } else { "junction" };
                for (field, present) in [
                    ("design_power_kw", self.design_power_kw.is_some()),
                    ("return_setpoint_c", self.return_setpoint_c.is_some()),
                    ("max_flow_kg_s", self.max_flow_kg_s.is_some()),
                    ("min_flow_kg_s", self.min_flow_kg_s.is_some()),
                    ("substation", self.substation.is_some()),
                    ("building_class", self.building_class.is_some()),
                    ("building_age_class", self.building_age_class.is_some()),
                    ("delta_t_k", self.delta_t_k.is_some()),
                    ("secondary_supply_c", self.secondary_supply_c.is_some()),
                    ("secondary_return_c", self.secondary_return_c.is_some()),
                    ("ua_kw_k", self.ua_kw_k.is_some()),
                ] {
                    if present {
                        return Err(GraphError::FieldNotAllowed { id, kind, field });
                    }
                }
                if kind == "station" { NodeKind::Station } else { NodeKind::Junction }
            }
            other => return Err(GraphError::UnknownKind { id, kind: other.to_string() }),
        };
        let position = self.position(id)?;
        Ok(Node { id, kind, name: self.name, position })
    }

    /// `lon`/`lat` or `x_m`/`y_m`, both of a pair or neither, not both pairs.
    fn position(&self, id: NodeId) -> Result<Option<Position>, GraphError> {
        let entry = || format!("node {id}");
        let check = |field: &'static str, v: f64, lim: f64| {
            if v.is_finite() && v.abs() <= lim {
                Ok(v)
            } else {
                Err(GraphError::InvalidValue {
                    entry: entry(),
                    field,
                    value: v,
                    expected: if lim.is_finite() {
                        "must be a finite angle within its range (±180 / ±90 degrees)"
                    } else {
                        "must be finite"
                    },
                })
            }
        };
        let pair = |a: Option<f64>, b: Option<f64>, fa: &'static str, fb: &'static str| match (a, b)
        {
            (Some(a), Some(b)) => Ok(Some((a, b))),
            (None, None) => Ok(None),
            (Some(_), None) => Err(GraphError::MissingField { id, field: fb }),
            (None, Some(_)) => Err(GraphError::MissingField { id, field: fa }),
        };
        let geo = pair(self.lon, self.lat, "lon", "lat")?;
        let planar = pair(self.x_m, self.y_m, "x_m", "y_m")?;
        match (geo, planar) {
            (Some(_), Some((x, _))) => Err(GraphError::InvalidValue {
                entry: entry(),
                field: "x_m",
                value: x,
                expected: "give `lon`/`lat` or `x_m`/`y_m`, not both",
            }),
            (Some((lon, lat)), None) => Ok(Some(Position::LonLat {
                lon: check("lon", lon, 180.0)?,
                lat: check("lat", lat, 90.0)?,
            })),
            (None, Some((x, y))) => Ok(Some(Position::Planar {
                x_m: check("x_m", x, f64::INFINITY)?,
                y_m: check("y_m", y, f64::INFINITY)?,
            })),
            (None, None) => Ok(None),
        }
    }
}

impl RawNetwork {
    pub(super) fn into_network(self) -> Result<Network, GraphError> {
        let nodes = self.nodes.into_iter().map(RawNode::into_node).collect::<Result<_, _>>()?;
        let pipes = self
            .pipes
            .into_iter()
            .enumerate()
            .map(|(pipe_idx, p)| p.into_pipe(pipe_idx))
            .collect::<Result<_, _>>()?;
        let fluid = Fluid {
            density_kg_m3: self.fluid.density_kg_m3,
            specific_heat_j_kgk: self.fluid.specific_heat_j_kgk,
            viscosity_pa_s: self.fluid.viscosity_pa_s,
        };
        let ground = Ground { temperature_c: self.ground.temperature_c };
        Network::new(self.name, fluid, ground, nodes, pipes)?
            .with_pipe_wall(self.pipe_wall.map(RawPipeWall::into_pipe_wall))
    }
}
