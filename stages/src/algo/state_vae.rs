//! A variational autoencoder over logged states: MBS-QI's density as the paper defines it
//! (appendix, MBS-QI: "beta is a threshold for the VAE model's reconstruction loss. When
//! the reconstruction loss of the next state is larger than beta, MBS-QI will not apply
//! the Q function on this next state"), `density: vae` of `mbsqi`.
//!
//! The paper does not give the VAE's architecture for N <= 1000 (its N = 5000 tables list a
//! latent dimension of 512) and the authors' MBS-QI code is not public, so the rest is
//! flow's choice, stated here: inputs are the state features standardised per column over
//! the training rows (a constant column is centred only); encoder `d -> hidden -> 2L`
//! (mean and log-variance, log-variance clamped to [-10, 10]), decoder `L -> hidden -> d`,
//! ReLU, latent width `L = LATENT`; the loss per row is the squared reconstruction error
//! summed over features plus the Gaussian KL term, averaged over a minibatch; Adam at the
//! pair's learning rate, the pair's batch size and epochs. A state's reconstruction loss is
//! the squared error, in standardised units, of decoding its posterior mean: deterministic,
//! so a state is clipped or not whatever the draw. `beta` is then in those units (the
//! paper's grid 1, 2, 4: a state reconstructed within one, two or four feature standard
//! deviations squared).

use ndarray::{Array2, ArrayView2, Axis, Slice};
use rand::Rng;
use rand_chacha::ChaCha20Rng;

use crate::data::Activation;
use crate::error::Result;
use crate::nn::{Adam, Mlp, Scratch, shuffle};

/// Latent width.
pub(crate) const LATENT: usize = 4;

/// Log-variance range of the encoder's output.
const LOGVAR: (f64, f64) = (-10.0, 10.0);

/// A trained state VAE and the standardisation of its inputs.
#[derive(Debug, Clone)]
pub(crate) struct StateVae {
    enc: Mlp,
    dec: Mlp,
    mean: Vec<f64>,
    scale: Vec<f64>,
}

/// Training settings.
pub(crate) struct VaeFit<'a> {
    pub hidden: &'a [usize],
    pub epochs: usize,
    pub lr: f64,
    pub batch: usize,
}

impl StateVae {
    /// Fits the VAE to the rows of `x` (`(n, d)`, n >= 1), drawing initial weights, the
    /// minibatch order and the reparameterisation noise from `rng`.
    pub(crate) fn fit(x: ArrayView2<f64>, f: &VaeFit<'_>, rng: &mut ChaCha20Rng) -> StateVae {
        let (n, d) = x.dim();
        let (mean, scale) = standardisation(x);
        let z = standardise(x, &mean, &scale);
        let mut vae = StateVae {
            enc: Mlp::new(d, f.hidden, 2 * LATENT, Activation::Relu, rng),
            dec: Mlp::new(LATENT, f.hidden, d, Activation::Relu, rng),
            mean,
            scale,
        };
        let batch = f.batch.clamp(1, n.max(1));
        let mut enc_sc = Scratch::new(&vae.enc, batch);
        let mut dec_sc = Scratch::new(&vae.dec, batch);
        let (mut enc_opt, mut dec_opt) = (Adam::new(&vae.enc, f.lr), Adam::new(&vae.dec, f.lr));
        let mut order: Vec<usize> = (0..n).collect();
        for _ in 0..f.epochs {
            shuffle(&mut order, rng);
            for chunk in order.chunks(batch) {
                let xb = z.select(Axis(0), chunk);
                let eps = Array2::from_shape_fn((chunk.len(), LATENT), |_| normal(rng));
                vae.loss_and_grads(xb.view(), eps.view(), &mut enc_sc, &mut dec_sc);
                enc_opt.step(&mut vae.enc, &enc_sc.grads);
                dec_opt.step(&mut vae.dec, &dec_sc.grads);
            }
        }
        vae
    }

