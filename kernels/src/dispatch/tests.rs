//! The convolution and its gradients against the definition, for every algorithm on every
//! geometry it takes, and the dispatch's choices.

use super::*;
use crate::testing::{NETWORK_CASES, max_abs_diff, shape, values};

/// The definition, one output at a time.
fn reference(x: &[f32], weight: &[f32], bias: Option<&[f32]>, s: &ConvShape) -> Vec<f32> {
    let [batch, c_in, h, w] = s.input;
    let [_, c_out, oh, ow] = s.output().unwrap();
    let [kh, kw] = s.kernel;
    let mut out = vec![0.0f32; batch * c_out * oh * ow];
    for b in 0..batch {
        for co in 0..c_out {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = bias.map_or(0.0, |b| b[co]) as f64;
                    for ci in 0..c_in {
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let iy = (oy * s.stride[0] + ky * s.dilation[0]) as isize
                                    - s.padding[0] as isize;
                                let ix = (ox * s.stride[1] + kx * s.dilation[1]) as isize
                                    - s.padding[1] as isize;
                                if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                    continue;
                                }
                                let xv = x[((b * c_in + ci) * h + iy as usize) * w + ix as usize];
                                let wv = weight[((co * c_in + ci) * kh + ky) * kw + kx];
                                acc += (xv * wv) as f64;
                            }
                        }
                    }
                    out[((b * c_out + co) * oh + oy) * ow + ox] = acc as f32;
                }
            }
        }
    }
    out
}

