//! Batches of training samples as Burn tensors, made on worker threads with prefetch (the
//! only part of the data pipeline that needs Burn, so it lives with its one user).
//!
//! Worker `k` of `n` makes batches `k, k + n, k + 2n, ...`; the consumer receives them in order
//! (batch `b` of epoch `e` is the same whatever the number of workers), each item drawing from
//! [`item_rng`]`(seed, epoch, index)`.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use burn::prelude::*;
use burn::tensor::TensorData;
use rand::Rng;

use data::{Clip, Dataset, FrameSource, Result, Sample, SampleOptions, item_rng, make_sample_with};

/// A batch `[B, ...]` at `W x W`.
#[derive(Clone, Debug)]
pub struct Batch {
    /// Frames `s`, `t`, `e`: three `[B, 3, W, W]` in [-1, 1].
    pub frames: [Tensor<4>; 3],
    /// Motion `[B, 2, W, W]`, pixels per frame at `W`.
    pub flow: Tensor<4>,
    /// Averaged backgrounds `[B, 3, W, W]` in [-1, 1] (zeros where a clip has none).
    pub background: Tensor<4>,
    /// Alpha labels `[B, 1, W, W]`.
    pub alpha_label: Tensor<4>,
    /// The motion translator's dense hints `[B, 2, W, W]`, pixels per frame (zeros for items
    /// made without [`SampleOptions::hints`]).
    pub hint: Tensor<4>,
    /// `(s, t, e)` per item.
    pub index: Vec<[usize; 3]>,
    /// Clip id per item.
    pub clips: Vec<String>,
}

impl Batch {
    /// Items in the batch.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether the batch has no item.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// The batch split into `devices.len()` consecutive shards of equal size, shard `i` moved to
    /// `devices[i]` (data-parallel training). `None` when the batch does not split evenly.
    pub fn shards(&self, devices: &[Device]) -> Option<Vec<Batch>> {
        let n = devices.len();
        if n == 0 || !self.len().is_multiple_of(n) {
            return None;
        }
        let size = self.len() / n;
        let part = |t: &Tensor<4>, i: usize, device: &Device| {
            t.clone().narrow(0, i * size, size).to_device(device)
        };
        Some(
            devices
                .iter()
                .enumerate()
                .map(|(i, d)| Batch {
                    frames: self.frames.each_ref().map(|f| part(f, i, d)),
                    flow: part(&self.flow, i, d),
                    background: part(&self.background, i, d),
                    alpha_label: part(&self.alpha_label, i, d),
                    hint: part(&self.hint, i, d),
                    index: self.index[i * size..(i + 1) * size].to_vec(),
                    clips: self.clips[i * size..(i + 1) * size].to_vec(),
                })
                .collect(),
        )
    }
}

/// How the loader draws items.
#[derive(Clone, Debug)]
pub struct LoaderOptions {
    /// Items per batch.
    pub batch: usize,
    /// Worker threads.
    pub workers: usize,
    /// Batches made ahead per worker.
    pub prefetch: usize,
    /// Seed of every item's RNG.
    pub seed: u64,
    /// Epoch (changes every item).
    pub epoch: u64,
    /// Number of batches to make (`None`: forever).
    pub batches: Option<usize>,
    /// First batch number (to resume).
    pub first_batch: usize,
    /// Balanced sampling: 9 in 10 items from the shallow/transparent list.
    pub balanced: bool,
    /// Sample size and augmentation.
    pub sample: SampleOptions,
    /// Bytes of decoded frames each worker keeps ([`ClipCache`]).
    pub cache_bytes: usize,
}

/// Picks the clip of item `index`: round robin, or balanced (9 in 10 from the shallow list).
fn pick<'a>(
    clips: &'a [Clip],
    shallow: &[usize],
    balanced: bool,
    rng: &mut impl Rng,
    index: u64,
) -> &'a Clip {
    if balanced && !shallow.is_empty() && rng.random_bool(0.9) {
        return &clips[shallow[rng.random_range(0..shallow.len())]];
    }
    &clips[(index % clips.len() as u64) as usize]
}

/// Decoded clips (frames, motion, rocks, averaged background) kept by one worker, least recently used first out, within a byte budget: a
/// clip is decoded once (all its frames, one ffmpeg run) instead of once per item.
pub struct ClipCache {
    budget: usize,
    used: usize,
    entries: Vec<CachedClip>,
}

/// A cached clip's frames, motion and rocks.
type Cached = (
    Arc<Vec<image::RgbImage>>,
    Arc<sim::MotionField>,
    Option<Arc<sim::Mask>>,
    Option<Arc<image::RgbImage>>,
);

struct CachedClip {
    id: String,
    frames: Arc<Vec<image::RgbImage>>,
    flow: Arc<sim::MotionField>,
    rocks: Option<Arc<sim::Mask>>,
    background: Option<Arc<image::RgbImage>>,
    bytes: usize,
}

impl ClipCache {
    /// A cache holding at most `budget` bytes of decoded frames (at least one clip).
    pub fn new(budget: usize) -> Self {
        Self {
            budget,
            used: 0,
            entries: Vec::new(),
        }
    }

