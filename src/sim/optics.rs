//! The simulator's own camera physics: in-air pinhole with Brown–Conrady distortion behind a flat
//! port (air → glass → water, exact Snell refraction at both faces). Kept separate from
//! `crate::camera` on purpose: the ground truth must not share code with what it checks.
//!
//! Pixel convention: pixel (u, v) has its centre at integer coordinates (OpenCV).
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub skew: f64,
}

/// Brown–Conrady distortion, OpenCV order [k1, k2, p1, p2, k3].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BrownConrady {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl BrownConrady {
    pub fn from_array(d: [f64; 5]) -> Self {
        BrownConrady {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        }
    }

    pub fn to_array(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Forward model: ideal normalised coordinates → distorted normalised coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Jacobian of `distort` as [[dxd/dx, dxd/dy], [dyd/dx, dyd/dy]].
    pub fn jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let dr = self.k1 + 2.0 * self.k2 * r2 + 3.0 * self.k3 * r2 * r2;
        let cross = 2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        [
            [
                radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
                cross,
            ],
            [
                cross,
                radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
            ],
        ]
    }

    /// Inverse of `distort` by Newton's method; `None` when it does not converge (outside the
    /// region where the polynomial is invertible).
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-15 && ey.abs() < 1e-15 {
                return Some((x, y));
            }
            let j = self.jacobian(x, y);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if det.abs() < 1e-12 || !det.is_finite() {
                return None;
            }
            let dx = (j[1][1] * ex - j[0][1] * ey) / det;
            let dy = (-j[1][0] * ex + j[0][0] * ey) / det;
            x -= dx;
            y -= dy;
            if dx.abs() < 1e-16 && dy.abs() < 1e-16 {
                return Some((x, y));
            }
        }
        let (fx, fy) = self.distort(x, y);
        ((fx - xd).abs() < 1e-12 && (fy - yd).abs() < 1e-12).then_some((x, y))
    }
}

/// A flat window: two parallel faces with a common normal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlatPort {
    /// Unit normal pointing from the camera into the water (camera frame).
    pub normal: Vector3<f64>,
    /// Lens centre to the inner face along the normal, m.
    pub d0: f64,
    pub thickness: f64,
    pub n_glass: f64,
    pub n_water: f64,
}

/// Snell's law in vector form. `i` is the unit incident direction, `n` the unit face normal on
/// the side the light goes to (i·n > 0), `eta` = n_from / n_to. `None` on total internal
/// reflection.
pub fn refract(i: &Vector3<f64>, n: &Vector3<f64>, eta: f64) -> Option<Vector3<f64>> {
    let cos_i = i.dot(n);
    if cos_i <= 0.0 {
        return None;
    }
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some(eta * i + (cos_t - eta * cos_i) * n)
}

/// A ray in water leaving the outer port face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Point3<f64>,
    /// Unit direction.
    pub dir: Vector3<f64>,
}

/// Where a ray crosses the port, for inspection and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PortTrace {
    pub air_dir: Vector3<f64>,
    pub inner_point: Point3<f64>,
    pub glass_dir: Vector3<f64>,
    pub outer_point: Point3<f64>,
    pub water_dir: Vector3<f64>,
}

impl FlatPort {
    /// Trace an in-air ray from the lens centre through both faces.
    pub fn trace(&self, air_dir: &Vector3<f64>) -> Option<PortTrace> {
        let a = air_dir.normalize();
        let n = self.normal;
        let cos_a = a.dot(&n);
        if cos_a <= 1e-9 {
            return None;
        }
        let inner_point = Point3::from(a * (self.d0 / cos_a));
        let g = refract(&a, &n, 1.0 / self.n_glass)?;
        let outer_point = inner_point + g * (self.thickness / g.dot(&n));
        let w = refract(&g, &n, self.n_glass / self.n_water)?;
        Some(PortTrace {
            air_dir: a,
            inner_point,
            glass_dir: g,
            outer_point,
            water_dir: w,
        })
    }

