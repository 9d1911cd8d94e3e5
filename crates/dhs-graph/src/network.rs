//! The validated network description: nodes, pipes, fluid and ground properties.
//!
//! A [`Network`] is built either from the TOML text of `docs/formats.md` §2 with
//! [`Network::from_toml_str`], or in code with [`Network::new`]. Both paths run the
//! same validation, so a `Network` value is always valid:
//!
//! - exactly one station, unique node ids, every pipe joins two different known nodes;
//! - every load has a positive `design_power_kw` and a finite `return_setpoint_c`, and its
//!   optional `building_class` is a BDEW profile type ([`LoadBuilding`]);
//! - lengths and diameters are positive, roughness and heat transfer coefficients are
//!   non-negative, fluid properties are positive, all numbers are finite;
//! - every load is reachable from the station along supply-direction pipes (a
//!   `bidirectional` pipe counts in both directions).
//!
//! Nodes are stored sorted by id; pipes keep their order of declaration and are
//! addressed by [`PipeId`] (their 0-based index among the `[[pipe]]` entries).

use std::collections::{BTreeMap, VecDeque};
use std::fmt;

use crate::{GraphError, limits};

mod raw;
mod validate;

use raw::{RawNetwork, toml_error};
use validate::{
    check, check_design_capacity, positive, validate_fluid, validate_load, validate_pipe,
};

/// Identifier of a node, as written in the `id` field of a `[[node]]` entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(pub u32);

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Identifier of a pipe: its 0-based index among the `[[pipe]]` entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct PipeId(pub u32);

impl PipeId {
    /// The index into [`Network::pipes`].
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl fmt::Display for PipeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Water properties (`docs/formats.md` §2 `[fluid]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fluid {
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Specific heat capacity c_w, J/(kg K).
    pub specific_heat_j_kgk: f64,
    /// Dynamic viscosity, Pa s.
    pub viscosity_pa_s: f64,
}

impl Default for Fluid {
    /// Water at about 70 °C: 983 kg/m³, 4186 J/(kg K), 4.7e-4 Pa s.
    fn default() -> Self {
        Fluid { density_kg_m3: 983.0, specific_heat_j_kgk: 4186.0, viscosity_pa_s: 4.7e-4 }
    }
}

/// Ground around the buried pipes (`docs/formats.md` §2 `[ground]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    /// Undisturbed ground temperature, °C.
    pub temperature_c: f64,
}

impl Default for Ground {
    /// 10 °C.
    fn default() -> Self {
        Ground { temperature_c: 10.0 }
    }
}

/// A thermal load (consumer) with its local heat exchanger and flow controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadSpec {
    /// Nominal heat demand, kW (> 0).
    pub design_power_kw: f64,
    /// Valve limit on the load's mass flow, kg/s (> 0), if any.
    pub max_flow_kg_s: Option<f64>,
    /// Minimum (bypass) flow of the load, kg/s (>= 0, at most `max_flow_kg_s`), if any;
    /// without it the simulator's global fraction of the maximum flow applies.
    pub min_flow_kg_s: Option<f64>,
    /// How the substation sets its flow and its outlet temperature.
    pub substation: Substation,
    /// The building's class for demand profiles (`building_class`, `building_age_class`);
    /// `None`: not given, [`LoadBuilding::DEFAULT`] applies.
    pub building: Option<LoadBuilding>,
}

/// The BDEW standard-load-profile class of a load's building (`building_class`, and for the
/// residential types `building_age_class` 1–11), read by `cargo xtask demand`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct LoadBuilding {
    /// The profile type, one of [`LoadBuilding::PROFILES`].
    pub profile: &'static str,
    /// The age class 1–11 of an `EFH` or `MFH` (`None`: the demand model's default, 11);
    /// always `None` for the commercial types.
    pub age_class: Option<u8>,
}

impl LoadBuilding {
    /// The BDEW profile types: `EFH`, `MFH` (single- and multi-family houses) and the
    /// commercial ones (`GHD` their mean; `docs/formats.md` §2).
    pub const PROFILES: [&'static str; 14] = [
        "EFH", "MFH", "GHD", "GMF", "GKO", "GBD", "GHA", "GBH", "GGA", "GBA", "GWA", "GGB", "GMK",
        "GPD",
    ];

