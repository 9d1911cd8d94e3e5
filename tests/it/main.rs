//! The one integration binary of the top-level `tests/` crate.

mod aroma_config;
mod bad_inputs;
mod closed_loop;
mod demand;
mod pi_rnn_train;
mod reproduce;
mod reproduce_resume;
mod runtime_restart;
mod season_study;
