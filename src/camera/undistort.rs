//! Inverting the Brown–Conrady model: from an observed (distorted) normalised point to the
//! ideal one whose forward distortion lands on it, and whole images through a remap table.
//!
//! Three solvers, all judged by the same residual (`|distort(p) − observed|`, normalised units,
//! which times the focal length is the round-trip error in pixels):
//! - [`undistort_fdc`]: the paper's fast distortion correction (Algorithm 1), a fixed-point
//!   stepping from the observed point. Cheap per step, but linearly convergent, and it diverges
//!   where the distortion's slope reaches 1 (corners of strongly distorted lenses).
//! - [`undistort_newton`]: Newton on the 2-D map with the analytic Jacobian, quadratically
//!   convergent. This is what [`PinholeBrown::undistort`] (and so `CameraModel::back_project`)
//!   uses.
//! - [`undistort_hybrid`]: a few FDC steps to get near, then Newton to finish.
use super::PinholeBrown;
use nalgebra::Vector2;
use rayon::prelude::*;

/// Newton inverse settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonConfig {
    /// Iteration cap. Default 20: from the observed point Newton needs 3–6 steps on the lenses
    /// tested (Camera_D corners included), so 20 only matters where the model folds over.
    pub max_iterations: u32,
    /// Stop when `|distort(p) − observed|` (normalised) is below this. Default 1e-12, i.e.
    /// ~1e-9 px at f = 1000 px: far below the 1e-4 px target, and tight enough that rays
    /// back-projected through it pass within 1e-9 m of their points at 2 m range. Each extra
    /// digit costs at most one step (quadratic convergence).
    pub tolerance: f64,
}

impl Default for NewtonConfig {
    fn default() -> Self {
        NewtonConfig {
            max_iterations: 20,
            tolerance: 1e-12,
        }
    }
}

/// Which way the paper's Algorithm 1 steps from the observed point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FdcDirection {
    /// The paper's "radial unit vector": the line from the image centre through the observed
    /// point, fixed for all steps. Exact for purely radial lenses; with tangential terms the
    /// true point lies off this line, so the residual stalls at a floor.
    Radial,
    /// Fixed direction of the first correction `p₁ − D(p₁)` (radial plus the tangential part
    /// at the observed point); also a fixed line, so also a floor.
    Initial,
    /// Re-take the direction of `p_m − D(p_m)` at every step: the 2-D fixed-point iteration
    /// `p ← observed − (D(p) − p)`, which has no floor where it converges.
    PerStep,
}

/// The paper's fast distortion correction (Algorithm 1) settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FdcConfig {
    /// Iteration cap (the paper's N, which it leaves open). Default 200: the per-step variant
    /// needs ≤ 9 on the mild lens; on Camera_D the points just inside the corners, where the
    /// contraction is slowest, use all 200, and beyond r ≈ 774 px it diverges whatever the cap.
    pub max_iterations: u32,
    /// The paper's ε on `|p'_m − p'_N|` (normalised). Default 1e-10 (~1e-7 px at f = 1000 px),
    /// three decades below the 1e-4 px target so the stopping rule is not what limits it.
    pub tolerance: f64,
    /// Default [`FdcDirection::Radial`], the paper as written.
    pub direction: FdcDirection,
}

impl Default for FdcConfig {
    fn default() -> Self {
        FdcConfig {
            max_iterations: 200,
            tolerance: 1e-10,
            direction: FdcDirection::Radial,
        }
    }
}

/// FDC steps before Newton finishes in [`undistort_hybrid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridConfig {
    /// Default 2: each FDC step costs one forward evaluation (about half a Newton step). Measured
    /// no faster than plain Newton (0.88–1.03×, docs/BENCHMARKS.md); kept for comparison.
    pub fdc_steps: u32,
    pub newton: NewtonConfig,
}

