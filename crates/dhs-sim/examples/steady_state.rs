//! The plant's steady state of one network as one JSON object on stdout, for cross-checks
//! against other simulators (`pandapipes_check.py`, next to this file).
//!
//! ```text
//! cargo run --release -p dhs-sim --example steady_state -- NETWORK.toml T0S_C [CONFIG.toml]
//! ```
//!
//! NETWORK.toml is a network description (`docs/formats.md` §2), T0S_C the station supply
//! temperature (°C), CONFIG.toml an optional file whose `[sim]` table sets the simulator
//! parameters (§8; other tables are ignored). Every load's demand is its `design_power_kw`.
//! The state is that of [`dhs_sim::Simulator::init_steady`], the same call as
//! `cargo xtask export --steady`. Printed: the station (`t0s_c`, `t0r_c`, `q0_kg_s`,
//! `pump_head_pa`), per load (`id`, `ts_c`, `tc_c`, `qc_kg_s`), per pipe in file order
//! (`from`, `to`, `flow_kg_s` in the declared direction, `dp_pa`, `cells`, and `t_out_c`, the
//! supply temperature of the pipe's downstream cell, which in the upwind scheme is the
//! temperature leaving the pipe), the number of supply cells and whether the loop hydraulics
//! converged.

// A developer tool outside the library: it reads the network and configuration files, the
// file I/O that `clippy.toml` forbids in the library itself.
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]
#![allow(clippy::print_stdout)]

use std::error::Error;

use dhs_graph::Network;
use dhs_sim::{SimConfig, Simulator};

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 || args.len() > 3 {
        return Err("usage: steady_state NETWORK.toml T0S_C [CONFIG.toml]".into());
    }
    let net = Network::from_toml_str(&std::fs::read_to_string(&args[0])?)?;
    let t0s: f64 = args[1].parse()?;
    let cfg = match args.get(2) {
        Some(path) => {
            let table: toml::Table = toml::from_str(&std::fs::read_to_string(path)?)?;
            match table.get("sim") {
                Some(sim) => sim.clone().try_into::<SimConfig>()?,
                None => SimConfig::default(),
            }
        }
        None => SimConfig::default(),
    };
    let loads: Vec<_> = net.loads().collect();
    let demand: Vec<f64> = loads.iter().map(|(_, s)| s.design_power_kw).collect();
    let mut sim = Simulator::new(&net, cfg)?;
    let o = sim.init_steady(t0s, &demand)?.clone();
    let (supply_cells, _) = sim.cell_temperatures();

    let mut out = String::from("{");
    out += &format!(
        "\"t0s_c\": {}, \"t0r_c\": {}, \"q0_kg_s\": {}, \"pump_head_pa\": {}, ",
        o.t0s_c, o.t0r_c, o.q0_kg_s, o.pump_head_pa
    );
    let load_items: Vec<String> = loads
        .iter()
        .enumerate()
        .map(|(i, (id, _))| {
            format!(
                "{{\"id\": {}, \"ts_c\": {}, \"tc_c\": {}, \"qc_kg_s\": {}}}",
                id.0, o.ts_c[i], o.tc_c[i], o.qc_kg_s[i]
            )
        })
        .collect();
    out += &format!("\"loads\": [{}], ", load_items.join(", "));
    // Cells are stored pipe by pipe in file order, each from its `from` end to its `to` end,
    // max(1, round(L / dx)) per pipe (`Simulator::cell_temperatures`).
    let mut offset = 0;
    let mut pipe_items = Vec::new();
    for (k, p) in net.pipes().iter().enumerate() {
        let n = ((p.length_m / cfg.cell_length_m).round() as usize).max(1);
        let q = o.pipe_flow_kg_s[k];
        let t_out = if q >= 0.0 { supply_cells[offset + n - 1] } else { supply_cells[offset] };
        pipe_items.push(format!(
            "{{\"from\": {}, \"to\": {}, \"flow_kg_s\": {}, \"dp_pa\": {}, \"cells\": {}, \"t_out_c\": {}}}",
            p.from.0, p.to.0, q, o.pipe_dp_pa[k], n, t_out
        ));
        offset += n;
    }
    if 2 * offset != sim.n_cells() {
        return Err(format!("cell count {offset} differs from the simulator's").into());
    }
    out += &format!("\"pipes\": [{}], ", pipe_items.join(", "));
    out += &format!(
        "\"supply_cells\": {}, \"hydraulics_converged\": {}}}",
        offset, o.hydraulic_status.converged
    );
    println!("{out}");
    Ok(())
}
