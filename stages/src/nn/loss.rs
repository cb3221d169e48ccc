//! Softmax, log-softmax and the losses the algorithms train with. Every function works on
//! row-major `(n, classes)` views and writes into caller-owned buffers.

use ndarray::{ArrayView1, ArrayView2, ArrayViewMut1, ArrayViewMut2, Zip};

/// Softmax of one row of logits into `out` (same length), numerically stable.
pub fn softmax_row(z: ArrayView1<f64>, mut out: ArrayViewMut1<f64>) {
    let max = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mut sum = 0.0;
    Zip::from(&mut out).and(&z).for_each(|o, &v| {
        *o = (v - max).exp();
        sum += *o;
    });
    out.mapv_inplace(|o| o / sum);
}

/// Row-wise softmax: `logits (n, k)` -> `out (n, k)`.
pub fn softmax_rows(logits: ArrayView2<f64>, mut out: ArrayViewMut2<f64>) {
    debug_assert_eq!(logits.dim(), out.dim());
    for (z, o) in logits.rows().into_iter().zip(out.rows_mut()) {
        softmax_row(z, o);
    }
}

/// Row-wise log-softmax: `logits (n, k)` -> `out (n, k)`.
pub fn log_softmax_rows(logits: ArrayView2<f64>, mut out: ArrayViewMut2<f64>) {
    debug_assert_eq!(logits.dim(), out.dim());
    for (z, mut o) in logits.rows().into_iter().zip(out.rows_mut()) {
        let max = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let lse = max + z.iter().map(|v| (v - max).exp()).sum::<f64>().ln();
        Zip::from(&mut o).and(&z).for_each(|o, &v| *o = v - lse);
    }
}

/// Log-softmax of one row restricted to the actions with `mask[a]` true; masked-out
/// entries get `-inf`. At least one entry must be allowed.
pub fn masked_log_softmax_row(z: &[f64], mask: &[bool], out: &mut [f64]) {
    debug_assert!(z.len() == mask.len() && z.len() == out.len());
    let max = z
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(v, _)| *v)
        .fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = z
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(v, _)| (v - max).exp())
        .sum();
    let lse = max + sum.ln();
    for ((o, v), m) in out.iter_mut().zip(z).zip(mask) {
        *o = if *m { v - lse } else { f64::NEG_INFINITY };
    }
}

/// Mean cross-entropy `-(1/n) sum_i sum_k t_ik log softmax(z_i)_k` between soft targets
/// `target (n, k)` (rows sum to 1) and `softmax(logits (n, k))`. Writes the gradient with
/// respect to the logits, `(softmax(z_i) * sum_k t_ik - t_i) / n`, into `grad (n, k)`.
pub fn cross_entropy(
    logits: ArrayView2<f64>,
    target: ArrayView2<f64>,
    mut grad: ArrayViewMut2<f64>,
) -> f64 {
    debug_assert_eq!(logits.dim(), target.dim());
    debug_assert_eq!(logits.dim(), grad.dim());
    let n = logits.nrows() as f64;
    let mut total = 0.0;
    for ((z, t), mut g) in logits
        .rows()
        .into_iter()
        .zip(target.rows())
        .zip(grad.rows_mut())
    {
        let max = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let sum: f64 = z.iter().map(|v| (v - max).exp()).sum();
        let lse = max + sum.ln();
        let tsum: f64 = t.sum();
        Zip::from(&mut g).and(&z).and(&t).for_each(|g, &v, &tk| {
            if tk > 0.0 {
                total -= tk * (v - lse);
            }
            *g = ((v - lse).exp() * tsum - tk) / n;
        });
    }
    total / n
}

/// Mean over rows of the summed squared error `(1/n) sum_i ||pred_i - target_i||^2`, for
/// `(n, k)` views; writes the gradient `2 (pred - target) / n` into `grad (n, k)`.
pub fn mse(pred: ArrayView2<f64>, target: ArrayView2<f64>, mut grad: ArrayViewMut2<f64>) -> f64 {
    debug_assert_eq!(pred.dim(), target.dim());
    debug_assert_eq!(pred.dim(), grad.dim());
    let n = pred.nrows() as f64;
    let mut total = 0.0;
    Zip::from(&mut grad)
        .and(&pred)
        .and(&target)
        .for_each(|g, &p, &t| {
            let d = p - t;
            total += d * d;
            *g = 2.0 * d / n;
        });
    total / n
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array2, array};

    #[test]
    fn softmax_and_log_softmax_agree() {
        let z = array![[1.0, 2.0, 3.0], [1000.0, 1000.0, -1000.0]];
        let mut p = Array2::zeros((2, 3));
        let mut lp = Array2::zeros((2, 3));
        softmax_rows(z.view(), p.view_mut());
        log_softmax_rows(z.view(), lp.view_mut());
        let e = [1.0f64.exp(), 2.0f64.exp(), 3.0f64.exp()];
        let s: f64 = e.iter().sum();
        for k in 0..3 {
            assert!((p[[0, k]] - e[k] / s).abs() < 1e-15);
            assert!((lp[[0, k]].exp() - p[[0, k]]).abs() < 1e-15);
        }
        assert!((p[[1, 0]] - 0.5).abs() < 1e-15 && p[[1, 2]] == 0.0);
        let mut out = [0.0; 3];
        masked_log_softmax_row(&[1.0, 5.0, 1.0], &[true, false, true], &mut out);
        assert!((out[0] - 0.5f64.ln()).abs() < 1e-15 && out[1] == f64::NEG_INFINITY);
    }

    #[test]
    fn loss_gradients_match_finite_differences() {
        let z = array![[0.3, -1.0, 2.0], [0.0, 0.5, -0.5]];
        let t = array![[0.2, 0.3, 0.5], [0.0, 1.0, 0.0]];
        let mut g = Array2::zeros((2, 3));
        let mut scratch = Array2::zeros((2, 3));
        for which in 0..2 {
            let f = |z: &Array2<f64>, g: &mut Array2<f64>| {
                if which == 0 {
                    cross_entropy(z.view(), t.view(), g.view_mut())
                } else {
                    mse(z.view(), t.view(), g.view_mut())
                }
            };
            f(&z, &mut g);
            for i in 0..2 {
                for k in 0..3 {
                    let mut up = z.clone();
                    up[[i, k]] += 1e-6;
                    let mut down = z.clone();
                    down[[i, k]] -= 1e-6;
                    let fd = (f(&up, &mut scratch) - f(&down, &mut scratch)) / 2e-6;
                    let rel = (fd - g[[i, k]]).abs() / (fd.abs() + g[[i, k]].abs()).max(1e-4);
                    assert!(
                        rel < 1e-5,
                        "loss {which} at ({i},{k}): {fd} vs {}",
                        g[[i, k]]
                    );
                }
            }
        }
        // Cross-entropy to a one-hot target at the uniform softmax is ln 3 per row.
        let l = cross_entropy(
            Array2::zeros((1, 3)).view(),
            array![[0.0, 1.0, 0.0]].view(),
            g.slice_axis_mut(ndarray::Axis(0), ndarray::Slice::from(..1)),
        );
        assert!((l - 3.0f64.ln()).abs() < 1e-15);
    }
}
