//! Validation: one test per error of `docs/formats.md` §2, each asserting the variant and that the
//! message names the entry.

use crate::{Fluid, GraphError, Ground, Network, Node, NodeId, Pipe};

/// A valid base: station 0 -> junction 2 -> load 1. `extra_*` are spliced into the text.
fn text(extra_top: &str, extra_node1: &str, extra_pipe0: &str, extra: &str) -> String {
    format!(
        r#"name = "t"
{extra_top}
[[node]]
id = 0
kind = "station"

[[node]]
id = 1
kind = "load"
design_power_kw = 100.0
return_setpoint_c = 45.0
{extra_node1}

[[node]]
id = 2
kind = "junction"

[[pipe]]
from = 0
to = 2
length_m = 100.0
diameter_m = 0.1
{extra_pipe0}

[[pipe]]
from = 2
to = 1
length_m = 50.0
diameter_m = 0.08
{extra}
"#
    )
}

/// Parses, expects an error, checks it with `matches` and checks the message contains every
/// fragment of `names`.
#[track_caller]
fn check(text: &str, matches: impl Fn(&GraphError) -> bool, names: &[&str]) {
    let err = Network::from_toml_str(text).expect_err("the text is invalid");
    assert!(matches(&err), "unexpected variant: {err:?}");
    let msg = err.to_string();
    assert!(!msg.contains('\n'), "message is not one line: {msg}");
    for name in names {
        assert!(msg.contains(name), "message `{msg}` does not name `{name}`");
    }
}

#[test]
fn the_base_text_is_valid() {
    let net = Network::from_toml_str(&text("", "", "", "")).unwrap();
    assert_eq!(net.load_ids(), vec![NodeId(1)]);
}

// The unknown field `colour` is on line 12 of the text (after `return_setpoint_c`).
#[test]
fn unknown_field_on_a_node() {
    check(
        &text("", "colour = \"red\"", "", ""),
        |e| matches!(e, GraphError::Toml { .. }),
        &["line 12", "colour"],
    );
}

#[test]
fn unknown_field_on_a_pipe_and_at_top_level() {
    check(
        &text("", "", "diametre_m = 0.1", ""),
        |e| matches!(e, GraphError::Toml { .. }),
        &["line 23", "diametre_m"],
    );
    check(&text("version = 2", "", "", ""), |e| matches!(e, GraphError::Toml { .. }), &["version"]);
}

#[test]
fn value_of_the_wrong_type() {
    check(
        &text("", "", "", "bidirectional = \"yes\""),
        |e| matches!(e, GraphError::Toml { .. }),
        &["line 30", "boolean"],
    );
}

#[test]
fn unknown_node_id() {
    let extra = "[[pipe]]\nfrom = 1\nto = 9\nlength_m = 10.0\ndiameter_m = 0.1";
    check(
        &text("", "", "", extra),
        |e| *e == GraphError::UnknownNode { pipe: 2, field: "to", id: NodeId(9) },
        &["pipe 2", "`to`", "9"],
    );
}

#[test]
fn duplicate_node_id() {
    let extra = "[[node]]\nid = 2\nkind = \"junction\"";
    check(
        &text("", "", "", extra),
        |e| *e == GraphError::DuplicateNodeId { id: NodeId(2) },
        &["node 2", "duplicate"],
    );
}

#[test]
fn missing_station() {
    let text = text("", "", "", "").replace("kind = \"station\"", "kind = \"junction\"");
    check(&text, |e| *e == GraphError::NoStation, &["station"]);
}

#[test]
fn second_station() {
    let text = text("", "", "", "").replacen("kind = \"junction\"", "kind = \"station\"", 1);
    check(
        &text,
        |e| *e == GraphError::MultipleStations { first: NodeId(0), second: NodeId(2) },
        &["node 2", "node 0"],
    );
}

#[test]
fn non_positive_length() {
    let text = text("", "", "", "").replace("length_m = 50.0", "length_m = 0.0");
    check(
        &text,
        |e| matches!(e, GraphError::InvalidValue { field: "length_m", .. }),
        &["pipe 1 (2 -> 1)", "length_m"],
    );
}

#[test]
fn non_positive_diameter() {
    let text = text("", "", "", "").replace("diameter_m = 0.1", "diameter_m = -0.1");
    check(
        &text,
        |e| matches!(e, GraphError::InvalidValue { field: "diameter_m", value, .. } if *value == -0.1),
        &["pipe 0 (0 -> 2)", "diameter_m", "-0.1"],
    );
}

