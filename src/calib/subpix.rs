//! Sub-pixel refinement of checkerboard X-junctions by gradient orthogonality.
//!
//! At the true corner `q`, every image gradient `g(p)` near it is orthogonal to `p - q`: on an
//! edge the gradient is normal to the edge line, which passes through `q`; in flat regions the
//! gradient vanishes. Minimising `Σ w(p) (g(p)·(q - p))²` gives the linear system
//! `(Σ w g gᵀ) q = Σ w g gᵀ p`, solved repeatedly as the window follows `q`.
//!
//! Pixel centres sit at integer coordinates and gradients are evaluated AT pixel centres (no
//! interpolation), so the estimate carries no resampling or half-pixel offset.
use image::GrayImage;

/// Why a corner could not be refined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefineFailure {
    /// The structure tensor is (nearly) rank one or zero: an edge or a flat patch, not a corner.
    NotACorner,
    /// The estimate wandered further from its start than allowed.
    Wandered,
    /// No fixed point within the iteration budget.
    NotConverged,
}

/// Parameters of one refinement (derived per corner from `DetectConfig`).
#[derive(Debug, Clone, Copy)]
pub struct RefineParams {
    /// Window half-size in pixels: pixels are weighted by a Gaussian of sigma `half_window / 2`
    /// centred on the estimate (and summed out to three sigmas).
    pub half_window: f64,
    /// Iteration budget.
    pub max_iterations: usize,
    /// Converged when one update moves the estimate by less than this (pixels).
    pub epsilon_px: f64,
    /// Reject when the estimate ends further than this from the starting point (pixels).
    pub max_shift_px: f64,
    /// Reject when the smaller eigenvalue of the weighted structure tensor is below this
    /// fraction of the larger one (edges and flat patches).
    pub min_eigen_ratio: f64,
    /// Sigma (pixels) of the Gaussian smoothing applied before taking gradients.
    pub gradient_sigma: f64,
}

/// Reusable buffers for [`refine_corner`], so refining a board allocates once.
#[derive(Debug, Default)]
pub struct RefineScratch {
    kernel: Vec<f64>,
    rows_smoothed: Vec<f64>,
    smoothed: Vec<f64>,
    gx: Vec<f64>,
    gy: Vec<f64>,
}

/// Image gradients over the square window `[x0, x0 + size) × [y0, y0 + size)`, from the image
/// smoothed by a Gaussian of `sigma` (coordinates clamped at the image border). Smoothing first
/// keeps the central differences from aliasing on sharp edges: an unsmoothed 3-tap derivative of
/// an edge blurred by < 1 px depends on the edge's sub-pixel phase, which biases the corner.
fn window_gradients(
    img: &GrayImage,
    x0: i64,
    y0: i64,
    size: usize,
    sigma: f64,
    s: &mut RefineScratch,
) {
    let width = img.width() as i64;
    let height = img.height() as i64;
    let data = img.as_raw();
    let radius = (3.0 * sigma).ceil().max(1.0) as i64;
    s.kernel.clear();
    s.kernel
        .extend((-radius..=radius).map(|k| (-((k * k) as f64) / (2.0 * sigma * sigma)).exp()));
    let norm: f64 = s.kernel.iter().sum();
    s.kernel.iter_mut().for_each(|k| *k /= norm);
    // Smoothed values are needed one pixel beyond the window for the central differences.
    let span = size + 2;
    let (sx0, sy0) = (x0 - 1, y0 - 1);
    let tall = span + 2 * radius as usize;
    s.rows_smoothed.clear();
    s.rows_smoothed.resize(tall * span, 0.0);
    for ty in 0..tall {
        let y = (sy0 - radius + ty as i64).clamp(0, height - 1) as usize;
        let row = &data[y * width as usize..(y + 1) * width as usize];
        for tx in 0..span {
            let mut acc = 0.0;
            for (k, w) in s.kernel.iter().enumerate() {
                let x = (sx0 + tx as i64 + k as i64 - radius).clamp(0, width - 1) as usize;
                acc += w * f64::from(row[x]);
            }
            s.rows_smoothed[ty * span + tx] = acc;
        }
    }
    s.smoothed.clear();
    s.smoothed.resize(span * span, 0.0);
    for ty in 0..span {
        for tx in 0..span {
            let mut acc = 0.0;
            for (k, w) in s.kernel.iter().enumerate() {
                acc += w * s.rows_smoothed[(ty + k) * span + tx];
            }
            s.smoothed[ty * span + tx] = acc;
        }
    }
    s.gx.clear();
    s.gy.clear();
    for wy in 0..size {
        for wx in 0..size {
            let at = |dx: usize, dy: usize| s.smoothed[(wy + dy) * span + wx + dx];
            s.gx.push(0.5 * (at(2, 1) - at(0, 1)));
            s.gy.push(0.5 * (at(1, 2) - at(1, 0)));
        }
    }
}