impl Default for HybridConfig {
    fn default() -> Self {
        HybridConfig {
            fdc_steps: 2,
            newton: NewtonConfig::default(),
        }
    }
}

/// One inverted point with how it got there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Undistorted {
    /// Ideal normalised coordinates (z = 1).
    pub point: Vector2<f64>,
    /// Forward evaluations of the distortion (FDC) or Newton steps taken.
    pub iterations: u32,
    /// `|distort(point) − observed|`, normalised; multiply by the focal length for pixels.
    pub residual: f64,
    /// The residual reached the tolerance.
    pub converged: bool,
}

fn finish(
    lens: &PinholeBrown,
    observed: Vector2<f64>,
    p: Vector2<f64>,
    it: u32,
    tol: f64,
) -> Undistorted {
    let residual = (lens.distort(p) - observed).norm();
    Undistorted {
        point: p,
        iterations: it,
        residual,
        converged: residual.is_finite() && residual <= tol,
    }
}

/// The paper's Algorithm 1: start by taking the observed point `p'_N` as undistorted
/// (`p₁`), step from `p₁` along a unit direction `u` by the current distortion length
/// `d_m = |p_m − D(p_m)|`, and stop when `D(p_m)` is within ε of the observation.
pub fn undistort_fdc(lens: &PinholeBrown, observed: Vector2<f64>, cfg: &FdcConfig) -> Undistorted {
    let p1 = observed;
    let first = p1 - lens.distort(p1);
    let d1 = first.norm();
    if d1 <= cfg.tolerance || !d1.is_finite() {
        return finish(lens, observed, p1, 1, cfg.tolerance);
    }
    // Which side of the observed point the undistorted one lies on is the sign of the first
    // correction's radial part; a zero radius means no radial direction, so fall back to it.
    let radial = {
        let r = observed.norm();
        let outward = if r > 0.0 { observed / r } else { first / d1 };
        if first.dot(&outward) >= 0.0 {
            outward
        } else {
            -outward
        }
    };
    let mut u = match cfg.direction {
        FdcDirection::Radial => radial,
        FdcDirection::Initial | FdcDirection::PerStep => first / d1,
    };
    let mut p = p1 + u * d1;
    let mut evaluations = 1;
    while evaluations < cfg.max_iterations {
        let correction = p - lens.distort(p);
        evaluations += 1;
        // |D(p_m) − p'_N| is the convergence test of Algorithm 1, step 4.
        let miss = (p - correction - observed).norm();
        if !miss.is_finite() {
            break;
        }
        if miss <= cfg.tolerance {
            return Undistorted {
                point: p,
                iterations: evaluations,
                residual: miss,
                converged: true,
            };
        }
        let dm = correction.norm();
        if cfg.direction == FdcDirection::PerStep && dm > 0.0 {
            u = correction / dm;
        }
        p = p1 + u * dm;
    }
    finish(lens, observed, p, evaluations, cfg.tolerance)
}

/// Newton's method on `distort(p) = observed`, started at the observed point.
pub fn undistort_newton(
    lens: &PinholeBrown,
    observed: Vector2<f64>,
    cfg: &NewtonConfig,
) -> Undistorted {
    newton_from(lens, observed, observed, 0, cfg)
}

fn newton_from(
    lens: &PinholeBrown,
    observed: Vector2<f64>,
    start: Vector2<f64>,
    spent: u32,
    cfg: &NewtonConfig,
) -> Undistorted {
    let mut p = start;
    let mut steps = spent;
    for _ in 0..cfg.max_iterations {
        let r = lens.distort(p) - observed;
        let miss = r.norm();
        if miss <= cfg.tolerance {
            return Undistorted {
                point: p,
                iterations: steps,
                residual: miss,
                converged: true,
            };
        }
        let j = lens.distort_jacobian(p);
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        // A vanishing Jacobian is where the model folds over: no unique inverse to polish to.
        if det.is_nan() || det.abs() <= 1e-12 {
            break;
        }
        p.x -= (j[1][1] * r.x - j[0][1] * r.y) / det;
        p.y -= (-j[1][0] * r.x + j[0][0] * r.y) / det;
        steps += 1;
    }
    finish(lens, observed, p, steps, cfg.tolerance)
}