#[test]
fn matches_the_definition_for_every_geometry_the_networks_use() {
    let extra = [
        // Odd and even sizes, paddings 0..2, more channels than the tile holds rows.
        ([2, 8, 9, 11], 9, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 8, 5, 6], 12, [3, 3], [1, 1], [2, 2], [1, 1]),
        // Winograd's domain (3x3, stride 1, >= 64 channels): odd and even sizes, the
        // smallest (2x2 outputs), paddings 0..2, batch 2, many bands.
        ([1, 64, 33, 40], 32, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([2, 96, 9, 11], 16, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 128, 5, 6], 4, [3, 3], [1, 1], [2, 2], [1, 1]),
        ([1, 96, 4, 4], 8, [3, 3], [1, 1], [0, 0], [1, 1]),
        ([1, 96, 60, 7], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([2, 128, 16, 16], 64, [3, 3], [1, 1], [1, 1], [1, 1]),
        // F(4x4, 3x3) (checked directly: the dispatch leaves images of few tiles to
        // F(2x2, 3x3)): one 6x6 patch, a padded input smaller than one, sizes not a
        // multiple of 4, no padding, batch 2, many bands.
        ([1, 128, 4, 4], 5, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 64, 2, 3], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([2, 128, 9, 11], 7, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 160, 13, 7], 6, [3, 3], [1, 1], [0, 0], [1, 1]),
        ([1, 128, 70, 10], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 256, 16, 16], 20, [3, 3], [1, 1], [1, 1], [1, 1]),
        // Rows of 35 column groups (the phase split's blocks of eight and its tail), one
        // tile row per band.
        ([1, 64, 21, 134], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
        // im2col with a weight larger than a tile's buffer: tiles of at least 128 columns
        // (two of 17 rows of 9 at stride 2; four for 19 rows of 19, rounded up from three),
        // and a batch of two 4x4 layers of 7 rows of 7.
        ([1, 128, 33, 17], 256, [3, 3], [2, 2], [1, 1], [1, 1]),
        ([1, 256, 37, 37], 64, [3, 3], [2, 2], [1, 1], [1, 1]),
        ([2, 64, 6, 6], 256, [4, 4], [1, 1], [2, 2], [1, 1]),
        // Kernels wider or taller than the input (LPIPS's 5x5 conv on a 1x1 map, 3x3 on
        // 1xN): kernel columns that only ever read padding.
        ([1, 3, 1, 1], 4, [5, 5], [1, 1], [2, 2], [1, 1]),
        ([1, 2, 1, 3], 2, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 2, 2, 1], 3, [5, 5], [1, 1], [2, 2], [1, 1]),
        ([1, 2, 1, 2], 2, [3, 3], [2, 2], [1, 1], [1, 1]),
        ([1, 3, 3, 3], 2, [11, 11], [4, 4], [4, 4], [1, 1]),
        // F(2x2, 5x5) (5x5, stride 1, >= 32 channels): odd and even sizes, paddings 0..2,
        // a padded input smaller than one 6x6 patch, batch 2, many bands (past 1024 tiles).
        ([1, 32, 9, 11], 5, [5, 5], [1, 1], [2, 2], [1, 1]),
        ([2, 64, 12, 7], 6, [5, 5], [1, 1], [1, 1], [1, 1]),
        ([1, 40, 6, 8], 3, [5, 5], [1, 1], [0, 0], [1, 1]),
        ([1, 32, 2, 3], 4, [5, 5], [1, 1], [2, 2], [1, 1]),
        ([1, 33, 81, 63], 2, [5, 5], [1, 1], [2, 2], [1, 1]),
        ([2, 64, 47, 63], 3, [5, 5], [1, 1], [2, 2], [1, 1]),
        // F(4, 5) along one axis (1x5 and 5x1, stride 1, >= 32 channels): RAFT's ConvGRU
        // geometry (padding along the kernel's axis only) at a smaller size, odd and even
        // sizes, paddings 0..2 on either axis, batch 2, one band and many, an input shorter
        // than the kernel along its axis.
        ([1, 48, 32, 56], 16, [1, 5], [1, 1], [0, 2], [1, 1]),
        ([1, 48, 32, 56], 16, [5, 1], [1, 1], [2, 0], [1, 1]),
        ([2, 32, 9, 11], 5, [1, 5], [1, 1], [1, 2], [1, 1]),
        ([2, 32, 11, 9], 5, [5, 1], [1, 1], [2, 1], [1, 1]),
        ([1, 40, 7, 6], 3, [1, 5], [1, 1], [0, 0], [1, 1]),
        ([1, 40, 6, 7], 3, [5, 1], [1, 1], [0, 0], [1, 1]),
        ([1, 32, 3, 2], 4, [1, 5], [1, 1], [0, 2], [1, 1]),
        ([1, 32, 2, 3], 4, [5, 1], [1, 1], [2, 0], [1, 1]),
        ([1, 33, 75, 61], 2, [1, 5], [1, 1], [0, 2], [1, 1]),
        ([1, 33, 61, 75], 2, [5, 1], [1, 1], [2, 0], [1, 1]),
        // Strided kernels whose space-to-depth form is 3x3 (the LPIPS AlexNet's conv1 at a
        // smaller size, which the dispatch sends to F(4x4, 3x3); uneven strides and sizes, a
        // kernel that is a multiple of the stride, no padding).
        ([2, 3, 67, 90], 8, [11, 11], [4, 4], [2, 2], [1, 1]),
        ([1, 3, 190, 170], 5, [11, 11], [4, 4], [2, 2], [1, 1]),
        ([1, 4, 21, 18], 3, [5, 6], [2, 2], [1, 0], [1, 1]),
        ([1, 2, 17, 23], 4, [6, 9], [2, 3], [0, 2], [1, 1]),
        // Stride 2 on an odd padded width (the even phase one longer than the odd one).
        ([1, 5, 9, 11], 7, [3, 3], [2, 2], [1, 1], [1, 1]),
        // 32-63 channels (im2col): ragged edges, no padding, many bands.
        ([1, 32, 10, 13], 5, [3, 3], [1, 1], [0, 0], [1, 1]),
        ([1, 40, 70, 9], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([2, 32, 8, 8], 4, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 33, 17, 15], 6, [3, 3], [1, 1], [2, 2], [1, 1]),
    ];
    for case in NETWORK_CASES.into_iter().chain(extra) {
        let shape = shape(case);
        let (input, c_out, kernel, ..) = case;
        let x = values(input.iter().product(), 1);
        let wt = values(c_out * input[1] * kernel[0] * kernel[1], 2);
        let bias = values(c_out, 3);
        for bias in [None, Some(&bias[..])] {
            let want = reference(&x, &wt, bias, &shape);
            let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            // Both Winograd forms on every shape they compute (the dispatch below picks
            // one by channels and size).
            if f2::fits(&shape) {
                let got = f2::conv2d(&x, &wt, bias, &shape);
                let err = max_abs_diff(&got, &want);
                assert!(err <= 1e-5 * scale, "F(2x2) {shape:?}: {err} ({scale})");
            }
            if f4::fits(&shape) {
                let got = f4::conv2d(&x, &wt, bias, &shape);
                let err = max_abs_diff(&got, &want);
                assert!(err <= 4e-5 * scale, "F(4x4) {shape:?}: {err} ({scale})");
            }
            if let Some(reduced) = space_to_depth::reduced(&shape) {
                // Through im2col, so that only the rearrangement is checked here.
                let phases = space_to_depth::input(&x, &shape, &reduced);
                let kernel = space_to_depth::weight(&wt, &shape, &reduced);
                let got = im2col::conv2d(&phases, &kernel, bias, &reduced);
                let err = max_abs_diff(&got, &want);
                assert!(
                    err <= 1e-5 * scale,
                    "space to depth {shape:?}: {err} ({scale})"
                );
            }
            if f2k5::fits(&shape) {
                let got = f2k5::conv2d(&x, &wt, bias, &shape);
                let err = max_abs_diff(&got, &want);
                assert!(
                    err <= 4e-5 * scale,
                    "F(2x2, 5x5) {shape:?}: {err} ({scale})"
                );
            }
            if line::fits(&shape) {
                let got = line::conv2d(&x, &wt, bias, &shape);
                let err = max_abs_diff(&got, &want);
                assert!(err <= 4e-5 * scale, "F(4, 5) {shape:?}: {err} ({scale})");
            }
            // As inference computes it, with the kernel kept (F(4x4, 3x3) on smaller images).
            let kept = kept_algorithm(&shape);
            let kernel = transformed_kernel(&wt, &shape, kept);
            let got = conv2d_with(kept, &x, &wt, kernel.as_deref(), bias, &shape);
            let err = max_abs_diff(&got, &want);
            let tolerance = if kept == Algorithm::WinogradF2 || kept == Algorithm::Im2col {
                1e-5
            } else {
                4e-5
            };
            assert!(
                err <= tolerance * scale,
                "kept {kept:?} {shape:?}: {err} ({scale})"
            );
            let got = conv2d(&x, &wt, bias, &shape);
            let err = max_abs_diff(&got, &want);
            // Relative to the largest output: the rounding grows with it (F(4x4, 3x3)'s and
            // F(2x2, 5x5)'s transforms round more).
            let tolerance = if f4::applies(&shape)
                || f2k5::applies(&shape)
                || line::applies(&shape)
                || algorithm(&shape) == Algorithm::SpaceToDepth
            {
                4e-5
            } else {
                1e-5
            };
            assert!(
                err <= tolerance * scale,
                "{shape:?}: max |diff| {err} (max |out| {scale})"
            );
        }
    }
}

