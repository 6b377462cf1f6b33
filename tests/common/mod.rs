//! Helpers shared by the end-to-end tests of the `slr` binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A file of the bundled example (`examples/`).
pub fn example(name: &str) -> PathBuf {
    data::repo_root().join("examples").join(name)
}

/// Runs the built `slr` with `args` in `dir`.
pub fn slr(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slr"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("slr runs")
}

/// A path as `&str`.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs, expects success, returns stdout.
pub fn ok(args: &[&str], dir: &Path) -> String {
    let out = slr(args, dir);
    assert!(
        out.status.success(),
        "slr {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs and expects exit code 1 with a one-line error (no panic) mentioning every string of
/// `needles`.
pub fn err(args: &[&str], dir: &Path, needles: &[&str]) {
    let out = slr(args, dir);
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "expected exit 1: {e}");
    let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line: {e}");
    for n in needles {
        assert!(
            lines[0].contains(n),
            "'{}' does not mention '{n}'",
            lines[0]
        );
    }
    assert!(!e.contains("panicked"), "{e}");
}

/// Writes a `.flo` without the finiteness check of `sim::write_flo` (which refuses NaN): for
/// tests of what readers do with a broken file.
pub fn write_flo_unchecked(path: &Path, flow: &sim::MotionField) {
    let mut out = Vec::new();
    out.extend_from_slice(&202021.25f32.to_le_bytes());
    out.extend_from_slice(&(flow.width() as i32).to_le_bytes());
    out.extend_from_slice(&(flow.height() as i32).to_le_bytes());
    for (u, v) in flow.u().iter().zip(flow.v()) {
        out.extend_from_slice(&u.to_le_bytes());
        out.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, out).unwrap();
}

/// `--image`, `--mask` and `--hints` of the bundled example (for `slr motion` and `slr animate`).
pub fn example_scene() -> Vec<String> {
    [
        ("--image", "chenonceau.jpg"),
        ("--mask", "chenonceau_mask.png"),
        ("--hints", "chenonceau_hints.json"),
    ]
    .into_iter()
    .flat_map(|(flag, file)| [flag.to_string(), s(&example(file)).to_string()])
    .collect()
}

/// Owned arguments as the `&str`s [`ok`], [`err`] and [`slr`] take.
pub fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

/// The official fixture's I0 (in [-1, 1]) as a `[3, W, W]` float image in [0, 1].
pub fn fixture_image(official: &Path, w: usize, dir: &Path) -> PathBuf {
    let i0 = formats::npy::read_npy(&official.join(format!("parity/w{w}_I0.npy"))).unwrap();
    let p = dir.join(format!("i{w}.npy"));
    formats::npy::write_npy(
        &p,
        &[3, w, w],
        &i0.data.iter().map(|v| v * 0.5 + 0.5).collect::<Vec<_>>(),
    )
    .unwrap();
    p
}

/// The largest `|A fluid + (1 - A) background - frame|` over `n` frames of `px` pixels: how far
/// the frames of `slr animate --layers` are from the composite of their written layers.
pub fn composite_error(
    frames: &[f32],
    background: &[f32],
    fluid: &[f32],
    alpha: &[f32],
    n: usize,
    px: usize,
) -> f32 {
    let plane = 3 * px;
    let mut max = 0.0f32;
    for t in 0..n {
        for c in 0..3 {
            for i in 0..px {
                let a = alpha[t * px + i];
                let k = t * plane + c * px + i;
                max = max.max((a * fluid[k] + (1.0 - a) * background[k] - frames[k]).abs());
            }
        }
    }
    max
}
