//! Where every network's weights sit in the checkpoints it reads: one key table per
//! architecture, every rename from a field of ours to a key of the official state dict in one
//! place. A network's key is its prefix, then its blocks' names, then the layers' names, joined
//! by `.` ([`join`]); a loader asks for each key once ([`crate::Checkpoint::get`]), so a missing
//! key is an error naming it and the keys nobody asked for are reported as unused.
//!
//! The official names come from SLR-SFS's `BaseModel` attributes (`models/`), its blocks
//! (`architectures.py`, `networks.py`, `discriminators.py`) and PyTorch's module paths
//! (`nn.Sequential` indices, `spectral_norm`'s `weight_orig`/`weight_u`/`weight_v`).

/// `a.b.c` from `[a, b, c]`, skipping empty parts.
pub fn join(parts: &[&str]) -> String {
    parts
        .iter()
        .filter(|p| !p.is_empty())
        .copied()
        .collect::<Vec<_>>()
        .join(".")
}

/// The SLR v1 generator ([`crate::Slr`]) and the single-layer baseline: five stacks of eight
/// blocks, block `i` at `<prefix>.{i}`.
pub mod slr {
    /// The fluid encoder with Z ([`crate::FluidEncoder`]; official `encoder`, a `ResNetEncoder`
    /// whose blocks are `gblocks`).
    pub const ENCODER: &str = "encoder.gblocks";
    /// The background network ([`crate::BackgroundNet`]; official `net_bg`, a `ResNetDecoder`,
    /// blocks `eblocks`).
    pub const BACKGROUND: &str = "net_bg.eblocks";
    /// The alpha encoder ([`crate::AlphaEncoder`]; official `net_alpha_encoder`, a
    /// `ResNetEncoder`).
    pub const ALPHA_ENCODER: &str = "net_alpha_encoder.gblocks";
    /// The fluid decoder ([`crate::PConvDecoder`]; official `projector`, a pconv
    /// `ResNetDecoder`).
    pub const FLUID_DECODER: &str = "projector.eblocks";
    /// The alpha refiner (a [`crate::PConvDecoder`]; official `net_alpha_decoder`).
    pub const ALPHA_REFINER: &str = "net_alpha_decoder.eblocks";
}

/// A ResNet block ([`crate::layers::ResNetBlock`], official `ResNet_Block`): the main path is
/// the `nn.Sequential` `ch_a` = `[bn, relu, conv, bn, relu, conv]`, the skip `ch_b` = `[conv]`.
pub mod resnet_block {
    /// First NoiseBN (`bn1`): `ch_a[0]`.
    pub const BN1: &str = "ch_a.0";
    /// First 3x3 convolution (`conv_a`): `ch_a[2]` (`ch_a[1]` is the ReLU).
    pub const CONV_A: &str = "ch_a.2";
    /// Second NoiseBN (`bn2`): `ch_a[3]`.
    pub const BN2: &str = "ch_a.3";
    /// Second 3x3 convolution (`conv_b`): `ch_a[5]`.
    pub const CONV_B: &str = "ch_a.5";
    /// The 1x1 skip convolution (`skip`): `ch_b[0]`, present when the block resamples or
    /// changes width.
    pub const SKIP: &str = "ch_b.0";
}

/// A partial-convolution block ([`crate::layers::PConvBlock`], official `ResNet_Block_Pconv2`).
pub mod pconv_block {
    /// First partial NoiseBN (`bn1`): `bn_noise1`.
    pub const BN1: &str = "bn_noise1";
    /// First partial 3x3 convolution (`conv_a`): `conv_aa`.
    pub const CONV_A: &str = "conv_aa";
    /// Second partial NoiseBN (`bn2`): `bn_noise2`.
    pub const BN2: &str = "bn_noise2";
    /// Second partial 3x3 convolution (`conv_b`): `conv_ab`.
    pub const CONV_B: &str = "conv_ab";
    /// The 1x1 skip convolution (`skip`, or `idle_skip` where the official block builds it
    /// without using it): `conv_b`. Note the official name: `conv_b` is the skip, not the
    /// second convolution.
    pub const SKIP: &str = "conv_b";
}

/// Noise-conditioned batch norm ([`crate::layers::NoiseBn`], official `NoiseBatchNorm` /
/// `PartialNoiseBatchNorm`).
pub mod noise_bn {
    /// The gain's spectral-normed linear map (`gain`).
    pub const GAIN: &str = "gain";
    /// The bias's spectral-normed linear map (`bias`).
    pub const BIAS: &str = "bias";
    /// The inner batch norm of a ResNet block's NoiseBN (holding the stored statistics).
    pub const BN: &str = "bn";
    /// The inner batch norm of a pconv block's partial NoiseBN.
    pub const PARTIAL_BN: &str = "pbn";
    /// Stored mean (`stored_mean`, a running state).
    pub const STORED_MEAN: &str = "stored_mean";
    /// Stored variance (`stored_var`, a running state).
    pub const STORED_VAR: &str = "stored_var";
    /// The official step counter: read nowhere, marked used so it is not reported.
    pub const ACCUMULATION_COUNTER: &str = "accumulation_counter";
}

/// A convolution or linear map, plain or under PyTorch's `spectral_norm`.
pub mod conv {
    /// The weight of a plain layer.
    pub const WEIGHT: &str = "weight";
    /// The bias.
    pub const BIAS: &str = "bias";
    /// The weight of a spectral-normed layer (before normalisation).
    pub const WEIGHT_ORIG: &str = "weight_orig";
    /// Spectral norm's left singular vector estimate (a running state).
    pub const WEIGHT_U: &str = "weight_u";
    /// Spectral norm's right singular vector estimate (a running state).
    pub const WEIGHT_V: &str = "weight_v";
}

