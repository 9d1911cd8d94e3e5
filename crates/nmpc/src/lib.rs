//! `nmpc`: the economic nonlinear model predictive controller of the paper (`sec:MPC`, `eq:mpc`).
//!
//! It will hold (issue "nmpc"): a multiple-shooting SQP over any `rnn_core::SequenceModel`,
//! with input blocking, soft output bounds through slacks, hard input and rate bounds,
//! condensing to the blocked inputs and QPs solved by clarabel. It never depends on the
//! simulator: closed loops are assembled in `xtask` and the top-level `tests/`.
