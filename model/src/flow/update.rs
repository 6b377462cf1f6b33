//! RAFT's update block (motion encoder, separable ConvGRU, flow head), the mask predictor and
//! the convex upsampling, as torchvision's `raft_large` builds them.

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::activation::{relu, softmax};

use crate::cpu::{sigmoid_of_sum, tanh_of_sum};

use crate::layers::{Conv, ConvSpec};
use crate::{Checkpoint, Result};

/// `MotionEncoder`: correlation and flow features, concatenated with the flow.
#[derive(Module, Debug)]
struct MotionEncoder {
    convcorr1: Conv,
    convcorr2: Conv,
    convflow1: Conv,
    convflow2: Conv,
    conv: Conv,
}

/// A `ConvGRU` with one kernel shape. Its input `x` is `[context, motion]`, and the context is
/// the same at every update: each convolution is split by input channels into its part over the
/// hidden state and the motion features, run at every update, and its part over the context,
/// run once per pair of frames ([`UpdateBlock::context`]). Their sum is torchvision's
/// convolution of the concatenation in another summation order (equal to rounding), and an
/// update's convolutions read 256 of the 384 input channels.
#[derive(Module, Debug)]
struct ConvGru {
    /// `convz` and `convr` as one convolution (their weights stacked, `z` first) over
    /// `[h, motion]`, without bias: both read the same input, and one product of twice the
    /// width runs faster than two.
    convzr: Conv,
    /// The same over the context, with both biases.
    convzr_context: Conv,
    /// `convq` over `[r h, motion]`, without bias.
    convq: Conv,
    /// `convq` over the context, with its bias.
    convq_context: Conv,
}

/// One ConvGRU's context terms: its convolutions' parts over the context, biases included.
#[derive(Clone, Debug)]
struct GruContext {
    /// `[B, 2 hidden, h, w]` (`z` then `r`).
    zr: Tensor<4>,
    /// `[B, hidden, h, w]`.
    q: Tensor<4>,
}

/// The context's contribution to both ConvGRUs' convolutions, the same at every update of a
/// pair of frames ([`UpdateBlock::context`]).
#[derive(Clone, Debug)]
pub struct UpdateContext {
    gru1: GruContext,
    gru2: GruContext,
}

impl ConvGru {
    /// Loads `prefix.convz`, `.convr` and `.convq` over `[hidden, context, motion]` input
    /// channels and splits them (see the type's doc).
    fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        [hidden, context, motion]: [usize; 3],
        kernel: [usize; 2],
        device: &Device,
    ) -> Result<Self> {
        let spec = ConvSpec::same(hidden + context + motion, hidden, 1)
            .kernel(kernel)
            .padding([kernel[0] / 2, kernel[1] / 2]);
        let conv = |name: &str| Conv::load(ckpt, &format!("{prefix}.{name}"), spec, device);
        let (z, r, q) = (conv("convz")?, conv("convr")?, conv("convq")?);
        // [C_out, hidden + context + motion, kh, kw] -> over [hidden, motion], over context.
        let split = |w: Tensor<4>| {
            let own = Tensor::cat(
                vec![
                    w.clone().narrow(1, 0, hidden),
                    w.clone().narrow(1, hidden + context, motion),
                ],
                1,
            );
            (own, w.narrow(1, hidden, context))
        };
        let layer = |weight: Tensor<4>, bias: Option<Tensor<1>>| Conv {
            weight: Param::from_tensor(weight),
            bias: bias.map(Param::from_tensor),
            stride: spec.stride,
            padding: spec.padding,
        };
        let bias = match (&z.bias, &r.bias) {
            (Some(bz), Some(br)) => Some(Tensor::cat(vec![bz.val(), br.val()], 0)),
            _ => None,
        };
        let (zr_own, zr_context) = split(Tensor::cat(vec![z.weight.val(), r.weight.val()], 0));
        let (q_own, q_context) = split(q.weight.val());
        Ok(Self {
            convzr: layer(zr_own, None),
            convzr_context: layer(zr_context, bias),
            convq: layer(q_own, None),
            convq_context: layer(q_context, q.bias.map(|b| b.val())),
        })
    }

    /// # Shapes
    /// `[B, context, h, w] -> GruContext`
    fn context(&self, context: Tensor<4>) -> GruContext {
        GruContext {
            zr: self.convzr_context.forward(context.clone()),
            q: self.convq_context.forward(context),
        }
    }

    /// # Shapes
    /// `h [B, hidden, h, w]`, `motion [B, motion, h, w] -> [B, hidden, h, w]`
    fn forward(&self, h: Tensor<4>, motion: Tensor<4>, context: &GruContext) -> Tensor<4> {
        let hidden = h.dims()[1];
        let hm = Tensor::cat(vec![h.clone(), motion.clone()], 1);
        let zr = sigmoid_of_sum(self.convzr.forward(hm), context.zr.clone());
        let (z, r) = (
            zr.clone().narrow(1, 0, hidden),
            zr.narrow(1, hidden, hidden),
        );
        let rh = Tensor::cat(vec![r * h.clone(), motion], 1);
        let q = tanh_of_sum(self.convq.forward(rh), context.q.clone());
        h.clone() + z * (q - h)
    }
}

/// The update block and the mask predictor of `raft_large`.
#[derive(Module, Debug)]
pub struct UpdateBlock {
    motion: MotionEncoder,
    gru1: ConvGru,
    gru2: ConvGru,
    head1: Conv,
    head2: Conv,
    mask1: Conv,
    mask2: Conv,
}

