//! [`Dep`]: a planned task's key with the type of what it makes.

use std::fmt;
use std::marker::PhantomData;

use flow_cache::TaskKey;

/// A handle on a planned task whose output is a `T`: what the planner passes to the
/// tasks that read it, and what a stage reads with [`TaskContext::get`]. It is a key
/// with a type: the graph hands them out ([`crate::Dag::add_task`]), a stage gets them
/// back in its inputs, and the compiler checks that a task reading a `T` is given a task
/// that makes one.
pub struct Dep<T> {
    key: TaskKey,
    output: PhantomData<fn() -> T>,
}

impl<T> Dep<T> {
    pub(crate) fn new(key: TaskKey) -> Dep<T> {
        Dep {
            key,
            output: PhantomData,
        }
    }

    /// The task's key.
    pub fn key(&self) -> TaskKey {
        self.key
    }
}

impl<T> Clone for Dep<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Dep<T> {}
impl<T> PartialEq for Dep<T> {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}
impl<T> Eq for Dep<T> {}
impl<T> std::hash::Hash for Dep<T> {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.key.hash(h)
    }
}
impl<T> fmt::Debug for Dep<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ty = std::any::type_name::<T>();
        let ty = ty.rsplit("::").next().unwrap_or(ty);
        write!(f, "Dep<{ty}>({})", self.key.short())
    }
}