    /// The class of a load without `building_class`: a multi-family house of the default age
    /// class.
    pub const DEFAULT: LoadBuilding = LoadBuilding { profile: "MFH", age_class: None };
}

impl LoadSpec {
    /// The load's building class, [`LoadBuilding::DEFAULT`] when not given.
    pub fn building(&self) -> LoadBuilding {
        self.building.unwrap_or(LoadBuilding::DEFAULT)
    }
}

impl LoadSpec {
    /// The return set-point T_c* of a [`Substation::ReturnControl`] load, °C.
    pub fn return_setpoint_c(&self) -> Option<f64> {
        match self.substation {
            Substation::ReturnControl { setpoint_c } => Some(setpoint_c),
            _ => None,
        }
    }
}

/// The substation model of a load (`substation` in the TOML; the equations are in the
/// `dhs-sim` crate doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Substation {
    /// A flow controller that tracks the return set-point T_c* (`"return_control"`, the
    /// default; the paper's `eq:qci`).
    ReturnControl {
        /// The return set-point T_c*, °C (`return_setpoint_c`).
        setpoint_c: f64,
    },
    /// A consumer with a fixed cooling (`"fixed_delta_t"`, the usual benchmark consumer):
    /// flow `P / (c_w ΔT)`, outlet `T_s - ΔT`.
    FixedDeltaT {
        /// The cooling ΔT, K (> 0, `delta_t_k`).
        delta_t_k: f64,
    },
    /// A counter-flow heat exchanger to a secondary (building) circuit held at its supply and
    /// return set-points, with a primary valve whose flow controller tracks the demand
    /// (`"heat_exchanger"`, effectiveness-NTU).
    HeatExchanger {
        /// Secondary supply set-point, °C (`secondary_supply_c`).
        secondary_supply_c: f64,
        /// Secondary return temperature, °C (`secondary_return_c`, below the supply).
        secondary_return_c: f64,
        /// The exchanger's UA, kW/K (> 0, `ua_kw_k`); if not given the simulator sizes it at
        /// the load's design point (`dhs-sim` crate doc).
        ua_kw_k: Option<f64>,
    },
}

impl Substation {
    /// `"return_control"`, `"fixed_delta_t"` or `"heat_exchanger"`, as in the TOML schema.
    pub fn as_str(&self) -> &'static str {
        match self {
            Substation::ReturnControl { .. } => "return_control",
            Substation::FixedDeltaT { .. } => "fixed_delta_t",
            Substation::HeatExchanger { .. } => "heat_exchanger",
        }
    }
}

/// What a node is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeKind {
    /// The heating station (exactly one per network).
    Station,
    /// A thermal load.
    Load(LoadSpec),
    /// A pure junction of pipes.
    Junction,
}

impl NodeKind {
    /// `"station"`, `"load"` or `"junction"`, as in the TOML schema.
    pub fn as_str(&self) -> &'static str {
        match self {
            NodeKind::Station => "station",
            NodeKind::Load(_) => "load",
            NodeKind::Junction => "junction",
        }
    }
}

/// Where a node is, for maps and GIS export (the physics does not use it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Position {
    /// WGS 84 longitude and latitude, degrees (`lon`, `lat` in the TOML).
    LonLat {
        /// Longitude, degrees in [−180, 180].
        lon: f64,
        /// Latitude, degrees in [−90, 90].
        lat: f64,
    },
    /// Projected coordinates, m (`x_m`, `y_m` in the TOML).
    Planar {
        /// Easting, m.
        x_m: f64,
        /// Northing, m.
        y_m: f64,
    },
}

/// A node of the network.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// The node's id.
    pub id: NodeId,
    /// Station, load or junction.
    pub kind: NodeKind,
    /// Optional human-readable name.
    pub name: Option<String>,
    /// Optional position.
    pub position: Option<Position>,
}

impl Node {
    /// A junction node.
    pub fn junction(id: u32) -> Node {
        Node { id: NodeId(id), kind: NodeKind::Junction, name: None, position: None }
    }

    /// The station node.
    pub fn station(id: u32) -> Node {
        Node { id: NodeId(id), kind: NodeKind::Station, name: None, position: None }
    }