    /// The minibatch loss at standardised rows `xb` with noise `eps` (`(m, LATENT)`); the
    /// parameter gradients land in the scratches' `grads`.
    fn loss_and_grads(
        &self,
        xb: ArrayView2<f64>,
        eps: ArrayView2<f64>,
        enc_sc: &mut Scratch,
        dec_sc: &mut Scratch,
    ) -> f64 {
        let m = xb.nrows();
        let w = 1.0 / m as f64;
        enc_sc.input_mut(m).assign(&xb);
        self.enc.forward(enc_sc, m);
        let out = enc_sc.output(m);
        let mu = out.slice_axis(Axis(1), Slice::from(..LATENT)).to_owned();
        let logvar = out
            .slice_axis(Axis(1), Slice::from(LATENT..))
            .mapv(|v| v.clamp(LOGVAR.0, LOGVAR.1));
        let sd = logvar.mapv(|v| (0.5 * v).exp());
        let latent = &mu + &(&sd * &eps);
        dec_sc.input_mut(m).assign(&latent);
        self.dec.forward(dec_sc, m);
        let (xhat, mut dxhat) = dec_sc.output_and_grad(m);
        let diff = &xhat - &xb;
        let recon: f64 = diff.iter().map(|e| e * e).sum();
        dxhat.assign(&(&diff * (2.0 * w)));
        self.dec.backward(dec_sc, m);
        let dlatent = dec_sc.input_grad(&self.dec, m);
        let kl: f64 = -0.5
            * mu.iter()
                .zip(&logvar)
                .map(|(u, v)| 1.0 + v - u * u - v.exp())
                .sum::<f64>();
        let raw = enc_sc
            .output(m)
            .slice_axis(Axis(1), Slice::from(LATENT..))
            .to_owned();
        let mut g = enc_sc.output_grad_mut(m);
        for i in 0..m {
            for k in 0..LATENT {
                g[[i, k]] = dlatent[[i, k]] + w * mu[[i, k]];
                let inside = raw[[i, k]] > LOGVAR.0 && raw[[i, k]] < LOGVAR.1;
                g[[i, LATENT + k]] = if inside {
                    dlatent[[i, k]] * eps[[i, k]] * 0.5 * sd[[i, k]]
                        + w * 0.5 * (logvar[[i, k]].exp() - 1.0)
                } else {
                    0.0
                };
            }
        }
        self.enc.backward(enc_sc, m);
        w * (recon + kl)
    }

    /// Each row's reconstruction loss: the squared error, summed over standardised
    /// features, of decoding the posterior mean.
    pub(crate) fn recon_loss(&self, x: ArrayView2<f64>) -> Result<Vec<f64>> {
        let z = standardise(x, &self.mean, &self.scale);
        let mu = self
            .enc
            .predict(z.view())?
            .slice_axis(Axis(1), Slice::from(..LATENT))
            .to_owned();
        let xhat = self.dec.predict(mu.view())?;
        Ok((&xhat - &z)
            .rows()
            .into_iter()
            .map(|r| r.iter().map(|e| e * e).sum())
            .collect())
    }
}

/// Column means and standard deviations (1 for a constant column).
fn standardisation(x: ArrayView2<f64>) -> (Vec<f64>, Vec<f64>) {
    let n = x.nrows().max(1) as f64;
    x.columns()
        .into_iter()
        .map(|c| {
            let mean = c.sum() / n;
            let var = c.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
            (mean, if var > 0.0 { var.sqrt() } else { 1.0 })
        })
        .unzip()
}

