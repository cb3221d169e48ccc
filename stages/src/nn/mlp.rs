//! Dense layers stacked into a multi-layer perceptron, with an allocation-free forward and
//! backward pass through a [`Scratch`] allocated once per training run.
//!
//! Shapes: a batch is a row-major `(n, features)` matrix. Layer `l` maps `(n, in_l)` to
//! `(n, out_l)` as `z = x w^T + b`; hidden layers apply the activation, the last layer
//! gives raw outputs (logits or Q-values).

use ndarray::linalg::general_mat_mul;
use ndarray::{Array1, Array2, ArrayView2, ArrayViewMut2, Axis, Slice, Zip};
use rand::Rng;

use super::count;
use crate::data::Activation;
use crate::error::{Error, Result};

/// sqrt(2 / pi), the GELU tanh-approximation constant.
const GELU_C: f64 = 0.797_884_560_802_865_4;
/// Cubic coefficient of the GELU tanh approximation.
const GELU_K: f64 = 0.044_715;

/// tanh-approximated GELU; the same formula as the exported policy's forward pass
/// (`data::policy`), so a trained network and its plain-data export agree.
pub fn gelu(x: f64) -> f64 {
    0.5 * x * (1.0 + (GELU_C * (x + GELU_K * x * x * x)).tanh())
}

/// Derivative of [`gelu`].
pub fn gelu_grad(x: f64) -> f64 {
    let t = (GELU_C * (x + GELU_K * x * x * x)).tanh();
    0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * GELU_C * (1.0 + 3.0 * GELU_K * x * x)
}

fn act(a: Activation, x: f64) -> f64 {
    match a {
        Activation::Relu => x.max(0.0),
        Activation::Gelu => gelu(x),
    }
}

fn act_grad(a: Activation, x: f64) -> f64 {
    match a {
        Activation::Relu => {
            if x > 0.0 {
                1.0
            } else {
                0.0
            }
        }
        Activation::Gelu => gelu_grad(x),
    }
}

/// One dense layer: `w` is `(out, in)`, `b` is `(out,)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    /// Weights, `(out, in)`.
    pub w: Array2<f64>,
    /// Biases, `(out,)`.
    pub b: Array1<f64>,
}

impl Dense {
    /// A zero layer of the given shape (for gradients and optimiser moments).
    pub fn zeros(inp: usize, out: usize) -> Dense {
        Dense {
            w: Array2::zeros((out, inp)),
            b: Array1::zeros(out),
        }
    }

    /// Uniform initialisation with variance `gain / in` (He for `gain = 2`, LeCun-like
    /// for `gain = 1`), zero biases; weights drawn row by row from `rng`.
    pub fn init(inp: usize, out: usize, gain: f64, rng: &mut impl Rng) -> Dense {
        let limit = (3.0 * gain / inp as f64).sqrt();
        let mut d = Dense::zeros(inp, out);
        for w in d.w.iter_mut() {
            *w = (2.0 * rng.random::<f64>() - 1.0) * limit;
        }
        d
    }

    /// Input width.
    pub fn inp(&self) -> usize {
        self.w.ncols()
    }

    /// Output width.
    pub fn out(&self) -> usize {
        self.w.nrows()
    }
}

/// A stack of [`Dense`] layers with one activation between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// Layers from input to output.
    pub layers: Vec<Dense>,
    /// Activation after every layer but the last.
    pub activation: Activation,
}

impl Mlp {
    /// A randomly initialised network `inp -> hidden[0] -> ... -> out`. Hidden layers get
    /// He-uniform weights (variance 2/in), the output layer variance 1/in scaled down by 10
    /// so initial outputs are near zero (a near-uniform initial softmax).
    pub fn new(
        inp: usize,
        hidden: &[usize],
        out: usize,
        activation: Activation,
        rng: &mut impl Rng,
    ) -> Mlp {
        let mut widths = vec![inp];
        widths.extend_from_slice(hidden);
        widths.push(out);
        let last = widths.len() - 2;
        let layers = (0..=last)
            .map(|l| {
                let gain = if l == last { 0.01 } else { 2.0 };
                Dense::init(widths[l], widths[l + 1], gain, rng)
            })
            .collect();
        Mlp { layers, activation }
    }

    /// A network of the same shape with every parameter zero.
    pub fn zeros_like(&self) -> Mlp {
        Mlp {
            layers: self
                .layers
                .iter()
                .map(|d| Dense::zeros(d.inp(), d.out()))
                .collect(),
            activation: self.activation,
        }
    }

