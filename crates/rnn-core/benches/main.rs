//! Benches (placeholder while building).
fn main() {}
