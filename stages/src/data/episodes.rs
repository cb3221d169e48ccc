//! Continuous-control data: episodes of real-valued observations and actions, in the
//! episodes file of `docs/continuous-protocol.md` that flow and its Python worker both
//! read and write (magic `FLOWEPS1`, a JSON header, then little-endian `f32` arrays).
//!
//! flow itself only needs the episode structure (to split, take subsets and count) and
//! the returns (for statistics); the arrays are carried as they are, so a subset is the
//! same numbers the worker wrote, in the same order.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The first 8 bytes of every episodes file.
pub const MAGIC: &[u8; 8] = b"FLOWEPS1";

/// Largest header flow reads (a header lists one small object per episode).
const MAX_HEADER: u64 = 64 << 20;

named! {
    /// The formats of continuous-control datasets users bring.
    pub enum GymFormat ("format") {
        /// D4RL's HDF5 (`observations`, `actions`, `rewards`, `terminals`, `timeouts`).
        D4rl = "d4rl",
        /// A Minari dataset's `main_data.hdf5`.
        Minari = "minari",
        /// robomimic's HDF5 (`data/demo_*`).
        Robomimic = "robomimic",
    }
}

/// One episode's place in the arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeInfo {
    /// Its number of steps (at least 1).
    pub len: usize,
    /// Whether it ended in a terminal state (true) or was cut at a time limit.
    pub terminal: bool,
}

/// The header of an episodes file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodesHeader {
    /// The gymnasium id the data come from, if known.
    pub env: Option<String>,
    /// Length of an observation.
    pub obs_dim: usize,
    /// Length of an action.
    pub act_dim: usize,
    /// Total steps: the sum of the episodes' lengths.
    pub steps: usize,
    /// The episodes, in order.
    pub episodes: Vec<EpisodeInfo>,
}

/// A set of continuous-control episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Episodes {
    /// Shapes and episode boundaries.
    pub header: EpisodesHeader,
    /// `steps x obs_dim`, row-major.
    pub observations: Vec<f32>,
    /// `steps x act_dim`.
    pub actions: Vec<f32>,
    /// `steps`.
    pub rewards: Vec<f32>,
    /// `steps x obs_dim`.
    pub next_observations: Vec<f32>,
}

fn bad(what: impl Into<String>) -> Error {
    Error::Data(format!("episodes file: {}", what.into()))
}

/// Reads `n` little-endian `f32`s from `bytes` at `*at`, refusing non-finite values.
fn floats(bytes: &[u8], at: &mut usize, n: usize, field: &str) -> Result<Vec<f32>> {
    let len = n
        .checked_mul(4)
        .ok_or_else(|| bad(format!("`{field}` is too large")))?;
    let end = at
        .checked_add(len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| {
            bad(format!(
                "`{field}` needs {len} bytes at offset {at}, the file has {}",
                bytes.len()
            ))
        })?;
    let out: Vec<f32> = bytes[*at..end]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if let Some(i) = out.iter().position(|x| !x.is_finite()) {
        return Err(bad(format!("`{field}` value {i} is not finite")));
    }
    *at = end;
    Ok(out)
}

