//! The DINOv2 ViT backbone as transformers' `Dinov2Backbone` runs it in eval mode: patch
//! embedding, CLS token, position embeddings resized to the input's patch grid, pre-norm
//! transformer layers with layer scale, and the selected hidden states through the final
//! LayerNorm.
//!
//! Keys are read under either naming transformers has used: 5.x (`attention.q_proj`, ...,
//! `attention.o_proj`, SwiGLU `gate_proj`/`up_proj`/`down_proj`) or 4.x, the names in the
//! released `model.safetensors` files (`attention.attention.query`, ..., `attention.output.dense`,
//! SwiGLU `weights_in`/`weights_out`).

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::activation::silu;

use super::config::Dinov2Config;
use crate::layers::{Conv, ConvSpec, Interpolation, LayerNorm, Linear, interpolate};
use crate::{Checkpoint, Error, Result, tensor_from_vec};

/// Patch embedding, CLS token and position embeddings.
#[derive(Module, Debug)]
pub struct Embeddings {
    /// `Conv2d(3, C, patch, stride patch)`.
    pub projection: Conv,
    /// `[1, 1, C]`.
    pub cls_token: Param<Tensor<3>>,
    /// `[1, 1 + G * G, C]` for the stored `G x G` grid.
    pub position_embeddings: Param<Tensor<3>>,
}

impl Embeddings {
    fn load(ckpt: &Checkpoint, c: &Dinov2Config, device: &Device) -> Result<Self> {
        let p = "backbone.embeddings";
        let key = format!("{p}.position_embeddings");
        // The stored grid: the file's own, else `image_size / patch` on a side.
        let side = c.image_size / c.patch_size;
        let n = match ckpt.tensors().get(&key) {
            Some(t) if t.shape.len() == 3 => t.shape[1],
            _ => 1 + side * side,
        };
        let g = ((n.saturating_sub(1)) as f64).sqrt().round() as usize;
        if g * g + 1 != n {
            return Err(Error::Checkpoint {
                path: ckpt.path().into(),
                reason: format!("'{key}' holds {n} positions, not 1 + a square grid"),
            });
        }
        ckpt.mark_used(&format!("{p}.mask_token"));
        let patch = c.patch_size;
        Ok(Self {
            projection: Conv::load(
                ckpt,
                &format!("{p}.patch_embeddings.projection"),
                ConvSpec::same(3, c.hidden_size, patch)
                    .stride(patch)
                    .padding([0, 0]),
                device,
            )?,
            cls_token: ckpt.param(&format!("{p}.cls_token"), [1, 1, c.hidden_size], device)?,
            position_embeddings: ckpt.param(&key, [1, n, c.hidden_size], device)?,
        })
    }

    /// # Shapes
    /// `[B, 3, H, W] -> [B, 1 + (H / p) (W / p), C]`
    fn forward(&self, pixels: Tensor<4>) -> Tensor<3> {
        let x = self.projection.forward(pixels);
        let [b, c, h, w] = x.dims();
        let tokens = x.reshape([b, c, h * w]).swap_dims(1, 2);
        let cls = self.cls_token.val().expand([b, 1, c]);
        let x = Tensor::cat(vec![cls, tokens], 1);
        x + self.positions(h, w)
    }

    /// The position embeddings for an `h x w` patch grid: the stored grid resized bicubically
    /// (`align_corners = False`, no antialias), the CLS embedding in front.
    ///
    /// # Shapes
    /// `-> [1, 1 + h w, C]`
    pub fn positions(&self, h: usize, w: usize) -> Tensor<3> {
        let pos = self.position_embeddings.val();
        let [_, n, c] = pos.dims();
        let g = ((n - 1) as f64).sqrt().round() as usize;
        let cls = pos.clone().narrow(1, 0, 1);
        let grid = pos
            .narrow(1, 1, n - 1)
            .reshape([1, g, g, c])
            .permute([0, 3, 1, 2]);
        let grid = interpolate(grid, [h, w], Interpolation::Bicubic);
        let grid = grid.permute([0, 2, 3, 1]).reshape([1, h * w, c]);
        Tensor::cat(vec![cls, grid], 1)
    }
}

/// The feed-forward block: the GELU MLP `fc2(gelu(fc1(x)))` or, with `up`, SwiGLU
/// `down(silu(gate(x)) * up(x))`.
#[derive(Module, Debug)]
pub struct FeedForward {
    /// `fc1` or `gate`: `C -> hidden`.
    first: Linear,
    /// SwiGLU's `up`: `C -> hidden`.
    up: Option<Linear>,
    /// `fc2` or `down`: `hidden -> C`.
    out: Linear,
}

impl FeedForward {
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let h = match &self.up {
            None => crate::cpu::gelu(self.first.forward(x)),
            Some(up) => silu(self.first.forward(x.clone())) * up.forward(x),
        };
        self.out.forward(h)
    }
}

/// One pre-norm transformer layer.
#[derive(Module, Debug)]
pub struct Layer {
    norm1: LayerNorm,
    /// The query, key and value projections side by side, `C -> 3 C` ([`Linear::stacked`]).
    qkv: Linear,
    o: Linear,
    scale1: Param<Tensor<1>>,
    norm2: LayerNorm,
    ffn: FeedForward,
    scale2: Param<Tensor<1>>,
    #[module(skip)]
    heads: usize,
}