    /// Input width.
    pub fn inp(&self) -> usize {
        self.layers.first().map_or(0, Dense::inp)
    }

    /// Output width.
    pub fn out(&self) -> usize {
        self.layers.last().map_or(0, Dense::out)
    }

    /// Overwrites every parameter with `other`'s (same shape), without allocating: the
    /// hard target-network update.
    pub fn assign(&mut self, other: &Mlp) {
        debug_assert_eq!(self.layers.len(), other.layers.len());
        for (a, b) in self.layers.iter_mut().zip(&other.layers) {
            a.w.assign(&b.w);
            a.b.assign(&b.b);
        }
    }

    /// Forward pass of the first `n` rows of `sc.x` (`(n, inp)`); the outputs land in
    /// `sc.output(n)` (`(n, out)`).
    pub fn forward(&self, sc: &mut Scratch, n: usize) {
        debug_assert!(n <= sc.max_batch());
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            let input = if l == 0 {
                sc.x.slice_axis(Axis(0), Slice::from(..n))
            } else {
                sc.h[l - 1].slice_axis(Axis(0), Slice::from(..n))
            };
            let mut z = sc.z[l].slice_axis_mut(Axis(0), Slice::from(..n));
            general_mat_mul(1.0, &input, &layer.w.t(), 0.0, &mut z);
            let (i, o) = (layer.inp(), layer.out());
            let acts = if l < last { n * o } else { 0 };
            // z = x w^T + b, then the activation: reads x, w, b; writes z (and h).
            count::add(
                2 * n * i * o + n * o + acts,
                8 * (n * i + i * o + o + n * o + acts),
            );
            for mut row in z.rows_mut() {
                row += &layer.b;
            }
            if l < last {
                let a = self.activation;
                Zip::from(sc.h[l].slice_axis_mut(Axis(0), Slice::from(..n)))
                    .and(sc.z[l].slice_axis(Axis(0), Slice::from(..n)))
                    .for_each(|h, &z| *h = act(a, z));
            }
        }
    }

    /// Backward pass after [`Mlp::forward`] on the same `n` rows: reads the loss gradient
    /// with respect to the outputs from `sc.output_grad_mut(n)` (`(n, out)`, written by the
    /// caller) and overwrites `sc.grads` with the parameter gradients.
    pub fn backward(&self, sc: &mut Scratch, n: usize) {
        debug_assert!(n <= sc.max_batch());
        for l in (0..self.layers.len()).rev() {
            {
                let dz = sc.dz[l].slice_axis(Axis(0), Slice::from(..n));
                let input = if l == 0 {
                    sc.x.slice_axis(Axis(0), Slice::from(..n))
                } else {
                    sc.h[l - 1].slice_axis(Axis(0), Slice::from(..n))
                };
                let g = &mut sc.grads.layers[l];
                let (i, o) = (g.w.ncols(), g.w.nrows());
                let dprev = if l > 0 { n * i } else { 0 };
                // g_w = dz^T x, g_b = sum dz; then dprev = (dz w) * act'(z_prev): reads dz,
                // x, w and z_prev; writes g_w, g_b and dprev.
                count::add(
                    2 * n * i * o + n * o + 2 * dprev * o + dprev,
                    8 * (n * o + n * i + 2 * i * o + o + 2 * dprev),
                );
                general_mat_mul(1.0, &dz.t(), &input, 0.0, &mut g.w);
                g.b.fill(0.0);
                for row in dz.rows() {
                    g.b += &row;
                }
            }
            if l > 0 {
                let (lo, hi) = sc.dz.split_at_mut(l);
                let mut dprev = lo[l - 1].slice_axis_mut(Axis(0), Slice::from(..n));
                let dz = hi[0].slice_axis(Axis(0), Slice::from(..n));
                general_mat_mul(1.0, &dz, &self.layers[l].w, 0.0, &mut dprev);
                let a = self.activation;
                Zip::from(&mut dprev)
                    .and(sc.z[l - 1].slice_axis(Axis(0), Slice::from(..n)))
                    .for_each(|d, &z| *d *= act_grad(a, z));
            }
        }
    }

    /// Outputs for every row of `x` (`(n, inp)` -> `(n, out)`), allocating its own
    /// scratch: for tabulation and tests, not for training loops.
    pub fn predict(&self, x: ArrayView2<f64>) -> Result<Array2<f64>> {
        if x.ncols() != self.inp() {
            return Err(Error::ShapeMismatch {
                what: "network input",
                expected: format!("(n, {})", self.inp()),
                got: format!("({}, {})", x.nrows(), x.ncols()),
            });
        }
        let n = x.nrows();
        let mut sc = Scratch::new(self, n.max(1));
        sc.input_mut(n).assign(&x);
        self.forward(&mut sc, n);
        Ok(sc.output(n).to_owned())
    }
}

