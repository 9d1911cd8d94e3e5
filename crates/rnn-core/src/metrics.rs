//! Identification metrics of the paper: FIT (`eq:fit`) and R² (`eq:r2`), both in percent.

use crate::error::{RnnError, shape_err};

fn check(y: &[f64], yhat: &[f64], n_y: usize) -> Result<usize, RnnError> {
    if n_y == 0 || !y.len().is_multiple_of(n_y) || y.is_empty() {
        return Err(shape_err("metric", format!("a non-empty multiple of n_y = {n_y}"), y.len()));
    }
    if yhat.len() != y.len() {
        return Err(shape_err("metric prediction", y.len(), yhat.len()));
    }
    Ok(y.len() / n_y)
}

fn column_means(y: &[f64], n_y: usize, t: usize) -> Vec<f64> {
    let mut mean = vec![0.0; n_y];
    for row in y.chunks_exact(n_y) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m /= t as f64);
    mean
}

/// FIT of all outputs stacked (`eq:fit`):
/// `100 (1 - ‖y - ŷ‖₂ / ‖y - 1 ⊗ ȳ‖₂)` with ȳ the per-output mean over the samples.
/// `y`, `yhat`: row-major `T × n_y`. A constant `y` (zero denominator) gives `-inf`/NaN.
pub fn fit(y: &[f64], yhat: &[f64], n_y: usize) -> Result<f64, RnnError> {
    let t = check(y, yhat, n_y)?;
    let mean = column_means(y, n_y, t);
    let (mut num, mut den) = (0.0, 0.0);
    for (row, prow) in y.chunks_exact(n_y).zip(yhat.chunks_exact(n_y)) {
        for j in 0..n_y {
            num += (row[j] - prow[j]).powi(2);
            den += (row[j] - mean[j]).powi(2);
        }
    }
    Ok(100.0 * (1.0 - num.sqrt() / den.sqrt()))
}

/// R² of each output (`eq:r2`): `100 (1 - Σ (y_j - ŷ_j)² / Σ (y_j - ȳ_j)²)`.
pub fn r2(y: &[f64], yhat: &[f64], n_y: usize) -> Result<Vec<f64>, RnnError> {
    let t = check(y, yhat, n_y)?;
    let mean = column_means(y, n_y, t);
    let (mut num, mut den) = (vec![0.0; n_y], vec![0.0; n_y]);
    for (row, prow) in y.chunks_exact(n_y).zip(yhat.chunks_exact(n_y)) {
        for j in 0..n_y {
            num[j] += (row[j] - prow[j]).powi(2);
            den[j] += (row[j] - mean[j]).powi(2);
        }
    }
    Ok(num.iter().zip(&den).map(|(n, d)| 100.0 * (1.0 - n / d)).collect())
}
