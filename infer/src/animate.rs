//! Animating a still into a seamless loop: with a network (SLR v1 or the single-layer baseline,
//! the official test-mode forward) or with the weight-free [pixel renderer](crate::pixel).
//!
//! The network path follows `test_v1_4eval_rawsize.py`: the image is resized to `W x W` (PIL
//! bilinear), the motion scaled per axis and resized nearest to `W x W`, the per-video part runs
//! once, and each frame `t` uses `D_f = Euler(M, t)` and `D_b = Euler(-M, N - t)`; frames are
//! resized back to the input size (bilinear, `align_corners = false`). Work per frame does not
//! depend on `t` and memory does not grow with `N` (displacements come from an [`EulerTable`]).

use burn::prelude::*;
use model::{Generator, tensor_from_vec, tensor_to_vec};
use sim::{EulerTable, InsertedObject, Mask, MotionField};

use crate::edit::LayerEdits;
use crate::pixel::{PixelSources, render_pixels};
use crate::{Error, Result, Still};

/// What renders the frames.
#[derive(Debug)]
pub enum Renderer {
    /// A network from a checkpoint.
    Network(Generator),
    /// The weight-free pixel renderer.
    Pixel,
}

/// Options of an animation.
#[derive(Clone, Debug)]
pub struct AnimateOptions {
    /// Working size `W` (square). Networks default to 256; the pixel renderer works at the
    /// input's own resolution unless this is set.
    pub size: Option<usize>,
    /// Frames per loop `N` (frame `N` equals frame 0).
    pub frames: usize,
    /// Multiplies the motion.
    pub speed: f32,
    /// Also produce the layers (background, fluid, composite alpha).
    pub layers: bool,
    /// Replaced textures of the two layers (a two-layer network only).
    pub edits: LayerEdits,
    /// Objects inserted into the photo: solid for the motion (it is zero under them) and
    /// composited over every frame at the photo's size (not over the layers).
    pub inserts: Vec<InsertedObject>,
}

impl Default for AnimateOptions {
    fn default() -> Self {
        Self {
            size: None,
            frames: 60,
            speed: 1.0,
            layers: false,
            edits: LayerEdits::default(),
            inserts: Vec::new(),
        }
    }
}

/// The layers of a frame, at the output size, planar, in [0, 1].
#[derive(Clone, Debug)]
pub struct Layers {
    /// Background layer `[3, H, W]` (static).
    pub background: Vec<f32>,
    /// Fluid layer `[3, H, W]`.
    pub fluid: Vec<f32>,
    /// Composite fluid alpha `[1, H, W]`: `frame = alpha fluid + (1 - alpha) background`.
    pub alpha: Vec<f32>,
}

/// One output frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// The frame index `t`.
    pub index: usize,
    /// `[3, H, W]` in [0, 1] at the output size.
    pub image: Vec<f32>,
    /// The layers, when asked for.
    pub layers: Option<Layers>,
}

/// Default working size of the networks (the official test scripts' W).
pub const DEFAULT_NETWORK_SIZE: usize = 256;

