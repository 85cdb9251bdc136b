//! Camera models used by the reconstruction: pinhole + Brown–Conrady distortion, optionally
//! behind a flat refractive port. Everything here maps a pixel to the ray that produced it.
//!
//! Two models, as `calib.json` names them:
//! - `pinhole-brown`: single viewpoint. Refraction is assumed folded into K and dist by a
//!   calibration done in water (the paper's SVP approximation, section 4.1).
//! - `flat-port`: in-air lens intrinsics plus an exact flat-port model (Snell's law at the
//!   inner and outer glass faces), so rays in water start on the outer glass face.
use crate::calib::{CameraCalib, FlatPort};
use nalgebra::{Point3, Vector2, Vector3};

pub mod port;
pub mod undistort;

/// A ray in the camera frame; `dir` is a unit vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Point3<f64>,
    pub dir: Vector3<f64>,
}

/// Pinhole intrinsics with Brown–Conrady distortion on normalised coordinates (OpenCV order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeBrown {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub skew: f64,
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl PinholeBrown {
    pub fn from_calib(c: &CameraCalib) -> Self {
        PinholeBrown {
            fx: c.k[0],
            fy: c.k[1],
            cx: c.k[2],
            cy: c.k[3],
            skew: c.k[4],
            k1: c.dist[0],
            k2: c.dist[1],
            p1: c.dist[2],
            p2: c.dist[3],
            k3: c.dist[4],
        }
    }

    /// Forward distortion of an ideal normalised point.
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Jacobian of `distort` at `p`, row-major [[dxd/dx, dxd/dy], [dyd/dx, dyd/dy]].
    pub fn distort_jacobian(&self, p: Vector2<f64>) -> [[f64; 2]; 2] {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let dradial_dr2 = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let (dr2x, dr2y) = (2.0 * x, 2.0 * y);
        [
            [
                radial + x * dradial_dr2 * dr2x + 2.0 * self.p1 * y + self.p2 * (dr2x + 4.0 * x),
                x * dradial_dr2 * dr2y + 2.0 * self.p1 * x + self.p2 * dr2y,
            ],
            [
                y * dradial_dr2 * dr2x + self.p1 * dr2x + 2.0 * self.p2 * y,
                radial + y * dradial_dr2 * dr2y + self.p1 * (dr2y + 4.0 * y) + 2.0 * self.p2 * x,
            ],
        ]
    }

    /// Inverse of `distort` (Newton, [`undistort::NewtonConfig`] defaults: round trip below
    /// 1e-9 px wherever the model is invertible); returns the last iterate where it is not.
    pub fn undistort(&self, pd: Vector2<f64>) -> Vector2<f64> {
        undistort::undistort_newton(self, pd, &undistort::NewtonConfig::default()).point
    }

    /// Pixel → distorted normalised coordinates (inverse of K, including skew).
    pub fn pixel_to_distorted(&self, u: f64, v: f64) -> Vector2<f64> {
        let y = (v - self.cy) / self.fy;
        let x = (u - self.cx - self.skew * y) / self.fx;
        Vector2::new(x, y)
    }

    pub fn distorted_to_pixel(&self, p: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.fx * p.x + self.skew * p.y + self.cx,
            self.fy * p.y + self.cy,
        )
    }

    /// Ideal normalised coordinates (z = 1) of the ray through pixel (u, v).
    pub fn pixel_to_normalized(&self, u: f64, v: f64) -> Vector2<f64> {
        self.undistort(self.pixel_to_distorted(u, v))
    }

    /// Projects a camera-frame point with no refraction; None behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Vector2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        Some(self.distorted_to_pixel(self.distort(Vector2::new(p.x / p.z, p.y / p.z))))
    }
}

/// Refracts unit direction `d` at an interface with unit normal `n` (pointing along the
/// travel direction) from index `n1` into `n2`. None on total internal reflection.
pub fn refract(d: &Vector3<f64>, n: &Vector3<f64>, n1: f64, n2: f64) -> Option<Vector3<f64>> {
    let cos_i = d.dot(n);
    let eta = n1 / n2;
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t > 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    // Tangential part scales by eta; the normal part is rebuilt with the same sign as d·n.
    let t = eta * (d - cos_i * n) + cos_i.signum() * cos_t * n;
    Some(t.normalize())
}

/// The camera as the reconstruction sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    pub lens: PinholeBrown,
    pub port: Option<FlatPort>,
    pub width: u32,
    pub height: u32,
}

impl CameraModel {
    pub fn from_calib(c: &CameraCalib) -> Self {
        CameraModel {
            lens: PinholeBrown::from_calib(c),
            port: if c.model == "flat-port" {
                c.port.clone()
            } else {
                None
            },
            width: c.width,
            height: c.height,
        }
    }

