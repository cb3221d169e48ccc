//! Inputs decoded once per process: [`crate::TaskContext::input_shared`].
//!
//! In a grid every training and every evaluation reads a subset's dataset, hundreds of
//! tasks per subset, and decoding its JSON (about a megabyte for 500 Sepsis trajectories)
//! cost more than many of those tasks' own work. The bytes are still read and rehashed
//! by every task that reads them (a task trusts nothing it did not check); only the
//! decoding is shared. Entries are keyed by the bytes' content hash and the decoded type,
//! so a value always belongs to exactly the bytes the task just verified, and the least
//! recently used are dropped beyond a budget counted in input bytes.

use std::any::{Any, TypeId};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use flow_cache::{ContentHash, KeyMap, TaskKey};

/// Input bytes whose decoded values are kept at most: 64 MiB. The paper grid's 31 subsets
/// of the N=1000 Sepsis data are 37 MB, read by every pair; its 1,008 shared fits another
/// 164 MB, each read by 7 or 12 pairs, which the plan's order (pair after pair) puts far
/// apart. The subsets stay; a fit beyond the budget is decoded again (a millisecond, against
/// its readers' trainings of tens to hundreds) rather than held.
pub(crate) const BUDGET_BYTES: usize = 64 << 20;

type Value = Arc<dyn Any + Send + Sync>;

/// One decoded value, filled by the first task that needs it; the others wait on its
/// lock rather than decode the same bytes again.
type Slot = Arc<Mutex<Option<Value>>>;

/// The memo: values by (content, type), with their input size and last use.
#[derive(Default)]
pub(crate) struct Decoded {
    inner: Mutex<Entries>,
}

#[derive(Default)]
struct Entries {
    map: HashMap<(ContentHash, TypeId), (Slot, usize, u64)>,
    bytes: usize,
    clock: u64,
    /// The task each decoded content was read as (by any reader), and how many such
    /// tasks each content has: [`Decoded::release`] forgets a content with its last task.
    read_as: KeyMap<TaskKey, ContentHash>,
    tasks_of: HashMap<ContentHash, usize>,
}

impl Entries {
    /// The slot of `id`, made if new, marked as just used; then the oldest beyond the
    /// budget are dropped (a slot in use lives on with its users).
    fn slot(&mut self, id: (ContentHash, TypeId), len: usize) -> Slot {
        self.clock += 1;
        let now = self.clock;
        if let Some((slot, _, used)) = self.map.get_mut(&id) {
            *used = now;
            return slot.clone();
        }
        let slot = Slot::default();
        self.map.insert(id, (slot.clone(), len, now));
        self.bytes += len;
        while self.bytes > BUDGET_BYTES && self.map.len() > 1 {
            let Some((&oldest, _)) = self
                .map
                .iter()
                .filter(|(k, _)| **k != id)
                .min_by_key(|(_, (_, _, used))| *used)
            else {
                break;
            };
            self.forget(&oldest);
        }
        slot
    }

    fn forget(&mut self, id: &(ContentHash, TypeId)) {
        if let Some((_, n, _)) = self.map.remove(id) {
            self.bytes -= n;
        }
    }

    /// Notes that `hash` is the artifact of task `key`.
    fn note(&mut self, key: TaskKey, hash: ContentHash) {
        if self.read_as.insert(key, hash).is_none() {
            *self.tasks_of.entry(hash).or_default() += 1;
        }
    }
}

impl Decoded {
    /// The value of type `T` decoded from bytes of hash `hash` and length `len`, from the
    /// memo or from `decode`. The memo's lock is not held while decoding, so threads
    /// decode different inputs side by side; a thread that needs a value another is
    /// decoding waits for it. A failed decode keeps nothing.
    pub(crate) fn get_or_decode<T, E>(
        &self,
        key: TaskKey,
        hash: ContentHash,
        len: usize,
        decode: impl FnOnce() -> Result<T, E>,
    ) -> Result<Arc<T>, E>
    where
        T: Send + Sync + 'static,
    {
        let id = (hash, TypeId::of::<T>());
        let slot = {
            let mut entries = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            entries.note(key, hash);
            entries.slot(id, len)
        };
        let mut value = slot.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(v) = value.as_ref()
            && let Ok(t) = v.clone().downcast::<T>()
        {
            return Ok(t);
        }
        match decode() {
            Ok(t) => {
                let t = Arc::new(t);
                *value = Some(t.clone());
                Ok(t)
            }
            Err(e) => {
                drop(value);
                let mut entries = self.inner.lock().unwrap_or_else(|p| p.into_inner());
                if entries
                    .map
                    .get(&id)
                    .is_some_and(|(s, _, _)| Arc::ptr_eq(s, &slot))
                {
                    entries.forget(&id);
                }
                Err(e)
            }
        }
    }