    /// A load node without valve limit.
    pub fn load(id: u32, design_power_kw: f64, return_setpoint_c: f64) -> Node {
        Node {
            id: NodeId(id),
            kind: NodeKind::Load(LoadSpec {
                design_power_kw,
                max_flow_kg_s: None,
                min_flow_kg_s: None,
                substation: Substation::ReturnControl { setpoint_c: return_setpoint_c },
                building: None,
            }),
            name: None,
            position: None,
        }
    }

    /// The load data, if this node is a load.
    pub fn load_spec(&self) -> Option<&LoadSpec> {
        match &self.kind {
            NodeKind::Load(spec) => Some(spec),
            _ => None,
        }
    }

    /// Whether the node is significant in the sense of the paper (station or load).
    pub fn is_significant(&self) -> bool {
        !matches!(self.kind, NodeKind::Junction)
    }
}

/// A supply pipe `from -> to` together with its return twin `to -> from`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pipe {
    /// Upstream node in the declared supply direction.
    pub from: NodeId,
    /// Downstream node in the declared supply direction.
    pub to: NodeId,
    /// Length, m (> 0).
    pub length_m: f64,
    /// Inner diameter, m (> 0).
    pub diameter_m: f64,
    /// Absolute wall roughness, m (>= 0). Default [`Pipe::DEFAULT_ROUGHNESS_M`].
    pub roughness_m: f64,
    /// Heat transfer coefficient to the ground per m² of pipe wall, W/(m² K) (>= 0).
    /// Default [`Pipe::DEFAULT_U_W_M2K`].
    pub u_w_m2k: f64,
    /// Supply flow direction not known a priori: the oriented graph gets both edges.
    pub bidirectional: bool,
    /// Thickness of the steel wall, m (> 0), if given; else the EN 253 series value
    /// ([`Pipe::wall_thickness_or_default_m`]). Used by the wall model of [`PipeWall`] and by
    /// the insulation form of the heat transfer coefficient ([`Pipe::insulated_u_w_m2k`]).
    pub wall_thickness_m: Option<f64>,
}

/// The heat capacity of the pipe walls (`[pipe_wall]` of the TOML, optional). When a network
/// has it, the simulator gives every pipe cell a steel wall temperature between the water and
/// the ground (the `dhs-sim` crate doc); without it only the water stores heat.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipeWall {
    /// Water-side film coefficient h between the water and the wall, per m² of inner wall,
    /// W/(m² K) (> every pipe's `u_w_m2k`). Default 2000.
    pub film_coefficient_w_m2k: f64,
    /// Density of the wall (steel), kg/m³ (> 0). Default 7850.
    pub density_kg_m3: f64,
    /// Specific heat capacity of the wall (steel), J/(kg K) (> 0). Default 480.
    pub specific_heat_j_kgk: f64,
}

impl Default for PipeWall {
    /// Steel (7850 kg/m³, 480 J/(kg K)) and h = 2000 W/(m² K), the Dittus-Boelter film
    /// coefficient of water at 70 °C in DN 50-DN 200 pipes at 0.3-0.6 m/s.
    fn default() -> Self {
        PipeWall {
            film_coefficient_w_m2k: 2000.0,
            density_kg_m3: 7850.0,
            specific_heat_j_kgk: 480.0,
        }
    }
}

impl Pipe {
    /// Default roughness of commercial steel pipe, m.
    pub const DEFAULT_ROUGHNESS_M: f64 = 1e-4;
    /// Default heat transfer coefficient, W/(m² K): the AROMA assumption of
    /// `configs/aroma.toml` (30-40 kW of ground loss for ~1000 m² of wall at 75 °C).
    pub const DEFAULT_U_W_M2K: f64 = 0.35;

    /// A one-directional pipe with default roughness and heat transfer coefficient.
    pub fn new(from: u32, to: u32, length_m: f64, diameter_m: f64) -> Pipe {
        Pipe {
            from: NodeId(from),
            to: NodeId(to),
            length_m,
            diameter_m,
            roughness_m: Self::DEFAULT_ROUGHNESS_M,
            u_w_m2k: Self::DEFAULT_U_W_M2K,
            bidirectional: false,
            wall_thickness_m: None,
        }
    }

    /// The steel wall thickness, m: `wall_thickness_m` if given, else the wall of the size of
    /// the pipe catalogue (the EN 253 series, `dhs_graph::import::DN_SERIES`) whose inner
    /// diameter is nearest to `diameter_m`.
    pub fn wall_thickness_or_default_m(&self) -> f64 {
        self.wall_thickness_m
            .unwrap_or_else(|| crate::catalogue::nearest_size(self.diameter_m).wall_mm * 1e-3)
    }