/// `cfg.fdc_steps` per-step FDC iterations from the observed point, then Newton. Iterations
/// count FDC evaluations plus Newton steps.
pub fn undistort_hybrid(
    lens: &PinholeBrown,
    observed: Vector2<f64>,
    cfg: &HybridConfig,
) -> Undistorted {
    let mut p = observed;
    for _ in 0..cfg.fdc_steps {
        p = observed - (lens.distort(p) - p);
    }
    // FDC can throw a point far out where it diverges; Newton from there may not come back.
    if !(p.x.is_finite() && p.y.is_finite()) || (p - observed).norm() > observed.norm() + 1.0 {
        p = observed;
    }
    newton_from(lens, observed, p, cfg.fdc_steps, &cfg.newton)
}

/// Which inverse to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UndistortMethod {
    Fdc(FdcConfig),
    Newton(NewtonConfig),
    Hybrid(HybridConfig),
}

impl Default for UndistortMethod {
    /// Newton at full precision: the fastest of the three at 1e-9 px on both lenses measured
    /// (docs/BENCHMARKS.md); a looser Newton tolerance (1e-8) is faster still at 1e-4 px.
    fn default() -> Self {
        UndistortMethod::Newton(NewtonConfig::default())
    }
}

impl UndistortMethod {
    pub fn apply(&self, lens: &PinholeBrown, observed: Vector2<f64>) -> Undistorted {
        match self {
            UndistortMethod::Fdc(c) => undistort_fdc(lens, observed, c),
            UndistortMethod::Newton(c) => undistort_newton(lens, observed, c),
            UndistortMethod::Hybrid(c) => undistort_hybrid(lens, observed, c),
        }
    }
}

/// Ideal normalised coordinates of many pixels at once, in parallel.
pub fn undistort_points(
    lens: &PinholeBrown,
    pixels: &[Vector2<f64>],
    method: &UndistortMethod,
) -> Vec<Undistorted> {
    pixels
        .par_iter()
        .map(|px| method.apply(lens, lens.pixel_to_distorted(px.x, px.y)))
        .collect()
}

/// Whole-image undistortion: for every output pixel, the source pixel it samples.
#[derive(Debug, Clone, PartialEq)]
pub struct UndistortMap {
    pub width: u32,
    pub height: u32,
    /// Output intrinsics [fx, fy, cx, cy, skew] (the lens's own unless given).
    pub new_k: [f64; 5],
    /// Row-major source coordinates (u, v) in the distorted image; f32 keeps the table at
    /// 8 bytes/pixel with ~1e-4 px resolution at 1280 px, far below bilinear's own error.
    source: Vec<[f32; 2]>,
    lens: PinholeBrown,
}

