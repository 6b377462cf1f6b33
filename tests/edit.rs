//! Editing with the layers: texture replacement of the background and fluid layers (a two-layer
//! checkpoint), and objects inserted into the photo (solid for the motion, drawn over every
//! frame), through the CLI.

mod common;

use std::path::{Path, PathBuf};

use common::{composite_error, err, example, example_scene, fixture_image, ok, s, strs};
use formats::npy::read_npy;

/// A `w x h` test pattern in [0, 1], planar, and its PNG.
fn pattern(dir: &Path, name: &str, w: u32, h: u32, phase: u32) -> (PathBuf, Vec<f32>) {
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([
            ((x * 7 + phase * 40) % 256) as u8,
            ((y * 5 + phase * 90) % 256) as u8,
            (((x + y) * 3) % 256) as u8,
        ])
    });
    let path = dir.join(name);
    img.save(&path).unwrap();
    (path, planar(&img))
}

fn planar(img: &image::RgbImage) -> Vec<f32> {
    let (w, h) = img.dimensions();
    let n = (w * h) as usize;
    let mut out = vec![0.0; 3 * n];
    for (i, p) in img.pixels().enumerate() {
        for c in 0..3 {
            out[c * n + i] = p.0[c] as f32 / 255.0;
        }
    }
    out
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

struct Layers {
    frames: Vec<f32>,
    background: Vec<f32>,
    fluid: Vec<f32>,
    alpha: Vec<f32>,
}

fn read_layers(out: &Path) -> Layers {
    let stem = out.file_stem().unwrap().to_string_lossy().into_owned();
    let part = |what: &str| {
        read_npy(&out.with_file_name(format!("{stem}_{what}.npy")))
            .unwrap()
            .data
    };
    Layers {
        frames: read_npy(out).unwrap().data,
        background: part("background"),
        fluid: part("fluid"),
        alpha: part("alpha"),
    }
}

/// Every frame is `A fluid + (1 - A) background` of its written layers.
fn assert_composites(l: &Layers, n: usize, px: usize) {
    let max = composite_error(&l.frames, &l.background, &l.fluid, &l.alpha, n, px);
    assert!(max < 1e-5, "frames composite their layers within {max}");
}

#[test]
fn replaced_layers_are_the_mix_and_frames_composite_them() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (w, n) = (64usize, 8usize);
    let image = fixture_image(&official, w, d);
    let ckpt = official.join("slr_v1_random_init.pth");
    let flow = official.join("parity/w64_motion.npy");
    let run = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "animate",
            "--image",
            s(&image),
            "--flow",
            s(&flow),
            "--checkpoint",
            s(&ckpt),
            "--size",
            "64",
            "--frames",
            "8",
            "--layers",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        ok(&args, d);
        read_layers(&d.join(out))
    };
    let plain = run("plain.npy", &[]);
    let px = w * w;

    // The background layer: (1 - M) bg + M new, M = 0.75 by default.
    let (tex, tex_planar) = pattern(d, "tex.png", 64, 64, 0);
    let bg = run("bg.npy", &["--replace-background", s(&tex)]);
    for t in 0..n {
        let want: Vec<f32> = (0..3 * px)
            .map(|k| 0.25 * plain.background[t * 3 * px + k] + 0.75 * tex_planar[k])
            .collect();
        let got = &bg.background[t * 3 * px..(t + 1) * 3 * px];
        assert!(
            max_diff(got, &want) < 1e-6,
            "t = {t}: {}",
            max_diff(got, &want)
        );
    }
    assert_eq!(bg.fluid, plain.fluid, "the fluid layer is not touched");
    assert_composites(&bg, n, px);
    assert!(
        max_diff(&bg.frames, &plain.frames) > 1e-2,
        "the frames changed"
    );

    // M = 0 is the plain run, bit for bit.
    let zero = run(
        "zero.npy",
        &["--replace-background", s(&tex), "--background-mix", "0"],
    );
    assert_eq!(zero.frames, plain.frames);

    // The fluid layer from a looping video of 4 frames (4 divides 8): frame t uses t mod 4.
    let video = d.join("tex.mp4");
    let mut writer = data::VideoWriter::create(&video, 64, 64, 30.0).unwrap();
    for k in 0..4 {
        let (_, p) = pattern(d, &format!("v{k}.png"), 64, 64, k + 1);
        writer
            .write(infer::planar_to_image(&p, 64, 64).as_raw())
            .unwrap();
    }
    writer.finish().unwrap();
    let decoded: Vec<Vec<f32>> = data::Video::open(&video)
        .unwrap()
        .read_frames(&[0, 1, 2, 3])
        .unwrap()
        .into_iter()
        .map(|f| planar(&f.into_image()))
        .collect();
    let fl = run(
        "fluid.npy",
        &["--replace-fluid", s(&video), "--fluid-mix", "0.5"],
    );
    for t in 0..n {
        let want: Vec<f32> = (0..3 * px)
            .map(|k| 0.5 * plain.fluid[t * 3 * px + k] + 0.5 * decoded[t % 4][k])
            .collect();
        let got = &fl.fluid[t * 3 * px..(t + 1) * 3 * px];
        assert!(
            max_diff(got, &want) < 1e-6,
            "t = {t}: {}",
            max_diff(got, &want)
        );
    }
    assert_eq!(fl.background, plain.background);
    assert_composites(&fl, n, px);

    // Bad input: the pixel renderer, a mix outside [0, 1], a texture that does not decode.
    let base = [
        "animate",
        "--image",
        s(&image),
        "--flow",
        s(&flow),
        "--size",
        "64",
        "--frames",
        "2",
    ];
    err(
        &[
            &base[..],
            &["--replace-background", s(&tex), "--out", "p.gif"],
        ]
        .concat(),
        d,
        &["--checkpoint", "pixel renderer"],
    );
    err(
        &[
            &base[..],
            &[
                "--checkpoint",
                s(&ckpt),
                "--replace-fluid",
                s(&tex),
                "--fluid-mix",
                "1.5",
                "--out",
                "p.gif",
            ],
        ]
        .concat(),
        d,
        &["--fluid-mix", "[0, 1]"],
    );
    let broken = d.join("broken.mp4");
    std::fs::write(&broken, b"not a video").unwrap();
    err(
        &[
            &base[..],
            &[
                "--checkpoint",
                s(&ckpt),
                "--replace-fluid",
                s(&broken),
                "--out",
                "p.gif",
            ],
        ]
        .concat(),
        d,
        &["broken.mp4"],
    );
    assert!(!d.join("p.gif").exists());
}

