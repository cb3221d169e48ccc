//! The Sepsis simulator's state, its index encodings, its reward and its initial-state
//! distribution (FACTS.md section 2).

/// Number of full states (`diab * 720 + hr * 240 + bp * 80 + o2 * 40 + gl * 8 + abx * 4 + vaso * 2 + vent`).
pub const N_FULL: usize = 1440;
/// Number of POMDP observations (`hr * 48 + bp * 16 + o2 * 8 + abx * 4 + vaso * 2 + vent`).
pub const N_OBS: usize = 144;
/// Number of actions (`4 * abx + 2 * vent + vaso`).
pub const N_ACTIONS: usize = 8;
/// Episode horizon of the paper's data and true values.
pub const HORIZON: usize = 20;
/// Probability of a diabetic patient before the rejection of absorbing initial states.
pub const P_DIABETIC: f64 = 0.2;

/// One patient state as levels (0-based), diabetic flag included.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct State {
    /// Heart rate: 0 low, 1 normal, 2 high.
    pub hr: u8,
    /// Systolic blood pressure: 0 low, 1 normal, 2 high.
    pub bp: u8,
    /// Percent oxygen: 0 low, 1 normal.
    pub o2: u8,
    /// Glucose: 0..5, 2 normal.
    pub gl: u8,
    /// Antibiotics on.
    pub abx: u8,
    /// Vasopressors on.
    pub vaso: u8,
    /// Ventilation on.
    pub vent: u8,
    /// Diabetic (hidden in the POMDP).
    pub diab: u8,
}

/// The three treatments an action switches on or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Action {
    /// Antibiotics on.
    pub abx: bool,
    /// Ventilation on.
    pub vent: bool,
    /// Vasopressors on.
    pub vaso: bool,
}

impl Action {
    /// Decodes `4 * abx + 2 * vent + vaso`; `a` must be below [`N_ACTIONS`].
    pub fn from_index(a: usize) -> Action {
        debug_assert!(a < N_ACTIONS);
        Action {
            abx: a & 4 != 0,
            vent: a & 2 != 0,
            vaso: a & 1 != 0,
        }
    }

    /// `4 * abx + 2 * vent + vaso`.
    pub fn index(self) -> usize {
        4 * self.abx as usize + 2 * self.vent as usize + self.vaso as usize
    }
}

impl State {
    /// Decodes a full index below [`N_FULL`].
    pub fn from_full(i: usize) -> State {
        debug_assert!(i < N_FULL);
        State {
            diab: (i / 720) as u8,
            hr: (i / 240 % 3) as u8,
            bp: (i / 80 % 3) as u8,
            o2: (i / 40 % 2) as u8,
            gl: (i / 8 % 5) as u8,
            abx: (i / 4 % 2) as u8,
            vaso: (i / 2 % 2) as u8,
            vent: (i % 2) as u8,
        }
    }

    /// The full index in `0..1440`.
    pub fn full_index(&self) -> usize {
        self.diab as usize * 720
            + self.hr as usize * 240
            + self.bp as usize * 80
            + self.o2 as usize * 40
            + self.gl as usize * 8
            + self.abx as usize * 4
            + self.vaso as usize * 2
            + self.vent as usize
    }

    /// The POMDP observation index in `0..144` (glucose and diabetes dropped).
    pub fn obs_index(&self) -> usize {
        self.hr as usize * 48
            + self.bp as usize * 16
            + self.o2 as usize * 8
            + self.abx as usize * 4
            + self.vaso as usize * 2
            + self.vent as usize
    }

    /// Number of abnormal vitals (hr, bp, o2, glucose).
    pub fn n_abnormal(&self) -> u8 {
        (self.hr != 1) as u8 + (self.bp != 1) as u8 + (self.o2 != 1) as u8 + (self.gl != 2) as u8
    }

    /// Any treatment on.
    pub fn on_treatment(&self) -> bool {
        self.abx + self.vaso + self.vent > 0
    }