impl UndistortMap {
    /// Builds the table by the forward model (no inversion needed): output pixel → ideal
    /// normalised point under `new_k` → distorted → source pixel under the lens's K.
    pub fn new(lens: &PinholeBrown, width: u32, height: u32, new_k: Option<[f64; 5]>) -> Self {
        let new_k = new_k.unwrap_or([lens.fx, lens.fy, lens.cx, lens.cy, lens.skew]);
        let ideal = PinholeBrown {
            fx: new_k[0],
            fy: new_k[1],
            cx: new_k[2],
            cy: new_k[3],
            skew: new_k[4],
            ..*lens
        };
        let w = width as usize;
        let mut source = vec![[0.0f32; 2]; w * height as usize];
        source
            .par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(v, row)| {
                for (u, cell) in row.iter_mut().enumerate() {
                    let p = ideal.pixel_to_distorted(u as f64, v as f64);
                    let s = lens.distorted_to_pixel(lens.distort(p));
                    *cell = [s.x as f32, s.y as f32];
                }
            });
        UndistortMap {
            width,
            height,
            new_k,
            source,
            lens: *lens,
        }
    }

    /// Source (distorted-image) coordinate sampled by output pixel (u, v).
    pub fn source_of(&self, u: u32, v: u32) -> Option<[f32; 2]> {
        (u < self.width && v < self.height)
            .then(|| self.source[v as usize * self.width as usize + u as usize])
    }

    /// Undistorts `src` (which must be the distorted image, any size; pixels that sample
    /// outside it are 0) by bilinear interpolation.
    pub fn remap_gray(&self, src: &image::GrayImage) -> image::GrayImage {
        let (sw, sh) = (src.width() as usize, src.height() as usize);
        let data = src.as_raw();
        let w = self.width as usize;
        let mut out = vec![0u8; w * self.height as usize];
        out.par_chunks_mut(w.max(1))
            .zip(self.source.par_chunks(w.max(1)))
            .for_each(|(row, map)| {
                for (o, s) in row.iter_mut().zip(map) {
                    *o = bilinear(data, sw, sh, s[0], s[1]);
                }
            });
        image::GrayImage::from_raw(self.width, self.height, out)
            .unwrap_or_else(|| image::GrayImage::new(self.width, self.height))
    }

    /// Output-image pixel coordinates of distorted-image pixels (Newton inverse), in parallel.
    pub fn undistort_points(&self, pixels: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
        let method = UndistortMethod::default();
        let [fx, fy, cx, cy, skew] = self.new_k;
        undistort_points(&self.lens, pixels, &method)
            .into_iter()
            .map(|r| Vector2::new(fx * r.point.x + skew * r.point.y + cx, fy * r.point.y + cy))
            .collect()
    }
}