    /// Task `key` has no reader left to run: the values decoded from its artifact go,
    /// unless another task that is not released has the very same bytes. A reader that
    /// comes after all (a task asked for at run time) decodes them again.
    pub(crate) fn release(&self, key: &TaskKey) {
        let mut entries = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        let Some(hash) = entries.read_as.remove(key) else {
            return;
        };
        let left = entries.tasks_of.get_mut(&hash).map(|n| {
            *n -= 1;
            *n
        });
        if left == Some(0) {
            entries.tasks_of.remove(&hash);
            let ids: Vec<_> = entries
                .map
                .keys()
                .filter(|id| id.0 == hash)
                .copied()
                .collect();
            for id in ids {
                entries.forget(&id);
            }
        }
    }

    /// How many values are kept (tests).
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.inner.lock().unwrap().map.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: TaskKey = TaskKey([7; 32]);

    #[test]
    fn a_value_is_decoded_once_per_content_and_type() {
        let memo = Decoded::default();
        let h = ContentHash::of(b"[1,2]");
        let mut calls = 0;
        for _ in 0..3 {
            let v: Arc<Vec<u32>> = memo
                .get_or_decode(K, h, 5, || {
                    calls += 1;
                    Ok::<_, ()>(vec![1, 2])
                })
                .unwrap();
            assert_eq!(*v, [1, 2]);
        }
        assert_eq!(calls, 1);
        // Another type from the same bytes is its own entry; other bytes too.
        let n: Arc<usize> = memo.get_or_decode(K, h, 5, || Ok::<_, ()>(2)).unwrap();
        assert_eq!(*n, 2);
        let other: Arc<Vec<u32>> = memo
            .get_or_decode(K, ContentHash::of(b"[3]"), 3, || Ok::<_, ()>(vec![3]))
            .unwrap();
        assert_eq!(*other, [3]);
        assert_eq!(memo.len(), 3);
        // A failed decode is not kept.
        let err = memo.get_or_decode::<u8, _>(K, ContentHash::of(b"x"), 1, || Err("bad"));
        assert_eq!(err.unwrap_err(), "bad");
        assert_eq!(memo.len(), 3);
    }

    #[test]
    fn a_released_task_takes_its_values_along_unless_another_task_has_its_bytes() {
        let memo = Decoded::default();
        let (a, b, c) = (TaskKey([1; 32]), TaskKey([2; 32]), TaskKey([3; 32]));
        let h = ContentHash::of(b"[1]");
        let other = ContentHash::of(b"[2]");
        // `a` and `b` made the same bytes; `c` other bytes. Two types from `a`'s bytes.
        memo.get_or_decode(a, h, 3, || Ok::<_, ()>(vec![1u32]))
            .unwrap();
        memo.get_or_decode(a, h, 3, || Ok::<_, ()>(1usize)).unwrap();
        memo.get_or_decode(b, h, 3, || Ok::<_, ()>(vec![9u32]))
            .unwrap();
        memo.get_or_decode(c, other, 3, || Ok::<_, ()>(vec![2u32]))
            .unwrap();
        assert_eq!(memo.len(), 3);
        memo.release(&a);
        assert_eq!(memo.len(), 3, "`b` still has those bytes");
        memo.release(&b);
        assert_eq!(memo.len(), 1);
        memo.release(&b);
        memo.release(&TaskKey([4; 32]));
        assert_eq!(memo.len(), 1);
        // Read again after its release: decoded again.
        let mut decoded = false;
        memo.get_or_decode(a, h, 3, || {
            decoded = true;
            Ok::<_, ()>(vec![1u32])
        })
        .unwrap();
        assert!(decoded);
        assert_eq!(memo.inner.lock().unwrap().bytes, 6);
    }

    #[test]
    fn the_least_recently_used_go_beyond_the_budget() {
        let memo = Decoded::default();
        let third = BUDGET_BYTES / 3 + 1;
        let key = |i: u8| ContentHash::of(&[i]);
        for i in 0..2 {
            memo.get_or_decode(K, key(i), third, || Ok::<_, ()>(i))
                .unwrap();
        }
        // Touch 0, so 1 is the oldest when 2 pushes the total over the budget.
        memo.get_or_decode(K, key(0), third, || Ok::<_, ()>(9))
            .unwrap();
        memo.get_or_decode(K, key(2), third, || Ok::<_, ()>(2))
            .unwrap();
        assert_eq!(memo.len(), 2);
        let mut decoded = false;
        memo.get_or_decode(K, key(1), third, || {
            decoded = true;
            Ok::<_, ()>(1)
        })
        .unwrap();
        assert!(decoded, "1 was dropped");
        // Bringing 1 back dropped 0, now the oldest.
        let zero = memo
            .get_or_decode(K, key(0), third, || Ok::<_, ()>(7))
            .unwrap();
        assert_eq!(*zero, 7);
    }
}