    /// The heat transfer coefficient per m² of inner wall, W/(m² K), of this pipe with a
    /// polyurethane-type insulation of `thickness_m` (m) and conductivity
    /// `conductivity_w_mk` (W/(m K)) around its steel wall, buried as the pipes of `import`:
    /// `U' = 1 / (ln(D_c / D_s) / (2π λ) + ln(4 H / D_c) / (2π λ_soil))`, `u = U' / (π d)` with
    /// `D_s = d + 2 s` (s: [`Pipe::wall_thickness_or_default_m`]), `D_c = D_s + 2 thickness_m`
    /// (the casing's own wall neglected), the casing 0.6 m below the surface, λ_soil = 1.5
    /// W/(m K). Film and steel resistances are negligible next to the insulation's and left out.
    pub fn insulated_u_w_m2k(&self, thickness_m: f64, conductivity_w_mk: f64) -> f64 {
        let ds = self.diameter_m + 2.0 * self.wall_thickness_or_default_m();
        let dc = ds + 2.0 * thickness_m;
        crate::catalogue::buried_loss_w_mk(ds, dc, conductivity_w_mk)
            / (std::f64::consts::PI * self.diameter_m)
    }

    /// The same pipe declared bidirectional.
    pub fn bidirectional(mut self) -> Pipe {
        self.bidirectional = true;
        self
    }

    /// Cross-section area, m².
    pub fn area_m2(&self) -> f64 {
        std::f64::consts::PI * self.diameter_m * self.diameter_m / 4.0
    }
}

/// A validated district heating network.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    name: String,
    fluid: Fluid,
    ground: Ground,
    nodes: Vec<Node>,
    pipes: Vec<Pipe>,
    station: NodeId,
    index_of: BTreeMap<NodeId, usize>,
    pipe_wall: Option<PipeWall>,
}

impl Network {
    /// Builds and validates a network. Nodes may come in any order; they are stored sorted by id.
    pub fn new(
        name: impl Into<String>,
        fluid: Fluid,
        ground: Ground,
        mut nodes: Vec<Node>,
        pipes: Vec<Pipe>,
    ) -> Result<Network, GraphError> {
        nodes.sort_by_key(|n| n.id);
        let mut index_of = BTreeMap::new();
        for (idx, node) in nodes.iter().enumerate() {
            if index_of.insert(node.id, idx).is_some() {
                return Err(GraphError::DuplicateNodeId { id: node.id });
            }
        }
        validate_fluid(&fluid, &ground)?;
        let mut station = None;
        for node in &nodes {
            match &node.kind {
                NodeKind::Station => match station {
                    None => station = Some(node.id),
                    Some(first) => {
                        return Err(GraphError::MultipleStations { first, second: node.id });
                    }
                },
                NodeKind::Load(spec) => validate_load(node.id, spec)?,
                NodeKind::Junction => {}
            }
        }
        let station = station.ok_or(GraphError::NoStation)?;
        for (pipe_idx, pipe) in pipes.iter().enumerate() {
            validate_pipe(pipe_idx, pipe, &index_of)?;
        }
        let network = Network {
            name: name.into(),
            fluid,
            ground,
            nodes,
            pipes,
            station,
            index_of,
            pipe_wall: None,
        };
        network.check_reachability()?;
        check_design_capacity(&network)?;
        Ok(network)
    }

    /// Parses and validates the TOML description of `docs/formats.md` §2.
    ///
    /// Unknown fields are rejected. The error names the offending entry.
    pub fn from_toml_str(text: &str) -> Result<Network, GraphError> {
        let raw: RawNetwork = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        raw.into_network()
    }

