//! Checkerboard detection against an analytic truth: boards rendered through a pinhole + Brown
//! distortion camera (area-sampled 8×8 per pixel, Gaussian blur, uneven light, low contrast,
//! noise), compared with the exact projections of their inner corners.
use nalgebra::{Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use uwsld::calib::detect::detect_board_unrefined;
use uwsld::calib::{detect_board, BoardCorner, BoardSpec, DetectConfig, DetectOutcome};

/// A pinhole camera with OpenCV's 5-term Brown model, pixel centres at integers.
struct Camera {
    f: f64,
    cx: f64,
    cy: f64,
    /// k1, k2, p1, p2, k3.
    dist: [f64; 5],
    width: u32,
    height: u32,
}

impl Camera {
    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    fn project(&self, p: Vector3<f64>) -> [f64; 2] {
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        [self.f * xd + self.cx, self.f * yd + self.cy]
    }

    /// Normalised undistorted coordinates of pixel (u, v), by fixed-point iteration (ample for
    /// the mild distortion used here; checked against `distort` in the renderer's own test).
    fn undistort_pixel(&self, u: f64, v: f64) -> (f64, f64) {
        let xd = (u - self.cx) / self.f;
        let yd = (v - self.cy) / self.f;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (dx, dy) = self.distort(x, y);
            x -= dx - xd;
            y -= dy - yd;
        }
        (x, y)
    }
}

/// A board pose: board point (a, b, 0) maps to camera `rot * (a, b, 0) + trans`.
struct Scene {
    cam: Camera,
    rot: Rotation3<f64>,
    trans: Vector3<f64>,
    square: f64,
    /// Inner corners along board a and b.
    cols: usize,
    rows: usize,
}

impl Scene {
    /// Intensity of the board at board coordinates (a, b): inner corner (i, j) sits at
    /// (i·square, j·square); the squares extend one square beyond the outer inner corners,
    /// then a white margin half a square wide, then a mid-grey background.
    fn reflectance(&self, a: f64, b: f64) -> f64 {
        let s = self.square;
        let (min_a, max_a) = (-s, self.cols as f64 * s);
        let (min_b, max_b) = (-s, self.rows as f64 * s);
        let margin = 0.5 * s;
        if a < min_a - margin || a > max_a + margin || b < min_b - margin || b > max_b + margin {
            return 0.5;
        }
        if a < min_a || a > max_a || b < min_b || b > max_b {
            return 1.0;
        }
        let parity = ((a / s).floor() as i64 + (b / s).floor() as i64).rem_euclid(2);
        if parity == 0 {
            0.0
        } else {
            1.0
        }
    }

    fn reflectance_at_pixel(&self, u: f64, v: f64) -> f64 {
        let (x, y) = self.cam.undistort_pixel(u, v);
        let d = Vector3::new(x, y, 1.0);
        let n = self.rot * Vector3::z();
        let denom = n.dot(&d);
        if denom.abs() < 1e-12 {
            return 0.5;
        }
        let t = n.dot(&self.trans) / denom;
        if t <= 0.0 {
            return 0.5;
        }
        let local = self.rot.inverse() * (d * t - self.trans);
        self.reflectance(local.x, local.y)
    }

    /// Exact image positions of the inner corners, indexed `[j * cols + i]`.
    fn truth(&self) -> Vec<[f64; 2]> {
        let mut out = Vec::with_capacity(self.cols * self.rows);
        for j in 0..self.rows {
            for i in 0..self.cols {
                let p = self.rot
                    * Vector3::new(i as f64 * self.square, j as f64 * self.square, 0.0)
                    + self.trans;
                out.push(self.cam.project(p));
            }
        }
        out
    }

