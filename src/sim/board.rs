//! Calibration views: a checkerboard in water seen through the exact flat port, as a diver
//! holds it in front of the camera before a dive (varied tilt, roll and distance, a lamp beam,
//! backscatter, blur, shot and read noise), plus board views lit by the laser sheet for the
//! light-plane calibration. Everything comes from the simulator's own optics.
//!
//! Rendering: the exact water ray of every pixel *corner* (half-integer pixel coordinates; pixel
//! centres are integers as in OpenCV) is traced once per camera; per view each corner ray meets
//! the board plane, and a pixel whose four corners do not lie in one convex region of the board
//! (one square, one piece of the white border, one piece of open water) or that lies near the
//! laser sheet is integrated with N×N stratified jittered subsamples whose board coordinates are
//! interpolated bilinearly between the corner hits. Over one pixel the pixel → board map is
//! smooth to well under 1e-3 px (its curvature scale is the focal length), so the interpolation
//! adds no visible error while the subsamples cost no ray tracing.
//!
//! Files (in `DIR/calib/`): `board.json`, `port.json`, `view_NN.png`, `laser_NN.png`,
//! `laser_NN_board.png` and `corners_truth.json` ([`CalibTruth`]). A rotating laser's session
//! (several servo angles, `calib.laser_angles_deg`) adds `angles.csv` (the encoder reading of
//! each laser view) and `laser_session.mcap` (the same views as a calibration log with the
//! servo's JointState, [`laser_session`]).
use nalgebra::{Matrix3, Point3, Rotation3, Unit, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use super::config::{CalibViewsConfig, ScenarioConfig};
use super::noise;
use super::optics::CameraModel;
use super::render::LaserSheet;
use crate::error::{Error, Result};

pub const CALIB_TRUTH_FORMAT: &str = "uwsld-calib-views/1";

pub const PIXEL_CONVENTION: &str = "the centre of the top-left pixel is (0, 0) (OpenCV)";

/// `board.json`: inner corners as OpenCV counts them, square side in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoardSpec {
    pub cols: u32,
    pub rows: u32,
    pub square_m: f64,
}

impl BoardSpec {
    pub fn from_config(c: &CalibViewsConfig) -> BoardSpec {
        BoardSpec {
            cols: c.board_cols,
            rows: c.board_rows,
            square_m: c.square_m,
        }
    }

    /// Inner corner (col, row) at (col·S, row·S, 0) in the board frame.
    pub fn object_point(&self, col: u32, row: u32) -> [f64; 3] {
        [col as f64 * self.square_m, row as f64 * self.square_m, 0.0]
    }

    /// The squares' extent [x0, x1, y0, y1]: one square beyond the outer inner corners.
    pub fn squares_rect(&self) -> [f64; 4] {
        let s = self.square_m;
        [-s, self.cols as f64 * s, -s, self.rows as f64 * s]
    }

    fn centre(&self) -> Vector3<f64> {
        let s = self.square_m;
        Vector3::new(
            0.5 * (self.cols as f64 - 1.0) * s,
            0.5 * (self.rows as f64 - 1.0) * s,
            0.0,
        )
    }

    /// Square (i, j), i in 0..=cols, j in 0..=rows, counted from the square beyond corner (0, 0):
    /// square (0, 0) is black, so the squares at the col = 0 end are black and at the other end
    /// white (the board is not 180°-symmetric when cols and rows differ in parity).
    pub fn square_is_black(i: u32, j: u32) -> bool {
        (i + j) % 2 == 0
    }
}

/// Board → camera: x_cam = R x_board + t.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoardPose {
    /// Row-major 3×3.
    #[serde(rename = "R")]
    pub r: [f64; 9],
    /// Metres.
    pub t: [f64; 3],
}

impl BoardPose {
    fn new(r: &Matrix3<f64>, t: &Vector3<f64>) -> BoardPose {
        let mut m = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                m[3 * i + j] = r[(i, j)];
            }
        }
        BoardPose {
            r: m,
            t: (*t).into(),
        }
    }

    pub fn rotation(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.r)
    }

    pub fn translation(&self) -> Vector3<f64> {
        Vector3::from(self.t)
    }

    /// A board point (board frame, m) in the camera frame.
    pub fn to_camera(&self, p: &[f64; 3]) -> Point3<f64> {
        Point3::from(self.rotation() * Vector3::from(*p) + self.translation())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CornerTruth {
    pub col: u32,
    pub row: u32,
    /// (col·S, row·S, 0), m.
    pub object: [f64; 3],
    /// Exact projection (port + distortion + K), pixels; `None` if the port cannot see it.
    pub pixel: Option<[f64; 2]>,
    /// 0 ≤ u ≤ width − 1 and 0 ≤ v ≤ height − 1.
    pub inside: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ViewKind {
    /// The whole board in view.
    Board,
    /// Part of the board outside the frame.
    Partial,
    /// Open water, no board.
    Empty,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewTruth {
    pub name: String,
    pub kind: ViewKind,
    pub pose: Option<BoardPose>,
    /// Row by row (row-major over (col, row)); empty when there is no board.
    pub corners: Vec<CornerTruth>,
    pub corners_inside: usize,
    /// Board tilt (normal against the optical axis), degrees.
    pub tilt_deg: Option<f64>,
    /// Gaussian blur σ of this view, px.
    pub blur_px: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaserViewTruth {
    /// Laser on, ambient light dimmed.
    pub name: String,
    /// Same pose, laser off, normal light.
    pub board_image: String,
    pub pose: BoardPose,
    pub corners: Vec<CornerTruth>,
    pub corners_inside: usize,
    pub tilt_deg: f64,
    /// The true sheet angle φ, rad.
    pub servo_angle_rad: f64,
    /// The encoder reading angles.csv gives for this view (φ − zero offset, noisy and
    /// quantised, averaged at rest); absent in a fixed-laser session.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo_reading_rad: Option<f64>,
    /// The sheet's centre plane a x + b y + c z + d = 0, camera frame (as in calib.json).
    pub laser_plane: [f64; 4],
    /// Ends of the stripe's centre line across the squares, board frame (x, y), m.
    pub stripe_board_m: [[f64; 2]; 2],
    /// Gaussian blur σ of both images, px.
    pub blur_px: f64,
}

/// `corners_truth.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibTruth {
    pub format: String,
    pub scenario: String,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    pub pixel_convention: String,
    pub board: BoardSpec,
    pub views: Vec<ViewTruth>,
    pub laser_views: Vec<LaserViewTruth>,
}

impl CalibTruth {
    pub fn load(path: &Path) -> Result<CalibTruth> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let t: CalibTruth = serde_json::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a calibration-views truth: {e}")))?;
        if t.format != CALIB_TRUTH_FORMAT {
            return Err(Error::input(
                path,
                format!("format \"{}\", expected \"{CALIB_TRUTH_FORMAT}\"", t.format),
            ));
        }
        Ok(t)
    }
}

/// Everything one image shows, before rendering.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewScene {
    pub pose: Option<BoardPose>,
    pub black_albedo: f64,
    pub white_albedo: f64,
    /// Lamp position and unit beam axis, camera frame.
    pub lamp_pos: Vector3<f64>,
    pub lamp_axis: Vector3<f64>,
    pub lamp_width_rad: f64,
    pub diffuse_fraction: f64,
    /// Exposure: a white square at the board centre reads this before vignetting, DN.
    pub white_dn: f64,
    /// Backscatter veil at infinite range, DN.
    pub backscatter_dn: f64,
    /// The laser sheet when it is on, and the stripe's peak on white at the stripe's middle, DN.
    pub laser: Option<(LaserSheet, f64)>,
    pub blur_px: f64,
    pub jitter_seed: u64,
}

/// One pixel corner's exact water ray (NaN origin where the camera model has none).
#[derive(Debug, Clone, Copy)]
struct CornerRay {
    o: Vector3<f64>,
    d: Vector3<f64>,
    /// cos⁴ of the in-air angle: natural vignetting.
    vignette: f64,
}

/// The lamp's beam profile at angle θ off its axis, given cos θ: exp(−(1 − cos θ)/w²), which is
/// the Gaussian exp(−θ²/2w²) near the axis without an arc cosine per pixel.
#[inline]
fn lamp_beam(v: &ViewScene, cos_angle: f64) -> f64 {
    (-(1.0 - cos_angle) / (v.lamp_width_rad * v.lamp_width_rad)).exp()
}

/// Renders calibration images of one camera.
pub struct ViewRenderer {
    cam: CameraModel,
    board: BoardSpec,
    border_m: f64,
    atten: f64,
    read_noise: f64,
    gain: f64,
    supersample: usize,
    rays: Vec<CornerRay>,
}

/// The per-view quantities the pixel loop needs.
struct Prepared<'a> {
    v: &'a ViewScene,
    r: Matrix3<f64>,
    rt: Matrix3<f64>,
    t: Vector3<f64>,
    /// Board normal (board z, pointing away from the camera).
    n: Vector3<f64>,
    exposure: f64,
    lamp_ref_m: f64,
    /// Signed distance to the sheet as a·x + b·y + c over board coordinates.
    sheet: Option<PreparedSheet>,
}

