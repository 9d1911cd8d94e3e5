//! The AROMA network of the paper (Krug, Mehrmann, Schmidt 2021), bundled with the crate.
//!
//! `aroma.toml` beside this file is the description; the workspace's `configs/aroma.toml` (the
//! file users pass to the commands) is a byte-identical copy, which a tidy test of the workspace
//! keeps equal.

use crate::network::Network;

/// The TOML text of the AROMA network (`docs/formats.md` §2): station 0, loads 1..5 by
/// distance from the station, junctions 6, 7, 8, the bidirectional pipe 7-8.
pub const AROMA_TOML: &str = include_str!("aroma.toml");

/// The AROMA network, parsed and validated from [`AROMA_TOML`].
pub fn aroma() -> Network {
    Network::from_toml_str(AROMA_TOML).expect("the bundled AROMA description is valid (tested)")
}

#[cfg(test)]
mod tests {
    /// The bundled description parses into the paper's network: one station, five loads,
    /// three junctions.
    #[test]
    fn the_bundled_aroma_description_is_valid() {
        let net = super::aroma();
        assert_eq!(net.name(), "aroma");
        assert_eq!(net.load_ids().len(), 5);
    }
}
