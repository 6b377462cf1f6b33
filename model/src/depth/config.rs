//! The architecture of a Depth Anything model, read from its `config.json` (transformers'
//! `DepthAnythingConfig` with a `Dinov2Config` backbone). Every size comes from the file;
//! fields it leaves out take transformers' defaults.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::{Error, Result};

/// The DINOv2 ViT backbone.
#[derive(Clone, Debug, PartialEq)]
pub struct Dinov2Config {
    /// Token width `C`.
    pub hidden_size: usize,
    /// Attention heads (`C` must divide by it).
    pub num_heads: usize,
    /// Transformer layers.
    pub num_layers: usize,
    /// MLP width = `mlp_ratio * C`.
    pub mlp_ratio: f64,
    /// Patch side, pixels.
    pub patch_size: usize,
    /// The pre-training image side, pixels: the stored position grid is
    /// `image_size / patch_size` on a side (when the file does not say otherwise).
    pub image_size: usize,
    /// LayerNorm epsilon.
    pub layer_norm_eps: f64,
    /// Whether q, k, v have biases.
    pub qkv_bias: bool,
    /// SwiGLU feed-forward (the Giant model) instead of the GELU MLP.
    pub use_swiglu_ffn: bool,
    /// Whether the selected hidden states go through the final LayerNorm.
    pub apply_layernorm: bool,
    /// The hidden states the neck takes: 1-based layer numbers (0 = the embeddings).
    pub out_indices: Vec<usize>,
}

/// `DepthAnythingForDepthEstimation`: backbone, DPT neck, depth head.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthAnythingConfig {
    /// The backbone.
    pub backbone: Dinov2Config,
    /// Patch side of the neck and head (pixels; the backbone's).
    pub patch_size: usize,
    /// The backbone's token width as the neck sees it.
    pub reassemble_hidden_size: usize,
    /// The neck's channels per selected hidden state.
    pub neck_hidden_sizes: Vec<usize>,
    /// Up- (> 1) or down- (< 1) sampling per selected hidden state.
    pub reassemble_factors: Vec<f64>,
    /// Channels of the fusion stage.
    pub fusion_hidden_size: usize,
    /// Channels of the head's second convolution.
    pub head_hidden_size: usize,
    /// Which fused map the head reads (Python index; -1 = the finest).
    pub head_in_index: i64,
    /// `relative` (ReLU output: relative inverse depth) or `metric` (sigmoid x `max_depth`).
    pub metric: bool,
    /// The metric head's range, metres.
    pub max_depth: f64,
}

impl DepthAnythingConfig {
    /// The released Depth-Anything-V2-Small architecture (24.8 M parameters), as its
    /// `config.json` gives it: for benchmarks with fresh weights; a model folder's own
    /// `config.json` is what [`super::DepthAnything::open`] reads.
    pub fn small_v2() -> Self {
        Self {
            backbone: Dinov2Config {
                hidden_size: 384,
                num_heads: 6,
                num_layers: 12,
                mlp_ratio: 4.0,
                patch_size: 14,
                image_size: 518,
                layer_norm_eps: 1e-6,
                qkv_bias: true,
                use_swiglu_ffn: false,
                apply_layernorm: true,
                out_indices: vec![3, 6, 9, 12],
            },
            patch_size: 14,
            reassemble_hidden_size: 384,
            neck_hidden_sizes: vec![48, 96, 192, 384],
            reassemble_factors: vec![4.0, 2.0, 1.0, 0.5],
            fusion_hidden_size: 64,
            head_hidden_size: 32,
            head_in_index: -1,
            metric: false,
            max_depth: 1.0,
        }
    }

