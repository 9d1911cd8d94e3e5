//! The one integration binary of the top-level `tests/` crate.

mod aroma_config;
mod pi_rnn_train;
