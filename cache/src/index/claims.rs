//! Claims: which live process computes a task right now. Taken in `IMMEDIATE`
//! transactions; a claim is taken over when its holder's process is gone (same host) or
//! its heartbeat is older than [`STALE_AFTER_SECS`] (other hosts).

use rusqlite::{OptionalExtension, TransactionBehavior, params};

use super::Index;
use crate::error::Result;
use crate::owner::now;
use crate::{Owner, TaskKey};

/// Seconds without a heartbeat after which a claim held on another host is taken over.
/// Claims on this host are judged by whether their process still runs.
pub const STALE_AFTER_SECS: f64 = 120.0;

/// The outcome of trying to claim a task.
#[derive(Debug, Clone, PartialEq)]
pub enum Claim {
    /// The caller now owns the task and must compute it, then [`Index::record`] or
    /// [`Index::release`].
    Acquired,
    /// Someone already finished it.
    Done,
    /// A live process is computing it.
    HeldBy(Owner),
}

/// Whether the holder of a claim or a run is alive: on this host the process table is the
/// truth (a long task without heartbeats is alive); on other hosts only the heartbeat can
/// tell.
pub(super) fn alive(holder: &Owner, heartbeat: f64) -> bool {
    if holder.host == crate::owner::hostname() {
        !holder.is_dead_locally()
    } else {
        now() - heartbeat <= STALE_AFTER_SECS
    }
}

/// `HH:MM:SS UTC` of a Unix time, for log lines.
fn clock(t: f64) -> String {
    let s = t.max(0.0) as u64 % 86_400;
    format!("{:02}:{:02}:{:02} UTC", s / 3600, s / 60 % 60, s % 60)
}

/// What a process says once when it starts waiting for another host's claim.
fn remote_wait_message(key: &TaskKey, holder: &Owner, heartbeat: f64, at: f64) -> String {
    let until = heartbeat + STALE_AFTER_SECS;
    format!(
        "task {} is being computed on host {} (pid {}): waiting for its result; if that host \
         stops sending heartbeats, its claim is taken over at {} (in {:.0} s)",
        key.short(),
        holder.host,
        holder.pid,
        clock(until),
        (until - at).max(0.0)
    )
}

