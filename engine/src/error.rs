/// Errors of the engine itself (cache, graph, unknown stages). A stage's own failure is a
/// [`StageError`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The cache failed.
    #[error(transparent)]
    Cache(#[from] flow_cache::Error),
    /// No stage of this kind is registered.
    #[error("no stage `{0}` is registered")]
    UnknownStage(String),
    /// The task was planned by a different implementation version of its stage.
    #[error("task {key} was planned with {stage} version {planned}, this binary has {have}")]
    VersionMismatch {
        /// Short key.
        key: String,
        /// Stage kind.
        stage: String,
        /// Version in the fingerprint.
        planned: String,
        /// Version registered here.
        have: String,
    },
    /// A task's parameters do not fit its kind's parameter type.
    #[error("{stage}: {msg}")]
    Params {
        /// Stage kind (and task).
        stage: String,
        /// What is wrong.
        msg: String,
    },
    /// A task refers to an input that is neither planned nor registered in the index.
    #[error("task {task} needs input {input}, which is unknown")]
    UnknownInput {
        /// The task's label.
        task: String,
        /// The input's short key.
        input: String,
    },
    /// A wave's task reads a task of an earlier wave that has no result: that wave did not
    /// finish (or its results were removed since).
    #[error("{count} task(s) of an earlier wave this one reads have no result (first: {first})")]
    EarlierWave {
        /// How many.
        count: usize,
        /// The short key of the first.
        first: String,
    },
    /// A task key is not registered in the index.
    #[error("task {0} is not in the cache index")]
    UnknownTask(String),
    /// A stage failed.
    #[error("{label}: {source}")]
    Stage {
        /// The failing task's label.
        label: String,
        /// What the stage said.
        #[source]
        source: StageError,
    },
    /// The run was interrupted before this task could run.
    #[error("interrupted")]
    Interrupted,
    /// A task asked for at run time was left to the coordinator (a cluster worker).
    #[error("`{0}` is not computed yet: deferred to the coordinator")]
    Deferred(String),
    /// The Slurm executor or a worker's files.
    #[error("slurm: {0}")]
    Slurm(String),
    /// A stored fingerprint could not be decoded.
    #[error("fingerprint of {key}: {msg}")]
    Fingerprint {
        /// Short key.
        key: String,
        /// What is wrong.
        msg: String,
    },
}

/// A stage's failure, with a message chain. Stages convert their own errors into it.
#[derive(Debug, thiserror::Error)]
#[error("{msg}")]
pub struct StageError {
    msg: String,
    #[source]
    source: Option<Box<dyn std::error::Error + Send + Sync>>,
    interrupted: bool,
}

impl StageError {
    /// A failure with a message.
    pub fn msg(msg: impl Into<String>) -> StageError {
        StageError {
            msg: msg.into(),
            source: None,
            interrupted: false,
        }
    }

    /// A failure caused by another error.
    pub fn wrap(
        msg: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> StageError {
        StageError {
            msg: msg.into(),
            source: Some(Box::new(source)),
            interrupted: false,
        }
    }

    /// The message and every cause, joined by `: `.
    pub fn chain(&self) -> String {
        let mut s = self.msg.clone();
        let mut cur: Option<&(dyn std::error::Error + 'static)> =
            self.source.as_deref().map(|e| e as _);
        while let Some(e) = cur {
            s.push_str(": ");
            s.push_str(&e.to_string());
            cur = e.source();
        }
        s
    }
}

impl StageError {
    /// Whether the stage stopped because the run is being interrupted (a task it asked
    /// for was not started), rather than failing.
    pub fn is_interrupted(&self) -> bool {
        self.interrupted
    }
}

impl From<Error> for StageError {
    fn from(e: Error) -> StageError {
        match e {
            Error::Interrupted => StageError {
                msg: "interrupted".into(),
                source: None,
                interrupted: true,
            },
            e => StageError::wrap("engine", e),
        }
    }
}

/// Result with the engine's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