/// An opaque `w x h` rectangle object (RGBA, a 2 px transparent border).
fn object(dir: &Path, w: u32, h: u32) -> PathBuf {
    let img = image::RgbaImage::from_fn(w + 4, h + 4, |x, y| {
        if (2..w + 2).contains(&x) && (2..h + 2).contains(&y) {
            image::Rgba([200, 40, 30, 255])
        } else {
            image::Rgba([0, 0, 0, 0])
        }
    });
    let path = dir.join("object.png");
    img.save(&path).unwrap();
    path
}

/// A window of `w x h` inside the example's water, away from its edges: top-left corner.
fn water_window(w: usize, h: usize) -> (usize, usize) {
    let mask = sim::Mask::load(&example("chenonceau_mask.png")).unwrap();
    let (mw, mh) = (mask.width(), mask.height());
    let m = 12;
    for y in (m..mh - h - m).step_by(8) {
        for x in (m..mw - w - m).step_by(8) {
            let inside = (y - m..y + h + m).all(|yy| (x - m..x + w + m).all(|xx| mask.get(xx, yy)));
            if inside {
                return (x, y);
            }
        }
    }
    panic!("no water window of {w}x{h}");
}

#[test]
fn an_inserted_object_is_solid_for_the_water_and_drawn_over_every_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (ow, oh) = (24usize, 24usize);
    let obj = object(d, ow as u32, oh as u32);
    let (x, y) = water_window(ow + 4, oh + 4);
    let at = format!("{x},{y}");
    // `slr motion` of the example (2D simulation), with `extra` flags.
    let motion_args = |out: &str, extra: &[&str]| {
        let mut a = vec!["motion".to_string()];
        a.extend(example_scene());
        a.extend(["--sim", "2d", "--steps", "20", "--out", out].map(String::from));
        a.extend(extra.iter().map(|x| x.to_string()));
        a
    };
    ok(&strs(&motion_args("free.npy", &[])), d);
    ok(
        &strs(&motion_args(
            "object.npy",
            &["--insert", s(&obj), "--at", &at],
        )),
        d,
    );
    let free = read_npy(&d.join("free.npy")).unwrap();
    let held = read_npy(&d.join("object.npy")).unwrap();
    let (w, h) = (free.shape[3], free.shape[2]);
    let (ox, oy) = (x + 2, y + 2); // the opaque part
    let u = |f: &formats::npy::NpyArray, px: usize, py: usize| f.data[py * w + px];
    let v = |f: &formats::npy::NpyArray, px: usize, py: usize| f.data[w * h + py * w + px];
    for py in oy..oy + oh {
        for px in ox..ox + ow {
            assert_eq!(
                (u(&held, px, py), v(&held, px, py)),
                (0.0, 0.0),
                "moves at {px},{py}"
            );
        }
    }
    // Around it the water goes by: the flow through the object's outline (its normal
    // component one pixel outside) is a small part of the speed there, and smaller than the
    // same flux without the object.
    let flux = |f: &formats::npy::NpyArray| {
        let (mut normal, mut speed) = (0.0f32, 0.0f32);
        for py in oy..oy + oh {
            for px in [ox - 1, ox + ow] {
                normal += u(f, px, py).abs();
                speed += u(f, px, py).hypot(v(f, px, py));
            }
        }
        for px in ox..ox + ow {
            for py in [oy - 1, oy + oh] {
                normal += v(f, px, py).abs();
                speed += u(f, px, py).hypot(v(f, px, py));
            }
        }
        (normal, speed)
    };
    let (n_held, s_held) = flux(&held);
    let (n_free, s_free) = flux(&free);
    assert!(s_held > 0.0, "the water moves around the object");
    assert!(
        n_held / s_held < 0.5 * (n_free / s_free),
        "through the outline: {:.3} of the speed with the object, {:.3} without",
        n_held / s_held,
        n_free / s_free
    );

    // Every frame shows the object exactly where it is opaque (pixel renderer).
    let mut animate = vec!["animate".to_string()];
    animate.extend(example_scene());
    animate.extend(
        [
            "--sim",
            "none",
            "--insert",
            s(&obj),
            "--at",
            &at,
            "--frames",
            "3",
            "--size",
            "256",
            "--out",
            "a.npy",
        ]
        .map(String::from),
    );
    ok(&strs(&animate), d);
    let frames = read_npy(&d.join("a.npy")).unwrap();
    let (fw, fh) = (frames.shape[3], frames.shape[2]);
    assert_eq!((fw, fh), (w, h), "frames at the photo's size");
    let plane = 3 * fw * fh;
    for t in 0..3 {
        for py in oy..oy + oh {
            for px in ox..ox + ow {
                let got: Vec<f32> = (0..3)
                    .map(|c| frames.data[t * plane + c * fw * fh + py * fw + px])
                    .collect();
                assert_eq!(
                    got,
                    [200.0 / 255.0, 40.0 / 255.0, 30.0 / 255.0],
                    "t {t} at {px},{py}"
                );
            }
        }
    }

    // Bad input: no alpha, outside the photo, --insert without --at.
    let rgb = d.join("rgb.png");
    image::RgbImage::new(8, 8).save(&rgb).unwrap();
    for (extra, needles) in [
        (
            vec!["--insert", s(&rgb), "--at", "10,10"],
            vec!["rgb.png", "alpha"],
        ),
        (
            vec!["--insert", s(&obj), "--at", "5000,10"],
            vec!["--at", "outside"],
        ),
        (vec!["--insert", s(&obj)], vec!["--at"]),
    ] {
        err(&strs(&motion_args("x.npy", &extra)), d, &needles);
    }
    assert!(!d.join("x.npy").exists());
}
