//! A kind of task, defined once, with types at both ends: what it is given (its
//! parameters and its inputs) and what it makes (its output). Modelled on buck2's DICE
//! keys (`type Value`) and salsa's tracked functions: the planner adds a [`Task<K>`] to
//! the graph and gets back a [`Dep<K::Output>`], a handle it passes to the tasks that
//! read it; the stage gets the same handles back in its [`TaskKind::Inputs`] and reads
//! them with [`crate::TaskContext::get`]. No stage reads an input by position.
//!
//! Keys are still hashed over the inputs' keys in order ([`crate::Fingerprint`]): the
//! order is that of [`Inputs::keys`], written once per input type, and
//! [`Inputs::read`] rebuilds the handles from it.

use std::borrow::Cow;
use std::fmt;
use std::marker::PhantomData;
use std::sync::Arc;

use flow_cache::TaskKey;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::artifact::Artifact;
use crate::context::TaskContext;
pub use crate::dep::Dep;
use crate::error::{Error, StageError};
use crate::fingerprint::{Fingerprint, TaskSpec};
use crate::params::Params;

/// One kind of task, defined once: its name, its implementation version, the types of
/// its parameters, inputs and output, and how it runs. The planner builds tasks with
/// [`TaskKind::task`] (or [`TaskKind::template`]) and the stage decodes the same
/// [`TaskKind::Params`] and [`TaskKind::Inputs`], so a renamed field is a compile error
/// on one side or a decoding error at plan time ([`crate::StageRegistry::check`]), never
/// a silent default.
///
/// A stage's output must be a pure function of its parameters, its inputs and the
/// randomness of [`TaskContext::rng`]; bump the version whenever the output for the same
/// fingerprint would change (its encoding included).
pub trait TaskKind: Send + Sync + Sized + 'static {
    /// The kind name that appears in fingerprints, e.g. `train`.
    const NAME: &'static str;
    /// The implementation version of the kind as a whole.
    const VERSION: &'static str;
    /// The parameters, as hashed into keys. Use `#[serde(deny_unknown_fields)]`.
    type Params: Serialize + DeserializeOwned;
    /// The tasks it reads, as typed handles.
    type Inputs: Inputs<Self::Params>;
    /// What it makes.
    type Output: Artifact;

    /// The version of the implementation that runs these parameters. Kinds that dispatch
    /// to several implementations (one per algorithm, one per estimator) return a version
    /// per implementation, so a change to one re-runs only its own tasks.
    fn version(params: &Self::Params) -> Cow<'static, str> {
        let _ = params;
        Cow::Borrowed(Self::VERSION)
    }

    /// How many cores one task of these parameters occupies while it runs: the local
    /// executor counts a running task as this many of its `--jobs` slots (clamped to
    /// `--jobs`, so a task never waits for more slots than there are). Never part of the
    /// key by itself: a kind whose output depends on it must also keep it in its
    /// parameters.
    fn threads(_p: &Self::Params) -> usize {
        1
    }

    /// Whether a task of these parameters is cheap enough (milliseconds) to run in the
    /// process that coordinates a cluster run rather than as a job of its own, as
    /// Snakemake's `localrules` do. Only the Slurm executor asks.
    fn local(_p: &Self::Params) -> bool {
        false
    }

    /// A finer name for the cluster resources of a task of these parameters, below its
    /// kind: the Slurm executor looks up `<kind>.<variant>` (`train.bcq`) before
    /// `<kind>` and `default`. `None`: the kind's resources.
    fn variant(_p: &Self::Params) -> Option<String> {
        None
    }

    /// Computes the output.
    fn run(
        &self,
        params: Self::Params,
        inputs: Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Self::Output, StageError>;

    /// A task of this kind. The only way domain code should build a task (or, for many
    /// tasks with the same parameters, [`TaskKind::template`]).
    fn task(
        params: &Self::Params,
        inputs: &Self::Inputs,
        label: impl Into<String>,
    ) -> Result<Task<Self>, Error> {
        Ok(Self::template(params)?.task(inputs, label))
    }

    /// These parameters serialised and encoded once, for tasks that differ only in their
    /// inputs and labels.
    ///
    /// The parameters go straight to their canonical bytes and text (`canon_ser.rs`);
    /// what that writer leaves alone, and every template in a debug build (so every
    /// test checks it), also goes through the `serde_json::Value` tree, whose bytes and
    /// text are the definition.
    fn template(params: &Self::Params) -> Result<TaskTemplate<Self>, Error> {
        let version = Self::version(params).into_owned();
        let through_tree = || -> Result<(Vec<u8>, Params), Error> {
            let value = serde_json::to_value(params).map_err(|e| Error::Params {
                stage: Self::NAME.to_string(),
                msg: e.to_string(),
            })?;
            Ok((
                crate::fingerprint::prefix(Self::NAME, &version, &value),
                Params::new(&value),
            ))
        };
        let (prefix, params) = match crate::canon_ser::encode(params) {
            Some(e) => {
                let direct = (
                    crate::fingerprint::prefix_of_canon(Self::NAME, &version, &e.canon),
                    Params::from_text(e.text),
                );
                #[cfg(debug_assertions)]
                {
                    let tree = through_tree()?;
                    assert_eq!(direct.1.text(), tree.1.text(), "{} parameters", Self::NAME);
                    assert!(direct.0 == tree.0, "{} canonical bytes", Self::NAME);
                }
                direct
            }
            None => through_tree()?,
        };
        Ok(TaskTemplate {
            prefix: Arc::new(prefix),
            version,
            params,
            kind: PhantomData,
        })
    }
}

