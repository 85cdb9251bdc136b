//! Image formation. Per (sub)pixel: the exact camera ray (precomputed once in the camera frame,
//! since the camera is rigid on the vehicle) is moved by the frame's pose and intersected with the
//! analytic scene; radiance = ambient (textured, fixed to the scene) + laser sheet (Gaussian
//! thickness, Lambertian + a little specular, 1/r², shadowed) with Beer–Lambert attenuation on
//! both paths, plus a backscatter veil and light scattered out of the sheet. Then forward-scatter
//! blur, suspended particles, shot + read noise, mono8.
use nalgebra::{Isometry3, Point3, Rotation3, Unit, Vector3};
use rand::RngExt;
use rand_distr::StandardNormal;

use super::config::{LaserConfig, ScenarioConfig};
use super::noise;
use super::optics::CameraModel;
use super::scene::{material, Hit, Scene};

/// Camera-frame ray in compact form: origin xyz, direction xyz.
type RayF = [f32; 6];

fn pack(o: &Point3<f64>, d: &Vector3<f64>) -> RayF {
    [
        o.x as f32, o.y as f32, o.z as f32, d.x as f32, d.y as f32, d.z as f32,
    ]
}

const NO_RAY: RayF = [f32::NAN; 6];
const NOT_CACHED: u32 = u32::MAX;

/// The laser sheet in the camera frame (after the servo rotation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaserSheet {
    pub emitter: Point3<f64>,
    /// Unit plane normal; the plane is n·(p − emitter) = 0.
    pub normal: Vector3<f64>,
    pub sigma_m: f64,
    pub sigma_ref_range_m: f64,
}

impl LaserSheet {
    /// The sheet at sheet angle `servo_angle_rad` (φ: its rotation about the servo axis from
    /// the zero orientation; not an encoder reading).
    pub fn from_config(cfg: &ScenarioConfig, servo_angle_rad: f64) -> LaserSheet {
        Self::from_laser(&cfg.laser, servo_angle_rad)
    }

    pub fn from_laser(l: &LaserConfig, servo_angle_rad: f64) -> LaserSheet {
        let e = Point3::from(l.emitter_camera_m);
        let aim = Point3::new(0.0, 0.0, l.cross_axis_z_m) - e;
        // Contains camera x and the aim direction, unless the laser is rolled about its beam.
        let n0 = Vector3::x().cross(&aim).normalize();
        let n0 = if l.sheet_axis_tilt_deg == 0.0 {
            n0
        } else {
            Rotation3::from_axis_angle(
                &Unit::new_normalize(aim),
                l.sheet_axis_tilt_deg.to_radians(),
            ) * n0
        };
        let axis_p = e + Vector3::from(l.servo_axis_offset_m);
        let rot = Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::x()), servo_angle_rad);
        LaserSheet {
            emitter: axis_p + rot * (e - axis_p),
            normal: rot * n0,
            sigma_m: l.sigma_m,
            sigma_ref_range_m: l.sigma_ref_range_m,
        }
    }

    /// [a, b, c, d] with a x + b y + c z + d = 0 (camera frame), (a, b, c) unit.
    pub fn plane(&self) -> [f64; 4] {
        let n = self.normal;
        [n.x, n.y, n.z, -n.dot(&self.emitter.coords)]
    }

    pub fn sigma_at(&self, range: f64) -> f64 {
        self.sigma_m * range / self.sigma_ref_range_m
    }
}

/// Tabulated sand albedo, bilinear.
#[derive(Debug, Clone)]
struct SandMap {
    x0: f64,
    y0: f64,
    inv: f64,
    nx: usize,
    ny: usize,
    v: Vec<f32>,
}

