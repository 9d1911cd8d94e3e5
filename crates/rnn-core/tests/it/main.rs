//! Integration tests of `rnn-core`: PyTorch golden values, learning known systems, bad input.

mod golden;
mod learn;