    /// Reward of arriving in this state: -1 death (3+ abnormal vitals), +1 discharge (all
    /// normal, no treatment), else 0. A non-zero reward ends the episode.
    pub fn reward(&self) -> f64 {
        let n = self.n_abnormal();
        if n >= 3 {
            -1.0
        } else if n == 0 && !self.on_treatment() {
            1.0
        } else {
            0.0
        }
    }

    /// Network features of the POMDP observation: `[hr, bp, o2, abx, vaso, vent]`.
    pub fn pomdp_features(&self) -> Vec<f64> {
        [self.hr, self.bp, self.o2, self.abx, self.vaso, self.vent]
            .iter()
            .map(|&v| f64::from(v))
            .collect()
    }

    /// Network features of the full state: `[hr, bp, o2, abx, vaso, vent, gl, diab]`.
    pub fn mdp_features(&self) -> Vec<f64> {
        [
            self.hr, self.bp, self.o2, self.abx, self.vaso, self.vent, self.gl, self.diab,
        ]
        .iter()
        .map(|&v| f64::from(v))
        .collect()
    }
}

/// Initial-draw probabilities of heart rate and blood pressure levels.
pub(crate) const P_HR_BP: [f64; 3] = [0.25, 0.5, 0.25];
/// Initial-draw probabilities of the oxygen levels.
pub(crate) const P_O2: [f64; 2] = [0.2, 0.8];
/// Initial-draw probabilities of glucose, non-diabetic and diabetic.
pub(crate) const P_GL: [[f64; 5]; 2] =
    [[0.05, 0.15, 0.6, 0.15, 0.05], [0.01, 0.05, 0.15, 0.6, 0.19]];

/// The initial-state distribution over full states after rejecting absorbing draws
/// (the whole draw, diabetic flag included, is repeated). Length [`N_FULL`], sums to 1.
pub fn initial_distribution() -> Vec<f64> {
    let mut p = vec![0.0; N_FULL];
    let mut total = 0.0;
    for diab in 0..2u8 {
        let pd = if diab == 1 {
            P_DIABETIC
        } else {
            1.0 - P_DIABETIC
        };
        for hr in 0..3u8 {
            for bp in 0..3u8 {
                for o2 in 0..2u8 {
                    for gl in 0..5u8 {
                        let s = State {
                            hr,
                            bp,
                            o2,
                            gl,
                            abx: 0,
                            vaso: 0,
                            vent: 0,
                            diab,
                        };
                        if s.reward() != 0.0 {
                            continue;
                        }
                        let q = pd
                            * P_HR_BP[hr as usize]
                            * P_HR_BP[bp as usize]
                            * P_O2[o2 as usize]
                            * P_GL[diab as usize][gl as usize];
                        p[s.full_index()] = q;
                        total += q;
                    }
                }
            }
        }
    }
    for v in &mut p {
        *v /= total;
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encodings_round_trip() {
        for i in 0..N_FULL {
            let s = State::from_full(i);
            assert_eq!(s.full_index(), i);
            assert!(s.obs_index() < N_OBS);
        }
        let s = State::from_full(136);
        assert_eq!((s.hr, s.bp, s.o2, s.gl, s.diab), (0, 1, 1, 2, 0));
        for a in 0..N_ACTIONS {
            assert_eq!(Action::from_index(a).index(), a);
        }
        assert!(Action::from_index(6).abx && Action::from_index(6).vent);
    }

    #[test]
    fn initial_distribution_gives_effective_diabetes_rate() {
        let p = initial_distribution();
        let total: f64 = p.iter().sum();
        assert!((total - 1.0).abs() < 1e-12);
        let diab: f64 = p[720..].iter().sum();
        // FACTS: about 0.19 after the rejection.
        assert!((diab - 0.19).abs() < 0.01, "P(diabetic) = {diab}");
        assert!(
            p.iter()
                .enumerate()
                .all(|(i, &q)| q == 0.0 || State::from_full(i).reward() == 0.0)
        );
    }
}