struct PreparedSheet {
    abc: [f64; 3],
    emitter: Vector3<f64>,
    sheet: LaserSheet,
    level: f64,
}

/// A region of the board plane that is convex, so a pixel whose four corners fall in one
/// region lies wholly inside it.
type Region = i32;
const BORDER_MIN: Region = -4;

impl ViewRenderer {
    pub fn new(cfg: &ScenarioConfig, cam: CameraModel) -> ViewRenderer {
        use rayon::prelude::*;
        let (w, h) = (cam.width as usize, cam.height as usize);
        let rows: Vec<Vec<CornerRay>> = (0..=h)
            .into_par_iter()
            .map(|j| {
                (0..=w)
                    .map(|i| {
                        let (u, v) = (i as f64 - 0.5, j as f64 - 0.5);
                        let traced = cam
                            .pixel_air_dir(u, v)
                            .and_then(|a| cam.port.trace(&a).map(|t| (a, t)));
                        match traced {
                            Some((a, t)) => CornerRay {
                                o: t.outer_point.coords,
                                d: t.water_dir,
                                vignette: a.z.powi(4),
                            },
                            None => CornerRay {
                                o: Vector3::repeat(f64::NAN),
                                d: Vector3::repeat(f64::NAN),
                                vignette: 0.0,
                            },
                        }
                    })
                    .collect()
            })
            .collect();
        let c = &cfg.calib;
        ViewRenderer {
            board: BoardSpec::from_config(c),
            border_m: c.border_squares * c.square_m,
            atten: cfg.water.attenuation_per_m,
            read_noise: cfg.camera.read_noise_dn,
            gain: cfg.camera.gain_dn_per_electron,
            supersample: c.supersample.max(1) as usize,
            rays: rows.concat(),
            cam,
        }
    }

    pub fn camera(&self) -> &CameraModel {
        &self.cam
    }

    pub fn board(&self) -> &BoardSpec {
        &self.board
    }

    fn region(&self, x: f64, y: f64) -> Region {
        let [x0, x1, y0, y1] = self.board.squares_rect();
        let m = self.border_m;
        // Open water and the border split into four convex pieces each.
        if x < x0 - m {
            -5
        } else if x > x1 + m {
            -6
        } else if y < y0 - m {
            -7
        } else if y > y1 + m {
            -8
        } else if x < x0 {
            -1
        } else if x > x1 {
            -2
        } else if y < y0 {
            -3
        } else if y > y1 {
            -4
        } else {
            let s = self.board.square_m;
            let i = (((x - x0) / s) as u32).min(self.board.cols);
            let j = (((y - y0) / s) as u32).min(self.board.rows);
            (j * (self.board.cols + 1) + i) as Region
        }
    }

    /// Albedo of a region; `None` for open water.
    fn albedo(&self, region: Region, v: &ViewScene) -> Option<f64> {
        if region < BORDER_MIN {
            return None;
        }
        if region < 0 {
            return Some(v.white_albedo);
        }
        let n = self.board.cols + 1;
        let (i, j) = (region as u32 % n, region as u32 / n);
        Some(if BoardSpec::square_is_black(i, j) {
            v.black_albedo
        } else {
            v.white_albedo
        })
    }

    /// Relative irradiance at a board point (camera frame): diffuse light plus the lamp's beam
    /// with its angular falloff, incidence, inverse square and attenuation.
    fn irradiance(&self, v: &ViewScene, p: &Vector3<f64>, n: &Vector3<f64>, r_ref: f64) -> f64 {
        let l = p - v.lamp_pos;
        let r = l.norm();
        let spot = lamp_beam(v, l.dot(&v.lamp_axis) / r);
        let incidence = (n.dot(&l) / r).max(0.0);
        v.diffuse_fraction
            + (1.0 - v.diffuse_fraction)
                * spot
                * incidence
                * (r_ref / r).powi(2)
                * (-self.atten * (r - r_ref)).exp()
    }

    /// Backscatter veil at infinite range along a water ray: brighter inside the lamp's beam.
    fn veil(&self, v: &ViewScene, d: &Vector3<f64>) -> f64 {
        v.backscatter_dn * (0.75 + 0.25 * lamp_beam(v, d.dot(&v.lamp_axis)))
    }

