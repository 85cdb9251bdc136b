//! The paper's light-plane estimation (Algorithm 3) on the checkerboard: the stripe crosses
//! the board's corner columns and rows, lines of collinear features at a known spacing. On each
//! such line the cross-ratio of three corners and the stripe's crossing, which a central
//! projection keeps, places the crossing on the board line (step 1); the angles between the
//! rays to the corners and the crossing and the sine theorem give its distance from the
//! camera (steps 2–3); a plane through the crossings of all lines and boards of one servo
//! reading is the light plane (step 5). No board pose is solved.
//!
//! The method needs a single viewpoint. Behind a flat port there is none: each pixel's ray
//! leaves the glass at its own point. It is given one here (the point nearest, in least
//! squares, to the water-side rays over the image), and the water-side ray directions are
//! taken as if from it; that is the approximation `docs/LASER-CALIBRATION.md` measures.
//!
//! Two slips of the printed algorithm are mended: the cross-ratio is a ratio of ratios,
//! (CA/DA)/(CB/DB) (the printed "·" would not give the printed Y_C), and the angle at the
//! crossing is solved from the triangles O B C and O C D directly (one atan2), which is the
//! printed θ4 step written without its sign conventions.
use super::ViewStripe;
use crate::calib::detect::BoardSpec;
use crate::camera::CameraModel;
use nalgebra::{Matrix3, Point2, Point3, Vector2, Vector3};

/// Every default of the cross-ratio method in one place.
#[derive(Debug, Clone)]
pub struct CrossRatioConfig {
    /// Stripe points within this many cells of a board line fit the stripe's local line at
    /// the crossing. Default 1.5.
    pub stripe_window_cells: f64,
    /// Board lines meeting the stripe at less than this angle in the image are not used: the
    /// crossing slides along them. Default 25°.
    pub min_crossing_deg: f64,
    /// Fewer stripe points than this near a crossing and the line is not used. Default 6.
    pub min_stripe_points: usize,
}

impl Default for CrossRatioConfig {
    fn default() -> Self {
        CrossRatioConfig {
            stripe_window_cells: 1.5,
            min_crossing_deg: 25.0,
            min_stripe_points: 6,
        }
    }
}

/// A central camera standing in for the real one: one viewpoint, and each pixel's water-side
/// direction.
pub struct SingleViewpoint<'a> {
    pub model: &'a CameraModel,
    pub centre: Vector3<f64>,
}

impl<'a> SingleViewpoint<'a> {
    /// The point nearest to the rays of a grid of pixels over the image.
    pub fn of(model: &'a CameraModel, width: u32, height: u32) -> Option<Self> {
        let mut a = Matrix3::zeros();
        let mut b = Vector3::zeros();
        let steps = 16;
        for i in 0..=steps {
            for j in 0..=steps {
                let u = width as f64 * i as f64 / steps as f64;
                let v = height as f64 * j as f64 / steps as f64;
                let Some(ray) = model.back_project(u, v) else {
                    continue;
                };
                let d = ray.dir.normalize();
                let m = Matrix3::identity() - d * d.transpose();
                a += m;
                b += m * ray.origin.coords;
            }
        }
        let centre = a.lu().solve(&b)?;
        Some(SingleViewpoint { model, centre })
    }

    /// Unit direction of the pixel's ray, as if from `centre`.
    pub fn direction(&self, p: &Point2<f64>) -> Option<Vector3<f64>> {
        self.model.back_project(p.x, p.y).map(|r| r.dir.normalize())
    }

    /// The pixel on the viewpoint's normalised image plane (z = 1), where a straight board
    /// line is straight and cross-ratios hold.
    fn image(&self, p: &Point2<f64>) -> Option<Vector2<f64>> {
        let d = self.direction(p)?;
        (d.z > 1e-9).then(|| Vector2::new(d.x / d.z, d.y / d.z))
    }
}

