//! The run directory's logs: `log.jsonl` (one line per iteration: the loss terms, learning
//! rates and seconds) and `validation.jsonl` (one line per validation). Both are appended to;
//! `run_dir::truncate_logs` cuts them back when a run resumes from an earlier checkpoint.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// `log.jsonl` of a run directory, open for appending.
pub(crate) struct IterationLog {
    file: File,
    dir: PathBuf,
}

fn append(path: &Path) -> std::io::Result<File> {
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
}

impl IterationLog {
    /// Opens (creates) `dir/log.jsonl`.
    pub fn open(dir: &Path) -> Result<Self> {
        Ok(Self {
            file: append(&dir.join("log.jsonl")).map_err(|e| Error::file(dir, e))?,
            dir: dir.to_path_buf(),
        })
    }

    /// The line of `iteration`: `{"iteration", every term, "lr_g", "lr_d", "seconds"}`.
    pub fn write(
        &mut self,
        iteration: usize,
        terms: &BTreeMap<String, f32>,
        lr: (f64, f64),
        seconds: f64,
    ) -> Result<()> {
        let mut line = serde_json::Map::new();
        line.insert("iteration".into(), iteration.into());
        for (k, v) in terms {
            line.insert(k.clone(), serde_json::json!(v));
        }
        line.insert("lr_g".into(), lr.0.into());
        line.insert("lr_d".into(), lr.1.into());
        line.insert("seconds".into(), seconds.into());
        writeln!(self.file, "{}", serde_json::Value::Object(line))
            .map_err(|e| Error::file(&self.dir, e))
    }
}

/// Appends `line` to `dir/validation.jsonl`.
pub(crate) fn append_validation(dir: &Path, line: &serde_json::Value) -> Result<()> {
    let mut f = append(&dir.join("validation.jsonl")).map_err(|e| Error::file(dir, e))?;
    writeln!(f, "{line}").map_err(|e| Error::file(dir, e))
}
