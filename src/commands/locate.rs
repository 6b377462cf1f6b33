//! Checkpoints by the names people use: a file, a checkpoint folder (`RUN/checkpoints/iter-K`,
//! `.../best`, `.../latest`) or a run directory (its best generator), for every command that
//! runs a network; the training-only files of a checkpoint folder are refused by what they hold.

use std::path::{Path, PathBuf};

use model::Checkpoint;

/// What a training-only checkpoint file holds, judged by its keys (`None`: something else).
pub fn training_only(ckpt: &Checkpoint) -> Option<&'static str> {
    let keys: Vec<&str> = ckpt.keys().collect();
    if keys.is_empty() {
        return None;
    }
    if keys
        .iter()
        .all(|k| k.starts_with(model::DISCRIMINATOR_PREFIX))
    {
        return Some(
            "the discriminator of a training checkpoint (netD.*), which only training uses",
        );
    }
    if keys
        .iter()
        .all(|k| k.starts_with("g.adam.") || k.starts_with("d.adam."))
    {
        return Some("the optimiser state of a training checkpoint (Adam moments), not a network");
    }
    None
}

/// The generator file `path` names (see [`train::run_dir::inference_generator`]); when `path`
/// is a run directory, says on stderr which checkpoint is used.
pub fn checkpoint_file(path: &Path) -> anyhow::Result<PathBuf> {
    let (file, note) = train::run_dir::inference_generator(path)?;
    if let Some(note) = note {
        eprintln!("{note}");
    }
    Ok(file)
}

/// Opens the checkpoint `path` names; a discriminator or optimiser file is an error that says
/// what it is and where the generator is.
pub fn open_checkpoint(path: &Path) -> anyhow::Result<Checkpoint> {
    let file = checkpoint_file(path)?;
    let ckpt = Checkpoint::open(&file)?;
    if let Some(what) = training_only(&ckpt) {
        anyhow::bail!(
            "{}: is {what}; give generator.safetensors beside it, or the checkpoint folder",
            file.display()
        );
    }
    Ok(ckpt)
}