impl SandMap {
    #[inline]
    fn sample(&self, x: f64, y: f64) -> Option<f64> {
        let gx = (x - self.x0) * self.inv;
        let gy = (y - self.y0) * self.inv;
        if !(gx >= 0.0 && gy >= 0.0) {
            return None;
        }
        let (i, j) = (gx as usize, gy as usize);
        if i + 1 >= self.nx || j + 1 >= self.ny {
            return None;
        }
        let (fx, fy) = (gx - i as f64, gy - j as f64);
        // y is the fast axis: an image row runs along sim y, so a row scan stays in cache.
        let k = i * self.ny + j;
        let a = *self.v.get(k)? as f64;
        let b = *self.v.get(k + 1)? as f64;
        let c = *self.v.get(k + self.ny)? as f64;
        let d = *self.v.get(k + self.ny + 1)? as f64;
        let ab = a + (b - a) * fy;
        let cd = c + (d - c) * fy;
        Some(ab + (cd - ab) * fx)
    }
}

/// Numbers the shading needs, copied out of the scenario.
#[derive(Debug, Clone)]
struct Params {
    atten: f64,
    blur_px: f64,
    backscatter_dn: f64,
    inscatter: f64,
    ambient_dn: f64,
    read_noise: f64,
    gain: f64,
    ss: usize,
    edge_ss: usize,
    particles: u32,
}

pub struct Renderer<'a> {
    pub cam: CameraModel,
    scene: &'a Scene,
    p: Params,
    t_base_cam: Isometry3<f64>,
    laser: LaserConfig,
    /// The sheet at the scenario's reference angle (the fixed angle, or the middle of the
    /// sweep): the auto-exposure's and the band cache's.
    sheet: LaserSheet,
    reference_angle_rad: f64,
    laser_level: f64,
    center: Vec<RayF>,
    /// Water-side angular size of each pixel, rad.
    ang: Vec<f32>,
    vignette: Vec<f32>,
    ss_index: Vec<u32>,
    ss_rays: Vec<RayF>,
    /// Exact edge_ss × edge_ss subsample rays of every pixel (silhouettes move everywhere).
    edge_rays: Vec<RayF>,
    sand: Option<SandMap>,
}

/// Per-frame state: the camera and laser in the sim world.
struct Frame {
    rot: Rotation3<f64>,
    tr: Vector3<f64>,
    emitter: Point3<f64>,
    normal: Vector3<f64>,
}

#[derive(Clone, Copy)]
struct Sample {
    radiance: f64,
    material: u8,
    delta: f64,
    t: f64,
    cos: f64,
    sigma: f64,
    albedo: f64,
    ks: f64,
}

