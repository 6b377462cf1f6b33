//! Working memory. Per-thread scratch buffers that outlive a call: the kernels' working arrays
//! (im2col bands, Winograd tiles) are taken from the thread's free list and given back when
//! dropped, so a network's hundreds of convolutions neither allocate nor zero-fill them again.
//! And [`zeroed`], the kernels' zero-filled outputs, filled in parallel, or [`unwritten`] room
//! for outputs that a kernel writes in full.

use std::cell::RefCell;

use rayon::prelude::*;

thread_local! {
    static FREE: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// A working array of this thread; its memory returns to the thread's free list on drop.
pub(super) struct Scratch(Vec<f32>);

/// A scratch buffer from this thread's free list (or a new, empty one).
pub(super) fn scratch() -> Scratch {
    Scratch(
        FREE.with(|free| free.borrow_mut().pop())
            .unwrap_or_default(),
    )
}

impl Scratch {
    /// The first `len` values (their contents are whatever an earlier user left; the buffer
    /// only grows, zero-filling what it adds).
    pub(super) fn get(&mut self, len: usize) -> &mut [f32] {
        if self.0.len() < len {
            self.0.resize(len, 0.0);
        }
        &mut self.0[..len]
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let buffer = std::mem::take(&mut self.0);
        // Kept sorted by size, so that a call pops the largest buffer: the roles of the
        // buffers a kernel takes together then settle on the same ones call after call.
        let _ = FREE.try_with(|free| {
            let mut free = free.borrow_mut();
            let at = free.partition_point(|b| b.len() <= buffer.len());
            free.insert(at, buffer);
        });
    }
}

/// An empty vector with room for `len` values, for a kernel that writes every one of them
/// (through `spare_capacity_mut` or the vector's pointer) and then sets the length, instead of
/// zero-filling memory it overwrites anyway. Under test the room is filled with NaN, so that a
/// value the kernel fails to write shows in its results.
pub(super) fn unwritten(len: usize) -> Vec<f32> {
    #[allow(unused_mut)]
    let mut v = Vec::with_capacity(len);
    #[cfg(test)]
    v.spare_capacity_mut()[..len].fill(std::mem::MaybeUninit::new(f32::NAN));
    v
}

/// A new vector of `len` zeros, large ones zero-filled by the pool's threads (one thread
/// alone fills a few tens of MiB in milliseconds while the other cores wait).
pub(super) fn zeroed(len: usize) -> Vec<f32> {
    if len < 1 << 16 {
        return vec![0.0; len];
    }
    let mut v: Vec<f32> = Vec::with_capacity(len);
    v.spare_capacity_mut()
        .par_chunks_mut(1 << 15)
        .for_each(|chunk| {
            for x in chunk {
                x.write(0.0);
            }
        });
    // SAFETY: the capacity is at least `len` and all `len` values were written above.
    unsafe { v.set_len(len) };
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_is_reused_and_only_grows() {
        let ptr = {
            let mut s = scratch();
            s.get(1000)[999] = 7.0;
            s.get(1000).as_ptr()
        };
        let mut s = scratch();
        assert_eq!(s.get(10).as_ptr(), ptr);
        assert_eq!(s.get(1000)[999], 7.0);
        assert_eq!(s.get(2000).len(), 2000);
    }

    #[test]
    fn zeroed_vectors_are_zeros_at_every_size() {
        for len in [0, 5, (1 << 16) - 1, 1 << 16, 3 << 17 | 7] {
            let v = zeroed(len);
            assert_eq!(v.len(), len);
            assert!(v.iter().all(|&x| x == 0.0));
        }
    }
}