    fn prepare<'a>(&self, v: &'a ViewScene) -> Option<Prepared<'a>> {
        let pose = v.pose.as_ref()?;
        let r = pose.rotation();
        let t = pose.translation();
        let n = r.column(2).into_owned();
        let centre = r * self.board.centre() + t;
        let lamp_ref_m = (centre - v.lamp_pos).norm();
        let att = (-self.atten * centre.norm()).exp();
        let veil = self.veil(v, &centre.normalize()) * (1.0 - att);
        let e_c = self.irradiance(v, &centre, &n, lamp_ref_m);
        let exposure = ((v.white_dn - veil).max(1.0)) / (v.white_albedo * e_c * att).max(1e-12);
        let sheet = v.laser.map(|(sheet, peak)| {
            let sn = sheet.normal;
            let abc = [
                sn.dot(&r.column(0)),
                sn.dot(&r.column(1)),
                sn.dot(&(t - sheet.emitter.coords)),
            ];
            let emitter = sheet.emitter.coords;
            // Stripe peak on white at the point of the stripe nearest the board centre.
            let c0 = self.board.centre();
            let g2 = abc[0] * abc[0] + abc[1] * abc[1];
            let s = (abc[0] * c0.x + abc[1] * c0.y + abc[2]) / g2.max(1e-300);
            let q = r * Vector3::new(c0.x - s * abc[0], c0.y - s * abc[1], 0.0) + t;
            let lv = emitter - q;
            let r_l = lv.norm();
            let cos_l = (-n.dot(&lv) / r_l).max(1e-3);
            let att_q = (-self.atten * q.norm()).exp();
            let ambient =
                exposure * v.white_albedo * self.irradiance(v, &q, &n, lamp_ref_m) * att_q
                    + self.veil(v, &q.normalize()) * (1.0 - att_q);
            let per_level = v.white_albedo
                * cos_l
                * (sheet.sigma_ref_range_m / r_l).powi(2)
                * (-self.atten * r_l).exp()
                * att_q;
            PreparedSheet {
                abc,
                emitter,
                sheet,
                level: (peak - ambient).max(10.0) / per_level.max(1e-12),
            }
        });
        Some(Prepared {
            v,
            rt: r.transpose(),
            r,
            t,
            n,
            exposure,
            lamp_ref_m,
            sheet,
        })
    }

    /// Board coordinates (x, y) and ray length of a pixel corner's hit; NaN when it misses.
    #[inline]
    fn hit(&self, p: &Prepared, ray: &CornerRay) -> [f64; 3] {
        let nan = [f64::NAN; 3];
        if !ray.o.x.is_finite() {
            return nan;
        }
        let denom = p.n.dot(&ray.d);
        if denom.abs() < 1e-12 {
            return nan;
        }
        let s = p.n.dot(&(p.t - ray.o)) / denom;
        if s <= 0.0 {
            return nan;
        }
        let q = p.rt * (ray.o + ray.d * s - p.t);
        [q.x, q.y, s]
    }

    /// Expected image (DN, before noise), blur included.
    pub fn radiance(&self, v: &ViewScene) -> Vec<f32> {
        use rayon::prelude::*;
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let prepared = self.prepare(v);
        let mut img = vec![0.0f32; w * h];
        img.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            let top = &self.rays[y * (w + 1)..(y + 1) * (w + 1)];
            let bottom = &self.rays[(y + 1) * (w + 1)..(y + 2) * (w + 1)];
            match &prepared {
                Some(p) => self.board_row(p, y, top, bottom, row),
                None => {
                    for (x, out) in row.iter_mut().enumerate() {
                        let c = [&top[x], &top[x + 1], &bottom[x], &bottom[x + 1]];
                        let d = c.iter().fold(Vector3::zeros(), |a, r| a + r.d);
                        let vig = c.iter().map(|r| r.vignette).sum::<f64>() * 0.25;
                        *out = if d.x.is_finite() {
                            (self.veil(v, &d.normalize()) * vig) as f32
                        } else {
                            0.0
                        };
                    }
                }
            }
        });
        super::render::blur(&mut img, w, h, v.blur_px);
        img
    }

    fn board_row(
        &self,
        p: &Prepared,
        y: usize,
        top: &[CornerRay],
        bottom: &[CornerRay],
        out: &mut [f32],
    ) {
        let v = p.v;
        let w = out.len();
        let hits_top: Vec<[f64; 3]> = top.iter().map(|r| self.hit(p, r)).collect();
        let hits_bottom: Vec<[f64; 3]> = bottom.iter().map(|r| self.hit(p, r)).collect();
        let n_ss = self.supersample;
        let inv_n = 1.0 / n_ss as f64;
        for x in 0..w {
            let rays = [&top[x], &top[x + 1], &bottom[x], &bottom[x + 1]];
            let vig = rays.iter().map(|r| r.vignette).sum::<f64>() * 0.25;
            let dir = rays.iter().fold(Vector3::zeros(), |a, r| a + r.d);
            if !dir.x.is_finite() {
                out[x] = 0.0;
                continue;
            }
            let veil_inf = self.veil(v, &dir.normalize());
            // Corners in the order top-left, top-right, bottom-left, bottom-right.
            let c = [
                hits_top[x],
                hits_top[x + 1],
                hits_bottom[x],
                hits_bottom[x + 1],
            ];
            if c.iter().any(|q| !q[0].is_finite()) {
                out[x] = (veil_inf * vig) as f32;
                continue;
            }
            let regions = c.map(|q| self.region(q[0], q[1]));
            let uniform = regions.iter().all(|&r| r == regions[0]);
            let mean = |k: usize| 0.25 * (c[0][k] + c[1][k] + c[2][k] + c[3][k]);
            let (bx, by, range) = (mean(0), mean(1), mean(2));
            if uniform && regions[0] < BORDER_MIN {
                // Open water the whole pixel: the laser only lights surfaces here.
                out[x] = (veil_inf * vig) as f32;
                continue;
            }
            let pc = p.r * Vector3::new(bx, by, 0.0) + p.t;
            let att = (-self.atten * range).exp();
            let ambient = p.exposure * self.irradiance(v, &pc, &p.n, p.lamp_ref_m) * att;
            let veil = veil_inf * (1.0 - att);
            // Laser: gain per unit albedo at the pixel centre, and whether the pixel is near
            // the sheet (the signed distance is affine on the board, so the corners bound it).
            let mut laser = None;
            if let Some(s) = &p.sheet {
                let dist = |q: &[f64; 3]| s.abc[0] * q[0] + s.abc[1] * q[1] + s.abc[2];
                let lv = s.emitter - pc;
                let r_l = lv.norm();
                let sigma = s.sheet.sigma_at(r_l);
                let ds: Vec<f64> = c.iter().map(dist).collect();
                let lo = ds.iter().cloned().fold(f64::INFINITY, f64::min);
                let hi = ds.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let near = lo < 6.0 * sigma && hi > -6.0 * sigma;
                let cos_l = -p.n.dot(&lv) / r_l;
                if near && cos_l > 0.0 {
                    let gain = s.level
                        * cos_l
                        * (s.sheet.sigma_ref_range_m / r_l).powi(2)
                        * (-self.atten * r_l).exp()
                        * att;
                    laser = Some((s.abc, sigma, gain));
                }
            }
            let shade = |region: Region, q: (f64, f64)| -> f64 {
                match self.albedo(region, v) {
                    None => veil_inf,
                    Some(a) => {
                        let mut l = a * ambient + veil;
                        if let Some((abc, sigma, gain)) = laser {
                            let d = abc[0] * q.0 + abc[1] * q.1 + abc[2];
                            l += a * gain * (-0.5 * (d / sigma).powi(2)).exp();
                        }
                        l
                    }
                }
            };
            let value = if uniform && laser.is_none() {
                shade(regions[0], (bx, by))
            } else {
                let pixel_key = noise::splitmix64(v.jitter_seed ^ ((y * w + x) as u64));
                let mut sum = 0.0;
                for j in 0..n_ss {
                    for i in 0..n_ss {
                        let hsh = noise::splitmix64(pixel_key ^ ((j * n_ss + i) as u64));
                        let ju = (hsh & 0xFFFF_FFFF) as f64 * (1.0 / 4_294_967_296.0);
                        let jv = (hsh >> 32) as f64 * (1.0 / 4_294_967_296.0);
                        let fu = (i as f64 + ju) * inv_n;
                        let fv = (j as f64 + jv) * inv_n;
                        let bil = |k: usize| {
                            (c[0][k] * (1.0 - fu) + c[1][k] * fu) * (1.0 - fv)
                                + (c[2][k] * (1.0 - fu) + c[3][k] * fu) * fv
                        };
                        let (qx, qy) = (bil(0), bil(1));
                        sum += shade(self.region(qx, qy), (qx, qy));
                    }
                }
                sum * inv_n * inv_n
            };
            out[x] = (value * vig) as f32;
        }
    }

    /// One mono8 image: expected image plus shot and read noise.
    pub fn render(&self, v: &ViewScene, noise_seed: u64) -> Vec<u8> {
        use rayon::prelude::*;
        let w = self.cam.width as usize;
        let img = self.radiance(v);
        let read2 = self.read_noise * self.read_noise;
        let mut out = vec![0u8; img.len()];
        // One generator per row keeps the bytes independent of the thread count.
        out.par_chunks_mut(w)
            .zip(img.par_chunks(w))
            .enumerate()
            .for_each(|(y, (o, row))| {
                let mut rng = noise::rng_for(noise_seed, noise::stream::CALIB_NOISE, y as u64);
                for (q, &x) in o.iter_mut().zip(row) {
                    let x = x as f64;
                    let sd = (self.gain * x.max(0.0) + read2).sqrt();
                    let z: f64 = rng.sample(StandardNormal);
                    *q = (x + sd * z).round().clamp(0.0, 255.0) as u8;
                }
            });
        out
    }

    /// Exact projection of every inner corner (row by row).
    pub fn corner_truth(&self, pose: &BoardPose) -> Vec<CornerTruth> {
        corner_truth(&self.cam, &self.board, pose)
    }
}