#[test]
fn the_cases_cover_winograd_and_im2col() {
    let shape = |c_in, kernel, stride| ConvShape {
        input: [1, c_in, 9, 9],
        c_out: 4,
        kernel,
        stride,
        padding: [1, 1],
        dilation: [1, 1],
    };
    let applies = |s| f2::fits(&s);
    assert!(applies(shape(f2::MIN_CHANNELS, [3, 3], [1, 1])));
    assert!(!applies(shape(f2::MIN_CHANNELS - 1, [3, 3], [1, 1])));
    assert!(!applies(shape(128, [3, 3], [2, 2])));
    assert!(!applies(shape(128, [5, 5], [1, 1])));
    let four = |s| f4::applies(&s);
    // F(4x4, 3x3) from 64 channels on images of at least 128 tiles of 4x4 (over the batch).
    let large = |c_in, kernel, stride| ConvShape {
        input: [1, c_in, 48, 48],
        ..shape(c_in, kernel, stride)
    };
    assert!(four(large(f4::MIN_CHANNELS, [3, 3], [1, 1])));
    assert!(!four(large(f4::MIN_CHANNELS - 1, [3, 3], [1, 1])));
    assert!(!four(large(128, [3, 3], [2, 2])));
    // 32x32 is 64 tiles: F(2x2, 3x3), unless the batch makes it 128.
    let batch = |b| ConvShape {
        input: [b, 128, 32, 32],
        ..shape(128, [3, 3], [1, 1])
    };
    assert!(!four(batch(1)) && applies(batch(1)) && four(batch(2)));
    // F(2x2, 3x3) from 256 tiles of 2x2: im2col below (32x32 is 256, 30x30 225).
    let two = |s| f2::applies(&s);
    let side = |n| ConvShape {
        input: [1, 128, n, n],
        ..shape(128, [3, 3], [1, 1])
    };
    assert!(two(side(32)) && !two(side(30)) && !two(shape(128, [3, 3], [1, 1])));
    // The kernels themselves take any size, down to a padded input smaller than a patch.
    let tiny = ConvShape {
        input: [1, 128, 3, 3],
        ..shape(128, [3, 3], [1, 1])
    };
    assert!(f4::fits(&tiny) && !four(tiny) && applies(tiny) && !two(tiny));
    // F(2x2, 5x5) from 32 channels on images of at least 256 tiles of 2x2 (over the batch):
    // the LPIPS AlexNet's conv2 on a 384x512 pair, not its 3x3 layers or a 5x5 stride 2.
    let five = |s| f2k5::applies(&s);
    let lpips_conv2 = ConvShape {
        input: [2, 64, 47, 63],
        c_out: 192,
        kernel: [5, 5],
        padding: [2, 2],
        ..shape(64, [5, 5], [1, 1])
    };
    assert!(five(lpips_conv2));
    assert_eq!(algorithm(&lpips_conv2), Algorithm::WinogradF2K5);
    assert!(!five(ConvShape {
        stride: [2, 2],
        ..lpips_conv2
    }));
    assert!(!five(ConvShape {
        kernel: [3, 3],
        ..lpips_conv2
    }));
    let narrow = ConvShape {
        input: [2, f2k5::MIN_CHANNELS - 1, 47, 63],
        ..lpips_conv2
    };
    assert!(!five(narrow) && !f2k5::fits(&narrow));
    // 32x30 outputs are 240 tiles: im2col, as is a padded input of one tile.
    let small = ConvShape {
        input: [1, 64, 32, 30],
        ..lpips_conv2
    };
    assert!(f2k5::fits(&small) && !five(small));
    // The LPIPS AlexNet's conv1 on a 384x512 pair as 48 channels' 3x3 (F(4x4, 3x3)); a 4x4
    // stride-2 convolution (the discriminators') reduces to 2x2 and stays on im2col.
    let lpips_conv1 = ConvShape {
        input: [2, 3, 384, 512],
        c_out: 64,
        kernel: [11, 11],
        stride: [4, 4],
        padding: [2, 2],
        dilation: [1, 1],
    };
    let reduced = space_to_depth::reduced(&lpips_conv1).unwrap();
    assert_eq!(reduced.input, [2, 48, 97, 129]);
    assert_eq!(reduced.output(), lpips_conv1.output());
    assert_eq!(algorithm(&reduced), Algorithm::WinogradF4);
    assert_eq!(algorithm(&lpips_conv1), Algorithm::SpaceToDepth);
    assert_eq!(
        kernel_form(&lpips_conv1, Algorithm::SpaceToDepth),
        Algorithm::WinogradF4
    );
    assert_eq!(
        kernel_form(&reduced, Algorithm::WinogradF4),
        Algorithm::WinogradF4
    );
    // The case of the forward test above that the dispatch computes that way.
    let case = ConvShape {
        input: [1, 3, 190, 170],
        c_out: 5,
        ..lpips_conv1
    };
    assert_eq!(algorithm(&case), Algorithm::SpaceToDepth);
    let discriminator = ConvShape {
        input: [1, 64, 128, 128],
        kernel: [4, 4],
        stride: [2, 2],
        padding: [1, 1],
        ..lpips_conv1
    };
    assert!(space_to_depth::reduced(&discriminator).is_none());
    assert_eq!(algorithm(&discriminator), Algorithm::Im2col);
    // F(4, 5) along one axis: RAFT's ConvGRU at `slr bench`'s size (a 32x56 map, 384 input
    // channels), both axes, kept kernel or not; not below 32 channels, at a stride or on a
    // map of fewer than 128 output pairs.
    let gru = ConvShape {
        input: [1, 384, 32, 56],
        c_out: 256,
        kernel: [1, 5],
        stride: [1, 1],
        padding: [0, 2],
        dilation: [1, 1],
    };
    let vertical = ConvShape {
        kernel: [5, 1],
        padding: [2, 0],
        ..gru
    };
    for s in [gru, vertical] {
        assert_eq!(algorithm(&s), Algorithm::WinogradLine);
        assert_eq!(kept_algorithm(&s), Algorithm::WinogradLine);
        assert_eq!(
            kernel_form(&s, Algorithm::WinogradLine),
            Algorithm::WinogradLine
        );
    }
    let line_narrow = ConvShape {
        input: [1, line::MIN_CHANNELS - 1, 32, 56],
        ..gru
    };
    assert!(!line::fits(&line_narrow) && algorithm(&line_narrow) == Algorithm::Im2col);
    assert!(!line::fits(&ConvShape {
        stride: [1, 2],
        ..gru
    }));
    let line_small = ConvShape {
        input: [1, 384, 8, 30],
        ..gru
    };
    assert!(line::fits(&line_small) && !line::applies(&line_small));
    assert_eq!(algorithm(&line_small), Algorithm::Im2col);
}

