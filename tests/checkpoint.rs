//! End-to-end tests of `slr info` and `slr export`: exported checkpoints load in `slr animate`
//! and give identical frames; the stored options travel; bad files are clear errors.

mod common;

use common::{ok, slr};

#[test]
fn exported_checkpoints_animate_identically() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let pth = official.join("slr_v1_random_init.pth");
    let info = ok(&["info", "--checkpoint", pth.to_str().unwrap()], d);
    assert!(
        info.contains("SLR v1") && info.contains("W = 256") && info.contains("| net_bg |"),
        "{info}"
    );
    ok(
        &[
            "export",
            "--checkpoint",
            pth.to_str().unwrap(),
            "--to",
            "burnpack",
            "--out",
            "g.bpk",
            "--part",
            "generator",
        ],
        d,
    );
    ok(
        &[
            "export",
            "--checkpoint",
            pth.to_str().unwrap(),
            "--to",
            "safetensors",
            "--out",
            "g.safetensors",
        ],
        d,
    );
    for f in ["g.bpk", "g.safetensors"] {
        let i = ok(&["info", "--checkpoint", f], d);
        assert!(i.contains("SLR v1") && i.contains("W = 256"), "{f}: {i}");
    }
    let image = image::RgbImage::from_fn(48, 40, |x, y| {
        image::Rgb([(x * 5) as u8, (y * 6) as u8, 77])
    });
    image.save(d.join("p.png")).unwrap();
    sim::write_flo(
        &d.join("p.flo"),
        &sim::MotionField::from_fn(48, 40, |x, _| [0.3 + x as f32 * 0.01, 0.2]),
    )
    .unwrap();
    let mut outs = Vec::new();
    for (ck, out) in [
        (pth.to_str().unwrap(), "a.npy"),
        ("g.bpk", "b.npy"),
        ("g.safetensors", "c.npy"),
    ] {
        ok(
            &[
                "animate",
                "--image",
                "p.png",
                "--flow",
                "p.flo",
                "--checkpoint",
                ck,
                "--size",
                "32",
                "--frames",
                "3",
                "--out",
                out,
            ],
            d,
        );
        outs.push(formats::npy::read_npy(&d.join(out)).unwrap());
    }
    assert_eq!(outs[0], outs[1]);
    assert_eq!(outs[0], outs[2]);
    // The motion part of a motion checkpoint; a part that is absent is an error.
    let motion = official.join("motion_random_init.pth");
    ok(
        &[
            "export",
            "--checkpoint",
            motion.to_str().unwrap(),
            "--to",
            "safetensors",
            "--out",
            "m.safetensors",
            "--part",
            "motion",
        ],
        d,
    );
    assert!(ok(&["info", "--checkpoint", "m.safetensors"], d).contains("motion translator"));
    let out = slr(
        &[
            "export",
            "--checkpoint",
            motion.to_str().unwrap(),
            "--to",
            "safetensors",
            "--out",
            "x.safetensors",
            "--part",
            "generator",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing to export"));
    // A motion checkpoint is not a generator.
    let out = slr(
        &[
            "animate",
            "--image",
            "p.png",
            "--flow",
            "p.flo",
            "--checkpoint",
            "m.safetensors",
            "--out",
            "z.npy",
        ],
        d,
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no SLR generator"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_checkpoints_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    std::fs::write(d.join("text.pth"), b"hello").unwrap();
    std::fs::write(d.join("text.bpk"), b"hello").unwrap();
    std::fs::write(d.join("text.safetensors"), b"hello").unwrap();
    for f in ["text.pth", "text.bpk", "text.safetensors", "missing.pth"] {
        let out = slr(&["info", "--checkpoint", f], d);
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{e}");
        assert!(
            e.trim().lines().count() == 1 && e.contains(f) && !e.contains("panicked"),
            "{e}"
        );
    }
    if let Some(official) = testkit::shared_for_test("fixtures/official") {
        // A truncated official checkpoint.
        let bytes = std::fs::read(official.join("slr_v1_random_init.pth")).unwrap();
        std::fs::write(d.join("cut.pth"), &bytes[..bytes.len() / 2]).unwrap();
        let out = slr(
            &[
                "export",
                "--checkpoint",
                "cut.pth",
                "--to",
                "safetensors",
                "--out",
                "o.safetensors",
            ],
            d,
        );
        assert_eq!(out.status.code(), Some(1));
        assert!(String::from_utf8_lossy(&out.stderr).contains("cut.pth"));
    }
}
