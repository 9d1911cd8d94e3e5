//! `cargo xtask graph <network.toml> [--json | --dot]`: validates a network description and
//! prints its oriented graph, inlet sets, distances and reduced graph (`docs/formats.md` §3).
//!
//! - default: a readable text summary;
//! - `--json`: the JSON object of `docs/formats.md` §3 (`name`, `nodes`, `edges`, `significant`,
//!   `reduced_edges`, `delayed_edges`), plus `order` and, per node, `name`, `distance_m`,
//!   `supply_inlets` and `return_inlets`;
//! - `--dot`: one Graphviz digraph with two clusters, the network (pipes in supply direction,
//!   bidirectional pipes double-headed) and the reduced graph (delayed edges dashed).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use dhs_graph::{Network, NodeId, NodeKind, OrientedGraph, ReducedGraph, Substation};
use serde_json::json;

/// Options of `cargo xtask graph`.
#[derive(clap::Args)]
pub struct GraphArgs {
    /// The network description (TOML, `docs/formats.md` §2).
    network: PathBuf,
    /// Print the JSON object of `docs/formats.md` §3 instead of the text summary.
    #[arg(long, conflicts_with = "dot")]
    json: bool,
    /// Print Graphviz DOT of the network and of its reduced graph.
    #[arg(long)]
    dot: bool,
}

/// Runs `cargo xtask graph`.
pub fn run(args: GraphArgs) -> anyhow::Result<()> {
    let file = args.network.display().to_string();
    let text = std::fs::read_to_string(&args.network).with_context(|| file.clone())?;
    let net = Network::from_toml_str(&text).with_context(|| file.clone())?;
    let oriented = OrientedGraph::new(&net);
    let reduced = ReducedGraph::from_oriented(&net, &oriented);
    let out = if args.json {
        to_json(&net, &oriented, &reduced)
    } else if args.dot {
        to_dot(&net, &reduced)
    } else {
        to_text(&net, &oriented, &reduced)
    };
    std::io::stdout().lock().write_all(out.as_bytes()).context("writing to stdout")?;
    Ok(())
}

fn pair(&(i, j): &(NodeId, NodeId)) -> [u32; 2] {
    [i.0, j.0]
}

/// The JSON object of `docs/formats.md` §3, keys in the contract's order, one key per line.
pub fn to_json(net: &Network, oriented: &OrientedGraph, reduced: &ReducedGraph) -> String {
    let ids = |list: &[NodeId]| list.iter().map(|id| id.0).collect::<Vec<_>>();
    let nodes: Vec<String> = net
        .nodes()
        .iter()
        .map(|node| {
            format!(
                "{{\"id\": {}, \"kind\": {}, \"name\": {}, \"distance_m\": {}, \
                 \"supply_inlets\": {}, \"return_inlets\": {}}}",
                node.id.0,
                json!(node.kind.as_str()),
                json!(node.name),
                json!(reduced.distance_m(node.id)),
                json!(ids(oriented.supply_inlets(node.id))),
                json!(ids(oriented.return_inlets(node.id))),
            )
        })
        .collect();
    let edges: Vec<_> = oriented.edges().iter().map(|e| [e.from.0, e.to.0]).collect();
    let fields = [
        ("name", json!(net.name())),
        ("nodes", serde_json::Value::Null),
        ("edges", json!(edges)),
        ("significant", json!(ids(reduced.significant()))),
        ("reduced_edges", json!(reduced.edges().iter().map(pair).collect::<Vec<_>>())),
        ("delayed_edges", json!(reduced.delayed_edges().iter().map(pair).collect::<Vec<_>>())),
        ("order", json!(ids(reduced.order()))),
    ];
    let mut s = String::from("{");
    for (k, (key, value)) in fields.iter().enumerate() {
        let sep = if k == 0 { "" } else { ",\n " };
        let value = if *key == "nodes" {
            format!("[\n  {}]", nodes.join(",\n  "))
        } else {
            value.to_string()
        };
        let _ = write!(s, "{sep}{}: {value}", json!(key));
    }
    s.push_str("}\n");
    s
}

fn list(ids: &[NodeId]) -> String {
    let items: Vec<String> = ids.iter().map(|id| id.to_string()).collect();
    format!("{{{}}}", items.join(", "))
}

fn pairs(edges: &[(NodeId, NodeId)]) -> String {
    if edges.is_empty() {
        return "none".to_string();
    }
    edges.iter().map(|(i, j)| format!("({i},{j})")).collect::<Vec<_>>().join(" ")
}

fn distance(reduced: &ReducedGraph, id: NodeId) -> String {
    reduced.distance_m(id).map_or("unreachable".to_string(), |d| format!("{d:.1} m"))
}