/// Exact projection of every inner corner (row by row): port, distortion and K forward.
pub fn corner_truth(cam: &CameraModel, board: &BoardSpec, pose: &BoardPose) -> Vec<CornerTruth> {
    let (w, h) = (cam.width as f64, cam.height as f64);
    let mut out = Vec::with_capacity((board.cols * board.rows) as usize);
    for row in 0..board.rows {
        for col in 0..board.cols {
            let object = board.object_point(col, row);
            let pixel = cam.project(&pose.to_camera(&object)).map(|(u, v)| [u, v]);
            let inside = pixel
                .is_some_and(|[u, v]| (0.0..=w - 1.0).contains(&u) && (0.0..=h - 1.0).contains(&v));
            out.push(CornerTruth {
                col,
                row,
                object,
                pixel,
                inside,
            });
        }
    }
    out
}

/// What the pose search asks of a board placement.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Placement {
    Whole,
    /// Pushed out of the frame across side 0 left, 1 right, 2 top, 3 bottom by this share of
    /// the board's size in the image.
    Partial(usize, f64),
}

struct PoseSearch<'a> {
    cam: &'a CameraModel,
    board: BoardSpec,
    cfg: &'a CalibViewsConfig,
    outline: Vec<[f64; 3]>,
    /// The configured spacing and margin, scaled down where the image is too small for the
    /// board to meet them (a user's `--width 64`), so such a camera still gets its views.
    min_spacing_px: f64,
    margin_px: f64,
}

/// Pixel extents of a placed board [u_min, u_max, v_min, v_max].
type Extent = [f64; 4];

impl<'a> PoseSearch<'a> {
    fn new(cam: &'a CameraModel, cfg: &'a CalibViewsConfig, relax: f64) -> PoseSearch<'a> {
        let board = BoardSpec::from_config(cfg);
        let [x0, x1, y0, y1] = board.squares_rect();
        let k = 16;
        let mut outline = Vec::with_capacity(4 * k);
        for i in 0..k {
            let f = i as f64 / k as f64;
            outline.push([x0 + f * (x1 - x0), y0, 0.0]);
            outline.push([x1, y0 + f * (y1 - y0), 0.0]);
            outline.push([x1 - f * (x1 - x0), y1, 0.0]);
            outline.push([x0, y1 - f * (y1 - y0), 0.0]);
        }
        PoseSearch {
            cam,
            board,
            cfg,
            outline,
            min_spacing_px: cfg.min_corner_spacing_px * relax,
            margin_px: cfg.edge_margin_px * relax,
        }
    }

    fn size(&self) -> (f64, f64) {
        (self.cam.width as f64, self.cam.height as f64)
    }

    fn extent(&self, pose: &BoardPose) -> Option<Extent> {
        let mut e = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in &self.outline {
            let (u, v) = self.cam.project(&pose.to_camera(p))?;
            e = [e[0].min(u), e[1].max(u), e[2].min(v), e[3].max(v)];
        }
        Some(e)
    }

    fn fill(&self, e: &Extent) -> f64 {
        let (w, h) = self.size();
        ((e[1] - e[0]) / w).max((e[3] - e[2]) / h)
    }

    /// Board centre on the water ray of pixel (u, v) at camera depth z.
    fn place(&self, r: &Matrix3<f64>, z: f64, u: f64, v: f64) -> Option<BoardPose> {
        let ray = self.cam.pixel_ray(u, v)?;
        if ray.dir.z <= 1e-6 {
            return None;
        }
        let s = (z - ray.origin.z) / ray.dir.z;
        let centre = ray.origin.coords + ray.dir * s;
        Some(BoardPose::new(r, &(centre - r * self.board.centre())))
    }

    fn min_spacing(&self, pose: &BoardPose) -> Option<f64> {
        let (c, r) = (self.board.cols, self.board.rows);
        let mut px = Vec::with_capacity((c * r) as usize);
        for row in 0..r {
            for col in 0..c {
                px.push(
                    self.cam
                        .project(&pose.to_camera(&self.board.object_point(col, row)))?,
                );
            }
        }
        let at = |col: u32, row: u32| px[(row * c + col) as usize];
        let dist = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).hypot(a.1 - b.1);
        let mut m = f64::INFINITY;
        for row in 0..r {
            for col in 0..c {
                if col + 1 < c {
                    m = m.min(dist(at(col, row), at(col + 1, row)));
                }
                if row + 1 < r {
                    m = m.min(dist(at(col, row), at(col, row + 1)));
                }
            }
        }
        Some(m)
    }

    fn corners_inside(&self, pose: &BoardPose) -> usize {
        let (w, h) = self.size();
        let mut n = 0;
        for row in 0..self.board.rows {
            for col in 0..self.board.cols {
                let p = self
                    .cam
                    .project(&pose.to_camera(&self.board.object_point(col, row)));
                if p.is_some_and(|(u, v)| {
                    (0.0..=w - 1.0).contains(&u) && (0.0..=h - 1.0).contains(&v)
                }) {
                    n += 1;
                }
            }
        }
        n
    }

    /// A board at this orientation filling `fill` of the view, placed as asked; `u01`, `v01`
    /// choose where in the allowed range the centre goes. `None` when it cannot be placed.
    fn pose(
        &self,
        r: &Matrix3<f64>,
        fill: f64,
        placement: Placement,
        u01: f64,
        v01: f64,
        v_target: Option<f64>,
    ) -> Option<BoardPose> {
        let (w, h) = self.size();
        let (uc, vc) = (self.cam.k.cx, self.cam.k.cy);
        // Size scales as 1/depth: a few fixed-point steps from a pinhole-in-water guess.
        let width_m = (self.board.cols + 1) as f64 * self.board.square_m;
        let mut z = self.cam.k.fx * self.cam.port.n_water * width_m / (fill * w);
        let mut pose = self.place(r, z, uc, vc)?;
        for _ in 0..4 {
            let e = self.extent(&pose)?;
            z *= self.fill(&e) / fill;
            pose = self.place(r, z, uc, vc)?;
        }
        let e = self.extent(&pose)?;
        let (bw, bh) = (e[1] - e[0], e[3] - e[2]);
        let m = self.margin_px;
        let u_lo = m + (uc - e[0]);
        let u_hi = w - 1.0 - m - (e[1] - uc);
        let v_lo = m + (vc - e[2]);
        let v_hi = h - 1.0 - m - (e[3] - vc);
        let pick = |lo: f64, hi: f64, f: f64| (lo <= hi).then_some(lo + f * (hi - lo));
        let (u, v) = match placement {
            Placement::Whole => {
                let u = pick(u_lo, u_hi, u01)?;
                let v = match v_target {
                    // A little inside the range: the re-placed board is not exactly a shift.
                    Some(t) if v_lo <= v_hi => {
                        let inset = 0.05 * (v_hi - v_lo);
                        t.clamp(v_lo + inset, v_hi - inset)
                    }
                    Some(_) => return None,
                    None => pick(v_lo, v_hi, v01)?,
                };
                (u, v)
            }
            Placement::Partial(side, share) => {
                let cu = pick(u_lo, u_hi, u01).unwrap_or(uc);
                let cv = pick(v_lo, v_hi, v01).unwrap_or(vc);
                match side {
                    0 => (uc - e[0] - share * bw, cv),
                    1 => (w - 1.0 + share * bw - (e[1] - uc), cv),
                    2 => (cu, vc - e[2] - share * bh),
                    _ => (cu, h - 1.0 + share * bh - (e[3] - vc)),
                }
            }
        };
        self.place(r, z, u, v)
    }

    /// Whether a placed board meets the constraints of its kind.
    fn accept(&self, pose: &BoardPose, placement: Placement) -> bool {
        let Some(e) = self.extent(pose) else {
            return false;
        };
        let Some(spacing) = self.min_spacing(pose) else {
            return false;
        };
        if spacing < self.min_spacing_px {
            return false;
        }
        let (w, h) = self.size();
        let fill = self.fill(&e);
        match placement {
            Placement::Whole => {
                let m = self.margin_px;
                e[0] >= m
                    && e[1] <= w - 1.0 - m
                    && e[2] >= m
                    && e[3] <= h - 1.0 - m
                    && fill >= self.cfg.fill[0]
                    && fill <= self.cfg.fill[1]
            }
            Placement::Partial(..) => {
                let all = (self.board.cols * self.board.rows) as f64;
                let inside = self.corners_inside(pose) as f64 / all;
                (0.3..=0.85).contains(&inside)
            }
        }
    }
}

