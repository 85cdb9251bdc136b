//! The image side of patch tracking: a smoothed sub-rectangle of a frame (only where patches
//! are or can land, so a frame costs what its band costs, not its full size) and the NCC search
//! over integer offsets.
use super::VisualFailure;
use crate::log::GrayFrame;

/// A rectangle of frame pixels, [u0, u1) × [v0, v1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Rect {
    pub u0: usize,
    pub v0: usize,
    pub u1: usize,
    pub v1: usize,
}

impl Rect {
    /// The bounding box of `points` grown by `margin` px and clipped to a `w`×`h` frame, its
    /// top-left corner moved down to a multiple of 4 so that its quarter-resolution cells are
    /// the frame's. None without points.
    pub fn around(
        points: impl Iterator<Item = (f64, f64)>,
        margin: f64,
        w: usize,
        h: usize,
    ) -> Option<Rect> {
        let mut bounds: Option<[f64; 4]> = None;
        for (u, v) in points.filter(|(u, v)| u.is_finite() && v.is_finite()) {
            let b = bounds.get_or_insert([u, v, u, v]);
            *b = [b[0].min(u), b[1].min(v), b[2].max(u), b[3].max(v)];
        }
        let [lu, lv, hu, hv] = bounds?;
        let low = |x: f64| ((x - margin).floor().max(0.0) as usize) / 4 * 4;
        let high = |x: f64, n: usize| ((x + margin).ceil() + 1.0).clamp(0.0, n as f64) as usize;
        let r = Rect {
            u0: low(lu).min(w),
            v0: low(lv).min(h),
            u1: high(hu, w),
            v1: high(hv, h),
        };
        (r.u0 < r.u1 && r.v0 < r.v1).then_some(r)
    }

    fn width(&self) -> usize {
        self.u1 - self.u0
    }

    fn height(&self) -> usize {
        self.v1 - self.v0
    }
}

/// The frame's size, checked against its pixel count.
pub(super) fn frame_size(f: &GrayFrame) -> Result<(usize, usize), VisualFailure> {
    let (w, h) = (f.width as usize, f.height as usize);
    if w.checked_mul(h) != Some(f.pixels.len()) || w < 64 || h < 64 {
        return Err(VisualFailure::BadInput(format!(
            "frame {}×{} with {} pixels (at least 64×64 needed)",
            w,
            h,
            f.pixels.len()
        )));
    }
    Ok((w, h))
}

/// A gray image known inside `rect` only, addressed in the coordinates of the whole frame.
#[derive(Debug, Clone)]
pub(super) struct Image {
    /// Size of the whole frame (of the frame at this resolution, for a quarter image).
    pub frame_w: usize,
    pub frame_h: usize,
    pub rect: Rect,
    px: Vec<f32>,
}

impl Image {
    /// `rect` of the frame smoothed by a Gaussian of `sigma` px (separable, borders clamped):
    /// each pixel equals that of the whole frame smoothed, since the passes read the frame
    /// beyond the rectangle. The caller has checked the frame with [`frame_size`].
    pub fn smoothed(f: &GrayFrame, sigma: f64, rect: Rect) -> Image {
        let (w, h) = (f.width as usize, f.height as usize);
        let (rw, rh) = (rect.width(), rect.height());
        let mut px = vec![0.0f32; rw * rh];
        if sigma <= 0.0 {
            for (out, v) in px.chunks_exact_mut(rw).zip(rect.v0..rect.v1) {
                out.copy_from_slice(&f.pixels[v * w + rect.u0..][..rw]);
            }
            return Image {
                frame_w: w,
                frame_h: h,
                rect,
                px,
            };
        }
        let radius = (3.0 * sigma).ceil() as usize;
        let kernel: Vec<f32> = {
            let k: Vec<f64> = (0..=2 * radius)
                .map(|i| {
                    let x = i as f64 - radius as f64;
                    (-x * x / (2.0 * sigma * sigma)).exp()
                })
                .collect();
            let sum: f64 = k.iter().sum();
            k.iter().map(|v| (v / sum) as f32).collect()
        };
        // Horizontal pass over the rows the vertical pass reads.
        let (s0, s1) = (rect.v0.saturating_sub(radius), (rect.v1 + radius).min(h));
        let mut rows = vec![0.0f32; (s1 - s0) * rw];
        let mut padded = vec![0.0f32; rw + 2 * radius];
        for (out, s) in rows.chunks_exact_mut(rw).zip(s0..s1) {
            let src = &f.pixels[s * w..(s + 1) * w];
            for (i, p) in padded.iter_mut().enumerate() {
                let c = (rect.u0 + i) as isize - radius as isize;
                *p = src[c.clamp(0, w as isize - 1) as usize];
            }
            // Tap by tap over the whole row: the same sums in the same order as pixel by
            // pixel, in loops the compiler vectorises.
            for (k, &kv) in kernel.iter().enumerate() {
                for (o, &x) in out.iter_mut().zip(&padded[k..k + rw]) {
                    *o += kv * x;
                }
            }
        }
        for (out, r) in px.chunks_exact_mut(rw).zip(rect.v0..rect.v1) {
            for (k, &kv) in kernel.iter().enumerate() {
                let s = (r as isize + k as isize - radius as isize).clamp(0, h as isize - 1);
                let src = &rows[(s as usize - s0) * rw..][..rw];
                for (o, &x) in out.iter_mut().zip(src) {
                    *o += kv * x;
                }
            }
        }
        Image {
            frame_w: w,
            frame_h: h,
            rect,
            px,
        }
    }