// TOML has `nan` and `inf` literals; neither is a length or a power.
#[test]
fn nan_and_infinite_values() {
    let text_nan = text("", "", "", "").replace("length_m = 50.0", "length_m = nan");
    check(
        &text_nan,
        |e| matches!(e, GraphError::InvalidValue { field: "length_m", value, .. } if value.is_nan()),
        &["pipe 1", "length_m", "NaN"],
    );
    let text_inf = text("", "", "", "").replace("design_power_kw = 100.0", "design_power_kw = inf");
    check(
        &text_inf,
        |e| matches!(e, GraphError::InvalidValue { field: "design_power_kw", .. }),
        &["node 1", "design_power_kw"],
    );
}

#[test]
fn negative_roughness_and_bad_fluid() {
    check(
        &text("", "", "roughness_m = -1e-4", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "roughness_m", .. }),
        &["pipe 0", "roughness_m"],
    );
    check(
        &text("[fluid]\ndensity_kg_m3 = 0.0", "", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "density_kg_m3", .. }),
        &["[fluid]", "density_kg_m3"],
    );
}

#[test]
fn non_positive_valve_limit() {
    check(
        &text("", "max_flow_kg_s = 0.0", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "max_flow_kg_s", .. }),
        &["node 1", "max_flow_kg_s"],
    );
}

// Reversing the last pipe (1 -> 2) leaves load 1 without a supply path from the station.
#[test]
fn unreachable_load() {
    let text = text("", "", "", "").replace("from = 2\nto = 1", "from = 1\nto = 2");
    check(&text, |e| *e == GraphError::UnreachableLoad { id: NodeId(1) }, &["node 1"]);
}

// A bidirectional pipe counts in both directions, so the same reversed pipe is fine then.
#[test]
fn bidirectional_pipe_makes_the_load_reachable() {
    let text =
        text("", "", "", "bidirectional = true").replace("from = 2\nto = 1", "from = 1\nto = 2");
    assert!(Network::from_toml_str(&text).is_ok());
}

#[test]
fn load_missing_design_power() {
    let text = text("", "", "", "").replace("design_power_kw = 100.0\n", "");
    check(
        &text,
        |e| *e == GraphError::MissingField { id: NodeId(1), field: "design_power_kw" },
        &["node 1", "design_power_kw"],
    );
}

#[test]
fn load_missing_return_setpoint() {
    let text = text("", "", "", "").replace("return_setpoint_c = 45.0\n", "");
    check(
        &text,
        |e| *e == GraphError::MissingField { id: NodeId(1), field: "return_setpoint_c" },
        &["node 1", "return_setpoint_c"],
    );
}

#[test]
fn load_field_on_a_junction() {
    let extra = "[[node]]\nid = 3\nkind = \"junction\"\ndesign_power_kw = 5.0";
    check(
        &text("", "", "", extra),
        |e| {
            *e == GraphError::FieldNotAllowed {
                id: NodeId(3),
                kind: "junction",
                field: "design_power_kw",
            }
        },
        &["node 3", "design_power_kw", "junction"],
    );
}

#[test]
fn load_field_on_the_station() {
    let text = text("", "", "", "")
        .replace("kind = \"station\"", "kind = \"station\"\nmax_flow_kg_s = 1.0");
    check(
        &text,
        |e| {
            *e == GraphError::FieldNotAllowed {
                id: NodeId(0),
                kind: "station",
                field: "max_flow_kg_s",
            }
        },
        &["node 0", "max_flow_kg_s", "station"],
    );
}

#[test]
fn unknown_kind() {
    let text = text("", "", "", "").replace("kind = \"junction\"", "kind = \"valve\"");
    check(
        &text,
        |e| *e == GraphError::UnknownKind { id: NodeId(2), kind: "valve".into() },
        &["node 2", "valve"],
    );
}

#[test]
fn self_loop() {
    let extra = "[[pipe]]\nfrom = 2\nto = 2\nlength_m = 10.0\ndiameter_m = 0.1";
    check(
        &text("", "", "", extra),
        |e| *e == GraphError::SelfLoop { pipe: 2, node: NodeId(2) },
        &["pipe 2", "2 -> 2"],
    );
}

// The same validation runs for networks built in code.
#[test]
fn networks_built_in_code_are_validated() {
    let err = Network::new(
        "code",
        Fluid::default(),
        Ground::default(),
        vec![Node::station(0), Node::load(1, f64::NAN, 45.0)],
        vec![Pipe::new(0, 1, 10.0, 0.1)],
    )
    .unwrap_err();
    assert!(matches!(err, GraphError::InvalidValue { field: "design_power_kw", .. }));
    assert!(err.to_string().contains("node 1"));
}