fn uniform(rng: &mut ChaCha8Rng, range: [f64; 2]) -> f64 {
    range[0] + rng.random::<f64>() * (range[1] - range[0])
}

/// Tilt by `tilt` about the in-plane axis at `azimuth`, after a roll about the board normal.
fn orientation(tilt: f64, azimuth: f64, roll: f64) -> Matrix3<f64> {
    let axis = Unit::new_normalize(Vector3::new(azimuth.cos(), azimuth.sin(), 0.0));
    let tilt = Rotation3::from_axis_angle(&axis, tilt);
    let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
    (tilt * roll).into_inner()
}

fn tilt_deg(pose: &BoardPose) -> f64 {
    pose.rotation()[(2, 2)].clamp(-1.0, 1.0).acos().to_degrees()
}

/// Lighting, contrast and blur of one view, drawn from its generator.
fn lighting(
    cfg: &ScenarioConfig,
    rng: &mut ChaCha8Rng,
    target: &Vector3<f64>,
    jitter_seed: u64,
) -> ViewScene {
    let c = &cfg.calib;
    let lamp_pos = Vector3::from(c.lamp_camera_m);
    let aim = (target - lamp_pos).normalize();
    let jitter = c.lamp_aim_jitter_deg.to_radians();
    let off = Rotation3::from_euler_angles(
        (rng.random::<f64>() * 2.0 - 1.0) * jitter,
        (rng.random::<f64>() * 2.0 - 1.0) * jitter,
        0.0,
    );
    ViewScene {
        pose: None,
        black_albedo: uniform(rng, c.black_albedo),
        white_albedo: uniform(rng, c.white_albedo),
        lamp_pos,
        lamp_axis: (off * aim).normalize(),
        lamp_width_rad: uniform(rng, c.lamp_width_deg).to_radians(),
        diffuse_fraction: uniform(rng, c.diffuse_fraction),
        white_dn: uniform(rng, c.white_dn),
        backscatter_dn: cfg.water.backscatter_dn * uniform(rng, c.backscatter_scale),
        laser: None,
        blur_px: uniform(rng, c.blur_px),
        jitter_seed,
    }
}

/// One planned image set of the calibration session.
#[derive(Debug, Clone)]
pub struct PlannedView {
    pub name: String,
    pub kind: ViewKind,
    pub scene: ViewScene,
    pub noise_seed: u64,
}

#[derive(Debug, Clone)]
pub struct PlannedLaserView {
    pub name: String,
    pub board_image: String,
    pub laser_on: ViewScene,
    pub laser_off: ViewScene,
    pub noise_seed_on: u64,
    pub noise_seed_off: u64,
    pub stripe_board_m: [[f64; 2]; 2],
    /// The true sheet angle φ of the view, rad.
    pub sheet_angle_rad: f64,
}

#[derive(Debug, Clone)]
pub struct CalibPlan {
    pub views: Vec<PlannedView>,
    pub laser_views: Vec<PlannedLaserView>,
}

const ATTEMPTS: usize = 600;

/// The sheet angles φ of the laser views, rad: the configured list, or the fixed angle alone.
pub fn laser_angles_rad(cfg: &ScenarioConfig) -> Vec<f64> {
    if cfg.calib.laser_angles_deg.is_empty() {
        vec![cfg.laser.servo_angle_deg.to_radians()]
    } else {
        cfg.calib
            .laser_angles_deg
            .iter()
            .map(|a| a.to_radians())
            .collect()
    }
}

/// The multi-angle session as `laser_session.mcap` records it: per laser view (in plan order)
/// the sim times of its laser-off and laser-on frames and the reading angles.csv gives, and the
/// servo's JointState stream over the whole session.
#[derive(Debug, Clone, PartialEq)]
pub struct LaserSession {
    /// (laser-off, laser-on) sim times per laser view, s.
    pub frame_times_s: Vec<(f64, f64)>,
    /// The mean reading over `session_reading_window_s` around each view, rad.
    pub readings_rad: Vec<f64>,
    pub joint_states: Vec<crate::log::msg::JointStateMsg>,
    /// The servo's true sheet angle as a function of session time: knots (t, φ), linear between.
    pub angle_knots: Vec<(f64, f64)>,
}

impl LaserSession {
    /// The true sheet angle at session time t, rad.
    pub fn angle(&self, t: f64) -> f64 {
        let k = &self.angle_knots;
        match k.iter().position(|&(tk, _)| tk > t) {
            None => k.last().map(|p| p.1).unwrap_or(0.0),
            Some(0) => k[0].1,
            Some(i) => {
                let ((t0, a0), (t1, a1)) = (k[i - 1], k[i]);
                a0 + (a1 - a0) * ((t - t0) / (t1 - t0).max(1e-12))
            }
        }
    }
}

