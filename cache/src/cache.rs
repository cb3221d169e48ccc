use std::path::{Path, PathBuf};

use crate::error::{Result, io};
use crate::{Index, Store};

/// A cache directory: `objects/` and `tmp/` (the [`Store`]) and `index.sqlite` (the
/// [`Index`]).
#[derive(Debug)]
pub struct Cache {
    root: PathBuf,
    store: Store,
    index: Index,
}

impl Cache {
    /// Opens (creating) the cache at `root`.
    pub fn open(root: &Path) -> Result<Cache> {
        std::fs::create_dir_all(root).map_err(io(root))?;
        let store = Store::open(root)?;
        let index = Index::open(&root.join("index.sqlite"))?;
        Ok(Cache {
            root: root.to_path_buf(),
            store,
            index,
        })
    }

    /// The cache directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The artifact store.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// The index.
    pub fn index(&self) -> &Index {
        &self.index
    }
}
