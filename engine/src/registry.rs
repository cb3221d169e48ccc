//! The task kinds a binary knows, by name ([`StageRegistry`]): where a stored task's
//! parameters and inputs are decoded into its kind's types, at plan time to check them
//! and at run time to run it.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::artifact::Artifact;
use crate::context::TaskContext;
use crate::dag::Dag;
use crate::error::{Error, StageError};
use crate::fingerprint::TaskSpec;
use crate::kind::{TaskKind, read_inputs};
use crate::params::Params;

/// The object-safe face of a [`TaskKind`], as the registry stores it.
trait ErasedKind: Send + Sync {
    /// The version these parameters run with, after checking that the parameters and
    /// the task's inputs decode.
    fn check(&self, spec: &TaskSpec) -> Result<String, String>;
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError>;
    /// [`TaskKind::threads`] of the task's parameters (1 if they do not decode).
    fn threads(&self, spec: &TaskSpec) -> usize;
    /// [`TaskKind::local`] (false if they do not decode).
    fn local(&self, spec: &TaskSpec) -> bool;
    /// [`TaskKind::variant`] (none if they do not decode).
    fn variant(&self, spec: &TaskSpec) -> Option<String>;
}

struct Erased<K>(K);

fn decode<K: TaskKind>(params: &Params) -> Result<K::Params, String> {
    params
        .decode::<K::Params>()
        .map_err(|e| format!("bad `{}` parameters: {e}", K::NAME))
}

impl<K: TaskKind> ErasedKind for Erased<K> {
    fn check(&self, spec: &TaskSpec) -> Result<String, String> {
        let params = decode::<K>(&spec.fingerprint.params)?;
        read_inputs::<K>(&params, &spec.fingerprint.inputs)?;
        Ok(K::version(&params).into_owned())
    }

    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let f = &ctx.spec().fingerprint;
        let params = decode::<K>(&f.params).map_err(StageError::msg)?;
        let have = K::version(&params);
        if have != f.version {
            return Err(StageError::msg(format!(
                "planned with {} version {}, this binary has {have}",
                K::NAME,
                f.version
            )));
        }
        let inputs = read_inputs::<K>(&params, &f.inputs).map_err(StageError::msg)?;
        self.0.run(params, inputs, ctx)?.encode()
    }

    fn threads(&self, spec: &TaskSpec) -> usize {
        decode::<K>(&spec.fingerprint.params).map_or(1, |p| K::threads(&p).max(1))
    }

    fn local(&self, spec: &TaskSpec) -> bool {
        decode::<K>(&spec.fingerprint.params).is_ok_and(|p| K::local(&p))
    }

    fn variant(&self, spec: &TaskSpec) -> Option<String> {
        decode::<K>(&spec.fingerprint.params)
            .ok()
            .and_then(|p| K::variant(&p))
    }
}

/// The task kinds a binary knows, by name.
#[derive(Default, Clone)]
pub struct StageRegistry {
    stages: BTreeMap<&'static str, Arc<dyn ErasedKind>>,
}

impl std::fmt::Debug for StageRegistry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.stages.keys()).finish()
    }
}

impl StageRegistry {
    /// An empty registry.
    pub fn new() -> StageRegistry {
        StageRegistry::default()
    }

    /// Registers a kind under its name (replacing one of the same name).
    pub fn register<K: TaskKind>(&mut self, kind: K) -> &mut Self {
        self.stages.insert(K::NAME, Arc::new(Erased(kind)));
        self
    }

    /// Whether a kind of this name is registered.
    pub fn contains(&self, kind: &str) -> bool {
        self.stages.contains_key(kind)
    }

    /// The registered kind names.
    pub fn names(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.stages.keys().copied()
    }

    fn get(&self, kind: &str) -> Result<&Arc<dyn ErasedKind>, Error> {
        self.stages
            .get(kind)
            .ok_or_else(|| Error::UnknownStage(kind.to_string()))
    }

