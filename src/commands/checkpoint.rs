//! `slr info` and `slr export`: what a checkpoint holds, and clean inference checkpoints.

use std::collections::BTreeMap;
use std::process::ExitCode;

use model::{Checkpoint, GeneratorKind};

use crate::cli::{ExportArgs, ExportFormat, ExportPart, InfoArgs};
use crate::commands::motion::check_output;

/// The sub-networks of the official checkpoints, by key prefix.
const PARTS: [(&str, &str); 8] = [
    ("encoder.", "fluid encoder with Z"),
    ("projector.", "partial-convolution fluid decoder"),
    ("net_bg.", "background network"),
    ("net_alpha_encoder.", "alpha encoder"),
    ("net_alpha_decoder.", "alpha refiner"),
    ("motion_predictor.", "SPADE U-Net motion translator"),
    ("netD.", "multiscale discriminator"),
    ("loss_function.", "perceptual VGG19 (frozen)"),
];

const GENERATOR: [&str; 5] = [
    "encoder.",
    "projector.",
    "net_bg.",
    "net_alpha_encoder.",
    "net_alpha_decoder.",
];

/// Buffers, not parameters: spectral-norm vectors, batch-norm statistics, Z bookkeeping.
fn is_buffer(key: &str) -> bool {
    [
        "weight_u",
        "weight_v",
        "running_mean",
        "running_var",
        "stored_mean",
        "stored_var",
        "num_batches_tracked",
        "accumulation_counter",
    ]
    .iter()
    .any(|b| key.ends_with(b))
        || ["min_z", "max_z", "discretized_zs"].contains(&key)
}

fn format_of(ckpt: &Checkpoint) -> &'static str {
    match ckpt
        .path()
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("safetensors") => "safetensors",
        Some("bpk") => "Burn burnpack",
        _ => "PyTorch (official SLR-SFS torch.save)",
    }
}

/// Runs `slr info`: text, or one JSON object with `--json`.
pub fn info(args: &InfoArgs) -> anyhow::Result<ExitCode> {
    let file = crate::commands::locate::checkpoint_file(&args.checkpoint)?;
    let ckpt = Checkpoint::open(&file)?;
    let generator = GeneratorKind::of(&ckpt).ok();
    let motion = ckpt.keys().any(|k| k.starts_with("motion_predictor."));
    let mut holds: Vec<&str> = generator
        .map(|g| g.name())
        .into_iter()
        .chain(motion.then_some("motion translator"))
        .collect();
    let training_only = crate::commands::locate::training_only(&ckpt);
    if holds.is_empty()
        && let Some(what) = training_only
    {
        holds.push(what);
    }
    let options = ckpt.options().cloned();
    let warning = model::check_options(&ckpt).err().map(|e| e.to_string());
    let mut rows: BTreeMap<&str, (usize, usize, usize)> = BTreeMap::new();
    let mut other = (0usize, 0usize, 0usize);
    for (k, t) in ckpt.tensors() {
        let n = t.data.len();
        let slot = PARTS
            .iter()
            .find(|(p, _)| k.starts_with(p))
            .map(|(p, _)| rows.entry(p).or_default())
            .unwrap_or(&mut other);
        slot.0 += 1;
        slot.2 += n;
        if !is_buffer(k) {
            slot.1 += n;
        }
    }
    let parts: Vec<serde_json::Value> = PARTS
        .iter()
        .filter_map(|(prefix, what)| {
            rows.get(prefix).map(|(t, p, v)| {
                serde_json::json!({
                    "part": prefix.trim_end_matches('.'),
                    "what": what,
                    "tensors": t,
                    "parameters": p,
                    "values": v,
                })
            })
        })
        .collect();
    let parameters: usize = rows.values().map(|r| r.1).sum();
    let values: usize = rows.values().map(|r| r.2).sum::<usize>() + other.2;
    if args.json {
        let json = serde_json::json!({
            "checkpoint": args.checkpoint.display().to_string(),
            "file": file.display().to_string(),
            "format": format_of(&ckpt),
            "holds": holds,
            "generator": generator.map(|g| format!("{g:?}")),
            "motion_translator": motion,
            "W": ckpt.option_usize("W"),
            "options": options,
            "warning": warning,
            "parts": parts,
            "other": { "tensors": other.0, "parameters": other.1, "values": other.2 },
            "parameters": parameters,
            "values": values,
        });
        println!("{}", serde_json::to_string_pretty(&json)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!("checkpoint: {} ({})", file.display(), format_of(&ckpt));
    println!(
        "holds: {}",
        if holds.is_empty() {
            "no network slr knows".to_string()
        } else {
            holds.join(" + ")
        }
    );
    match &options {
        Some(o) => {
            let get = |k: &str| {
                o.get(k)
                    .map(|v| v.to_string().trim_matches('"').to_string())
            };
            println!(
                "options: {} stored",
                o.as_object().map(|m| m.len()).unwrap_or(0)
            );
            for k in [
                "W",
                "model_type",
                "refine_model_type",
                "alpha_refine_model_type",
                "losses",
                "lr_g",
                "lr_d",
                "batch_size",
            ] {
                if let Some(v) = get(k) {
                    println!("  {k} = {v}");
                }
            }
        }
        None => println!("options: none stored (W defaults to 256)"),
    }
    if let Some(w) = warning {
        println!("warning: {w}");
    }
    println!("| part | what | tensors | parameters | values |\n|---|---|---|---|---|");
    for p in &parts {
        println!(
            "| {} | {} | {} | {} | {} |",
            p["part"].as_str().unwrap_or(""),
            p["what"].as_str().unwrap_or(""),
            p["tensors"],
            p["parameters"],
            p["values"]
        );
    }
    if other.0 > 0 {
        println!(
            "| (other) | buffers and unknown keys | {} | {} | {} |",
            other.0, other.1, other.2
        );
    }
    println!(
        "total: {parameters} parameters, {values} values (parameters exclude spectral-norm u/v and batch-norm statistics)"
    );
    Ok(ExitCode::SUCCESS)
}

/// Runs `slr export`.
pub fn export(args: &ExportArgs) -> anyhow::Result<ExitCode> {
    let ext = match args.to {
        ExportFormat::Burnpack => "bpk",
        ExportFormat::Safetensors => "safetensors",
    };
    check_output(&args.out, &[ext], "--out")?;
    let ckpt = crate::commands::locate::open_checkpoint(&args.checkpoint)?;
    let part = args.part;
    let keep = |k: &str| {
        !k.starts_with("optim")
            && match part {
                ExportPart::All => true,
                ExportPart::Generator => GENERATOR.iter().any(|p| k.starts_with(p)),
                ExportPart::Motion => k.starts_with("motion_predictor."),
            }
    };
    let kind = GeneratorKind::of(&ckpt)
        .ok()
        .map(|g| format!("{g:?}"))
        .unwrap_or_default();
    let extra = [
        ("format", "slr".to_string()),
        ("generator", kind),
        ("source", args.checkpoint.display().to_string()),
    ];
    let n = match args.to {
        ExportFormat::Burnpack => ckpt.save_burnpack(&args.out, keep, &extra)?,
        ExportFormat::Safetensors => ckpt.save_safetensors(&args.out, keep, &extra)?,
    };
    println!(
        "wrote {} ({n} tensors{})",
        args.out.display(),
        if ckpt.options().is_some() {
            ", with the stored options"
        } else {
            ""
        }
    );
    Ok(ExitCode::SUCCESS)
}