pub fn t_base_camera(cfg: &ScenarioConfig) -> Isometry3<f64> {
    // Looking straight down: camera x = base −y, camera y = base −x, camera z = base −z.
    let r = nalgebra::Matrix3::new(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let rot = nalgebra::UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(Vector3::from(cfg.camera.t_base_camera_m).into(), rot)
}

impl<'a> Renderer<'a> {
    pub fn new(cfg: &ScenarioConfig, cam: CameraModel, scene: &'a Scene) -> Renderer<'a> {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let p = Params {
            atten: cfg.water.attenuation_per_m,
            blur_px: cfg.water.forward_scatter_px,
            backscatter_dn: cfg.water.backscatter_dn,
            inscatter: cfg.water.laser_inscatter_per_m,
            ambient_dn: cfg.render.ambient_dn,
            read_noise: cfg.camera.read_noise_dn,
            gain: cfg.camera.gain_dn_per_electron,
            ss: cfg.render.supersample.max(1) as usize,
            edge_ss: cfg.render.edge_supersample.max(1) as usize,
            particles: cfg.water.particles_per_frame,
        };
        let reference_angle_rad = match &cfg.servo.sweep {
            None => cfg.laser.servo_angle_deg.to_radians(),
            Some(s) => 0.5 * (s.from_deg + s.to_deg).to_radians(),
        };
        let sheet = LaserSheet::from_config(cfg, reference_angle_rad);
        let ray_of = |u: f64, v: f64| cam.pixel_ray(u, v);
        let mut center = vec![NO_RAY; w * h];
        let mut vignette = vec![0.0f32; w * h];
        use rayon::prelude::*;
        center
            .par_chunks_mut(w)
            .zip(vignette.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (row, vrow))| {
                for x in 0..w {
                    if let Some(r) = ray_of(x as f64, y as f64) {
                        row[x] = pack(&r.origin, &r.dir);
                    }
                    let c = cam.air_cos(x as f64, y as f64).unwrap_or(0.0);
                    vrow[x] = (c * c * c * c) as f32;
                }
            });
        let ang: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let j = if x + 1 < w { i + 1 } else { i - 1 };
                let k = if y + 1 < h { i + w } else { i - w };
                let d = |a: usize, b: usize| {
                    let (ra, rb) = (&center[a], &center[b]);
                    ((ra[3] - rb[3]).powi(2) + (ra[4] - rb[4]).powi(2) + (ra[5] - rb[5]).powi(2))
                        .sqrt()
                };
                let v = d(i, j).max(d(i, k));
                if v.is_finite() {
                    v
                } else {
                    1.0 / cam.k.fx as f32
                }
            })
            .collect();
        let mut r = Renderer {
            cam,
            scene,
            p,
            t_base_cam: t_base_camera(cfg),
            laser: cfg.laser.clone(),
            sheet,
            reference_angle_rad,
            laser_level: 0.0,
            center,
            ang,
            vignette,
            ss_index: vec![NOT_CACHED; w * h],
            ss_rays: Vec::new(),
            edge_rays: Vec::new(),
            sand: None,
        };
        r.cache_edges();
        // A sweeping sheet crosses most of the image: its band would hold nearly every pixel's
        // subsample rays (hundreds of MB at full resolution), so they are traced per frame.
        if cfg.servo.sweep.is_none() {
            r.cache_band(cfg);
        }
        r.laser_level = r.auto_exposure(cfg);
        r
    }

    /// Tabulate the sand albedo over the area a run will see (x, y ranges in the sim world):
    /// the same band-limited texture as `Scene::albedo` at this camera's seabed footprint,
    /// sampled at twice that rate, so each pixel costs a lookup instead of six noise octaves.
    pub fn cache_sand(&mut self, x_range: [f64; 2], y_range: [f64; 2], camera_height: f64) {
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let centre = (h / 2) * w + w / 2;
        let footprint = camera_height * self.ang.get(centre).copied().unwrap_or(1e-3) as f64;
        let texel = 0.5 * footprint;
        if texel.is_nan() || texel <= 0.0 {
            return;
        }
        let nx = ((x_range[1] - x_range[0]) / texel).ceil() as usize + 2;
        let ny = ((y_range[1] - y_range[0]) / texel).ceil() as usize + 2;
        if nx.saturating_mul(ny) > 200_000_000 {
            return;
        }
        use rayon::prelude::*;
        let scene = self.scene;
        let rows: Vec<Vec<f32>> = (0..nx)
            .into_par_iter()
            .map(|i| {
                (0..ny)
                    .map(|j| {
                        let (x, y) = (x_range[0] + i as f64 * texel, y_range[0] + j as f64 * texel);
                        let hit = Hit {
                            t: 0.0,
                            point: Point3::new(x, y, 0.0),
                            normal: Vector3::z(),
                            material: material::SAND,
                            uv: (x, y),
                        };
                        scene.albedo(&hit, footprint).0 as f32
                    })
                    .collect()
            })
            .collect();
        self.sand = Some(SandMap {
            x0: x_range[0],
            y0: y_range[0],
            inv: 1.0 / texel,
            nx,
            ny,
            v: rows.concat(),
        });
    }

    pub fn sheet(&self) -> &LaserSheet {
        &self.sheet
    }

    pub fn laser_level(&self) -> f64 {
        self.laser_level
    }

    pub fn t_base_cam(&self) -> &Isometry3<f64> {
        &self.t_base_cam
    }

    fn subsample_rays(&self, x: usize, y: usize, s: usize, out: &mut Vec<RayF>) {
        out.clear();
        for j in 0..s {
            for i in 0..s {
                let u = x as f64 + (i as f64 + 0.5) / s as f64 - 0.5;
                let v = y as f64 + (j as f64 + 0.5) / s as f64 - 0.5;
                out.push(match self.cam.pixel_ray(u, v) {
                    Some(r) => pack(&r.origin, &r.dir),
                    None => NO_RAY,
                });
            }
        }
    }

    fn cache_edges(&mut self) {
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let e = self.p.edge_ss;
        if e <= 1 {
            return;
        }
        use rayon::prelude::*;
        let rows: Vec<Vec<RayF>> = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut row = Vec::with_capacity(w * e * e);
                let mut tmp = Vec::with_capacity(e * e);
                for x in 0..w {
                    self.subsample_rays(x, y, e, &mut tmp);
                    row.extend_from_slice(&tmp);
                }
                row
            })
            .collect();
        self.edge_rays = rows.concat();
    }

    /// Cache exact subsample rays for every pixel whose ray can meet the sheet inside the
    /// scene's depth range; the camera and sheet are rigid, so this band never changes.
    fn cache_band(&mut self, cfg: &ScenarioConfig) {
        let w = self.cam.width as usize;
        let s = self.p.ss;
        let spec = self.scene.spec();
        let relief: f64 = spec.seabed.octaves.iter().map(|o| o[1].abs()).sum::<f64>() * 1.5
            + 0.01
            + spec
                .seabed
                .relief
                .as_ref()
                .map_or(0.0, |r| r.max_abs_level());
        let height = cfg.motion.camera_height_m;
        let z_near = (height - self.scene.object_top_z() - relief).max(0.01);
        let z_far = height + relief;
        let sigma = self.sheet.sigma_at(z_far * 1.2);
        let n = self.sheet.normal;
        let e = self.sheet.emitter;
        let mut flagged = Vec::new();
        for (i, r) in self.center.iter().enumerate() {
            if !r[0].is_finite() {
                continue;
            }
            let o = Point3::new(r[0] as f64, r[1] as f64, r[2] as f64);
            let d = Vector3::new(r[3] as f64, r[4] as f64, r[5] as f64);
            if d.z <= 1e-6 {
                continue;
            }
            let sa = (z_near - o.z) / d.z;
            let sb = (z_far - o.z) / d.z;
            let da = n.dot(&(o + d * sa - e));
            let db = n.dot(&(o + d * sb - e));
            let min_abs = if da.signum() != db.signum() {
                0.0
            } else {
                da.abs().min(db.abs())
            };
            let foot = sb * self.ang[i] as f64 * 4.0;
            if min_abs < 6.0 * sigma + foot {
                flagged.push(i);
            }
        }
        use rayon::prelude::*;
        let rays: Vec<Vec<RayF>> = flagged
            .par_iter()
            .map(|&i| {
                let mut v = Vec::with_capacity(s * s);
                self.subsample_rays(i % w, i / w, s, &mut v);
                v
            })
            .collect();
        self.ss_rays = Vec::with_capacity(flagged.len() * s * s);
        for (k, (&i, r)) in flagged.iter().zip(rays.iter()).enumerate() {
            self.ss_index[i] = (k * s * s) as u32;
            self.ss_rays.extend_from_slice(r);
        }
    }

    /// Pick the laser power so the stripe on the pipe top peaks near the target DN after blur,
    /// as a camera's exposure control would.
    fn auto_exposure(&self, cfg: &ScenarioConfig) -> f64 {
        let Some((top, albedo, ks)) = exposure_target(self.scene) else {
            return 1.0;
        };
        let base0 = Isometry3::translation(
            0.0,
            cfg.motion.lateral_offset_m,
            cfg.motion.camera_height_m - cfg.camera.t_base_camera_m[2],
        );
        let cam0 = base0 * self.t_base_cam;
        let e0 = cam0 * self.sheet.emitter;
        let n_w = cam0.rotation * self.sheet.normal;
        if n_w.x.abs() < 1e-6 {
            return 1.0;
        }
        let shift = n_w.dot(&(top - e0)) / n_w.x;
        let cam = Isometry3::translation(shift, 0.0, 0.0) * cam0;
        let e = cam * self.sheet.emitter;
        let pc = cam.inverse() * top;
        let Some((u, v)) = self.cam.project(&pc) else {
            return 1.0;
        };
        let r_c = pc.coords.norm();
        let l = e - top;
        let r_l = l.norm();
        let cos_l = (l / r_l).z.max(0.0);
        let c = self.p.atten;
        let view = (cam.translation.vector - top.coords).normalize();
        let half = (l / r_l + view).normalize();
        let spec_term = ks * half.z.max(0.0).powi(40);
        let ui = (u.round().max(0.0) as usize).min(self.cam.width as usize - 1);
        let vi = (v.round().max(0.0) as usize).min(self.cam.height as usize - 1);
        let vig = self.vignette[vi * self.cam.width as usize + ui] as f64;
        let att_c = (-c * r_c).exp();
        let per_level = (albedo * cos_l + spec_term)
            * (self.sheet.sigma_ref_range_m / r_l).powi(2)
            * (-c * r_l).exp()
            * att_c
            * vig;
        let ambient =
            (self.p.ambient_dn * albedo * att_c + self.p.backscatter_dn * (1.0 - att_c)) * vig;
        let sigma_x = self.sheet.sigma_at(r_l) / n_w.x.abs();
        let p2 = cam.inverse() * (top + Vector3::x() * sigma_x);
        let sigma_px = match self.cam.project(&p2) {
            Some((u2, v2)) => (u2 - u).hypot(v2 - v).max(1e-3),
            None => 1.0,
        };
        let b = self.p.blur_px;
        let blur = sigma_px / (sigma_px * sigma_px + b * b + 1.0 / 12.0).sqrt();
        ((cfg.laser.stripe_peak_dn - ambient).max(10.0)) / (per_level * blur).max(1e-12)
    }

    /// The sheet angle `render` draws (the fixed angle or the middle of the sweep), rad.
    pub fn reference_angle_rad(&self) -> f64 {
        self.reference_angle_rad
    }

    fn frame(&self, pose_sim_base: &Isometry3<f64>, sheet_angle_rad: f64) -> Frame {
        let t = pose_sim_base * self.t_base_cam;
        let sheet = LaserSheet::from_laser(&self.laser, sheet_angle_rad);
        Frame {
            rot: t.rotation.to_rotation_matrix(),
            tr: t.translation.vector,
            emitter: t * sheet.emitter,
            normal: t.rotation * sheet.normal,
        }
    }

    /// Radiance of one (sub)sample. `surface` reuses the pixel centre's (albedo, specular) for
    /// subsamples of a pixel with one surface, where the band-limited texture already is the
    /// pixel mean; `hint` is a nearby ray's seabed range.
    #[inline]
    fn shade(
        &self,
        f: &Frame,
        r: &RayF,
        ang: f64,
        surface: Option<(f64, f64)>,
        hint: Option<f64>,
    ) -> Sample {
        let miss = Sample {
            radiance: self.p.backscatter_dn,
            material: material::MISS,
            delta: f64::INFINITY,
            t: f64::INFINITY,
            cos: 1.0,
            sigma: 1.0,
            albedo: 0.0,
            ks: 0.0,
        };
        if !r[0].is_finite() {
            return Sample {
                radiance: 0.0,
                ..miss
            };
        }
        let o = Point3::from(f.rot * Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64) + f.tr);
        let d = (f.rot * Vector3::new(r[3] as f64, r[4] as f64, r[5] as f64)).normalize();
        let c = self.p.atten;
        let Some(hit) = self.scene.intersect_hinted(&o, &d, 20.0, hint) else {
            return miss;
        };
        let att_c = (-c * hit.t).exp();
        let n = hit.normal;
        let cos_c = (-n.dot(&d)).max(0.0);
        let footprint = hit.t * ang / cos_c.max(0.2);
        let (albedo, ks) = surface.unwrap_or_else(|| {
            match (&self.sand, hit.material) {
                (Some(map), material::SAND) => map.sample(hit.point.x, hit.point.y),
                _ => None,
            }
            .map(|a| (a, 0.0))
            .unwrap_or_else(|| self.scene.albedo(&hit, footprint))
        });
        let vis = self.scene.ambient_visibility(&hit.point, hit.material);
        let ambient = self.p.ambient_dn * albedo * (0.15 + 0.85 * (0.5 + 0.5 * n.z)) * vis;
        let lv = f.emitter - hit.point;
        let r_l = lv.norm();
        let l = lv / r_l;
        let delta = f.normal.dot(&(hit.point - f.emitter));
        let sigma = self.sheet.sigma_at(r_l);
        let mut laser = 0.0;
        if delta.abs() < 7.0 * sigma {
            let cos_l = n.dot(&l);
            if cos_l > 0.0 && !self.scene.occluded(&(hit.point + n * 1e-5), &f.emitter) {
                let g = (-0.5 * (delta / sigma).powi(2)).exp();
                let half = (l - d).normalize();
                let spec = ks * n.dot(&half).max(0.0).powi(40);
                laser = self.laser_level
                    * (albedo * cos_l + spec)
                    * g
                    * (self.sheet.sigma_ref_range_m / r_l).powi(2)
                    * (-c * r_l).exp();
            }
        }
        let mut radiance = (ambient + laser) * att_c + self.p.backscatter_dn * (1.0 - att_c);
        radiance += self.inscatter(f, &o, &d, hit.t);
        Sample {
            radiance,
            material: hit.material,
            delta,
            t: hit.t,
            cos: cos_c,
            sigma,
            albedo,
            ks,
        }
    }

    /// Laser light scattered toward the camera while the ray crosses the sheet in the water:
    /// the Gaussian profile integrated along the ray up to the surface.
    #[inline]
    fn inscatter(&self, f: &Frame, o: &Point3<f64>, d: &Vector3<f64>, t_hit: f64) -> f64 {
        if self.p.inscatter <= 0.0 {
            return 0.0;
        }
        let d0 = f.normal.dot(&(o - f.emitter));
        let dn = f.normal.dot(d);
        let d1 = d0 + dn * t_hit;
        let sig_guess = self.sheet.sigma_at(0.5);
        if d0.signum() == d1.signum() && d0.abs().min(d1.abs()) > 6.0 * sig_guess {
            return 0.0;
        }
        let s_q = if dn.abs() > 1e-12 {
            (-d0 / dn).clamp(0.0, t_hit)
        } else {
            0.0
        };
        let q = o + d * s_q;
        let r_q = (q - f.emitter).norm().max(0.02);
        let sigma = self.sheet.sigma_at(r_q);
        let integral = if dn.abs() > 1e-9 {
            let k = std::f64::consts::SQRT_2 * sigma;
            // Crossing well inside the path: the whole Gaussian is integrated (erf difference 2).
            let span = if d0.signum() != d1.signum() && d0.abs().min(d1.abs()) > 6.0 * sigma {
                2.0
            } else {
                (noise::erf(d1 / k) - noise::erf(d0 / k)).abs()
            };
            (sigma * (std::f64::consts::PI / 2.0).sqrt() / dn.abs()) * span
        } else {
            t_hit * (-0.5 * (d0 / sigma).powi(2)).exp()
        }
        .min(0.05);
        self.laser_level
            * self.p.inscatter
            * integral
            * (self.sheet.sigma_ref_range_m / r_q).powi(2)
            * (-self.p.atten * (s_q + r_q)).exp()
    }

    /// Expected image (DN, before sensor noise) at the reference sheet angle, forward-scatter
    /// blur included.
    pub fn render_radiance(
        &self,
        pose_sim_base: &Isometry3<f64>,
        particle_seed: Option<u64>,
    ) -> Vec<f32> {
        self.render_radiance_at(pose_sim_base, self.reference_angle_rad, particle_seed)
    }

    /// Expected image with the sheet at `sheet_angle_rad` (φ at the exposure).
    pub fn render_radiance_at(
        &self,
        pose_sim_base: &Isometry3<f64>,
        sheet_angle_rad: f64,
        particle_seed: Option<u64>,
    ) -> Vec<f32> {
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let f = self.frame(pose_sim_base, sheet_angle_rad);
        let mut img = vec![0.0f32; w * h];
        let mut mat = vec![0u8; w * h];
        let mut near = vec![false; w * h];
        let mut depth = vec![0.0f32; w * h];
        let mut surf = vec![(0.0f64, 0.0f64); w * h];
        let mut hint = None;
        for i in 0..w * h {
            if i % w == 0 {
                hint = None;
            }
            let s = self.shade(&f, &self.center[i], self.ang[i] as f64, None, hint);
            hint = (s.material == material::SAND).then_some(s.t);
            surf[i] = (s.albedo, s.ks);
            img[i] = s.radiance as f32;
            mat[i] = s.material;
            depth[i] = s.t as f32;
            let foot = s.t * self.ang[i] as f64 / s.cos.max(0.05);
            near[i] = s.delta.abs() < 3.5 * s.sigma + foot;
        }
        let mut rays = Vec::with_capacity(self.p.ss * self.p.ss);
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let m = mat[i];
                let edge = (x > 0 && mat[i - 1] != m)
                    || (x + 1 < w && mat[i + 1] != m)
                    || (y > 0 && mat[i - w] != m)
                    || (y + 1 < h && mat[i + w] != m);
                // At a silhouette the centre may miss the lit surface that part of the pixel sees.
                let near_any = near[i]
                    || (edge
                        && ((x > 0 && near[i - 1])
                            || (x + 1 < w && near[i + 1])
                            || (y > 0 && near[i - w])
                            || (y + 1 < h && near[i + w])));
                if !(near_any || edge) {
                    continue;
                }
                let s = if near_any { self.p.ss } else { self.p.edge_ss };
                if s <= 1 {
                    continue;
                }
                let sub_ang = self.ang[i] as f64 / s as f64;
                let seabed_hint = (m == material::SAND).then_some(depth[i] as f64);
                let cached = self.ss_index[i];
                let slice: &[RayF] = if s == self.p.ss && cached != NOT_CACHED {
                    let k = cached as usize;
                    &self.ss_rays[k..k + s * s]
                } else if s == self.p.edge_ss && !self.edge_rays.is_empty() {
                    &self.edge_rays[i * s * s..(i + 1) * s * s]
                } else {
                    self.subsample_rays(x, y, s, &mut rays);
                    &rays
                };
                let sum: f64 = slice
                    .iter()
                    .map(|r| {
                        self.shade(&f, r, sub_ang, (!edge).then_some(surf[i]), seabed_hint)
                            .radiance
                    })
                    .sum();
                img[i] = (sum / (s * s) as f64) as f32;
            }
        }
        for (v, g) in img.iter_mut().zip(self.vignette.iter()) {
            *v *= *g;
        }
        if let Some(seed) = particle_seed {
            self.particles(&f, &mut img, &depth, seed);
        }
        blur(&mut img, w, h, self.p.blur_px);
        img
    }

    /// Suspended sand grains: small blobs lit by the ambient light, bright when inside the sheet.
    fn particles(&self, f: &Frame, img: &mut [f32], depth: &[f32], seed: u64) {
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let mut rng = noise::rng_for(seed, noise::stream::FRAME, 0x5A4D);
        for _ in 0..self.p.particles {
            let x: f64 = rng.random::<f64>() * w as f64 - 0.5;
            let y: f64 = rng.random::<f64>() * h as f64 - 0.5;
            let frac: f64 = rng.random::<f64>();
            let radius = 0.25e-3 + rng.random::<f64>() * 0.75e-3;
            let (xi, yi) = (
                (x.round().max(0.0) as usize).min(w - 1),
                (y.round().max(0.0) as usize).min(h - 1),
            );
            let i = yi * w + xi;
            let t_hit = depth[i] as f64;
            if !t_hit.is_finite() {
                continue;
            }
            let s = 0.03 + frac * (t_hit - 0.04).max(0.0);
            let r = &self.center[i];
            if !r[0].is_finite() {
                continue;
            }
            let o =
                Point3::from(f.rot * Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64) + f.tr);
            let d = f.rot * Vector3::new(r[3] as f64, r[4] as f64, r[5] as f64);
            let p = o + d * s;
            let delta = f.normal.dot(&(p - f.emitter));
            let r_l = (p - f.emitter).norm();
            let sigma = self.sheet.sigma_at(r_l);
            let lit = (-0.5 * (delta / (sigma + radius)).powi(2)).exp();
            let att = (-self.p.atten * s).exp();
            let value = (0.35 * self.p.ambient_dn
                + 0.8
                    * self.laser_level
                    * lit
                    * (self.sheet.sigma_ref_range_m / r_l).powi(2)
                    * (-self.p.atten * r_l).exp())
                * att;
            let spot = (radius / (s * self.ang[i] as f64)).max(0.3);
            let alpha0 = (spot * spot).min(1.0);
            let reach = (3.0 * spot).ceil() as i64;
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    let (px, py) = (xi as i64 + dx, yi as i64 + dy);
                    if px < 0 || py < 0 || px >= w as i64 || py >= h as i64 {
                        continue;
                    }
                    let dd = (px as f64 - x).powi(2) + (py as f64 - y).powi(2);
                    let a = (alpha0 * (-0.5 * dd / (spot * spot)).exp()) as f32;
                    let k = py as usize * w + px as usize;
                    img[k] = img[k] * (1.0 - a) + value as f32 * a;
                }
            }
        }
    }

    /// One mono8 frame at the reference sheet angle: expected image plus shot and read noise
    /// from the frame's own generator.
    pub fn render(&self, pose_sim_base: &Isometry3<f64>, seed: u64, frame_index: u64) -> Vec<u8> {
        self.render_at(pose_sim_base, self.reference_angle_rad, seed, frame_index)
    }

    /// One mono8 frame with the sheet at `sheet_angle_rad`.
    pub fn render_at(
        &self,
        pose_sim_base: &Isometry3<f64>,
        sheet_angle_rad: f64,
        seed: u64,
        frame_index: u64,
    ) -> Vec<u8> {
        let img = self.render_radiance_at(
            pose_sim_base,
            sheet_angle_rad,
            Some(noise::mix(seed, frame_index)),
        );
        let mut rng = noise::rng_for(seed, noise::stream::FRAME, frame_index);
        let gain = self.p.gain;
        let read2 = self.p.read_noise * self.p.read_noise;
        img.iter()
            .map(|&v| {
                let v = v as f64;
                let sd = (gain * v.max(0.0) + read2).sqrt();
                let z: f64 = rng.sample(StandardNormal);
                (v + sd * z).round().clamp(0.0, 255.0) as u8
            })
            .collect()
    }
}

