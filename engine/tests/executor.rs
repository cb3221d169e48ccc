//! The executor on toy stages: caching, determinism across job counts and orders,
//! failure handling, corruption recovery, concurrent runners and run-time tasks.
#![allow(clippy::unwrap_used)]

use std::sync::{Arc, Mutex};

use flow_engine::{
    Cache, Dag, Dep, Event, Executor, Fingerprint, LocalExecutor, Reporter, Runner, StageError,
    StageRegistry, TaskContext, TaskKey, TaskKind, TaskSpec,
};
use rand::Rng;
use serde_json::Value;
use serde_json::json;

/// Emits its `value` parameter.
struct Const;
impl TaskKind for Const {
    const NAME: &'static str = "const";
    const VERSION: &'static str = "1";
    type Params = Value;
    type Inputs = ();
    type Output = Value;
    fn run(&self, params: Value, _: (), _: &TaskContext<'_>) -> Result<Value, StageError> {
        Ok(params["value"].clone())
    }
}

/// Sums its inputs and adds a number from the task's random stream; sleeps a little so
/// runs overlap, unless `quick` (then it is cheap, and workers batch it).
struct Mix;
impl TaskKind for Mix {
    const NAME: &'static str = "mix";
    const VERSION: &'static str = "1";
    type Params = Value;
    type Inputs = Vec<Dep<Value>>;
    type Output = Value;
    fn run(
        &self,
        params: Value,
        inputs: Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Value, StageError> {
        let mut sum: u64 = 0;
        for i in &inputs {
            let v = ctx
                .get(i)?
                .as_u64()
                .ok_or_else(|| StageError::msg("not a number"))?;
            sum = sum.wrapping_add(v);
        }
        if params["fail"] == json!(true) {
            return Err(StageError::msg("asked to fail"));
        }
        if params["quick"] != json!(true) {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let noise: u64 = ctx.rng().random_range(0..1000);
        Ok(json!(sum + noise))
    }
}

/// Asks at run time for a `mix` task over its input.
struct Dynamic;
impl TaskKind for Dynamic {
    const NAME: &'static str = "dynamic";
    const VERSION: &'static str = "1";
    type Params = Value;
    type Inputs = Vec<Dep<Value>>;
    type Output = Value;
    fn run(
        &self,
        params: Value,
        inputs: Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Value, StageError> {
        let input: TaskKey = serde_json::from_value(params["of"].clone()).unwrap();
        assert_eq!(inputs[0].key(), input);
        let child = Mix::task(
            &json!({"dyn": true, "quick": params["quick"]}),
            &vec![inputs[0]],
            "dyn child",
        )?;
        ctx.require(&child)
    }
}

fn registry() -> Arc<StageRegistry> {
    let mut r = StageRegistry::new();
    r.register(Const).register(Mix).register(Dynamic);
    Arc::new(r)
}

/// What kind of event came, in order (events borrow their strings, so none is kept).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Seen {
    Started,
    Finished,
    Other,
}

#[derive(Default)]
struct Recorder(Mutex<Vec<Seen>>);
impl Reporter for Recorder {
    fn event(&self, e: &Event<'_>) {
        let seen = match e {
            Event::Started { .. } => Seen::Started,
            Event::Finished { .. } => Seen::Finished,
            _ => Seen::Other,
        };
        self.0.lock().unwrap().push(seen);
    }
}

/// A diamond-rich graph: 6 constants, 3 layers of mixes over pairs.
fn graph(fail_at: Option<usize>) -> Dag {
    let mut dag = Dag::new();
    let mut layer: Vec<TaskKey> = (0..6)
        .map(|i| {
            dag.add(TaskSpec::new(
                Fingerprint::new("const", "1", json!({"value": i}), vec![]),
                format!("c{i}"),
            ))
            .unwrap()
        })
        .collect();
    let mut n = 0;
    for depth in 0..3 {
        let mut next = Vec::new();
        for (i, w) in layer.windows(2).enumerate() {
            let fail = fail_at == Some(n);
            n += 1;
            let f = Fingerprint::new(
                "mix",
                "1",
                json!({"d": depth, "i": i, "fail": fail}),
                w.to_vec(),
            );
            next.push(
                dag.add(TaskSpec::new(f, format!("mix d{depth} i{i}")))
                    .unwrap(),
            );
        }
        layer = next;
    }
    dag
}

/// Many cheap tasks: 48 constants, then 3 layers of quick mixes over pairs (186 tasks),
/// so that ready tasks outnumber the workers and runs of them are batched.
fn cheap_graph() -> Dag {
    let mut dag = Dag::new();
    let mut layer: Vec<TaskKey> = (0..48)
        .map(|i| {
            let f = Fingerprint::new("const", "1", json!({"value": i}), vec![]);
            dag.add(TaskSpec::new(f, format!("c{i}"))).unwrap()
        })
        .collect();
    for depth in 0..3 {
        layer = layer
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let p = json!({"d": depth, "i": i, "quick": true});
                let f = Fingerprint::new("mix", "1", p, w.to_vec());
                dag.add(TaskSpec::new(f, format!("mix d{depth} i{i}")))
                    .unwrap()
            })
            .collect();
    }
    dag
}