impl Episodes {
    /// Parses and checks an episodes file: magic, header, lengths that agree, finite
    /// numbers, nothing after the arrays.
    pub fn parse(bytes: &[u8]) -> Result<Episodes> {
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(bad("does not start with `FLOWEPS1`"));
        }
        let h_len = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
        if h_len > MAX_HEADER || 16 + h_len > bytes.len() as u64 {
            return Err(bad(format!("header length {h_len} is out of range")));
        }
        let mut at = 16 + h_len as usize;
        let header: EpisodesHeader =
            serde_json::from_slice(&bytes[16..at]).map_err(|e| bad(format!("header: {e}")))?;
        header.check()?;
        let (t, o, a) = (header.steps, header.obs_dim, header.act_dim);
        let too_big = || bad("the header's sizes overflow");
        let observations = floats(
            bytes,
            &mut at,
            t.checked_mul(o).ok_or_else(too_big)?,
            "observations",
        )?;
        let actions = floats(
            bytes,
            &mut at,
            t.checked_mul(a).ok_or_else(too_big)?,
            "actions",
        )?;
        let rewards = floats(bytes, &mut at, t, "rewards")?;
        let next_observations = floats(bytes, &mut at, t * o, "next_observations")?;
        if at != bytes.len() {
            return Err(bad(format!("{} bytes follow the arrays", bytes.len() - at)));
        }
        Ok(Episodes {
            header,
            observations,
            actions,
            rewards,
            next_observations,
        })
    }

    /// The file's bytes: deterministic (the header's JSON in field order).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::to_vec(&self.header).expect("a header serialises");
        let floats = self.observations.len()
            + self.actions.len()
            + self.rewards.len()
            + self.next_observations.len();
        let mut out = Vec::with_capacity(16 + header.len() + 4 * floats);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(&header);
        for xs in [
            &self.observations,
            &self.actions,
            &self.rewards,
            &self.next_observations,
        ] {
            for x in xs {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        out
    }

    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.header.episodes.len()
    }

    /// Whether there are no episodes.
    pub fn is_empty(&self) -> bool {
        self.header.episodes.is_empty()
    }

    /// The step range of each episode.
    fn ranges(&self) -> Vec<std::ops::Range<usize>> {
        let mut at = 0;
        self.header
            .episodes
            .iter()
            .map(|e| {
                at += e.len;
                at - e.len..at
            })
            .collect()
    }

    /// Each episode's undiscounted return.
    pub fn returns(&self) -> Vec<f64> {
        self.ranges()
            .into_iter()
            .map(|r| self.rewards[r].iter().map(|&x| f64::from(x)).sum())
            .collect()
    }

    /// The episodes numbered `ids` (0-based, ascending), in that order.
    pub fn subset(&self, ids: &[u32]) -> Result<Episodes> {
        let ranges = self.ranges();
        let (o, a) = (self.header.obs_dim, self.header.act_dim);
        let mut out = Episodes {
            header: EpisodesHeader {
                episodes: Vec::with_capacity(ids.len()),
                steps: 0,
                ..self.header.clone()
            },
            observations: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_observations: Vec::new(),
        };
        for &id in ids {
            let r = ranges
                .get(id as usize)
                .ok_or_else(|| bad(format!("no episode {id} among {}", ranges.len())))?
                .clone();
            out.header.episodes.push(self.header.episodes[id as usize]);
            out.header.steps += r.len();
            out.observations
                .extend_from_slice(&self.observations[r.start * o..r.end * o]);
            out.actions
                .extend_from_slice(&self.actions[r.start * a..r.end * a]);
            out.rewards.extend_from_slice(&self.rewards[r.clone()]);
            out.next_observations
                .extend_from_slice(&self.next_observations[r.start * o..r.end * o]);
        }
        Ok(out)
    }

    /// `parts` one after another (a mixture's components): their episodes in order, with
    /// the first part's env. The parts must agree on the env and the dimensions.
    pub fn concat(parts: Vec<Episodes>) -> Result<Episodes> {
        let mut parts = parts.into_iter();
        let mut out = parts.next().ok_or_else(|| bad("nothing to concatenate"))?;
        for (i, p) in parts.enumerate() {
            let (h, o) = (&p.header, &out.header);
            if (&h.env, h.obs_dim, h.act_dim) != (&o.env, o.obs_dim, o.act_dim) {
                return Err(bad(format!(
                    "part {} is {:?} of {} observations and {} actions, part 0 {:?} of {} and {}",
                    i + 1,
                    h.env,
                    h.obs_dim,
                    h.act_dim,
                    o.env,
                    o.obs_dim,
                    o.act_dim
                )));
            }
            out.header.steps += h.steps;
            out.header.episodes.extend_from_slice(&h.episodes);
            out.observations.extend_from_slice(&p.observations);
            out.actions.extend_from_slice(&p.actions);
            out.rewards.extend_from_slice(&p.rewards);
            out.next_observations
                .extend_from_slice(&p.next_observations);
        }
        out.header.check()?;
        Ok(out)
    }
}