    /// Area-sampled render (8×8 samples where a pixel straddles an edge), then Gaussian blur,
    /// a multiplicative illumination gradient, dark level + contrast, and Gaussian noise.
    fn render(&self, look: &Look, seed: u64) -> image::GrayImage {
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let mut radiance = vec![0.0f64; w * h];
        const SUB: usize = 8;
        for y in 0..h {
            for x in 0..w {
                let (u, v) = (x as f64, y as f64);
                let probes = [
                    self.reflectance_at_pixel(u - 0.5, v - 0.5),
                    self.reflectance_at_pixel(u + 0.5, v - 0.5),
                    self.reflectance_at_pixel(u - 0.5, v + 0.5),
                    self.reflectance_at_pixel(u + 0.5, v + 0.5),
                    self.reflectance_at_pixel(u, v),
                ];
                // Squares are >= 8 px, so a pixel whose corners and centre agree lies inside one.
                radiance[y * w + x] = if probes.iter().all(|&p| p == probes[0]) {
                    probes[0]
                } else {
                    let mut sum = 0.0;
                    for sy in 0..SUB {
                        for sx in 0..SUB {
                            let du = (sx as f64 + 0.5) / SUB as f64 - 0.5;
                            let dv = (sy as f64 + 0.5) / SUB as f64 - 0.5;
                            sum += self.reflectance_at_pixel(u + du, v + dv);
                        }
                    }
                    sum / (SUB * SUB) as f64
                };
            }
        }
        let blurred = gaussian_blur(&radiance, w, h, look.blur_sigma);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        image::GrayImage::from_fn(w as u32, h as u32, |x, y| {
            let light = 1.0 + look.light_gradient * ((x as f64 / w as f64) - 0.5)
                - 0.5 * look.light_gradient * ((y as f64 / h as f64) - 0.5);
            let noise: f64 = rng.sample(StandardNormal);
            let value = (look.dark + look.contrast * blurred[y as usize * w + x as usize]) * light
                + look.noise_sigma * noise;
            image::Luma([value.round().clamp(0.0, 255.0) as u8])
        })
    }
}

struct Look {
    blur_sigma: f64,
    noise_sigma: f64,
    dark: f64,
    contrast: f64,
    /// Relative brightness change across the image width.
    light_gradient: f64,
}

const HARD_LOOK: Look = Look {
    blur_sigma: 0.7,
    noise_sigma: 2.0,
    dark: 70.0,
    contrast: 60.0,
    light_gradient: 0.5,
};

fn gaussian_blur(src: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let radius = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let norm: f64 = kernel.iter().sum();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut acc = 0.0;
                for (k, wk) in (-radius..=radius).zip(&kernel) {
                    let (sx, sy) = if horizontal {
                        ((x + k).clamp(0, w as i64 - 1), y)
                    } else {
                        (x, (y + k).clamp(0, h as i64 - 1))
                    };
                    acc += wk * src[(sy * w as i64 + sx) as usize];
                }
                out[(y * w as i64 + x) as usize] = acc / norm;
            }
        }
        out
    };
    pass(&pass(src, true), false)
}

/// A scene with the board centred in view at roughly `square_px` pixels per square, tilted by
/// `tilt_deg` about an axis at `axis_deg` in the board plane and turned `spin_deg` in-plane.
fn scene(
    cols: usize,
    rows: usize,
    square_px: f64,
    tilt_deg: f64,
    axis_deg: f64,
    spin_deg: f64,
) -> Scene {
    let f = 600.0;
    let square = 0.03;
    let board_w = (cols + 1) as f64 * square_px;
    let board_h = (rows + 1) as f64 * square_px;
    let side = board_w.max(board_h);
    let width = ((side * 1.45) as u32 + 40).max(160) & !1;
    let height = ((side * 1.25) as u32 + 40).max(120) & !1;
    let cam = Camera {
        f,
        cx: width as f64 / 2.0 - 0.5 + 3.3,
        cy: height as f64 / 2.0 - 0.5 - 2.1,
        dist: [-0.18, 0.06, 0.0008, -0.0006, 0.0],
        width,
        height,
    };
    let distance = f * square / square_px;
    let axis = Vector3::new(
        axis_deg.to_radians().cos(),
        axis_deg.to_radians().sin(),
        0.0,
    );
    let rot =
        Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), tilt_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::z_axis(), spin_deg.to_radians());
    let centre = Vector3::new(
        (cols - 1) as f64 * square / 2.0,
        (rows - 1) as f64 * square / 2.0,
        0.0,
    );
    let trans = Vector3::new(0.0, 0.0, distance) - rot * centre;
    Scene {
        cam,
        rot,
        trans,
        square,
        cols,
        rows,
    }
}

