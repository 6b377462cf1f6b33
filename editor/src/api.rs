//! The HTTP routes: the page and the JSON API.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use axum::extract::rejection::JsonRejection;
use axum::extract::{DefaultBodyLimit, Path, State};
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use base64::Engine;
use infer::{AnimateOptions, Format, OutputSpec, Renderer, Still};
use serde::Deserialize;
use sim::{MotionInputs, MotionRequest, MotionSource, SurfaceOptions};

use crate::jobs::{Job, JobState};
use crate::scene::CheckedScene;
use crate::{AppState, BODY_LIMIT, Scene};

const PAGE: &str = include_str!("../assets/index.html");

/// An error answer: a status and `{"error": message}`.
#[derive(Debug)]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// What went wrong.
    pub message: String,
}

impl ApiError {
    /// HTTP 400.
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::BAD_REQUEST,
            message: message.into(),
        }
    }

    fn not_found(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::NOT_FOUND,
            message: message.into(),
        }
    }

    /// HTTP 503: too much work running.
    fn busy(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::SERVICE_UNAVAILABLE,
            message: message.into(),
        }
    }

    fn internal(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::INTERNAL_SERVER_ERROR,
            message: message.into(),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (
            self.status,
            Json(serde_json::json!({ "error": self.message })),
        )
            .into_response()
    }
}

/// A JSON body, any rejection (malformed, wrong fields, too large) as HTTP 400.
fn body<T>(r: Result<Json<T>, JsonRejection>) -> Result<T, ApiError> {
    match r {
        Ok(Json(v)) => Ok(v),
        Err(JsonRejection::BytesRejection(_)) => Err(ApiError::bad_request(format!(
            "request body too large or unreadable (limit {} MiB)",
            BODY_LIMIT >> 20
        ))),
        Err(e) => Err(ApiError::bad_request(format!(
            "malformed request: {}",
            e.body_text()
        ))),
    }
}

/// The routes over `state`.
pub fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .route("/", get(|| async { Html(PAGE) }))
        .route("/api/info", get(info))
        .route("/api/photo", get(photo))
        .route("/api/motion", post(motion))
        .route("/api/preview", post(preview))
        .route("/api/export", post(export))
        .route("/api/jobs/{id}", get(job))
        .route("/api/jobs/{id}/frames/{k}", get(frame))
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .with_state(state)
}

async fn info(State(s): State<Arc<AppState>>) -> Json<serde_json::Value> {
    Json(serde_json::json!({
        "name": s.name, "width": s.photo.width(), "height": s.photo.height(),
        "checkpoint": s.checkpoint.as_ref().map(|p| p.display().to_string()),
        "out_dir": s.out_dir.display().to_string(),
    }))
}

async fn photo(State(s): State<Arc<AppState>>) -> Response {
    ([(header::CONTENT_TYPE, "image/png")], s.photo_png.clone()).into_response()
}

/// The motion inputs and request of a checked scene on `photo` (resized to `size` first when
/// given), for [`infer::motion`] and [`infer::animation`]: the same pipeline as the CLI's.
fn motion_inputs(
    photo: &image::RgbImage,
    depth: Option<&sim::DepthMap>,
    scene: &CheckedScene,
    size: Option<(usize, usize)>,
) -> Result<(MotionInputs, MotionRequest), ApiError> {
    let (w0, h0) = (photo.width() as usize, photo.height() as usize);
    let (w, h) = size.unwrap_or((w0, h0));
    let resized = (w, h) != (w0, h0);
    let image = if resized {
        image::imageops::resize(
            photo,
            w as u32,
            h as u32,
            image::imageops::FilterType::Triangle,
        )
    } else {
        photo.clone()
    };
    let mut hints = if resized {
        scene.hints.rescaled((w0, h0), (w, h))
    } else {
        scene.hints.clone()
    };
    if resized && let Some(s) = scene.hints.sigma {
        hints.sigma = Some(s * h as f32 / h0 as f32);
    }
    let inputs = MotionInputs {
        image,
        mask: if resized {
            scene.mask.resize_nearest(w, h)
        } else {
            scene.mask.clone()
        },
        obstacles: scene.obstacles.as_ref().map(|o| {
            if resized {
                o.resize_nearest(w, h)
            } else {
                o.clone()
            }
        }),
        source: MotionSource::Hints(hints),
        depth: depth.cloned(),
        obstacle_depth: None,
        objects: scene
            .layers
            .objects_at(w as f64 / w0 as f64, w, h)
            .map_err(ApiError::bad_request)?,
    };
    let request = MotionRequest {
        simulation: scene.simulation,
        surface: SurfaceOptions {
            sim: scene.options.clone(),
            stride: None,
        },
        size: None,
        keep_speed: true,
    };
    Ok((inputs, request))
}

