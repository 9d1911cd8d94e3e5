//! `dhs_pirnn`: the workspace's crates as a Python package (PyO3 on the stable ABI, numpy
//! arrays in and out).
//!
//! A runner-level crate like `xtask`: thin wrappers over the library crates' public APIs and
//! no numerics of its own. The native module is `dhs_pirnn._native`; the Python package
//! `python/dhs_pirnn/` re-exports it, reads files (this crate does no file I/O either: it
//! takes texts and bytes) and turns the arrays into dicts of columns. Every wrapper
//!
//! - reads float64 arrays without copying when they are C-contiguous (any other layout is
//!   copied once in C order), and checks shapes before calling the library;
//! - moves the library's result vectors into numpy arrays without copying;
//! - releases the interpreter lock while the library computes, and turns library errors into
//!   [`DhsError`] (a `ValueError`) with the message the command line prints (the error and its
//!   causes joined by `": "`);
//! - with a `progress` callback, calls it from the library's progress hook and checks for
//!   Ctrl-C there: the computation stops and the call raises `KeyboardInterrupt`.
//!
//! Build with `pip install .` (maturin, `pyproject.toml` at the workspace root; it sets
//! `PYO3_BUILD_EXTENSION_MODULE`). In the workspace, `.cargo/config.toml` sets the same
//! variable, so `cargo build`, `cargo clippy` and `cargo test` never link libpython.

mod control;
mod convert;
mod model;
mod network;
mod plant;

use pyo3::prelude::*;

pub use convert::DhsError;

/// The native module `dhs_pirnn._native`.
#[pymodule]
#[pyo3(name = "_native")]
fn native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("DhsError", m.py().get_type::<DhsError>())?;
    m.add_class::<network::PyNetwork>()?;
    m.add_function(wrap_pyfunction!(plant::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(plant::generate_mprbs, m)?)?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<model::PyIdentified>()?;
    m.add_function(wrap_pyfunction!(model::identify, m)?)?;
    m.add_class::<control::PyScenario>()?;
    m.add_class::<control::PyDayProfile>()?;
    m.add_class::<control::PyNmpc>()?;
    m.add_function(wrap_pyfunction!(control::run_day, m)?)?;
    Ok(())
}
