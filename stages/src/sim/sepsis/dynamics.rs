//! One Sepsis transition, written once as a sequence of random events and run two ways:
//! with a ChaCha RNG (one uniform per event, as the original simulator draws) or by
//! enumerating every outcome path exactly ([`enumerate_step`]).
//!
//! Order of effects (FACTS.md section 2): antibiotics, ventilation, vasopressors, then the
//! fluctuation of every variable still flagged.

use rand::Rng;

use super::state::{Action, State};

/// A source of the step's random events. Each call is one independent event.
pub(crate) trait Draw {
    /// True with probability `p`.
    fn bernoulli(&mut self, p: f64) -> bool;
    /// An outcome index drawn from `probs` (which sum to at most 1; the remainder is the
    /// last outcome `probs.len()`).
    fn categorical(&mut self, probs: &[f64]) -> usize;
}

/// Draws from an RNG: one uniform `u` per event, `u < p`, and cumulative thresholds for
/// categorical events.
pub(crate) struct RngDraw<'a, R: Rng>(pub &'a mut R);

impl<R: Rng> Draw for RngDraw<'_, R> {
    fn bernoulli(&mut self, p: f64) -> bool {
        self.0.random::<f64>() < p
    }

    fn categorical(&mut self, probs: &[f64]) -> usize {
        let u = self.0.random::<f64>();
        let mut acc = 0.0;
        for (i, p) in probs.iter().enumerate() {
            acc += p;
            if u < acc {
                return i;
            }
        }
        probs.len()
    }
}

/// Fluctuation of hr, bp, o2: `u < 0.1` down, `u < 0.2` up, else none.
const FLUCT: [f64; 2] = [0.1, 0.1];
/// Glucose fluctuation of a diabetic: `u < 0.3` down, `u < 0.6` up.
const FLUCT_GL_DIAB: [f64; 2] = [0.3, 0.3];

/// Applies action `a` to `s`, drawing every random event from `d`.
pub(crate) fn step<D: Draw>(s: &State, a: Action, d: &mut D) -> State {
    let mut n = *s;
    let diabetic = n.diab == 1;

    // 1. Antibiotics.
    let mut hr_fl = false;
    let mut bp_fl = false;
    if a.abx {
        n.abx = 1;
        if n.hr == 2 && d.bernoulli(0.5) {
            n.hr = 1;
        }
        if n.bp == 2 && d.bernoulli(0.5) {
            n.bp = 1;
        }
    } else if n.abx == 1 {
        if n.hr == 1 && d.bernoulli(0.1) {
            n.hr = 2;
        }
        if n.bp == 1 && d.bernoulli(0.1) {
            n.bp = 2;
        }
        n.abx = 0;
    } else {
        hr_fl = true;
        bp_fl = true;
    }

    // 2. Ventilation.
    let mut o2_fl = false;
    if a.vent {
        n.vent = 1;
        if n.o2 == 0 && d.bernoulli(0.7) {
            n.o2 = 1;
        }
    } else if n.vent == 1 {
        if n.o2 == 1 && d.bernoulli(0.1) {
            n.o2 = 0;
        }
        n.vent = 0;
    } else {
        o2_fl = true;
    }

    // 3. Vasopressors.
    let mut gl_fl = true;
    if a.vaso {
        n.vaso = 1;
        if !diabetic {
            if d.bernoulli(0.7) {
                n.bp = (n.bp + 1).min(2);
            }
        } else {
            if n.bp == 1 {
                if d.bernoulli(0.9) {
                    n.bp = 2;
                }
            } else if n.bp == 0 {
                match d.categorical(&[0.5, 0.4]) {
                    0 => n.bp = 1,
                    1 => n.bp = 2,
                    _ => {}
                }
            }
            if d.bernoulli(0.5) {
                n.gl = (n.gl + 1).min(4);
            }
        }
        bp_fl = false;
        gl_fl = false;
    } else if n.vaso == 1 {
        let p = if diabetic { 0.05 } else { 0.1 };
        if d.bernoulli(p) {
            n.bp = n.bp.saturating_sub(1);
        }
        n.vaso = 0;
        bp_fl = false;
    }

    // 4. Fluctuations.
    if hr_fl {
        n.hr = fluctuate(n.hr, 2, d.categorical(&FLUCT));
    }
    if bp_fl {
        n.bp = fluctuate(n.bp, 2, d.categorical(&FLUCT));
    }
    if o2_fl {
        n.o2 = fluctuate(n.o2, 1, d.categorical(&FLUCT));
    }
    if gl_fl {
        if diabetic {
            n.gl = fluctuate(n.gl, 4, d.categorical(&FLUCT_GL_DIAB));
        } else {
            // The original's quirk: an "up" move sets glucose to min(1, g + 1).
            match d.categorical(&FLUCT) {
                0 => n.gl = n.gl.saturating_sub(1),
                1 => n.gl = (n.gl + 1).min(1),
                _ => {}
            }
        }
    }
    n
}

/// Outcome 0 moves down, 1 up (clipped to `0..=max`), anything else leaves `v`.
fn fluctuate(v: u8, max: u8, outcome: usize) -> u8 {
    match outcome {
        0 => v.saturating_sub(1),
        1 => (v + 1).min(max),
        _ => v,
    }
}