/// Detected (col, row) to true (i, j) for a `cols × rows` board, if the symmetry applies.
type LabelMap = fn(usize, usize, usize, usize) -> Option<(usize, usize)>;

/// Match detected corners to the truth by label, after finding which of the board's symmetries
/// the detector's labelling is. Panics if the labels are not one consistent symmetry.
fn errors_by_label(
    corners: &[BoardCorner],
    truth: &[[f64; 2]],
    cols: usize,
    rows: usize,
) -> Vec<f64> {
    let maps: [LabelMap; 4] = [
        |c, r, _, _| Some((c, r)),
        |c, r, cols, rows| Some((cols - 1 - c, rows - 1 - r)),
        // Square boards may also be labelled a quarter turn round.
        |c, r, cols, rows| (cols == rows).then(|| (r, cols - 1 - c)),
        |c, r, cols, rows| (cols == rows).then(|| (rows - 1 - r, c)),
    ];
    for map in maps {
        let errs: Option<Vec<f64>> = corners
            .iter()
            .map(|k| {
                let (i, j) = map(k.col, k.row, cols, rows)?;
                let t = truth[j * cols + i];
                let e = (k.px[0] - t[0]).hypot(k.px[1] - t[1]);
                (e < 1.0).then_some(e)
            })
            .collect();
        if let Some(errs) = errs {
            return errs;
        }
    }
    panic!("detected labels are not a symmetry of the true labels");
}

