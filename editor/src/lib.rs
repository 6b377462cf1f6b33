//! `slr edit`: a local web editor. An HTTP server (axum, bound to 127.0.0.1 by default) serves
//! one page, embedded in the binary, where a user paints the fluid mask, drags motion hints,
//! places obstacles, previews the motion and a low-resolution loop, and exports the mask, hints,
//! obstacles, motion and the full-resolution video, all through the same code as `slr motion`
//! and `slr animate` (`sim::build_motion`, `infer::animate`, `infer::write_animation`).
//!
//! The JSON API under `/api/`: `GET info`, `GET photo`, `POST motion`, `POST preview` (a job),
//! `POST export` (a job), `GET jobs/{id}`, `GET jobs/{id}/frames/{k}`. Bad requests get HTTP 400
//! with `{"error": "..."}`; long work runs on its own thread and is polled.
#![warn(missing_docs)]

mod api;
mod jobs;
mod layers;
mod scene;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

pub use api::{ApiError, router};
pub use jobs::{Job, JobState, Jobs};
pub use layers::{CheckedLayers, MAX_OBJECTS, SceneObject, SceneTexture};
pub use scene::{CheckedScene, Obstacle, Scene, SimChoice};

/// Largest request body accepted (a PNG mask of a large photo fits many times over).
pub const BODY_LIMIT: usize = 32 << 20;

/// What the server works on.
pub struct EditorConfig {
    /// The photo.
    pub image: PathBuf,
    /// Where exports go.
    pub out_dir: PathBuf,
    /// An SLR checkpoint for previews and exports (else the pixel renderer).
    pub checkpoint: Option<PathBuf>,
    /// Address to listen on (port 0: any free port).
    pub addr: SocketAddr,
    /// Where the networks run (previews and exports).
    pub device: burn::prelude::Device,
    /// The water surface's depth for the surface simulation (`slr edit --depth-model`
    /// estimates it once), any size: resized to the working size; `None` = the ground-plane
    /// prior.
    pub depth: Option<sim::DepthMap>,
    /// The motion translator that refines the hint motion of every motion view, preview and
    /// export (`slr edit --motion-checkpoint`), as `slr animate --motion-checkpoint` does;
    /// `None` = the simulated motion as it is.
    pub translation: Option<infer::Translation>,
}

/// The server's shared state.
pub struct AppState {
    /// The photo.
    pub photo: image::RgbImage,
    /// The photo as PNG bytes (for the page).
    pub photo_png: Vec<u8>,
    /// The photo's file name.
    pub name: String,
    /// Where exports go (canonical).
    pub out_dir: PathBuf,
    /// Checkpoint for the network renderer.
    pub checkpoint: Option<PathBuf>,
    /// Its network, loaded and checked once at start (cloned into each job: the weights are
    /// shared, not copied).
    pub generator: Option<std::sync::Mutex<model::Generator>>,
    /// Running and finished jobs.
    pub jobs: Jobs,
    /// Where the networks run.
    pub device: burn::prelude::Device,
    /// The network's working size W: the checkpoint's stored W, else 256 (as `slr animate`).
    pub network_size: usize,
    /// The surface's depth ([`EditorConfig::depth`]).
    pub depth: Option<sim::DepthMap>,
    /// The motion translator ([`EditorConfig::translation`]), cloned into each job as the
    /// generator is.
    pub translation: Option<std::sync::Mutex<infer::Translation>>,
}

impl AppState {
    /// The motion translator for one job (its weights shared, not copied).
    pub fn translation(&self) -> Option<infer::Translation> {
        self.translation
            .as_ref()
            .map(|t| t.lock().expect("translator lock").clone())
    }
}

