//! Winograd's transformed kernels of the weights that inference convolves again and again (the
//! decoder at every frame, the LPIPS network over an evaluation), kept while the weight lives,
//! so that each is transformed once (F(4x4, 3x3)'s transform of a 384 -> 256 layer costs about
//! as much as its gemms on a 23x31 pair: 5-8 ms here).
//!
//! An entry holds a weak reference to the weight's flex storage, never a strong one, so it keeps
//! no weight alive; it is dropped once the storage is gone. While the weak reference is held the
//! values cannot change in place: flex writes through `Arc::make_mut` or `Arc::get_mut`, which
//! move a uniquely held buffer away from its weak references (or refuse) before writing. So a
//! live entry's storage, the same view of it and the same geometry mean the same kernel.
//!
//! An entry may also be the kernel of several weights stacked along the output channels (the
//! one convolution of SPADE's `gamma` and `beta`, [`super::conv2d_stacked`]): it then holds a
//! weak reference to each, and is the same kernel while all of them live.

use std::any::Any;
use std::sync::{Arc, Mutex, PoisonError, Weak};

use burn::backend::flex::FlexTensor;
use kernels::{Algorithm, ConvShape};

/// Most transformed values kept (1 GiB); past it the oldest entries go first.
const CAPACITY: usize = 1 << 28;

/// One weight's transformed kernel, or that of several stacked along the output channels.
struct Entry {
    /// The weights, in stacking order.
    sources: Vec<Source>,
    /// What the transform depends on: the algorithm, the form its kernel is of
    /// (`kernels::dispatch::kernel_form`), `C_out`, `C_in`, the kernel, the stride.
    key: (Algorithm, Algorithm, usize, usize, [usize; 2], [usize; 2]),
    kernel: Arc<Vec<f32>>,
}

/// One weight of an entry.
struct Source {
    /// The weight's storage (only its identity and liveness are read).
    storage: Weak<dyn Any + Send + Sync>,
    /// The weight's values within it: (address, length).
    view: (usize, usize),
}

static CACHE: Mutex<Vec<Entry>> = Mutex::new(Vec::new());

/// The transformed kernel of `weights` stacked along the output channels (one weight: its
/// own) for `algorithm` on `shape` (whose `C_out` is theirs together), from the cache or made
/// and kept; `None` where the algorithm has none (im2col, direct).
pub(super) fn transformed(
    weights: &[&FlexTensor],
    shape: &ConvShape,
    algorithm: Algorithm,
) -> Option<Arc<Vec<f32>>> {
    if matches!(algorithm, Algorithm::Im2col | Algorithm::Direct) {
        return None;
    }
    let storages: Vec<Arc<dyn Any + Send + Sync>> = weights
        .iter()
        .map(|w| -> Arc<dyn Any + Send + Sync> { w.data_arc() })
        .collect();
    let views: Vec<(usize, usize)> = weights
        .iter()
        .map(|w| {
            let values = super::values(w);
            (values.as_ptr() as usize, values.len())
        })
        .collect();
    let key = (
        algorithm,
        kernels::dispatch::kernel_form(shape, algorithm),
        shape.c_out,
        shape.input[1],
        shape.kernel,
        shape.stride,
    );
    let same = |e: &Entry| {
        e.key == key
            && e.sources.len() == storages.len()
            && e.sources
                .iter()
                .zip(&storages)
                .zip(&views)
                .all(|((s, storage), view)| {
                    s.view == *view && std::ptr::addr_eq(s.storage.as_ptr(), Arc::as_ptr(storage))
                })
    };
    {
        let mut cache = CACHE.lock().unwrap_or_else(PoisonError::into_inner);
        drop_dead(&mut cache);
        if let Some(entry) = cache.iter().find(|e| same(e)) {
            return Some(entry.kernel.clone());
        }
    }
    let kernel =
        kernels::dispatch::transformed_kernel(&super::stacked_values(weights), shape, algorithm);
    let kernel = Arc::new(kernel?);
    let mut cache = CACHE.lock().unwrap_or_else(PoisonError::into_inner);
    if !cache.iter().any(same) {
        cache.push(Entry {
            sources: storages
                .iter()
                .zip(views)
                .map(|(storage, view)| Source {
                    storage: Arc::downgrade(storage),
                    view,
                })
                .collect(),
            key,
            kernel: kernel.clone(),
        });
        let mut total: usize = cache.iter().map(|e| e.kernel.len()).sum();
        while total > CAPACITY && cache.len() > 1 {
            total -= cache.remove(0).kernel.len();
        }
    }
    Some(kernel)
}

/// Drops the kernels of weights that are gone: training's convolutions call it, so that the
/// kernels of a validation pass's weights do not outlive them by the whole training stretch
/// that follows, and so does `slr bench` before each memory figure (entries are otherwise
/// dropped at the next inference convolution).
pub(super) fn purge() {
    drop_dead(&mut CACHE.lock().unwrap_or_else(PoisonError::into_inner));
}

fn drop_dead(cache: &mut Vec<Entry>) {
    if !cache.is_empty() {
        cache.retain(|e| e.sources.iter().all(|s| s.storage.strong_count() > 0));
    }
}

/// Whether the cache holds a kernel of `weight`'s storage (tests).
#[cfg(test)]
pub(super) fn holds(weight: &FlexTensor) -> bool {
    let storage: Arc<dyn Any + Send + Sync> = weight.data_arc();
    let cache = CACHE.lock().unwrap_or_else(PoisonError::into_inner);
    cache.iter().any(|e| {
        e.sources
            .iter()
            .any(|s| std::ptr::addr_eq(s.storage.as_ptr(), Arc::as_ptr(&storage)))
    })
}