fn run(dir: &std::path::Path, dag: &Dag, exec: LocalExecutor) -> flow_engine::RunSummary {
    let cache = Arc::new(Cache::open(dir).unwrap());
    let runner = Runner::new(cache, registry(), Arc::new(Recorder::default()));
    exec.execute(dag, &runner).unwrap()
}

fn artifacts(dir: &std::path::Path, dag: &Dag) -> Vec<(TaskKey, String)> {
    let cache = Cache::open(dir).unwrap();
    dag.tasks()
        .map(|t| {
            (
                t.key(),
                cache
                    .index()
                    .result(&t.key())
                    .unwrap()
                    .expect("result")
                    .artifact
                    .to_hex(),
            )
        })
        .collect()
}

#[test]
fn second_run_executes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let dag = graph(None);
    let first = run(dir.path(), &dag, LocalExecutor::builder().jobs(2).build());
    assert_eq!(first.total().executed, dag.len());
    let second = run(dir.path(), &dag, LocalExecutor::builder().jobs(2).build());
    assert_eq!(second.total().executed, 0);
    assert_eq!(second.total().cached, dag.len());
    assert_eq!(
        second.line(),
        format!("{} tasks: {} cached, 0 run, 0 failed", dag.len(), dag.len())
    );
}

#[test]
fn outputs_do_not_depend_on_jobs_or_order() {
    let dag = graph(None);
    let runs: Vec<_> = [(1, false), (4, false), (3, true)]
        .into_iter()
        .map(|(jobs, rev)| {
            let dir = tempfile::tempdir().unwrap();
            run(
                dir.path(),
                &dag,
                LocalExecutor::builder()
                    .jobs(jobs)
                    .reverse_ready(rev)
                    .build(),
            );
            artifacts(dir.path(), &dag)
        })
        .collect();
    assert_eq!(runs[0], runs[1]);
    assert_eq!(runs[0], runs[2]);
}

#[test]
fn failure_skips_dependents_and_keep_going_runs_the_rest() {
    let dag = graph(Some(0)); // mix d0 i0 fails
    let dir = tempfile::tempdir().unwrap();
    let s = run(
        dir.path(),
        &dag,
        LocalExecutor::builder().jobs(1).keep_going(true).build(),
    );
    assert_eq!(s.failures.len(), 1);
    assert!(s.failures[0].0.contains("mix d0 i0") && s.failures[0].1.contains("asked to fail"));
    // d0 i0 feeds d1 i0, which feeds d2 i0 (and d2 i0 is the only d2 using d1 i0... plus d2 i0 only)
    let t = s.total();
    assert_eq!(t.failed, 3, "{s:?}");
    assert_eq!(t.executed, dag.len() - 3);

    let dir = tempfile::tempdir().unwrap();
    let s = run(dir.path(), &dag, LocalExecutor::builder().jobs(1).build());
    assert!(
        s.total().executed < dag.len() - 3,
        "without keep-going the run stops early: {s:?}"
    );
    assert!(s.not_run > 0);
    // The final line counts them: every task is cached, run, failed or skipped.
    let t = s.total();
    assert!(s.skipped > 0, "{s:?}");
    assert_eq!(
        t.cached + t.executed + t.failed + s.skipped,
        dag.len(),
        "{s:?}"
    );
    assert!(
        s.line()
            .ends_with(&format!("{} failed, {} skipped", t.failed, s.skipped)),
        "{}",
        s.line()
    );
}

