//! Training over distinct network inputs.
//!
//! In a tabular domain a batch holds many rows with the same observation, hence the same
//! network input. For a loss `L = sum_r l_r(f(x_r))` the parameter gradient is
//! `sum_r J(x_r)^T g_r` with `g_r = dl_r/df`, and rows with equal inputs share the
//! Jacobian `J`, so it equals `sum_u J(x_u)^T (sum_{r: x_r = x_u} g_r)` over the distinct
//! inputs `x_u`. One forward and one backward pass over the distinct inputs then gives
//! the per-row loss gradient exactly, up to floating-point summation order:
//!
//! 1. [`DistinctBatch::group`] the batch rows, [`DistinctBatch::gather_inputs`] the
//!    distinct inputs into the scratch and run [`super::Mlp::forward`] on them;
//! 2. [`DistinctBatch::expand`] the `(u, out)` outputs back to the `(m, out)` batch rows
//!    and let the loss write its per-row gradient;
//! 3. [`DistinctBatch::reduce`] that gradient onto the distinct rows (summed in batch row
//!    order) and run [`super::Mlp::backward`] on them.
//!
//! Rows are equal when their inputs are bit-for-bit equal ([`InputIds`]), so the grouping
//! needs no knowledge of the domain and continuous inputs simply stay distinct. Ids and
//! slots are numbered in order of first appearance: the result depends on nothing but the
//! data and the batch order.

use std::collections::HashMap;

use ndarray::{Array2, ArrayView2, ArrayViewMut2, Axis};

/// The distinct rows of an input matrix: each row's id (dense, numbered in order of first
/// appearance) and the first row holding each id.
#[derive(Debug, Clone)]
pub struct InputIds {
    /// Id of each row.
    id: Vec<u32>,
    /// First row of each id.
    first: Vec<usize>,
}

impl InputIds {
    /// Groups the rows of `x (n, d)` by their bit patterns.
    pub fn new(x: ArrayView2<f64>) -> InputIds {
        let mut map: HashMap<Vec<u64>, u32> = HashMap::new();
        let mut id = Vec::with_capacity(x.nrows());
        let mut first = Vec::new();
        for (r, row) in x.rows().into_iter().enumerate() {
            // -0.0 and 0.0 give the same network outputs; fold them so they group.
            let bits: Vec<u64> = row
                .iter()
                .map(|v| if *v == 0.0 { 0 } else { v.to_bits() })
                .collect();
            let next = first.len() as u32;
            let k = *map.entry(bits).or_insert(next);
            if k == next {
                first.push(r);
            }
            id.push(k);
        }
        InputIds { id, first }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.id.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Number of distinct rows.
    pub fn n_distinct(&self) -> usize {
        self.first.len()
    }

    /// Id of row `r`.
    pub fn id(&self, r: usize) -> usize {
        self.id[r] as usize
    }

    /// The distinct rows of `x (n, d)` (the matrix these ids describe), row `k` holding
    /// the input of id `k`: `(n_distinct, d)`.
    pub fn distinct_rows(&self, x: ArrayView2<f64>) -> Array2<f64> {
        debug_assert_eq!(x.nrows(), self.id.len());
        x.select(Axis(0), &self.first)
    }
}

/// The grouping of one batch of rows by distinct input, with its buffers allocated once.
#[derive(Debug, Clone)]
pub struct DistinctBatch {
    /// Distinct slot of each batch row.
    slot: Vec<usize>,
    /// Source row of each slot (the first batch row with that input).
    reps: Vec<usize>,
    /// Slot + 1 of each input id in the current batch, 0 when absent.
    seen: Vec<usize>,
}

impl DistinctBatch {
    /// Buffers for batches of rows of the matrix `ids` describes.
    pub fn new(ids: &InputIds) -> DistinctBatch {
        DistinctBatch {
            slot: Vec::new(),
            reps: Vec::new(),
            seen: vec![0; ids.n_distinct()],
        }
    }