/// Node positions: a `lon`/`lat` or `x_m`/`y_m` pair is kept; half a pair, both pairs or an
/// angle out of range is an error naming the node and field.
#[test]
fn node_positions() {
    let net = Network::from_toml_str(&text("", "lon = 12.39\nlat = 51.35", "", "")).unwrap();
    assert_eq!(
        net.node(NodeId(1)).unwrap().position,
        Some(crate::Position::LonLat { lon: 12.39, lat: 51.35 })
    );
    let net = Network::from_toml_str(&text("", "x_m = 300.0\ny_m = -5.5", "", "")).unwrap();
    assert_eq!(
        net.node(NodeId(1)).unwrap().position,
        Some(crate::Position::Planar { x_m: 300.0, y_m: -5.5 })
    );
    check(
        &text("", "lon = 12.39", "", ""),
        |e| *e == GraphError::MissingField { id: NodeId(1), field: "lat" },
        &["node 1", "lat"],
    );
    check(
        &text("", "lon = 12.0\nlat = 51.0\nx_m = 1.0\ny_m = 2.0", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "x_m", .. }),
        &["node 1", "not both"],
    );
    check(
        &text("", "lon = 12.0\nlat = 91.0", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "lat", .. }),
        &["node 1", "lat"],
    );
}

#[test]
fn substation_types_and_their_fields() {
    use crate::Substation;
    let fixed = text("", "substation = \"fixed_delta_t\"\ndelta_t_k = 30.0", "", "");
    // `return_setpoint_c` belongs to the return controller only.
    check(
        &fixed,
        |e| matches!(e, GraphError::SubstationField { field: "return_setpoint_c", .. }),
        &["node 1", "return_setpoint_c", "fixed_delta_t"],
    );
    let fixed = fixed.replace("return_setpoint_c = 45.0\n", "");
    let net = Network::from_toml_str(&fixed).unwrap();
    let spec = net.loads().next().unwrap().1;
    assert_eq!(spec.substation, Substation::FixedDeltaT { delta_t_k: 30.0 });
    assert_eq!(spec.return_setpoint_c(), None);
    check(
        &fixed.replace("delta_t_k = 30.0", "delta_t_k = 0.0"),
        |e| matches!(e, GraphError::InvalidValue { field: "delta_t_k", .. }),
        &["node 1", "delta_t_k"],
    );
    check(
        &fixed.replace("delta_t_k = 30.0\n", ""),
        |e| matches!(e, GraphError::MissingField { field: "delta_t_k", .. }),
        &["node 1", "delta_t_k"],
    );
    let hx = text(
        "",
        "substation = \"heat_exchanger\"\nsecondary_supply_c = 60.0\nsecondary_return_c = 40.0",
        "",
        "",
    )
    .replace("return_setpoint_c = 45.0\n", "");
    let net = Network::from_toml_str(&hx).unwrap();
    assert_eq!(
        net.loads().next().unwrap().1.substation,
        Substation::HeatExchanger {
            secondary_supply_c: 60.0,
            secondary_return_c: 40.0,
            ua_kw_k: None
        }
    );
    check(
        &hx.replace("secondary_return_c = 40.0", "secondary_return_c = 65.0"),
        |e| matches!(e, GraphError::InvalidValue { field: "secondary_return_c", .. }),
        &["node 1", "secondary_return_c", "below secondary_supply_c"],
    );
    check(
        &format!("{hx}\n")
            .replace("secondary_return_c = 40.0", "secondary_return_c = 40.0\nua_kw_k = -1.0"),
        |e| matches!(e, GraphError::InvalidValue { field: "ua_kw_k", .. }),
        &["node 1", "ua_kw_k"],
    );
    check(
        &text("", "substation = \"radiator\"", "", ""),
        |e| matches!(e, GraphError::UnknownSubstation { .. }),
        &["node 1", "radiator", "heat_exchanger"],
    );
    check(
        &text("", "delta_t_k = 30.0", "", ""),
        |e| matches!(e, GraphError::SubstationField { field: "delta_t_k", .. }),
        &["node 1", "delta_t_k", "return_control"],
    );
    check(
        &text("", "", "", "")
            .replace("kind = \"junction\"", "kind = \"junction\"\nsubstation = \"fixed_delta_t\""),
        |e| matches!(e, GraphError::FieldNotAllowed { field: "substation", .. }),
        &["node 2", "substation"],
    );
}

