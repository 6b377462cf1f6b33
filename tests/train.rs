//! End-to-end smoke run of `slr train --stage fluid` on the Holynski sample: a few iterations,
//! then `slr animate` loads the checkpoint it wrote.

mod common;

use common::{example, ok};

#[test]
fn a_fluid_run_on_the_holynski_sample_writes_a_checkpoint_slr_animate_loads() {
    let Some(root) = testkit::shared_for_test("data/datasets/holynski_sample") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("fluid.toml");
    let preset = std::fs::read_to_string(data::repo_root().join("configs/cpu-fluid.toml")).unwrap();
    std::fs::write(&config, preset.replace("size = 64", "size = 32")).unwrap();
    let run = dir.path().join("run");
    let out = ok(
        &[
            "train",
            "--stage",
            "fluid",
            "--config",
            config.to_str().unwrap(),
            "--dataset",
            "holynski",
            "--root",
            root.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
            "--max-iters",
            "2",
        ],
        dir.path(),
    );
    assert!(out.contains("2 iterations"), "{out}");
    let ckpt = train::run_dir::latest(&run)
        .unwrap()
        .join("generator.safetensors");
    let resolved = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(resolved.contains("stage = \"fluid\""), "{resolved}");
    let gif = dir.path().join("out.gif");
    ok(
        &[
            "animate",
            "--image",
            example("chenonceau.jpg").to_str().unwrap(),
            "--mask",
            example("chenonceau_mask.png").to_str().unwrap(),
            "--hints",
            example("chenonceau_hints.json").to_str().unwrap(),
            "--checkpoint",
            ckpt.to_str().unwrap(),
            "--size",
            "32",
            "--frames",
            "4",
            "--format",
            "gif",
            "--out",
            gif.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(std::fs::metadata(&gif).unwrap().len() > 0);
}