/// Step 1: the position y_c on the board line of the point whose image is `c`, from the
/// images `a`, `b`, `d` of points at y_a, y_b, y_d (all positions along one image line).
pub fn cross_ratio_position(ys: [f64; 3], images: [f64; 3], c: f64) -> Option<f64> {
    let [ya, yb, yd] = ys;
    let [a, b, d] = images;
    let r = ((a - c) / (a - d)) / ((b - c) / (b - d));
    let den = r * (yd - ya) - (yd - yb);
    (den.abs() > 1e-12 && r.is_finite()).then(|| (yb - ya) * (yd - yb) / den + yb)
}

/// Steps 2–3: the distance from the viewpoint of C, on the segment B–D of a straight line
/// with |BC| and |CD| known, from the rays' unit directions (sine theorem in O B C and O C D).
pub fn distance_on_line(
    ob: &Vector3<f64>,
    oc: &Vector3<f64>,
    od: &Vector3<f64>,
    bc: f64,
    cd: f64,
) -> Option<f64> {
    let angle = |p: &Vector3<f64>, q: &Vector3<f64>| p.cross(q).norm().atan2(p.dot(q));
    let (theta2, theta3) = (angle(ob, oc), angle(oc, od));
    if theta2 < 1e-9 || theta3 < 1e-9 {
        return None;
    }
    // x: the angle at C between C→B and C→O; from BC sin(θ2 + x)/sin θ2 = CD sin(x − θ3)/sin θ3.
    let x = (bc + cd).atan2(cd / theta3.tan() - bc / theta2.tan());
    let oc_len = bc * (theta2 + x).sin() / theta2.sin();
    (oc_len.is_finite() && oc_len > 0.0).then_some(oc_len)
}

/// A least-squares line through 2-D points: (a point on it, unit direction).
fn fit_line(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, Vector2<f64>)> {
    if points.len() < 2 {
        return None;
    }
    let mean = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let mut cov = nalgebra::Matrix2::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let k = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let dir: Vector2<f64> = eig.eigenvectors.column(k).into_owned();
    dir.iter().all(|v| v.is_finite()).then_some((mean, dir))
}

