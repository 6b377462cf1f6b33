//! The readers under test, each with its seeds: valid files of its format.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// One reader of user files.
pub struct Reader {
    /// Its name (`flo`, `npy`, ...).
    pub name: &'static str,
    /// The extension of the scratch file path-based readers are given.
    pub extension: &'static str,
    /// Valid inputs to mutate.
    pub seeds: Vec<Vec<u8>>,
    /// Reads one input (`bytes`, also written to `path` for readers that open files):
    /// `Ok` when accepted, `Err` with the reason when refused. It must not panic.
    pub read: fn(&[u8], &Path) -> Result<(), String>,
}

fn repo() -> PathBuf {
    data::repo_root()
}

/// The files of a shared folder (skipped when the shared folder is absent: the generated seeds
/// remain) whose names satisfy `keep`.
fn shared_files(folder: &str, keep: impl Fn(&str) -> bool) -> Vec<Vec<u8>> {
    let Ok(dir) = data::shared_path(folder) else {
        return Vec::new();
    };
    files_in(&dir, keep)
}

fn files_in(dir: &Path, keep: impl Fn(&str) -> bool) -> Vec<Vec<u8>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    paths.sort();
    paths
        .into_iter()
        .filter(|p| p.is_file() && p.file_name().and_then(|n| n.to_str()).is_some_and(&keep))
        .filter_map(|p| std::fs::read(p).ok())
        .collect()
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    std::fs::write(path, bytes).map_err(|e| format!("scratch file: {e}"))
}

/// A checkpoint reader (`.pth`, `.safetensors`, `.bpk` by the scratch file's extension).
fn open_checkpoint(bytes: &[u8], path: &Path) -> Result<(), String> {
    write(path, bytes)?;
    model::Checkpoint::open(path)
        .map(drop)
        .map_err(|e| e.to_string())
}

/// slr's image loader (PNG or JPEG, by content).
fn open_image(bytes: &[u8], path: &Path) -> Result<(), String> {
    write(path, bytes)?;
    formats::image_io::open(path)
        .map(drop)
        .map_err(|e| e.to_string())
}

fn small_flow() -> sim::MotionField {
    let (w, h) = (8, 6);
    let data = (0..2 * w * h)
        .map(|i| (i as f32 * 0.37).sin() * 3.0)
        .collect();
    sim::MotionField::from_planar(w, h, data).expect("a valid field")
}

/// A file written by `write_to` into a scratch folder, read back.
fn generated(name: &str, write_to: impl FnOnce(&Path)) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join(name);
    write_to(&path);
    std::fs::read(&path).expect("the generated seed")
}

fn image_seed(format: image::ImageFormat, color: bool) -> Vec<u8> {
    let img = image::RgbImage::from_fn(24, 16, |x, y| {
        image::Rgb([(x * 10) as u8, (y * 15) as u8, ((x + y) * 5) as u8])
    });
    let dynamic = if color {
        image::DynamicImage::ImageRgb8(img)
    } else {
        image::DynamicImage::ImageLuma8(image::DynamicImage::ImageRgb8(img).to_luma8())
    };
    let mut bytes = Vec::new();
    dynamic
        .write_to(&mut std::io::Cursor::new(&mut bytes), format)
        .expect("encoding a small image");
    bytes
}

fn checkpoint_seed(ext: &str) -> Vec<u8> {
    let mut tensors = BTreeMap::new();
    tensors.insert(
        "conv.weight".to_string(),
        model::RawTensor {
            shape: vec![2, 1, 2, 2],
            data: (0..8).map(|i| i as f32 * 0.5 - 1.0).collect(),
        },
    );
    tensors.insert(
        "conv.bias".to_string(),
        model::RawTensor {
            shape: vec![2],
            data: vec![0.1, -0.2],
        },
    );
    generated(&format!("seed.{ext}"), |p| {
        let c = model::Checkpoint::from_tensors(p, tensors, Some(serde_json_opts()));
        if ext == "bpk" {
            c.save_burnpack(p, |_| true, &[]).expect("burnpack seed");
        } else {
            c.save_safetensors(p, |_| true, &[])
                .expect("safetensors seed");
        }
    })
}

fn serde_json_opts() -> serde_json::Value {
    serde_json::json!({"W": 64, "use_alpha": true})
}

fn motion_pth_seeds() -> Vec<Vec<u8>> {
    shared_files("data/datasets/variants", |n| n.ends_with("_motion.pth"))
}

fn pickle_seeds() -> Vec<Vec<u8>> {
    let mut seeds: Vec<Vec<u8>> = motion_pth_seeds()
        .iter()
        .filter_map(|b| {
            let mut out = Vec::new();
            lz4_flex::frame::FrameDecoder::new(b.as_slice())
                .read_to_end(&mut out)
                .ok()?;
            Some(out)
        })
        .collect();
    seeds.extend(files_in(&repo().join("fuzz/seeds"), |n| {
        n.ends_with(".pkl")
    }));
    seeds
}