fn standardise(x: ArrayView2<f64>, mean: &[f64], scale: &[f64]) -> Array2<f64> {
    let mut z = x.to_owned();
    for (k, mut col) in z.columns_mut().into_iter().enumerate() {
        col.mapv_inplace(|v| (v - mean[k]) / scale[k]);
    }
    z
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut impl Rng) -> f64 {
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;
    use rand::SeedableRng;

    fn vae(d: usize, seed: u64) -> StateVae {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        StateVae {
            enc: Mlp::new(d, &[5], 2 * LATENT, Activation::Relu, &mut rng),
            dec: Mlp::new(LATENT, &[5], d, Activation::Relu, &mut rng),
            mean: vec![0.0; d],
            scale: vec![1.0; d],
        }
    }

    fn pick(x: &mut StateVae, net: usize) -> &mut Mlp {
        if net == 0 { &mut x.enc } else { &mut x.dec }
    }

    /// The hand-written backward pass through the reparameterisation and the KL term
    /// agrees with finite differences of the loss, for encoder and decoder parameters.
    #[test]
    fn gradients_match_finite_differences() {
        let v = vae(3, 4);
        let xb = array![[0.5, -1.0, 2.0], [1.5, 0.2, -0.7]];
        let eps = array![[0.3, -1.2, 0.8, 0.1], [-0.4, 0.9, 0.0, 1.1]];
        let mut es = Scratch::new(&v.enc, 2);
        let mut ds = Scratch::new(&v.dec, 2);
        v.loss_and_grads(xb.view(), eps.view(), &mut es, &mut ds);
        let (ge, gd) = (es.grads.clone(), ds.grads.clone());
        let loss = |v: &StateVae| {
            let mut es = Scratch::new(&v.enc, 2);
            let mut ds = Scratch::new(&v.dec, 2);
            v.loss_and_grads(xb.view(), eps.view(), &mut es, &mut ds)
        };
        let h = 1e-6;
        let mut checked = 0;
        for (net, grads) in [(0, &ge), (1, &gd)] {
            for l in 0..2 {
                for (i, j) in [(0, 0), (1, 2), (2, 1)] {
                    let mut plus = v.clone();
                    let mut minus = v.clone();
                    let (rows, cols) = pick(&mut plus, net).layers[l].w.dim();
                    let (i, j) = (i % rows, j % cols);
                    pick(&mut plus, net).layers[l].w[[i, j]] += h;
                    pick(&mut minus, net).layers[l].w[[i, j]] -= h;
                    let fd = (loss(&plus) - loss(&minus)) / (2.0 * h);
                    let an = grads.layers[l].w[[i, j]];
                    assert!(
                        (fd - an).abs() <= 1e-5 * (1.0 + fd.abs()),
                        "net {net} layer {l} w[{i},{j}]: finite {fd}, backprop {an}"
                    );
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 12);
    }

    /// Trained on states clustered on two points, the VAE reconstructs them well and a
    /// state far from both badly: the reconstruction loss tells familiar from unfamiliar.
    #[test]
    fn logged_states_reconstruct_better_than_unseen_ones() {
        let mut rows = Vec::new();
        for i in 0..200 {
            let jitter = (i % 7) as f64 * 0.01;
            rows.extend(if i % 2 == 0 {
                [0.0 + jitter, 1.0, 2.0]
            } else {
                [2.0, 0.0 - jitter, 1.0]
            });
        }
        let x = Array2::from_shape_vec((200, 3), rows).unwrap();
        let f = VaeFit {
            hidden: &[16],
            epochs: 60,
            lr: 3e-3,
            batch: 32,
        };
        let vae = StateVae::fit(x.view(), &f, &mut ChaCha20Rng::seed_from_u64(1));
        let seen = vae
            .recon_loss(x.slice_axis(Axis(0), Slice::from(..2)))
            .unwrap();
        let unseen = vae.recon_loss(array![[6.0, 6.0, -4.0]].view()).unwrap();
        assert!(seen.iter().all(|&l| l < 0.5), "seen {seen:?}");
        assert!(
            unseen[0] > 10.0 * seen[0].max(seen[1]),
            "unseen {unseen:?}, seen {seen:?}"
        );
        // The same stream, the same VAE.
        let again = StateVae::fit(x.view(), &f, &mut ChaCha20Rng::seed_from_u64(1));
        assert_eq!(
            again.recon_loss(x.view()).unwrap(),
            vae.recon_loss(x.view()).unwrap()
        );
    }
}
