//! Using a model: animating a still into a seamless loop ([`animate`], with a network or the
//! weight-free [`pixel`] renderer; [`animation`] runs the whole sequence from a photo's motion
//! inputs, for the CLI and the editor alike), writing the frames ([`FrameWriter`]: mp4, GIF, PNG, npy), and
//! the paper's metrics ([`MetricNet`]: LPIPS v0.1 AlexNet in both conventions, PSNR, SSIM as the
//! official evaluation computes them), on Burn tensors, batched.
#![warn(missing_docs)]

mod animate;
mod depth;
mod edit;
mod error;
mod eval;
mod flow;
mod metrics;
mod output;
mod pipeline;
pub mod pixel;
mod refine;
mod render;
mod still;
mod videos;

pub use animate::{
    AnimateOptions, DEFAULT_NETWORK_SIZE, Frame, Layers, Renderer, animate, check_network_size,
    moving_region,
};
pub use depth::{DISPARITY_FLOOR, Disparity};
pub use edit::{
    DEFAULT_BACKGROUND_MIX, DEFAULT_FLUID_MIX, LayerEdits, Replacement, Texture, is_video,
};
pub use error::{Error, Result};
pub use eval::{
    EvalReport, EvalSetup, RegionMetrics, SceneOptions, SequenceEvaluator, VideoReport,
    evaluate_scene, evaluate_sequence,
};
pub use flow::estimate_flow;
pub use metrics::{
    LPIPS_MIN_SIDE, MetricNet, Metrics, check_metric_size, image_tensor, load_image, psnr, ssim,
};
pub use output::{DEFAULT_FPS, Format, FrameWriter, planar_to_image};
pub use pipeline::{Motion, Translation, animation, motion};
pub use refine::refine_motion;
pub use render::{AnimationJob, OutputSpec, write_animation};
pub use still::Still;
pub use videos::{
    DEFAULT_FLOW_WINDOW, VIDEO_EXTENSIONS, VideoEvent, VideoOptions, VideoOutcome, list_videos,
    prepare_videos,
};
