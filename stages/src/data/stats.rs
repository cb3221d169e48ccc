//! Summary statistics of a dataset, as FACTS.md section 1 reports them.

use std::fmt;

use super::{Dataset, DomainKind};

/// Counts and rates of a dataset. Death and discharge rates (return < 0, > 0) are given
/// for the Sepsis domains only.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DatasetStats {
    /// The data's domain.
    pub domain: DomainKind,
    /// Number of trajectories.
    pub trajectories: usize,
    /// Number of logged transitions (steps).
    pub transitions: usize,
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Standard deviation of the returns (n - 1 denominator; 0 for one trajectory).
    pub sd_return: f64,
    /// Mean trajectory length.
    pub mean_length: f64,
    /// Shortest trajectory.
    pub min_length: usize,
    /// Longest trajectory.
    pub max_length: usize,
    /// Fraction of trajectories with a negative return (Sepsis: death).
    pub death_rate: Option<f64>,
    /// Fraction with a positive return (Sepsis: discharge).
    pub discharge_rate: Option<f64>,
}

impl DatasetStats {
    /// Computes the statistics; an empty dataset gives zeros.
    pub fn of(data: &Dataset) -> DatasetStats {
        let n = data.trajectories.len();
        let rets: Vec<f64> = data.trajectories.iter().map(|t| t.ret()).collect();
        let lens: Vec<usize> = data.trajectories.iter().map(|t| t.steps.len()).collect();
        let nf = n.max(1) as f64;
        let mean_return = rets.iter().sum::<f64>() / nf;
        let sd_return = if n > 1 {
            (rets.iter().map(|r| (r - mean_return).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let sepsis = matches!(data.domain, DomainKind::SepsisPomdp | DomainKind::SepsisMdp);
        let rate =
            |f: fn(f64) -> bool| sepsis.then(|| rets.iter().filter(|&&r| f(r)).count() as f64 / nf);
        DatasetStats {
            domain: data.domain,
            trajectories: n,
            transitions: lens.iter().sum(),
            mean_return,
            sd_return,
            mean_length: lens.iter().sum::<usize>() as f64 / nf,
            min_length: lens.iter().copied().min().unwrap_or(0),
            max_length: lens.iter().copied().max().unwrap_or(0),
            death_rate: rate(|r| r < 0.0),
            discharge_rate: rate(|r| r > 0.0),
        }
    }
}

impl fmt::Display for DatasetStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {} trajectories, {} transitions, mean return {:.4} (sd {:.4}), mean length {:.2} ({}..={})",
            self.domain.name(),
            self.trajectories,
            self.transitions,
            self.mean_return,
            self.sd_return,
            self.mean_length,
            self.min_length,
            self.max_length
        )?;
        if let (Some(d), Some(c)) = (self.death_rate, self.discharge_rate) {
            write!(f, ", death {d:.4}, discharge {c:.4}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Step, Trajectory};

    #[test]
    fn stats_of_a_small_dataset() {
        let step = |r: f64| Step {
            obs: 0,
            features: vec![],
            action: 0,
            reward: r,
            behavior: vec![1.0],
            full_state: None,
        };
        let d = Dataset {
            domain: DomainKind::SepsisPomdp,
            trajectories: vec![
                Trajectory {
                    id: 0,
                    steps: vec![step(0.0), step(-1.0)],
                },
                Trajectory {
                    id: 1,
                    steps: vec![step(1.0)],
                },
                Trajectory {
                    id: 2,
                    steps: vec![step(0.0), step(0.0), step(0.0)],
                },
            ],
        };
        let s = DatasetStats::of(&d);
        assert_eq!(
            (s.trajectories, s.transitions, s.min_length, s.max_length),
            (3, 6, 1, 3)
        );
        assert_eq!(s.mean_return, 0.0);
        assert_eq!(s.death_rate, Some(1.0 / 3.0));
        assert!(s.to_string().contains("death 0.3333"));
    }
}
