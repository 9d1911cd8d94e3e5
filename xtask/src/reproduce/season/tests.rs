//! The season study's plan on a tiny study (no numerics run).