impl Index {
    /// Tries to claim `key` for `owner`. A claim whose holder is dead (same host) or silent
    /// for [`STALE_AFTER_SECS`] (other hosts) is taken over.
    pub fn claim(&self, key: &TaskKey, owner: &Owner) -> Result<Claim> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            let claim = self.claim_in(&tx, key, owner)?;
            tx.commit()?;
            Ok(claim)
        })
    }

    /// [`Index::claim`] inside a transaction of the caller's.
    pub(super) fn claim_in(
        &self,
        tx: &rusqlite::Transaction<'_>,
        key: &TaskKey,
        owner: &Owner,
    ) -> rusqlite::Result<Claim> {
        let k = key.to_hex();
        let done: Option<i64> = tx
            .prepare_cached("SELECT 1 FROM results WHERE key = ?1")?
            .query_row([&k], |r| r.get(0))
            .optional()?;
        if done.is_some() {
            return Ok(Claim::Done);
        }
        let held: Option<(String, i64, i64, f64)> = tx
            .prepare_cached("SELECT host, pid, start, heartbeat FROM claims WHERE key = ?1")?
            .query_row([&k], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
            .optional()?;
        if let Some((host, pid, start, heartbeat)) = held {
            let holder = Owner {
                host,
                pid: pid as u32,
                start: start as u64,
            };
            if holder != *owner && alive(&holder, heartbeat) {
                if holder.host != owner.host {
                    self.announce_remote_wait(key, &holder, heartbeat);
                }
                return Ok(Claim::HeldBy(holder));
            }
            if holder != *owner {
                tracing::info!(task = %key.short(), holder = ?holder, "taking over a dead claim");
            }
        }
        tx.prepare_cached(
            "INSERT OR REPLACE INTO claims (key, host, pid, start, heartbeat) VALUES (?1, ?2, ?3, ?4, ?5)",
        )?
        .execute(params![k, owner.host, owner.pid, owner.start as i64, now()])?;
        Ok(Claim::Acquired)
    }

    /// Says once per (task, holder) that this process waits for another host's claim, and
    /// until when at the latest: silence for two minutes looks like a hang.
    fn announce_remote_wait(&self, key: &TaskKey, holder: &Owner, heartbeat: f64) -> bool {
        let first = self
            .announced
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert((key.to_hex(), holder.host.clone(), holder.pid));
        if first {
            tracing::info!("{}", remote_wait_message(key, holder, heartbeat, now()));
        }
        first
    }

    /// Gives a claim back without a result (the task failed or the run was interrupted).
    pub fn release(&self, key: &TaskKey, owner: &Owner) -> Result<()> {
        self.with(|c| {
            c.prepare_cached("DELETE FROM claims WHERE key = ?1 AND host = ?2 AND pid = ?3")?
                .execute(params![key.to_hex(), owner.host, owner.pid])
                .map(drop)
        })
    }

    /// Refreshes the heartbeat of every claim and live run `owner` holds.
    pub fn heartbeat(&self, owner: &Owner) -> Result<()> {
        self.with(|c| {
            let t = now();
            c.prepare_cached("UPDATE claims SET heartbeat = ?1 WHERE host = ?2 AND pid = ?3")?
                .execute(params![t, owner.host, owner.pid])?;
            c.prepare_cached(
                "UPDATE runs SET heartbeat = ?1 WHERE host = ?2 AND pid = ?3 AND start = ?4",
            )?
            .execute(params![t, owner.host, owner.pid, owner.start as i64])
            .map(drop)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ContentHash;
    use crate::index::fixtures::row;

    #[test]
    fn silent_claims_expire_only_for_other_hosts() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let me = Owner::current();
        let neighbour = Owner {
            pid: 1,
            start: 0,
            host: me.host.clone(),
        };
        let remote = Owner {
            pid: 7,
            start: 7,
            host: "node-b".into(),
        };
        let (k1, k2) = (TaskKey::of(b"long"), TaskKey::of(b"remote"));
        assert_eq!(ix.claim(&k1, &me).unwrap(), Claim::Acquired);
        assert_eq!(ix.claim(&k2, &remote).unwrap(), Claim::Acquired);
        ix.with(|c| c.execute("UPDATE claims SET heartbeat = 0", []).map(drop))
            .unwrap();
        // A live process on this host keeps its claim however long it is silent.
        assert!(matches!(
            ix.claim(&k1, &neighbour).unwrap(),
            Claim::HeldBy(_)
        ));
        // A silent claim from another host is taken over.
        assert_eq!(ix.claim(&k2, &me).unwrap(), Claim::Acquired);
        // The first holder's late result does not delete the new holder's claim.
        let mut late = row(k2);
        late.host = remote.host.clone();
        late.pid = remote.pid;
        ix.record(&late).unwrap();
        let held: i64 = ix
            .with(|c| {
                c.query_row(
                    "SELECT COUNT(*) FROM claims WHERE key = ?1",
                    [k2.to_hex()],
                    |r| r.get(0),
                )
            })
            .unwrap();
        assert_eq!(held, 1);
    }

    #[test]
    fn claim_record_and_take_over_dead_claims() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let k = TaskKey::of(b"k");
        let me = Owner::current();
        assert_eq!(ix.claim(&k, &me).unwrap(), Claim::Acquired);
        assert_eq!(ix.claim(&k, &me).unwrap(), Claim::Acquired);
        let other = Owner {
            pid: me.pid,
            start: me.start,
            host: "other".into(),
        };
        assert!(matches!(ix.claim(&k, &other).unwrap(), Claim::HeldBy(_)));
        ix.record(&row(k)).unwrap();
        assert_eq!(ix.claim(&k, &other).unwrap(), Claim::Done);
        assert_eq!(
            ix.result(&k).unwrap().unwrap().artifact,
            ContentHash::of(b"a")
        );

        let k2 = TaskKey::of(b"k2");
        let ghost = Owner {
            pid: u32::MAX - 1,
            ..me.clone()
        };
        assert_eq!(ix.claim(&k2, &ghost).unwrap(), Claim::Acquired);
        assert_eq!(
            ix.claim(&k2, &me).unwrap(),
            Claim::Acquired,
            "dead holder is taken over"
        );
        ix.release(&k2, &me).unwrap();
        ix.forget(&k).unwrap();
        assert!(ix.result(&k).unwrap().is_none());
        assert_eq!(ix.execution_counts().unwrap(), vec![(k, 1)]);
    }

    #[test]
    fn waiting_for_another_hosts_claim_is_said_once_with_its_deadline() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let remote = Owner {
            host: "node-b".into(),
            pid: 7,
            start: 7,
        };
        let k = TaskKey::of(b"remote");
        assert_eq!(ix.claim(&k, &remote).unwrap(), Claim::Acquired);
        let hb = 86_400.0 * 20_000.0 + 3600.0 * 13.0 + 60.0 * 50.0 + 43.0;
        let msg = remote_wait_message(&k, &remote, hb, hb + 20.0);
        assert!(
            msg.contains("host node-b")
                && msg.contains("pid 7")
                && msg.contains(&k.short())
                && msg.contains(&clock(hb + STALE_AFTER_SECS))
                && msg.contains("in 100 s"),
            "{msg}"
        );
        assert_eq!(clock(hb), "13:50:43 UTC");
        assert_eq!(clock(hb + STALE_AFTER_SECS), "13:52:43 UTC");
        let me = Owner::current();
        assert!(matches!(ix.claim(&k, &me).unwrap(), Claim::HeldBy(_)));
        assert!(
            !ix.announce_remote_wait(&k, &remote, hb),
            "announced on the first claim"
        );
        assert!(matches!(ix.claim(&k, &me).unwrap(), Claim::HeldBy(_)));
        assert!(ix.announce_remote_wait(&TaskKey::of(b"other"), &remote, hb));
    }
}