/// Where the auto-exposure aims and the surface there (mean albedo, specular strength): the top
/// of the first pipe section at 30 % of its length, or the middle of the block's first step.
fn exposure_target(scene: &Scene) -> Option<(Point3<f64>, f64, f64)> {
    let spec = scene.spec();
    if let Some(pipe) = &spec.pipe {
        let sec = pipe
            .segments
            .iter()
            .find(|s| s.kind == super::scene::SegmentKind::Section)?;
        let top_local = Vector3::new(sec.start_m + 0.3 * sec.length_m, 0.0, sec.radius_m);
        return Some((scene.from_local(&top_local), 0.42, 0.15));
    }
    let block = spec.block.as_ref()?;
    let first = block.tiers.first()?;
    let step_end = block.tiers.get(1).map(|t| t.u[0]).unwrap_or(first.u[1]);
    let u = 0.5 * (first.u[0] + step_end);
    let v = 0.5 * (first.v[0] + first.v[1]);
    Some((block.to_sim(&Vector3::new(u, v, first.top_m)), 0.55, 0.05))
}

/// Separable Gaussian blur with clamped borders, rows in parallel (each output pixel sums
/// in the same order as a serial pass, so results do not depend on the thread count).
pub fn blur(img: &mut [f32], w: usize, h: usize, sigma: f64) {
    use rayon::prelude::*;
    if sigma <= 0.0 || w == 0 || h == 0 {
        return;
    }
    let r = (3.0 * sigma).ceil() as i64;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp() as f32)
        .collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|x| *x /= sum);
    let mut tmp = vec![0.0f32; w * h];
    tmp.par_chunks_mut(w)
        .zip(img.par_chunks(w))
        .for_each(|(out, row)| {
            for (x, o) in out.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let xx = (x as i64 + j as i64 - r).clamp(0, w as i64 - 1) as usize;
                    acc += kv * row[xx];
                }
                *o = acc;
            }
        });
    img.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
        for (x, o) in out.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (j, kv) in k.iter().enumerate() {
                let yy = (y as i64 + j as i64 - r).clamp(0, h as i64 - 1) as usize;
                acc += kv * tmp[yy * w + x];
            }
            *o = acc;
        }
    });
}