fn bilinear(data: &[u8], w: usize, h: usize, x: f32, y: f32) -> u8 {
    // Only where all four neighbours exist: a half-defined border would blend in black.
    if !(x >= 0.0 && y >= 0.0) || w < 2 || h < 2 {
        return 0;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x0, y0, fx, fy) = match (x0 + 1 < w, y0 + 1 < h) {
        (true, true) => (x0, y0, x - x0 as f32, y - y0 as f32),
        // Exactly on the last column/row: sample the last pair with weight 1 on the edge.
        _ if x <= (w - 1) as f32 && y <= (h - 1) as f32 => {
            let (xa, ya) = (x0.min(w - 2), y0.min(h - 2));
            (xa, ya, x - xa as f32, y - ya as f32)
        }
        _ => return 0,
    };
    let at = |c: usize, r: usize| data[r * w + c] as f32;
    let top = at(x0, y0) + (at(x0 + 1, y0) - at(x0, y0)) * fx;
    let bottom = at(x0, y0 + 1) + (at(x0 + 1, y0 + 1) - at(x0, y0 + 1)) * fx;
    (top + (bottom - top) * fy + 0.5).clamp(0.0, 255.0) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The simulator's lens as the brief gives it (fx 1100 at 1280×960; the simulator itself
    /// uses fx = 1.2·width = 1536, a narrower field and so an easier case).
    fn mild() -> PinholeBrown {
        PinholeBrown {
            fx: 1100.0,
            fy: 1100.0,
            cx: 639.5,
            cy: 479.5,
            skew: 0.0,
            k1: -0.12,
            k2: 0.08,
            p1: 5e-4,
            p2: -3e-4,
            k3: 0.0,
        }
    }

    /// The paper's Camera_D coefficients with a plausible K: fx = fy = 1000 px at 1280×960
    /// (≈65° horizontal field), principal point at the centre.
    fn camera_d() -> PinholeBrown {
        PinholeBrown {
            fx: 1000.0,
            fy: 1000.0,
            cx: 639.5,
            cy: 479.5,
            skew: 0.0,
            k1: 0.2196,
            k2: 0.2110,
            p1: 0.0066,
            p2: -0.0095,
            k3: 0.9013,
        }
    }

    /// Every `step`-th pixel of a 1280×960 image plus the last row and column, so the four
    /// extreme corners are always in.
    fn grid(step: usize) -> Vec<Vector2<f64>> {
        let us: Vec<usize> = (0..1280).step_by(step).chain([1279]).collect();
        let vs: Vec<usize> = (0..960).step_by(step).chain([959]).collect();
        vs.iter()
            .flat_map(|&v| us.iter().map(move |&u| Vector2::new(u as f64, v as f64)))
            .collect()
    }

    struct Worst {
        error_px: f64,
        at: Vector2<f64>,
        max_iterations: u32,
        failures: usize,
    }

    /// Round trip in pixels: undistort, distort back, compare with the pixel we started from.
    fn worst_round_trip(
        lens: &PinholeBrown,
        method: &UndistortMethod,
        pixels: &[Vector2<f64>],
    ) -> Worst {
        let results = undistort_points(lens, pixels, method);
        let mut w = Worst {
            error_px: 0.0,
            at: Vector2::zeros(),
            max_iterations: 0,
            failures: 0,
        };
        for (px, r) in pixels.iter().zip(&results) {
            let back = lens.distorted_to_pixel(lens.distort(r.point));
            let e = (back - px).norm();
            let e = if e.is_finite() { e } else { f64::INFINITY };
            if e > 1e-4 {
                w.failures += 1;
            }
            if e > w.error_px || !e.is_finite() {
                w.error_px = e;
                w.at = *px;
            }
            w.max_iterations = w.max_iterations.max(r.iterations);
        }
        w
    }

    #[test]
    fn newton_meets_1e4_px_at_every_pixel_of_both_lenses() {
        let every_pixel = grid(1);
        for (name, lens, bound_it) in [("mild", mild(), 4), ("camera_d", camera_d(), 7)] {
            let w = worst_round_trip(&lens, &UndistortMethod::default(), &every_pixel);
            assert!(
                w.error_px <= 1e-8,
                "{name}: worst {} px at {:?}",
                w.error_px,
                w.at
            );
            assert!(
                w.max_iterations <= bound_it,
                "{name}: {} steps",
                w.max_iterations
            );
        }
    }

    #[test]
    fn hybrid_meets_the_target_everywhere() {
        let pixels = grid(2);
        for lens in [mild(), camera_d()] {
            let w = worst_round_trip(
                &lens,
                &UndistortMethod::Hybrid(HybridConfig::default()),
                &pixels,
            );
            assert!(w.error_px <= 1e-8, "worst {} px at {:?}", w.error_px, w.at);
        }
    }

    #[test]
    fn fdc_per_step_converges_on_the_mild_lens() {
        let cfg = FdcConfig {
            direction: FdcDirection::PerStep,
            ..FdcConfig::default()
        };
        let w = worst_round_trip(&mild(), &UndistortMethod::Fdc(cfg), &grid(4));
        assert!(w.error_px <= 1e-4, "worst {} px at {:?}", w.error_px, w.at);
        assert!(w.max_iterations <= 30, "{} iterations", w.max_iterations);
    }

    #[test]
    fn fdc_radial_stalls_off_the_radial_line_when_tangential_terms_exist() {
        // Algorithm 1 as written moves along a fixed radial line; the tangential terms put the
        // true point off it, so its round trip stops at a floor well above 1e-4 px here...
        let w = worst_round_trip(
            &mild(),
            &UndistortMethod::Fdc(FdcConfig::default()),
            &grid(8),
        );
        assert!(w.error_px > 1e-3, "worst {} px", w.error_px);
        // ...and without them it is exact.
        let radial_only = PinholeBrown {
            p1: 0.0,
            p2: 0.0,
            ..mild()
        };
        let w = worst_round_trip(
            &radial_only,
            &UndistortMethod::Fdc(FdcConfig::default()),
            &grid(8),
        );
        assert!(w.error_px <= 1e-4, "worst {} px at {:?}", w.error_px, w.at);
    }

    #[test]
    fn fdc_fails_in_camera_d_corners_where_the_distortion_slope_exceeds_one() {
        let cfg = FdcConfig {
            direction: FdcDirection::PerStep,
            ..FdcConfig::default()
        };
        let lens = camera_d();
        let corner = lens.pixel_to_distorted(0.0, 0.0);
        let r = undistort_fdc(&lens, corner, &cfg);
        assert!(!r.converged, "residual {}", r.residual);
        // The image centre region is fine.
        let near = lens.pixel_to_distorted(800.0, 600.0);
        let r = undistort_fdc(&lens, near, &cfg);
        assert!(r.converged && r.residual * lens.fx < 1e-4);
    }

    #[test]
    fn remap_turns_a_distorted_rendering_into_the_undistorted_pattern() {
        let lens = camera_d();
        let (w, h) = (640u32, 480u32);
        let lens = PinholeBrown {
            fx: 500.0,
            fy: 500.0,
            cx: 319.5,
            cy: 239.5,
            ..lens
        };
        // A smooth pattern on the ideal image plane, periods ~40 px, so bilinear sampling
        // stays within ~0.4 DN of it.
        let pattern = |x: f64, y: f64| {
            127.5
                + 100.0
                    * (x * 500.0 * std::f64::consts::TAU / 37.0).sin()
                    * (y * 500.0 * std::f64::consts::TAU / 43.0).cos()
        };
        let newton = NewtonConfig::default();
        let distorted = image::GrayImage::from_fn(w, h, |u, v| {
            let p =
                undistort_newton(&lens, lens.pixel_to_distorted(u as f64, v as f64), &newton).point;
            image::Luma([pattern(p.x, p.y).round() as u8])
        });
        let map = UndistortMap::new(&lens, w, h, None);
        let out = map.remap_gray(&distorted);
        let (mut worst, mut sum, mut n, mut worst_raw): (f64, f64, usize, f64) = (0.0, 0.0, 0, 0.0);
        for v in 0..h {
            for u in 0..w {
                let Some([su, sv]) = map.source_of(u, v) else {
                    continue;
                };
                if !(su >= 0.0 && sv >= 0.0 && su <= (w - 1) as f32 && sv <= (h - 1) as f32) {
                    continue;
                }
                let p = lens.pixel_to_distorted(u as f64, v as f64);
                let truth = pattern(p.x, p.y);
                let e = (out.get_pixel(u, v).0[0] as f64 - truth).abs();
                worst = worst.max(e);
                sum += e;
                n += 1;
                worst_raw = worst_raw.max((distorted.get_pixel(u, v).0[0] as f64 - truth).abs());
            }
        }
        assert!(n > 200_000, "only {n} valid pixels");
        assert!(
            worst <= 3.0 && sum / n as f64 <= 0.6,
            "worst {worst}, mean {}",
            sum / n as f64
        );
        // The distorted image itself is nowhere near the pattern: the remap did the work.
        assert!(worst_raw > 100.0);
    }

    #[test]
    fn map_points_agree_with_the_table() {
        let lens = mild();
        let map = UndistortMap::new(&lens, 1280, 960, Some([900.0, 900.0, 640.0, 480.0, 0.0]));
        for (u, v) in [(0u32, 0u32), (1279, 959), (100, 800), (640, 480)] {
            let Some([su, sv]) = map.source_of(u, v) else {
                panic!()
            };
            let back = map.undistort_points(&[Vector2::new(su as f64, sv as f64)])[0];
            assert!(
                (back - Vector2::new(u as f64, v as f64)).norm() < 2e-3,
                "{back} vs {u},{v}"
            );
        }
    }
}
