//! `pi-rnn`: the physics-informed recurrent network of the paper (`sec:pbrnn`, `eq:rnni`).
//!
//! It will hold (issue "pi-rnn"): `PiRnn`, one sub-network per load and one for the return
//! network, wired from the reduced graph of `dhs-graph` and evaluated in its order; the
//! standard stacked-GRU baseline; training on the identification data set; FIT (`eq:fit`)
//! and R² (`eq:r2`) evaluation. Both models implement `rnn_core::SequenceModel`.