    /// Groups the batch `rows` (indices into the matrix `ids` describes); returns the
    /// number of distinct inputs `u`.
    pub fn group(&mut self, ids: &InputIds, rows: impl IntoIterator<Item = usize>) -> usize {
        for &r in &self.reps {
            self.seen[ids.id(r)] = 0;
        }
        self.slot.clear();
        self.reps.clear();
        for r in rows {
            let k = ids.id(r);
            if self.seen[k] == 0 {
                self.reps.push(r);
                self.seen[k] = self.reps.len();
            }
            self.slot.push(self.seen[k] - 1);
        }
        self.reps.len()
    }

    /// Rows of the batch.
    pub fn rows(&self) -> usize {
        self.slot.len()
    }

    /// Distinct inputs of the batch.
    pub fn n_distinct(&self) -> usize {
        self.reps.len()
    }

    /// Copies the distinct input rows of `x (n, d)` into the first `u` rows of
    /// `dst (>= u, d)`.
    pub fn gather_inputs(&self, x: ArrayView2<f64>, mut dst: ArrayViewMut2<f64>) {
        debug_assert_eq!(x.ncols(), dst.ncols());
        for (k, &r) in self.reps.iter().enumerate() {
            dst.row_mut(k).assign(&x.row(r));
        }
    }

    /// Batch row `r` of `dst (>= m, k)` becomes row `slot(r)` of `out (u, k)`.
    pub fn expand(&self, out: ArrayView2<f64>, mut dst: ArrayViewMut2<f64>) {
        debug_assert_eq!(out.ncols(), dst.ncols());
        for (r, &s) in self.slot.iter().enumerate() {
            dst.row_mut(r).assign(&out.row(s));
        }
    }