impl Layer {
    fn load(
        ckpt: &Checkpoint,
        c: &Dinov2Config,
        mlp_hidden: usize,
        i: usize,
        device: &Device,
    ) -> Result<Self> {
        let p = format!("backbone.encoder.layer.{i}");
        let ch = c.hidden_size;
        let v5 = ckpt.contains(&format!("{p}.attention.q_proj.weight"));
        let (q, k, v, o) = if v5 {
            (
                "attention.q_proj",
                "attention.k_proj",
                "attention.v_proj",
                "attention.o_proj",
            )
        } else {
            (
                "attention.attention.query",
                "attention.attention.key",
                "attention.attention.value",
                "attention.output.dense",
            )
        };
        let lin = |name: &str, io: [usize; 2], bias: bool| {
            Linear::load(ckpt, &format!("{p}.{name}"), io, bias, device)
        };
        let ffn = if !c.use_swiglu_ffn {
            FeedForward {
                first: lin("mlp.fc1", [ch, mlp_hidden], true)?,
                up: None,
                out: lin("mlp.fc2", [mlp_hidden, ch], true)?,
            }
        } else if ckpt.contains(&format!("{p}.mlp.gate_proj.weight")) {
            FeedForward {
                first: lin("mlp.gate_proj", [ch, mlp_hidden], true)?,
                up: Some(lin("mlp.up_proj", [ch, mlp_hidden], true)?),
                out: lin("mlp.down_proj", [mlp_hidden, ch], true)?,
            }
        } else {
            // 4.x: `weights_in` stacks the gate (first half) over the up projection.
            let w = ckpt.get(&format!("{p}.mlp.weights_in.weight"), &[2 * mlp_hidden, ch])?;
            let b = ckpt.get(&format!("{p}.mlp.weights_in.bias"), &[2 * mlp_hidden])?;
            let half = |t: &[f32], part: usize, n: usize| t[part * n..(part + 1) * n].to_vec();
            let make = |part: usize| {
                Linear::new(
                    tensor_from_vec(
                        half(&w.data, part, mlp_hidden * ch),
                        [mlp_hidden, ch],
                        device,
                    ),
                    Some(Param::from_tensor(tensor_from_vec(
                        half(&b.data, part, mlp_hidden),
                        [mlp_hidden],
                        device,
                    ))),
                )
            };
            FeedForward {
                first: make(0),
                up: Some(make(1)),
                out: lin("mlp.weights_out", [mlp_hidden, ch], true)?,
            }
        };
        let eps = c.layer_norm_eps;
        Ok(Self {
            norm1: LayerNorm::load(ckpt, &format!("{p}.norm1"), ch, eps, device)?,
            qkv: Linear::stacked(vec![
                lin(q, [ch, ch], c.qkv_bias)?,
                lin(k, [ch, ch], c.qkv_bias)?,
                lin(v, [ch, ch], c.qkv_bias)?,
            ]),
            o: lin(o, [ch, ch], true)?,
            scale1: ckpt.param(&format!("{p}.layer_scale1.lambda1"), [ch], device)?,
            norm2: LayerNorm::load(ckpt, &format!("{p}.norm2"), ch, eps, device)?,
            ffn,
            scale2: ckpt.param(&format!("{p}.layer_scale2.lambda1"), [ch], device)?,
            heads: c.num_heads,
        })
    }

    /// # Shapes
    /// `[B, N, C] -> [B, N, C]`
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let d = x.dims()[2] / self.heads;
        let h = self.norm1.forward(x.clone());
        // One product for the three projections, the heads read from it in place.
        let qkv = self.qkv.forward(h);
        let ctx = crate::cpu::attention_tokens(qkv, self.heads, 1.0 / (d as f64).sqrt());
        let x = crate::cpu::add_scaled(x, self.o.forward(ctx), self.scale1.val());
        let f = self.ffn.forward(self.norm2.forward(x.clone()));
        crate::cpu::add_scaled(x, f, self.scale2.val())
    }
}

/// `Dinov2Backbone`.
#[derive(Module, Debug)]
pub struct Dinov2 {
    /// Patches, CLS, positions.
    pub embeddings: Embeddings,
    layers: Vec<Layer>,
    layernorm: Option<LayerNorm>,
    #[module(skip)]
    out_indices: Vec<usize>,
}

impl Dinov2 {
    /// Loads the backbone under `backbone.` for `c`; `mlp_hidden` is the MLP's width.
    pub fn load(
        ckpt: &Checkpoint,
        c: &Dinov2Config,
        mlp_hidden: usize,
        device: &Device,
    ) -> Result<Self> {
        let deepest = c.out_indices.iter().copied().max().unwrap_or(0);
        let layers = (0..deepest)
            .map(|i| Layer::load(ckpt, c, mlp_hidden, i, device))
            .collect::<Result<Vec<_>>>()?;
        // Layers after the deepest selected one do not change the output.
        for i in deepest..c.num_layers {
            ckpt.mark_used(&format!("backbone.encoder.layer.{i}."));
        }
        let layernorm = if c.apply_layernorm {
            Some(LayerNorm::load(
                ckpt,
                "backbone.layernorm",
                c.hidden_size,
                c.layer_norm_eps,
                device,
            )?)
        } else {
            None
        };
        Ok(Self {
            embeddings: Embeddings::load(ckpt, c, device)?,
            layers,
            layernorm,
            out_indices: c.out_indices.clone(),
        })
    }

    /// The selected hidden states (CLS token first), after the final LayerNorm.
    ///
    /// # Shapes
    /// `[B, 3, H, W] -> [[B, 1 + (H / p) (W / p), C]; out_indices.len()]`
    pub fn forward(&self, pixels: Tensor<4>) -> Vec<Tensor<3>> {
        let mut states = vec![self.embeddings.forward(pixels)];
        for layer in &self.layers {
            let next = layer.forward(states.last().expect("one state").clone());
            states.push(next);
        }
        self.out_indices
            .iter()
            .map(|&i| {
                let s = states[i].clone();
                match &self.layernorm {
                    Some(norm) => norm.forward(s),
                    None => s,
                }
            })
            .collect()
    }
}