    fn get(&mut self, clip: &Clip) -> Result<Cached> {
        if let Some(i) = self.entries.iter().position(|e| e.id == clip.id) {
            let e = self.entries.remove(i);
            let out = (
                e.frames.clone(),
                e.flow.clone(),
                e.rocks.clone(),
                e.background.clone(),
            );
            self.entries.push(e);
            return Ok(out);
        }
        let source = FrameSource::open(clip)?;
        let (w, h) = source.size();
        let (flow, rocks) = data::clip_motion(clip, w, h)?;
        let background = clip
            .background
            .as_deref()
            .map(data::read_image)
            .transpose()?
            .map(Arc::new);
        let mut frames = Vec::with_capacity(source.len());
        source.for_each(|_, f| frames.push(f.clone()))?;
        let bytes = frames.len() * w * h * 3;
        while self.used + bytes > self.budget && !self.entries.is_empty() {
            let e = self.entries.remove(0);
            self.used -= e.bytes;
        }
        let entry = CachedClip {
            id: clip.id.clone(),
            frames: Arc::new(frames),
            flow: Arc::new(flow),
            rocks: rocks.map(Arc::new),
            background,
            bytes,
        };
        let out = (
            entry.frames.clone(),
            entry.flow.clone(),
            entry.rocks.clone(),
            entry.background.clone(),
        );
        self.used += bytes;
        self.entries.push(entry);
        Ok(out)
    }
}

impl Default for ClipCache {
    /// 1 GiB.
    fn default() -> Self {
        Self::new(1 << 30)
    }
}

/// Makes item `index` of `epoch` (deterministic).
pub fn make_item(
    dataset: &Dataset,
    cache: &mut ClipCache,
    opts: &LoaderOptions,
    index: u64,
) -> Result<Sample> {
    let shallow: Vec<usize> = dataset
        .clips
        .iter()
        .enumerate()
        .filter(|(_, c)| c.shallow)
        .map(|(i, _)| i)
        .collect();
    let mut rng = item_rng(opts.seed, opts.epoch, index);
    let clip = pick(&dataset.clips, &shallow, opts.balanced, &mut rng, index);
    let (frames, flow, rocks, background) = cache.get(clip)?;
    let read = |idx: &[usize]| Ok(idx.iter().map(|&i| frames[i].clone()).collect());
    make_sample_with(
        clip,
        frames.len(),
        &flow,
        rocks.as_deref(),
        background.as_deref(),
        read,
        &mut rng,
        &opts.sample,
    )
}

/// Stacks samples into tensors on `device`.
pub fn collate(samples: &[Sample], size: usize, device: &Device) -> Batch {
    let b = samples.len();
    let stack = |f: &dyn Fn(&Sample) -> Vec<f32>, c: usize| {
        let data: Vec<f32> = samples.iter().flat_map(f).collect();
        Tensor::<4>::from_data(TensorData::new(data, [b, c, size, size]), device)
    };
    let frames = [0, 1, 2].map(|k| stack(&|s: &Sample| s.frames[k].clone(), 3));
    Batch {
        frames,
        flow: stack(&|s: &Sample| s.flow.as_planar().to_vec(), 2),
        background: stack(
            &|s: &Sample| {
                s.background
                    .clone()
                    .unwrap_or_else(|| vec![0.0; 3 * size * size])
            },
            3,
        ),
        alpha_label: stack(&|s: &Sample| s.alpha_label.clone(), 1),
        hint: stack(
            &|s: &Sample| {
                s.hint
                    .as_ref()
                    .map_or_else(|| vec![0.0; 2 * size * size], |h| h.as_planar().to_vec())
            },
            2,
        ),
        index: samples.iter().map(|s| s.index).collect(),
        clips: samples.iter().map(|s| s.clip.clone()).collect(),
    }
}

/// Batches from worker threads, in order.
pub struct Loader {
    receivers: Vec<Receiver<Result<Batch>>>,
    handles: Vec<JoinHandle<()>>,
    next: usize,
    remaining: Option<usize>,
}

fn worker(
    dataset: Arc<Dataset>,
    opts: LoaderOptions,
    k: usize,
    device: Device,
    tx: SyncSender<Result<Batch>>,
) {
    let mut cache = ClipCache::new(opts.cache_bytes);
    let mut b = opts.first_batch + k;
    loop {
        if opts.batches.is_some_and(|n| b >= opts.first_batch + n) {
            return;
        }
        let items: Result<Vec<Sample>> = (0..opts.batch)
            .map(|i| make_item(&dataset, &mut cache, &opts, (b * opts.batch + i) as u64))
            .collect();
        let batch = items.map(|s| collate(&s, opts.sample.size, &device));
        if tx.send(batch).is_err() {
            return;
        }
        b += opts.workers;
    }
}

impl Loader {
    /// Starts `opts.workers` threads making batches of `dataset` on `device`.
    pub fn new(dataset: Arc<Dataset>, opts: LoaderOptions, device: &Device) -> Self {
        let workers = opts.workers.max(1);
        let opts = LoaderOptions { workers, ..opts };
        let mut receivers = Vec::new();
        let mut handles = Vec::new();
        for k in 0..workers {
            let (tx, rx) = sync_channel(opts.prefetch.max(1));
            let (d, o, dev) = (dataset.clone(), opts.clone(), device.clone());
            handles.push(std::thread::spawn(move || worker(d, o, k, dev, tx)));
            receivers.push(rx);
        }
        Self {
            receivers,
            handles,
            next: 0,
            remaining: opts.batches,
        }
    }
}

impl Iterator for Loader {
    type Item = Result<Batch>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.remaining == Some(0) {
            return None;
        }
        let k = self.next % self.receivers.len();
        let batch = self.receivers[k].recv().ok()?;
        self.next += 1;
        if let Some(r) = self.remaining.as_mut() {
            *r -= 1;
        }
        Some(batch)
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.receivers.clear();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}
