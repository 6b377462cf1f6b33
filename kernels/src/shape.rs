//! The geometry of a convolution and what the algorithms derive from it.

/// The geometry of a convolution (square or not; symmetric padding, groups = 1).
#[derive(Clone, Copy, Debug)]
pub struct ConvShape {
    /// Input `[B, C_in, H, W]`.
    pub input: [usize; 4],
    /// Output channels.
    pub c_out: usize,
    /// Kernel `[kh, kw]`.
    pub kernel: [usize; 2],
    /// Stride `[sh, sw]`.
    pub stride: [usize; 2],
    /// Zero padding on each side `[ph, pw]`.
    pub padding: [usize; 2],
    /// Dilation `[dh, dw]`.
    pub dilation: [usize; 2],
}

impl ConvShape {
    /// The output `[B, C_out, OH, OW]`, or `None` when the kernel does not fit.
    pub fn output(&self) -> Option<[usize; 4]> {
        let [b, _, h, w] = self.input;
        let size = |n: usize, k: usize, s: usize, p: usize, d: usize| {
            let span = d * (k - 1) + 1;
            (n + 2 * p >= span && s > 0).then(|| (n + 2 * p - span) / s + 1)
        };
        let oh = size(
            h,
            self.kernel[0],
            self.stride[0],
            self.padding[0],
            self.dilation[0],
        )?;
        let ow = size(
            w,
            self.kernel[1],
            self.stride[1],
            self.padding[1],
            self.dilation[1],
        )?;
        Some([b, self.c_out, oh, ow])
    }

    /// The zero-padded input size `[H + 2 ph, W + 2 pw]`.
    pub fn padded(&self) -> [usize; 2] {
        [
            self.input[2] + 2 * self.padding[0],
            self.input[3] + 2 * self.padding[1],
        ]
    }

    /// Rows of the im2col matrix, `C_in kh kw`.
    pub fn patch(&self) -> usize {
        self.input[1] * self.kernel[0] * self.kernel[1]
    }

    /// Output rows per im2col band of at most `floats` values (at least one row).
    pub fn band_rows(&self, floats: usize) -> usize {
        let [_, _, oh, ow] = self.output().expect("checked by the caller");
        (floats / (self.patch() * ow).max(1)).clamp(1, oh)
    }

    /// A 1x1 convolution without stride or padding: the im2col matrix is the image itself.
    pub fn pointwise(&self) -> bool {
        self.kernel == [1, 1] && self.stride == [1, 1] && self.padding == [0, 0]
    }
}