/// The options of an animation of a scene: `frames` frames at speed 1, the scene's layer
/// textures, the network at the editor's working size (the inserted objects come from the
/// inputs, see [`infer::animation`]).
fn animate_options(
    s: &AppState,
    renderer: &Renderer,
    scene: &CheckedScene,
    frames: usize,
) -> Result<AnimateOptions, String> {
    Ok(AnimateOptions {
        size: matches!(renderer, Renderer::Network(_)).then_some(s.network_size),
        frames,
        speed: 1.0,
        layers: false,
        edits: scene.layers.edits(frames)?,
        inserts: Vec::new(),
    })
}

/// A scene's animation through the CLI's sequence ([`infer::animation`]): its motion (refined
/// by the editor's motion translator, if any) and the job, at `size` (`None`: the photo's).
fn scene_animation(
    st: &AppState,
    scene: &CheckedScene,
    renderer: Renderer,
    frames: usize,
    size: Option<(usize, usize)>,
    device: &burn::prelude::Device,
) -> Result<(infer::Motion, infer::AnimationJob), String> {
    let (inputs, request) =
        motion_inputs(&st.photo, st.depth.as_ref(), scene, size).map_err(|e| e.message)?;
    let opts = animate_options(st, &renderer, scene, frames)?;
    let translation = st.translation();
    infer::animation(
        Still::from_image(&inputs.image),
        &inputs,
        &request,
        translation.as_ref(),
        renderer,
        opts,
        device,
        &mut |_| {},
    )
    .map_err(|e| e.to_string())
}

fn png(img: &image::RgbImage) -> Vec<u8> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .expect("PNG encoding to memory");
    bytes
}

async fn motion(
    State(s): State<Arc<AppState>>,
    req: Result<Json<Scene>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let scene = body(req)?;
    let st = s.clone();
    tokio::task::spawn_blocking(move || {
        let checked = scene.check(st.photo.width() as usize, st.photo.height() as usize)?;
        let (inputs, request) = motion_inputs(&st.photo, st.depth.as_ref(), &checked, None)?;
        let translation = st.translation();
        let out = infer::motion(
            &Still::from_image(&inputs.image),
            &inputs,
            &request,
            translation.as_ref(),
            &st.device,
            &mut |_| {},
        )
        .map_err(|e| ApiError::bad_request(e.to_string()))?;
        let m = out.animated();
        let viz = sim::render_flow(
            m,
            Some(&inputs.image),
            Some(out.fluid()),
            &sim::VizOptions::arrows_for(m.width(), m.height()),
        );
        let b64 = base64::engine::general_purpose::STANDARD.encode(png(&viz));
        Ok(Json(serde_json::json!({
            "viz": format!("data:image/png;base64,{b64}"),
            "mean_speed": m.mean_speed(Some(out.fluid())),
            "max_speed": m.max_speed(),
        })))
    })
    .await
    .map_err(|e| ApiError::internal(e.to_string()))?
}

/// Options of a preview.
#[derive(Deserialize)]
struct PreviewRequest {
    #[serde(flatten)]
    scene: Scene,
    /// Longest side of the preview, pixels.
    #[serde(default = "default_preview_size")]
    size: usize,
    /// Frames of the loop.
    #[serde(default = "default_preview_frames")]
    frames: usize,
    /// `pixel` or `checkpoint`.
    #[serde(default)]
    renderer: Option<String>,
}

fn default_preview_size() -> usize {
    256
}

fn default_preview_frames() -> usize {
    30
}

/// The renderer a request names: the pixel renderer, or the network loaded (once, at start)
/// from `--checkpoint`.
fn renderer(s: &AppState, choice: Option<&str>) -> Result<Renderer, String> {
    match (choice.unwrap_or("pixel"), &s.generator) {
        ("pixel", _) => Ok(Renderer::Pixel),
        ("checkpoint", Some(g)) => Ok(Renderer::Network(g.lock().expect("generator lock").clone())),
        ("checkpoint", None) => Err("no checkpoint: start slr edit with --checkpoint".into()),
        (other, _) => Err(format!(
            "renderer must be pixel or checkpoint, got '{other}'"
        )),
    }
}

