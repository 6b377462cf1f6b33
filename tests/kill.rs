//! A training run killed with SIGKILL while it writes a checkpoint resumes to the same weights
//! as a run that was never interrupted, with a log free of duplicated iterations, a complete
//! `best`, and no temporary leftovers.
#![cfg(unix)]

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{ok, s};

/// Synthetic clips with their backgrounds, and a small fluid config that checkpoints and
/// validates every iteration.
fn setup(d: &Path) -> std::path::PathBuf {
    ok(
        &[
            "synth", "--out", "clips", "--clips", "2", "--size", "32", "--frames", "8", "--seed",
            "3",
        ],
        d,
    );
    let out = common::slr(&["prepare", "--dataset", "folder", "--root", "clips"], d);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let config = d.join("fluid.toml");
    std::fs::write(
        &config,
        "stage = \"fluid\"\nsize = 32\nbatch = 2\nepoch_iters = 6\nmax_epochs = 1\n\
         perceptual_net = \"none\"\ngan = true\ncheckpoint_every = 1\nholdout = 1\n\
         validation_batches = 1\nworkers = 1\nnoise = false\n",
    )
    .unwrap();
    config
}

fn train_args<'a>(config: &'a Path, run: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--stage",
        "fluid",
        "--config",
        s(config),
        "--dataset",
        "folder",
        "--root",
        "clips",
        "--out",
        run,
    ]
}

fn generator(run: &Path) -> Vec<(String, Vec<f32>)> {
    let dir = train::run_dir::latest(run).unwrap();
    model::Checkpoint::open(&dir.join("generator.safetensors"))
        .unwrap()
        .tensors()
        .iter()
        .map(|(k, t)| (k.clone(), t.data.clone()))
        .collect()
}

fn iterations(log: &Path) -> Vec<u64> {
    std::fs::read_to_string(log)
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["iteration"]
                .as_u64()
                .unwrap()
        })
        .collect()
}

#[test]
fn a_run_killed_during_a_checkpoint_write_resumes_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let config = setup(d);
    ok(&train_args(&config, "straight"), d);
    // The same run, killed the moment a checkpoint's temporary folder appears after the first
    // checkpoint (so that there is one to resume from).
    let mut child = Command::new(env!("CARGO_BIN_EXE_slr"))
        .args(train_args(&config, "killed"))
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let checkpoints = d.join("killed/checkpoints");
    let started = Instant::now();
    let mut killed_in_write = false;
    loop {
        let temps = std::fs::read_dir(&checkpoints)
            .map(|r| {
                r.flatten()
                    .any(|e| e.file_name().to_string_lossy().starts_with(".tmp-"))
            })
            .unwrap_or(false);
        let saved = train::run_dir::latest(&d.join("killed")).is_ok();
        if temps && saved {
            killed_in_write = true;
            break;
        }
        if child.try_wait().unwrap().is_some() || started.elapsed() > Duration::from_secs(300) {
            break;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        killed_in_write,
        "the run ended before a checkpoint write could be interrupted"
    );
    ok(
        &[train_args(&config, "killed"), vec!["--resume"]].concat(),
        d,
    );
    let (a, b) = (generator(&d.join("straight")), generator(&d.join("killed")));
    assert_eq!(a.len(), b.len());
    for ((ka, va), (kb, vb)) in a.iter().zip(&b) {
        assert_eq!(ka, kb);
        assert!(va == vb, "{ka} differs after the resume");
    }
    // Every iteration logged once, in order.
    let its = iterations(&d.join("killed/log.jsonl"));
    assert_eq!(its, (1..=6).collect::<Vec<_>>());
    let val: BTreeSet<u64> = iterations(&d.join("killed/validation.jsonl"))
        .into_iter()
        .collect();
    assert_eq!(
        val.len(),
        iterations(&d.join("killed/validation.jsonl")).len()
    );
    // A complete best, and nothing left over.
    assert!(checkpoints.join("best/generator.safetensors").is_file());
    assert!(checkpoints.join("best/state.json").is_file());
    let leftovers: Vec<String> = std::fs::read_dir(&checkpoints)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