/// The default text summary of `graph`.
pub fn to_text(net: &Network, oriented: &OrientedGraph, reduced: &ReducedGraph) -> String {
    let n_loads = net.load_ids().len();
    let n_bidirectional = net.pipes().iter().filter(|p| p.bidirectional).count();
    let mut s = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(
        s,
        "network {:?}: {} nodes (1 station, {n_loads} loads, {} junctions), {} pipes \
         ({n_bidirectional} bidirectional)",
        net.name(),
        net.nodes().len(),
        net.nodes().len() - n_loads - 1,
        net.pipes().len(),
    );
    let _ = writeln!(s, "\nnodes (distance = shortest supply path from the station):");
    for node in net.nodes() {
        let what = match &node.kind {
            NodeKind::Load(spec) => match spec.substation {
                Substation::ReturnControl { setpoint_c } => {
                    format!("load      {:.1} kW, T_c* {setpoint_c:.1} C", spec.design_power_kw)
                }
                Substation::FixedDeltaT { delta_t_k } => {
                    format!("load      {:.1} kW, fixed dT {delta_t_k:.1} K", spec.design_power_kw)
                }
                Substation::HeatExchanger { secondary_supply_c, secondary_return_c, .. } => {
                    format!(
                        "load      {:.1} kW, heat exchanger to {secondary_supply_c:.1}/{secondary_return_c:.1} C",
                        spec.design_power_kw
                    )
                }
            },
            kind => kind.as_str().to_string(),
        };
        let name = node.name.as_deref().map(|n| format!("  {n:?}")).unwrap_or_default();
        let _ = writeln!(
            s,
            "  {:>4}  {what:<32}  distance {:>10}{name}",
            node.id,
            distance(reduced, node.id)
        );
    }
    let _ = writeln!(s, "\npipes (supply direction; the return pipe runs the other way):");
    for (pipe_idx, pipe) in net.pipes().iter().enumerate() {
        let arrow = if pipe.bidirectional { "<->" } else { "->" };
        let _ = writeln!(
            s,
            "  {pipe_idx:>4}  {} {arrow} {}  {:.1} m, d {:.3} m, roughness {:e} m, U {} W/(m2 K)",
            pipe.from, pipe.to, pipe.length_m, pipe.diameter_m, pipe.roughness_m, pipe.u_w_m2k
        );
    }
    let edges: Vec<_> = oriented.edges().iter().map(|e| (e.from, e.to)).collect();
    let _ = writeln!(s, "\nsupply edges E: {}", pairs(&edges));
    let _ = writeln!(s, "\ninlet sets (I_s(i) = {{j | (j,i) in E}}, I_r(i) = {{j | (i,j) in E}}):");
    for node in net.nodes() {
        let _ = writeln!(
            s,
            "  {:>4}  I_s = {:<12}  I_r = {}",
            node.id,
            list(oriented.supply_inlets(node.id)),
            list(oriented.return_inlets(node.id))
        );
    }
    let _ = writeln!(s, "\nsignificant nodes: {}", list(reduced.significant()));
    let _ = writeln!(s, "reduced edges: {}", pairs(reduced.edges()));
    let _ = writeln!(s, "delayed edges: {}", pairs(reduced.delayed_edges()));
    let order: Vec<String> = reduced.order().iter().map(|id| id.to_string()).collect();
    let _ = writeln!(s, "evaluation order: {}", order.join(" "));
    s
}

/// A DOT string literal.
fn quote(text: &str) -> String {
    let mut s = String::from("\"");
    for c in text.chars() {
        match c {
            '"' => s.push_str("\\\""),
            '\\' => s.push_str("\\\\"),
            '\n' => s.push_str("\\n"),
            c => s.push(c),
        }
    }
    s.push('"');
    s
}

fn node_style(net: &Network, id: NodeId) -> &'static str {
    match net.node(id).map(|node| &node.kind) {
        Some(NodeKind::Station) => "shape=box, style=filled, fillcolor=\"#f4a582\"",
        Some(NodeKind::Load(_)) => "shape=ellipse, style=filled, fillcolor=\"#92c5de\"",
        _ => "shape=circle, width=0.3, fixedsize=true",
    }
}

/// The Graphviz digraph of `graph --dot`.
pub fn to_dot(net: &Network, reduced: &ReducedGraph) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "digraph {} {{", quote(net.name()));
    let _ =
        writeln!(s, "  label={};", quote(&format!("{}: network and reduced graph", net.name())));
    let _ = writeln!(s, "  subgraph cluster_network {{\n    label=\"network (supply direction)\";");
    for node in net.nodes() {
        let mut label = node.id.to_string();
        if let Some(spec) = node.load_spec() {
            let _ = write!(label, "\n{:.0} kW", spec.design_power_kw);
        }
        let _ = writeln!(
            s,
            "    n{} [label={}, {}];",
            node.id,
            quote(&label),
            node_style(net, node.id)
        );
    }
    for pipe in net.pipes() {
        let dir = if pipe.bidirectional { ", dir=both" } else { "" };
        let label = quote(&format!("{:.1} m", pipe.length_m));
        let _ = writeln!(s, "    n{} -> n{} [label={label}{dir}];", pipe.from, pipe.to);
    }
    let _ = writeln!(s, "  }}\n  subgraph cluster_reduced {{\n    label=\"reduced graph\";");
    for &id in reduced.significant() {
        let label = match reduced.distance_m(id) {
            Some(d) => format!("{id}\n{d:.0} m"),
            None => id.to_string(),
        };
        let _ = writeln!(s, "    r{id} [label={}, {}];", quote(&label), node_style(net, id));
    }
    for &(i, j) in reduced.edges() {
        let style =
            if reduced.is_delayed(i, j) { " [style=dashed, label=\"delayed\"]" } else { "" };
        let _ = writeln!(s, "    r{i} -> r{j}{style};");
    }
    let _ = writeln!(s, "  }}\n}}");
    s
}