/// Renders frames `ts` (each in `0..=N`) of the loop of `still` moving with `motion` and hands
/// each one to `on_frame` as soon as it is done.
///
/// `motion` is in pixels per frame at its own size; any other size than `W x W` is resized
/// nearest and scaled per axis (the official rule). `mask` (the
/// fluid, at the still's size) restricts the pixel renderer's motion; without it the fluid is
/// where the motion is faster than a tenth of its mean speed.
#[allow(clippy::too_many_arguments)]
pub fn animate(
    renderer: &Renderer,
    still: &Still,
    motion: &MotionField,
    mask: Option<&Mask>,
    opts: &AnimateOptions,
    ts: impl IntoIterator<Item = usize>,
    device: &Device,
    mut on_frame: impl FnMut(Frame) -> Result<()>,
) -> Result<()> {
    let n = opts.frames;
    if n == 0 {
        return Err(Error::Options(
            "the number of frames must be at least 1".into(),
        ));
    }
    if !(opts.speed.is_finite()) {
        return Err(Error::Options(format!(
            "speed must be a finite number, got {}",
            opts.speed
        )));
    }
    let (w, h) = (still.width, still.height);
    let (mw, mh) = (motion.width(), motion.height());
    let (ww, wh) = match (renderer, opts.size) {
        (Renderer::Network(_), s) => {
            let s = s.unwrap_or(DEFAULT_NETWORK_SIZE);
            check_network_size(s)?;
            (s, s)
        }
        (Renderer::Pixel, Some(s)) => {
            sim::check_working_size(s, "--size").map_err(|e| Error::Options(e.to_string()))?;
            (s, s)
        }
        (Renderer::Pixel, None) => (w, h),
    };
    if let Some(m) = mask
        && (m.width(), m.height()) != (w, h)
    {
        return Err(Error::Options(format!(
            "the mask is {}x{} but the image is {w}x{h}",
            m.width(),
            m.height()
        )));
    }
    if opts.edits.given() {
        match renderer {
            Renderer::Network(Generator::Slr(_)) => {}
            Renderer::Network(Generator::SingleLayer(_)) => {
                return Err(Error::Options(
                    "layer replacement needs a two-layer model (SLR v1); this checkpoint is the single-layer baseline".into(),
                ));
            }
            Renderer::Pixel => {
                return Err(Error::Options(
                    "layer replacement needs a two-layer network (--checkpoint of SLR v1): the pixel renderer has no background and fluid layers to replace".into(),
                ));
            }
        }
    }
    motion
        .check_finite("motion")
        .map_err(|e| Error::Options(e.to_string()))?;
    let mut m = if (mw, mh) == (ww, wh) {
        motion.clone()
    } else {
        motion.resize_nearest(ww, wh)
    };
    m.scale(opts.speed, opts.speed);
    // Inserted objects are solid: no water moves under them (a flow given as it is included).
    let solid = sim::solid_mask(&opts.inserts, None, w, h).map(|s| s.resize_nearest(ww, wh));
    if let Some(solid) = &solid {
        m.restrict_to(&Mask::from_fn(ww, wh, |x, y| !solid.get(x, y)));
    }
    let (fastest, limit) = (m.max_speed(), sim::max_motion_speed(ww, wh));
    // Negated so that a NaN speed is refused too.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if !(fastest <= limit) {
        return Err(Error::Options(format!(
            "the motion reaches {fastest:.4e} px per frame at {ww}x{wh}, more than the image's \
             size ({limit} px) per frame"
        )));
    }
    let mut neg = m.clone();
    neg.scale(-1.0, -1.0);
    let mut fwd = EulerTable::new(&m, n);
    let mut bwd = EulerTable::new(&neg, n);
    let work = still.resized(ww, wh);
    // The inserted objects over a frame at the photo's size.
    let overlay = |mut image: Vec<f32>| -> Vec<f32> {
        for o in &opts.inserts {
            o.composite(&mut image, w, h);
        }
        image
    };
    let to_output = |planar: Vec<f32>| -> Vec<f32> {
        if (ww, wh) == (w, h) {
            return planar;
        }
        planar
            .chunks(ww * wh)
            .flat_map(|p| sim::resample::bilinear_plane(p, ww, wh, w, h))
            .collect()
    };
    match renderer {
        Renderer::Pixel => {
            let mut fluid_mask = match mask {
                Some(mask) => mask.resize_nearest(ww, wh),
                None => moving_region(&m),
            };
            if let Some(solid) = &solid {
                fluid_mask = Mask::from_fn(ww, wh, |x, y| fluid_mask.get(x, y) && !solid.get(x, y));
            }
            let sources = PixelSources::new(&work.rgb, &fluid_mask);
            for t in ts {
                check_t(t, n)?;
                let f = render_pixels(
                    &work.rgb,
                    &fluid_mask,
                    &sources,
                    &fwd.get(t),
                    &bwd.get(n - t),
                    t,
                    n,
                );
                let layers = opts.layers.then(|| Layers {
                    background: to_output(work.rgb.clone()),
                    fluid: to_output(f.fluid.clone()),
                    alpha: to_output(
                        fluid_mask
                            .as_slice()
                            .iter()
                            .map(|&b| if b { 1.0 } else { 0.0 })
                            .collect(),
                    ),
                });
                on_frame(Frame {
                    index: t,
                    image: overlay(to_output(f.image)),
                    layers,
                })?;
            }
        }
        Renderer::Network(generator) => {
            let input = work.tensor(device);
            let disp = |d: MotionField| tensor_from_vec(d.into_planar(), [1, 2, wh, ww], device);
            let unit = |x: Tensor<4>| to_output(tensor_to_vec(x * 0.5 + 0.5));
            match generator {
                Generator::Slr(slr) => {
                    let state = slr.encode(input)?;
                    let edited = opts.edits.any();
                    // A texture at the working size, as the photo is resized, in [-1, 1].
                    let texture = |still: &Still| still.resized(ww, wh).tensor(device);
                    let mix =
                        |layer: Tensor<4>, new: Tensor<4>, m: f32| layer * (1.0 - m) + new * m;
                    // An image background is edited once; a video's frame t each frame.
                    let still_bg = match &opts.edits.background {
                        Some(r) if r.mix > 0.0 && r.texture.length == 1 => Some(mix(
                            state.background.clone(),
                            texture(r.texture.at(0)),
                            r.mix,
                        )),
                        _ => None,
                    };
                    let background_at = |t: usize| match (&opts.edits.background, &still_bg) {
                        (_, Some(bg)) => bg.clone(),
                        (Some(r), None) if r.mix > 0.0 => {
                            mix(state.background.clone(), texture(r.texture.at(t)), r.mix)
                        }
                        _ => state.background.clone(),
                    };
                    let fluid_texture = opts.edits.fluid.as_ref().filter(|r| r.mix > 0.0);
                    let still_fluid = fluid_texture
                        .filter(|r| r.texture.length == 1)
                        .map(|r| texture(r.texture.at(0)));
                    let plain_bg = (opts.layers && !edited).then(|| unit(state.background.clone()));
                    for t in ts {
                        check_t(t, n)?;
                        let f = slr.render(&state, disp(fwd.get(t)), disp(bwd.get(n - t)), t, n);
                        let (image, fluid, background, alpha) = if edited {
                            let bg = background_at(t);
                            let fluid = match fluid_texture {
                                Some(r) => {
                                    let new = match &still_fluid {
                                        Some(x) => x.clone(),
                                        None => texture(r.texture.at(t)),
                                    };
                                    mix(f.fluid.clone(), new, r.mix)
                                }
                                None => f.fluid.clone(),
                            };
                            let (image, alpha) = model::composite(
                                fluid.clone(),
                                f.alpha_f.clone(),
                                bg.clone(),
                                state.alpha_b.clone(),
                            );
                            (image, fluid, Some(bg), alpha)
                        } else {
                            (f.image, f.fluid, None, f.composite_alpha)
                        };
                        let layers = opts.layers.then(|| Layers {
                            background: match (&plain_bg, background) {
                                (Some(bg), _) => bg.clone(),
                                (None, Some(bg)) => unit(bg),
                                (None, None) => unit(state.background.clone()),
                            },
                            fluid: unit(fluid),
                            alpha: to_output(tensor_to_vec(alpha)),
                        });
                        on_frame(Frame {
                            index: t,
                            image: overlay(unit(image)),
                            layers,
                        })?;
                    }
                }
                Generator::SingleLayer(net) => {
                    if opts.layers {
                        return Err(Error::Options(
                            "--layers needs a two-layer model (SLR v1) or the pixel renderer; this checkpoint is the single-layer baseline".into(),
                        ));
                    }
                    let state = net.encode(input)?;
                    for t in ts {
                        check_t(t, n)?;
                        let image =
                            net.render(&state, disp(fwd.get(t)), disp(bwd.get(n - t)), t, n);
                        on_frame(Frame {
                            index: t,
                            image: overlay(unit(image)),
                            layers: None,
                        })?;
                    }
                }
            }
        }
    }
    Ok(())
}

/// Where a motion moves: speed above a tenth of its mean (empty for a still motion). The fluid
/// of the pixel renderer when no mask is given.
pub fn moving_region(motion: &MotionField) -> Mask {
    let (w, mean, speed) = (motion.width(), motion.mean_speed(None), motion.speed());
    Mask::from_fn(w, motion.height(), |x, y| speed[y * w + x] > 0.1 * mean)
}

fn check_t(t: usize, n: usize) -> Result<()> {
    if t > n {
        return Err(Error::Options(format!(
            "frame {t} asked for a loop of {n} frames"
        )));
    }
    Ok(())
}

/// Checks a network working size W before any work: a multiple of 4 (the encoders halve the
/// image twice), at least 8, at most [`sim::MAX_WORKING_SIZE`].
pub fn check_network_size(size: usize) -> Result<()> {
    if size < 8 || !size.is_multiple_of(4) {
        return Err(Error::Options(format!(
            "--size must be a multiple of 4 and at least 8 for the networks, got {size}"
        )));
    }
    sim::check_working_size(size, "--size").map_err(|e| Error::Options(e.to_string()))
}