/// The session timeline of a plan's laser views: view k's laser-off frame at 1 s + k·spacing,
/// its laser-on frame `session_on_delay_s` later; the servo rests at a view's angle from
/// `session_rest_margin_s` before the first of its frames to as long after the last frame at
/// that angle, and turns at constant speed in between. Readings from the seed's calibration
/// servo stream.
pub fn laser_session(cfg: &ScenarioConfig, views: &[PlannedLaserView], seed: u64) -> LaserSession {
    let c = &cfg.calib;
    let zero = cfg.servo.zero_offset_deg.to_radians();
    let frame_times_s: Vec<(f64, f64)> = (0..views.len())
        .map(|k| {
            let t_off = 1.0 + k as f64 * c.session_view_spacing_s;
            (t_off, t_off + c.session_on_delay_s)
        })
        .collect();
    let mut angle_knots: Vec<(f64, f64)> = Vec::new();
    for (v, &(t_off, t_on)) in views.iter().zip(&frame_times_s) {
        let a = v.sheet_angle_rad;
        let (rest_from, rest_to) = (
            t_off - c.session_rest_margin_s,
            t_on + c.session_rest_margin_s,
        );
        match angle_knots.last_mut() {
            Some(last) if last.1 == a => last.0 = rest_to,
            _ => {
                angle_knots.push((rest_from, a));
                angle_knots.push((rest_to, a));
            }
        }
    }
    let t_end = frame_times_s.last().map(|f| f.1 + 1.0).unwrap_or(1.0);
    let mut session = LaserSession {
        frame_times_s,
        readings_rad: Vec::new(),
        joint_states: Vec::new(),
        angle_knots,
    };
    let mut rng = noise::rng_for(seed, noise::stream::CALIB_SERVO, 0);
    let joint_states = super::sensors::servo_readings(
        &cfg.servo,
        |t| session.angle(t) - zero,
        |_| 0.0,
        0.0,
        t_end,
        &mut rng,
    );
    let half = 0.5 * c.session_reading_window_s;
    session.readings_rad = session
        .frame_times_s
        .iter()
        .map(|&(t_off, t_on)| {
            let mid = 0.5 * (t_off + t_on);
            let inside: Vec<f64> = joint_states
                .iter()
                .filter(|m| {
                    let t = super::sensors::sim_time(m.header.stamp_ns);
                    (t - mid).abs() <= half + 1e-9
                })
                .filter_map(|m| m.position.first().copied())
                .collect();
            inside.iter().sum::<f64>() / inside.len().max(1) as f64
        })
        .collect();
    session.joint_states = joint_states;
    session
}

/// The stripe's centre line across the squares in board coordinates, if it crosses them.
fn stripe_segment(board: &BoardSpec, abc: [f64; 3]) -> Option<[[f64; 2]; 2]> {
    let [x0, x1, y0, y1] = board.squares_rect();
    let [a, b, c] = abc;
    let mut pts: Vec<[f64; 2]> = Vec::new();
    if b.abs() > 1e-15 {
        for x in [x0, x1] {
            let y = -(a * x + c) / b;
            if (y0..=y1).contains(&y) {
                pts.push([x, y]);
            }
        }
    }
    if a.abs() > 1e-15 {
        for y in [y0, y1] {
            let x = -(b * y + c) / a;
            if (x0..=x1).contains(&x) {
                pts.push([x, y]);
            }
        }
    }
    let mut best: Option<([[f64; 2]; 2], f64)> = None;
    for i in 0..pts.len() {
        for j in i + 1..pts.len() {
            let d = (pts[i][0] - pts[j][0]).hypot(pts[i][1] - pts[j][1]);
            if best.is_none_or(|(_, bd)| d > bd) {
                best = Some(([pts[i], pts[j]], d));
            }
        }
    }
    best.map(|(s, _)| s)
}

/// Poses and lighting of every image, drawn from the seed's calibration streams (independent of
/// the log's streams, so adding views never changes a log).
/// A camera too small for the board at the configured corner spacing and margin gets them
/// halved, then quartered, then dropped; the scenarios' own cameras meet them in full.
pub fn plan_calibration(cfg: &ScenarioConfig, cam: &CameraModel, seed: u64) -> Result<CalibPlan> {
    let mut last = None;
    for relax in [1.0, 0.5, 0.25, 0.0] {
        match plan_with(cfg, cam, seed, relax) {
            Ok(p) => return Ok(p),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| Error::Internal("no calibration plan".into())))
}

