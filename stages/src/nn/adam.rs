//! Adam (Kingma & Ba 2015) with moments stored in place, shaped like the network.

use ndarray::Zip;

use super::mlp::Mlp;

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
        debug_assert_eq!(net.layers.len(), grads.layers.len());
        self.t += 1;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let c1 = 1.0 - b1.powi(self.t);
        let c2 = 1.0 - b2.powi(self.t);
        let lr = self.lr;
        let update = move |p: &mut f64, g: &f64, m: &mut f64, v: &mut f64| {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
        };
        for (((p, g), m), v) in net
            .layers
            .iter_mut()
            .zip(&grads.layers)
            .zip(&mut self.m.layers)
            .zip(&mut self.v.layers)
        {
            Zip::from(&mut p.w)
                .and(&g.w)
                .and(&mut m.w)
                .and(&mut v.w)
                .for_each(update);
            Zip::from(&mut p.b)
                .and(&g.b)
                .and(&mut m.b)
                .and(&mut v.b)
                .for_each(update);
        }
    }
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
