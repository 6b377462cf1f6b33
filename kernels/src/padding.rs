//! An image read as if zero-padded, without the padded copy: the Winograd transforms take their
//! rows from here, the zeros of the padding supplied where they fall, instead of from an
//! image-sized padded buffer written first (one pass over the memory less per convolution).

use std::ops::Range;

use crate::shape::ConvShape;

/// One image `[C, H, W]` read as if it had `padding` zeros before each row and column and
/// zeros past its end, in every direction as far as a reader asks.
#[derive(Clone, Copy)]
pub struct PaddedImage<'a> {
    data: &'a [f32],
    /// `[H, W]`.
    size: [usize; 2],
    /// `[ph, pw]`.
    padding: [usize; 2],
}

impl<'a> PaddedImage<'a> {
    /// Image `b` of `x [B, C, H, W]`, with the input size and padding of `shape`.
    pub fn of(x: &'a [f32], shape: &ConvShape, b: usize) -> Self {
        let [_, c, h, w] = shape.input;
        Self {
            data: &x[b * c * h * w..(b + 1) * c * h * w],
            size: [h, w],
            padding: shape.padding,
        }
    }

    /// Padded row `py` of channel `c`, or `None` where that row is all padding.
    #[inline]
    pub fn row(&self, c: usize, py: usize) -> Option<PaddedRow<'a>> {
        let [h, w] = self.size;
        let y = py.checked_sub(self.padding[0]).filter(|&y| y < h)?;
        Some(PaddedRow {
            src: &self.data[(c * h + y) * w..(c * h + y + 1) * w],
            left: self.padding[1],
        })
    }

    /// The first `dst.len()` values of padded row `py` of channel `c`.
    #[inline]
    pub fn copy_row(&self, c: usize, py: usize, dst: &mut [f32]) {
        match self.row(c, py) {
            Some(row) => row.copy_to(dst),
            None => dst.fill(0.0),
        }
    }
}

/// A padded row that holds an image row: `left` zeros, the row, then zeros.
#[derive(Clone, Copy)]
pub struct PaddedRow<'a> {
    src: &'a [f32],
    left: usize,
}

impl<'a> PaddedRow<'a> {
    /// The value in padded column `col`.
    #[inline(always)]
    pub fn at(&self, col: usize) -> f32 {
        col.checked_sub(self.left)
            .and_then(|x| self.src.get(x))
            .copied()
            .unwrap_or(0.0)
    }

    /// The groups `j` in `0..groups` whose columns `group j .. group (j + 1)` all lie in the
    /// image row, and those groups' values (`group` per group, in order).
    #[inline]
    pub fn inside(&self, group: usize, groups: usize) -> (Range<usize>, &'a [f32]) {
        let lo = self.left.div_ceil(group).min(groups);
        let hi = ((self.left + self.src.len()) / group).clamp(lo, groups);
        if hi == lo {
            return (lo..lo, &[]);
        }
        (
            lo..hi,
            &self.src[group * lo - self.left..group * hi - self.left],
        )
    }

    /// The first `dst.len()` values of the padded row.
    #[inline]
    pub fn copy_to(&self, dst: &mut [f32]) {
        let left = self.left.min(dst.len());
        let (zeros, rest) = dst.split_at_mut(left);
        zeros.fill(0.0);
        let n = self.src.len().min(rest.len());
        rest[..n].copy_from_slice(&self.src[..n]);
        rest[n..].fill(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The padded plane, materialised: `[hq, wq]` per channel.
    fn reference(
        x: &[f32],
        [c, h, w]: [usize; 3],
        [ph, pw]: [usize; 2],
        [hq, wq]: [usize; 2],
    ) -> Vec<f32> {
        let mut p = vec![0.0; c * hq * wq];
        for ci in 0..c {
            for y in 0..h {
                for xx in 0..w {
                    if y + ph < hq && xx + pw < wq {
                        p[(ci * hq + y + ph) * wq + xx + pw] = x[(ci * h + y) * w + xx];
                    }
                }
            }
        }
        p
    }

    #[test]
    fn rows_columns_and_groups_read_as_the_padded_image() {
        for (h, w, ph, pw) in [
            (5, 7, 1, 1),
            (1, 1, 2, 2),
            (4, 9, 0, 0),
            (3, 2, 1, 3),
            (6, 13, 2, 1),
        ] {
            let c = 2;
            let shape = ConvShape {
                input: [2, c, h, w],
                c_out: 1,
                kernel: [3, 3],
                stride: [1, 1],
                padding: [ph, pw],
                dilation: [1, 1],
            };
            let x: Vec<f32> = (0..2 * c * h * w).map(|i| i as f32 + 1.0).collect();
            let (hq, wq) = (h + 2 * ph + 3, w + 2 * pw + 5);
            let image = PaddedImage::of(&x, &shape, 1);
            let want = reference(&x[c * h * w..], [c, h, w], [ph, pw], [hq, wq]);
            for ci in 0..c {
                for py in 0..hq {
                    let want_row = &want[(ci * hq + py) * wq..(ci * hq + py + 1) * wq];
                    let mut got = vec![f32::NAN; wq];
                    image.copy_row(ci, py, &mut got);
                    assert_eq!(got, want_row, "copy of row {py} ({h}x{w}, pad {ph} {pw})");
                    let Some(row) = image.row(ci, py) else {
                        assert!(want_row.iter().all(|&v| v == 0.0));
                        continue;
                    };
                    for (col, &v) in want_row.iter().enumerate() {
                        assert_eq!(row.at(col), v);
                    }
                    for group in [2, 4] {
                        let groups = wq / group;
                        let (inside, body) = row.inside(group, groups);
                        assert_eq!(body.len(), group * inside.len());
                        for j in 0..groups {
                            let all_in =
                                (group * j..group * (j + 1)).all(|col| col >= pw && col < pw + w);
                            assert_eq!(inside.contains(&j), all_in, "group {j} of {group}");
                        }
                        for (k, &v) in body.iter().enumerate() {
                            assert_eq!(v, want_row[group * inside.start + k]);
                        }
                    }
                }
            }
        }
    }
}