/// A kind's inputs as typed handles, and the order their keys are hashed in. `P` is the
/// kind's parameter type: an input list whose shape depends on the parameters (a
/// training reads a shared fit only if its algorithm has one) reads them to know it.
///
/// [`Inputs::read`] must consume exactly the keys [`Inputs::keys`] wrote, and must decide
/// from the parameters and the number of keys alone, never from their values: the plan
/// check relies on it to check the tasks of one template once.
pub trait Inputs<P>: Sized + Send {
    /// Appends the keys, in hashed order.
    fn keys(&self, out: &mut Vec<TaskKey>);
    /// The handles back from the keys a task was planned with.
    fn read(params: &P, keys: &mut KeyReader<'_>) -> Result<Self, String>;
}

/// The keys of a planned task, read front to back by [`Inputs::read`].
#[derive(Debug)]
pub struct KeyReader<'a> {
    keys: &'a [TaskKey],
    at: usize,
}

impl<'a> KeyReader<'a> {
    pub(crate) fn new(keys: &'a [TaskKey]) -> KeyReader<'a> {
        KeyReader { keys, at: 0 }
    }

    /// The next key, as a handle on a `T`.
    pub fn dep<T>(&mut self) -> Result<Dep<T>, String> {
        let k = self.keys.get(self.at).ok_or_else(|| {
            format!(
                "expects more than {} input(s), the task has {}",
                self.at,
                self.keys.len()
            )
        })?;
        self.at += 1;
        Ok(Dep::new(*k))
    }

    /// The next key if `present`.
    pub fn dep_if<T>(&mut self, present: bool) -> Result<Option<Dep<T>>, String> {
        present.then(|| self.dep()).transpose()
    }

    /// The next `n` keys.
    pub fn deps<T>(&mut self, n: usize) -> Result<Vec<Dep<T>>, String> {
        (0..n).map(|_| self.dep()).collect()
    }

    /// Every key left.
    pub fn rest<T>(&mut self) -> Vec<Dep<T>> {
        let rest = self.keys[self.at..].iter().map(|k| Dep::new(*k)).collect();
        self.at = self.keys.len();
        rest
    }

    /// The position of the next key.
    pub fn position(&self) -> usize {
        self.at
    }

    /// How many keys are left.
    pub fn remaining(&self) -> usize {
        self.keys.len() - self.at
    }

    /// Errors unless every key was read.
    pub(crate) fn finish(self) -> Result<(), String> {
        match self.remaining() {
            0 => Ok(()),
            n => Err(format!(
                "reads {} input(s), the task has {}",
                self.at,
                self.at + n
            )),
        }
    }
}

/// The inputs of `K` from a planned task's keys: every key read, none missing.
pub(crate) fn read_inputs<K: TaskKind>(
    params: &K::Params,
    keys: &[TaskKey],
) -> Result<K::Inputs, String> {
    let mut r = KeyReader::new(keys);
    let inputs = K::Inputs::read(params, &mut r).map_err(|e| format!("`{}` {e}", K::NAME))?;
    r.finish().map_err(|e| format!("`{}` {e}", K::NAME))?;
    Ok(inputs)
}

/// No inputs.
impl<P> Inputs<P> for () {
    fn keys(&self, _: &mut Vec<TaskKey>) {}
    fn read(_: &P, _: &mut KeyReader<'_>) -> Result<Self, String> {
        Ok(())
    }
}

/// One input.
impl<P, T: Send> Inputs<P> for Dep<T> {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        out.push(self.key());
    }
    fn read(_: &P, r: &mut KeyReader<'_>) -> Result<Self, String> {
        r.dep()
    }
}