    /// Find the in-air direction whose refracted ray passes through `p` (camera frame, in water).
    /// The whole path lies in the plane of the port normal and `p`, so this is a 1-D solve for
    /// s = sin(angle to the normal in air) of
    /// ρ(s) = d0·tan θa + t·tan θg + D·tan θw = ρ_p, with D the water depth beyond the port.
    pub fn air_direction_to(&self, p: &Point3<f64>) -> Option<Vector3<f64>> {
        let n = self.normal;
        let v = p.coords;
        let along = v.dot(&n);
        let depth = along - self.d0 - self.thickness;
        if depth <= 0.0 {
            return None;
        }
        let perp = v - along * n;
        let rho_p = perp.norm();
        if rho_p < 1e-15 {
            return Some(n);
        }
        let e = perp / rho_p;
        // tan(asin(s/m)) and its derivative in s.
        let f = |s: f64, m: f64| {
            let q = s / m;
            let c2 = 1.0 - q * q;
            (q / c2.sqrt(), 1.0 / (m * c2 * c2.sqrt()))
        };
        let smax = 1.0f64.min(self.n_water).min(self.n_glass) * (1.0 - 1e-12);
        let rho = |s: f64| {
            let (a0, a1) = f(s, 1.0);
            let (g0, g1) = f(s, self.n_glass);
            let (w0, w1) = f(s, self.n_water);
            (
                self.d0 * a0 + self.thickness * g0 + depth * w0 - rho_p,
                self.d0 * a1 + self.thickness * g1 + depth * w1,
            )
        };
        // ρ(s) is increasing and convex on [0, smax): safeguarded Newton inside a bracket.
        let (mut lo, mut hi) = (0.0f64, smax);
        let mut s = (self.n_water * rho_p / along.hypot(rho_p)).min(0.5 * smax);
        for _ in 0..100 {
            let (r, dr) = rho(s);
            if r.abs() < 1e-15 {
                break;
            }
            if r > 0.0 {
                hi = s;
            } else {
                lo = s;
            }
            let mut next = s - r / dr;
            if !(next > lo && next < hi && next.is_finite()) {
                next = 0.5 * (lo + hi);
            }
            if (next - s).abs() < 1e-16 {
                s = next;
                break;
            }
            s = next;
        }
        let c = (1.0 - s * s).sqrt();
        Some(c * n + s * e)
    }
}

/// The complete simulated camera: pixel ↔ ray in water.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    pub width: u32,
    pub height: u32,
    pub k: Intrinsics,
    pub dist: BrownConrady,
    pub port: FlatPort,
}

impl CameraModel {
    /// Pixel → distorted normalised coordinates.
    pub fn pixel_to_distorted(&self, u: f64, v: f64) -> (f64, f64) {
        let yd = (v - self.k.cy) / self.k.fy;
        let xd = (u - self.k.cx - self.k.skew * yd) / self.k.fx;
        (xd, yd)
    }

    pub fn distorted_to_pixel(&self, xd: f64, yd: f64) -> (f64, f64) {
        (
            self.k.fx * xd + self.k.skew * yd + self.k.cx,
            self.k.fy * yd + self.k.cy,
        )
    }

    /// In-air unit direction of the chief ray through a pixel (inverse distortion by Newton).
    pub fn pixel_air_dir(&self, u: f64, v: f64) -> Option<Vector3<f64>> {
        let (xd, yd) = self.pixel_to_distorted(u, v);
        let (x, y) = self.dist.undistort(xd, yd)?;
        Some(Vector3::new(x, y, 1.0).normalize())
    }

    /// Pixel → ray in water (camera frame), exact: undistort, then refract at both port faces.
    pub fn pixel_ray(&self, u: f64, v: f64) -> Option<Ray> {
        let a = self.pixel_air_dir(u, v)?;
        let t = self.port.trace(&a)?;
        Some(Ray {
            origin: t.outer_point,
            dir: t.water_dir,
        })
    }

    /// Forward projection of a point in water (camera frame) to its pixel.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        let a = self.port.air_direction_to(p)?;
        if a.z <= 1e-9 {
            return None;
        }
        let (xd, yd) = self.dist.distort(a.x / a.z, a.y / a.z);
        Some(self.distorted_to_pixel(xd, yd))
    }

    /// In-air normalised coordinates of a pixel's chief ray (for vignetting).
    pub fn air_cos(&self, u: f64, v: f64) -> Option<f64> {
        self.pixel_air_dir(u, v).map(|a| a.z)
    }
}