fn plan_with(cfg: &ScenarioConfig, cam: &CameraModel, seed: u64, relax: f64) -> Result<CalibPlan> {
    let c = &cfg.calib;
    let search = PoseSearch::new(cam, c, relax);
    let board = search.board;
    if board.cols < 2 || board.rows < 2 || board.square_m.is_nan() || board.square_m <= 0.0 {
        return Err(Error::Usage(format!(
            "calibration board {}x{} with {} m squares: need at least 2x2 inner corners and a positive square",
            board.cols, board.rows, board.square_m
        )));
    }
    let n = c.views;
    let mut special: Vec<(usize, ViewKind)> = Vec::new();
    let mark = |frac: f64, kind: ViewKind, special: &mut Vec<(usize, ViewKind)>| {
        if n == 0 {
            return;
        }
        let mut i = ((frac * n as f64).round() as usize).min(n - 1);
        while special.iter().any(|s| s.0 == i) && i + 1 < n {
            i += 1;
        }
        if !special.iter().any(|s| s.0 == i) {
            special.push((i, kind));
        }
    };
    for k in 0..c.partial_views {
        let frac = 0.3 + 0.55 * k as f64 / (c.partial_views.max(2) - 1) as f64;
        mark(frac, ViewKind::Partial, &mut special);
    }
    for k in 0..c.empty_views {
        mark(0.6 + 0.1 * k as f64, ViewKind::Empty, &mut special);
    }
    let whole_count = n - special.len();
    let mut views = Vec::with_capacity(n);
    let mut whole_index = 0usize;
    for i in 0..n {
        let kind = special
            .iter()
            .find(|s| s.0 == i)
            .map(|s| s.1)
            .unwrap_or(ViewKind::Board);
        let mut rng = noise::rng_for(seed, noise::stream::CALIB_POSE, i as u64);
        let jitter_seed = noise::mix(seed, noise::mix(noise::stream::CALIB_JITTER, i as u64));
        let noise_seed = noise::mix(seed, i as u64);
        let name = format!("view_{i:02}.png");
        if kind == ViewKind::Empty {
            let scene = lighting(cfg, &mut rng, &Vector3::new(0.0, 0.0, 0.3), jitter_seed);
            views.push(PlannedView {
                name,
                kind,
                scene,
                noise_seed,
            });
            continue;
        }
        let pose = if kind == ViewKind::Board {
            let m = whole_index;
            whole_index += 1;
            // Tilts spread over the whole range (a low-discrepancy order), tilt axes turning by
            // the golden angle, so the set constrains the focal lengths and the distortion.
            let spread = (0.5 + m as f64 * 0.618_033_988_749_895).fract();
            let turned = (0..c.turned_views)
                .find(|&j| m == (j + 1) * whole_count / (c.turned_views + 1))
                .map(|j| (j + 1) as f64 * std::f64::consts::FRAC_PI_2)
                .unwrap_or(0.0);
            let mut found = None;
            for attempt in 0..ATTEMPTS {
                // Tilts that cannot be placed (the board too big at that angle) shrink slowly.
                let shrink = 0.995f64.powi(attempt.saturating_sub(100) as i32);
                let tilt = ((c.max_tilt_deg * spread + (rng.random::<f64>() * 4.0 - 2.0))
                    .clamp(0.0, c.max_tilt_deg)
                    * shrink)
                    .to_radians();
                let azimuth = (m as f64 * 137.507_764).to_radians()
                    + (rng.random::<f64>() * 30.0 - 15.0).to_radians();
                let roll = turned + (rng.random::<f64>() * 2.0 - 1.0) * c.max_roll_deg.to_radians();
                let fill = uniform(&mut rng, c.fill);
                let r = orientation(tilt, azimuth, roll);
                let (u01, v01) = (rng.random::<f64>(), rng.random::<f64>());
                if let Some(p) = search.pose(&r, fill, Placement::Whole, u01, v01, None) {
                    if search.accept(&p, Placement::Whole) {
                        found = Some(p);
                        break;
                    }
                }
            }
            found
        } else {
            let mut found = None;
            for _ in 0..ATTEMPTS {
                let tilt = (rng.random::<f64>() * 0.7 * c.max_tilt_deg).to_radians();
                let azimuth = rng.random::<f64>() * std::f64::consts::TAU;
                let roll = (rng.random::<f64>() * 2.0 - 1.0) * c.max_roll_deg.to_radians();
                let fill = uniform(&mut rng, c.fill);
                let side = (rng.random::<f64>() * 4.0) as usize;
                let share = uniform(&mut rng, [0.2, 0.4]);
                let placement = Placement::Partial(side.min(3), share);
                let r = orientation(tilt, azimuth, roll);
                let (u01, v01) = (rng.random::<f64>(), rng.random::<f64>());
                if let Some(p) = search.pose(&r, fill, placement, u01, v01, None) {
                    if search.accept(&p, placement) {
                        found = Some(p);
                        break;
                    }
                }
            }
            found
        };
        let pose = pose.ok_or_else(|| {
            Error::Internal(format!(
                "no board pose for {name} meets the view constraints on a {}x{} camera",
                cam.width, cam.height
            ))
        })?;
        let centre = pose.to_camera(&board.centre().into());
        let mut scene = lighting(cfg, &mut rng, &centre.coords, jitter_seed);
        scene.pose = Some(pose);
        views.push(PlannedView {
            name,
            kind,
            scene,
            noise_seed,
        });
    }

    // The laser views' boards may be smaller (`laser_fill`) than the checkerboard views'.
    let laser_cfg = CalibViewsConfig {
        fill: c.laser_fill,
        ..c.clone()
    };
    let laser_search = PoseSearch::new(cam, &laser_cfg, relax);
    let angles = laser_angles_rad(cfg);
    let multi = angles.len() > 1;
    let mut laser_views = Vec::with_capacity(c.laser_views * angles.len());
    for (j, &sheet_angle_rad) in angles.iter().enumerate() {
        let sheet = LaserSheet::from_config(cfg, sheet_angle_rad);
        let fill_range = c.laser_fill_of(j);
        for i in 0..c.laser_views {
            let k = j * c.laser_views + i;
            let mut rng = noise::rng_for(seed, noise::stream::CALIB_POSE, 1000 + k as u64);
            // One angle: distances stratified over the fill range, so the stripe sweeps the depths
            // the plane fit needs. Several: any distance where the stripe is in view (near the ends
            // of a sweep only far boards show it); the tilts differ, so the stripes span the sheet.
            let strat = (i as f64 + 0.5) / c.laser_views as f64;
            let mut found = None;
            for _ in 0..ATTEMPTS {
                let fill = if multi {
                    uniform(&mut rng, fill_range)
                } else {
                    fill_range[0]
                        + (fill_range[1] - fill_range[0])
                            * (strat + (rng.random::<f64>() - 0.5) * 0.5 / c.laser_views as f64)
                                .clamp(0.0, 1.0)
                };
                let spread = (0.5 + k as f64 * 0.618_033_988_749_895).fract();
                let tilt = (c.laser_tilt_deg[0]
                    + (c.laser_tilt_deg[1] - c.laser_tilt_deg[0])
                        * (spread + (rng.random::<f64>() - 0.5) * 0.1).clamp(0.0, 1.0))
                .to_radians();
                let azimuth = (k as f64 * 137.507_764).to_radians()
                    + (rng.random::<f64>() * 40.0 - 20.0).to_radians();
                let roll = (rng.random::<f64>() * 2.0 - 1.0) * c.max_roll_deg.to_radians();
                let r = orientation(tilt, azimuth, roll);
                let (u01, v01) = (rng.random::<f64>(), rng.random::<f64>());
                // Aim the board centre near the image row where the sheet crosses its depth.
                let Some(probe) = laser_search.pose(&r, fill, Placement::Whole, u01, 0.5, None)
                else {
                    continue;
                };
                let z = probe.to_camera(&board.centre().into()).z;
                let sn = sheet.normal;
                let e = sheet.emitter;
                if sn.y.abs() < 1e-9 {
                    continue;
                }
                let y = e.y + (-sn.z * (z - e.z) + sn.x * e.x) / sn.y;
                let Some((_, v_sheet)) = cam.project(&Point3::new(0.0, y, z)) else {
                    continue;
                };
                let Some(e0) = laser_search.extent(&probe) else {
                    continue;
                };
                let v_target = v_sheet + (v01 - 0.5) * 0.5 * (e0[3] - e0[2]);
                let Some(p) =
                    laser_search.pose(&r, fill, Placement::Whole, u01, 0.5, Some(v_target))
                else {
                    continue;
                };
                if !laser_search.accept(&p, Placement::Whole) {
                    continue;
                }
                let (rm, t) = (p.rotation(), p.translation());
                let nb = rm.column(2).into_owned();
                // The emitter must light the face the camera sees.
                if nb.dot(&(e.coords - t)) >= 0.0 {
                    continue;
                }
                let abc = [
                    sn.dot(&rm.column(0)),
                    sn.dot(&rm.column(1)),
                    sn.dot(&(t - e.coords)),
                ];
                let Some(seg) = stripe_segment(&board, abc) else {
                    continue;
                };
                let len = (seg[0][0] - seg[1][0]).hypot(seg[0][1] - seg[1][1]);
                let [x0, x1, _, _] = board.squares_rect();
                if len < 0.5 * (x1 - x0) {
                    continue;
                }
                found = Some((p, seg));
                break;
            }
            let (pose, seg) = found.ok_or_else(|| {
                Error::Internal(format!(
                    "no board pose for laser_{k:02}.png shows the stripe across a whole board"
                ))
            })?;
            let centre = pose.to_camera(&board.centre().into());
            let id = 1000 + k as u64;
            let jitter_seed = noise::mix(seed, noise::mix(noise::stream::CALIB_JITTER, id));
            let mut off = lighting(cfg, &mut rng, &centre.coords, jitter_seed);
            off.pose = Some(pose);
            let mut on = off.clone();
            // The tank lights dimmed for the laser: ambient and its backscatter drop together.
            let dim = c.laser_ambient_white_dn / off.white_dn;
            on.white_dn = c.laser_ambient_white_dn;
            on.backscatter_dn *= dim;
            on.laser = Some((sheet, cfg.laser.stripe_peak_dn));
            on.jitter_seed = noise::mix(jitter_seed, 1);
            laser_views.push(PlannedLaserView {
                name: format!("laser_{k:02}.png"),
                board_image: format!("laser_{k:02}_board.png"),
                laser_on: on,
                laser_off: off,
                noise_seed_on: noise::mix(seed, id),
                noise_seed_off: noise::mix(seed, id + 1000),
                stripe_board_m: seg,
                sheet_angle_rad,
            });
        }
    }
    Ok(CalibPlan { views, laser_views })
}

/// `angles.csv`: `file,angle_rad`, one row per laser view (the reading, not the true angle).
fn write_angles_csv(path: &Path, views: &[PlannedLaserView], session: &LaserSession) -> Result<()> {
    let mut text = String::from("file,angle_rad\n");
    for (v, r) in views.iter().zip(&session.readings_rad) {
        text.push_str(&format!("{},{r}\n", v.name));
    }
    crate::fsutil::write_atomic(path, text.as_bytes())
}

