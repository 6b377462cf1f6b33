//! A researcher's workflow end to end: prepare CLAW into a separate folder, train stages 1, 2
//! and 3 on it, resume by the run directory alone, evaluate the run; checkpoints by the names
//! people use; broken clips left out before the first iteration; the CLI's refusals.

mod common;

use std::path::{Path, PathBuf};

use common::{err, example, example_scene, ok, s, slr, strs};

/// A CPU preset at W = 32 with a checkpoint every 2 iterations.
fn config(dir: &Path, stage: &str) -> PathBuf {
    let preset =
        std::fs::read_to_string(data::repo_root().join(format!("configs/cpu-{stage}.toml")))
            .unwrap();
    let path = dir.join(format!("{stage}.toml"));
    let text = preset
        .replace("size = 64", "size = 32")
        .replace("checkpoint_every = 5", "checkpoint_every = 2");
    let text = set_key(&text, "standing_stats", "1");
    std::fs::write(&path, text).unwrap();
    path
}

/// `key = value` in a TOML text (replaced, or appended).
fn set_key(text: &str, key: &str, value: &str) -> String {
    let mut found = false;
    let mut out: Vec<String> = text
        .lines()
        .map(|l| {
            if l.trim_start().starts_with(&format!("{key} =")) {
                found = true;
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect();
    if !found {
        out.insert(0, format!("{key} = {value}"));
    }
    out.join("\n") + "\n"
}

/// Runs `slr` and returns (exit code, stdout, stderr).
fn run(args: &[&str], dir: &Path) -> (Option<i32>, String, String) {
    let out = slr(args, dir);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The `iteration` of every line of a run's JSONL log.
fn iterations(path: &Path) -> Vec<u64> {
    lines(path)
        .iter()
        .map(|l| l["iteration"].as_u64().unwrap())
        .collect()
}

/// `slr train --stage STAGE --config <the W = 32 preset> --dataset DATASET --root ROOT`, then
/// `extra`.
fn train_args(d: &Path, stage: &str, dataset: &str, root: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = ["train", "--stage", stage, "--config"]
        .map(String::from)
        .to_vec();
    a.push(s(&config(d, stage)).to_string());
    a.extend(["--dataset", dataset, "--root", s(root)].map(String::from));
    a.extend(extra.iter().map(|x| x.to_string()));
    a
}

#[test]
fn claw_is_prepared_trained_through_three_stages_resumed_and_evaluated() {
    let Some(root) = testkit::shared_for_test("data/datasets/claw_sample") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let prep = d.join("prepared");
    ok(
        &[
            "prepare",
            "--dataset",
            "claw",
            "--root",
            s(&root),
            "--out",
            s(&prep),
        ],
        d,
    );
    assert!(prep.join("index.json").is_file());

    // Stage 2 without the prepared folder says how to give it.
    err(
        &strs(&train_args(
            d,
            "background",
            "claw",
            &root,
            &["--out", "bg-none", "--max-iters", "1"],
        )),
        d,
        &["no averaged background", "--prepared"],
    );
    assert!(
        !d.join("bg-none").exists(),
        "a failed start leaves no run directory"
    );

    // Stage 1: progress lines off a terminal, the iteration-0 validation logged, one warning
    // that CLAW is the paper's test set.
    let (code, _, stderr) = run(
        &strs(&train_args(
            d,
            "fluid",
            "claw",
            &root,
            &[
                "--prepared",
                s(&prep),
                "--out",
                "fluid",
                "--max-iters",
                "3",
                "--log-every",
                "1",
            ],
        )),
        d,
    );
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(stderr.matches("test set").count(), 1, "{stderr}");
    for i in 1..=3 {
        assert!(stderr.contains(&format!("iteration {i}/3 ")), "{stderr}");
    }
    assert!(stderr.contains("validation at iteration 0:"), "{stderr}");
    assert!(
        !stderr.contains('\u{1b}'),
        "no colours off a terminal: {stderr}"
    );
    assert_eq!(iterations(&d.join("fluid/validation.jsonl")), [0, 2, 3]);
    let sample = image::open(d.join("fluid/samples/iter-0000003.png")).unwrap();
    assert!(
        sample.width() >= 3 * train::plot::MIN_TILE as u32,
        "input | prediction | target, 256 px each"
    );

    // Stage 2 and stage 3 with the prepared backgrounds.
    ok(
        &strs(&train_args(
            d,
            "background",
            "claw",
            &root,
            &["--prepared", s(&prep), "--out", "bg", "--max-iters", "2"],
        )),
        d,
    );
    ok(
        &strs(&train_args(
            d,
            "joint",
            "claw",
            &root,
            &[
                "--prepared",
                s(&prep),
                "--init",
                "fluid",
                "bg",
                "--out",
                "joint",
                "--max-iters",
                "2",
            ],
        )),
        d,
    );
    let joint_sample = image::open(d.join("joint/samples/iter-0000002.png")).unwrap();
    assert!(
        joint_sample.width() >= 6 * train::plot::MIN_TILE as u32,
        "and the three layers"
    );

    // Resume by the run directory alone; flags that disagree are refused.
    err(
        &[
            "train",
            "--resume",
            "joint",
            "--stage",
            "fluid",
            "--max-iters",
            "4",
        ],
        d,
        &["--stage fluid", "joint"],
    );
    err(
        &[
            "train",
            "--resume",
            "joint",
            "--root",
            s(&d.join("elsewhere")),
            "--max-iters",
            "4",
        ],
        d,
        &["--root"],
    );
    let out = ok(&["train", "--resume", "joint", "--max-iters", "4"], d);
    assert!(out.contains("4 iterations"), "{out}");
    assert_eq!(
        iterations(&d.join("joint/log.jsonl")),
        [1, 2, 3, 4],
        "no duplicated iteration"
    );
    assert_eq!(iterations(&d.join("joint/validation.jsonl")), [0, 2, 4]);

    // Evaluate the run directory: its best checkpoint, at its stored W, recorded in the JSON.
    let (code, stdout, stderr) = run(
        &[
            "eval",
            "--checkpoint",
            "joint",
            "--dataset",
            "claw",
            "--root",
            s(&root),
            "--frames",
            "3",
            "--out",
            "eval.json",
        ],
        d,
    );
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(
        stderr.contains("is a run directory: using its best checkpoint"),
        "{stderr}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("eval.json")).unwrap()).unwrap();
    let setup = &report["setup"];
    assert_eq!(setup["size"], 32, "{setup}");
    assert_eq!(setup["frames"], 3);
    assert_eq!(setup["slr_version"], env!("CARGO_PKG_VERSION"));
    assert!(
        setup["checkpoint"].as_str().unwrap().contains("best"),
        "{setup}"
    );
    assert_eq!(report["videos"].as_object().unwrap().len(), 3);
}

#[test]
fn checkpoints_are_accepted_by_the_names_people_use() {
    let Some(root) = testkit::shared_for_test("data/datasets/holynski_sample") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    ok(
        &strs(&train_args(
            d,
            "fluid",
            "holynski",
            &root,
            &["--out", "run", "--max-iters", "2"],
        )),
        d,
    );
    // `slr animate` of the example with checkpoint `ckpt`.
    let animate_args = |ckpt: &str, out: &str| {
        let mut a = vec!["animate".to_string()];
        a.extend(example_scene());
        a.extend(
            [
                "--sim",
                "none",
                "--checkpoint",
                ckpt,
                "--frames",
                "2",
                "--out",
                out,
            ]
            .map(String::from),
        );
        a
    };
    let animate = |ckpt: &str, out: &str| run(&strs(&animate_args(ckpt, out)), d);
    for (i, ckpt) in [
        "run",
        "run/checkpoints/best",
        "run/checkpoints/latest",
        "run/checkpoints/iter-0000002",
        "run/checkpoints/best/generator.safetensors",
    ]
    .iter()
    .enumerate()
    {
        let out = format!("a{i}.gif");
        let (code, _, stderr) = animate(ckpt, &out);
        assert_eq!(code, Some(0), "{ckpt}: {stderr}");
        // The stored W (32) is the working size when --size is not given.
        assert!(d.join(&out).is_file(), "{ckpt}");
        assert_eq!(
            stderr.contains("is a run directory"),
            *ckpt == "run",
            "{stderr}"
        );
    }
    for (file, what) in [
        ("discriminator.safetensors", "discriminator"),
        ("optimizer.safetensors", "optimiser"),
    ] {
        let path = format!("run/checkpoints/best/{file}");
        err(
            &strs(&animate_args(&path, "x.gif")),
            d,
            &[what, "generator.safetensors"],
        );
        err(
            &[
                "export",
                "--checkpoint",
                &path,
                "--to",
                "safetensors",
                "--out",
                "x.safetensors",
            ],
            d,
            &[what],
        );
    }
    let info = ok(&["info", "--checkpoint", "run", "--json"], d);
    let info: serde_json::Value = serde_json::from_str(&info).unwrap();
    assert_eq!(info["W"], 32, "{info}");
    assert!(
        info["file"]
            .as_str()
            .unwrap()
            .ends_with("best/generator.safetensors")
    );
    assert!(info["parameters"].as_u64().unwrap() > 0);
    ok(
        &[
            "export",
            "--checkpoint",
            "run/checkpoints/latest",
            "--to",
            "safetensors",
            "--out",
            "e.safetensors",
        ],
        d,
    );
}

#[test]
fn broken_clips_are_left_out_before_the_first_iteration() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    ok(
        &[
            "synth", "--out", "clips", "--clips", "3", "--size", "32", "--frames", "8",
        ],
        d,
    );
    let clips = d.join("clips");
    let mut names: Vec<String> = std::fs::read_dir(&clips)
        .unwrap()
        .flatten()
        .filter(|e| e.path().join("flow.npy").is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    // One clip's motion is broken, another has too few frames.
    std::fs::write(clips.join(&names[0]).join("flow.npy"), b"not a numpy file").unwrap();
    let frames_dir = |n: &str| {
        let c = clips.join(n);
        if c.join("frames").is_dir() {
            c.join("frames")
        } else {
            c
        }
    };
    let mut frames: Vec<PathBuf> = std::fs::read_dir(frames_dir(&names[1]))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    frames.sort();
    for f in &frames[2..] {
        std::fs::remove_file(f).unwrap();
    }
    let (code, stdout, stderr) = run(
        &strs(&train_args(
            d,
            "fluid",
            "folder",
            &clips,
            &["--out", "run", "--max-iters", "1"],
        )),
        d,
    );
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(stderr.contains("2 clip(s) left out"), "{stderr}");
    assert!(
        stderr.contains(&names[0]) && stderr.contains("flow.npy"),
        "{stderr}"
    );
    assert!(
        stderr.contains(&names[1]) && stderr.contains("at least 3"),
        "{stderr}"
    );
    // With an index, the clips prepare marked as failed are left out by it.
    let (code, _, stderr) = run(
        &[
            "prepare",
            "--dataset",
            "folder",
            "--root",
            s(&clips),
            "--out",
            "prep",
        ],
        d,
    );
    assert_eq!(code, Some(3), "a partial failure: {stderr}");
    let (code, stdout, stderr) = run(
        &strs(&train_args(
            d,
            "fluid",
            "folder",
            &clips,
            &["--prepared", "prep", "--out", "run2", "--max-iters", "1"],
        )),
        d,
    );
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(stderr.contains("`slr prepare` failed"), "{stderr}");
}

#[test]
fn the_cli_refuses_what_it_would_ignore_or_misread() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let flow = d.join("f.flo");
    let mut motion = vec!["motion".to_string()];
    motion.extend(example_scene());
    motion.extend(["--sim", "none", "--out", s(&flow)].map(String::from));
    ok(&strs(&motion), d);
    let photo = example("chenonceau.jpg");
    let animate = |extra: &[&str]| {
        let mut a = vec![
            "animate",
            "--image",
            s(&photo),
            "--flow",
            s(&flow),
            "--size",
            "64",
            "--frames",
            "2",
        ];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    let call = |a: Vec<String>, needles: &[&str]| {
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        err(&a, d, needles);
    };
    call(
        animate(&["--out", "a.webm"]),
        &["a.webm", "unknown output extension"],
    );
    assert!(!d.join("a.webm").exists());
    call(
        animate(&["--sim", "2d", "--out", "a.gif"]),
        &["--sim", "--flow"],
    );
    call(
        animate(&["--obstacles", "x.png", "--out", "a.gif"]),
        &["--obstacles"],
    );
    call(
        animate(&["--motion-size", "256", "--out", "a.gif"]),
        &["--motion-size"],
    );
    // --device is a value list (a usage error, clap's code 2).
    let (code, _, stderr) = run(
        &animate(&["--device", "tpu", "--out", "a.gif"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
        d,
    );
    assert_eq!(code, Some(2));
    assert!(
        stderr.contains("cpu") && stderr.contains("wgpu"),
        "{stderr}"
    );
    // Completions.
    let bash = ok(&["completions", "bash"], d);
    assert!(bash.contains("slr") && bash.contains("animate"), "{bash}");
    // demo takes --out like the other commands.
    let demo = slr(&["demo", "--help"], d);
    assert!(String::from_utf8_lossy(&demo.stdout).contains("--out <OUT>"));
}

/// Peak resident memory (KiB) of `slr args` run to its end (Linux `wait4`).
#[cfg(target_os = "linux")]
#[allow(clippy::zombie_processes)] // reaped by `wait4` below, which also reports its peak memory
fn peak_kib(args: &[&str], dir: &Path) -> i64 {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_slr"))
        .args(args)
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: an all-zero `rusage` is valid; `wait4` fills it for the child it reaps.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = child.id() as libc::pid_t;
    // SAFETY: waits for our own child, whose `Child` handle is not waited on elsewhere.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid);
    assert_eq!(status, 0, "slr {args:?} failed");
    usage.ru_maxrss
}

#[cfg(target_os = "linux")]
#[test]
fn the_standing_pass_does_not_keep_each_batchs_graph() {
    let Some(root) = testkit::shared_for_test("data/datasets/holynski_sample") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let base = std::fs::read_to_string(config(d, "joint")).unwrap();
    let mut peaks = Vec::new();
    for n in [1, 8] {
        let cfg = d.join(format!("joint-{n}.toml"));
        std::fs::write(&cfg, set_key(&base, "standing_stats", &n.to_string())).unwrap();
        let out = format!("run-{n}");
        peaks.push(peak_kib(
            &[
                "train",
                "--stage",
                "joint",
                "--config",
                s(&cfg),
                "--dataset",
                "holynski",
                "--root",
                s(&root),
                "--out",
                &out,
                "--max-iters",
                "1",
            ],
            d,
        ));
    }
    // Kept graphs cost ~150 MiB per standing batch at W = 32 (430 MiB at W = 64). Measured:
    // seven more batches added 1057 MiB before the pass ran untracked, 84 MiB after (the
    // standing items and their decoded clips).
    assert!(
        peaks[1] < peaks[0] + 250 * 1024,
        "peak {} MiB with 8 standing batches, {} MiB with 1",
        peaks[1] / 1024,
        peaks[0] / 1024
    );
}