#[test]
fn a_kernel_larger_than_the_padded_input_has_no_output() {
    let shape = ConvShape {
        input: [1, 1, 2, 2],
        c_out: 1,
        kernel: [5, 5],
        stride: [1, 1],
        padding: [1, 1],
        dilation: [1, 1],
    };
    assert!(shape.output().is_none());
}

/// Both gradients from the definition: `out[b, co, oy, ox] += x[b, ci, iy, ix] w[co, ci, ky, kx]`.
fn gradient_reference(x: &[f32], w: &[f32], g: &[f32], s: &ConvShape) -> (Vec<f32>, Vec<f32>) {
    let [batch, c_in, h, wd] = s.input;
    let [_, c_out, oh, ow] = s.output().unwrap();
    let [kh, kw] = s.kernel;
    let mut gx = vec![0.0f64; x.len()];
    let mut gw = vec![0.0f64; w.len()];
    for b in 0..batch {
        for co in 0..c_out {
            for oy in 0..oh {
                for ox in 0..ow {
                    let gv = g[((b * c_out + co) * oh + oy) * ow + ox] as f64;
                    for ci in 0..c_in {
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let iy = (oy * s.stride[0] + ky * s.dilation[0]) as isize
                                    - s.padding[0] as isize;
                                let ix = (ox * s.stride[1] + kx * s.dilation[1]) as isize
                                    - s.padding[1] as isize;
                                if iy < 0 || ix < 0 || iy >= h as isize || ix >= wd as isize {
                                    continue;
                                }
                                let xi = ((b * c_in + ci) * h + iy as usize) * wd + ix as usize;
                                let wi = ((co * c_in + ci) * kh + ky) * kw + kx;
                                gx[xi] += gv * w[wi] as f64;
                                gw[wi] += gv * x[xi] as f64;
                            }
                        }
                    }
                }
            }
        }
    }
    let f = |v: Vec<f64>| v.into_iter().map(|v| v as f32).collect();
    (f(gx), f(gw))
}