    /// Whether the square of half-size `half` centred at (u, v) lies inside the rectangle.
    pub fn covers(&self, u: i64, v: i64, half: i64) -> bool {
        let r = &self.rect;
        u - half >= r.u0 as i64
            && v - half >= r.v0 as i64
            && u + half < r.u1 as i64
            && v + half < r.v1 as i64
    }

    /// Pixel (u, v), which the caller keeps inside the rectangle.
    pub fn at(&self, u: usize, v: usize) -> f32 {
        self.px[(v - self.rect.v0) * self.rect.width() + (u - self.rect.u0)]
    }

    /// `len` pixels of row v from column u on, which the caller keeps inside the rectangle.
    pub fn row(&self, u: usize, v: usize, len: usize) -> &[f32] {
        let start = (v - self.rect.v0) * self.rect.width() + (u - self.rect.u0);
        &self.px[start..start + len]
    }

    /// 4×4 block means on the frame's quarter grid, for the cells inside the rectangle.
    pub fn quarter(&self) -> Image {
        let r = &self.rect;
        let rect = Rect {
            u0: r.u0.div_ceil(4),
            v0: r.v0.div_ceil(4),
            u1: (r.u1 / 4).max(r.u0.div_ceil(4)),
            v1: (r.v1 / 4).max(r.v0.div_ceil(4)),
        };
        let mut px = vec![0.0f32; rect.width() * rect.height()];
        if rect.width() > 0 {
            for (row, j) in px.chunks_exact_mut(rect.width()).zip(rect.v0..rect.v1) {
                for (out, i) in row.iter_mut().zip(rect.u0..rect.u1) {
                    let mut s = 0.0;
                    for dv in 0..4 {
                        s += self.row(4 * i, 4 * j + dv, 4).iter().sum::<f32>();
                    }
                    *out = s / 16.0;
                }
            }
        }
        Image {
            frame_w: self.frame_w / 4,
            frame_h: self.frame_h / 4,
            rect,
            px,
        }
    }

    /// Smaller eigenvalue of the mean structure tensor over the (2h+1)² window, DN²; the caller
    /// keeps the window and one pixel around it inside the rectangle.
    pub fn min_eigen(&self, u: usize, v: usize, h: usize) -> f64 {
        let (mut xx, mut yy, mut xy) = (0.0f64, 0.0f64, 0.0f64);
        for r in v - h..=v + h {
            for c in u - h..=u + h {
                let gx = 0.5 * (self.at(c + 1, r) - self.at(c - 1, r)) as f64;
                let gy = 0.5 * (self.at(c, r + 1) - self.at(c, r - 1)) as f64;
                xx += gx * gx;
                yy += gy * gy;
                xy += gx * gy;
            }
        }
        let n = ((2 * h + 1) * (2 * h + 1)) as f64;
        let (a, b, c) = (xx / n, yy / n, xy / n);
        0.5 * (a + b) - (0.25 * (a - b) * (a - b) + c * c).sqrt()
    }

    /// The (2h+1)² window centred at the sub-pixel point (u, v), bilinear: every pixel of the
    /// window has the same fractional offset, so the weights are computed once. None when the
    /// window (plus the interpolation's pixel) leaves the rectangle.
    pub fn window(&self, u: f64, v: f64, h: usize, out: &mut Vec<f32>) -> Option<()> {
        let side = 2 * h + 1;
        let (left, top) = (u - h as f64, v - h as f64);
        let (fl, ft) = (left.floor(), top.floor());
        if !(fl.is_finite() && ft.is_finite()) {
            return None;
        }
        let (c0, r0) = (fl as i64, ft as i64);
        let r = &self.rect;
        if c0 < r.u0 as i64
            || r0 < r.v0 as i64
            || c0 + side as i64 >= r.u1 as i64
            || r0 + side as i64 >= r.v1 as i64
        {
            return None;
        }
        let (fu, fv) = ((left - fl) as f32, (top - ft) as f32);
        out.clear();
        for j in 0..side {
            let a = self.row(c0 as usize, r0 as usize + j, side + 1);
            let b = self.row(c0 as usize, r0 as usize + j + 1, side + 1);
            for c in 0..side {
                let t = a[c] + fu * (a[c + 1] - a[c]);
                let d = b[c] + fu * (b[c + 1] - b[c]);
                out.push(t + fv * (d - t));
            }
        }
        Some(())
    }
}