    /// Sums the per-row gradients `g (>= m, k)` onto their slots, in batch row order:
    /// the first `u` rows of `dst (>= u, k)` are overwritten.
    pub fn reduce(&self, g: ArrayView2<f64>, mut dst: ArrayViewMut2<f64>) {
        debug_assert_eq!(g.ncols(), dst.ncols());
        for k in 0..self.reps.len() {
            dst.row_mut(k).fill(0.0);
        }
        for (r, &s) in self.slot.iter().enumerate() {
            let mut d = dst.row_mut(s);
            d += &g.row(r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Activation;
    use crate::nn::{Mlp, Scratch, cross_entropy};
    use ndarray::{Array2, Axis, Slice};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha20Rng;

    #[test]
    fn ids_and_slots_follow_first_appearance() {
        let x = ndarray::array![[1.0, 0.0], [2.0, 1.0], [1.0, -0.0], [3.0, 3.0], [2.0, 1.0]];
        let ids = InputIds::new(x.view());
        assert_eq!(ids.n_distinct(), 3);
        // Row k of the distinct rows is the input of id k.
        assert_eq!(
            ids.distinct_rows(x.view()),
            ndarray::array![[1.0, 0.0], [2.0, 1.0], [3.0, 3.0]]
        );
        assert_eq!(
            (0..5).map(|r| ids.id(r)).collect::<Vec<_>>(),
            [0, 1, 0, 2, 1]
        );
        let mut db = DistinctBatch::new(&ids);
        assert_eq!(db.group(&ids, [4, 3, 1, 0]), 3);
        assert_eq!(db.slot, [0, 1, 0, 2]);
        assert_eq!(db.reps, [4, 3, 0]);
        // A second batch starts from a clean slate.
        assert_eq!(db.group(&ids, [2, 0]), 1);
        assert_eq!((db.rows(), db.n_distinct()), (2, 1));
    }

    /// Parameter gradients of the mean cross-entropy on rows `rows` of `(x, t)`, computed
    /// row by row (the reference) and over distinct inputs.
    fn both_gradients(net: &Mlp, x: &Array2<f64>, t: &Array2<f64>, rows: &[usize]) -> (Mlp, Mlp) {
        let m = rows.len();
        let na = t.ncols();
        let mut sc = Scratch::new(net, m);
        crate::nn::gather_rows(x.view(), rows, sc.input_mut(m));
        let mut tb = Array2::zeros((m, na));
        crate::nn::gather_rows(t.view(), rows, tb.view_mut());
        net.forward(&mut sc, m);
        let (out, grad) = sc.output_and_grad(m);
        let l_rows = cross_entropy(out, tb.view(), grad);
        net.backward(&mut sc, m);
        let per_row = sc.grads.clone();

        let ids = InputIds::new(x.view());
        let mut db = DistinctBatch::new(&ids);
        let u = db.group(&ids, rows.iter().copied());
        assert!(u < m, "the test data should repeat inputs");
        let mut sc = Scratch::new(net, m);
        db.gather_inputs(x.view(), sc.input_mut(u));
        net.forward(&mut sc, u);
        let mut logits = Array2::zeros((m, na));
        let mut g = Array2::zeros((m, na));
        db.expand(sc.output(u), logits.view_mut());
        let l_distinct = cross_entropy(logits.view(), tb.view(), g.view_mut());
        assert_eq!(l_rows, l_distinct);
        db.reduce(g.view(), sc.output_grad_mut(u));
        net.backward(&mut sc, u);
        (per_row, sc.grads.clone())
    }

    #[test]
    fn distinct_gradient_equals_the_per_row_gradient() {
        let mut rng = ChaCha20Rng::seed_from_u64(11);
        for activation in [Activation::Relu, Activation::Gelu] {
            for trial in 0..5 {
                // 300 rows over 12 distinct random inputs, random soft targets.
                let d = 6;
                let na = 8;
                let pool = Array2::from_shape_fn((12, d), |_| rng.random::<f64>() * 4.0 - 2.0);
                let pick: Vec<usize> = (0..300).map(|_| rng.random_range(0..12)).collect();
                let x = Array2::from_shape_fn((300, d), |(r, j)| pool[[pick[r], j]]);
                let mut t = Array2::from_shape_fn((300, na), |_| rng.random::<f64>());
                for mut row in t.rows_mut() {
                    let s = row.sum();
                    row /= s;
                }
                let mut net = Mlp::new(d, &[32, 16], na, activation, &mut rng);
                for w in net.layers[2].w.iter_mut() {
                    *w *= 30.0;
                }
                let mut rows: Vec<usize> = (0..300).collect();
                crate::nn::shuffle(&mut rows, &mut rng);
                let rows = &rows[..64 + 40 * trial];
                let (a, b) = both_gradients(&net, &x, &t, rows);
                let scale = a
                    .layers
                    .iter()
                    .flat_map(|l| l.w.iter().chain(l.b.iter()))
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(scale > 1e-3);
                let diff = crate::testutil::max_parameter_gap(&a, &b);
                assert!(diff < 1e-12, "{activation:?} trial {trial}: {diff:e}");
            }
        }
    }

    #[test]
    fn reduce_sums_in_row_order_and_expand_copies() {
        let x = ndarray::array![[0.0], [1.0], [0.0]];
        let ids = InputIds::new(x.view());
        let mut db = DistinctBatch::new(&ids);
        db.group(&ids, [0, 1, 2]);
        let out = ndarray::array![[5.0, 6.0], [7.0, 8.0]];
        let mut e = Array2::zeros((4, 2));
        db.expand(out.view(), e.slice_axis_mut(Axis(0), Slice::from(..3)));
        assert_eq!(
            e,
            ndarray::array![[5.0, 6.0], [7.0, 8.0], [5.0, 6.0], [0.0, 0.0]]
        );
        let mut dst = Array2::from_elem((3, 2), 9.0);
        db.reduce(e.view(), dst.view_mut());
        assert_eq!(dst, ndarray::array![[10.0, 12.0], [7.0, 8.0], [9.0, 9.0]]);
    }
}
