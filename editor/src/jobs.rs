//! Long renders run on their own threads; the page polls them.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use serde::Serialize;

/// Where a job is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Working.
    Running,
    /// Finished.
    Done,
    /// Failed (see `error`).
    Failed,
}

/// One job: progress, the preview frames as PNG, the files written.
#[derive(Debug, Serialize)]
pub struct Job {
    /// Its id.
    pub id: u64,
    /// What it is (`preview`, `export`).
    pub kind: String,
    /// Where it is.
    pub state: JobState,
    /// Steps done.
    pub done: usize,
    /// Steps in all.
    pub total: usize,
    /// Why it failed.
    pub error: Option<String>,
    /// Frames ready to be fetched (previews).
    pub frames: usize,
    /// Files written (exports), relative to the output folder.
    pub files: Vec<String>,
    /// Size of the preview frames.
    pub width: usize,
    /// Height of the preview frames.
    pub height: usize,
    /// Frames per second.
    pub fps: f64,
    /// Seconds from the request to the first frame.
    pub first_frame_seconds: Option<f64>,
    #[serde(skip)]
    /// The preview frames, PNG bytes.
    pub pngs: Vec<Vec<u8>>,
}

/// Jobs that may run at once; a request beyond them is answered "busy" (HTTP 503), so that a
/// burst of requests cannot queue unbounded work.
pub const MAX_RUNNING: usize = 4;

/// Finished jobs kept for the page to fetch; older ones are forgotten.
pub const MAX_FINISHED: usize = 8;

/// Preview frames (PNG bytes) held over all jobs; beyond it the oldest finished jobs are
/// forgotten first.
pub const MAX_FRAME_BYTES: usize = 512 << 20;

/// All jobs of a server, with the memory their frames hold bounded (see [`MAX_FINISHED`],
/// [`MAX_FRAME_BYTES`]).
#[derive(Default)]
pub struct Jobs {
    next: AtomicU64,
    map: Mutex<HashMap<u64, Arc<Mutex<Job>>>>,
    bytes: AtomicUsize,
}

impl Jobs {
    /// Registers a new running job, or says why not (too many running).
    pub fn create(&self, kind: &str, total: usize) -> Result<Arc<Mutex<Job>>, String> {
        let mut map = self.map.lock().expect("jobs lock");
        let running = map
            .values()
            .filter(|j| j.lock().is_ok_and(|j| j.state == JobState::Running))
            .count();
        if running >= MAX_RUNNING {
            return Err(format!(
                "busy: {running} jobs are running; try again when one has finished"
            ));
        }
        let id = self.next.fetch_add(1, Ordering::Relaxed) + 1;
        let job = Arc::new(Mutex::new(Job {
            id,
            kind: kind.into(),
            state: JobState::Running,
            done: 0,
            total,
            error: None,
            frames: 0,
            files: Vec::new(),
            width: 0,
            height: 0,
            fps: infer::DEFAULT_FPS,
            first_frame_seconds: None,
            pngs: Vec::new(),
        }));
        self.evict(&mut map, MAX_FINISHED.saturating_sub(1), MAX_FRAME_BYTES);
        map.insert(id, job.clone());
        Ok(job)
    }

    /// Adds a preview frame to `job`; forgets the oldest finished jobs when the frames of all
    /// jobs exceed [`MAX_FRAME_BYTES`].
    pub fn push_frame(&self, job: &Mutex<Job>, png: Vec<u8>) {
        let n = png.len();
        {
            let mut j = job.lock().expect("job lock");
            j.pngs.push(png);
            j.frames = j.pngs.len();
            j.done = j.frames;
        }
        let total = self.bytes.fetch_add(n, Ordering::Relaxed) + n;
        if total > MAX_FRAME_BYTES {
            let mut map = self.map.lock().expect("jobs lock");
            self.evict(&mut map, MAX_FINISHED, MAX_FRAME_BYTES);
        }
    }

    /// Frame bytes held now.
    pub fn frame_bytes(&self) -> usize {
        self.bytes.load(Ordering::Relaxed)
    }

    /// Removes the oldest finished jobs until at most `keep` finished ones remain and the frames
    /// held fit in `budget` bytes (running jobs are never removed).
    fn evict(&self, map: &mut HashMap<u64, Arc<Mutex<Job>>>, keep: usize, budget: usize) {
        let mut finished: Vec<(u64, usize)> = map
            .iter()
            .filter_map(|(k, j)| {
                let j = j.lock().ok()?;
                (j.state != JobState::Running).then(|| (*k, j.pngs.iter().map(Vec::len).sum()))
            })
            .collect();
        finished.sort_unstable();
        let mut left = finished.len();
        for (k, bytes) in finished {
            if left <= keep && self.bytes.load(Ordering::Relaxed) <= budget {
                break;
            }
            map.remove(&k);
            self.bytes.fetch_sub(bytes, Ordering::Relaxed);
            left -= 1;
        }
    }

    /// A job by id.
    pub fn get(&self, id: u64) -> Option<Arc<Mutex<Job>>> {
        self.map.lock().expect("jobs lock").get(&id).cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finished_jobs_and_their_frames_are_bounded() {
        let jobs = Jobs::default();
        for _ in 0..40 {
            let job = jobs.create("preview", 3).unwrap();
            for _ in 0..3 {
                jobs.push_frame(&job, vec![0u8; 30 << 20]);
            }
            job.lock().unwrap().state = JobState::Done;
        }
        assert!(jobs.frame_bytes() <= MAX_FRAME_BYTES + (90 << 20));
        assert!(jobs.map.lock().unwrap().len() <= MAX_FINISHED);
        // Running jobs are capped, and never evicted.
        let running: Vec<_> = (0..MAX_RUNNING)
            .map(|_| jobs.create("export", 1).unwrap())
            .collect();
        assert!(jobs.create("export", 1).unwrap_err().starts_with("busy"));
        for j in &running {
            let id = j.lock().unwrap().id;
            assert!(jobs.get(id).is_some());
        }
    }
}