#[test]
fn corrupt_artifact_is_detected_and_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let dag = graph(None);
    run(dir.path(), &dag, LocalExecutor::builder().jobs(2).build());
    let before = artifacts(dir.path(), &dag);
    let cache = Cache::open(dir.path()).unwrap();
    let victim = dag.tasks().nth(7).unwrap().key();
    let hash: flow_engine::TaskKey = victim;
    let row = cache.index().result(&hash).unwrap().unwrap();
    drop(cache);
    // A few bytes: kept in the index, not in a file of the store.
    let db = rusqlite::Connection::open(dir.path().join("index.sqlite")).unwrap();
    let mut bytes: Vec<u8> = db
        .query_row(
            "SELECT bytes FROM blobs WHERE hash = ?1",
            [row.artifact.to_hex()],
            |r| r.get(0),
        )
        .unwrap();
    bytes[0] ^= 0x01;
    db.execute(
        "UPDATE blobs SET bytes = ?2 WHERE hash = ?1",
        rusqlite::params![row.artifact.to_hex(), bytes],
    )
    .unwrap();
    drop(db);
    let s = run(dir.path(), &dag, LocalExecutor::builder().jobs(2).build());
    assert_eq!(s.total().executed, 1, "{s:?}");
    assert_eq!(artifacts(dir.path(), &dag), before);
}

#[test]
fn concurrent_runners_compute_each_task_once() {
    run_twice_at_once_and_count(&graph(None));
}

/// Runs `dag` in two simulated processes (two claim identities) on one cache at once,
/// then checks that every task was computed exactly once.
fn run_twice_at_once_and_count(dag: &Dag) {
    let dir = tempfile::tempdir().unwrap();
    let mut other = flow_cache::Owner::current();
    other.host = "simulated-second-host".into();
    std::thread::scope(|s| {
        for owner in [flow_cache::Owner::current(), other] {
            let path = dir.path();
            s.spawn(move || {
                let cache = Arc::new(Cache::open(path).unwrap());
                let runner =
                    Runner::new(cache, registry(), Arc::new(Recorder::default())).with_owner(owner);
                let s = LocalExecutor::builder()
                    .jobs(2)
                    .build()
                    .execute(dag, &runner)
                    .unwrap();
                assert_eq!(s.total().failed, 0);
            });
        }
    });
    let cache = Cache::open(dir.path()).unwrap();
    let counts = cache.index().execution_counts().unwrap();
    assert_eq!(counts.len(), dag.len());
    assert!(counts.iter().all(|(_, n)| *n == 1), "{counts:?}");
}

#[test]
fn stages_can_require_tasks_at_run_time() {
    let dir = tempfile::tempdir().unwrap();
    let mut dag = Dag::new();
    let c = dag
        .add(TaskSpec::new(
            Fingerprint::new("const", "1", json!({"value": 5}), vec![]),
            "c",
        ))
        .unwrap();
    dag.add(TaskSpec::new(
        Fingerprint::new("dynamic", "1", json!({"of": c}), vec![c]),
        "d",
    ))
    .unwrap();
    let s = run(dir.path(), &dag, LocalExecutor::builder().jobs(1).build());
    assert_eq!(s.tasks, 3, "{s:?}");
    assert_eq!(s.total().executed, 3);
    let s = run(dir.path(), &dag, LocalExecutor::builder().jobs(1).build());
    assert_eq!(s.total().executed, 0);
}

#[test]
fn threads_of_one_process_never_compute_a_run_time_task_twice() {
    let dir = tempfile::tempdir().unwrap();
    let mut dag = Dag::new();
    let c = dag
        .add(TaskSpec::new(
            Fingerprint::new("const", "1", json!({"value": 5}), vec![]),
            "c",
        ))
        .unwrap();
    for n in 0..8 {
        dag.add(TaskSpec::new(
            Fingerprint::new("dynamic", "1", json!({"of": c, "n": n}), vec![c]),
            format!("d{n}"),
        ))
        .unwrap();
    }
    let s = run(dir.path(), &dag, LocalExecutor::builder().jobs(8).build());
    assert_eq!(s.total().failed, 0);
    let cache = Cache::open(dir.path()).unwrap();
    let counts = cache.index().execution_counts().unwrap();
    assert!(counts.iter().all(|(_, n)| *n == 1), "{counts:?}");
    assert_eq!(counts.len(), 1 + 8 + 1);
}