#[test]
fn minimum_flow_of_a_load() {
    let net = Network::from_toml_str(&text("", "max_flow_kg_s = 1.0\nmin_flow_kg_s = 0.1", "", ""))
        .unwrap();
    assert_eq!(net.loads().next().unwrap().1.min_flow_kg_s, Some(0.1));
    check(
        &text("", "max_flow_kg_s = 1.0\nmin_flow_kg_s = 1.5", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "min_flow_kg_s", .. }),
        &["node 1", "min_flow_kg_s", "max_flow_kg_s"],
    );
    check(
        &text("", "min_flow_kg_s = -0.1", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "min_flow_kg_s", .. }),
        &["node 1", "min_flow_kg_s"],
    );
}

/// The insulation form of the heat transfer coefficient gives the importer's EN 253 value
/// for an EN 253 pipe, and excludes `u_w_m2k`; a thicker insulation loses less.
#[test]
fn pipe_wall_and_insulation_fields() {
    use crate::PipeWall;
    use crate::catalogue::DN_SERIES;
    let dn100 = DN_SERIES.iter().find(|s| s.dn == 100).unwrap();
    let d = dn100.inner_m();
    let thickness = (dn100.casing_mm - dn100.outer_mm) / 2.0 * 1e-3;
    let pipe0 = format!(
        "wall_thickness_m = {}\ninsulation_thickness_m = {thickness}",
        dn100.wall_mm * 1e-3
    );
    let t = text("[pipe_wall]", "", &pipe0, "")
        .replace("diameter_m = 0.1\n", &format!("diameter_m = {d}\n"));
    let net = Network::from_toml_str(&t).unwrap();
    let pipe = &net.pipes()[0];
    assert!(
        (pipe.u_w_m2k - dn100.u_w_m2k()).abs() < 1e-12,
        "{} vs {}",
        pipe.u_w_m2k,
        dn100.u_w_m2k()
    );
    assert_eq!(net.pipe_wall(), Some(&PipeWall::default()));
    assert!(Network::from_toml_str(&text("", "", "", "")).unwrap().pipe_wall().is_none());
    // Without a given wall thickness the EN 253 wall of the nearest size is taken.
    let mut bare = Pipe::new(0, 1, 10.0, d);
    assert!((bare.wall_thickness_or_default_m() - 3.6e-3).abs() < 1e-15);
    bare.wall_thickness_m = Some(5e-3);
    assert!(bare.insulated_u_w_m2k(0.08, 0.027) < bare.insulated_u_w_m2k(0.04, 0.027));
    check(
        &text("", "", "u_w_m2k = 0.4\ninsulation_thickness_m = 0.04", ""),
        |e| matches!(e, GraphError::ConflictingFields { .. }),
        &["pipe 0", "u_w_m2k", "insulation_thickness_m"],
    );
    check(
        &text("", "", "insulation_conductivity_w_mk = 0.03", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "insulation_conductivity_w_mk", .. }),
        &["pipe 0", "insulation_thickness_m"],
    );
    check(
        &text("[pipe_wall]\nfilm_coefficient_w_m2k = 0.2", "", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "u_w_m2k", .. }),
        &["pipe 0", "film_coefficient_w_m2k"],
    );
    check(
        &text("[pipe_wall]\ndensity = 7000.0", "", "", ""),
        |e| matches!(e, GraphError::Toml { .. }),
        &["density"],
    );
}

/// Values outside the physical ranges of `docs/formats.md` §2 (`crate::limits`): each is an
/// `InvalidValue` naming the entry, the field and the range; the bounds themselves are valid.
#[test]
fn values_outside_the_physical_ranges() {
    let base = text("", "", "", "");
    for (old, new, entry, field, range) in [
        ("length_m = 50.0", "length_m = 1e300", "pipe 1", "length_m", "(0, 100000] m"),
        ("length_m = 50.0", "length_m = 1e12", "pipe 1", "length_m", "(0, 100000] m"),
        ("diameter_m = 0.1", "diameter_m = 1e300", "pipe 0", "diameter_m", "[0.005, 2] m"),
        ("diameter_m = 0.1", "diameter_m = 1e-300", "pipe 0", "diameter_m", "[0.005, 2] m"),
        (
            "return_setpoint_c = 45.0",
            "return_setpoint_c = -300.0",
            "node 1",
            "return_setpoint_c",
            "[0, 200]",
        ),
        (
            "return_setpoint_c = 45.0",
            "return_setpoint_c = 250.0",
            "node 1",
            "return_setpoint_c",
            "[0, 200]",
        ),
        (
            "design_power_kw = 100.0",
            "design_power_kw = 1e300",
            "node 1",
            "design_power_kw",
            "(0, 1e6] kW",
        ),
        (
            "name = \"t\"",
            "name = \"t\"\n[ground]\ntemperature_c = 1e308",
            "[ground]",
            "temperature_c",
            "[-50, 60]",
        ),
        ("diameter_m = 0.1", "diameter_m = 0.1\nu_w_m2k = 1e9", "pipe 0", "u_w_m2k", "[0, 100]"),
        (
            "diameter_m = 0.1",
            "diameter_m = 0.1\nroughness_m = 0.5",
            "pipe 0",
            "roughness_m",
            "[0, 0.01] m",
        ),
    ] {
        assert!(base.contains(old), "{old}");
        let text = base.replacen(old, new, 1);
        let err = Network::from_toml_str(&text).expect_err(new);
        let msg = err.to_string();
        assert!(matches!(err, GraphError::InvalidValue { .. }), "{msg}");
        for part in [entry, field, range] {
            assert!(msg.contains(part), "`{msg}` does not name `{part}`");
        }
    }
    for (old, new) in [
        ("length_m = 50.0", "length_m = 100000.0"),
        ("diameter_m = 0.08", "diameter_m = 2.0"),
        ("return_setpoint_c = 45.0", "return_setpoint_c = 0.0"),
        ("name = \"t\"", "name = \"t\"\n[ground]\ntemperature_c = -50.0"),
    ] {
        Network::from_toml_str(&base.replacen(old, new, 1)).expect(new);
    }
}

