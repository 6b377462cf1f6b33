//! Working memory. Per-thread scratch buffers that outlive a call: the kernels' working arrays
//! (im2col bands, Winograd tiles) are taken from the thread's free list and given back when
//! dropped, so a network's hundreds of convolutions neither allocate nor zero-fill them again.
//! And [`zeroed`], the kernels' zero-filled outputs, filled in parallel, or outputs
//! [`written_by`] a kernel that writes every value, never zero-filled.

use std::cell::RefCell;
use std::mem::MaybeUninit;

use rayon::prelude::*;

thread_local! {
    static FREE: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// A working array of this thread; its memory returns to the thread's free list on drop.
pub struct Scratch(Vec<f32>);

/// A scratch buffer from this thread's free list (or a new, empty one).
pub fn scratch() -> Scratch {
    Scratch(
        FREE.with(|free| free.borrow_mut().pop())
            .unwrap_or_default(),
    )
}

impl Scratch {
    /// The first `len` values (their contents are whatever an earlier user left; the buffer
    /// only grows, zero-filling what it adds).
    pub fn get(&mut self, len: usize) -> &mut [f32] {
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

/// Whether [`written_by`] NaN-fills its room first (under test, or with the `poison` feature,
/// which the tests of `model` turn on). Such kernels are slower than a user's build (each output
/// is filled once more, on the calling thread): `slr bench` says so.
pub const POISONED: bool = cfg!(any(test, feature = "poison"));

/// A vector of `len` values that `write` writes, every one of them, into room that was never
/// initialised, for a kernel that would otherwise zero-fill memory it then overwrites. Under
/// test the room is filled with NaN first, so that a value `write` leaves out shows in the
/// kernel's results.
///
/// # Safety
/// `write` must initialise all `len` values of the slice it is given (the vector's length is
/// set to `len` after it returns).
pub unsafe fn written_by(len: usize, write: impl FnOnce(&mut [MaybeUninit<f32>])) -> Vec<f32> {
    let mut v = Vec::with_capacity(len);
    let room = &mut v.spare_capacity_mut()[..len];
    #[cfg(any(test, feature = "poison"))]
    room.fill(MaybeUninit::new(f32::NAN));
    write(room);
    // SAFETY: the capacity is at least `len`, and the caller guarantees that `write`
    // initialised the first `len` values.
    unsafe { v.set_len(len) };
    v
}

/// `dst` filled with `value`, as the initialised values it now holds (for a kernel that adds
/// into part of its [`written_by`] room).
pub fn filled(dst: &mut [MaybeUninit<f32>], value: f32) -> &mut [f32] {
    dst.fill(MaybeUninit::new(value));
    // SAFETY: every element was written just above, and `MaybeUninit<f32>` has the size,
    // alignment and layout of `f32`.
    unsafe { &mut *(dst as *mut [MaybeUninit<f32>] as *mut [f32]) }
}

/// A new vector of `len` zeros, large ones zero-filled by the pool's threads (one thread
/// alone fills a few tens of MiB in milliseconds while the other cores wait).
pub fn zeroed(len: usize) -> Vec<f32> {
    if len < 1 << 16 {
        return vec![0.0; len];
    }
    // SAFETY: the chunks cover all `len` values and each is filled.
    unsafe {
        written_by(len, |room| {
            room.par_chunks_mut(1 << 15).for_each(|chunk| {
                filled(chunk, 0.0);
            })
        })
    }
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
    fn written_room_is_what_the_writer_wrote_and_nan_under_test_otherwise() {
        // SAFETY: the closure writes all 9 values.
        let v = unsafe {
            written_by(9, |room| {
                for (i, x) in room.iter_mut().enumerate() {
                    x.write(i as f32);
                }
            })
        };
        assert_eq!(v, (0..9).map(|i| i as f32).collect::<Vec<_>>());
        // The guard itself: this closure writes 8 of the 9 values.
        // SAFETY: under test the room is NaN-filled before `write` runs, so all 9 values are
        // initialised all the same.
        let v = unsafe {
            written_by(9, |room| {
                filled(&mut room[..8], 1.0);
            })
        };
        assert!(v[..8].iter().all(|&x| x == 1.0) && v[8].is_nan());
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
