//! The TOML text of an imported network (`docs/formats.md` §2), every assumed value written
//! as a comment beside it.

use std::fmt::Write as _;

use super::{ImportOptions, Kind, PipeOut, RawNode};

/// The shortest decimal of `v` to 10 significant digits (removes the binary noise of a
/// rounding such as 0.053899999999999997).
pub(super) fn tidy(v: f64) -> f64 {
    format!("{v:.10e}").parse().unwrap_or(v)
}

pub(super) fn toml_str(s: &str) -> String {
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

pub(super) fn write_toml(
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