/// Every working array of one network's training run, sized for the largest batch and
/// allocated once; batches shorter than `max_batch` use the leading rows.
#[derive(Debug, Clone)]
pub struct Scratch {
    /// Inputs, `(max_batch, inp)`.
    x: Array2<f64>,
    /// Pre-activations of each layer, `(max_batch, out_l)`; the last is the output.
    z: Vec<Array2<f64>>,
    /// Activations of each hidden layer, `(max_batch, out_l)`.
    h: Vec<Array2<f64>>,
    /// Loss gradients with respect to each layer's pre-activations, `(max_batch, out_l)`.
    dz: Vec<Array2<f64>>,
    /// Parameter gradients of the last backward pass, shaped like the network.
    pub grads: Mlp,
}

impl Scratch {
    /// Buffers for `net` and batches of up to `max_batch` rows.
    pub fn new(net: &Mlp, max_batch: usize) -> Scratch {
        let outs: Vec<usize> = net.layers.iter().map(Dense::out).collect();
        let hidden = &outs[..outs.len().saturating_sub(1)];
        Scratch {
            x: Array2::zeros((max_batch, net.inp())),
            z: outs
                .iter()
                .map(|&o| Array2::zeros((max_batch, o)))
                .collect(),
            h: hidden
                .iter()
                .map(|&o| Array2::zeros((max_batch, o)))
                .collect(),
            dz: outs
                .iter()
                .map(|&o| Array2::zeros((max_batch, o)))
                .collect(),
            grads: net.zeros_like(),
        }
    }

    /// Largest batch the buffers hold.
    pub fn max_batch(&self) -> usize {
        self.x.nrows()
    }

