//! Values that inference derives from weights alone and would otherwise make anew at every call
//! (a spectral-normalised convolution's `W / sigma` and `1 / sigma`), kept while the tensors
//! they derive from live. As [`super::kernel_cache`]'s entries, an entry holds weak references
//! to its sources' flex storages, never strong ones: it keeps no source alive and is dropped once
//! one is gone, and while it is held no source's values can change in place (see that module's
//! doc), so a live entry is the value of the same inputs. A derived tensor that is kept also
//! keeps its own storage, so the convolutions that use it find their transformed kernels in
//! the kernel cache.
//!
//! A value is kept from the second time it is asked for with the same live sources: a pass
//! whose weights are new at every step (a training step's passes on the plain device over
//! copies of the weights) would otherwise keep a copy of every normalised weight until the
//! step ends (200 MB more peak memory in `slr bench`'s training step) and never use one.

use std::any::Any;
use std::sync::{Arc, Mutex, PoisonError, Weak};

use burn::prelude::*;

/// Most entries kept; past it the oldest go first (each is one layer's weight).
const CAPACITY: usize = 4096;

/// One source of a derived value: its storage's identity and its view of it.
pub struct Source {
    storage: Arc<dyn Any + Send + Sync>,
    view: (usize, usize),
}

/// `t` as a [`Source`] where it is a plain flex f32 tensor (only those are kept); `None`
/// elsewhere.
pub fn source<const D: usize>(t: &Tensor<D>) -> Option<Source> {
    if !super::native(t) {
        return None;
    }
    let flex = super::flex_values(t.clone());
    let values = super::values(&flex);
    let view = (values.as_ptr() as usize, values.len());
    Some(Source {
        storage: flex.data_arc(),
        view,
    })
}

struct Entry {
    what: &'static str,
    sources: Vec<(Weak<dyn Any + Send + Sync>, (usize, usize))>,
    /// Kept from the second request on.
    value: Option<Box<dyn Any + Send + Sync>>,
}

static DERIVED: Mutex<Vec<Entry>> = Mutex::new(Vec::new());

/// `make()`, the value `what` of `sources` (every source a plain flex tensor, [`source`]), from
/// the store or made and kept while the sources live; made at every call where a source is
/// not on the plain flex device.
pub fn derived<T: Clone + Send + Sync + 'static>(
    what: &'static str,
    sources: &[Option<Source>],
    make: impl FnOnce() -> T,
) -> T {
    let Some(sources) = sources
        .iter()
        .map(Option::as_ref)
        .collect::<Option<Vec<_>>>()
    else {
        return make();
    };
    let same = |e: &Entry| {
        e.what == what
            && e.sources.len() == sources.len()
            && e.sources.iter().zip(&sources).all(|((weak, view), s)| {
                *view == s.view && std::ptr::addr_eq(weak.as_ptr(), Arc::as_ptr(&s.storage))
            })
    };
    {
        let mut store = DERIVED.lock().unwrap_or_else(PoisonError::into_inner);
        store.retain(|e| e.sources.iter().all(|(weak, _)| weak.strong_count() > 0));
        if let Some(value) = store
            .iter()
            .find(|e| same(e))
            .and_then(|e| e.value.as_ref()?.downcast_ref::<T>())
        {
            return value.clone();
        }
    }
    let value = make();
    let mut store = DERIVED.lock().unwrap_or_else(PoisonError::into_inner);
    match store.iter_mut().find(|e| same(e)) {
        // Asked for before: kept from now on.
        Some(entry) => {
            if entry.value.is_none() {
                entry.value = Some(Box::new(value.clone()));
            }
        }
        None => {
            store.push(Entry {
                what,
                sources: sources
                    .iter()
                    .map(|s| (Arc::downgrade(&s.storage), s.view))
                    .collect(),
                value: None,
            });
            if store.len() > CAPACITY {
                store.remove(0);
            }
        }
    }
    value
}

/// Drops the entries whose sources are gone (with [`super::drop_unused_kernels`]).
pub(super) fn purge() {
    DERIVED
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .retain(|e| e.sources.iter().all(|(weak, _)| weak.strong_count() > 0));
}

#[cfg(test)]
mod tests {
    use burn::tensor::Distribution;

    use super::*;

    #[test]
    fn a_derived_value_is_kept_while_its_sources_live_and_never_stale() {
        let device = Device::flex();
        let w = Tensor::<2>::random([4, 5], Distribution::Default, &device);
        let made = std::cell::Cell::new(0);
        let twice = |w: &Tensor<2>| {
            derived("test: twice", &[source(w)], || {
                made.set(made.get() + 1);
                w.clone() * 2.0
            })
        };
        let first = twice(&w).into_data();
        assert_eq!(twice(&w).into_data(), first);
        assert_eq!(made.get(), 2, "made the first two times");
        assert_eq!(twice(&w).into_data(), first);
        assert_eq!(twice(&w).into_data(), first);
        assert_eq!(made.get(), 2, "kept from the second time on");
        // A weight changed in place is another storage: made again, the new value.
        let w = w.mul_scalar(3.0);
        let again = twice(&w);
        assert_eq!(made.get(), 3);
        assert_eq!(again.into_data(), (w.clone() * 2.0).into_data());
        // Not on the plain flex device: made at every call.
        let tracked = Tensor::<2>::from_data(w.to_data(), &Device::flex().autodiff());
        derived("test: twice", &[source(&tracked)], || tracked.clone() * 2.0);
        derived("test: twice", &[source(&tracked)], || {
            made.set(made.get() + 1);
            tracked.clone() * 2.0
        });
        assert_eq!(made.get(), 4);
    }
}