/// Errors starting the editor.
#[derive(Debug, thiserror::Error)]
pub enum EditorError {
    /// The photo cannot be read.
    #[error(transparent)]
    Photo(#[from] formats::Error),
    /// The checkpoint cannot be loaded.
    #[error(transparent)]
    Checkpoint(#[from] model::Error),
    /// Anything about files and sockets.
    #[error("{0}")]
    Io(String),
}

/// Loads the photo and prepares the state.
pub fn state(config: &EditorConfig) -> Result<Arc<AppState>, EditorError> {
    let photo = formats::image_io::open_rgb(&config.image)?;
    let mut photo_png = Vec::new();
    photo
        .write_to(
            &mut std::io::Cursor::new(&mut photo_png),
            image::ImageFormat::Png,
        )
        .map_err(|e| EditorError::Io(format!("{}: {e}", config.image.display())))?;
    std::fs::create_dir_all(&config.out_dir)
        .map_err(|e| EditorError::Io(format!("{}: {e}", config.out_dir.display())))?;
    let out_dir = config
        .out_dir
        .canonicalize()
        .map_err(|e| EditorError::Io(format!("{}: {e}", config.out_dir.display())))?;
    let mut network_size = infer::DEFAULT_NETWORK_SIZE;
    let generator = match &config.checkpoint {
        Some(c) if !c.is_file() => {
            return Err(EditorError::Io(format!(
                "{}: no such checkpoint",
                c.display()
            )));
        }
        Some(c) => {
            let ckpt = model::Checkpoint::open(c)?;
            network_size = ckpt.option_usize("W").unwrap_or(network_size);
            Some(std::sync::Mutex::new(model::Generator::load(
                &ckpt,
                &config.device,
            )?))
        }
        None => None,
    };
    let name = config
        .image
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(Arc::new(AppState {
        photo,
        photo_png,
        name,
        out_dir,
        checkpoint: config.checkpoint.clone(),
        generator,
        jobs: Jobs::default(),
        device: config.device.clone(),
        network_size,
        depth: config.depth.clone(),
        translation: config.translation.clone().map(std::sync::Mutex::new),
    }))
}

/// A running server.
pub struct Server {
    /// The address it listens on.
    pub addr: SocketAddr,
    handle: tokio::task::JoinHandle<()>,
    runtime: Option<tokio::runtime::Runtime>,
}

impl Server {
    /// Starts the server on its own runtime (returns once it listens).
    pub fn start(config: &EditorConfig) -> Result<Self, EditorError> {
        let state = state(config)?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .map_err(|e| EditorError::Io(e.to_string()))?;
        let listener = runtime
            .block_on(tokio::net::TcpListener::bind(config.addr))
            .map_err(|e| EditorError::Io(format!("cannot listen on {}: {e}", config.addr)))?;
        let addr = listener
            .local_addr()
            .map_err(|e| EditorError::Io(e.to_string()))?;
        let app = router(state);
        let handle = runtime.spawn(serve(listener, app));
        Ok(Self {
            addr,
            handle,
            runtime: Some(runtime),
        })
    }

    /// The page's URL.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// Serves until Ctrl-C.
    pub fn wait(mut self) {
        if let Some(rt) = self.runtime.take() {
            rt.block_on(async {
                let _ = tokio::signal::ctrl_c().await;
            });
            self.handle.abort();
            rt.shutdown_background();
        }
    }
}

/// Seconds a connection may take to send a request's headers, and may stay idle between
/// requests: a client that opens a connection and sends nothing is dropped after it.
pub const HEADER_TIMEOUT_SECS: u64 = 20;

/// The accept loop: like `axum::serve`, with hyper's header-read timeout driven by a timer
/// (`axum::serve` sets none, so half-open connections were never closed).
async fn serve(listener: tokio::net::TcpListener, app: axum::Router) {
    use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            Err(e) => {
                // Out of file descriptors and the like: wait a little instead of spinning.
                tracing::warn!("accept: {e}");
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                continue;
            }
        };
        let service = hyper_util::service::TowerToHyperService::new(app.clone());
        tokio::spawn(async move {
            let mut builder = hyper_util::server::conn::auto::Builder::new(TokioExecutor::new());
            builder
                .http1()
                .timer(TokioTimer::new())
                .header_read_timeout(std::time::Duration::from_secs(HEADER_TIMEOUT_SECS));
            if let Err(e) = builder
                .serve_connection(TokioIo::new(stream), service)
                .await
            {
                tracing::debug!("connection: {e}");
            }
        });
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.handle.abort();
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_background();
        }
    }
}
