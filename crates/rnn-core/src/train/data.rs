//! The data the trainer reads: a sequence with its valid rows ([`SeqData`]) and the inputs of a
//! mini-batch of windows ([`WindowInputs`]).

use crate::error::{RnnError, shape_err};

/// The inputs of a mini-batch of windows, time-major: `data[(k * batch + b) * n_u + j]` is
/// input j of batch item b at step k.
#[derive(Debug, Clone, Copy)]
pub struct WindowInputs<'a> {
    data: &'a [f64],
    batch: usize,
    steps: usize,
    n_u: usize,
}

impl<'a> WindowInputs<'a> {
    /// Wraps `data` of length `steps * batch * n_u`.
    pub fn new(
        data: &'a [f64],
        batch: usize,
        steps: usize,
        n_u: usize,
    ) -> Result<WindowInputs<'a>, RnnError> {
        if data.len() != steps * batch * n_u || batch == 0 || steps == 0 {
            return Err(shape_err(
                "WindowInputs",
                format!("{steps} x {batch} x {n_u} values, non-empty"),
                data.len(),
            ));
        }
        Ok(WindowInputs { data, batch, steps, n_u })
    }

    /// Batch size B.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Number of steps T.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Inputs per step.
    pub fn n_u(&self) -> usize {
        self.n_u
    }

    /// The `[B, n_u]` row-major inputs of step `k`.
    pub fn step(&self, k: usize) -> &'a [f64] {
        let len = self.batch * self.n_u;
        &self.data[k * len..(k + 1) * len]
    }

    /// Error unless the window has `n_u` inputs.
    pub fn check(&self, n_u: usize) -> Result<(), RnnError> {
        if self.n_u != n_u {
            return Err(shape_err("forward_window inputs", n_u, self.n_u));
        }
        Ok(())
    }
}

/// A sequence of input and output samples, row-major (`u: T × n_u`, `y: T × n_y`), checked
/// for shape and finiteness; optionally with a mask of the valid samples
/// ([`SeqData::with_valid`]), for data with gaps.
#[derive(Debug, Clone, Copy)]
pub struct SeqData<'a> {
    u: &'a [f64],
    y: &'a [f64],
    pub(super) n_u: usize,
    pub(super) n_y: usize,
    /// `valid[k]`: sample k may enter a window or a metric (`None`: every sample).
    pub(super) valid: Option<&'a [bool]>,
}