/// Replays a fixed prefix of outcome choices, then takes outcome 0 for new events,
/// recording each event's number of outcomes and the path's probability.
struct PathDraw {
    /// Chosen outcome per event so far (prefix, then zeros appended).
    choices: Vec<usize>,
    /// Number of outcomes of each event met on this path.
    arity: Vec<usize>,
    /// Position of the next event.
    pos: usize,
    /// Probability of the path so far.
    prob: f64,
}

impl PathDraw {
    fn take(&mut self, probs: &[f64], rest: f64) -> usize {
        if self.pos == self.choices.len() {
            self.choices.push(0);
        }
        let k = self.choices[self.pos];
        if self.pos == self.arity.len() {
            self.arity.push(probs.len() + 1);
        }
        self.pos += 1;
        self.prob *= if k < probs.len() { probs[k] } else { rest };
        k
    }
}

impl Draw for PathDraw {
    fn bernoulli(&mut self, p: f64) -> bool {
        // Outcome 0 is "true" with probability p.
        self.take(&[p], 1.0 - p) == 0
    }

    fn categorical(&mut self, probs: &[f64]) -> usize {
        let rest = 1.0 - probs.iter().sum::<f64>();
        self.take(probs, rest)
    }
}

/// Every next state of `(s, a)` with its exact probability, identical outcomes merged,
/// sorted by full index. Zero-probability outcomes are dropped.
pub(crate) fn enumerate_step(s: &State, a: Action) -> Vec<(usize, f64)> {
    let mut out: Vec<(usize, f64)> = Vec::new();
    let mut prefix: Vec<usize> = Vec::new();
    loop {
        let mut d = PathDraw {
            choices: prefix.clone(),
            arity: Vec::new(),
            pos: 0,
            prob: 1.0,
        };
        let next = step(s, a, &mut d);
        if d.prob > 0.0 {
            let i = next.full_index();
            match out.iter_mut().find(|(j, _)| *j == i) {
                Some(e) => e.1 += d.prob,
                None => out.push((i, d.prob)),
            }
        }
        // The path is fully determined by its choices; advance like an odometer from the
        // last event. Events after a changed choice may differ, so truncate there.
        let mut choices = d.choices;
        choices.truncate(d.pos);
        let arity = d.arity;
        loop {
            match choices.pop() {
                None => {
                    out.sort_by_key(|e| e.0);
                    return out;
                }
                Some(k) => {
                    if k + 1 < arity[choices.len()] {
                        choices.push(k + 1);
                        break;
                    }
                }
            }
        }
        prefix = choices;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::sepsis::state::N_FULL;

    #[test]
    fn enumeration_sums_to_one_everywhere() {
        for i in 0..N_FULL {
            let s = State::from_full(i);
            for a in 0..8 {
                let out = enumerate_step(&s, Action::from_index(a));
                let total: f64 = out.iter().map(|e| e.1).sum();
                assert!((total - 1.0).abs() < 1e-12, "state {i} action {a}: {total}");
                // Diabetes never changes; treatments follow the action.
                for &(j, _) in &out {
                    let n = State::from_full(j);
                    assert_eq!(n.diab, s.diab);
                    assert_eq!(
                        Action {
                            abx: n.abx == 1,
                            vent: n.vent == 1,
                            vaso: n.vaso == 1
                        }
                        .index(),
                        a
                    );
                }
            }
        }
    }

    #[test]
    fn hand_checked_transitions() {
        // Non-diabetic, all normal, glucose normal, no treatment, action 0: hr, bp, o2
        // fluctuate (0.1 down, 0.1 up each, o2 up clipped) and glucose follows the quirk
        // (0.1 -> 1, 0.1 -> 1): glucose stays at 2 w.p. 0.8.
        let s = State {
            hr: 1,
            bp: 1,
            o2: 1,
            gl: 2,
            abx: 0,
            vaso: 0,
            vent: 0,
            diab: 0,
        };
        let out = enumerate_step(&s, Action::from_index(0));
        let p_same: f64 = out
            .iter()
            .filter(|e| e.0 == s.full_index())
            .map(|e| e.1)
            .sum();
        // hr 0.8, bp 0.8, o2 0.9 (up is clipped), glucose 0.8.
        assert!((p_same - 0.8 * 0.8 * 0.9 * 0.8).abs() < 1e-12);
        let p_gl1: f64 = out
            .iter()
            .filter(|e| State::from_full(e.0).gl == 1)
            .map(|e| e.1)
            .sum();
        assert!((p_gl1 - 0.2).abs() < 1e-12);

        // Diabetic, bp low, vasopressors on: bp 1 w.p. 0.5, 2 w.p. 0.4, 0 w.p. 0.1.
        let s = State {
            hr: 1,
            bp: 0,
            o2: 1,
            gl: 2,
            abx: 0,
            vaso: 0,
            vent: 0,
            diab: 1,
        };
        let out = enumerate_step(&s, Action::from_index(1));
        let pb = |b: u8| -> f64 {
            out.iter()
                .filter(|e| State::from_full(e.0).bp == b)
                .map(|e| e.1)
                .sum()
        };
        assert!((pb(1) - 0.5).abs() < 1e-12 && (pb(2) - 0.4).abs() < 1e-12);
        let pg3: f64 = out
            .iter()
            .filter(|e| State::from_full(e.0).gl == 3)
            .map(|e| e.1)
            .sum();
        assert!((pg3 - 0.5).abs() < 1e-12);
    }
}