fn rms(errs: &[f64]) -> f64 {
    (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt()
}

#[test]
fn renderer_undistortion_inverts_the_distortion() {
    let s = scene(9, 6, 20.0, 0.0, 0.0, 0.0);
    for &(u, v) in &[(0.0, 0.0), (300.0, 10.0), (17.0, 250.0)] {
        let (x, y) = s.cam.undistort_pixel(u, v);
        let back = s.cam.project(Vector3::new(x, y, 1.0));
        assert!((back[0] - u).abs() < 1e-9 && (back[1] - v).abs() < 1e-9);
    }
}

#[test]
fn refined_corners_match_exact_projections_across_tilts_and_square_sizes() {
    // (square px, tilt deg, tilt axis deg, in-plane spin deg)
    let cases = [
        (8.0, 0.0, 0.0, 3.0),
        (12.0, 25.0, 30.0, -8.0),
        (16.0, 50.0, 90.0, 5.0),
        (24.0, 40.0, 10.0, 20.0),
        (40.0, 15.0, 60.0, -4.0),
        (30.0, 50.0, 135.0, 12.0),
    ];
    let spec = BoardSpec {
        cols: 9,
        rows: 6,
        square_m: 0.03,
    };
    let cfg = DetectConfig::default();
    let (mut all_refined, mut all_raw) = (Vec::new(), Vec::new());
    for (k, &(square_px, tilt, axis, spin)) in cases.iter().enumerate() {
        let s = scene(spec.cols, spec.rows, square_px, tilt, axis, spin);
        let img = s.render(&HARD_LOOK, 100 + k as u64);
        let truth = s.truth();
        let DetectOutcome::Found(det) = detect_board(&img, &spec, &cfg) else {
            panic!("no board: square {square_px} px, tilt {tilt} deg");
        };
        assert!(
            det.complete,
            "incomplete board: square {square_px} px, tilt {tilt} deg"
        );
        let refined = errors_by_label(&det.corners, &truth, spec.cols, spec.rows);
        let raw_corners = detect_board_unrefined(&img, &spec, &cfg).expect("raw board");
        let raw = errors_by_label(&raw_corners, &truth, spec.cols, spec.rows);
        eprintln!(
            "square {square_px:4.0} px tilt {tilt:3.0} deg ({}x{} px): refined RMS {:.4} px (max {:.4}), raw RMS {:.4} px, cell {:.1} px",
            img.width(),
            img.height(),
            rms(&refined),
            refined.iter().cloned().fold(0.0, f64::max),
            rms(&raw),
            det.cell_px
        );
        all_refined.extend(refined);
        all_raw.extend(raw);
    }
    let (refined_rms, raw_rms) = (rms(&all_refined), rms(&all_raw));
    eprintln!("all views: refined RMS {refined_rms:.4} px, raw finder RMS {raw_rms:.4} px");
    assert!(
        refined_rms <= 0.05,
        "refined RMS {refined_rms:.4} px > 0.05 px"
    );
}

#[test]
fn symmetric_board_labels_start_nearest_the_top_left_in_every_turn() {
    let spec = BoardSpec {
        cols: 7,
        rows: 7,
        square_m: 0.03,
    };
    let cfg = DetectConfig::default();
    for (k, spin) in [7.0, 97.0, 187.0, 277.0, -30.0].into_iter().enumerate() {
        let s = scene(7, 7, 14.0, 20.0, 45.0, spin);
        let img = s.render(&HARD_LOOK, 200 + k as u64);
        let truth = s.truth();
        let DetectOutcome::Found(det) = detect_board(&img, &spec, &cfg) else {
            panic!("no board at spin {spin} deg");
        };
        assert!(det.complete, "spin {spin}");
        // Independent of the labelling code: the true outer corner closest to the image origin.
        let extremes = [truth[0], truth[6], truth[42], truth[48]];
        let nearest = extremes
            .iter()
            .min_by(|a, b| a[0].hypot(a[1]).total_cmp(&b[0].hypot(b[1])))
            .copied()
            .unwrap();
        let first = det
            .corners
            .iter()
            .find(|c| c.col == 0 && c.row == 0)
            .unwrap();
        assert!(
            (first.px[0] - nearest[0]).hypot(first.px[1] - nearest[1]) < 0.5,
            "spin {spin}: corner (0,0) at {:?}, expected {nearest:?}",
            first.px
        );
        // Right-handed: +col then +row turn clockwise on screen (image y down).
        let at = |c: usize, r: usize| {
            det.corners
                .iter()
                .find(|k| k.col == c && k.row == r)
                .unwrap()
                .px
        };
        let (o, a, b) = (at(0, 0), at(6, 0), at(0, 6));
        let cross = (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
        assert!(cross > 0.0, "spin {spin}: left-handed labels");
        errors_by_label(&det.corners, &truth, 7, 7);
    }
}

#[test]
fn board_cut_by_the_image_edge_is_never_reported_with_shifted_labels() {
    let spec = BoardSpec {
        cols: 9,
        rows: 6,
        square_m: 0.03,
    };
    let cfg = DetectConfig::default();
    // Shift the board right until its last column of inner corners leaves the image.
    let mut s = scene(9, 6, 20.0, 10.0, 30.0, 0.0);
    let shift_px = s.cam.width as f64 / 2.0 - 4.0 * 20.0 + 8.0;
    s.trans.x += shift_px * s.trans.z / s.cam.f;
    let img = s.render(&HARD_LOOK, 300);
    let truth = s.truth();
    let inside = truth
        .iter()
        .filter(|p| p[0] >= 0.0 && p[0] <= s.cam.width as f64 - 1.0)
        .count();
    assert!(
        inside < truth.len() && inside >= 36,
        "scene is not cut as intended: {inside}"
    );
    match detect_board(&img, &spec, &cfg) {
        // Labels could only be proved if the board were whole; if found, they must be exact.
        DetectOutcome::Found(det) => {
            for c in &det.corners {
                let t = truth[c.row * 9 + c.col];
                assert!(
                    (c.px[0] - t[0]).hypot(c.px[1] - t[1]) < 0.5,
                    "shifted label {c:?}"
                );
            }
        }
        DetectOutcome::NotFound { seen_grid } => {
            eprintln!("cut board: not found, seen grid {seen_grid:?}");
            assert!(matches!(seen_grid, Some((c, 6)) if c < 9), "{seen_grid:?}");
        }
    }
}