/// Σ aᵢbᵢ in eight independent partial sums, so the compiler can vectorise the reduction.
pub(super) fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// Scratch space of [`ncc_surface`], kept across patches so matching does not allocate.
#[derive(Default)]
pub(super) struct NccScratch {
    region: Vec<f32>,
    corr: Vec<f32>,
    sums: Vec<f64>,
    squares: Vec<f64>,
}

/// Offsets correlated at once: eight f32 accumulators are two SSE registers.
const LANES: usize = 8;

/// Normalised cross-correlation of a mean-removed `side`×`side` template (Σt² = `norm2`) with
/// the window centred at (cu + du, cv + dv) for every integer offset |du|, |dv| ≤ r, row-major
/// in `out`; NaN where the window is flat. The searched region is copied once (zero-padded to
/// whole blocks of offsets); the correlation of eight neighbouring offsets is accumulated in
/// registers, and the window sums come from summed-area tables. None when the region leaves
/// the image's rectangle.
#[allow(clippy::too_many_arguments)]
pub(super) fn ncc_surface(
    img: &Image,
    template: &[f32],
    norm2: f64,
    side: usize,
    (cu, cv): (i64, i64),
    r: usize,
    scratch: &mut NccScratch,
    out: &mut Vec<f64>,
) -> Option<()> {
    let h = side / 2;
    if !img.covers(cu, cv, (r + h) as i64) || norm2 <= 0.0 || template.len() != side * side {
        return None;
    }
    let n = 2 * r + 1;
    let region = n + side - 1;
    let blocks = n.div_ceil(LANES);
    let padded = blocks * LANES + side - 1;
    let (x0, y0) = (
        (cu - (r + h) as i64) as usize,
        (cv - (r + h) as i64) as usize,
    );
    let local = &mut scratch.region;
    local.clear();
    local.resize(region * padded, 0.0);
    for (j, row) in local.chunks_exact_mut(padded).enumerate() {
        row[..region].copy_from_slice(img.row(x0, y0 + j, region));
    }
    let corr = &mut scratch.corr;
    corr.clear();
    corr.resize(n * blocks * LANES, 0.0);
    for dv in 0..n {
        for b in 0..blocks {
            let mut acc = [0.0f32; LANES];
            for (tr, trow) in template.chunks_exact(side).enumerate() {
                let seg = &local[(dv + tr) * padded + b * LANES..][..side - 1 + LANES];
                for (tc, &t) in trow.iter().enumerate() {
                    let x: &[f32; LANES] = seg[tc..tc + LANES].try_into().ok()?;
                    for k in 0..LANES {
                        acc[k] += t * x[k];
                    }
                }
            }
            corr[(dv * blocks + b) * LANES..][..LANES].copy_from_slice(&acc);
        }
    }
    // Summed-area tables of x and x² over the region (one extra zero row and column), in f64:
    // the variance is a difference of large sums.
    let stride = region + 1;
    let (sums, squares) = (&mut scratch.sums, &mut scratch.squares);
    sums.clear();
    sums.resize(stride * stride, 0.0);
    squares.clear();
    squares.resize(stride * stride, 0.0);
    for (j, row) in local.chunks_exact(padded).enumerate() {
        let (mut s, mut q) = (0.0f64, 0.0f64);
        for (i, &x) in row[..region].iter().enumerate() {
            let x = x as f64;
            s += x;
            q += x * x;
            let at = (j + 1) * stride + i + 1;
            sums[at] = sums[at - stride] + s;
            squares[at] = squares[at - stride] + q;
        }
    }
    let box_sum = |t: &[f64], i: usize, j: usize| {
        t[(j + side) * stride + i + side] - t[j * stride + i + side] - t[(j + side) * stride + i]
            + t[j * stride + i]
    };
    let count = (side * side) as f64;
    out.clear();
    for dv in 0..n {
        for du in 0..n {
            let s = box_sum(sums, du, dv);
            let var = box_sum(squares, du, dv) - s * s / count;
            // The template's mean is zero, so Σ(x − x̄)t = Σ x t.
            out.push(if var > 0.0 {
                corr[dv * blocks * LANES + du] as f64 / (var * norm2).sqrt()
            } else {
                f64::NAN
            });
        }
    }
    Some(())
}
