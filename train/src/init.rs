//! The `--init` checkpoints of a new run, opened and merged into one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use model::Checkpoint;

use crate::Result;

/// The `--init` files (a run directory stands for its generator file) opened and merged (see
/// `merge`).
pub fn merge_checkpoints(paths: &[PathBuf]) -> Result<Checkpoint> {
    let opened = paths
        .iter()
        .map(|p| {
            let p = crate::run_dir::init_file(p)?;
            Ok((Checkpoint::open(&p)?, p))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(merge(opened))
}

/// The opened `--init` checkpoints as one (a later file's key wins; the first options found),
/// named after their files.
pub(crate) fn merge(opened: Vec<(Checkpoint, PathBuf)>) -> Checkpoint {
    let mut tensors = BTreeMap::new();
    let mut options = None;
    for (c, _) in &opened {
        if options.is_none() {
            options = c.options().cloned();
        }
        // Everything is kept: the generator takes its keys, the discriminator its `netD.*`
        // and a VGG19 perceptual network its `loss_function.*`.
        for (k, t) in c.tensors() {
            tensors.insert(k.clone(), t.clone());
        }
    }
    let name = opened
        .iter()
        .map(|(_, p)| p.display().to_string())
        .collect::<Vec<_>>()
        .join(" + ");
    Checkpoint::from_tensors(Path::new(&name), tensors, options)
}
