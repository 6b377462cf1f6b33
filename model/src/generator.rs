//! A generator checkpoint of either kind, recognised from its keys.

use burn::prelude::*;

use crate::{Checkpoint, Error, Result, SingleLayer, Slr};

/// The image generator of a checkpoint: SLR v1 (two layers with alpha) or the single-layer
/// baseline (`baseline2`, stage 1).
///
/// Cloning shares the weights (Burn tensors are reference-counted), it does not copy them.
#[derive(Clone, Debug)]
pub enum Generator {
    /// SLR v1: `encoder`, `projector`, `net_bg`, `net_alpha_encoder`, `net_alpha_decoder`.
    Slr(Box<Slr>),
    /// Single layer: `encoder` and `projector` only.
    SingleLayer(Box<SingleLayer>),
}

/// Which generator a checkpoint holds, from its keys (without loading anything).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GeneratorKind {
    /// SLR v1.
    Slr,
    /// The single-layer baseline.
    SingleLayer,
}

impl GeneratorKind {
    /// Recognises the generator from the keys: `net_bg.*` means SLR v1, `encoder.*` +
    /// `projector.*` without it the single-layer baseline.
    pub fn of(ckpt: &Checkpoint) -> Result<Self> {
        let has = |p: &str| ckpt.keys().any(|k| k.starts_with(p));
        if has("net_bg.") && has("net_alpha_encoder.") {
            Ok(Self::Slr)
        } else if has("encoder.") && has("projector.") {
            Ok(Self::SingleLayer)
        } else {
            Err(Error::Checkpoint {
                path: ckpt.path().to_path_buf(),
                reason: "holds no SLR generator (no 'encoder.*' and 'projector.*' keys; is it a motion checkpoint?)".into(),
            })
        }
    }

    /// The name used in messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Slr => "SLR v1 (two layers with alpha)",
            Self::SingleLayer => "single-layer baseline (encoder + Z + pconv decoder)",
        }
    }
}

/// Official options that select an architecture or operator this port does not implement.
const UNSUPPORTED: [(&str, &str); 4] = [
    ("use_3d_splatter", "the 3D point splatter"),
    ("use_mesh_splatter", "the mesh splatter (PyTorch3D)"),
    (
        "use_softmax_splatter_v1",
        "softmax splatting without Z normalisation (v1)",
    ),
    (
        "use_softmax_splatter_v2",
        "softmax splatting with max-warp normalisation (v2)",
    ),
];

/// Checks the stored options (when there are any) for variants that are not implemented.
pub fn check_options(ckpt: &Checkpoint) -> Result<()> {
    let Some(opts) = ckpt.options() else {
        return Ok(());
    };
    let bad = |reason: String| Error::Checkpoint {
        path: ckpt.path().to_path_buf(),
        reason,
    };
    for (key, what) in UNSUPPORTED {
        if opts.get(key).and_then(|v| v.as_bool()) == Some(true) {
            return Err(bad(format!(
                "its options ask for {what} ('{key}'), which slr does not implement"
            )));
        }
    }
    for key in ["refine_model_type", "alpha_refine_model_type"] {
        if let Some(t) = opts.get(key).and_then(|v| v.as_str())
            && t.contains("skip_warp")
        {
            return Err(bad(format!(
                "its '{key}' = '{t}' (multi-resolution warped skips) is not implemented"
            )));
        }
    }
    Ok(())
}

/// Key families of official and training checkpoints that an inference generator leaves alone:
/// the discriminator, the perceptual loss's VGG19, the motion translator, the Z statistics.
const NOT_GENERATOR: [&str; 6] = [
    "netD.",
    "loss_function.",
    "motion_predictor.",
    "min_z",
    "max_z",
    "discretized_zs",
];

/// The keys of `ckpt` that no network read since it was opened, outside [`NOT_GENERATOR`].
pub fn unexpected_keys(ckpt: &Checkpoint) -> Vec<String> {
    ckpt.unused("")
        .into_iter()
        .filter(|k| !NOT_GENERATOR.iter().any(|p| k.starts_with(p)))
        .collect()
}

impl Generator {
    /// Loads whichever generator the checkpoint holds (after [`check_options`]).
    ///
    /// A missing key is an error (naming it); keys the network does not read, beyond the
    /// training parts official checkpoints also hold ([`unexpected_keys`]), are reported in
    /// one warning: a checkpoint of another architecture or version would load half-used.
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        check_options(ckpt)?;
        let generator = match GeneratorKind::of(ckpt)? {
            GeneratorKind::Slr => Self::Slr(Box::new(Slr::load(ckpt, device)?)),
            GeneratorKind::SingleLayer => {
                Self::SingleLayer(Box::new(SingleLayer::load(ckpt, device)?))
            }
        };
        let unexpected = unexpected_keys(ckpt);
        if !unexpected.is_empty() {
            tracing::warn!(
                "{}: {} key{} the {} network does not use (e.g. {}): a checkpoint of another architecture or version?",
                ckpt.path().display(),
                unexpected.len(),
                if unexpected.len() == 1 { "" } else { "s" },
                generator.kind().name(),
                unexpected
                    .iter()
                    .take(3)
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        Ok(generator)
    }

    /// Which kind it is.
    pub fn kind(&self) -> GeneratorKind {
        match self {
            Self::Slr(_) => GeneratorKind::Slr,
            Self::SingleLayer(_) => GeneratorKind::SingleLayer,
        }
    }
}
