//! Long renders run on their own threads; the page polls them.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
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

/// All jobs of a server.
#[derive(Default)]
pub struct Jobs {
    next: AtomicU64,
    map: Mutex<HashMap<u64, Arc<Mutex<Job>>>>,
}

impl Jobs {
    /// Registers a new running job.
    pub fn create(&self, kind: &str, total: usize) -> Arc<Mutex<Job>> {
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
            fps: 30.0,
            first_frame_seconds: None,
            pngs: Vec::new(),
        }));
        let mut map = self.map.lock().expect("jobs lock");
        // Keep memory bounded: forget the oldest finished jobs beyond 32.
        if map.len() >= 32 {
            let mut finished: Vec<u64> = map
                .iter()
                .filter(|(_, j)| {
                    j.lock()
                        .map(|j| j.state != JobState::Running)
                        .unwrap_or(true)
                })
                .map(|(k, _)| *k)
                .collect();
            finished.sort_unstable();
            for k in finished.into_iter().take(map.len() - 31) {
                map.remove(&k);
            }
        }
        map.insert(id, job.clone());
        job
    }

    /// A job by id.
    pub fn get(&self, id: u64) -> Option<Arc<Mutex<Job>>> {
        self.map.lock().expect("jobs lock").get(&id).cloned()
    }
}