    /// The same network with the pipe-wall model `pipe_wall` (`None`: without it), validated:
    /// positive, finite values and a film coefficient above every pipe's `u_w_m2k` (the
    /// overall coefficient includes the film's resistance).
    pub fn with_pipe_wall(mut self, pipe_wall: Option<PipeWall>) -> Result<Network, GraphError> {
        if let Some(wall) = &pipe_wall {
            let entry = || "[pipe_wall]".to_string();
            let h = wall.film_coefficient_w_m2k;
            positive(h, entry, "film_coefficient_w_m2k")?;
            positive(wall.density_kg_m3, entry, "density_kg_m3")?;
            positive(wall.specific_heat_j_kgk, entry, "specific_heat_j_kgk")?;
            for (pipe_idx, pipe) in self.pipes.iter().enumerate() {
                check(
                    pipe.u_w_m2k < h,
                    || format!("pipe {pipe_idx} ({} -> {})", pipe.from, pipe.to),
                    "u_w_m2k",
                    pipe.u_w_m2k,
                    "must be below the film_coefficient_w_m2k of [pipe_wall]",
                )?;
            }
        }
        self.pipe_wall = pipe_wall;
        Ok(self)
    }

    /// The pipe-wall model, if the network has one.
    pub fn pipe_wall(&self) -> Option<&PipeWall> {
        self.pipe_wall.as_ref()
    }

    /// The network's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Water properties.
    pub fn fluid(&self) -> &Fluid {
        &self.fluid
    }

    /// Ground properties.
    pub fn ground(&self) -> &Ground {
        &self.ground
    }

    /// All nodes, sorted by id.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// All pipes, in declaration order ([`PipeId`] is the index).
    pub fn pipes(&self) -> &[Pipe] {
        &self.pipes
    }

    /// The pipe with this id. Panics if the id does not belong to this network.
    pub fn pipe(&self, id: PipeId) -> &Pipe {
        &self.pipes[id.index()]
    }

    /// The station's id.
    pub fn station(&self) -> NodeId {
        self.station
    }

    /// The node with this id, if any.
    pub fn node(&self, id: NodeId) -> Option<&Node> {
        self.index_of.get(&id).map(|&idx| &self.nodes[idx])
    }

    /// Position of the node in [`Network::nodes`] (dense index `0..n_nodes`), if any.
    pub fn node_index(&self, id: NodeId) -> Option<usize> {
        self.index_of.get(&id).copied()
    }

    /// Load ids, ascending.
    pub fn load_ids(&self) -> Vec<NodeId> {
        self.nodes.iter().filter(|n| n.load_spec().is_some()).map(|n| n.id).collect()
    }

    /// Loads with their data, ascending by id.
    pub fn loads(&self) -> impl Iterator<Item = (NodeId, &LoadSpec)> + '_ {
        self.nodes.iter().filter_map(|n| n.load_spec().map(|spec| (n.id, spec)))
    }

    /// Significant node ids (station and loads), ascending.
    pub fn significant_ids(&self) -> Vec<NodeId> {
        self.nodes.iter().filter(|n| n.is_significant()).map(|n| n.id).collect()
    }

    /// Every load must be reachable from the station along supply-direction pipes.
    /// The largest heat each load (ascending id) can draw, kW: the capacity of its widest
    /// pipe ([`limits::pipe_capacity_kw`]). A demand above it cannot be delivered.
    pub fn demand_limits_kw(&self) -> Vec<f64> {
        let mut widest = vec![0.0f64; self.nodes.len()];
        for p in &self.pipes {
            for id in [p.from, p.to] {
                if let Some(&i) = self.index_of.get(&id) {
                    widest[i] = widest[i].max(p.diameter_m);
                }
            }
        }
        let (rho, cp) = (self.fluid.density_kg_m3, self.fluid.specific_heat_j_kgk);
        self.loads()
            .map(|(id, _)| limits::pipe_capacity_kw(widest[self.index_of[&id]], rho, cp))
            .collect()
    }

    fn check_reachability(&self) -> Result<(), GraphError> {
        let n = self.nodes.len();
        let mut out: Vec<Vec<usize>> = vec![Vec::new(); n];
        for pipe in &self.pipes {
            let (a, b) = (self.index_of[&pipe.from], self.index_of[&pipe.to]);
            out[a].push(b);
            if pipe.bidirectional {
                out[b].push(a);
            }
        }
        let mut seen = vec![false; n];
        let start = self.index_of[&self.station];
        seen[start] = true;
        let mut queue = VecDeque::from([start]);
        while let Some(a) = queue.pop_front() {
            for &b in &out[a] {
                if !seen[b] {
                    seen[b] = true;
                    queue.push_back(b);
                }
            }
        }
        for (idx, node) in self.nodes.iter().enumerate() {
            if node.load_spec().is_some() && !seen[idx] {
                return Err(GraphError::UnreachableLoad { id: node.id });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