#[test]
fn both_gradients_match_the_definition_for_every_geometry_the_networks_use() {
    let extra = [
        // Dilation 2, padding beyond the kernel's reach, many channels.
        ([1, 4, 12, 10], 3, [3, 3], [1, 1], [2, 2], [2, 2]),
        ([1, 4, 7, 7], 3, [3, 3], [1, 1], [3, 3], [1, 1]),
        // Winograd's domain (3x3, stride 1, >= 64 channels): odd sizes, paddings 0..2,
        // the smallest outputs, batch 2, many bands.
        ([2, 64, 33, 40], 32, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 64, 9, 11], 70, [3, 3], [1, 1], [0, 0], [1, 1]),
        ([1, 96, 5, 6], 8, [3, 3], [1, 1], [2, 2], [1, 1]),
        ([1, 64, 1, 1], 5, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 64, 3, 4], 3, [3, 3], [1, 1], [0, 0], [1, 1]),
        ([1, 64, 70, 37], 4, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([3, 128, 8, 8], 16, [3, 3], [1, 1], [1, 1], [1, 1]),
        // F(4x4, 3x3)'s (a padded input of 6x6 or more): sizes not a multiple of 4, no
        // padding, the smallest patch, many bands.
        ([1, 64, 13, 7], 6, [3, 3], [1, 1], [0, 0], [1, 1]),
        ([2, 128, 10, 9], 5, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 64, 4, 4], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 64, 90, 22], 4, [3, 3], [1, 1], [1, 1], [1, 1]),
        // A 5x5 layer whose input gradient (32 channels in, 270 tiles) takes F(2x2, 5x5).
        ([1, 6, 36, 30], 32, [5, 5], [1, 1], [2, 2], [1, 1]),
        // 1x5 and 5x1 layers (RAFT's ConvGRU) whose input gradients (40 channels in) take
        // F(4, 5) along one axis, and whose forwards take it too.
        ([1, 48, 20, 26], 40, [1, 5], [1, 1], [0, 2], [1, 1]),
        ([1, 48, 26, 20], 40, [5, 1], [1, 1], [2, 0], [1, 1]),
        // Kernels wider or taller than the input (kernel columns that only read padding).
        ([1, 3, 1, 1], 4, [5, 5], [1, 1], [2, 2], [1, 1]),
        ([1, 2, 1, 3], 2, [3, 3], [1, 1], [1, 1], [1, 1]),
        ([1, 2, 2, 1], 3, [5, 5], [1, 1], [2, 2], [1, 1]),
        ([1, 2, 1, 2], 2, [3, 3], [2, 2], [1, 1], [1, 1]),
    ];
    for case in NETWORK_CASES.into_iter().chain(extra) {
        let shape = shape(case);
        let (input, c_out, kernel, ..) = case;
        let out = shape.output().unwrap();
        let x = values(input.iter().product(), 1);
        let w = values(c_out * input[1] * kernel[0] * kernel[1], 2);
        let g = values(out.iter().product(), 3);
        let (want_x, want_w) = gradient_reference(&x, &w, &g, &shape);
        let got_x = conv2d_input_grad(&g, &w, &shape);
        let got_w = conv2d_weight_grad(&x, &g, &shape);
        let err_x = max_abs_diff(&got_x, &want_x);
        let err_w = max_abs_diff(&got_w, &want_w);
        let scale = want_w.iter().fold(1.0f32, |m, v| m.max(v.abs()));
        // F(4x4, 3x3)'s transforms round more.
        let tolerance = if f4::applies(&shape) { 4e-5 } else { 1e-5 };
        assert!(err_x < 1e-4, "{shape:?}: input grad max |diff| {err_x}");
        assert!(
            err_w < tolerance * scale,
            "{shape:?}: weight grad max |diff| {err_w} (max |dW| {scale})"
        );
        // F(4x4, 3x3) explicitly (training uses it only when asked, and only on images of
        // enough tiles), on every shape it computes.
        if f4::fits(&shape) {
            let got = f4::weight_grad(&x, &g, &shape);
            let err = max_abs_diff(&got, &want_w);
            assert!(err < 4e-5 * scale, "F(4x4) {shape:?}: weight grad {err}");
        }
        // F(2x2, 3x3) too, on every shape it computes.
        if f2::fits(&shape) {
            let got = f2::weight_grad(&x, &g, &shape);
            let err = max_abs_diff(&got, &want_w);
            assert!(err < 1e-5 * scale, "F(2x2) {shape:?}: weight grad {err}");
        }
    }
}