fn fail(job: &Mutex<Job>, e: impl std::fmt::Display) {
    let mut j = job.lock().expect("job lock");
    j.state = JobState::Failed;
    j.error = Some(e.to_string());
}

async fn preview(
    State(s): State<Arc<AppState>>,
    req: Result<Json<PreviewRequest>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let started = Instant::now();
    let req = body(req)?;
    if !(16..=1024).contains(&req.size) || !(2..=240).contains(&req.frames) {
        return Err(ApiError::bad_request(
            "preview size must be in 16..=1024 and frames in 2..=240",
        ));
    }
    let (w0, h0) = (s.photo.width() as usize, s.photo.height() as usize);
    let checked = req.scene.check(w0, h0)?;
    let k = req.size as f64 / w0.max(h0) as f64;
    let (w, h) = (
        ((w0 as f64 * k).round() as usize).max(8),
        ((h0 as f64 * k).round() as usize).max(8),
    );
    let device = s.device.clone();
    let r = renderer(&s, req.renderer.as_deref()).map_err(ApiError::bad_request)?;
    if checked.layers.replaces() && matches!(r, Renderer::Pixel) {
        return Err(ApiError::bad_request(
            "a layer texture needs the checkpoint renderer: the pixel renderer has no background and fluid layers",
        ));
    }
    let job = s
        .jobs
        .create("preview", req.frames)
        .map_err(ApiError::busy)?;
    {
        let mut j = job.lock().expect("job lock");
        (j.width, j.height) = (w, h);
    }
    let id = job.lock().expect("job lock").id;
    let st = s.clone();
    std::thread::spawn(move || {
        let run = || -> Result<(), String> {
            let (_, anim) = scene_animation(&st, &checked, r, req.frames, Some((w, h)), &device)?;
            anim.render(0..req.frames, &device, |frame| {
                let bytes = png(&infer::planar_to_image(&frame.image, w, h));
                {
                    let mut j = job.lock().expect("job lock");
                    if j.first_frame_seconds.is_none() {
                        j.first_frame_seconds = Some(started.elapsed().as_secs_f64());
                    }
                }
                st.jobs.push_frame(&job, bytes);
                Ok(())
            })
            .map_err(|e| e.to_string())
        };
        match run() {
            Ok(()) => job.lock().expect("job lock").state = JobState::Done,
            Err(e) => fail(&job, e),
        }
    });
    Ok(Json(
        serde_json::json!({ "job": id, "width": w, "height": h, "frames": req.frames }),
    ))
}

/// Options of an export.
#[derive(Deserialize)]
struct ExportRequest {
    #[serde(flatten)]
    scene: Scene,
    /// Base name of the video (letters, digits, `-` and `_` only).
    #[serde(default = "default_name")]
    name: String,
    /// `mp4` or `gif`.
    #[serde(default = "default_format")]
    format: String,
    #[serde(default = "default_export_frames")]
    frames: usize,
    #[serde(default = "default_fps")]
    fps: f64,
    #[serde(default)]
    renderer: Option<String>,
}

fn default_name() -> String {
    "animation".into()
}
fn default_format() -> String {
    "mp4".into()
}
fn default_export_frames() -> usize {
    infer::AnimateOptions::default().frames
}
fn default_fps() -> f64 {
    infer::DEFAULT_FPS
}

/// A file name that stays inside the output folder: 1 to 64 of `[A-Za-z0-9_-]`.
pub fn safe_name(name: &str) -> Result<&str, ApiError> {
    if name.is_empty()
        || name.len() > 64
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(ApiError::bad_request(format!(
            "name '{name}' is not allowed: use 1 to 64 letters, digits, '-' or '_' (files stay in the output folder)"
        )));
    }
    Ok(name)
}