    /// The first `n` input rows, `(n, inp)`, to fill before [`Mlp::forward`].
    pub fn input_mut(&mut self, n: usize) -> ArrayViewMut2<'_, f64> {
        self.x.slice_axis_mut(Axis(0), Slice::from(..n))
    }

    /// The outputs of the last forward pass, `(n, out)`.
    pub fn output(&self, n: usize) -> ArrayView2<'_, f64> {
        let last = self.z.len() - 1;
        self.z[last].slice_axis(Axis(0), Slice::from(..n))
    }

    /// The loss gradient with respect to the outputs, `(n, out)`, to fill before
    /// [`Mlp::backward`].
    pub fn output_grad_mut(&mut self, n: usize) -> ArrayViewMut2<'_, f64> {
        let last = self.dz.len() - 1;
        self.dz[last].slice_axis_mut(Axis(0), Slice::from(..n))
    }

    /// The loss gradient with respect to the first `n` inputs, `(n, inp)`, after
    /// [`Mlp::backward`] of `net` on them: what a network feeding this one (a VAE's
    /// encoder, through its decoder) backpropagates.
    pub fn input_grad(&self, net: &Mlp, n: usize) -> Array2<f64> {
        let dz = self.dz[0].slice_axis(Axis(0), Slice::from(..n));
        dz.dot(&net.layers[0].w)
    }

    /// Outputs and their gradient buffer at once, for losses that read one and write the
    /// other.
    pub fn output_and_grad(&mut self, n: usize) -> (ArrayView2<'_, f64>, ArrayViewMut2<'_, f64>) {
        let last = self.z.len() - 1;
        (
            self.z[last].slice_axis(Axis(0), Slice::from(..n)),
            self.dz[last].slice_axis_mut(Axis(0), Slice::from(..n)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::loss::cross_entropy;
    use ndarray::array;
    use rand::SeedableRng;
    use rand_chacha::ChaCha20Rng;

    /// Loss of `net` on `(x, t)` (mean soft-target cross-entropy), no gradient.
    fn loss(net: &Mlp, x: &Array2<f64>, t: &Array2<f64>) -> f64 {
        let n = x.nrows();
        let mut sc = Scratch::new(net, n);
        sc.input_mut(n).assign(x);
        net.forward(&mut sc, n);
        let (out, grad) = sc.output_and_grad(n);
        cross_entropy(out, t.view(), grad)
    }

    fn grad_check(activation: Activation) {
        let mut rng = ChaCha20Rng::seed_from_u64(7);
        let mut net = Mlp::new(3, &[5, 4], 3, activation, &mut rng);
        // Larger output weights than the default init so the check is not trivially zero.
        for w in net.layers[2].w.iter_mut() {
            *w *= 30.0;
        }
        let x = array![
            [0.3, -1.2, 2.0],
            [1.5, 0.2, -0.7],
            [-0.4, 0.9, 0.1],
            [2.0, 1.0, -2.0]
        ];
        let t = array![
            [0.2, 0.5, 0.3],
            [1.0, 0.0, 0.0],
            [0.0, 0.4, 0.6],
            [0.1, 0.1, 0.8]
        ];
        let n = x.nrows();
        // A short batch inside a bigger scratch exercises the `..n` slicing.
        let mut sc = Scratch::new(&net, n + 3);
        sc.input_mut(n).assign(&x);
        net.forward(&mut sc, n);
        let (out, grad) = sc.output_and_grad(n);
        cross_entropy(out, t.view(), grad);
        net.backward(&mut sc, n);
        let analytic = sc.grads.clone();
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for l in 0..net.layers.len() {
            let (rows, cols) = net.layers[l].w.dim();
            for (i, j) in (0..rows).flat_map(|i| (0..cols).map(move |j| (i, j))) {
                let orig = net.layers[l].w[[i, j]];
                net.layers[l].w[[i, j]] = orig + h;
                let up = loss(&net, &x, &t);
                net.layers[l].w[[i, j]] = orig - h;
                let down = loss(&net, &x, &t);
                net.layers[l].w[[i, j]] = orig;
                let fd = (up - down) / (2.0 * h);
                let an = analytic.layers[l].w[[i, j]];
                worst = worst.max((fd - an).abs() / (fd.abs() + an.abs()).max(1e-4));
            }
            for i in 0..net.layers[l].b.len() {
                let orig = net.layers[l].b[i];
                net.layers[l].b[i] = orig + h;
                let up = loss(&net, &x, &t);
                net.layers[l].b[i] = orig - h;
                let down = loss(&net, &x, &t);
                net.layers[l].b[i] = orig;
                let fd = (up - down) / (2.0 * h);
                let an = analytic.layers[l].b[i];
                worst = worst.max((fd - an).abs() / (fd.abs() + an.abs()).max(1e-4));
            }
        }
        assert!(
            worst < 1e-5,
            "{activation:?}: worst relative error {worst:e}"
        );
    }

    #[test]
    fn gradients_match_finite_differences_relu() {
        grad_check(Activation::Relu);
    }

    #[test]
    fn gradients_match_finite_differences_gelu() {
        grad_check(Activation::Gelu);
    }

    #[test]
    fn gelu_grad_matches_finite_difference() {
        for &x in &[-3.0, -1.0, -0.1, 0.0, 0.5, 2.0] {
            let fd = (gelu(x + 1e-6) - gelu(x - 1e-6)) / 2e-6;
            assert!((fd - gelu_grad(x)).abs() < 1e-8, "x = {x}");
        }
        assert!((gelu(1.0) - 0.841_191_990_608_276_8).abs() < 1e-12);
    }

    #[test]
    fn forward_matches_hand_computation() {
        let net = Mlp {
            layers: vec![
                Dense {
                    w: array![[1.0, -1.0], [0.5, 2.0]],
                    b: array![0.0, -1.0],
                },
                Dense {
                    w: array![[2.0, 1.0]],
                    b: array![0.5],
                },
            ],
            activation: Activation::Relu,
        };
        // x = (1, 2): z1 = (-1, 3.5) -> relu (0, 3.5) -> 2*0 + 3.5 + 0.5 = 4.
        let y = net.predict(array![[1.0, 2.0], [3.0, 0.0]].view()).unwrap();
        // x = (3, 0): z1 = (3, 0.5) -> 6 + 0.5 + 0.5 = 7.
        assert_eq!(y, array![[4.0], [7.0]]);
        assert!(net.predict(array![[1.0]].view()).is_err());
    }
}
