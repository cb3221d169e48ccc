//! The softmax fit every BC-style network starts from: a network trained by minibatch
//! Adam on the soft-target cross-entropy towards per-row action targets, and the safety
//! threshold that shapes those targets. `bc`, the shared `pretrain` fit and POIS use it.

use ndarray::{Array2, ArrayView1, ArrayViewMut1, Axis, Slice};
use rand_chacha::ChaCha20Rng;

use crate::data::Activation;
use crate::nn::{
    Adam, DistinctBatch, InputIds, Mlp, Scratch, Transitions, cross_entropy, gather_rows, shuffle,
};

/// Activation of every network this crate trains (the paper's PyTorch MLPs use ReLU).
pub(crate) const ACTIVATION: Activation = Activation::Relu;

/// Whether action probability `p` survives the safety threshold.
pub(crate) fn allowed(p: f64, safety: f64) -> bool {
    p > 0.0 && p >= safety
}

/// The behaviour row with actions below `safety` zeroed and the rest renormalised, into
/// `out` (same length). If nothing survives (cannot happen for `safety <= 1/n_actions`),
/// the unmasked row is used.
pub(crate) fn safe_behavior(b: ArrayView1<f64>, safety: f64, mut out: ArrayViewMut1<f64>) {
    let kept: f64 = b.iter().filter(|&&p| allowed(p, safety)).sum();
    if kept > 0.0 {
        for (o, &p) in out.iter_mut().zip(b) {
            *o = if allowed(p, safety) { p / kept } else { 0.0 };
        }
    } else {
        let total: f64 = b.sum();
        for (o, &p) in out.iter_mut().zip(b) {
            *o = p / total;
        }
    }
}

/// Trains a softmax network on `tr` towards soft targets `targets (n, n_actions)`:
/// `epochs` passes of minibatches of `batch` rows in an order shuffled by `rng`, Adam at
/// `lr`, mean cross-entropy. Output: logits over actions. The per-row reference that
/// [`fit_softmax_distinct`] is tested against (BC version 1, BCQ version 1).
#[cfg(test)]
pub(crate) fn fit_softmax(
    targets: &Array2<f64>,
    hidden: &[usize],
    epochs: usize,
    lr: f64,
    batch: usize,
    tr: &Transitions,
    rng: &mut ChaCha20Rng,
) -> Mlp {
    let n = tr.len();
    let na = tr.n_actions;
    debug_assert_eq!(targets.dim(), (n, na));
    let mut net = Mlp::new(tr.dim(), hidden, na, ACTIVATION, rng);
    let bs = batch.clamp(1, n);
    let mut sc = Scratch::new(&net, bs);
    let mut tb = Array2::zeros((bs, na));
    let mut adam = Adam::new(&net, lr);
    let mut idx: Vec<usize> = (0..n).collect();
    for _ in 0..epochs {
        shuffle(&mut idx, rng);
        for chunk in idx.chunks(bs) {
            let m = chunk.len();
            gather_rows(tr.x.view(), chunk, sc.input_mut(m));
            gather_rows(targets.view(), chunk, tb.view_mut());
            net.forward(&mut sc, m);
            let (out, grad) = sc.output_and_grad(m);
            cross_entropy(
                out,
                tb.slice_axis(ndarray::Axis(0), ndarray::Slice::from(..m)),
                grad,
            );
            net.backward(&mut sc, m);
            adam.step(&mut net, &sc.grads);
        }
    }
    net
}

/// [`fit_softmax`] with each minibatch's forward and backward pass run once per distinct
/// network input ([`DistinctBatch`]): the same shuffles, minibatches, loss and Adam steps,
/// and the same gradients up to floating-point summation order.
pub(crate) fn fit_softmax_distinct(
    targets: &Array2<f64>,
    hidden: &[usize],
    epochs: usize,
    lr: f64,
    batch: usize,
    tr: &Transitions,
    rng: &mut ChaCha20Rng,
) -> Mlp {
    let n = tr.len();
    let na = tr.n_actions;
    debug_assert_eq!(targets.dim(), (n, na));
    let mut net = Mlp::new(tr.dim(), hidden, na, ACTIVATION, rng);
    let bs = batch.clamp(1, n);
    let ids = InputIds::new(tr.x.view());
    let mut db = DistinctBatch::new(&ids);
    let mut sc = Scratch::new(&net, bs.min(ids.n_distinct()));
    let mut tb = Array2::zeros((bs, na));
    let mut logits = Array2::zeros((bs, na));
    let mut grad = Array2::zeros((bs, na));
    let mut adam = Adam::new(&net, lr);
    let mut idx: Vec<usize> = (0..n).collect();
    let head = |m: usize| Slice::from(..m);
    for _ in 0..epochs {
        shuffle(&mut idx, rng);
        for chunk in idx.chunks(bs) {
            let m = chunk.len();
            let u = db.group(&ids, chunk.iter().copied());
            db.gather_inputs(tr.x.view(), sc.input_mut(u));
            gather_rows(targets.view(), chunk, tb.view_mut());
            net.forward(&mut sc, u);
            db.expand(sc.output(u), logits.view_mut());
            cross_entropy(
                logits.slice_axis(Axis(0), head(m)),
                tb.slice_axis(Axis(0), head(m)),
                grad.slice_axis_mut(Axis(0), head(m)),
            );
            db.reduce(grad.view(), sc.output_grad_mut(u));
            net.backward(&mut sc, u);
            adam.step(&mut net, &sc.grads);
        }
    }
    net
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::bc::tests::sepsis_like;
    use rand::SeedableRng;

    #[test]
    fn distinct_training_follows_the_per_row_training() {
        // Same shuffles and steps; only the summation order of each gradient differs, so
        // after 2 epochs (about 400 Adam steps) the networks agree far below any tolerance
        // a policy is compared at.
        let data = sepsis_like(200, 13, 4);
        let tr = Transitions::from_dataset(&data, "bc").unwrap();
        let mut targets = Array2::zeros((tr.len(), tr.n_actions));
        for (b, t) in tr.behavior.rows().into_iter().zip(targets.rows_mut()) {
            safe_behavior(b, 0.01, t);
        }
        let rows = fit_softmax(
            &targets,
            &[32, 32],
            2,
            1e-3,
            16,
            &tr,
            &mut ChaCha20Rng::seed_from_u64(3),
        );
        let distinct = fit_softmax_distinct(
            &targets,
            &[32, 32],
            2,
            1e-3,
            16,
            &tr,
            &mut ChaCha20Rng::seed_from_u64(3),
        );
        let worst = crate::testutil::max_parameter_gap(&rows, &distinct);
        assert!(worst < 1e-9, "{worst:e}");
    }
}