    /// Checks that this binary can run `spec`: its kind is registered, its parameters
    /// and inputs decode into the kind's types, and its version is the one this binary
    /// implements.
    pub fn check(&self, spec: &TaskSpec) -> Result<(), Error> {
        let stage = self.get(spec.stage())?;
        let have = stage.check(spec).map_err(|msg| Error::Params {
            stage: format!("{} (task `{}`)", spec.stage(), spec.label),
            msg,
        })?;
        if have != spec.fingerprint.version {
            return Err(Error::VersionMismatch {
                key: spec.key().short(),
                stage: spec.stage().to_string(),
                planned: spec.fingerprint.version.clone(),
                have,
            });
        }
        Ok(())
    }

    /// [`StageRegistry::check`] for every task of a graph: run at plan time, so a planner
    /// and a stage that disagree fail before anything runs.
    /// The tasks are decoded on every core (the paper's grid has 54,612); the error
    /// reported is that of the earliest planned task that fails, whatever the cores.
    /// Tasks of one template share their parameters: once one of them passed, the
    /// others with as many inputs (same kind, same version, the very same parameters, so
    /// the same input layout: [`crate::Inputs::read`] looks at nothing else) are not
    /// decoded again.
    pub fn check_dag(&self, dag: &Dag) -> Result<(), Error> {
        let tasks: Vec<&TaskSpec> = dag.tasks().collect();
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let chunk = tasks.len().div_ceil(threads).max(1);
        let check_all = |c: &[&TaskSpec]| {
            let mut passed = std::collections::HashSet::new();
            c.iter().try_for_each(|t| {
                let f = &t.fingerprint;
                let shared = (
                    f.params.as_ptr(),
                    f.stage.as_str(),
                    f.version.as_str(),
                    f.inputs.len(),
                );
                if !passed.contains(&shared) {
                    self.check(t)?;
                    passed.insert(shared);
                }
                Ok(())
            })
        };
        std::thread::scope(|s| {
            let checks: Vec<_> = tasks
                .chunks(chunk)
                .map(|c| s.spawn(move || check_all(c)))
                .collect();
            checks
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                .collect::<Result<Vec<()>, Error>>()
                .map(drop)
        })
    }

    /// How many cores a task occupies while it runs ([`TaskKind::threads`]); 1 for a kind
    /// this registry does not know.
    pub fn threads(&self, spec: &TaskSpec) -> usize {
        self.get(spec.stage()).map_or(1, |s| s.threads(spec))
    }

    /// Whether a cluster run computes the task in its coordinating process
    /// ([`TaskKind::local`]).
    pub fn local(&self, spec: &TaskSpec) -> bool {
        self.get(spec.stage()).is_ok_and(|s| s.local(spec))
    }

    /// The task's resource variant ([`TaskKind::variant`]).
    pub fn variant(&self, spec: &TaskSpec) -> Option<String> {
        self.get(spec.stage()).ok().and_then(|s| s.variant(spec))
    }

    /// Decodes the task's parameters and inputs once, checks its version, runs it and
    /// encodes its output.
    pub(crate) fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        match self.get(ctx.spec().stage()) {
            Ok(s) => s.run(ctx),
            Err(e) => Err(StageError::msg(e.to_string())),
        }
    }
}

/// The engine's unit tests' task kind: its output is its parameters, and it reads any
/// number of inputs (which it ignores).
#[cfg(test)]
pub(crate) struct Echo;

#[cfg(test)]
impl TaskKind for Echo {
    const NAME: &'static str = "echo";
    const VERSION: &'static str = "1";
    type Params = serde_json::Value;
    type Inputs = Vec<crate::Dep<serde_json::Value>>;
    type Output = serde_json::Value;
    fn run(
        &self,
        p: Self::Params,
        _: Self::Inputs,
        _: &TaskContext<'_>,
    ) -> Result<serde_json::Value, StageError> {
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Dep, Fingerprint, Inputs, KeyReader};
    use flow_cache::TaskKey;
    use serde_json::json;

    fn deps(keys: &[TaskKey]) -> Vec<Dep<serde_json::Value>> {
        let mut r = KeyReader::new(keys);
        r.rest()
    }

