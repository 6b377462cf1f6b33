//! Boundary loops of a binary region by marching squares on the pixel centres.
//!
//! The image is padded with "outside", so the frame border is a boundary too. Contour points lie
//! on the midpoints between a region pixel centre and a non-region one (half a pixel outside the
//! outermost region pixels). Saddles separate diagonal region pixels (4-connectivity), so every
//! midpoint lies on exactly two segments and every loop closes.

use std::collections::HashMap;

use glam::DVec2;

use crate::Mask;

/// Closed boundary loops of `region`, as points in pixel coordinates (last point not repeated).
pub fn boundary_loops(region: &Mask) -> Vec<Vec<DVec2>> {
    let (w, h) = (region.width() as i64, region.height() as i64);
    let inside = |x: i64, y: i64| region.get_signed(x, y);
    // Points are keyed by doubled coordinates: (2x, 2y) with one odd component.
    let mut segments: Vec<[(i64, i64); 2]> = Vec::new();
    for j in -1..h {
        for i in -1..w {
            let (a, b, c, d) = (
                inside(i, j),
                inside(i + 1, j),
                inside(i + 1, j + 1),
                inside(i, j + 1),
            );
            let top = (2 * i + 1, 2 * j);
            let right = (2 * i + 2, 2 * j + 1);
            let bottom = (2 * i + 1, 2 * j + 2);
            let left = (2 * i, 2 * j + 1);
            let mut crossing = Vec::with_capacity(4);
            if a != b {
                crossing.push(top);
            }
            if b != c {
                crossing.push(right);
            }
            if d != c {
                crossing.push(bottom);
            }
            if a != d {
                crossing.push(left);
            }
            match crossing.len() {
                2 => segments.push([crossing[0], crossing[1]]),
                4 if a => {
                    // a and c inside: cut off each of them.
                    segments.push([top, left]);
                    segments.push([right, bottom]);
                }
                4 => {
                    segments.push([top, right]);
                    segments.push([left, bottom]);
                }
                _ => {}
            }
        }
    }
    let mut at: HashMap<(i64, i64), [usize; 2]> = HashMap::with_capacity(segments.len() * 2);
    for (s, seg) in segments.iter().enumerate() {
        for p in seg {
            at.entry(*p)
                .and_modify(|e| e[1] = s)
                .or_insert([s, usize::MAX]);
        }
    }
    let mut used = vec![false; segments.len()];
    let mut loops = Vec::new();
    for start in 0..segments.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let first = segments[start][0];
        let mut pts = vec![first];
        let mut cur = segments[start][1];
        let mut seg = start;
        while cur != first {
            pts.push(cur);
            let pair = at[&cur];
            let next = if pair[0] == seg { pair[1] } else { pair[0] };
            if next == usize::MAX || used[next] {
                break;
            }
            used[next] = true;
            seg = next;
            let s = segments[next];
            cur = if s[0] == cur { s[1] } else { s[0] };
        }
        loops.push(
            pts.into_iter()
                .map(|(x, y)| DVec2::new(x as f64 / 2.0, y as f64 / 2.0))
                .collect(),
        );
    }
    loops
}

/// Resamples a closed loop to points about `spacing` apart along its length (at least 3 for a
/// loop long enough to hold them), keeping original contour points.
pub fn resample_loop(points: &[DVec2], spacing: f64) -> Vec<DVec2> {
    let n = points.len();
    if n < 3 {
        return points.to_vec();
    }
    let mut arc = Vec::with_capacity(n + 1);
    arc.push(0.0);
    for k in 0..n {
        let d = points[k].distance(points[(k + 1) % n]);
        arc.push(arc[k] + d);
    }
    let total = arc[n];
    let m = ((total / spacing).round() as usize).clamp(3, n);
    let mut out = Vec::with_capacity(m);
    let mut k = 0;
    for s in 0..m {
        let target = total * s as f64 / m as f64;
        while k + 1 < n && arc[k + 1] <= target {
            k += 1;
        }
        if out.last() != Some(&points[k]) {
            out.push(points[k]);
        }
    }
    out
}

/// Moves every contour point (a midpoint between a region pixel and a non-region one) onto the
/// centre of its region pixel and drops consecutive repeats, so the loop runs through the
/// centres of the region's boundary pixels, where depth is known exactly.
pub fn snap_inside(points: &[DVec2], region: &Mask) -> Vec<DVec2> {
    let mut out: Vec<DVec2> = Vec::with_capacity(points.len());
    for p in points {
        let (a, b) = if p.x.fract() != 0.0 {
            (DVec2::new(p.x.floor(), p.y), DVec2::new(p.x.ceil(), p.y))
        } else {
            (DVec2::new(p.x, p.y.floor()), DVec2::new(p.x, p.y.ceil()))
        };
        let q = if region.get_signed(a.x as i64, a.y as i64) {
            a
        } else {
            b
        };
        if out.last() != Some(&q) {
            out.push(q);
        }
    }
    while out.len() > 1 && out.first() == out.last() {
        out.pop();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_with_a_hole_has_two_loops() {
        let m = Mask::from_fn(10, 10, |x, y| {
            (2..8).contains(&x) && (2..8).contains(&y) && !(x == 4 && y == 4)
        });
        let loops = boundary_loops(&m);
        assert_eq!(loops.len(), 2);
        let mut lens: Vec<usize> = loops.iter().map(|l| l.len()).collect();
        lens.sort();
        // The hole: 4 midpoints around one pixel; the outer square: 4 sides of 6 pixels.
        assert_eq!(lens, vec![4, 24]);
    }

    #[test]
    fn full_frame_loop_runs_along_the_border() {
        let m = Mask::filled(5, 4, true);
        let loops = boundary_loops(&m);
        assert_eq!(loops.len(), 1);
        assert!(
            loops[0]
                .iter()
                .all(|p| p.x == -0.5 || p.y == -0.5 || p.x == 4.5 || p.y == 3.5)
        );
    }

    #[test]
    fn resampling_keeps_about_the_spacing() {
        let m = Mask::filled(40, 40, true);
        let l = &boundary_loops(&m)[0];
        let r = resample_loop(l, 4.0);
        assert_eq!(r.len(), 40);
    }
}