async fn export(
    State(s): State<Arc<AppState>>,
    req: Result<Json<ExportRequest>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let req = body(req)?;
    let name = safe_name(&req.name)?.to_string();
    let format = match req.format.as_str() {
        "mp4" => Format::Mp4,
        "gif" => Format::Gif,
        other => {
            return Err(ApiError::bad_request(format!(
                "format must be mp4 or gif, got '{other}'"
            )));
        }
    };
    if !((1..=600).contains(&req.frames) && req.fps > 0.0 && req.fps <= 120.0) {
        return Err(ApiError::bad_request(
            "frames must be in 1..=600 and fps in (0, 120]",
        ));
    }
    let (w0, h0) = (s.photo.width() as usize, s.photo.height() as usize);
    let checked = req.scene.check(w0, h0)?;
    let device = s.device.clone();
    let r = renderer(&s, req.renderer.as_deref()).map_err(ApiError::bad_request)?;
    if checked.layers.replaces() && matches!(r, Renderer::Pixel) {
        return Err(ApiError::bad_request(
            "a layer texture needs the checkpoint renderer: the pixel renderer has no background and fluid layers",
        ));
    }
    let job = s
        .jobs
        .create("export", req.frames)
        .map_err(ApiError::busy)?;
    let id = job.lock().expect("job lock").id;
    let st = s.clone();
    std::thread::spawn(move || {
        let run = || -> Result<Vec<String>, String> {
            // Each export gets a folder of its own, created here (never one that existed: no
            // race with a concurrent export, no link planted in advance).
            let (folder, out_dir) = export_folder(&st.out_dir, &name)?;
            let out_dir = &out_dir;
            let mut files = Vec::new();
            let mut save = |file: &str,
                            f: &dyn Fn(&std::path::Path) -> Result<(), String>|
             -> Result<(), String> {
                f(&out_dir.join(file))?;
                files.push(format!("{folder}/{file}"));
                Ok(())
            };
            save("mask.png", &|p| {
                checked.mask.save_png(p).map_err(|e| e.to_string())
            })?;
            save("hints.json", &|p| {
                let json =
                    serde_json::to_string_pretty(&checked.hints).map_err(|e| e.to_string())?;
                formats::write_atomic(p, json.as_bytes()).map_err(|e| e.to_string())
            })?;
            if let Some(o) = &checked.obstacles {
                save("obstacles.png", &|p| {
                    o.save_png(p).map_err(|e| e.to_string())
                })?;
            }
            let (out, anim) = scene_animation(&st, &checked, r, req.frames, None, &device)?;
            save("motion.flo", &|p| {
                sim::write_flow(p, out.animated()).map_err(|e| e.to_string())
            })?;
            let video = format!("{name}.{}", format.extension());
            let outputs = [OutputSpec {
                path: out_dir.join(&video),
                format,
                gif_width: None,
            }];
            infer::write_animation(&anim, &outputs, req.fps, &device, |_| {
                job.lock().expect("job lock").done += 1
            })
            .map_err(|e| e.to_string())?;
            files.push(format!("{folder}/{video}"));
            Ok(files)
        };
        match run() {
            Ok(files) => {
                let mut j = job.lock().expect("job lock");
                j.files = files;
                j.state = JobState::Done;
            }
            Err(e) => fail(&job, e),
        }
    });
    Ok(Json(serde_json::json!({ "job": id })))
}

/// Creates the folder of one export inside `out_dir`: `name`, else `name-2`, `name-3`, ...
/// (the first that does not exist; `create_dir` fails on any existing entry, a link included).
fn export_folder(
    out_dir: &std::path::Path,
    name: &str,
) -> Result<(String, std::path::PathBuf), String> {
    for k in 1..=10_000 {
        let folder = if k == 1 {
            name.to_string()
        } else {
            format!("{name}-{k}")
        };
        let path = out_dir.join(&folder);
        match std::fs::create_dir(&path) {
            Ok(()) => return Ok((folder, path)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(format!("{}: {e}", path.display())),
        }
    }
    Err(format!(
        "{}: no free export folder named {name}-<k>",
        out_dir.display()
    ))
}

fn find(s: &AppState, id: &str) -> Result<Arc<Mutex<Job>>, ApiError> {
    let id: u64 = id
        .parse()
        .map_err(|_| ApiError::bad_request(format!("job id '{id}' is not a number")))?;
    s.jobs
        .get(id)
        .ok_or_else(|| ApiError::not_found(format!("no job {id}")))
}

async fn job(
    State(s): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let job = find(&s, &id)?;
    let j = job.lock().expect("job lock");
    Ok(Json(serde_json::to_value(&*j).expect("serialisable")))
}

async fn frame(
    State(s): State<Arc<AppState>>,
    Path((id, k)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let job = find(&s, &id)?;
    let k: usize = k
        .parse()
        .map_err(|_| ApiError::bad_request(format!("frame '{k}' is not a number")))?;
    let j = job.lock().expect("job lock");
    let bytes = j.pngs.get(k).cloned().ok_or_else(|| {
        ApiError::not_found(format!(
            "frame {k} of job {} is not ready ({} are)",
            j.id,
            j.pngs.len()
        ))
    })?;
    Ok((
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        bytes,
    )
        .into_response())
}
