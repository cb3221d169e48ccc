use serde::{Deserialize, Serialize};

named! {
    /// The domain a dataset belongs to. It fixes the observation encoding, the number of
    /// actions and which true-value computation applies.
    pub enum DomainKind ("env") {
        /// Sepsis simulator seen through the 144 observations (glucose and diabetes hidden).
        SepsisPomdp = "sepsis-pomdp",
        /// Sepsis simulator with the full 1440-state index observed.
        SepsisMdp = "sepsis-mdp",
        /// TutorBot: continuous 4-feature observations, 3 actions.
        Tutorbot = "tutorbot",
        /// The chain MDP of Theorem 1.
        Chain = "chain",
    }
}

impl DomainKind {
    /// Number of actions of the domain.
    pub fn n_actions(self) -> usize {
        match self {
            DomainKind::SepsisPomdp | DomainKind::SepsisMdp => 8,
            DomainKind::Tutorbot => 3,
            DomainKind::Chain => 2,
        }
    }

    /// Number of discrete observations, `None` for continuous observations.
    pub fn n_obs(self) -> Option<usize> {
        match self {
            DomainKind::SepsisPomdp => Some(144),
            DomainKind::SepsisMdp => Some(1440),
            DomainKind::Tutorbot => None,
            DomainKind::Chain => Some(6),
        }
    }
}

/// One logged decision: the observation, the action taken, the reward that followed and
/// the behaviour policy's action probabilities at that observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Tabular observation index (Sepsis: 0..144 or 0..1440; chain: 0..6). For TutorBot 0.
    pub obs: u32,
    /// Numeric features of the observation (the network input). Sepsis-POMDP:
    /// `[hr, bp, o2, abx, vaso, vent]`; Sepsis-MDP adds `[gl, diab]`; TutorBot:
    /// `[pre, anxiety, thinking, last_step]`; chain: one-hot of the state.
    pub features: Vec<f64>,
    /// Action index in `0..n_actions`.
    pub action: u32,
    /// Reward received after taking `action`.
    pub reward: f64,
    /// Behaviour probabilities of every action at this observation, length `n_actions`.
    pub behavior: Vec<f64>,
    /// Sepsis full-state index (0..1440) when it is known (simulated data or a
    /// `ssr-sepsis-full` file); lets the exact model be checked against logged data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub full_state: Option<u32>,
}

/// A trajectory. The next observation of step `t` is step `t + 1`'s; the last step ends
/// the episode (absorbing), so there is no stored terminal observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Stable id of the trajectory within its source dataset; subsets keep ids.
    pub id: u32,
    /// The steps in time order; never empty.
    pub steps: Vec<Step>,
}

impl Trajectory {
    /// Undiscounted return.
    pub fn ret(&self) -> f64 {
        self.steps.iter().map(|s| s.reward).sum()
    }
}

/// A set of trajectories from one domain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// Which domain the data come from.
    pub domain: DomainKind,
    /// The trajectories, in id order.
    pub trajectories: Vec<Trajectory>,
}

impl Dataset {
    /// Number of actions of the domain.
    pub fn n_actions(&self) -> usize {
        self.domain.n_actions()
    }

    /// Number of tabular observations, `None` for continuous observations.
    pub fn n_obs(&self) -> Option<usize> {
        self.domain.n_obs()
    }

    /// Number of logged transitions.
    pub fn transitions(&self) -> usize {
        self.trajectories.iter().map(|t| t.steps.len()).sum()
    }

    /// The sub-dataset holding the given trajectory ids, in the order given.
    /// Ids that do not exist are skipped.
    pub fn subset(&self, ids: &[u32]) -> Dataset {
        let by_id: std::collections::HashMap<u32, &Trajectory> =
            self.trajectories.iter().map(|t| (t.id, t)).collect();
        Dataset {
            domain: self.domain,
            trajectories: ids
                .iter()
                .filter_map(|id| by_id.get(id).map(|t| (*t).clone()))
                .collect(),
        }
    }
}
