//! RAFT's all-pairs correlation: the volume of dot products between every pixel of the first
//! feature map and every pixel of the second, divided by `sqrt(C)`, pooled into a pyramid of
//! `levels` (2x2 average pooling of the second map's axes), and looked up around each pixel's
//! current match within `radius` (an integer `(2r + 1)^2` window, sampled bilinearly with
//! zeros outside: `grid_sample(bilinear, align_corners = True, padding = zeros)`).

use burn::prelude::*;
use burn::tensor::Int;

/// The pyramid of correlation volumes.
#[derive(Debug, Clone)]
pub struct CorrPyramid {
    /// Level `l`: `[B h w, h_l w_l]` with `h_l = h / 2^l` (floor).
    levels: Vec<(Tensor<2>, [usize; 2])>,
    radius: usize,
    batch: usize,
    size: [usize; 2],
}

impl CorrPyramid {
    /// Builds the pyramid of `fmap1 . fmap2 / sqrt(C)`.
    ///
    /// # Shapes
    /// `fmap1, fmap2 [B, C, h, w]`
    pub fn new(fmap1: Tensor<4>, fmap2: Tensor<4>, levels: usize, radius: usize) -> Self {
        let [b, c, h, w] = fmap1.dims();
        let f1 = fmap1.reshape([b, c, h * w]).swap_dims(1, 2);
        let f2 = fmap2.reshape([b, c, h * w]);
        let corr = f1.matmul(f2) * (1.0 / (c as f64).sqrt());
        let mut volume = corr.reshape([b * h * w, 1, h, w]);
        let mut out = Vec::with_capacity(levels);
        let mut size = [h, w];
        for l in 0..levels {
            if l > 0 {
                volume = crate::cpu::avg_pool2d(volume, 2, 2, 0);
                let d = volume.dims();
                size = [d[2], d[3]];
            }
            out.push((volume.clone().reshape([b * h * w, size[0] * size[1]]), size));
        }
        Self {
            levels: out,
            radius,
            batch: b,
            size: [h, w],
        }
    }

    /// Channels of [`Self::lookup`]'s output: `levels (2r + 1)^2`.
    pub fn channels(&self) -> usize {
        self.levels.len() * (2 * self.radius + 1).pow(2)
    }

    /// The correlation features around `coords` (each pixel's match in the second map, in
    /// its pixels; channel 0 x, 1 y). Per level, channel `i (2r + 1) + j` is the sample at
    /// `(x + i - r, y + j - r) / 2^l`.
    ///
    /// # Shapes
    /// `coords [B, 2, h, w] -> [B, levels (2r + 1)^2, h, w]`
    pub fn lookup(&self, coords: Tensor<4>) -> Tensor<4> {
        if let Some(features) = crate::cpu::corr_lookup(&self.levels, &coords, self.radius) {
            return features;
        }
        let device = coords.device();
        let [b, h, w] = [self.batch, self.size[0], self.size[1]];
        let n = b * h * w;
        let r = self.radius as i64;
        let side = 2 * self.radius + 1;
        let win = side + 1;
        let centroids = coords.permute([0, 2, 3, 1]).reshape([n, 2]);
        let offsets = Tensor::<1, Int>::arange(-r..r + 2, &device)
            .float()
            .reshape([1, win]);
        let mut features = Vec::with_capacity(self.levels.len());
        for (l, (volume, [hl, wl])) in self.levels.iter().enumerate() {
            let c = centroids.clone() / (1u64 << l) as f64;
            let cx = c.clone().narrow(1, 0, 1);
            let cy = c.narrow(1, 1, 1);
            let (x0, y0) = (cx.clone().floor(), cy.clone().floor());
            let (fx, fy) = (cx - x0.clone(), cy - y0.clone());
            // The integer window, one column beyond the samples for the bilinear taps.
            let xs = x0 + offsets.clone();
            let ys = y0 + offsets.clone();
            let inside = |v: Tensor<2>, len: usize| {
                v.clone()
                    .greater_equal_elem(0.0)
                    .float()
                    .mul(v.lower_elem(len as f64).float())
            };
            let (vx, vy) = (inside(xs.clone(), *wl), inside(ys.clone(), *hl));
            let xc = xs.clamp(0.0, (*wl - 1) as f64);
            let yc = ys.clamp(0.0, (*hl - 1) as f64);
            let index = xc.reshape([n, win, 1]) + yc.reshape([n, 1, win]) * (*wl as f64);
            let valid = vx.reshape([n, win, 1]) * vy.reshape([n, 1, win]);
            let g = volume
                .clone()
                .gather(1, index.reshape([n, win * win]).int())
                .reshape([n, win, win])
                * valid;
            let (fx, fy) = (fx.reshape([n, 1, 1]), fy.reshape([n, 1, 1]));
            let tap = |di: usize, dj: usize| g.clone().narrow(1, di, side).narrow(2, dj, side);
            let (gx, gy) = (fx.clone().neg() + 1.0, fy.clone().neg() + 1.0);
            let s = tap(0, 0) * (gx.clone() * gy.clone())
                + tap(1, 0) * (fx.clone() * gy)
                + tap(0, 1) * (gx * fy.clone())
                + tap(1, 1) * (fx * fy);
            features.push(s.reshape([n, side * side]));
        }
        let k = self.channels();
        Tensor::cat(features, 1)
            .reshape([b, h, w, k])
            .permute([0, 3, 1, 2])
    }
}
