//! The allocation guard: a global allocator over the system's that refuses any single
//! allocation above [`ALLOC_LIMIT`] while a fuzz input is being read, and says which one.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Mutex;
use std::time::Instant;

/// The largest allocation a reader may make for one input (1 GiB).
pub const ALLOC_LIMIT: usize = 1 << 30;

thread_local! {
    /// The reader and input number this thread works on (`""` outside an input).
    static CURRENT: Cell<(&'static str, u64)> = const { Cell::new(("", 0)) };
}

/// Inputs being read, per thread: (reader, input, since), for the watchdog.
static RUNNING: Mutex<Vec<(std::thread::ThreadId, &'static str, u64, Instant)>> =
    Mutex::new(Vec::new());

pub(crate) fn enter(reader: &'static str, k: u64) {
    CURRENT.with(|c| c.set((reader, k)));
    let mut r = RUNNING.lock().unwrap_or_else(|e| e.into_inner());
    let id = std::thread::current().id();
    r.retain(|e| e.0 != id);
    r.push((id, reader, k, Instant::now()));
}

/// Whether this thread is reading a fuzz input.
pub(crate) fn in_input() -> bool {
    CURRENT.try_with(|c| !c.get().0.is_empty()).unwrap_or(false)
}

pub(crate) fn leave() {
    CURRENT.with(|c| c.set(("", 0)));
    let id = std::thread::current().id();
    RUNNING
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .retain(|e| e.0 != id);
}

pub(crate) fn longest_running() -> Option<(&'static str, u64, f64)> {
    let r = RUNNING.lock().unwrap_or_else(|e| e.into_inner());
    r.iter()
        .map(|e| (e.1, e.2, e.3.elapsed().as_secs_f64()))
        .max_by(|a, b| a.2.total_cmp(&b.2))
}

/// The system allocator, refusing allocations above [`ALLOC_LIMIT`] during a fuzz input: the
/// refusal is written to stderr (without allocating) with the reader and input number, then
/// the allocation fails as an out-of-memory would. Install it in a binary with
/// `#[global_allocator] static A: fuzz::GuardAlloc = fuzz::GuardAlloc;`.
pub struct GuardAlloc;

fn refuse(size: usize) -> bool {
    if size <= ALLOC_LIMIT {
        return false;
    }
    let (reader, k) = CURRENT.try_with(|c| c.get()).unwrap_or(("", 0));
    if reader.is_empty() {
        return false;
    }
    // Formatting into a stack buffer: no allocation inside the allocator.
    let mut buf = [0u8; 160];
    let mut w = Cursor {
        buf: &mut buf,
        at: 0,
    };
    let _ = std::fmt::write(
        &mut w,
        format_args!("fuzz: {reader} input {k} asked for {size} bytes (limit {ALLOC_LIMIT})\n"),
    );
    let n = w.at;
    #[cfg(unix)]
    // SAFETY: writing `n` initialised bytes of a live stack buffer to stderr.
    unsafe {
        libc::write(2, buf.as_ptr().cast(), n);
    }
    true
}

struct Cursor<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl std::fmt::Write for Cursor<'_> {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let n = s.len().min(self.buf.len() - self.at);
        self.buf[self.at..self.at + n].copy_from_slice(&s.as_bytes()[..n]);
        self.at += n;
        Ok(())
    }
}

// SAFETY: every call is forwarded to `System` unchanged, except that a refused request returns
// null, which `GlobalAlloc` allows for any failure.
unsafe impl GlobalAlloc for GuardAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if refuse(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if refuse(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if refuse(new_size) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}
