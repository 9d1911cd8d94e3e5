//! Conversions at the boundary: numpy arrays to slices (borrowed when C-contiguous), result
//! vectors to numpy arrays (moved), library errors to [`DhsError`], and the progress hook
//! that calls Python and stops the computation on Ctrl-C.

use std::borrow::Cow;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};

use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    dhs_pirnn,
    DhsError,
    PyValueError,
    "Invalid input to a dhs_pirnn function: the message the command line prints."
);

/// A 1-D float64 array.
pub(crate) type Arr1<'py> = Bound<'py, PyArray1<f64>>;
/// A 2-D float64 array.
pub(crate) type Arr2<'py> = Bound<'py, PyArray2<f64>>;

/// The error and its causes joined by `": "`, as the command line prints them.
pub(crate) fn message(err: &dyn std::error::Error) -> String {
    let mut parts = vec![err.to_string()];
    let mut source = err.source();
    while let Some(s) = source {
        parts.push(s.to_string());
        source = s.source();
    }
    parts.join(": ")
}

/// A library error as a [`DhsError`].
pub(crate) fn dhs_err(err: impl std::error::Error) -> PyErr {
    DhsError::new_err(message(&err))
}

/// A shape error.
pub(crate) fn shape_err(what: &str, expected: String, got: String) -> PyErr {
    DhsError::new_err(format!("{what}: expected shape {expected}, got {got}"))
}

/// The values of a 1-D float64 array: borrowed when contiguous, else copied.
pub(crate) fn vec1<'a>(a: &'a PyReadonlyArray1<'_, f64>) -> Cow<'a, [f64]> {
    match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

/// A 1-D float64 array of length `n` (`None`: any length).
pub(crate) fn vec1_len<'a>(
    what: &str,
    a: &'a PyReadonlyArray1<'_, f64>,
    n: Option<usize>,
) -> PyResult<Cow<'a, [f64]>> {
    let len = a.as_array().len();
    if let Some(n) = n
        && len != n
    {
        return Err(shape_err(what, format!("({n},)"), format!("({len},)")));
    }
    Ok(vec1(a))
}

/// The row-major values of a 2-D float64 array with `cols` columns (`None`: any) and `rows`
/// rows (`None`: any): borrowed when C-contiguous, else copied in C order. Returns the rows.
pub(crate) fn mat2<'a>(
    what: &str,
    a: &'a PyReadonlyArray2<'_, f64>,
    rows: Option<usize>,
    cols: Option<usize>,
) -> PyResult<(usize, Cow<'a, [f64]>)> {
    let view = a.as_array();
    let (r, c) = view.dim();
    if rows.is_some_and(|n| n != r) || cols.is_some_and(|n| n != c) {
        let want = |v: Option<usize>| v.map_or("any".to_string(), |n| n.to_string());
        return Err(shape_err(
            what,
            format!("({}, {})", want(rows), want(cols)),
            format!("({r}, {c})"),
        ));
    }
    // `as_slice` also accepts Fortran order (memory order, not C order): C order only.
    let values = match a.as_slice() {
        Ok(s) if a.is_c_contiguous() => Cow::Borrowed(s),
        _ => Cow::Owned(view.iter().copied().collect()),
    };
    Ok((r, values))
}

/// A vector as a 1-D array (moved, no copy).
pub(crate) fn array1(py: Python<'_>, v: Vec<f64>) -> Bound<'_, PyArray1<f64>> {
    PyArray1::from_vec(py, v)
}

/// Row-major values as a `rows × cols` array (moved, no copy).
pub(crate) fn array2(
    py: Python<'_>,
    values: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let arr = Array2::from_shape_vec((rows, cols), values)
        .map_err(|e| PyRuntimeError::new_err(format!("result array: {e}")))?;
    Ok(PyArray2::from_owned_array(py, arr))
}

/// The payload of the unwind that stops a computation from its progress hook.
struct Stop;

/// The progress hook of one call: calls `callback` (if any) with the hook's arguments and
/// checks for Ctrl-C, from inside the library's computation.
pub(crate) struct Progress {
    callback: Option<Py<PyAny>>,
    error: Option<PyErr>,
}

impl Progress {
    pub(crate) fn new(callback: Option<Py<PyAny>>) -> Progress {
        Progress { callback, error: None }
    }

    /// Called by the library's hook: runs the signal handlers and the callback; an exception
    /// (KeyboardInterrupt, or one raised by the callback) stops the computation.
    pub(crate) fn tick<A>(&mut self, args: A)
    where
        A: for<'py> pyo3::call::PyCallArgs<'py>,
    {
        let res = Python::attach(|py| -> PyResult<()> {
            py.check_signals()?;
            if let Some(cb) = &self.callback {
                cb.call1(py, args)?;
            }
            Ok(())
        });
        if let Err(e) = res {
            self.error = Some(e);
            // No panic message: the unwind carries the stop, caught by `run`.
            resume_unwind(Box::new(Stop));
        }
    }
}

/// Runs `f` with the interpreter lock released. An exception raised in `progress`'s hook
/// stops `f` (its state is dropped) and is returned; a library panic is re-raised.
pub(crate) fn run<T: Send>(
    py: Python<'_>,
    progress: &mut Progress,
    f: impl FnOnce(&mut Progress) -> T + Send,
) -> PyResult<T> {
    let out = py.detach(|| catch_unwind(AssertUnwindSafe(|| f(progress))));
    match out {
        Ok(v) => Ok(v),
        Err(payload) if payload.is::<Stop>() => Err(progress
            .error
            .take()
            .unwrap_or_else(|| PyRuntimeError::new_err("the computation was stopped"))),
        Err(payload) => resume_unwind(payload),
    }
}
