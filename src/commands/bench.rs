//! `slr bench`: the figures a user wants before a long run, on their machine and device.
//!
//! Each figure runs once untimed (allocations, kernel compilation and autotuning on a GPU),
//! then `--repeats` timed runs, each ended by a device sync; the median is reported with the
//! range. Networks have random weights (PyTorch's default initialisation): the official cost,
//! values without meaning. Memory: the process's peak resident memory during the figure (Linux:
//! the high-water mark, reset before each figure) and, on a GPU, what Burn's allocator reserves
//! on the device after it (its pools keep their pages: about the figure's peak).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use burn::prelude::*;
use model::{Checkpoint, MotionTranslatorConfig, SlrConfig, tensor_from_vec};
use serde::Serialize;
use train::bench::{StepBench, time_steps};
use train::{PerceptualNet, RANDOM_PERCEPTUAL, TrainConfig};

use crate::cli::{BenchArgs, BenchFigure, DeviceArg};

/// The official stage-3 recipe (`train_alpha_finetuneBG_finetuneFluid_v1.sh`).
const OFFICIAL_JOINT: &str = include_str!("../../configs/joint.toml");

/// Frames of the loop whose middle frame is rendered (the official N).
const FRAMES: usize = 60;

/// One measured figure.
#[derive(Debug, Serialize)]
struct Figure {
    /// What was timed, e.g. `render_frame`.
    name: &'static str,
    /// Its size: `W=256`, `384x512`, `W=256 batch=16`.
    size: String,
    /// Median seconds of the timed runs.
    median_s: f64,
    /// Fastest and slowest timed run.
    min_s: f64,
    max_s: f64,
    /// Timed runs.
    runs: usize,
    /// Peak resident memory of the process during the figure, MiB (Linux only).
    #[serde(skip_serializing_if = "Option::is_none")]
    host_peak_mib: Option<f64>,
    /// Device memory Burn's allocator holds after the figure, MiB (GPU backends only).
    #[serde(skip_serializing_if = "Option::is_none")]
    device_reserved_mib: Option<f64>,
    /// What differs from the official workload, when anything does.
    #[serde(skip_serializing_if = "Option::is_none")]
    note: Option<String>,
}

/// The whole report (`--json`).
#[derive(Debug, Serialize)]
struct Report {
    slr_version: &'static str,
    device: &'static str,
    devices: usize,
    threads: usize,
    /// `release`, or `dev` (slr's own crates at opt-level 1, the kernels at 3).
    build: &'static str,
    /// Whether the kernels NaN-fill each output first (built with their `poison` feature, as
    /// for the tests): such figures are slower than a user's build.
    kernels_poisoned: bool,
    /// The processor (figures of one machine compare only with figures of the same one).
    cpu: Cpu,
    figures: Vec<Figure>,
}

/// What the CPU figures depend on besides the code.
#[derive(Debug, Serialize)]
struct Cpu {
    /// `/proc/cpuinfo`'s model name with its family and model numbers (e.g. `AMD EPYC, family
    /// 26, model 2`), else the architecture.
    name: String,
    /// The instruction set the native kernels run with: `avx512`, `avx2` or `baseline`.
    simd: &'static str,
}

impl Cpu {
    fn this_one() -> Self {
        let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let field = |key: &str| {
            info.lines()
                .find_map(|l| {
                    let (k, v) = l.split_once(':')?;
                    (k.trim() == key).then(|| v.trim().to_string())
                })
                .filter(|v| !v.is_empty())
        };
        let name = match (field("model name"), field("cpu family"), field("model")) {
            (Some(n), Some(f), Some(m)) => format!("{n}, family {f}, model {m}"),
            (Some(n), _, _) => n,
            _ => std::env::consts::ARCH.to_string(),
        };
        Self {
            name,
            simd: model::cpu::simd(),
        }
    }
}

