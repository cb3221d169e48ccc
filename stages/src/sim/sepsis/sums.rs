//! Weighted sums over the Sepsis model's rows, laid out so that their chains of additions
//! overlap. The exact value of a policy (`value.rs`) and policy iteration
//! (`planning.rs`) both spend their time here.

use std::ops::Range;

/// Room for the full states' values and rewards (a power of two above 1,440).
pub(super) const STATE_SLOTS: usize = 2048;

/// Weighted sums `out[i] = sum_t w_t src[j_t]`, each output's terms added one after the
/// other in their given order, so the bits are those of the plain loop.
///
/// Such a sum is one chain of dependent additions: summed one output at a time, it waits
/// on the adder's latency at every term. Outputs with equally many terms are therefore
/// laid out [`LANES`] at a time with their terms interleaved, and summed in lockstep:
/// each lane still adds its own terms in order, but the lanes' chains overlap. Outputs
/// left over are summed alone.
#[derive(Debug)]
pub(super) struct Sums {
    /// Each block's outputs, the start of its interleaved terms, and its terms per output.
    blocks: Vec<([u32; LANES], usize, usize)>,
    /// Outputs summed alone, with the span of their terms.
    singles: Vec<(u32, Range<usize>)>,
    weight: Vec<f64>,
    source: Vec<u16>,
}

/// Outputs summed side by side in [`Sums::compute`].
const LANES: usize = 8;

impl Sums {
    /// Lays out the outputs: output `i` sums `terms[span]`, `(w, j)` each, in order.
    pub(super) fn new(terms: &[(f64, u16)], mut outputs: Vec<(u32, Range<usize>)>) -> Sums {
        outputs.sort_by_key(|(i, span)| (span.len(), *i));
        let mut sums = Sums {
            blocks: Vec::new(),
            singles: Vec::new(),
            weight: Vec::with_capacity(terms.len()),
            source: Vec::with_capacity(terms.len()),
        };
        for group in outputs.chunk_by(|a, b| a.1.len() == b.1.len()) {
            let mut blocks = group.chunks_exact(LANES);
            for block in &mut blocks {
                let len = block[0].1.len();
                let outs = std::array::from_fn(|l| block[l].0);
                sums.blocks.push((outs, sums.weight.len(), len));
                for t in 0..len {
                    for (_, span) in block {
                        let (w, j) = terms[span.start + t];
                        sums.weight.push(w);
                        sums.source.push(j);
                    }
                }
            }
            for (i, span) in blocks.remainder() {
                let start = sums.weight.len();
                sums.weight.extend(terms[span.clone()].iter().map(|t| t.0));
                sums.source.extend(terms[span.clone()].iter().map(|t| t.1));
                sums.singles.push((*i, start..sums.weight.len()));
            }
        }
        sums
    }

    /// Terms over all outputs.
    #[cfg(test)]
    pub(super) fn terms(&self) -> usize {
        self.weight.len()
    }

    /// Writes every laid-out output's sum into `out`. `N` is a power of two, so masking
    /// an index (each is below `N` when laid out) leaves no bounds check in the loop.
    pub(super) fn compute<const N: usize>(&self, src: &[f64; N], out: &mut [f64]) {
        let term = |w: f64, j: u16| w * src[j as usize & (N - 1)];
        for &(block, start, len) in &self.blocks {
            let span = start..start + LANES * len;
            let weights = self.weight[span.clone()].chunks_exact(LANES);
            let sources = self.source[span].chunks_exact(LANES);
            let mut acc = [0.0; LANES];
            for (w, j) in weights.zip(sources) {
                for l in 0..LANES {
                    acc[l] += term(w[l], j[l]);
                }
            }
            for (i, a) in block.into_iter().zip(acc) {
                out[i as usize] = a;
            }
        }
        for (i, span) in &self.singles {
            let mut acc = 0.0;
            for (&w, &j) in self.weight[span.clone()]
                .iter()
                .zip(&self.source[span.clone()])
            {
                acc += term(w, j);
            }
            out[*i as usize] = acc;
        }
    }
}