#[test]
fn the_shifted_weight_gradient_equals_im2col_over_many_bands() {
    for (input, c_out, kernel, padding, dilation) in [
        ([2, 6, 17, 13], 5, [3, 3], [1, 1], [1, 1]),
        ([1, 3, 11, 9], 4, [5, 3], [2, 0], [1, 2]),
    ] {
        let shape = ConvShape {
            input,
            c_out,
            kernel,
            stride: [1, 1],
            padding,
            dilation,
        };
        let x = values(input.iter().product(), 6);
        let g = values(shape.output().unwrap().iter().product(), 7);
        let want = conv_grad::im2col_weight_grad(&x, &g, &shape);
        // One output row per band up to all of them in one.
        for band in [1, 40, 200, 1 << 20] {
            let got = conv_grad::shifted_weight_grad(&x, &g, &shape, band);
            let err = max_abs_diff(&got, &want);
            assert!(err < 1e-4, "{shape:?}, bands of {band}: {err}");
        }
    }
}

#[test]
fn the_weight_gradient_repeats_exactly() {
    // The shifted gemms, then Winograd's tiles (F(2x2), and F(4x4) explicitly).
    for c_in in [16, 64, 128] {
        let shape = ConvShape {
            input: [2, c_in, 40, 33],
            c_out: 8,
            kernel: [3, 3],
            stride: [1, 1],
            padding: [1, 1],
            dilation: [1, 1],
        };
        let x = values(2 * c_in * 40 * 33, 4);
        let g = values(2 * 8 * 40 * 33, 5);
        let first = conv2d_weight_grad(&x, &g, &shape);
        for _ in 0..3 {
            assert_eq!(conv2d_weight_grad(&x, &g, &shape), first);
        }
        if f4::fits(&shape) {
            let first = f4::weight_grad(&x, &g, &shape);
            for _ in 0..3 {
                assert_eq!(f4::weight_grad(&x, &g, &shape), first);
            }
        }
    }
}