/// A load's design power is at most what its widest pipe carries,
/// ρ (π d² / 4) · 10 m/s · c_w · 200 K: for d = 0.08 m and the default fluid,
/// 983 · 5.0265e-3 · 10 · 4186 · 200 W = 41.37 MW.
#[test]
fn design_power_is_bounded_by_the_pipe_capacity() {
    let net = Network::from_toml_str(&text("", "", "", "")).unwrap();
    let cap = net.demand_limits_kw()[0];
    let expected = 983.0 * std::f64::consts::PI * 0.08 * 0.08 / 4.0 * 10.0 * 4186.0 * 200.0 / 1e3;
    assert!((cap - expected).abs() < 1e-9 * expected, "{cap} vs {expected}");
    assert!((cap - 41_370.0).abs() < 10.0, "{cap}");
    let over = text("", "", "", "").replace("design_power_kw = 100.0", "design_power_kw = 5e4");
    check(
        &over,
        |e| matches!(e, GraphError::InvalidValue { field: "design_power_kw", .. }),
        &["node 1", "widest pipe"],
    );
}

#[test]
fn building_class_of_loads() {
    use crate::LoadBuilding;
    let net = Network::from_toml_str(&text("", "", "", "")).unwrap();
    let spec = net.loads().next().unwrap().1;
    assert_eq!(spec.building, None);
    assert_eq!(spec.building(), LoadBuilding::DEFAULT);
    assert_eq!(LoadBuilding::DEFAULT.profile, "MFH");
    let efh = text("", "building_class = \"EFH\"\nbuilding_age_class = 4", "", "");
    let spec = *Network::from_toml_str(&efh).unwrap().loads().next().unwrap().1;
    assert_eq!(spec.building(), LoadBuilding { profile: "EFH", age_class: Some(4) });
    let ghd = text("", "building_class = \"GHD\"", "", "");
    let spec = *Network::from_toml_str(&ghd).unwrap().loads().next().unwrap().1;
    assert_eq!(spec.building, Some(LoadBuilding { profile: "GHD", age_class: None }));
    check(
        &text("", "building_class = \"mfh\"", "", ""),
        |e| matches!(e, GraphError::UnknownBuildingClass { .. }),
        &["node 1", "building_class", "mfh"],
    );
    check(
        &text("", "building_class = \"MFH\"\nbuilding_age_class = 12", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "building_age_class", .. }),
        &["node 1", "building_age_class"],
    );
    check(
        &text("", "building_class = \"GHD\"\nbuilding_age_class = 2", "", ""),
        |e| matches!(e, GraphError::InvalidValue { field: "building_age_class", .. }),
        &["node 1", "building_age_class", "EFH and MFH"],
    );
    check(
        &text("", "building_age_class = 2", "", ""),
        |e| matches!(e, GraphError::MissingField { field: "building_class", .. }),
        &["node 1", "building_class"],
    );
    let on_station = text("", "", "", "").replacen(
        "kind = \"station\"",
        "kind = \"station\"\nbuilding_class = \"MFH\"",
        1,
    );
    check(
        &on_station,
        |e| matches!(e, GraphError::FieldNotAllowed { field: "building_class", .. }),
        &["node 0", "building_class"],
    );
}