impl<'a> SeqData<'a> {
    /// Checks lengths (`u.len() = T n_u`, `y.len() = T n_y`) and that every value is finite;
    /// `what` names the data set in errors.
    pub fn new(
        what: &'static str,
        u: &'a [f64],
        y: &'a [f64],
        n_u: usize,
        n_y: usize,
    ) -> Result<SeqData<'a>, RnnError> {
        samples(what, u, y, n_u, n_y)?;
        check_finite(what, u, y, n_u, n_y, |_| true)?;
        Ok(SeqData { u, y, n_u, n_y, valid: None })
    }

    /// Data with gaps: `valid[k]` is false for a sample with a missing value, whose inputs
    /// and outputs may hold anything (NaN is best: a leak would show); the valid samples are
    /// checked as by [`SeqData::new`]. The trainer draws only windows of valid samples and
    /// validates on the runs of valid samples ([`SeqData::segments`]).
    pub fn with_valid(
        what: &'static str,
        u: &'a [f64],
        y: &'a [f64],
        n_u: usize,
        n_y: usize,
        valid: &'a [bool],
    ) -> Result<SeqData<'a>, RnnError> {
        let t = samples(what, u, y, n_u, n_y)?;
        if valid.len() != t {
            return Err(shape_err(what, format!("a validity flag per sample ({t})"), valid.len()));
        }
        check_finite(what, u, y, n_u, n_y, |k| valid[k])?;
        Ok(SeqData { u, y, n_u, n_y, valid: Some(valid) })
    }

    /// The validity mask, `None` when every sample is valid.
    pub fn valid(&self) -> Option<&'a [bool]> {
        self.valid
    }

    /// Whether sample `k` is valid.
    pub fn is_valid(&self, k: usize) -> bool {
        self.valid.is_none_or(|v| v[k])
    }

    /// The maximal runs of valid samples, in order (`[0..T]` without a mask).
    pub fn segments(&self) -> Vec<std::ops::Range<usize>> {
        let t = self.len();
        let Some(valid) = self.valid else {
            return if t == 0 { Vec::new() } else { std::iter::once(0..t).collect() };
        };
        let mut out = Vec::new();
        let mut k = 0;
        while k < t {
            if !valid[k] {
                k += 1;
                continue;
            }
            let start = k;
            while k < t && valid[k] {
                k += 1;
            }
            out.push(start..k);
        }
        out
    }

    /// The starts `s` in `0..T − len` (the range the trainer draws from) whose window
    /// `s..s + len` holds valid samples only, ascending.
    pub fn window_starts(&self, len: usize) -> Vec<usize> {
        let end = self.len().saturating_sub(len);
        let Some(valid) = self.valid else {
            return (0..end).collect();
        };
        // Count of invalid samples in valid[s..s + len], slid along.
        let mut bad = valid[..len.min(valid.len())].iter().filter(|v| !**v).count();
        let mut out = Vec::new();
        for s in 0..end {
            if bad == 0 {
                out.push(s);
            }
            bad -= usize::from(!valid[s]);
            bad += usize::from(!valid[s + len]);
        }
        out
    }

    /// The samples `range` as data of their own, without a mask (a run of
    /// [`SeqData::segments`]).
    pub fn slice(&self, range: std::ops::Range<usize>) -> SeqData<'a> {
        SeqData {
            u: &self.u[range.start * self.n_u..range.end * self.n_u],
            y: &self.y[range.start * self.n_y..range.end * self.n_y],
            n_u: self.n_u,
            n_y: self.n_y,
            valid: None,
        }
    }

    /// Number of samples T.
    pub fn len(&self) -> usize {
        self.u.len() / self.n_u
    }

    /// True if there are no samples.
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// Inputs per sample n_u.
    pub fn n_u(&self) -> usize {
        self.n_u
    }

    /// Outputs per sample n_y.
    pub fn n_y(&self) -> usize {
        self.n_y
    }

    /// Inputs, row-major `T × n_u`.
    pub fn u(&self) -> &'a [f64] {
        self.u
    }

    /// Outputs, row-major `T × n_y`.
    pub fn y(&self) -> &'a [f64] {
        self.y
    }
}

/// The number of samples of the row-major `u` (`T × n_u`) and `y` (`T × n_y`), checked.
fn samples(
    what: &'static str,
    u: &[f64],
    y: &[f64],
    n_u: usize,
    n_y: usize,
) -> Result<usize, RnnError> {
    if n_u == 0 || n_y == 0 || !u.len().is_multiple_of(n_u) {
        return Err(shape_err(what, format!("a multiple of n_u = {n_u} inputs"), u.len()));
    }
    let t = u.len() / n_u;
    if y.len() != t * n_y {
        return Err(shape_err(what, format!("{t} x {n_y} outputs"), y.len()));
    }
    Ok(t)
}

/// The first non-finite value of `u`, then of `y`, among the samples `k` with `checked(k)`.
fn check_finite(
    what: &'static str,
    u: &[f64],
    y: &[f64],
    n_u: usize,
    n_y: usize,
    checked: impl Fn(usize) -> bool,
) -> Result<(), RnnError> {
    for (data, cols) in [(u, n_u), (y, n_y)] {
        if let Some(i) =
            data.iter().enumerate().position(|(i, v)| checked(i / cols) && !v.is_finite())
        {
            return Err(RnnError::NonFinite { what, row: i / cols, col: i % cols });
        }
    }
    Ok(())
}