#[test]
fn a_task_reading_one_input_twice_runs() {
    let dir = tempfile::tempdir().unwrap();
    let mut dag = Dag::new();
    let c = dag
        .add(TaskSpec::new(
            Fingerprint::new("const", "1", json!({"value": 2}), vec![]),
            "c",
        ))
        .unwrap();
    dag.add(TaskSpec::new(
        Fingerprint::new("mix", "1", json!({}), vec![c, c]),
        "c+c",
    ))
    .unwrap();
    let s = run(dir.path(), &dag, LocalExecutor::builder().jobs(1).build());
    assert_eq!((s.total().executed, s.not_run), (2, 0), "{s:?}");
}

/// Reads its input through `get_shared` and notes where the decoded value lives.
struct Shared;
static SHARED_SEEN: Mutex<Vec<usize>> = Mutex::new(Vec::new());
impl TaskKind for Shared {
    const NAME: &'static str = "shared";
    const VERSION: &'static str = "1";
    type Params = Value;
    type Inputs = Dep<Value>;
    type Output = Value;
    fn run(
        &self,
        params: Value,
        list: Dep<Value>,
        ctx: &TaskContext<'_>,
    ) -> Result<Value, StageError> {
        let v = ctx.get_shared(&list)?;
        SHARED_SEEN.lock().unwrap().push(Arc::as_ptr(&v) as usize);
        let k = params["k"].as_u64().unwrap();
        let sum: u64 = v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .sum();
        Ok(json!(sum * k))
    }
}

