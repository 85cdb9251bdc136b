//! The analytic scene: a flanged pipe (surface of revolution about its axis, with smooth
//! defects as radial displacements of its sections) resting on a smooth seabed height field, or
//! the stepped calibration block ([`super::block`]) on a flat floor (a seabed without relief).
//! One description (`SceneSpec`, stored in truth.json) rebuilds exactly the surface that was
//! rendered, so evaluation measures against the same geometry the camera saw.
use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::block::{BlockHit, BlockSpec};
use super::curved::{BendSpec, CurvedPipe};
use super::noise;
use super::relief::ReliefSpec;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DefectKind {
    /// A dent: the surface moves inward by up to `amplitude_m`.
    Depression,
    /// Growth: material on the surface, up to `amplitude_m` high.
    Attachment,
    /// An opening through the pipe wall (the footprint is the hole at the outer surface, cut
    /// radially down to the bore); `amplitude_m` and the profile are unused.
    Leakage,
}

/// A defect on a pipe section. Footprint: an ellipse `length_m` (axial) by `width_m` (arc length
/// on the nominal surface), outside which the surface is nominal; q is the normalised elliptic
/// radius. Radial displacement `amplitude_m · f(q)`:
/// - smooth (`rim_m` absent): f = (1 − q^m)², m = `profile_exponent` (C¹ at the rim; larger m =
///   flatter top);
/// - with definite edges (`rim_m` given): f = 1 (a flat bottom or top) for q ≤ q₁, then a cosine
///   ramp ½(1 + cos π(q − q₁)/(1 − q₁)) to 0 at q = 1 (C¹), q₁ = 1 − `rim_m` / min(semi-axes):
///   the rim is `rim_m` wide across the footprint's shorter semi-axis ([`DefectSpec::flat`]).
///
/// The truth's length and width are the extents at half the peak ([`DefectSpec::half_max_extent`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DefectSpec {
    pub id: String,
    pub kind: DefectKind,
    /// Centre, from the pipe start along the axis, m.
    pub axial_m: f64,
    /// 0 = top; positive clockwise looking along the axis direction (90° = right-hand side).
    pub clock_deg: f64,
    pub length_m: f64,
    pub width_m: f64,
    pub amplitude_m: f64,
    pub profile_exponent: f64,
    /// Width of the steep rim of a flat-bottomed (or flat-topped) defect, m; absent: smooth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rim_m: Option<f64>,
}

// ---- SIMDEF: defect profiles with definite edges, leakage openings ----

/// The radial profile f(q) of a defect, q the normalised elliptic radius of its footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Profile {
    /// (1 − q^m)².
    Smooth { m: f64 },
    /// 1 up to q₁, cosine ramp to 0 at 1.
    Flat { q1: f64 },
}

impl Profile {
    fn of(spec: &DefectSpec) -> Profile {
        match spec.rim_m {
            Some(rim) => {
                let semi = 0.5 * spec.length_m.min(spec.width_m).max(1e-6);
                Profile::Flat {
                    q1: (1.0 - rim.max(1e-6) / semi).clamp(0.0, 1.0 - 1e-6),
                }
            }
            None => Profile::Smooth {
                m: spec.profile_exponent.max(2.0),
            },
        }
    }

    /// q where f = ½: the half-maximum contour.
    fn q_half(self) -> f64 {
        match self {
            Profile::Smooth { m } => (1.0 - std::f64::consts::FRAC_1_SQRT_2).powf(1.0 / m),
            Profile::Flat { q1 } => 0.5 * (1.0 + q1),
        }
    }

    /// max |df/dq| over [0, 1].
    fn max_slope(self) -> f64 {
        match self {
            // Sampled: the smooth profile's bound as it always was (rendering stays bitwise).
            Profile::Smooth { m } => (1..1000)
                .map(|k| {
                    let q = k as f64 / 1000.0;
                    2.0 * m * q.powf(m - 1.0) * (1.0 - q.powf(m))
                })
                .fold(0.0, f64::max),
            // ½ π sin(·) / (1 − q₁) peaks mid-rim.
            Profile::Flat { q1 } => std::f64::consts::FRAC_PI_2 / (1.0 - q1),
        }
    }
}

impl DefectSpec {
    /// A defect with definite edges given by what a report measures: `length_m` × `width_m`
    /// at half the peak displacement, `amplitude_m` deep or high, the rim `rim_m` wide across
    /// the shorter axis. The footprint grows by the outer half of the rim.
    #[allow(clippy::too_many_arguments)]
    pub fn flat(
        id: &str,
        kind: DefectKind,
        axial_m: f64,
        clock_deg: f64,
        length_m: f64,
        width_m: f64,
        amplitude_m: f64,
        rim_m: f64,
    ) -> DefectSpec {
        // Along the shorter semi-axis c (at half maximum) the footprint is c + rim/2 and the
        // profile is elliptic, so every axis scales by the same factor.
        let c = 0.5 * length_m.min(width_m);
        let grow = (c + 0.5 * rim_m) / c.max(1e-9);
        DefectSpec {
            id: id.into(),
            kind,
            axial_m,
            clock_deg,
            length_m: length_m * grow,
            width_m: width_m * grow,
            amplitude_m,
            profile_exponent: 2.0,
            rim_m: Some(rim_m),
        }
    }

    /// A leakage opening `length_m` × `width_m` at the outer surface.
    pub fn leakage(
        id: &str,
        axial_m: f64,
        clock_deg: f64,
        length_m: f64,
        width_m: f64,
    ) -> DefectSpec {
        DefectSpec {
            id: id.into(),
            kind: DefectKind::Leakage,
            axial_m,
            clock_deg,
            length_m,
            width_m,
            amplitude_m: 0.0,
            profile_exponent: 2.0,
            rim_m: None,
        }
    }

    /// (length, width) in m: for a depression or attachment the axial extent and the arc length
    /// on the nominal surface of the region displaced by at least half the peak (the half-maximum
    /// contour is the footprint ellipse scaled by q½); for a leakage opening the hole at the
    /// outer surface.
    pub fn half_max_extent(&self) -> (f64, f64) {
        match self.kind {
            DefectKind::Leakage => (self.length_m, self.width_m),
            _ => {
                let q = Profile::of(self).q_half();
                (self.length_m * q, self.width_m * q)
            }
        }
    }
}

// ---- end SIMDEF ----

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentKind {
    Section,
    Flange,
}