/// Visit the in-image pixels of the window at `origin`: `f(index in window, weight, dx, dy)`
/// with (dx, dy) the pixel's offset from `q`.
#[inline]
fn for_each_window_pixel(
    origin: (i64, i64),
    size: usize,
    width: i64,
    height: i64,
    q: [f64; 2],
    inv_two_sigma_sq: f64,
    mut f: impl FnMut(usize, f64, f64, f64),
) {
    for wy in 0..size {
        let y = origin.1 + wy as i64;
        if y < 0 || y >= height {
            continue;
        }
        let dy = y as f64 - q[1];
        for wx in 0..size {
            let x = origin.0 + wx as i64;
            if x < 0 || x >= width {
                continue;
            }
            let dx = x as f64 - q[0];
            f(
                wy * size + wx,
                (-(dx * dx + dy * dy) * inv_two_sigma_sq).exp(),
                dx,
                dy,
            );
        }
    }
}

/// Refine one corner estimate. The window is clipped to the image, so corners near the border
/// are still refined, with fewer pixels.
pub fn refine_corner(
    img: &GrayImage,
    start: [f64; 2],
    params: &RefineParams,
    scratch: &mut RefineScratch,
) -> Result<[f64; 2], RefineFailure> {
    let width = img.width() as i64;
    let height = img.height() as i64;
    if width < 3 || height < 3 || !start[0].is_finite() || !start[1].is_finite() {
        return Err(RefineFailure::NotACorner);
    }
    let half = params.half_window.max(1.0);
    // The weights, not the square of pixels, must bound the window: the pixel square is centred
    // on the nearest integer, not on q, so any weight left at its edge would pull q one way.
    let weight_sigma = 0.5 * half;
    let radius = (3.0 * weight_sigma + 1.0).ceil() as i64;
    let size = (2 * radius + 1) as usize;
    let inv_two_sigma_sq = 1.0 / (2.0 * weight_sigma * weight_sigma);
    let mut q = start;
    let mut window_origin: Option<(i64, i64)> = None;
    for _ in 0..params.max_iterations {
        // The pixel square moves only when q is more than a pixel off its centre (the one-pixel
        // margin beyond 3 sigmas covers that): re-centring at every half-pixel crossing would
        // make a corner sitting on a x.5 boundary flip between two windows forever.
        let off_centre = window_origin.is_none_or(|(ox, oy)| {
            (q[0] - (ox + radius) as f64).abs() > 1.0 || (q[1] - (oy + radius) as f64).abs() > 1.0
        });
        if off_centre {
            let fresh = (q[0].round() as i64 - radius, q[1].round() as i64 - radius);
            window_gradients(img, fresh.0, fresh.1, size, params.gradient_sigma, scratch);
            window_origin = Some(fresh);
        }
        let Some(origin) = window_origin else {
            return Err(RefineFailure::NotACorner);
        };
        // Uneven light adds a smooth gradient field `R·∇L` that is not orthogonal to the lines
        // through the corner and, on an edge, shifts its estimated line sideways. Around an
        // X-junction the board's own gradients cancel in the weighted mean (opposite rays have
        // opposite colours), so the mean IS that illumination term; remove it.
        let (mut sw, mut mgx, mut mgy) = (0.0, 0.0, 0.0);
        for_each_window_pixel(
            origin,
            size,
            width,
            height,
            q,
            inv_two_sigma_sq,
            |i, w, _, _| {
                sw += w;
                mgx += w * scratch.gx[i];
                mgy += w * scratch.gy[i];
            },
        );
        if sw <= 0.0 || !sw.is_finite() {
            return Err(RefineFailure::NotACorner);
        }
        let (mgx, mgy) = (mgx / sw, mgy / sw);
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for_each_window_pixel(
            origin,
            size,
            width,
            height,
            q,
            inv_two_sigma_sq,
            |i, w, dx, dy| {
                let gx = scratch.gx[i] - mgx;
                let gy = scratch.gy[i] - mgy;
                let (gxx, gxy, gyy) = (w * gx * gx, w * gx * gy, w * gy * gy);
                a11 += gxx;
                a12 += gxy;
                a22 += gyy;
                // Relative to q keeps the sums well conditioned far from the image origin.
                b1 += gxx * dx + gxy * dy;
                b2 += gxy * dx + gyy * dy;
            },
        );
        let trace = a11 + a22;
        let det = a11 * a22 - a12 * a12;
        let disc = ((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12).sqrt();
        let lambda_max = 0.5 * (trace + disc);
        let lambda_min = 0.5 * (trace - disc);
        if lambda_max.is_nan()
            || lambda_max <= 0.0
            || lambda_min < params.min_eigen_ratio * lambda_max
            || det <= 0.0
        {
            return Err(RefineFailure::NotACorner);
        }
        let step = [(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det];
        q = [q[0] + step[0], q[1] + step[1]];
        let shift = (q[0] - start[0]).hypot(q[1] - start[1]);
        if !shift.is_finite() || shift > params.max_shift_px {
            return Err(RefineFailure::Wandered);
        }
        if step[0].hypot(step[1]) < params.epsilon_px {
            return Ok(q);
        }
    }
    Err(RefineFailure::NotConverged)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(half_window: f64) -> RefineParams {
        RefineParams {
            half_window,
            max_iterations: 50,
            epsilon_px: 1e-4,
            max_shift_px: 4.0,
            min_eigen_ratio: 0.05,
            gradient_sigma: 1.0,
        }
    }

    /// An ideal X-junction at (x0, y0), area-sampled exactly (axis-aligned edges: the pixel
    /// coverage is a product of 1-D overlaps).
    fn junction(x0: f64, y0: f64, size: u32) -> GrayImage {
        let frac = |lo: f64, c: f64| (c - lo).clamp(0.0, 1.0);
        GrayImage::from_fn(size, size, |x, y| {
            let fx = frac(x as f64 - 0.5, x0); // fraction of the pixel left of x0
            let fy = frac(y as f64 - 0.5, y0);
            let dark = fx * fy + (1.0 - fx) * (1.0 - fy);
            image::Luma([(40.0 + 160.0 * (1.0 - dark)).round() as u8])
        })
    }

    #[test]
    fn finds_an_axis_aligned_junction_to_a_hundredth_of_a_pixel() {
        for &(x0, y0) in &[(10.0, 10.0), (10.3, 9.8), (9.55, 10.45)] {
            let img = junction(x0, y0, 21);
            let got = refine_corner(
                &img,
                [10.0, 10.0],
                &params(4.0),
                &mut RefineScratch::default(),
            )
            .unwrap();
            assert!(
                (got[0] - x0).abs() < 0.02 && (got[1] - y0).abs() < 0.02,
                "{got:?} vs ({x0}, {y0})"
            );
        }
    }

    #[test]
    fn rejects_edges_and_flat_patches() {
        let flat = GrayImage::from_pixel(21, 21, image::Luma([90]));
        assert_eq!(
            refine_corner(
                &flat,
                [10.0, 10.0],
                &params(4.0),
                &mut RefineScratch::default()
            ),
            Err(RefineFailure::NotACorner)
        );
        let edge = GrayImage::from_fn(21, 21, |x, _| image::Luma([if x < 10 { 30 } else { 200 }]));
        assert_eq!(
            refine_corner(
                &edge,
                [10.0, 10.0],
                &params(4.0),
                &mut RefineScratch::default()
            ),
            Err(RefineFailure::NotACorner)
        );
        let tiny = GrayImage::new(2, 2);
        assert!(refine_corner(
            &tiny,
            [0.5, 0.5],
            &params(2.0),
            &mut RefineScratch::default()
        )
        .is_err());
    }
}