/// The stripe's crossings of the board's corner columns and rows in one view, camera frame
/// (as seen from the single viewpoint).
pub fn stripe_crossings(
    vs: &ViewStripe,
    spec: &BoardSpec,
    svp: &SingleViewpoint,
    cfg: &CrossRatioConfig,
) -> Vec<Point3<f64>> {
    let stripe: Vec<Vector2<f64>> = vs.pixels.iter().filter_map(|p| svp.image(p)).collect();
    let corners: Vec<(usize, usize, Vector2<f64>)> = vs
        .detection
        .corners
        .iter()
        .filter_map(|c| {
            svp.image(&Point2::new(c.px[0], c.px[1]))
                .map(|p| (c.col, c.row, p))
        })
        .collect();
    if stripe.len() < cfg.min_stripe_points || corners.len() < 4 {
        return Vec::new();
    }
    // One cell on the normalised image plane, for the stripe window.
    let cell = {
        let mut gaps = Vec::new();
        for (c, r, p) in &corners {
            if let Some((_, _, q)) = corners.iter().find(|(c2, r2, _)| *c2 == c + 1 && r2 == r) {
                gaps.push((q - p).norm());
            }
        }
        gaps.sort_by(f64::total_cmp);
        match gaps.get(gaps.len() / 2) {
            Some(&g) => g,
            None => return Vec::new(),
        }
    };
    let mut out = Vec::new();
    // Columns (fixed col, along rows) and rows (fixed row, along cols).
    let lines = (0..spec.cols)
        .map(|c| (true, c))
        .chain((0..spec.rows).map(|r| (false, r)));
    for (is_column, index) in lines {
        let mut on_line: Vec<(f64, Vector2<f64>)> = corners
            .iter()
            .filter(|(c, r, _)| if is_column { *c == index } else { *r == index })
            .map(|(c, r, p)| {
                let along = if is_column { *r } else { *c };
                (along as f64 * spec.square_m, *p)
            })
            .collect();
        on_line.sort_by(|a, b| a.0.total_cmp(&b.0));
        if on_line.len() < 3 {
            continue;
        }
        let pts: Vec<Vector2<f64>> = on_line.iter().map(|(_, p)| *p).collect();
        let Some((origin, dir)) = fit_line(&pts) else {
            continue;
        };
        let normal = Vector2::new(-dir.y, dir.x);
        let near: Vec<Vector2<f64>> = stripe
            .iter()
            .filter(|s| (*s - origin).dot(&normal).abs() <= cfg.stripe_window_cells * cell)
            .copied()
            .collect();
        if near.len() < cfg.min_stripe_points {
            continue;
        }
        let Some((s0, sdir)) = fit_line(&near) else {
            continue;
        };
        let sin_cross = dir.perp(&sdir).abs();
        if sin_cross < cfg.min_crossing_deg.to_radians().sin() {
            continue;
        }
        // origin + t dir = s0 + s sdir.
        let t = (s0 - origin).perp(&sdir) / dir.perp(&sdir);
        let c_img = origin + dir * t;
        let along: Vec<f64> = pts.iter().map(|p| (p - origin).dot(&dir)).collect();
        let c_along = (c_img - origin).dot(&dir);
        // B and D: the corners bracketing C; A: the one beyond B (or beyond D at the start).
        let Some(k) = (0..along.len() - 1).find(|&k| {
            (along[k] - c_along) * (along[k + 1] - c_along) <= 0.0 && along[k] != along[k + 1]
        }) else {
            continue;
        };
        let (ia, ib, id) = if k >= 1 {
            (k - 1, k, k + 1)
        } else if k + 2 < along.len() {
            (k + 2, k + 1, k)
        } else {
            continue;
        };
        let ys = [on_line[ia].0, on_line[ib].0, on_line[id].0];
        let Some(yc) = cross_ratio_position(ys, [along[ia], along[ib], along[id]], c_along) else {
            continue;
        };
        let ray = |p: &Vector2<f64>| Vector3::new(p.x, p.y, 1.0).normalize();
        let (ob, oc, od) = (ray(&pts[ib]), ray(&c_img), ray(&pts[id]));
        let (bc, cd) = ((yc - ys[1]).abs(), (ys[2] - yc).abs());
        if let Some(dist) = distance_on_line(&ob, &oc, &od, bc, cd) {
            out.push(Point3::from(svp.centre + oc * dist));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_ratio_places_a_point_under_a_central_projection() {
        // Points on a line in 3-D, seen by a pinhole at the origin: their images on z = 1.
        let p0 = Vector3::new(-0.05, 0.02, 0.30);
        let u = Vector3::new(0.6, 0.3, 0.74).normalize();
        let image = |s: f64| {
            let p = p0 + u * s;
            Vector2::new(p.x / p.z, p.y / p.z)
        };
        let (ys, yc) = ([0.0, 0.01, 0.02], 0.0137);
        let base = image(0.0);
        let dir = (image(0.02) - base).normalize();
        let along = |s: f64| (image(s) - base).dot(&dir);
        let got = cross_ratio_position(ys, ys.map(along), along(yc)).unwrap();
        assert!((got - yc).abs() < 1e-12, "{got} against {yc}");
    }

    #[test]
    fn sine_theorem_gives_the_distance_along_the_ray() {
        let p0 = Vector3::new(0.03, -0.04, 0.35);
        let u = Vector3::new(-0.2, 0.9, 0.4).normalize();
        let at = |s: f64| p0 + u * s;
        let (b, c, d) = (0.01, 0.0163, 0.02);
        let got = distance_on_line(
            &at(b).normalize(),
            &at(c).normalize(),
            &at(d).normalize(),
            c - b,
            d - c,
        )
        .unwrap();
        assert!(
            (got - at(c).norm()).abs() < 1e-12,
            "{got} against {}",
            at(c).norm()
        );
    }
}