/// Every key left (so only ever last in a tuple).
impl<P, T: Send> Inputs<P> for Vec<Dep<T>> {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        out.extend(self.iter().map(|d| d.key()));
    }
    fn read(_: &P, r: &mut KeyReader<'_>) -> Result<Self, String> {
        Ok(r.rest())
    }
}

macro_rules! tuple_inputs {
    ($($t:ident),+) => {
        /// Inputs in order.
        impl<P, $($t: Inputs<P>),+> Inputs<P> for ($($t,)+) {
            #[allow(non_snake_case)]
            fn keys(&self, out: &mut Vec<TaskKey>) {
                let ($($t,)+) = self;
                $($t.keys(out);)+
            }
            fn read(p: &P, r: &mut KeyReader<'_>) -> Result<Self, String> {
                Ok(($($t::read(p, r)?,)+))
            }
        }
    };
}
tuple_inputs!(A, B);
tuple_inputs!(A, B, C);

/// A planned task of kind `K`: its [`TaskSpec`] with its output type attached.
pub struct Task<K> {
    spec: TaskSpec,
    kind: PhantomData<fn() -> K>,
}

impl<K: TaskKind> Task<K> {
    /// The untyped task, as the graph, the index and the executors see it.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    /// The untyped task.
    pub fn into_spec(self) -> TaskSpec {
        self.spec
    }

    /// Its key.
    pub fn key(&self) -> TaskKey {
        self.spec.key()
    }

    /// The handle its readers take.
    pub fn dep(&self) -> Dep<K::Output> {
        Dep::new(self.spec.key())
    }

    /// Sets the AH pair it belongs to (presentation only).
    pub fn with_ah(self, ah: impl Into<String>) -> Task<K> {
        Task {
            spec: self.spec.with_ah(ah),
            kind: PhantomData,
        }
    }
}

impl<K> Clone for Task<K> {
    fn clone(&self) -> Self {
        Task {
            spec: self.spec.clone(),
            kind: PhantomData,
        }
    }
}

impl<K> fmt::Debug for Task<K> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.spec.fmt(f)
    }
}

impl<K> PartialEq for Task<K> {
    fn eq(&self, other: &Self) -> bool {
        self.spec == other.spec
    }
}

impl<K> From<Task<K>> for TaskSpec {
    fn from(t: Task<K>) -> TaskSpec {
        t.spec
    }
}

/// A kind and its parameters, serialised and canonically encoded once: an AH pair trains
/// on every subset with the same parameters, and every evaluation of a pipeline shares
/// its estimator's. Its tasks share one copy of the parameters and hash only their inputs
/// on top of the encoded prefix; their keys are those of [`TaskKind::task`].
pub struct TaskTemplate<K> {
    version: String,
    params: Params,
    prefix: Arc<Vec<u8>>,
    kind: PhantomData<fn() -> K>,
}

impl<K> Clone for TaskTemplate<K> {
    fn clone(&self) -> Self {
        TaskTemplate {
            version: self.version.clone(),
            params: self.params.clone(),
            prefix: self.prefix.clone(),
            kind: PhantomData,
        }
    }
}

impl<K> fmt::Debug for TaskTemplate<K> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TaskTemplate")
            .field("version", &self.version)
            .field("params", &self.params)
            .finish()
    }
}

impl<K: TaskKind> TaskTemplate<K> {
    /// The task with these inputs.
    pub fn task(&self, inputs: &K::Inputs, label: impl Into<String>) -> Task<K> {
        let mut keys = Vec::new();
        inputs.keys(&mut keys);
        let key = crate::fingerprint::key_of(&self.prefix, &keys);
        let fingerprint =
            Fingerprint::new(K::NAME, self.version.clone(), self.params.clone(), keys);
        Task {
            spec: TaskSpec::with_key(fingerprint, label, key),
            kind: PhantomData,
        }
    }
}

/// Tasks asked for at run time, typed by their kind (here rather than in `context.rs`, so
/// that the context does not depend on the kinds it runs).
impl TaskContext<'_> {
    /// Runs (or reads from the cache) another task and returns its output. Used for work
    /// whose identity is known only at run time, like retraining a selector's choice.
    pub fn require<K: TaskKind>(&self, task: &Task<K>) -> Result<K::Output, StageError> {
        let bytes = self.ensure_spec(task.spec())?;
        K::Output::decode(&bytes)
    }

    /// [`TaskContext::require`] for a task whose output the stage does not read (it is
    /// only needed in the cache): not decoded.
    pub fn ensure<K: TaskKind>(&self, task: &Task<K>) -> Result<Dep<K::Output>, StageError> {
        self.ensure_spec(task.spec())?;
        Ok(task.dep())
    }
}
