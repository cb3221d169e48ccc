//! The network input of every tabular observation, so a network trained on logged
//! observations can be tabulated over all of them.
//!
//! Layouts (shared with the simulators and the CSV readers):
//! - Sepsis-POMDP, 144 observations: `o = hr*48 + bp*16 + o2*8 + abx*4 + vaso*2 + vent`
//!   -> `[hr, bp, o2, abx, vaso, vent]` (hr, bp in 0..3, the rest in 0..2).
//! - Sepsis-MDP, 1440 full states: `diab*720 + hr*240 + bp*80 + o2*40 + gl*8 + abx*4 +
//!   vaso*2 + vent` -> `[hr, bp, o2, abx, vaso, vent, gl, diab]` (gl in 0..5).
//! - Chain, 6 states: one-hot of the state.
//!
//! Features are raw levels (no scaling), as in `Step::features`.

use crate::data::DomainKind;

/// Width of the network input for a domain (TutorBot: its 4 continuous features).
pub fn feature_dim(domain: DomainKind) -> usize {
    match domain {
        DomainKind::SepsisPomdp => 6,
        DomainKind::SepsisMdp => 8,
        DomainKind::Tutorbot => 4,
        DomainKind::Chain => 6,
    }
}

/// The feature vector of tabular observation `obs` (`obs < domain.n_obs()`), of length
/// [`feature_dim`]. TutorBot has no tabular observations and gets an empty vector.
pub fn obs_features(domain: DomainKind, obs: u32) -> Vec<f64> {
    let o = obs as usize;
    match domain {
        DomainKind::SepsisPomdp => {
            let hr = o / 48;
            let bp = (o / 16) % 3;
            let o2 = (o / 8) % 2;
            let abx = (o / 4) % 2;
            let vaso = (o / 2) % 2;
            let vent = o % 2;
            [hr, bp, o2, abx, vaso, vent]
                .iter()
                .map(|&v| v as f64)
                .collect()
        }
        DomainKind::SepsisMdp => {
            let diab = o / 720;
            let hr = (o / 240) % 3;
            let bp = (o / 80) % 3;
            let o2 = (o / 40) % 2;
            let gl = (o / 8) % 5;
            let abx = (o / 4) % 2;
            let vaso = (o / 2) % 2;
            let vent = o % 2;
            [hr, bp, o2, abx, vaso, vent, gl, diab]
                .iter()
                .map(|&v| v as f64)
                .collect()
        }
        DomainKind::Chain => (0..6).map(|s| if s == o { 1.0 } else { 0.0 }).collect(),
        DomainKind::Tutorbot => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_invert_the_index_formulas() {
        let mut seen = std::collections::HashSet::new();
        for o in 0..144u32 {
            let f = obs_features(DomainKind::SepsisPomdp, o);
            let idx = f[0] * 48.0 + f[1] * 16.0 + f[2] * 8.0 + f[3] * 4.0 + f[4] * 2.0 + f[5];
            assert_eq!(idx as u32, o);
            assert!(f[0] < 3.0 && f[1] < 3.0 && f[2..].iter().all(|&v| v < 2.0));
            seen.insert(f.iter().map(|&v| v as u8).collect::<Vec<_>>());
        }
        assert_eq!(seen.len(), 144);
        for o in 0..1440u32 {
            let f = obs_features(DomainKind::SepsisMdp, o);
            let idx = f[7] * 720.0
                + f[0] * 240.0
                + f[1] * 80.0
                + f[2] * 40.0
                + f[6] * 8.0
                + f[3] * 4.0
                + f[4] * 2.0
                + f[5];
            assert_eq!(idx as u32, o);
            assert!(f[6] < 5.0 && f[7] < 2.0);
        }
        assert_eq!(
            obs_features(DomainKind::Chain, 2),
            vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        );
        // hr=2, bp=1, o2=0, abx=1, vaso=0, vent=1 -> 96 + 16 + 4 + 1.
        assert_eq!(
            obs_features(DomainKind::SepsisPomdp, 117),
            vec![2.0, 1.0, 0.0, 1.0, 0.0, 1.0]
        );
    }
}