impl EpisodesHeader {
    /// Dimensions at least 1, every episode at least one step, lengths that sum to `steps`.
    fn check(&self) -> Result<()> {
        if self.obs_dim == 0 || self.act_dim == 0 {
            return Err(bad("`obs_dim` and `act_dim` must be at least 1"));
        }
        if self.episodes.is_empty() {
            return Err(bad("`episodes` is empty"));
        }
        if let Some(i) = self.episodes.iter().position(|e| e.len == 0) {
            return Err(bad(format!("episode {i} has no step")));
        }
        let sum = self
            .episodes
            .iter()
            .try_fold(0usize, |s, e| s.checked_add(e.len));
        if sum != Some(self.steps) {
            return Err(bad(format!(
                "the episodes' lengths sum to {sum:?}, `steps` says {}",
                self.steps
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Two episodes of a 2-d observation, 1-d action: lengths 2 (terminal) and 1 (cut).
    pub(crate) fn small() -> Episodes {
        Episodes {
            header: EpisodesHeader {
                env: Some("Test-v0".into()),
                obs_dim: 2,
                act_dim: 1,
                steps: 3,
                episodes: vec![
                    EpisodeInfo {
                        len: 2,
                        terminal: true,
                    },
                    EpisodeInfo {
                        len: 1,
                        terminal: false,
                    },
                ],
            },
            observations: vec![0.0, 0.5, 1.0, 1.5, 2.0, 2.5],
            actions: vec![-1.0, 0.25, 1.0],
            rewards: vec![1.0, 2.0, 4.0],
            next_observations: vec![1.0, 1.5, 9.0, 9.5, 3.0, 3.5],
        }
    }

    #[test]
    fn round_trips_and_takes_subsets_by_episode() {
        let e = small();
        let bytes = e.to_bytes();
        assert_eq!(&bytes[..8], MAGIC);
        assert_eq!(Episodes::parse(&bytes).unwrap(), e);
        assert_eq!(e.returns(), vec![3.0, 4.0]);
        let second = e.subset(&[1]).unwrap();
        assert_eq!(second.header.steps, 1);
        assert_eq!(second.observations, vec![2.0, 2.5]);
        assert_eq!(second.next_observations, vec![3.0, 3.5]);
        assert!(!second.header.episodes[0].terminal);
        assert_eq!(e.subset(&[0, 1]).unwrap(), e);
        assert!(e.subset(&[2]).is_err());
    }

    #[test]
    fn concatenation_keeps_the_parts_in_order_and_refuses_other_shapes() {
        let e = small();
        let two = Episodes::concat(vec![e.clone(), e.subset(&[1]).unwrap()]).unwrap();
        assert_eq!(two.len(), 3);
        assert_eq!(two.header.steps, 4);
        assert_eq!(two.subset(&[0, 1]).unwrap(), e);
        assert_eq!(two.subset(&[2]).unwrap(), e.subset(&[1]).unwrap());
        assert_eq!(Episodes::parse(&two.to_bytes()).unwrap(), two);
        assert_eq!(Episodes::concat(vec![e.clone()]).unwrap(), e);
        let mut other = small();
        other.header.env = Some("Other-v0".into());
        let msg = Episodes::concat(vec![e.clone(), other])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("part 1"), "{msg}");
        assert!(Episodes::concat(Vec::new()).is_err());
    }

    #[test]
    fn malformed_files_are_refused_with_what_is_wrong() {
        let good = small().to_bytes();
        let err = |b: &[u8]| Episodes::parse(b).unwrap_err().to_string();
        assert!(err(b"NOTMAGIC00000000").contains("FLOWEPS1"));
        assert!(err(&good[..good.len() - 4]).contains("next_observations"));
        let mut extra = good.clone();
        extra.push(0);
        assert!(err(&extra).contains("1 bytes follow"));
        let mut nan = small();
        nan.rewards[1] = f32::NAN;
        assert!(err(&nan.to_bytes()).contains("`rewards` value 1 is not finite"));
        let mut sum = small();
        sum.header.steps = 4;
        assert!(err(&sum.to_bytes()).contains("sum to"));
        let mut huge = good.clone();
        huge[8..16].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(err(&huge).contains("header length"));
    }
}