/// SPADE ([`crate::layers::Spade`], official `SPADE`).
pub mod spade {
    /// The shared 3x3 convolution on the conditioning map: `mlp_shared[0]` (`[1]` is ReLU).
    pub const SHARED: &str = "mlp_shared.0";
    /// The gamma convolution.
    pub const GAMMA: &str = "mlp_gamma";
    /// The beta convolution.
    pub const BETA: &str = "mlp_beta";
}

/// The motion translator ([`crate::MotionTranslator`], official `motion_predictor`, a
/// `SPADEUnet4MaskMotion`).
pub mod motion {
    /// The network's prefix.
    pub const PREFIX: &str = "motion_predictor";

    /// Encoder convolution `k` of 1..=8 (`convs[k - 1]`): `conv{k}`.
    pub fn conv(k: usize) -> String {
        format!("{PREFIX}.conv{k}")
    }

    /// Decoder convolution `k` of 1..=8 (`dconvs[k - 1]`): `dconv{k}`.
    pub fn dconv(k: usize) -> String {
        format!("{PREFIX}.dconv{k}")
    }

    /// The encoder's SPADE layers after `conv2..conv7` (`enc_spade[0..6]`): the official names
    /// give the width in units of `num_filters` and a running index per width.
    pub const ENCODER_SPADE: [(&str, usize); 6] = [
        ("spade_layer2_0", 2),
        ("spade_layer4_0", 4),
        ("spade_layer8_0", 8),
        ("spade_layer8_1", 8),
        ("spade_layer8_2", 8),
        ("spade_layer8_3", 8),
    ];

    /// The decoder's SPADE layers after `dconv1..dconv7` (`dec_spade[0..7]`), as
    /// [`ENCODER_SPADE`]; the last, at width `num_filters`, is plain `spade_layer`.
    pub const DECODER_SPADE: [(&str, usize); 7] = [
        ("spade_layer8_4", 8),
        ("spade_layer8_5", 8),
        ("spade_layer8_6", 8),
        ("spade_layer8_7", 8),
        ("spade_layer4_1", 4),
        ("spade_layer2_1", 2),
        ("spade_layer", 1),
    ];

    /// SPADE layer `name` of the table above.
    pub fn spade(name: &str) -> String {
        format!("{PREFIX}.{name}")
    }
}

/// The multiscale discriminator ([`crate::Discriminator`]): official `BaseModel.netD` ->
/// `DiscriminatorLoss.netD` -> `BaseDiscriminator.netD` (a `MultiscaleDiscriminator`).
pub mod discriminator {
    /// The discriminator's prefix.
    pub const PREFIX: &str = "netD.netD.netD";

    /// Scale `i` (`scales[i]`, an `NLayerDiscriminator`): `discriminator_{i}`.
    pub fn scale(i: usize) -> String {
        format!("{PREFIX}.discriminator_{i}")
    }

    /// Convolution `n` of a scale with `n_layers` normalised layers (`convs[n]`): each layer
    /// is its own `nn.Sequential` `model{n}`; the first and the last hold a plain convolution
    /// at `[0]`, the normalised ones a spectral-normed convolution inside the norm wrapper,
    /// `[0][0]`.
    pub fn layer(n: usize, n_layers: usize) -> String {
        if n == 0 || n == n_layers {
            format!("model{n}.0")
        } else {
            format!("model{n}.0.0")
        }
    }
}

/// VGG19 of the perceptual loss ([`crate::Vgg19`]).
pub mod vgg {
    /// The official checkpoint's prefix (`BaseModel.loss_function.losses[1]`, the perceptual
    /// loss, whose `model` is the VGG19).
    pub const OFFICIAL_PREFIX: &str = "loss_function.losses.1.model";

    /// Convolution at torchvision `features[i]` in slice `slice` of the official VGG19:
    /// `slice{slice}.{i}` (the official slices keep torchvision's indices).
    pub fn official(slice: usize, i: usize) -> String {
        format!("{OFFICIAL_PREFIX}.slice{slice}.{i}")
    }

    /// Convolution at `features[i]` of a torchvision `vgg19` state dict.
    pub fn torchvision(i: usize) -> String {
        format!("features.{i}")
    }
}

/// LPIPS v0.1 AlexNet ([`crate::LpipsAlex`], the `lpips` package's state dict merged with
/// torchvision's `alexnet().features`).
pub mod lpips {
    /// AlexNet convolution at torchvision `features[i]`.
    pub fn feature(i: usize) -> String {
        format!("features.{i}")
    }

    /// The linear head of tap `i` (`lin{i}.model[1]` in the package, saved as `lin{i}`).
    pub fn lin(i: usize) -> String {
        format!("lin{i}.weight")
    }

    /// The input scaling layer's shift.
    pub const SHIFT: &str = "scaling.shift";
    /// The input scaling layer's scale.
    pub const SCALE: &str = "scaling.scale";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_the_official_ones() {
        assert_eq!(
            join(&[slr::ENCODER, "0", resnet_block::CONV_A, conv::WEIGHT_ORIG]),
            "encoder.gblocks.0.ch_a.2.weight_orig"
        );
        assert_eq!(join(&["a", "", "b"]), "a.b");
        assert_eq!(discriminator::layer(0, 4), "model0.0");
        assert_eq!(discriminator::layer(2, 4), "model2.0.0");
        assert_eq!(discriminator::layer(4, 4), "model4.0");
        assert_eq!(motion::conv(3), "motion_predictor.conv3");
        assert_eq!(vgg::official(2, 5), "loss_function.losses.1.model.slice2.5");
    }
}