/// The hidden state's channels (`recurrent_block_hidden_state_size`).
pub const HIDDEN: usize = 128;

/// The motion encoder's output channels (its features and the flow).
const MOTION: usize = 128;

impl UpdateBlock {
    /// Loads `update_block.` and `mask_predictor.` for correlation features of
    /// `corr_channels` and a context of `context` channels.
    pub fn load(
        ckpt: &Checkpoint,
        corr_channels: usize,
        context: usize,
        device: &Device,
    ) -> Result<Self> {
        let m = "update_block.motion_encoder";
        let conv = |name: &str, spec: ConvSpec| Conv::load(ckpt, name, spec, device);
        let motion = MotionEncoder {
            convcorr1: conv(
                &format!("{m}.convcorr1.0"),
                ConvSpec::same(corr_channels, 256, 1),
            )?,
            convcorr2: conv(&format!("{m}.convcorr2.0"), ConvSpec::same(256, 192, 3))?,
            convflow1: conv(&format!("{m}.convflow1.0"), ConvSpec::same(2, 128, 7))?,
            convflow2: conv(&format!("{m}.convflow2.0"), ConvSpec::same(128, 64, 3))?,
            conv: conv(
                &format!("{m}.conv.0"),
                ConvSpec::same(192 + 64, MOTION - 2, 3),
            )?,
        };
        let g = "update_block.recurrent_block";
        let channels = [HIDDEN, context, MOTION];
        Ok(Self {
            motion,
            gru1: ConvGru::load(ckpt, &format!("{g}.convgru1"), channels, [1, 5], device)?,
            gru2: ConvGru::load(ckpt, &format!("{g}.convgru2"), channels, [5, 1], device)?,
            head1: conv(
                "update_block.flow_head.conv1",
                ConvSpec::same(HIDDEN, 256, 3),
            )?,
            head2: conv("update_block.flow_head.conv2", ConvSpec::same(256, 2, 3))?,
            mask1: conv("mask_predictor.convrelu.0", ConvSpec::same(HIDDEN, 256, 3))?,
            mask2: conv("mask_predictor.conv", ConvSpec::same(256, 8 * 8 * 9, 1))?,
        })
    }

    /// The context's part of both ConvGRUs' convolutions, the same at every update of a pair
    /// of frames: computed once and given to each [`Self::forward`].
    ///
    /// # Shapes
    /// `context [B, C, h, w]`
    pub fn context(&self, context: Tensor<4>) -> UpdateContext {
        UpdateContext {
            gru1: self.gru1.context(context.clone()),
            gru2: self.gru2.context(context),
        }
    }

    /// One update: the new hidden state and the flow's increment, the context given as
    /// [`Self::context`] of it.
    ///
    /// # Shapes
    /// `hidden [B, 128, h, w]`, `corr [B, K, h, w]`, `flow [B, 2, h, w]`
    /// `-> ([B, 128, h, w], [B, 2, h, w])`
    pub fn forward(
        &self,
        hidden: Tensor<4>,
        context: &UpdateContext,
        corr: Tensor<4>,
        flow: Tensor<4>,
    ) -> (Tensor<4>, Tensor<4>) {
        let m = &self.motion;
        let c = m.convcorr2.forward_relu(m.convcorr1.forward_relu(corr));
        let f = m
            .convflow2
            .forward_relu(m.convflow1.forward_relu(flow.clone()));
        let cf = m.conv.forward_relu(Tensor::cat(vec![c, f], 1));
        let motion = Tensor::cat(vec![cf, flow], 1);
        let hidden = self.gru1.forward(hidden, motion.clone(), &context.gru1);
        let hidden = self.gru2.forward(hidden, motion, &context.gru2);
        let delta = self.head2.forward(relu(self.head1.forward(hidden.clone())));
        (hidden, delta)
    }

    /// The convex upsampling weights (`0.25 x` the predictor's output, as torchvision).
    ///
    /// # Shapes
    /// `[B, 128, h, w] -> [B, 576, h, w]`
    pub fn mask(&self, hidden: Tensor<4>) -> Tensor<4> {
        self.mask2.forward(self.mask1.forward_relu(hidden)) * 0.25
    }
}

/// The learned convex upsampling by 8: each fine pixel is a softmax-weighted mean of the
/// coarse flow's 3x3 neighbourhood (zeros beyond the border), times 8.
///
/// # Shapes
/// `flow [B, 2, h, w]`, `mask [B, 576, h, w] -> [B, 2, 8h, 8w]`
pub fn upsample_convex(flow: Tensor<4>, mask: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = flow.dims();
    let f = 8;
    let mask = softmax(mask.reshape([b, 1, 9, f, f, h, w]), 2);
    let padded = Tensor::zeros([b, c, h + 2, w + 2], &flow.device())
        .slice_assign([0..b, 0..c, 1..h + 1, 1..w + 1], flow * f as f64);
    let taps: Vec<Tensor<4>> = (0..9)
        .map(|k| {
            padded
                .clone()
                .slice([0..b, 0..c, k / 3..k / 3 + h, k % 3..k % 3 + w])
        })
        .collect();
    let taps = Tensor::stack::<5>(taps, 2).reshape([b, c, 9, 1, 1, h, w]);
    let up = (mask * taps).sum_dim(2).reshape([b, c, f, f, h, w]);
    up.permute([0, 1, 4, 2, 5, 3]).reshape([b, c, h * f, w * f])
}
