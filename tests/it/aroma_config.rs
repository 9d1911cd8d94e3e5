//! The committed AROMA description parses and matches the AROMA benchmark's description (the paper's Section 2.2 and the notes in
//! `configs/aroma.toml`).

use dhs_graph::Network;

/// Supply pipe length of AROMA: 500 + 3 × 282.8 + 500 + 282.8 ... = 3631.2 m (the paper's
/// 7262.4 m counts supply and return).
#[test]
fn aroma_config_matches_the_paper() {
    let text = include_str!("../../configs/aroma.toml");
    let net = Network::from_toml_str(text).expect("configs/aroma.toml is valid");
    let total: f64 = net.pipes().iter().map(|p| p.length_m).sum();
    assert!((2.0 * total - 7262.4).abs() < 1e-9, "total length {}", 2.0 * total);
    assert_eq!(net.load_ids().len(), 5);
    let bidirectional: Vec<_> =
        net.pipes().iter().filter(|p| p.bidirectional).map(|p| (p.from.0, p.to.0)).collect();
    assert_eq!(bidirectional, vec![(7, 8)]);
}
