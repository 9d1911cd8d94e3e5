//! Unit tests of the signal names: round trips, the `P_loss` / `P_<id>` distinction and the
//! column lists of `docs/formats.md` §4 and §5.

use proptest::prelude::*;

use super::*;

fn signal() -> impl Strategy<Value = Signal> {
    prop_oneof![
        Just(Signal::Time),
        Just(Signal::T0s),
        any::<u32>().prop_map(Signal::P),
        any::<u32>().prop_map(Signal::Ptot),
        Just(Signal::T0r),
        Just(Signal::Q0),
        Just(Signal::P0),
        Just(Signal::PLoss),
        any::<u32>().prop_map(Signal::Ts),
        any::<u32>().prop_map(Signal::Tc),
        any::<u32>().prop_map(Signal::Qc),
    ]
}

proptest! {
    #[test]
    fn display_then_parse_is_the_identity(s in signal()) {
        let name = s.to_string();
        prop_assert_eq!(Signal::parse(&name), Some(s));
        prop_assert_eq!(name.parse::<Signal>(), Ok(s));
    }

    #[test]
    fn parse_then_display_gives_the_name_back(name in "(P|Ptot|Ts|Tc|qc|q|T0|time)_?[0-9a-z+]{0,5}") {
        if let Some(s) = Signal::parse(&name) {
            prop_assert_eq!(s.to_string(), name);
        }
    }
}

#[test]
fn p_loss_and_p0_are_not_demands() {
    assert_eq!(Signal::parse("P_loss"), Some(Signal::PLoss));
    assert_eq!(Signal::parse("P0"), Some(Signal::P0));
    assert_eq!(Signal::demand_id("P_loss"), None);
    assert_eq!(Signal::demand_id("P0"), None);
    assert_eq!(Signal::demand_id("P_0"), Some(0));
    assert_eq!(Signal::demand_id("Ptot_3"), None);
    assert_eq!(Signal::PLoss.load_id(), None);
    assert_eq!(Signal::Qc(7).load_id(), Some(7));
}

#[test]
fn non_canonical_and_unknown_names_are_rejected() {
    for name in [
        "P_01",
        "P_+1",
        "P_-1",
        "P_",
        "P_1x",
        "Ts1",
        "ts_1",
        "Q0",
        "T0",
        "time",
        "qc_4294967296",
        "",
    ] {
        assert_eq!(Signal::parse(name), None, "{name}");
        let err = name.parse::<Signal>().unwrap_err();
        assert_eq!(err.name, name);
        assert!(err.to_string().contains("is not a signal name"));
    }
}

#[test]
fn column_lists_follow_the_contract() {
    let ids = [3, 1, 2, 1];
    assert_eq!(plant_input_columns(&ids), ["time_s", "T0s", "P_1", "P_2", "P_3"]);
    assert_eq!(
        plant_output_columns(&[2, 1]),
        [
            "time_s", "T0s", "P_1", "P_2", "T0r", "q0", "P0", "P_loss", "Ts_1", "Tc_1", "qc_1",
            "Ts_2", "Tc_2", "qc_2"
        ]
    );
    assert_eq!(model_inputs(&[5, 4]), ["T0s", "P_4", "P_5"]);
    assert_eq!(model_outputs(&[5]), ["T0r", "q0", "Ts_5", "Tc_5", "qc_5"]);
    assert_eq!(model_inputs(&[]), ["T0s"]);
}

#[test]
fn demand_ids_skip_other_power_columns() {
    let cols = ["time_s", "P_3", "P0", "P_loss", "P_1", "Ptot_2", "P_3", "Ts_9"];
    assert_eq!(demand_ids(&cols), [1, 3]);
}