/// Runs `slr bench`.
pub fn run(args: &BenchArgs) -> anyhow::Result<ExitCode> {
    if args.repeats == 0 {
        anyhow::bail!("--repeats must be at least 1");
    }
    let sizes = match args.size {
        Some(w) => vec![w],
        None => vec![256, 768],
    };
    for &w in &sizes {
        sim::check_working_size(w, "--size")?;
    }
    sim::check_working_size(args.train_size, "--train-size")?;
    let on_gpu = args.device.kind != DeviceArg::Cpu;
    let batch = args.batch.unwrap_or(if on_gpu { 16 } else { 1 });
    if batch == 0 {
        anyhow::bail!("--batch must be at least 1");
    }
    if !batch.is_multiple_of(args.devices) {
        anyhow::bail!(
            "--batch {batch} does not split evenly over --devices {}",
            args.devices
        );
    }
    let device = crate::commands::device(&args.device)?;
    if model::cpu::POISONED {
        tracing::warn!(
            "this binary's kernels were built with their `poison` feature (as for the \
             tests): they NaN-fill every output first, so its figures are slower than a user's \
             build; time a `cargo build --release` binary"
        );
    }
    let wants = |f: BenchFigure| args.only.is_empty() || args.only.contains(&f);
    let mut bench = Bench {
        device: device.clone(),
        repeats: args.repeats,
        json: args.json,
        figures: Vec::new(),
    };

    if wants(BenchFigure::Encode) || wants(BenchFigure::Render) {
        let slr = SlrConfig::official_v1().init(&device)?;
        for &w in &sizes {
            let image = test_image(3, w, w, &device);
            if wants(BenchFigure::Encode) {
                bench.time("encode", format!("W={w}"), None, || {
                    let _ = slr.encode(image.clone())?;
                    Ok(())
                })?;
            }
            if wants(BenchFigure::Render) {
                let state = slr.encode(image.clone())?;
                let (fwd, bwd) = displacements(w, FRAMES / 2, FRAMES, &device);
                bench.time("render_frame", format!("W={w}"), None, || {
                    let _ = slr.render(&state, fwd.clone(), bwd.clone(), FRAMES / 2, FRAMES);
                    Ok(())
                })?;
            }
        }
    }
    if wants(BenchFigure::Motion) {
        let net = MotionTranslatorConfig::official().init_seeded(1, &device)?;
        for &w in &sizes {
            let m = w.div_ceil(256) * 256;
            let x = test_image(6, m, m, &device);
            let note = (m != w)
                .then(|| format!("W={w} rounded up to {m}: the translator needs multiples of 256"));
            bench.time("motion_translator", format!("W={m}"), note, || {
                let _ = net.forward(x.clone())?;
                Ok(())
            })?;
        }
    }
    if wants(BenchFigure::Lpips) {
        let (net, note) = match crate::commands::metrics::metric_net(&args.lpips, &device) {
            Ok(net) => (net, None),
            Err(e) => {
                tracing::warn!("LPIPS with random weights (timing only): {e:#}");
                (
                    infer::MetricNet::random(2, &device)?,
                    Some("random LPIPS weights (timing only)".to_string()),
                )
            }
        };
        let (a, b) = metric_pair(&device);
        bench.time("lpips", "384x512".into(), note, || {
            let _ = net.lpips(a.clone(), b.clone())?;
            Ok(())
        })?;
    }
    if wants(BenchFigure::Ssim) {
        let (a, b) = metric_pair(&device);
        bench.time("ssim", "384x512".into(), None, || {
            let _ = infer::ssim(a.clone(), b.clone());
            Ok(())
        })?;
    }
    if wants(BenchFigure::Depth) {
        let config = model::depth::DepthAnythingConfig::small_v2();
        let net = model::depth::DepthAnything::load(&Checkpoint::fresh(3, None), &config, &device)?;
        let x = test_image(3, 518, 518, &device);
        bench.time("depth_anything_v2_small", "518x518".into(), None, || {
            let _ = net.forward(x.clone());
            Ok(())
        })?;
    }
    if wants(BenchFigure::Flow) {
        let raft = model::flow::Raft::load(&Checkpoint::fresh(4, None), &device)?;
        let (a, b) = (
            test_image(3, 256, 448, &device),
            test_image(3, 256, 448, &device).flip([3]),
        );
        bench.time("raft_large_12_updates", "256x448".into(), None, || {
            let _ = raft.flow(a.clone(), b.clone(), model::flow::DEFAULT_ITERS);
            Ok(())
        })?;
    }
    // Last: a training run holds its peak memory in its optimiser state and pools.
    if wants(BenchFigure::Train) {
        bench.train_step(args, batch)?;
    }

    let report = Report {
        slr_version: env!("CARGO_PKG_VERSION"),
        device: args.device.kind.name(),
        devices: args.devices,
        threads: rayon::current_num_threads(),
        build: if cfg!(debug_assertions) {
            "dev"
        } else {
            "release"
        },
        kernels_poisoned: model::cpu::POISONED,
        cpu: Cpu::this_one(),
        figures: bench.figures,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(ExitCode::SUCCESS)
}

/// The figures measured so far, and how.
struct Bench {
    device: Device,
    repeats: usize,
    json: bool,
    figures: Vec<Figure>,
}

impl Bench {
    /// Times `f` (one warm-up, then `repeats` runs, each ended by a device sync).
    fn time(
        &mut self,
        name: &'static str,
        size: String,
        note: Option<String>,
        mut f: impl FnMut() -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        self.device.memory_cleanup();
        reset_host_peak();
        let mut secs = Vec::with_capacity(self.repeats);
        for run in 0..=self.repeats {
            let clock = Instant::now();
            f().with_context(|| format!("bench {name} {size}"))?;
            self.device
                .sync()
                .map_err(|e| anyhow::anyhow!("bench {name} {size}: the device failed: {e:?}"))?;
            if run > 0 {
                secs.push(clock.elapsed().as_secs_f64());
            }
        }
        self.push(name, size, secs, note);
        Ok(())
    }

    /// One stage-3 iteration with the official loss stack, timed from a short training run.
    fn train_step(&mut self, args: &BenchArgs, batch: usize) -> anyhow::Result<()> {
        let official: TrainConfig =
            toml::from_str(OFFICIAL_JOINT).context("the official stage-3 config built into slr")?;
        let config = TrainConfig {
            size: args.train_size,
            batch,
            workers: 1,
            ..official
        };
        let devices = model::devices_named(args.device.kind.name(), args.devices)?
            .into_iter()
            .map(|d| d.autodiff())
            .collect();
        let random = args.perceptual.is_none();
        let perceptual_weights: PathBuf = args
            .perceptual
            .clone()
            .unwrap_or_else(|| RANDOM_PERCEPTUAL.into());
        debug_assert_eq!(config.perceptual_net, PerceptualNet::Vgg19);
        self.device.memory_cleanup();
        reset_host_peak();
        let secs = time_steps(&StepBench {
            config,
            perceptual_weights: Some(perceptual_weights),
            devices,
            iterations: self.repeats,
        })?;
        let mut size = format!("W={} batch={batch}", args.train_size);
        if args.devices > 1 {
            size.push_str(&format!(" devices={}", args.devices));
        }
        self.push(
            "train_step",
            size,
            secs,
            random.then(|| "official loss stack; VGG19 with random weights (timing only)".into()),
        );
        Ok(())
    }

    fn push(&mut self, name: &'static str, size: String, mut secs: Vec<f64>, note: Option<String>) {
        secs.sort_by(f64::total_cmp);
        let median = if secs.is_empty() {
            f64::NAN
        } else {
            secs[secs.len() / 2]
        };
        let figure = Figure {
            name,
            size,
            median_s: median,
            min_s: secs.first().copied().unwrap_or(f64::NAN),
            max_s: secs.last().copied().unwrap_or(f64::NAN),
            runs: secs.len(),
            host_peak_mib: host_peak_mib(),
            device_reserved_mib: self
                .device
                .memory_pool_usage()
                .map(|u| u.bytes_reserved as f64 / (1024.0 * 1024.0)),
            note,
        };
        if !self.json {
            println!("{}", line(&figure));
        }
        self.figures.push(figure);
    }
}

/// One line of the plain report.
fn line(f: &Figure) -> String {
    let ms = |s: f64| {
        if s < 1.0 {
            format!("{:.1} ms", s * 1e3)
        } else {
            format!("{s:.2} s")
        }
    };
    let mut out = format!(
        "{:<18} {:<22} median {:>9}  (min {}, max {}, {} runs)",
        f.name,
        f.size,
        ms(f.median_s),
        ms(f.min_s),
        ms(f.max_s),
        f.runs
    );
    if let Some(m) = f.host_peak_mib {
        out.push_str(&format!("  host peak {m:.0} MiB"));
    }
    if let Some(m) = f.device_reserved_mib {
        out.push_str(&format!("  device {m:.0} MiB"));
    }
    if let Some(n) = &f.note {
        out.push_str(&format!("  [{n}]"));
    }
    out
}

/// A deterministic `[1, c, h, w]` test image in [-1, 1] with texture at every scale.
fn test_image(c: usize, h: usize, w: usize, device: &Device) -> Tensor<4> {
    let data: Vec<f32> = (0..c * h * w)
        .map(|i| ((i * 7919) % 2001) as f32 / 1000.0 - 1.0)
        .collect();
    tensor_from_vec(data, [1, c, h, w], device)
}

/// Two different 384x512 images in [0, 1] (the metrics' pair).
fn metric_pair(device: &Device) -> (Tensor<4>, Tensor<4>) {
    let a = test_image(3, 384, 512, device);
    let b = a.clone().flip([3]);
    ((a + 1.0) * 0.5, (b + 1.0) * 0.5)
}

/// The forward and backward Euler displacements of frame `t` of `n` for a smooth swirl of a few
/// pixels per frame over the whole `w x w` frame (`[1, 2, w, w]` each).
fn displacements(w: usize, t: usize, n: usize, device: &Device) -> (Tensor<4>, Tensor<4>) {
    use std::f32::consts::TAU;
    let motion = sim::MotionField::from_fn(w, w, |x, y| {
        let (fx, fy) = (x as f32 / w as f32, y as f32 / w as f32);
        [2.0 + (TAU * fy).sin(), (TAU * fx).cos()]
    });
    let mut back = motion.clone();
    back.scale(-1.0, -1.0);
    let field =
        |m: &sim::MotionField| tensor_from_vec(m.as_planar().to_vec(), [1, 2, w, w], device);
    (
        field(&sim::euler_displacement(&motion, t)),
        field(&sim::euler_displacement(&back, n - t)),
    )
}

/// Resets the process's peak resident memory to its current size (Linux 4.0+: `5` into
/// `/proc/self/clear_refs`), after the kept kernels of the networks that are gone were dropped
/// and the heap's free pages went back to the system (the binary keeps freed memory,
/// `train::keep_freed_memory`); elsewhere nothing.
fn reset_host_peak() {
    model::cpu::drop_unused_kernels();
    train::release_freed_memory();
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// The process's peak resident memory since the last reset, MiB (`VmHWM`; Linux only).
fn host_peak_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kib: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kib / 1024.0)
}