    /// A template's tasks are the tasks `TaskKind::task` builds, keys included (the key is
    /// hashed from the template's prefix, not from the fingerprint), and share one copy of
    /// the parameters.
    #[test]
    fn template_tasks_equal_tasks_and_share_their_parameters() {
        let p = json!({"x": -0.0, "name": "n"});
        let t = Echo::template(&p).unwrap();
        let mut seen = Vec::new();
        for inputs in [vec![], vec![TaskKey::of(b"a")], vec![TaskKey::of(b"a"); 3]] {
            let from_template = t.task(&deps(&inputs), "l");
            let direct = Echo::task(&p, &deps(&inputs), "l").unwrap();
            assert_eq!(from_template, direct);
            assert_eq!(from_template.key(), from_template.spec().fingerprint.key());
            assert_eq!(from_template.spec().fingerprint.inputs, inputs);
            seen.push(from_template.into_spec());
        }
        assert!(Params::ptr_eq(
            &seen[0].fingerprint.params,
            &seen[2].fingerprint.params
        ));
        assert_ne!(seen[0].key(), seen[1].key());
    }

    /// A template's tasks are decoded once, but a task that shares the very parameters
    /// and claims another version is still refused, however far down the plan it is.
    #[test]
    fn check_dag_skips_only_the_twins_of_a_task_that_passed() {
        let mut registry = StageRegistry::new();
        registry.register(Echo);
        let t = Echo::template(&json!({"x": 1.0})).unwrap();
        let mut dag = Dag::new();
        let root = Echo::task(&json!({"x": 2.0}), &vec![], "root").unwrap();
        let mut last = dag.add_task(root).unwrap();
        for i in 0..50 {
            last = dag.add_task(t.task(&vec![last], format!("t{i}"))).unwrap();
        }
        registry.check_dag(&dag).unwrap();
        let twin = t.task(&vec![last], "twin").into_spec();
        let mut f = twin.fingerprint.clone();
        f.version = "0".into();
        assert!(Params::ptr_eq(&f.params, &twin.fingerprint.params));
        dag.add(TaskSpec::new(f, "old version")).unwrap();
        let err = registry.check_dag(&dag).unwrap_err();
        assert!(matches!(err, Error::VersionMismatch { .. }), "{err}");
    }

    /// A kind of two fixed inputs.
    struct Pair;
    impl TaskKind for Pair {
        const NAME: &'static str = "pair";
        const VERSION: &'static str = "1";
        type Params = serde_json::Value;
        type Inputs = (Dep<serde_json::Value>, Dep<serde_json::Value>);
        type Output = serde_json::Value;
        fn run(
            &self,
            _: Self::Params,
            (a, b): Self::Inputs,
            ctx: &TaskContext<'_>,
        ) -> Result<serde_json::Value, StageError> {
            Ok(json!([ctx.get(&a)?, ctx.get(&b)?]))
        }
    }

    /// A task planned with the wrong number of inputs for its kind is refused at plan
    /// time, whether it has too few or too many.
    #[test]
    fn a_task_whose_inputs_do_not_fit_its_kind_is_refused() {
        let mut registry = StageRegistry::new();
        registry.register(Pair);
        let (a, b) = (TaskKey::of(b"a"), TaskKey::of(b"b"));
        let good = Pair::task(&json!({}), &(Dep::new(a), Dep::new(b)), "good").unwrap();
        registry.check(good.spec()).unwrap();
        let mut keys = Vec::new();
        Inputs::<()>::keys(&(Dep::<()>::new(a), Dep::<()>::new(b)), &mut keys);
        assert_eq!(keys, [a, b], "tuples hash their keys in order");
        for inputs in [vec![a], vec![a, b, a]] {
            let f = Fingerprint::new("pair", "1", json!({}), inputs);
            let err = registry.check(&TaskSpec::new(f, "bad")).unwrap_err();
            assert!(err.to_string().contains("`pair`"), "{err}");
        }
    }
}