    /// Reads `config.json`.
    pub fn open(path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::Config {
            path: path.to_path_buf(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let value: Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
        Self::from_json(&value, path)
    }

    /// The architecture a parsed `config.json` describes (`path` names it in errors).
    pub fn from_json(v: &Value, path: &Path) -> Result<Self> {
        let r = Reader {
            path: path.to_path_buf(),
        };
        let model_type = v.get("model_type").and_then(Value::as_str).unwrap_or("");
        if model_type != "depth_anything" {
            return Err(r.bad(format!(
                "model_type is '{model_type}', not 'depth_anything' (a Depth Anything config.json is needed)"
            )));
        }
        let b = v
            .get("backbone_config")
            .ok_or_else(|| r.bad("no backbone_config".into()))?;
        let backbone_type = b.get("model_type").and_then(Value::as_str).unwrap_or("");
        if backbone_type != "dinov2" {
            return Err(r.bad(format!(
                "backbone_config.model_type is '{backbone_type}'; only the DINOv2 backbone (Depth Anything V1/V2) is supported"
            )));
        }
        let act = b
            .get("hidden_act")
            .and_then(Value::as_str)
            .unwrap_or("gelu");
        if act != "gelu" {
            return Err(r.bad(format!(
                "backbone hidden_act '{act}' is not supported (gelu)"
            )));
        }
        let num_layers = r.usize_or(b, "num_hidden_layers", 12)?;
        let out_indices = match b.get("out_indices").and_then(Value::as_array) {
            Some(list) => list
                .iter()
                .map(|i| {
                    i.as_i64()
                        .map(|i| if i < 0 { num_layers as i64 + 1 + i } else { i })
                        .filter(|i| (0..=num_layers as i64).contains(i))
                        .map(|i| i as usize)
                        .ok_or_else(|| {
                            r.bad(format!("backbone out_indices entry {i} is not a layer"))
                        })
                })
                .collect::<Result<Vec<_>>>()?,
            None => match b.get("out_features").and_then(Value::as_array) {
                Some(list) => list
                    .iter()
                    .map(|s| {
                        s.as_str()
                            .and_then(|s| s.strip_prefix("stage"))
                            .and_then(|n| n.parse::<usize>().ok())
                            .filter(|n| *n <= num_layers)
                            .ok_or_else(|| {
                                r.bad(format!("backbone out_features entry {s} is not a stage"))
                            })
                    })
                    .collect::<Result<Vec<_>>>()?,
                None => vec![num_layers],
            },
        };
        let backbone = Dinov2Config {
            hidden_size: r.usize_or(b, "hidden_size", 768)?,
            num_heads: r.usize_or(b, "num_attention_heads", 12)?,
            num_layers,
            mlp_ratio: r.f64_or(b, "mlp_ratio", 4.0)?,
            patch_size: r.usize_or(b, "patch_size", 14)?,
            image_size: r.usize_or(b, "image_size", 518)?,
            layer_norm_eps: r.f64_or(b, "layer_norm_eps", 1e-6)?,
            qkv_bias: r.bool_or(b, "qkv_bias", true)?,
            use_swiglu_ffn: r.bool_or(b, "use_swiglu_ffn", false)?,
            apply_layernorm: r.bool_or(b, "apply_layernorm", true)?,
            out_indices,
        };
        if backbone.hidden_size == 0
            || backbone.num_heads == 0
            || !backbone.hidden_size.is_multiple_of(backbone.num_heads)
        {
            return Err(r.bad(format!(
                "backbone hidden_size {} does not divide into {} heads",
                backbone.hidden_size, backbone.num_heads
            )));
        }
        let neck_hidden_sizes = r.usize_list_or(v, "neck_hidden_sizes", &[48, 96, 192, 384])?;
        let reassemble_factors = r.f64_list_or(v, "reassemble_factors", &[4.0, 2.0, 1.0, 0.5])?;
        if neck_hidden_sizes.len() != backbone.out_indices.len()
            || reassemble_factors.len() != neck_hidden_sizes.len()
            || neck_hidden_sizes.len() < 2
        {
            return Err(r.bad(format!(
                "neck_hidden_sizes ({}), reassemble_factors ({}) and the backbone's out_indices ({}) must have the same length, at least 2",
                neck_hidden_sizes.len(),
                reassemble_factors.len(),
                backbone.out_indices.len()
            )));
        }
        for &f in &reassemble_factors {
            let ok = if f >= 1.0 {
                f.fract() == 0.0
            } else {
                f > 0.0 && (1.0 / f).fract() == 0.0
            };
            if !ok {
                return Err(r.bad(format!(
                    "reassemble factor {f} is neither an integer nor 1 / an integer"
                )));
            }
        }
        let estimation = v
            .get("depth_estimation_type")
            .and_then(Value::as_str)
            .unwrap_or("relative");
        let metric = match estimation {
            "relative" => false,
            "metric" => true,
            other => {
                return Err(r.bad(format!(
                    "depth_estimation_type '{other}' is neither 'relative' nor 'metric'"
                )));
            }
        };
        let c = Self {
            patch_size: r.usize_or(v, "patch_size", backbone.patch_size)?,
            reassemble_hidden_size: r.usize_or(
                v,
                "reassemble_hidden_size",
                backbone.hidden_size,
            )?,
            neck_hidden_sizes,
            reassemble_factors,
            fusion_hidden_size: r.usize_or(v, "fusion_hidden_size", 64)?,
            head_hidden_size: r.usize_or(v, "head_hidden_size", 32)?,
            head_in_index: v.get("head_in_index").and_then(Value::as_i64).unwrap_or(-1),
            metric,
            max_depth: r.f64_or(v, "max_depth", 1.0)?,
            backbone,
        };
        if c.reassemble_hidden_size != c.backbone.hidden_size {
            return Err(r.bad(format!(
                "reassemble_hidden_size {} differs from the backbone's hidden_size {}",
                c.reassemble_hidden_size, c.backbone.hidden_size
            )));
        }
        if c.patch_size == 0
            || c.backbone.patch_size == 0
            || c.backbone.image_size < c.backbone.patch_size
            || c.fusion_hidden_size < 2
            || c.head_hidden_size == 0
            || c.mlp_hidden() == 0
        {
            return Err(r.bad(format!(
                "sizes out of range: patch_size {}, image_size {}, fusion_hidden_size {}, head_hidden_size {}, MLP width {}",
                c.patch_size,
                c.backbone.image_size,
                c.fusion_hidden_size,
                c.head_hidden_size,
                c.mlp_hidden()
            )));
        }
        let n = c.neck_hidden_sizes.len() as i64;
        if !(-n..n).contains(&c.head_in_index) {
            return Err(r.bad(format!("head_in_index {} is out of range", c.head_in_index)));
        }
        Ok(c)
    }

    /// The MLP's hidden width (SwiGLU rounds it as DINOv2 does).
    pub fn mlp_hidden(&self) -> usize {
        let h = (self.backbone.hidden_size as f64 * self.backbone.mlp_ratio) as usize;
        if self.backbone.use_swiglu_ffn {
            (h * 2 / 3).div_ceil(8) * 8
        } else {
            h
        }
    }
}

struct Reader {
    path: PathBuf,
}

impl Reader {
    fn bad(&self, reason: String) -> Error {
        Error::Config {
            path: self.path.clone(),
            reason,
        }
    }

    fn usize_or(&self, v: &Value, key: &str, default: usize) -> Result<usize> {
        match v.get(key) {
            None | Some(Value::Null) => Ok(default),
            Some(x) => x
                .as_u64()
                .map(|x| x as usize)
                .ok_or_else(|| self.bad(format!("{key} is not a non-negative integer: {x}"))),
        }
    }

    fn f64_or(&self, v: &Value, key: &str, default: f64) -> Result<f64> {
        match v.get(key) {
            None | Some(Value::Null) => Ok(default),
            Some(x) => x
                .as_f64()
                .ok_or_else(|| self.bad(format!("{key} is not a number: {x}"))),
        }
    }

    fn bool_or(&self, v: &Value, key: &str, default: bool) -> Result<bool> {
        match v.get(key) {
            None | Some(Value::Null) => Ok(default),
            Some(x) => x
                .as_bool()
                .ok_or_else(|| self.bad(format!("{key} is not true or false: {x}"))),
        }
    }

    fn usize_list_or(&self, v: &Value, key: &str, default: &[usize]) -> Result<Vec<usize>> {
        match v.get(key) {
            None | Some(Value::Null) => Ok(default.to_vec()),
            Some(Value::Array(a)) => a
                .iter()
                .map(|x| {
                    x.as_u64()
                        .filter(|x| *x > 0)
                        .map(|x| x as usize)
                        .ok_or_else(|| self.bad(format!("{key} holds {x}, not a positive integer")))
                })
                .collect(),
            Some(x) => Err(self.bad(format!("{key} is not a list: {x}"))),
        }
    }

    fn f64_list_or(&self, v: &Value, key: &str, default: &[f64]) -> Result<Vec<f64>> {
        match v.get(key) {
            None | Some(Value::Null) => Ok(default.to_vec()),
            Some(Value::Array(a)) => a
                .iter()
                .map(|x| {
                    x.as_f64()
                        .ok_or_else(|| self.bad(format!("{key} holds {x}, not a number")))
                })
                .collect(),
            Some(x) => Err(self.bad(format!("{key} is not a list: {x}"))),
        }
    }
}