#[test]
fn an_input_many_tasks_read_is_decoded_once_per_process() {
    let mut r = StageRegistry::new();
    r.register(Const).register(Shared);
    let registry = Arc::new(r);
    let mut dag = Dag::new();
    let list = dag
        .add(TaskSpec::new(
            Fingerprint::new("const", "1", json!({"value": [1, 2, 3]}), vec![]),
            "list",
        ))
        .unwrap();
    let readers: Vec<TaskKey> = (1..=5)
        .map(|k| {
            dag.add(TaskSpec::new(
                Fingerprint::new("shared", "1", json!({"k": k}), vec![list]),
                format!("reader {k}"),
            ))
            .unwrap()
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let cache = Arc::new(Cache::open(dir.path()).unwrap());
    let runner = Runner::new(cache.clone(), registry, Arc::new(Recorder::default()));
    LocalExecutor::builder()
        .jobs(2)
        .build()
        .execute(&dag, &runner)
        .unwrap();
    let seen = SHARED_SEEN.lock().unwrap().clone();
    assert_eq!(seen.len(), 5);
    assert!(
        seen.iter().all(|&p| p == seen[0]),
        "one decoded value: {seen:?}"
    );
    for (k, key) in (1..=5u64).zip(&readers) {
        let bytes = runner.cached_artifact(key, "reader").unwrap().unwrap();
        assert_eq!(bytes, (6 * k).to_string().into_bytes());
    }
}

/// Cheap tasks are claimed and recorded in runs (`runner/batch.rs`): the event stream
/// shows a worker starting several before their results are recorded. Outputs are those
/// of any other job count or order, every task runs once, and a second run finds all.
#[test]
fn cheap_tasks_batched_change_no_output() {
    let dag = cheap_graph();
    let mut outputs = Vec::new();
    for (jobs, rev) in [(1, false), (2, false), (4, false), (3, true)] {
        let dir = tempfile::tempdir().unwrap();
        let cache = Arc::new(Cache::open(dir.path()).unwrap());
        let events = Arc::new(Recorder::default());
        let runner = Runner::new(cache.clone(), registry(), events.clone());
        let exec = LocalExecutor::builder()
            .jobs(jobs)
            .reverse_ready(rev)
            .build();
        let s = exec.execute(&dag, &runner).unwrap();
        assert_eq!(s.total().executed, dag.len(), "{s:?}");
        let counts = cache.index().execution_counts().unwrap();
        assert!(counts.iter().all(|(_, n)| *n == 1), "{counts:?}");
        if jobs == 1 {
            // One worker: a task's `Finished` follows other tasks' `Started` only when
            // their records were written together.
            let mut started_since = 0;
            let mut most = 0;
            for e in events.0.lock().unwrap().iter() {
                match e {
                    Seen::Started => started_since += 1,
                    Seen::Finished => {
                        most = most.max(started_since);
                        started_since = 0;
                    }
                    Seen::Other => {}
                }
            }
            assert!(most > 1, "no run of cheap tasks was batched");
        }
        drop(runner);
        outputs.push(artifacts(dir.path(), &dag));
        let again = run(
            dir.path(),
            &dag,
            LocalExecutor::builder().jobs(jobs).build(),
        );
        assert_eq!(again.total().cached, dag.len());
    }
    assert!(outputs.windows(2).all(|w| w[0] == w[1]));
}

/// Two processes (simulated by claim identities) running the same cheap graph at once:
/// batched claims still give every task to exactly one of them.
#[test]
fn concurrent_runners_batching_cheap_tasks_compute_each_once() {
    run_twice_at_once_and_count(&cheap_graph());
}

/// Cheap run-time tasks asked for by cheap tasks of a batched run, from 4 threads: each
/// computed once.
#[test]
fn cheap_run_time_tasks_from_batched_runs_are_computed_once() {
    let dir = tempfile::tempdir().unwrap();
    let mut dag = Dag::new();
    let consts: Vec<TaskKey> = (0..4)
        .map(|i| {
            let f = Fingerprint::new("const", "1", json!({"value": i}), vec![]);
            dag.add(TaskSpec::new(f, format!("c{i}"))).unwrap()
        })
        .collect();
    for n in 0..64 {
        let c = consts[n % 4];
        let p = json!({"of": c, "n": n, "quick": true});
        dag.add(TaskSpec::new(
            Fingerprint::new("dynamic", "1", p, vec![c]),
            format!("d{n}"),
        ))
        .unwrap();
    }
    let s = run(dir.path(), &dag, LocalExecutor::builder().jobs(4).build());
    assert_eq!(s.total().failed, 0, "{s:?}");
    let cache = Cache::open(dir.path()).unwrap();
    let counts = cache.index().execution_counts().unwrap();
    assert!(counts.iter().all(|(_, n)| *n == 1), "{counts:?}");
    assert_eq!(counts.len(), 4 + 64 + 4);
}

/// Sleeps `ms` and records how many `--jobs` slots the tasks running at once took in all,
/// counting each as its `threads` parameter.
struct Busy;
static BUSY: Mutex<(usize, usize)> = Mutex::new((0, 0)); // (now, most)
impl TaskKind for Busy {
    const NAME: &'static str = "busy";
    const VERSION: &'static str = "1";
    type Params = Value;
    type Inputs = ();
    type Output = Value;
    fn threads(p: &Value) -> usize {
        p["threads"].as_u64().unwrap_or(1) as usize
    }
    fn run(&self, p: Value, _: (), _: &TaskContext<'_>) -> Result<Value, StageError> {
        let w = Self::threads(&p).min(p["jobs"].as_u64().unwrap() as usize);
        {
            let mut b = BUSY.lock().unwrap();
            b.0 += w;
            b.1 = b.1.max(b.0);
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        BUSY.lock().unwrap().0 -= w;
        Ok(p)
    }
}

/// A task of `threads: 2` takes two of the `--jobs` slots: with `-j 3`, two such tasks
/// never run together, and a one-thread task runs beside one of them; with `-j 1` a
/// two-thread task still runs.
#[test]
fn a_task_of_several_threads_takes_as_many_slots() {
    let mut r = StageRegistry::new();
    r.register(Busy);
    let r = Arc::new(r);
    for (jobs, threads, most) in [
        (3, [2, 2, 2, 1, 1, 1], 3),
        (1, [2, 2, 1, 1, 1, 1], 1),
        (3, [1; 6], 3),
    ] {
        *BUSY.lock().unwrap() = (0, 0);
        let mut dag = Dag::new();
        for (i, t) in threads.iter().enumerate() {
            let p = json!({"i": i, "threads": t, "jobs": jobs});
            dag.add(TaskSpec::new(
                Fingerprint::new("busy", "1", p, vec![]),
                format!("b{i}"),
            ))
            .unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        let cache = Arc::new(Cache::open(dir.path()).unwrap());
        let runner = Runner::new(cache, r.clone(), Arc::new(Recorder::default()));
        let s = LocalExecutor::builder()
            .jobs(jobs)
            .build()
            .execute(&dag, &runner)
            .unwrap();
        assert_eq!(s.total().executed, 6);
        let seen = BUSY.lock().unwrap().1;
        assert!(
            seen <= most,
            "-j {jobs}, threads {threads:?}: {seen} slots at once"
        );
    }
}
