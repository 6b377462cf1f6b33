//! The one sequence from a photo's motion inputs to the animation to render, shared by the CLI
//! (`slr motion`, `slr animate`, `slr demo`) and the editor (preview and export):
//!
//! inputs (photo, fluid mask, hints or flow, obstacles, depth, inserted objects)
//! -> motion ([`sim::build_motion`]: densify, simulate)
//! -> motion translator ([`Translation`], optional)
//! -> renderer ([`AnimationJob`], rendered by [`AnimationJob::render`] or
//! [`write_animation`](crate::write_animation)).

use burn::prelude::*;
use model::MotionTranslator;
use sim::{Mask, MotionField, MotionInputs, MotionOutput, MotionRequest};

use crate::{AnimateOptions, AnimationJob, Renderer, Result, Still, refine_motion};

/// The motion translator applied to a motion (the official hint pipeline, see
/// [`refine_motion`]).
#[derive(Clone, Debug)]
pub struct Translation {
    /// The network.
    pub net: MotionTranslator,
    /// Its working size `W` (a multiple of 256).
    pub size: usize,
    /// Keep the photo's pixel units for the hint (the official test script) instead of
    /// scaling it to `W` (the official training).
    pub official_hint_scale: bool,
}

impl Translation {
    /// The refined motion of `motion` (pixels per frame at the photo's size) on the photo and
    /// its fluid, at `size x size` in pixels per frame at that size.
    pub fn refine(
        &self,
        still: &Still,
        fluid: &Mask,
        motion: &MotionField,
        device: &Device,
    ) -> Result<MotionField> {
        refine_motion(
            &self.net,
            still,
            fluid,
            motion,
            self.size,
            self.official_hint_scale,
            device,
        )
    }
}

/// The motion of a photo's inputs.
#[derive(Clone, Debug)]
pub struct Motion {
    /// What the simulation (or the densified hints, or the flow) gives, at the request's
    /// working size, with the fluid region it was computed on.
    pub output: MotionOutput,
    /// The motion translator's refinement of it, at the translator's `W x W`.
    pub refined: Option<MotionField>,
}

impl Motion {
    /// The motion to animate: the refined one when the translator ran, else the output's.
    pub fn animated(&self) -> &MotionField {
        self.refined.as_ref().unwrap_or(&self.output.motion)
    }

    /// The fluid (mask minus blocking obstacles), at the output's size.
    pub fn fluid(&self) -> &Mask {
        self.output.region.fluid()
    }
}

/// Runs the motion part: [`sim::build_motion`] (`on_step(k)` after each simulation step), then
/// the translator when one is given. The translator needs the output at the photo's size
/// (`request.size` = `None`). `still` is the photo as the networks see it, at the inputs' size
/// (`Still::from_image(&inputs.image)`, or the exact floats of a `.npy` still).
pub fn motion(
    still: &Still,
    inputs: &MotionInputs,
    request: &MotionRequest,
    translator: Option<&Translation>,
    device: &Device,
    on_step: &mut dyn FnMut(usize),
) -> Result<Motion> {
    if (still.width, still.height) != (inputs.width(), inputs.height()) {
        return Err(crate::Error::Options(format!(
            "the still is {}x{} but the motion inputs are {}x{}",
            still.width,
            still.height,
            inputs.width(),
            inputs.height()
        )));
    }
    if translator.is_some() && request.size.is_some() {
        return Err(crate::Error::Options(
            "the motion translator refines the motion at the photo's size: leave the simulation's working size unset".into(),
        ));
    }
    let output = sim::build_motion(inputs, request, on_step)?;
    let refined = translator
        .map(|t| t.refine(still, output.region.fluid(), &output.motion, device))
        .transpose()?;
    Ok(Motion { output, refined })
}

/// The whole sequence: the motion of `inputs` (see [`motion`]) and the animation of `still`
/// (at the photo's size; the motion at any size is resized as [`animate`](crate::animate) says)
/// with it, ready to render. The objects inserted into `inputs` (solid for the motion) are the
/// ones composited over every frame: `opts.inserts` is set from them.
#[allow(clippy::too_many_arguments)]
pub fn animation(
    still: Still,
    inputs: &MotionInputs,
    request: &MotionRequest,
    translator: Option<&Translation>,
    renderer: Renderer,
    opts: AnimateOptions,
    device: &Device,
    on_step: &mut dyn FnMut(usize),
) -> Result<(Motion, AnimationJob)> {
    let m = motion(&still, inputs, request, translator, device, on_step)?;
    let job = AnimationJob {
        still,
        motion: m.animated().clone(),
        mask: Some(m.fluid().clone()),
        renderer,
        opts: AnimateOptions {
            inserts: inputs.objects.clone(),
            ..opts
        },
    };
    Ok((m, job))
}