/// `laser_session.mcap`: per laser view its laser-off then laser-on image on
/// `/camera/image_raw` (mono8; stamps on the camera clock, t_imu = stamp + the camera–IMU
/// offset, as in the scenario's log) and the servo's `/laser/joint_states` throughout.
/// `images` holds each view's laser-on then laser-off image, in plan order.
fn write_session_log(
    path: &Path,
    cfg: &ScenarioConfig,
    cam: &CameraModel,
    session: &LaserSession,
    images: &[Vec<u8>],
) -> Result<()> {
    use crate::log::msg::{Header, ImageMsg, Message, MessageKind};
    use crate::log::{LogWriter, WriterOptions};
    let mut writer = LogWriter::create(path, WriterOptions { big_endian: false })?;
    let image_topic = writer.add_topic("/camera/image_raw", MessageKind::Image)?;
    let servo_topic = writer.add_topic("/laser/joint_states", MessageKind::JointState)?;
    let offset = cfg.camera.time_offset_camera_imu_s;
    let mut frames: Vec<(i64, &Vec<u8>)> = Vec::with_capacity(images.len());
    for (k, &(t_off, t_on)) in session.frame_times_s.iter().enumerate() {
        let (Some(on), Some(off)) = (images.get(2 * k), images.get(2 * k + 1)) else {
            return Err(Error::Internal(format!(
                "{}: laser view {k} has no images",
                path.display()
            )));
        };
        frames.push((super::sensors::stamp_ns(t_off - offset), off));
        frames.push((super::sensors::stamp_ns(t_on - offset), on));
    }
    let mut next = 0;
    let write_image = |writer: &mut LogWriter, stamp: i64, data: &Vec<u8>| {
        let msg = Message::Image(ImageMsg {
            header: Header {
                stamp_ns: stamp,
                frame_id: "camera_optical_frame".into(),
            },
            height: cam.height,
            width: cam.width,
            encoding: "mono8".into(),
            is_bigendian: false,
            step: cam.width,
            data: data.clone(),
        });
        writer.write(image_topic, stamp, &msg)
    };
    for js in &session.joint_states {
        while next < frames.len() && frames[next].0 <= js.header.stamp_ns {
            write_image(&mut writer, frames[next].0, frames[next].1)?;
            next += 1;
        }
        writer.write(
            servo_topic,
            js.header.stamp_ns,
            &Message::JointState(js.clone()),
        )?;
    }
    for &(stamp, data) in &frames[next..] {
        write_image(&mut writer, stamp, data)?;
    }
    writer.finish()
}

/// What [`write_calibration_set`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibSetSummary {
    pub dir: PathBuf,
    pub truth_path: PathBuf,
    pub views: usize,
    pub laser_views: usize,
}

fn png_bytes(path: &Path, data: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(data, w, h, image::ExtendedColorType::L8)
        .map_err(|e| Error::Internal(format!("{}: PNG encoding failed: {e}", path.display())))?;
    Ok(out)
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::Internal(format!("{}: {e}", path.display())))?;
    crate::fsutil::write_atomic(path, text.as_bytes())
}

/// Render the calibration session into `dir` (created if missing): board.json, port.json, the
/// views and corners_truth.json. `progress(done, total)` counts images.
pub fn write_calibration_set(
    cfg: &ScenarioConfig,
    cam: &CameraModel,
    seed: u64,
    dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<CalibSetSummary> {
    let plan = plan_calibration(cfg, cam, seed)?;
    let renderer = ViewRenderer::new(cfg, cam.clone());
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let board = *renderer.board();
    write_json(&dir.join("board.json"), &board)?;
    let port = crate::calib::FlatPort {
        normal: cam.port.normal.into(),
        d0_m: cam.port.d0,
        glass_thickness_m: cam.port.thickness,
        n_glass: cam.port.n_glass,
        n_water: cam.port.n_water,
    };
    write_json(&dir.join("port.json"), &port)?;
    write_json(
        &dir.join("mounting.json"),
        &serde_json::json!({
            "note": "extrinsics from the vehicle's mounting drawing (nominal, not calibrated)",
            "extrinsics": crate::sim::mounting_drawing(cfg),
        }),
    )?;
    let total = plan.views.len() + 2 * plan.laser_views.len();
    let mut done = 0;
    let (w, h) = (cam.width, cam.height);
    // Images in parallel batches (each also parallel inside): PNG encoding and the file writes
    // would otherwise take longer than the rendering.
    let mut jobs: Vec<(&str, &ViewScene, u64)> = Vec::with_capacity(total);
    for v in &plan.views {
        jobs.push((&v.name, &v.scene, v.noise_seed));
    }
    for l in &plan.laser_views {
        jobs.push((&l.name, &l.laser_on, l.noise_seed_on));
        jobs.push((&l.board_image, &l.laser_off, l.noise_seed_off));
    }
    let multi = laser_angles_rad(cfg).len() > 1;
    // A multi-angle session also goes into laser_session.mcap: its laser images are kept.
    let mut kept: Vec<Vec<u8>> = Vec::new();
    let batch = (rayon::current_num_threads() * 2).max(2);
    for (c, chunk) in jobs.chunks(batch).enumerate() {
        use rayon::prelude::*;
        let images = chunk
            .par_iter()
            .map(|&(name, scene, noise_seed)| {
                let path = dir.join(name);
                let img = renderer.render(scene, noise_seed);
                crate::fsutil::write_atomic(&path, &png_bytes(&path, &img, w, h)?)?;
                Ok(img)
            })
            .collect::<Result<Vec<Vec<u8>>>>()?;
        for (j, img) in images.into_iter().enumerate() {
            if multi && c * batch + j >= plan.views.len() {
                kept.push(img);
            }
        }
        done += chunk.len();
        progress(done, total);
    }
    let session = multi.then(|| laser_session(cfg, &plan.laser_views, seed));
    if let Some(session) = &session {
        write_angles_csv(&dir.join("angles.csv"), &plan.laser_views, session)?;
        write_session_log(&dir.join("laser_session.mcap"), cfg, cam, session, &kept)?;
    }
    let mut views = Vec::with_capacity(plan.views.len());
    for v in &plan.views {
        let corners = v
            .scene
            .pose
            .as_ref()
            .map(|p| renderer.corner_truth(p))
            .unwrap_or_default();
        views.push(ViewTruth {
            name: v.name.clone(),
            kind: v.kind,
            pose: v.scene.pose,
            corners_inside: corners.iter().filter(|c| c.inside).count(),
            corners,
            tilt_deg: v.scene.pose.as_ref().map(tilt_deg),
            blur_px: v.scene.blur_px,
        });
    }
    let mut laser_views = Vec::with_capacity(plan.laser_views.len());
    for (k, l) in plan.laser_views.iter().enumerate() {
        let Some(pose) = l.laser_on.pose else {
            return Err(Error::Internal(format!("{} has no board pose", l.name)));
        };
        let corners = renderer.corner_truth(&pose);
        laser_views.push(LaserViewTruth {
            name: l.name.clone(),
            board_image: l.board_image.clone(),
            pose,
            corners_inside: corners.iter().filter(|c| c.inside).count(),
            corners,
            tilt_deg: tilt_deg(&pose),
            servo_angle_rad: l.sheet_angle_rad,
            servo_reading_rad: session
                .as_ref()
                .and_then(|s| s.readings_rad.get(k).copied()),
            laser_plane: LaserSheet::from_config(cfg, l.sheet_angle_rad).plane(),
            stripe_board_m: l.stripe_board_m,
            blur_px: l.laser_on.blur_px,
        });
    }
    let truth = CalibTruth {
        format: CALIB_TRUTH_FORMAT.into(),
        scenario: cfg.name.clone(),
        seed,
        width: w,
        height: h,
        pixel_convention: PIXEL_CONVENTION.into(),
        board,
        views,
        laser_views,
    };
    let truth_path = dir.join("corners_truth.json");
    write_json(&truth_path, &truth)?;
    Ok(CalibSetSummary {
        dir: dir.to_path_buf(),
        truth_path,
        views: plan.views.len(),
        laser_views: plan.laser_views.len(),
    })
}