impl SegmentKind {
    /// The material (and renderer primitive id) of the segment's outer surface.
    pub fn material(self) -> u8 {
        match self {
            SegmentKind::Section => material::SECTION,
            SegmentKind::Flange => material::FLANGE,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentSpec {
    pub kind: SegmentKind,
    /// From the pipe start along the axis, m.
    pub start_m: f64,
    pub length_m: f64,
    pub radius_m: f64,
    /// Wall thickness of a hollow section, m (absent: solid, as every scene without a leakage
    /// opening is drawn; a leakage scene gives its sections one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_m: Option<f64>,
    /// A section that is not round (absent: round).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ovality: Option<OvalitySpec>,
}

/// Out-of-roundness of a section: its radius at clock θ is r + ¼·(D_max − D_min)·cos 2(θ − φ),
/// the first even harmonic of an ovalised tube (an ellipse to first order in the
/// out-of-roundness, ≤ 0.01 mm off one for 1 mm on OD 50), so D_max − D_min is exact and the
/// mean diameter stays 2r.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OvalitySpec {
    /// D_max − D_min, m.
    pub out_of_roundness_m: f64,
    /// φ: clock angle of the major axis (0 at the top), deg.
    pub major_axis_clock_deg: f64,
}

impl OvalitySpec {
    /// ¼ (D_max − D_min): the radius's swing about its mean, m.
    pub fn amplitude_m(&self) -> f64 {
        0.25 * self.out_of_roundness_m.abs()
    }

    /// The radius's departure from the mean at clock θ (rad), and its ∂/∂θ, m.
    #[inline]
    pub fn radius_offset_m(&self, theta: f64) -> (f64, f64) {
        let amp = self.amplitude_m();
        let (sin, cos) = (2.0 * (theta - self.major_axis_clock_deg.to_radians())).sin_cos();
        (amp * cos, -2.0 * amp * sin)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PipeSpec {
    /// The axis point at the pipe start (sim world), m.
    pub start: [f64; 3],
    /// Unit axis direction (sim world).
    pub direction: [f64; 3],
    /// Contiguous, in order along the axis. The ends are closed by flat caps.
    pub segments: Vec<SegmentSpec>,
    /// A curved pipe's centreline ([`super::curved`]): segments are then measured along it and
    /// `direction` is the chord. Absent (and no field) for a straight pipe.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bend: Option<BendSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeabedSpec {
    pub seed: u64,
    /// Value-noise octaves [wavelength m, amplitude m] sampled on the grid.
    pub octaves: Vec<[f64; 2]>,
    /// Control-point spacing of the uniform cubic B-spline surface, m.
    pub grid_m: f64,
    pub x_range: [f64; 2],
    pub y_range: [f64; 2],
    /// Sand levels per pipe stretch, added to the height field (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relief: Option<ReliefSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneSpec {
    /// `None` (and no field) in a block scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipe: Option<PipeSpec>,
    /// The stepped block; absent in a pipe scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub block: Option<BlockSpec>,
    pub defects: Vec<DefectSpec>,
    pub seabed: SeabedSpec,
    pub texture_seed: u64,
}

/// Surface kinds; also the primitive id the renderer uses to find silhouettes.
pub mod material {
    pub const MISS: u8 = 0;
    pub const SAND: u8 = 1;
    pub const SECTION: u8 = 2;
    pub const FLANGE: u8 = 3;
    pub const FACE: u8 = 4;
    pub const GROWTH: u8 = 5;
    /// The bore and the cut faces of a leakage opening, seen through the hole.
    pub const BORE: u8 = 6;
    /// Block faces: `BLOCK + 2·tier` for a tier's top, `+ 1` for its sides (one id per face
    /// kind and tier, so every step edge is a silhouette to the renderer).
    pub const BLOCK: u8 = 8;

    pub fn is_block(m: u8) -> bool {
        m >= BLOCK
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub t: f64,
    pub point: Point3<f64>,
    /// Unit normal facing the incoming ray.
    pub normal: Vector3<f64>,
    pub material: u8,
    /// Texture coordinates fixed to the surface: (x, y) on sand, (axial, arc) on the pipe.
    pub uv: (f64, f64),
}

#[derive(Debug, Clone)]
struct Piece {
    x0: f64,
    x1: f64,
    radius: f64,
    material: u8,
    defects: Vec<usize>,
    /// Radial shell that contains the displaced surface.
    r_lo: f64,
    r_hi: f64,
    /// Lipschitz bound of ρ − r_surf along a unit-speed ray.
    lipschitz: f64,
    /// Leakage openings through this piece's wall (indices into `Scene::holes`).
    holes: Vec<usize>,
    /// An ovalised section's out-of-roundness (`None`: round).
    ovality: Option<OvalitySpec>,
}

impl Piece {
    /// The radius without defects at clock θ, and its ∂/∂θ.
    #[inline]
    fn base_radius(&self, theta: f64) -> (f64, f64) {
        match &self.ovality {
            Some(o) => {
                let (offset, slope) = o.radius_offset_m(theta);
                (self.radius + offset, slope)
            }
            None => (self.radius, 0.0),
        }
    }

    fn oval_amplitude(&self) -> f64 {
        self.ovality.map_or(0.0, |o| o.amplitude_m())
    }

    /// Whether the surface departs from the cylinder ρ = radius (defects or ovality), so rays
    /// must march it.
    fn displaced(&self) -> bool {
        !self.defects.is_empty() || self.ovality.is_some()
    }
}

/// A flat annulus across the axis: a pipe end or the step between two pieces. Its radii follow
/// the pieces it joins (an ovalised section's outline).
#[derive(Debug, Clone)]
struct Face {
    x: f64,
    /// Pieces whose outlines bound it inside (`None`: the axis, an end cap) and outside.
    inner: Option<usize>,
    outer: usize,
}

#[derive(Debug, Clone)]
struct Defect {
    x_c: f64,
    theta_c: f64,
    half_l: f64,
    half_w: f64,
    /// Signed: negative for a depression.
    amp: f64,
    /// Nominal radius of the section it sits on.
    radius: f64,
    profile: Profile,
}

impl Defect {
    /// u² + w² (< 1 inside the footprint) at pipe-local axial x and clock angle θ.
    #[inline]
    fn footprint_q2(&self, x: f64, theta: f64) -> f64 {
        let u = (x - self.x_c) / self.half_l;
        let w = self.radius * wrap_angle(theta - self.theta_c) / self.half_w;
        u * u + w * w
    }

    /// (δ, ∂δ/∂x, ∂δ/∂θ) at pipe-local axial x and clock angle θ.
    #[inline]
    fn eval(&self, x: f64, theta: f64) -> (f64, f64, f64) {
        let u = (x - self.x_c) / self.half_l;
        if u.abs() >= 1.0 {
            return (0.0, 0.0, 0.0);
        }
        let w = self.radius * wrap_angle(theta - self.theta_c) / self.half_w;
        let q2 = u * u + w * w;
        if q2 >= 1.0 {
            return (0.0, 0.0, 0.0);
        }
        let m = match self.profile {
            Profile::Smooth { m } => m,
            Profile::Flat { q1 } => {
                let q = q2.sqrt();
                if q <= q1 {
                    return (self.amp, 0.0, 0.0);
                }
                let span = 1.0 - q1;
                let (sin, cos) = (std::f64::consts::PI * (q - q1) / span).sin_cos();
                let delta = self.amp * 0.5 * (1.0 + cos);
                // df/dq / q, as below.
                let k = -self.amp * 0.5 * std::f64::consts::PI * sin / (span * q);
                return (
                    delta,
                    k * u / self.half_l,
                    k * w * self.radius / self.half_w,
                );
            }
        };
        let qm = q2.powf(0.5 * m);
        let one = 1.0 - qm;
        let delta = self.amp * one * one;
        // d/dq (1 − q^m)² / q = −2 m q^(m−2) (1 − q^m)
        let k = -2.0 * self.amp * m * q2.powf(0.5 * m - 1.0) * one;
        (
            delta,
            k * u / self.half_l,
            k * w * self.radius / self.half_w,
        )
    }
}

/// Ray parameters where the ray meets the infinite cylinder ρ = r about the local x axis.
pub(super) fn cylinder_roots(o: &Vector3<f64>, d: &Vector3<f64>, r: f64) -> Option<(f64, f64)> {
    let a = d.y * d.y + d.z * d.z;
    if a < 1e-18 {
        return None;
    }
    let b = o.y * d.y + o.z * d.z;
    let c = o.y * o.y + o.z * o.z - r * r;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    Some(((-b - s) / a, (-b + s) / a))
}

/// The hit with its normal turned to face the incoming ray.
fn face_ray(mut h: LocalHit, d: &Vector3<f64>) -> LocalHit {
    if h.normal.dot(d) > 0.0 {
        h.normal = -h.normal;
    }
    h
}

fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = a % two_pi;
    if a > std::f64::consts::PI {
        a -= two_pi;
    } else if a < -std::f64::consts::PI {
        a += two_pi;
    }
    a
}

/// Seabed: z = h(x, y), a uniform cubic B-spline over a control grid (C², gentle slopes).
#[derive(Debug, Clone)]
struct Seabed {
    nx: usize,
    ny: usize,
    x0: f64,
    y0: f64,
    step: f64,
    c: Vec<f64>,
    relief: Option<ReliefSpec>,
}

#[inline]
fn bspline_weights(u: f64) -> ([f64; 4], [f64; 4]) {
    let u2 = u * u;
    let u3 = u2 * u;
    const S: f64 = 1.0 / 6.0;
    let v = 1.0 - u;
    let w = [
        v * v * v * S,
        (3.0 * u3 - 6.0 * u2 + 4.0) * S,
        (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) * S,
        u3 * S,
    ];
    let dw = [
        -0.5 * v * v,
        1.5 * u2 - 2.0 * u,
        -1.5 * u2 + u + 0.5,
        0.5 * u2,
    ];
    (w, dw)
}

impl Seabed {
    fn new(spec: &SeabedSpec) -> Seabed {
        let step = spec.grid_m.max(1e-4);
        // Capped so a hand-edited truth file cannot ask for an absurd grid (beyond the grid the
        // surface continues from its edge control points).
        let nx = (((spec.x_range[1] - spec.x_range[0]) / step).ceil() as usize + 4).clamp(4, 4096);
        let ny = (((spec.y_range[1] - spec.y_range[0]) / step).ceil() as usize + 4).clamp(4, 4096);
        let x0 = spec.x_range[0] - step;
        let y0 = spec.y_range[0] - step;
        let mut c = vec![0.0; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (x0 + i as f64 * step, y0 + j as f64 * step);
                let mut h = 0.0;
                for (k, o) in spec.octaves.iter().enumerate() {
                    let s = noise::mix(spec.seed, k as u64);
                    h += o[1] * noise::value_noise(s, x / o[0], y / o[0]);
                }
                c[j * nx + i] = h;
            }
        }
        // The seabed mean is the z = 0 datum.
        let mean = c.iter().sum::<f64>() / c.len() as f64;
        c.iter_mut().for_each(|v| *v -= mean);
        Seabed {
            nx,
            ny,
            x0,
            y0,
            step,
            c,
            relief: spec.relief.clone(),
        }
    }

    /// (h, ∂h/∂x, ∂h/∂y): the B-spline roughness plus the relief.
    #[inline]
    fn eval(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let base = self.eval_base(x, y);
        match &self.relief {
            None => base,
            Some(r) => {
                let (h, hx, hy) = r.eval(x, y);
                (base.0 + h, base.1 + hx, base.2 + hy)
            }
        }
    }

    /// The B-spline height field alone.
    #[inline]
    fn eval_base(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let gx = (x - self.x0) / self.step;
        let gy = (y - self.y0) / self.step;
        let fx = noise::fast_floor(gx);
        let fy = noise::fast_floor(gy);
        let (wx, dwx) = bspline_weights(gx - fx);
        let (wy, dwy) = bspline_weights(gy - fy);
        let (ix, iy) = (fx as i64 - 1, fy as i64 - 1);
        let (mut h, mut hx, mut hy) = (0.0, 0.0, 0.0);
        if ix >= 0 && iy >= 0 && ix + 3 < self.nx as i64 && iy + 3 < self.ny as i64 {
            let base = iy as usize * self.nx + ix as usize;
            for b in 0..4 {
                let k = base + b * self.nx;
                let Some(Ok(row)) = self.c.get(k..k + 4).map(<&[f64; 4]>::try_from) else {
                    break;
                };
                let r = wx[0] * row[0] + wx[1] * row[1] + wx[2] * row[2] + wx[3] * row[3];
                let rx = dwx[0] * row[0] + dwx[1] * row[1] + dwx[2] * row[2] + dwx[3] * row[3];
                h += wy[b] * r;
                hx += wy[b] * rx;
                hy += dwy[b] * r;
            }
            return (h, hx / self.step, hy / self.step);
        }
        for (b, (&wyb, &dwyb)) in wy.iter().zip(dwy.iter()).enumerate() {
            let j = (iy + b as i64).clamp(0, self.ny as i64 - 1) as usize;
            let row = &self.c[j * self.nx..(j + 1) * self.nx];
            let (mut r, mut rx) = (0.0, 0.0);
            for a in 0..4 {
                let i = (ix + a as i64).clamp(0, self.nx as i64 - 1) as usize;
                r += wx[a] * row[i];
                rx += dwx[a] * row[i];
            }
            h += wyb * r;
            hx += wyb * rx;
            hy += dwyb * r;
        }
        (h, hx / self.step, hy / self.step)
    }

    fn intersect(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        t_max: f64,
        hint: Option<f64>,
    ) -> Option<(f64, Vector3<f64>)> {
        if d.z > -1e-6 {
            return None;
        }
        let mut t = hint
            .filter(|h| h.is_finite() && *h > 0.0)
            .unwrap_or(-o.z / d.z);
        for _ in 0..30 {
            let p = o + d * t;
            let (h, hx, hy) = self.eval(p.x, p.y);
            let g = p.z - h;
            let dg = d.z - hx * d.x - hy * d.y;
            if dg >= -1e-9 {
                break;
            }
            let dt = g / dg;
            t -= dt;
            // Newton's error after a step is ~ ½·curvature·dt²/|g'|: with the relief's
            // curvature (≲ 50 /m) and dt < 20 µm that is < 1e-8 m, and the normal taken at the
            // previous point is off by < 1e-3 rad.
            if dt.abs() < 2e-5 {
                if t <= 1e-9 || t > t_max {
                    return None;
                }
                let n = Vector3::new(-hx, -hy, 1.0).normalize();
                return Some((t, n));
            }
        }
        None
    }

    /// Distance to the height field: distance to the tangent plane, re-linearised at the foot.
    fn distance(&self, p: &Point3<f64>) -> f64 {
        let (mut fx, mut fy) = (p.x, p.y);
        let mut d = 0.0;
        for _ in 0..3 {
            let (h, hx, hy) = self.eval(fx, fy);
            // Tangent plane through (fx, fy, h) with normal (−hx, −hy, 1).
            let n = Vector3::new(-hx, -hy, 1.0);
            let nn = n.norm();
            let s = ((p.x - fx) * n.x + (p.y - fy) * n.y + (p.z - h) * n.z) / nn;
            d = s;
            fx = p.x - s * n.x / nn;
            fy = p.y - s * n.y / nn;
        }
        d.abs()
    }
}

/// The rebuilt scene, ready for ray queries.
#[derive(Debug, Clone)]
pub struct Scene {
    spec: SceneSpec,
    origin: Point3<f64>,
    /// Columns: pipe-local x (axis), y, z (up, orthogonalised) in sim world.
    rot: Matrix3<f64>,
    length: f64,
    r_max: f64,
    pieces: Vec<Piece>,
    faces: Vec<Face>,
    defects: Vec<Defect>,
    /// Leakage openings (their `amp` is unused).
    holes: Vec<Defect>,
    /// Radius of the pipe's bore, reached only through an opening; `None` without openings.
    bore: Option<f64>,
    seabed: Seabed,
    tex: noise::NoiseTable,
    /// A curved pipe replaces the straight pieces in every surface query.
    curved: Option<CurvedPipe>,
}

/// Ray hit on the pipe in pipe-local coordinates.
#[derive(Debug, Clone, Copy)]
struct LocalHit {
    t: f64,
    normal: Vector3<f64>,
    material: u8,
    p: Vector3<f64>,
}

const EPS_T: f64 = 1e-9;

impl Scene {
    pub fn new(spec: &SceneSpec) -> Scene {
        let no_pipe = PipeSpec {
            start: [0.0; 3],
            direction: [1.0, 0.0, 0.0],
            segments: Vec::new(),
            bend: None,
        };
        let pipe = spec.pipe.as_ref().unwrap_or(&no_pipe);
        let dir = Vector3::from(pipe.direction);
        let xl = if dir.norm() > 1e-12 {
            dir.normalize()
        } else {
            Vector3::x()
        };
        let up = Vector3::z();
        let mut zl = up - xl * xl.dot(&up);
        if zl.norm() < 1e-9 {
            zl = Vector3::y();
        }
        let zl = zl.normalize();
        let yl = zl.cross(&xl);
        let rot = Matrix3::from_columns(&[xl, yl, zl]);
        let mut pieces: Vec<Piece> = pipe
            .segments
            .iter()
            .map(|s| Piece {
                x0: s.start_m,
                x1: s.start_m + s.length_m,
                radius: s.radius_m,
                material: s.kind.material(),
                defects: Vec::new(),
                r_lo: s.radius_m,
                r_hi: s.radius_m,
                lipschitz: 1.0,
                holes: Vec::new(),
                ovality: s.ovality.filter(|o| o.out_of_roundness_m != 0.0),
            })
            .collect();
        for p in pieces.iter_mut() {
            let amp = p.oval_amplitude();
            if amp > 0.0 {
                p.r_lo -= amp;
                p.r_hi += amp;
                // |∂r/∂θ|/ρ ≤ 2·amp/r_lo.
                p.lipschitz += 2.0 * amp / p.r_lo.max(1e-6);
            }
        }
        let length = pieces.last().map(|p| p.x1).unwrap_or(0.0);
        let mut defects = Vec::new();
        let mut holes = Vec::new();
        for d in &spec.defects {
            // A defect belongs to the section that holds its centre.
            let Some(pi) = pieces.iter().position(|p| {
                p.material == material::SECTION && d.axial_m >= p.x0 && d.axial_m < p.x1
            }) else {
                continue;
            };
            let radius = pieces[pi].radius;
            let amp = match d.kind {
                DefectKind::Depression => -d.amplitude_m.abs(),
                DefectKind::Attachment => d.amplitude_m.abs(),
                DefectKind::Leakage => 0.0,
            };
            let profile = Profile::of(d);
            let def = Defect {
                x_c: d.axial_m,
                theta_c: d.clock_deg.to_radians(),
                half_l: 0.5 * d.length_m.max(1e-6),
                half_w: 0.5 * d.width_m.max(1e-6),
                amp,
                radius,
                profile,
            };
            if d.kind == DefectKind::Leakage {
                pieces[pi].holes.push(holes.len());
                holes.push(def);
                continue;
            }
            let gmax = profile.max_slope();
            let slope = amp.abs() * gmax / def.half_l.min(def.half_w);
            let p = &mut pieces[pi];
            p.defects.push(defects.len());
            p.r_lo = p.r_lo.min(radius + amp.min(0.0));
            p.r_hi = p.r_hi.max(radius + amp.max(0.0));
            // |d(ρ − r)/dt| ≤ 1 + |∂r/∂x| + |∂r/∂θ|/ρ, with ρ ≥ r_lo; summed over defects.
            p.lipschitz += 2.0 * slope * radius / p.r_lo.max(1e-6);
            defects.push(def);
        }
        let mut faces = Vec::new();
        if let (Some(first), Some(last)) = (pieces.first(), pieces.last()) {
            faces.push(Face {
                x: first.x0,
                inner: None,
                outer: 0,
            });
            faces.push(Face {
                x: last.x1,
                inner: None,
                outer: pieces.len() - 1,
            });
        }
        for (i, w) in pieces.windows(2).enumerate() {
            let (a, b) = (w[0].radius, w[1].radius);
            if (a - b).abs() > 1e-12 || w[0].oval_amplitude() != w[1].oval_amplitude() {
                let (inner, outer) = if a <= b { (i, i + 1) } else { (i + 1, i) };
                faces.push(Face {
                    x: w[0].x1,
                    inner: Some(inner),
                    outer,
                });
            }
        }
        let r_max = pieces.iter().map(|p| p.r_hi).fold(0.0, f64::max);
        // One bore for the whole pipe, the narrowest section's; a leakage scene whose sections
        // give no wall gets a wall of a fifth of the radius.
        let bore = (!holes.is_empty()).then(|| {
            pipe.segments
                .iter()
                .filter(|s| s.kind == SegmentKind::Section)
                .map(|s| s.radius_m - s.wall_m.unwrap_or(0.2 * s.radius_m))
                .fold(f64::INFINITY, f64::min)
                .max(1e-4)
        });
        Scene {
            spec: spec.clone(),
            origin: Point3::from(pipe.start),
            rot,
            length,
            r_max,
            pieces,
            faces,
            defects,
            holes,
            bore,
            seabed: Seabed::new(&spec.seabed),
            tex: noise::NoiseTable::new(spec.texture_seed),
            curved: pipe.bend.as_ref().map(|b| CurvedPipe::new(pipe, b)),
        }
    }

    pub fn spec(&self) -> &SceneSpec {
        &self.spec
    }

    /// Seabed height and gradient at (x, y), sim world.
    pub fn seabed_height(&self, x: f64, y: f64) -> (f64, f64, f64) {
        self.seabed.eval(x, y)
    }

    pub fn to_local(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.rot.transpose() * (p - self.origin)
    }

    pub fn from_local(&self, l: &Vector3<f64>) -> Point3<f64> {
        self.origin + self.rot * l
    }

    /// Pipe-local clock angle: 0 at the top, positive toward local −y.
    pub fn clock_angle(y: f64, z: f64) -> f64 {
        (-y).atan2(z)
    }

    /// Nominal surface radius plus defects, and its partials (∂r/∂x, ∂r/∂θ), for a piece.
    #[inline]
    fn piece_radius(&self, piece: &Piece, x: f64, theta: f64) -> (f64, f64, f64) {
        let (r0, rt0) = piece.base_radius(theta);
        let (mut r, mut rx, mut rt) = (r0, 0.0, rt0);
        for &k in &piece.defects {
            let (d, dx, dt) = self.defects[k].eval(x, theta);
            r += d;
            rx += dx;
            rt += dt;
        }
        (r, rx, rt)
    }

    /// True pipe surface radius at pipe-local (x, θ), m (nominal where no piece holds x).
    pub fn pipe_radius(&self, x: f64, theta: f64) -> f64 {
        self.pieces
            .iter()
            .find(|p| x >= p.x0 && x <= p.x1)
            .map(|p| self.piece_radius(p, x, theta).0)
            .unwrap_or(0.0)
    }

    #[inline]
    fn surf_f(&self, piece: &Piece, o: &Vector3<f64>, d: &Vector3<f64>, t: f64) -> f64 {
        let p = o + d * t;
        let rho = (p.y * p.y + p.z * p.z).sqrt();
        rho - self.piece_radius(piece, p.x, Self::clock_angle(p.y, p.z)).0
    }

    /// First crossing of a displaced section surface on [t0, t1], by conservative sphere
    /// tracing followed by secant steps.
    fn march_piece(
        &self,
        piece: &Piece,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t0: f64,
        t1: f64,
    ) -> Option<LocalHit> {
        let mut t = t0;
        let mut f = self.surf_f(piece, o, d, t);
        let mut converged = false;
        for _ in 0..2000 {
            if f < 2e-7 {
                converged = true;
                break;
            }
            t += f / piece.lipschitz;
            if t > t1 {
                return None;
            }
            f = self.surf_f(piece, o, d, t);
        }
        if !converged {
            return None;
        }
        for _ in 0..4 {
            let h = 1e-7;
            let f2 = self.surf_f(piece, o, d, t + h);
            let df = (f2 - f) / h;
            if df.abs() < 1e-12 {
                break;
            }
            let step = f / df;
            t -= step;
            f = self.surf_f(piece, o, d, t);
            if step.abs() < 1e-13 {
                break;
            }
        }
        let p = o + d * t;
        if p.x < piece.x0 || p.x > piece.x1 || t <= EPS_T {
            return None;
        }
        let rho = (p.y * p.y + p.z * p.z).sqrt();
        let theta = Self::clock_angle(p.y, p.z);
        let (r, rx, rt) = self.piece_radius(piece, p.x, theta);
        // ∇(ρ − r(x, θ)) with ∇θ = (0, −z, y)/ρ².
        let n = Vector3::new(
            -rx,
            p.y / rho + rt * p.z / (rho * rho),
            p.z / rho - rt * p.y / (rho * rho),
        )
        .normalize();
        let material = if r - piece.base_radius(theta).0 > 0.1e-3 {
            material::GROWTH
        } else {
            piece.material
        };
        Some(LocalHit {
            t,
            normal: n,
            material,
            p,
        })
    }

    /// A face's inner and outer radius at clock θ.
    fn face_radii(&self, face: &Face, theta: f64) -> (f64, f64) {
        let r_in = face
            .inner
            .map_or(0.0, |k| self.pieces[k].base_radius(theta).0);
        (r_in, self.pieces[face.outer].base_radius(theta).0)
    }

    /// Nearest pipe hit in pipe-local coordinates with t in (EPS, t_max).
    fn intersect_pipe_local(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t_max: f64,
    ) -> Option<LocalHit> {
        let a = d.y * d.y + d.z * d.z;
        if a < 1e-18 || self.pieces.is_empty() {
            return None;
        }
        if let Some(inside) = self.ray_from_inside(o, d, t_max) {
            return inside.map(|h| face_ray(h, d));
        }
        let b = o.y * d.y + o.z * d.z;
        let c0 = o.y * o.y + o.z * o.z;
        let roots = |r: f64| -> Option<(f64, f64)> {
            let disc = b * b - a * (c0 - r * r);
            if disc < 0.0 {
                return None;
            }
            let s = disc.sqrt();
            Some(((-b - s) / a, (-b + s) / a))
        };
        let (tb0, tb1) = roots(self.r_max)?;
        if tb1 <= EPS_T || tb0 >= t_max {
            return None;
        }
        // Axial culling over the part of the ray inside the bounding cylinder.
        let xa = o.x + d.x * tb0.max(0.0);
        let xb = o.x + d.x * tb1.min(t_max);
        if xa.max(xb) < -1e-9 || xa.min(xb) > self.length + 1e-9 {
            return None;
        }
        let mut best: Option<LocalHit> = None;
        let mut t_best = t_max;
        let (x_lo, x_hi) = (xa.min(xb) - 1e-9, xa.max(xb) + 1e-9);
        for piece in &self.pieces {
            // Camera rays cross the axis steeply, so most pieces are out of axial reach.
            if piece.x1 < x_lo || piece.x0 > x_hi {
                continue;
            }
            if piece.displaced() {
                if let Some((s0, s1)) = roots(piece.r_hi) {
                    let s0 = s0.max(EPS_T);
                    let s_end = match roots(piece.r_lo) {
                        Some((l0, _)) if l0 > s0 => l0.min(s1),
                        _ => s1,
                    }
                    .min(t_best);
                    if s_end > s0 && self.segment_touches_defects(piece, o, d, s0, s_end) {
                        // The displaced surface lies inside the shell, so the first
                        // crossing in [s0, s_end] is the hit (or there is none).
                        let s_stop = if piece.r_lo < piece.radius {
                            s1.min(t_best)
                        } else {
                            s_end
                        };
                        if let Some(h) = self.march_piece(piece, o, d, s0, s_stop) {
                            let h = match self.opening_at(piece, &h.p) {
                                Some(k) => match self.opening_passage(k, o, d, h.t, t_best) {
                                    Some(h) => h,
                                    None => continue,
                                },
                                None => h,
                            };
                            if h.t < t_best {
                                t_best = h.t;
                                best = Some(h);
                            }
                        }
                        continue;
                    }
                }
            }
            if let Some((t0, t1)) = roots(piece.radius) {
                for t in [t0, t1] {
                    if t > EPS_T && t < t_best {
                        let p = o + d * t;
                        if p.x >= piece.x0 && p.x <= piece.x1 {
                            if let Some(k) = self.opening_at(piece, &p) {
                                if let Some(h) = self.opening_passage(k, o, d, t, t_best) {
                                    t_best = h.t;
                                    best = Some(h);
                                }
                                break;
                            }
                            let rho = (p.y * p.y + p.z * p.z).sqrt();
                            t_best = t;
                            best = Some(LocalHit {
                                t,
                                normal: Vector3::new(0.0, p.y / rho, p.z / rho),
                                material: piece.material,
                                p,
                            });
                            break;
                        }
                    }
                }
            }
        }
        if d.x.abs() > 1e-15 {
            for face in &self.faces {
                if face.x < x_lo || face.x > x_hi {
                    continue;
                }
                let t = (face.x - o.x) / d.x;
                if t > EPS_T && t < t_best {
                    let p = o + d * t;
                    let r = (p.y * p.y + p.z * p.z).sqrt();
                    let (r_in, r_out) = self.face_radii(face, Self::clock_angle(p.y, p.z));
                    if r >= r_in && r <= r_out {
                        t_best = t;
                        best = Some(LocalHit {
                            t,
                            normal: Vector3::x(),
                            material: material::FACE,
                            p,
                        });
                    }
                }
            }
        }
        best.map(|h| face_ray(h, d))
    }

    // ---- SIMDEF: rays through leakage openings ----

    /// The opening of `piece` whose footprint holds the pipe-local point `p`, if any.
    fn opening_at(&self, piece: &Piece, p: &Vector3<f64>) -> Option<usize> {
        if piece.holes.is_empty() {
            return None;
        }
        let theta = Self::clock_angle(p.y, p.z);
        piece
            .holes
            .iter()
            .copied()
            .find(|&k| self.holes[k].footprint_q2(p.x, theta) < 1.0)
    }

    /// Whether (axial x, clock θ) lies in a leakage opening (pipe-local, m and rad).
    pub fn in_opening(&self, x: f64, theta: f64) -> bool {
        self.holes.iter().any(|h| h.footprint_q2(x, theta) < 1.0)
    }

    /// Radius of the bore behind the leakage openings, m (`None`: no openings).
    pub fn bore_radius(&self) -> Option<f64> {
        self.bore
    }

    /// A ray starting inside the pipe's wall envelope: in the bore or inside an opening (the
    /// shadow rays of points seen through an opening). `None`: the origin is outside.
    fn ray_from_inside(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t_max: f64,
    ) -> Option<Option<LocalHit>> {
        let bore = self.bore?;
        if o.x < 0.0 || o.x > self.length {
            return None;
        }
        let rho = o.y.hypot(o.z);
        if rho < bore {
            return Some(self.bore_exit(o, d, EPS_T, t_max));
        }
        let piece = self.pieces.iter().find(|p| o.x >= p.x0 && o.x <= p.x1)?;
        if rho >= piece.radius {
            return None;
        }
        let k = self.opening_at(piece, o)?;
        Some(self.opening_passage(k, o, d, EPS_T, t_max))
    }

    /// Follows a ray that is inside opening `k` at `t_a` (between the bore and the outer
    /// surface): it meets the opening's cut face, or enters the bore and meets its far wall,
    /// or leaves through the opening (`None`).
    fn opening_passage(
        &self,
        k: usize,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t_a: f64,
        t_lim: f64,
    ) -> Option<LocalHit> {
        let hole = &self.holes[k];
        let bore = self.bore?;
        let (_, t_out) = cylinder_roots(o, d, hole.radius)?;
        let (end, into_bore) = match cylinder_roots(o, d, bore) {
            Some((b0, _)) if b0 > t_a => (b0, true),
            _ => (t_out, false),
        };
        let q2_at = |t: f64| {
            let p = o + d * t;
            hole.footprint_q2(p.x, Self::clock_angle(p.y, p.z))
        };
        // The cut face is where the ray leaves the footprint; the wall is a few mm of ray, so
        // 48 samples cannot step over the face (q² is smooth and the footprint convex in (x, θ)).
        const SAMPLES: usize = 48;
        let mut prev = t_a;
        for i in 1..=SAMPLES {
            let t = t_a + (end - t_a) * i as f64 / SAMPLES as f64;
            if q2_at(t) < 1.0 {
                prev = t;
                continue;
            }
            let (mut lo, mut hi) = (prev, t);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if q2_at(mid) < 1.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let t_face = 0.5 * (lo + hi);
            if t_face <= EPS_T || t_face >= t_lim {
                return None;
            }
            let p = o + d * t_face;
            let rho2 = p.y * p.y + p.z * p.z;
            let u = (p.x - hole.x_c) / hole.half_l;
            let w =
                hole.radius * wrap_angle(Self::clock_angle(p.y, p.z) - hole.theta_c) / hole.half_w;
            // ∇(u² + w²) with ∇θ = (0, −z, y)/ρ².
            let g_theta = 2.0 * w * hole.radius / hole.half_w;
            let normal = Vector3::new(
                2.0 * u / hole.half_l,
                -g_theta * p.z / rho2,
                g_theta * p.y / rho2,
            )
            .normalize();
            return Some(LocalHit {
                t: t_face,
                normal,
                material: material::BORE,
                p,
            });
        }
        if into_bore {
            self.bore_exit(o, d, end, t_lim)
        } else {
            None
        }
    }

    /// A ray inside the bore from `t_from` on: the bore's far wall, an end cap from inside, or
    /// another opening it leaves through.
    fn bore_exit(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t_from: f64,
        t_lim: f64,
    ) -> Option<LocalHit> {
        let bore = self.bore?;
        let (_, b1) = cylinder_roots(o, d, bore)?;
        let p = o + d * b1;
        if p.x < 0.0 || p.x > self.length {
            if d.x.abs() < 1e-15 {
                return None;
            }
            let x_cap = if d.x > 0.0 { self.length } else { 0.0 };
            let t = (x_cap - o.x) / d.x;
            return (t > t_from && t < t_lim).then(|| LocalHit {
                t,
                normal: Vector3::x(),
                material: material::FACE,
                p: o + d * t,
            });
        }
        if b1 <= t_from || b1 >= t_lim {
            return None;
        }
        let piece = self.pieces.iter().find(|q| p.x >= q.x0 && p.x <= q.x1)?;
        if let Some(k) = self.opening_at(piece, &p) {
            return self.opening_passage(k, o, d, b1, t_lim);
        }
        let rho = p.y.hypot(p.z);
        Some(LocalHit {
            t: b1,
            normal: Vector3::new(0.0, p.y / rho, p.z / rho),
            material: material::BORE,
            p,
        })
    }

    // ---- end SIMDEF ----

    /// Whether the ray segment [s0, s1] passes over any defect footprint of the piece (the
    /// polar angle of a point moving on a line is monotonic, so end angles bound it).
    fn segment_touches_defects(
        &self,
        piece: &Piece,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        s0: f64,
        s1: f64,
    ) -> bool {
        if piece.ovality.is_some() {
            return true;
        }
        let pa = o + d * s0;
        let pb = o + d * s1;
        let (xa, xb) = (pa.x.min(pb.x), pa.x.max(pb.x));
        piece.defects.iter().any(|&k| {
            let df = &self.defects[k];
            if xb < df.x_c - df.half_l || xa > df.x_c + df.half_l {
                return false;
            }
            // Angles compared through dot and cross products with the footprint's centre
            // direction (clock θ ↔ (y, z) = (−sin θ, cos θ)), so no atan2 per ray.
            let (cy, cz) = (-df.theta_c.sin(), df.theta_c.cos());
            let cos_h = (df.half_w / df.radius).min(std::f64::consts::PI).cos();
            let inside = |y: f64, z: f64| cy * y + cz * z >= (y * y + z * z).sqrt() * cos_h;
            let side = |y: f64, z: f64| cy * z - cz * y;
            inside(pa.y, pa.z)
                || inside(pb.y, pb.z)
                || (side(pa.y, pa.z).signum() != side(pb.y, pb.z).signum()
                    && cy * pa.y + cz * pa.z > 0.0
                    && cy * pb.y + cz * pb.z > 0.0)
        })
    }

    /// Nearest surface hit (pipe or seabed) of a ray in sim world; `dir` must be unit.
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>, t_max: f64) -> Option<Hit> {
        self.intersect_hinted(origin, dir, t_max, None)
    }

    /// As `intersect`; `seabed_hint` (a nearby ray's seabed range) only speeds up the
    /// height-field solve, the root it converges to is the same.
    pub fn intersect_hinted(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        t_max: f64,
        seabed_hint: Option<f64>,
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let lo = self.to_local(origin);
        let ld = self.rot.transpose() * dir;
        let mut t_lim = t_max;
        if let Some(c) = &self.curved {
            best = c.intersect(origin, dir, t_max);
            t_lim = best.map_or(t_max, |h| h.t);
        } else if let Some(h) = self.intersect_pipe_local(&lo, &ld, t_max) {
            t_lim = h.t;
            let theta = Self::clock_angle(h.p.y, h.p.z);
            best = Some(Hit {
                t: h.t,
                point: self.from_local(&h.p),
                normal: self.rot * h.normal,
                material: h.material,
                uv: (h.p.x, theta * self.pieces[0].radius),
            });
        }
        if let Some(h) = self
            .spec
            .block
            .as_ref()
            .and_then(|b| b.intersect(origin, dir, EPS_T, t_lim))
        {
            t_lim = h.t;
            best = Some(Self::block_hit(&h));
        }
        if let Some((t, n)) = self.seabed.intersect(origin, dir, t_lim, seabed_hint) {
            if t < t_lim {
                let p = origin + dir * t;
                best = Some(Hit {
                    t,
                    point: p,
                    normal: n,
                    material: material::SAND,
                    uv: (p.x, p.y),
                });
            }
        }
        best
    }

    fn block_hit(h: &BlockHit) -> Hit {
        Hit {
            t: h.t,
            point: h.point,
            normal: h.normal,
            material: material::BLOCK + 2 * h.tier.min(60) as u8 + u8::from(!h.top),
            uv: h.uv,
        }
    }

    pub fn block(&self) -> Option<&BlockSpec> {
        self.spec.block.as_ref()
    }

    /// Whether the pipe or the block hides `to` from `from` (laser shadowing; the seabed's
    /// relief cannot hide a point from an emitter 0.3 m above it).
    pub fn occluded(&self, from: &Point3<f64>, to: &Point3<f64>) -> bool {
        self.pipe_blocks(from, to) || self.block().is_some_and(|b| b.blocks(from, to))
    }

    /// Highest point of the object on the seabed (pipe top with its tallest defect, or the
    /// block's top tier), sim z, m.
    pub fn object_top_z(&self) -> f64 {
        match (&self.spec.pipe, &self.spec.block) {
            (Some(pipe), _) => {
                let r_max = pipe.segments.iter().map(|g| g.radius_m).fold(0.0, f64::max)
                    + self
                        .spec
                        .defects
                        .iter()
                        .map(|d| d.amplitude_m)
                        .fold(0.0, f64::max);
                pipe.start[2] + r_max
            }
            (None, Some(b)) => b.top_z(),
            (None, None) => 0.0,
        }
    }

    /// Distance from a point to the object on the seabed (pipe or block), m.
    pub fn object_surface_distance(&self, p_sim: Point3<f64>) -> f64 {
        let block = self
            .block()
            .map(|b| b.surface_distance(&p_sim))
            .unwrap_or(f64::INFINITY);
        self.pipe_surface_distance(p_sim).min(block)
    }

    /// Whether the pipe blocks the straight segment from `from` to `to` (laser shadowing; the
    /// seabed's few-mm relief cannot hide a point from an emitter 0.3 m above it).
    pub fn pipe_blocks(&self, from: &Point3<f64>, to: &Point3<f64>) -> bool {
        let v = to - from;
        let len = v.norm();
        if len < 1e-12 {
            return false;
        }
        let d = v / len;
        if let Some(c) = &self.curved {
            return c.intersect(&(from + d * 2e-7), &d, len).is_some();
        }
        let lo = self.to_local(&(from + d * 2e-7));
        let ld = self.rot.transpose() * d;
        self.intersect_pipe_local(&lo, &ld, len).is_some()
    }

    /// Ambient visibility of the seabed next to the pipe: the fraction of the overhead light the
    /// pipe does not hide (the sand under a free span is darker, as edge detection sees it).
    pub fn ambient_visibility(&self, p: &Point3<f64>, material: u8) -> f64 {
        if material != material::SAND {
            return 1.0;
        }
        let (x, dist) = match &self.curved {
            Some(c) => c.axial_and_distance(p),
            None => {
                let l = self.to_local(p);
                (l.x, (l.y * l.y + l.z * l.z).sqrt())
            }
        };
        let r = self.pieces.first().map(|p| p.radius).unwrap_or(0.0);
        let dist = dist.max(1e-9);
        let along = if x < 0.0 {
            (-x / (2.0 * r)).min(1.0)
        } else if x > self.length {
            ((x - self.length) / (2.0 * r)).min(1.0)
        } else {
            0.0
        };
        let x = (r / dist).min(1.0);
        // asin(x)/(π/2) by its series: a shading weight needs no libm call per sand sample.
        let ang = (x * (1.0 + x * x * (1.0 / 6.0 + x * x * 0.075)) / std::f64::consts::FRAC_PI_2)
            .min(1.0);
        1.0 - 0.7 * ang * (1.0 - along)
    }

    /// Albedo and specular strength of a surface point; `footprint` (m) band-limits texture.
    pub fn albedo(&self, hit: &Hit, footprint: f64) -> (f64, f64) {
        let (u, v) = hit.uv;
        match hit.material {
            material::SAND => {
                const SAND: [[f64; 2]; 6] = [
                    [0.016, 0.07],
                    [0.008, 0.07],
                    [0.004, 0.08],
                    [0.002, 0.08],
                    [0.001, 0.07],
                    [0.0005, 0.06],
                ];
                let a = 0.5 + self.tex.fbm(1, u, v, &SAND, footprint);
                (a.clamp(0.05, 0.95), 0.0)
            }
            material::SECTION => {
                const PAINT: [[f64; 2]; 4] =
                    [[0.03, 0.05], [0.008, 0.04], [0.002, 0.03], [0.0008, 0.02]];
                let a = 0.42 + self.tex.fbm(2, u, v, &PAINT, footprint);
                (a.clamp(0.05, 0.95), 0.15)
            }
            material::FLANGE => {
                const METAL: [[f64; 2]; 3] = [[0.01, 0.04], [0.003, 0.03], [0.001, 0.02]];
                let a = 0.6 + self.tex.fbm(3, u, v, &METAL, footprint);
                (a.clamp(0.05, 0.95), 0.6)
            }
            material::GROWTH => {
                const GROWTH: [[f64; 2]; 4] =
                    [[0.006, 0.08], [0.003, 0.07], [0.0015, 0.06], [0.0007, 0.05]];
                let a = 0.3 + self.tex.fbm(4, u, v, &GROWTH, footprint);
                (a.clamp(0.05, 0.95), 0.0)
            }
            material::BORE => {
                // The unpainted inside and the cut, dull and in the pipe's own shade.
                const STEEL: [[f64; 2]; 2] = [[0.004, 0.04], [0.001, 0.03]];
                let a = 0.25 + self.tex.fbm(6, u, v, &STEEL, footprint);
                (a.clamp(0.05, 0.95), 0.05)
            }
            m if material::is_block(m) => {
                // Machined and painted: a mottled finish with detail down to the sub-mm scale
                // the image aid tracks, darker on the sides than on the tops.
                const PAINT: [[f64; 2]; 5] = [
                    [0.02, 0.06],
                    [0.008, 0.06],
                    [0.003, 0.06],
                    [0.0015, 0.05],
                    [0.0007, 0.04],
                ];
                let base = if (m - material::BLOCK) % 2 == 0 {
                    0.55
                } else {
                    0.45
                };
                let a = base + self.tex.fbm(5, u, v, &PAINT, footprint);
                (a.clamp(0.05, 0.95), 0.05)
            }
            _ => (0.5, 0.2),
        }
    }

    /// Unsigned distance (m) from a point to the pipe surface alone: exact on the surface of
    /// revolution (sections, flanges, faces, caps), first-order near defects.
    pub fn pipe_surface_distance(&self, p_sim: Point3<f64>) -> f64 {
        if let Some(c) = &self.curved {
            return c.surface_distance(&p_sim);
        }
        let l = self.to_local(&p_sim);
        let rho = l.y.hypot(l.z);
        let theta = Self::clock_angle(l.y, l.z);
        let seg = |ax: f64, ar: f64, bx: f64, br: f64| -> f64 {
            let (vx, vr) = (bx - ax, br - ar);
            let len2 = vx * vx + vr * vr;
            let s = if len2 > 0.0 {
                (((l.x - ax) * vx + (rho - ar) * vr) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (l.x - ax - s * vx).hypot(rho - ar - s * vr)
        };
        let mut best = f64::INFINITY;
        for piece in &self.pieces {
            // In an opening (its cut faces included, q² = 1 up to rounding): the bore below or
            // the cut face beside, first order.
            let opening = piece
                .holes
                .iter()
                .map(|&k| (&self.holes[k], self.holes[k].footprint_q2(l.x, theta)))
                .find(|(_, q2)| *q2 < 1.0 + 1e-6 && rho <= piece.radius);
            let d = if let (Some((hole, q2)), Some(bore)) = (opening, self.bore) {
                let to_face = (1.0 - q2.sqrt()).abs() * hole.half_l.min(hole.half_w);
                (rho - bore).abs().min(to_face)
            } else if l.x >= piece.x0 && l.x <= piece.x1 {
                let (r, rx, rt) = self.piece_radius(piece, l.x, theta);
                let g2 = rx * rx + (rt / piece.radius) * (rt / piece.radius);
                (rho - r).abs() / (1.0 + g2).sqrt()
            } else {
                seg(piece.x0, piece.radius, piece.x1, piece.radius)
            };
            best = best.min(d);
        }
        for f in &self.faces {
            let (r_in, r_out) = self.face_radii(f, theta);
            best = best.min(seg(f.x, r_in, f.x, r_out));
        }
        if let Some(bore) = self.bore {
            // A pipe with openings is hollow: its bore is a surface along the whole length.
            if l.x >= 0.0 && l.x <= self.length {
                best = best.min((rho - bore).abs());
            }
        }
        best
    }

    /// Unsigned distance (m) from a point to the nearest true surface (pipe or block, or seabed).
    pub fn surface_distance(&self, p_sim: Point3<f64>) -> f64 {
        self.object_surface_distance(p_sim)
            .min(self.seabed.distance(&p_sim))
    }

    /// Distance from a point to the seabed alone, m.
    pub fn seabed_distance(&self, p_sim: Point3<f64>) -> f64 {
        self.seabed.distance(&p_sim)
    }

    /// Pipe length along its axis (a curved pipe's: along its centreline), m.
    pub fn pipe_length(&self) -> f64 {
        self.length
    }

    // ---- curved pipes (src/sim/curved.rs) ----

    /// The curved pipe, if the pipe bends.
    pub fn curved(&self) -> Option<&CurvedPipe> {
        self.curved.as_ref()
    }

    /// The point on the pipe axis (a curved pipe's centreline) `s` metres from the pipe start.
    pub fn axis_point(&self, s: f64) -> Point3<f64> {
        match &self.curved {
            Some(c) => c.axis_point(s),
            None => self.from_local(&Vector3::new(s, 0.0, 0.0)),
        }
    }

    /// Range of pipe-local x (along the axis, or a curved pipe's chord) the pipe covers, m.
    pub fn pipe_axial_extent(&self) -> [f64; 2] {
        match &self.curved {
            Some(c) => c.chord_extent(&self.origin, &self.rot.column(0).into_owned()),
            None => [0.0, self.length],
        }
    }
}
