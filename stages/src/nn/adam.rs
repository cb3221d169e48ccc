//! Adam (Kingma & Ba 2015) with moments stored in place, shaped like the network.

use ndarray::Zip;

use super::count;
use super::mlp::{Dense, Mlp};

/// Adam state for one network: first and second moments with the network's shapes.
#[derive(Debug, Clone)]
pub struct Adam {
    /// First moments.
    m: Mlp,
    /// Second moments.
    v: Mlp,
    /// Steps taken.
    t: i32,
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay (0.9).
    pub beta1: f64,
    /// Second-moment decay (0.999).
    pub beta2: f64,
    /// Denominator offset (1e-8).
    pub eps: f64,
}

impl Adam {
    /// Zero moments for `net` with PyTorch's default decays.
    pub fn new(net: &Mlp, lr: f64) -> Adam {
        Adam {
            m: net.zeros_like(),
            v: net.zeros_like(),
            t: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }

    /// One descent step on `net` along `grads` (same shapes as `net`), bias-corrected.
    pub fn step(&mut self, net: &mut Mlp, grads: &Mlp) {
        let params: usize = net.layers.iter().map(|d| d.w.len() + d.b.len()).sum();
        // Per parameter: 3 flops for m, 4 for v, 7 for the update (two divisions, a square
        // root, an add, a multiply, a subtraction); reads p, g, m, v and writes p, m, v.
        count::add(14 * params, 8 * 7 * params);
        let k = self.next_coeffs();
        self.each_layer(net, grads, |p, g, m, v| {
            update_all(&mut p.w, &g.w, &mut m.w, &mut v.w, k);
            update_all(&mut p.b, &g.b, &mut m.b, &mut v.b, k);
        });
    }

    /// [`Adam::step`] element by element through `ndarray::Zip`, the form it had before
    /// issue 25: the reference its test checks bit for bit and `bench/kernels.rs` times.
    pub fn step_elementwise(&mut self, net: &mut Mlp, grads: &Mlp) {
        let k = self.next_coeffs();
        let up = |p: &mut f64, g: &f64, m: &mut f64, v: &mut f64| update(p, *g, m, v, k);
        self.each_layer(net, grads, |p, g, m, v| {
            Zip::from(&mut p.w)
                .and(&g.w)
                .and(&mut m.w)
                .and(&mut v.w)
                .for_each(up);
            Zip::from(&mut p.b)
                .and(&g.b)
                .and(&mut m.b)
                .and(&mut v.b)
                .for_each(up);
        });
    }

    /// Counts the step and returns its bias-corrected coefficients.
    fn next_coeffs(&mut self) -> Coeffs {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        Coeffs {
            b1,
            b2,
            c1: 1.0 - b1.powi(self.t),
            c2: 1.0 - b2.powi(self.t),
            lr: self.lr,
            eps: self.eps,
        }
    }

    /// `f(parameters, gradients, first moments, second moments)` of every layer.
    fn each_layer(
        &mut self,
        net: &mut Mlp,
        grads: &Mlp,
        mut f: impl FnMut(&mut Dense, &Dense, &mut Dense, &mut Dense),
    ) {
        debug_assert_eq!(net.layers.len(), grads.layers.len());
        for (((p, g), m), v) in net
            .layers
            .iter_mut()
            .zip(&grads.layers)
            .zip(&mut self.m.layers)
            .zip(&mut self.v.layers)
        {
            f(p, g, m, v);
        }
    }
}

/// The scalars of one Adam step.
#[derive(Debug, Clone, Copy)]
struct Coeffs {
    b1: f64,
    b2: f64,
    c1: f64,
    c2: f64,
    lr: f64,
    eps: f64,
}

/// One parameter's update. Every operation is an IEEE-754 correctly rounded `+ - * / sqrt`
/// (Rust never fuses them), so the vectorised loop of [`update_slices`] gives exactly the
/// bits of this scalar form.
#[inline(always)]
fn update(p: &mut f64, g: f64, m: &mut f64, v: &mut f64, k: Coeffs) {
    *m = k.b1 * *m + (1.0 - k.b1) * g;
    *v = k.b2 * *v + (1.0 - k.b2) * g * g;
    *p -= k.lr * (*m / k.c1) / ((*v / k.c2).sqrt() + k.eps);
}

/// The update over four equally shaped arrays: flat slices when they are contiguous (the
/// loop the compiler vectorises, division and square root included; the Zip form it did
/// not, and Adam was a third of a mini-POIS training), else element by element.
fn update_all<D: ndarray::Dimension>(
    p: &mut ndarray::Array<f64, D>,
    g: &ndarray::Array<f64, D>,
    m: &mut ndarray::Array<f64, D>,
    v: &mut ndarray::Array<f64, D>,
    k: Coeffs,
) {
    match (
        p.as_slice_mut(),
        g.as_slice(),
        m.as_slice_mut(),
        v.as_slice_mut(),
    ) {
        (Some(p), Some(g), Some(m), Some(v)) => update_slices(p, g, m, v, k),
        _ => Zip::from(p)
            .and(g)
            .and(m)
            .and(v)
            .for_each(|p, &g, m, v| update(p, g, m, v, k)),
    }
}

/// The plain loop, compiled by `pulp` for the widest vector unit the CPU has (AVX2 where
/// present, SSE2 otherwise): the same IEEE operations on every lane, so the same bits on
/// every machine.
fn update_slices(p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64], k: Coeffs) {
    pulp::Arch::new().dispatch(
        #[inline(always)]
        || {
            let n = p.len();
            let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
            for i in 0..n {
                update(&mut p[i], g[i], &mut m[i], &mut v[i], k);
            }
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Activation;
    use crate::nn::mlp::Dense;
    use ndarray::array;

    #[test]
    fn first_step_moves_each_parameter_by_lr_against_the_gradient_sign() {
        let mut net = Mlp {
            layers: vec![Dense {
                w: array![[1.0, 2.0]],
                b: array![0.5],
            }],
            activation: Activation::Relu,
        };
        let grads = Mlp {
            layers: vec![Dense {
                w: array![[3.0, -0.001]],
                b: array![0.0],
            }],
            activation: Activation::Relu,
        };
        let mut adam = Adam::new(&net, 0.1);
        adam.step(&mut net, &grads);
        assert!((net.layers[0].w[[0, 0]] - 0.9).abs() < 1e-6);
        assert!((net.layers[0].w[[0, 1]] - 2.1).abs() < 1e-4);
        assert_eq!(net.layers[0].b[0], 0.5);
    }

    /// The slice loop against the element-wise Zip form it replaced: bit for bit over 50
    /// steps of random gradients on a network with every layer shape of a small MLP
    /// (widths that are not multiples of the vector width included).
    #[test]
    fn slice_loop_is_bit_identical_to_the_elementwise_form() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(3);
        let mut net = Mlp::new(6, &[17, 9], 8, Activation::Relu, &mut rng);
        let mut reference = net.clone();
        let mut adam = Adam::new(&net, 1e-3);
        let mut adam_ref = Adam::new(&net, 1e-3);
        let mut g = net.zeros_like();
        for _ in 0..50 {
            for layer in &mut g.layers {
                layer.w.mapv_inplace(|_| rng.random::<f64>() - 0.5);
                layer.b.mapv_inplace(|_| 1e-3 * (rng.random::<f64>() - 0.5));
            }
            adam.step(&mut net, &g);
            adam_ref.step_elementwise(&mut reference, &g);
        }
        for (a, b) in net.layers.iter().zip(&reference.layers) {
            assert!(
                a.w.iter()
                    .zip(&b.w)
                    .all(|(x, y)| x.to_bits() == y.to_bits())
            );
            assert!(
                a.b.iter()
                    .zip(&b.b)
                    .all(|(x, y)| x.to_bits() == y.to_bits())
            );
        }
    }

    #[test]
    fn minimises_a_quadratic() {
        // f(w) = (w - 3)^2, gradient 2 (w - 3).
        let mut net = Mlp {
            layers: vec![Dense {
                w: array![[0.0]],
                b: array![0.0],
            }],
            activation: Activation::Relu,
        };
        let mut g = net.zeros_like();
        let mut adam = Adam::new(&net, 0.05);
        for _ in 0..2000 {
            g.layers[0].w[[0, 0]] = 2.0 * (net.layers[0].w[[0, 0]] - 3.0);
            adam.step(&mut net, &g);
        }
        assert!((net.layers[0].w[[0, 0]] - 3.0).abs() < 1e-3);
    }
}