/// Every reader of user files, with its seeds (a reader whose seeds all come from the shared
/// folder has none without it).
pub fn readers() -> Vec<Reader> {
    let flow = small_flow();
    let mut flo = vec![generated("seed.flo", |p| {
        sim::write_flo(p, &flow).expect("flo")
    })];
    flo.extend(shared_files("data/datasets/variants", |n| {
        n.ends_with(".flo")
    }));
    flo.extend(shared_files("data/datasets/corrupt", |n| {
        n.ends_with(".flo")
    }));
    let mut npy = vec![generated("seed.npy", |p| {
        formats::npy::write_npy(p, &[2, flow.height(), flow.width()], flow.as_planar())
            .expect("npy")
    })];
    npy.extend(shared_files("data/datasets/variants", |n| {
        n == "small_motion_reference.npy"
    }));
    npy.extend(shared_files("data/datasets/holynski_sample", |n| {
        n.ends_with(".npy")
    }));
    let mut hints = files_in(&repo().join("examples"), |n| n.ends_with("_hints.json"));
    hints.push(br#"{"hints": [{"x": 10, "y": 20, "u": 1.5, "v": -0.5}], "sigma": 8}"#.to_vec());
    let labels = shared_files(
        "data/datasets/holynski_sample/fluid_region_rock_labels/all",
        |n| n.ends_with(".json"),
    );
    let configs = files_in(&repo().join("configs"), |n| n.ends_with(".toml"));
    let mut png = vec![
        image_seed(image::ImageFormat::Png, true),
        image_seed(image::ImageFormat::Png, false),
    ];
    png.extend(files_in(&repo().join("examples"), |n| {
        n.ends_with("_mask.png")
    }));
    let mut jpeg = vec![
        image_seed(image::ImageFormat::Jpeg, true),
        image_seed(image::ImageFormat::Jpeg, false),
    ];
    jpeg.extend(shared_files("data/datasets/claw_sample/test", |n| {
        n == "man-talking-in-car-qcif-carphone_input.jpg"
    }));
    let pth = files_in(&repo().join("fuzz/seeds"), |n| n.ends_with(".pth"));
    let all = vec![
        Reader {
            name: "pth",
            extension: "pth",
            seeds: pth,
            read: open_checkpoint,
        },
        Reader {
            name: "pickle",
            extension: "pkl",
            seeds: pickle_seeds(),
            read: |b, _| {
                let v = formats::pickle::unpickle(b);
                let a = formats::pickle::unpickle_array(b);
                v.and(a).map(drop)
            },
        },
        Reader {
            name: "motion_pth",
            extension: "pth",
            seeds: motion_pth_seeds(),
            read: |b, _| data::parse_motion_pth(b).map(drop),
        },
        Reader {
            name: "npy",
            extension: "npy",
            seeds: npy,
            read: |b, p| {
                formats::npy::parse_npy(b)?;
                write(p, b)?;
                sim::read_flow_npy(p).map(drop).map_err(|e| e.to_string())
            },
        },
        Reader {
            name: "flo",
            extension: "flo",
            seeds: flo,
            read: |b, _| sim::parse_flo(b).map(drop),
        },
        Reader {
            name: "hints",
            extension: "json",
            seeds: hints,
            read: |b, p| {
                write(p, b)?;
                let h = sim::Hints::load(p).map_err(|e| e.to_string())?;
                h.validate(64, 48, "hints").map_err(|e| e.to_string())
            },
        },
        Reader {
            name: "rock_labels",
            extension: "json",
            seeds: labels,
            read: |b, _| {
                let text = std::str::from_utf8(b).map_err(|e| e.to_string())?;
                let labels = data::RockLabels::parse(text)?;
                labels.rasterise();
                Ok(())
            },
        },
        Reader {
            name: "config",
            extension: "toml",
            seeds: configs,
            read: |b, p| {
                write(p, b)?;
                train::TrainConfig::load(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Reader {
            name: "png",
            extension: "png",
            seeds: png,
            read: open_image,
        },
        Reader {
            name: "jpeg",
            extension: "jpg",
            seeds: jpeg,
            read: open_image,
        },
        Reader {
            name: "safetensors",
            extension: "safetensors",
            seeds: vec![checkpoint_seed("safetensors")],
            read: open_checkpoint,
        },
        Reader {
            name: "burnpack",
            extension: "bpk",
            seeds: vec![checkpoint_seed("bpk")],
            read: open_checkpoint,
        },
    ];
    all
}