    /// The ray in the scene medium that images onto pixel (u, v). Without a port this is the
    /// single-viewpoint ray from the optical centre; with a port it is the refracted ray
    /// leaving the outer glass face. None when the ray cannot leave the housing.
    pub fn back_project(&self, u: f64, v: f64) -> Option<Ray> {
        let xn = self.lens.pixel_to_normalized(u, v);
        let d_air = Vector3::new(xn.x, xn.y, 1.0).normalize();
        let Some(port) = &self.port else {
            return Some(Ray {
                origin: Point3::origin(),
                dir: d_air,
            });
        };
        let n = Vector3::from(port.normal).normalize();
        let cos_air = d_air.dot(&n);
        if cos_air <= 1e-9 {
            return None;
        }
        // Inner face: the plane n·x = d0.
        let p_inner = Point3::from(d_air * (port.d0_m / cos_air));
        let d_glass = refract(&d_air, &n, 1.0, port.n_glass)?;
        let p_outer = p_inner + d_glass * (port.glass_thickness_m / d_glass.dot(&n));
        let d_water = refract(&d_glass, &n, port.n_glass, port.n_water)?;
        Some(Ray {
            origin: p_outer,
            dir: d_water,
        })
    }
}

/// Intersection of a ray with the plane a x + b y + c z + d = 0; None when the ray is parallel
/// to it within `min_cos` or the hit lies behind the ray origin.
pub fn intersect_plane(ray: &Ray, plane: &[f64; 4], min_cos: f64) -> Option<Point3<f64>> {
    let n = Vector3::new(plane[0], plane[1], plane[2]);
    let denom = n.dot(&ray.dir);
    if denom.abs() < min_cos * n.norm() {
        return None;
    }
    let t = -(n.dot(&ray.origin.coords) + plane[3]) / denom;
    (t > 0.0).then(|| ray.origin + ray.dir * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lens() -> PinholeBrown {
        // The paper's strongly distorted Camera_D coefficients.
        PinholeBrown {
            fx: 800.0,
            fy: 805.0,
            cx: 330.0,
            cy: 245.0,
            skew: 0.0,
            k1: 0.2196,
            k2: 0.2110,
            p1: 0.0066,
            p2: -0.0095,
            k3: 0.9013,
        }
    }

    #[test]
    fn undistort_inverts_distort_over_the_whole_image() {
        let l = lens();
        let mut worst: f64 = 0.0;
        for v in (0..480).step_by(16) {
            for u in (0..640).step_by(16) {
                let pd = l.pixel_to_distorted(u as f64, v as f64);
                let p = l.undistort(pd);
                let back = l.distorted_to_pixel(l.distort(p));
                worst = worst.max((back - Vector2::new(u as f64, v as f64)).norm());
            }
        }
        assert!(worst < 1e-6, "worst round trip {worst} px");
    }

    #[test]
    fn refraction_obeys_snell() {
        let n = Vector3::z();
        let d = Vector3::new(0.3, -0.2, 1.0).normalize();
        let t = refract(&d, &n, 1.0, 1.458).unwrap();
        let sin_i = d.cross(&n).norm();
        let sin_t = t.cross(&n).norm();
        assert!((sin_i - 1.458 * sin_t).abs() < 1e-12);
        // Refracted ray stays in the plane of incidence.
        assert!(d.cross(&n).normalize().dot(&t).abs() < 1e-12);
    }

    #[test]
    fn flat_port_ray_meets_water_at_the_analytic_angle() {
        let port = FlatPort {
            normal: [0.0, 0.0, 1.0],
            d0_m: 0.000545,
            glass_thickness_m: 0.005,
            n_glass: 1.458,
            n_water: 1.333,
        };
        let cam = CameraModel {
            lens: PinholeBrown {
                k1: 0.0,
                k2: 0.0,
                p1: 0.0,
                p2: 0.0,
                k3: 0.0,
                ..lens()
            },
            port: Some(port),
            width: 640,
            height: 480,
        };
        let ray = cam.back_project(600.0, 50.0).unwrap();
        let xn = cam.lens.pixel_to_normalized(600.0, 50.0);
        let sin_air = (xn.norm_squared() / (1.0 + xn.norm_squared())).sqrt();
        let sin_water = ray.dir.cross(&Vector3::z()).norm();
        // Flat parallel layers: n_air sin(air) = n_water sin(water), whatever the glass.
        assert!((sin_air - 1.333 * sin_water).abs() < 1e-12);
        assert!((ray.origin.z - 0.005545).abs() < 1e-12);
    }
}
