//! Light-plane calibration for a fixed laser: the stripe on a board of known pose gives 3-D
//! points on the light plane; a plane through the points of several board poses is the sheet.
//!
//! Each board pose comes from the estimated intrinsics (`estimate_board_pose`), and each stripe
//! pixel is triangulated with the same camera model the reconstruction uses, so a calibration
//! error shows here exactly as it will in the cloud.
use super::detect::{detect_board, BoardSpec, DetectConfig, DetectOutcome};
use super::intrinsics::{estimate_board_pose, RayModel, ViewObservations};
use super::views::LaserView;
use crate::camera::{intersect_plane, CameraModel};
use crate::error::{Error, Result};
use crate::log::GrayFrame;
use crate::scan::stripe::{extract_stripe, StripeConfig};
use nalgebra::{Matrix3, Point2, Point3, Vector3};

/// Every default of the light-plane fit in one place.
#[derive(Debug, Clone)]
pub struct LaserPlaneConfig {
    /// Stripe extraction, as in the reconstruction (the same sub-pixel centre), on the
    /// laser-on minus laser-off difference. Its peak threshold is lower than the
    /// reconstruction's (10 against 25 DN): the difference holds no ambient texture, and on the
    /// board's black squares the stripe is a tenth as bright.
    pub stripe: StripeConfig,
    /// Stripe points farther than this (in cells) outside the detected corner grid are dropped:
    /// the board's outer squares are often cut by the frame or by shadow. Default 0.5 cell.
    pub grid_margin_cells: f64,
    /// Points farther from the plane than this many robust sigmas are dropped, then the plane
    /// is refitted. Default 4.
    pub outlier_sigma: f64,
    /// Fewer stripe points than this on one board and the view is not used. Default 10.
    pub min_points_per_view: usize,
}

impl Default for LaserPlaneConfig {
    fn default() -> Self {
        LaserPlaneConfig {
            stripe: StripeConfig {
                min_peak_dn: 10.0,
                ..StripeConfig::default()
            },
            grid_margin_cells: 0.5,
            outlier_sigma: 4.0,
            min_points_per_view: 10,
        }
    }
}

/// How one laser view contributed.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LaserViewFit {
    pub name: String,
    /// Stripe points on the board used in the fit (0 when the view was not used).
    pub points: usize,
    /// Reprojection RMS of the board pose, px.
    pub board_rms_px: Option<f64>,
    /// Why the view was not used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

/// The fitted light plane.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LaserPlaneFit {
    /// a x + b y + c z + d = 0 in the camera frame; (a, b, c) unit, d in m, d < 0 so the normal
    /// points away from the camera side of the plane.
    pub plane: [f64; 4],
    /// RMS distance of the points from the plane, mm.
    pub rms_mm: f64,
    pub points: usize,
    pub outliers: usize,
    pub views: Vec<LaserViewFit>,
    pub warnings: Vec<String>,
}

/// The stripe alone: the laser-on image minus its laser-off twin, scaled to the laser-on
/// image's ambient level. Without the twin the board's square edges, which run parallel to a
/// stripe laid across the board, bend the extractor's local background.
fn stripe_frame(view: &LaserView) -> GrayFrame {
    let on = &view.stripe.image;
    let pixels: Vec<f32> = match view
        .board
        .as_ref()
        .filter(|b| b.image.dimensions() == on.dimensions())
    {
        Some(off) => {
            let mut ratios: Vec<f32> = on
                .as_raw()
                .iter()
                .zip(off.image.as_raw())
                .filter(|(_, &b)| b > 30)
                .map(|(&a, &b)| a as f32 / b as f32)
                .collect();
            // The stripe covers a few rows; the median ratio is the ambient scale.
            let scale = if ratios.is_empty() {
                1.0
            } else {
                let mid = ratios.len() / 2;
                *ratios.select_nth_unstable_by(mid, f32::total_cmp).1
            };
            on.as_raw()
                .iter()
                .zip(off.image.as_raw())
                .map(|(&a, &b)| (a as f32 - scale * b as f32).max(0.0))
                .collect()
        }
        None => on.as_raw().iter().map(|&v| v as f32).collect(),
    };
    GrayFrame {
        stamp_ns: 0,
        width: on.width(),
        height: on.height(),
        pixels,
        saturation: 255.0,
    }
}

/// Is `p` inside the quadrilateral of the grid's outer corners (in order round it), allowing
/// `margin_px` outside each edge?
fn inside_grid(p: Point2<f64>, quad: &[Point2<f64>; 4], margin_px: f64) -> bool {
    let twice_area: f64 = (0..4)
        .map(|i| {
            let (a, b) = (quad[i], quad[(i + 1) % 4]);
            a.x * b.y - b.x * a.y
        })
        .sum();
    let orientation = twice_area.signum();
    (0..4).all(|i| {
        let (a, b) = (quad[i], quad[(i + 1) % 4]);
        let e = b - a;
        let len = e.norm();
        len > 0.0 && orientation * (e.x * (p.y - a.y) - e.y * (p.x - a.x)) / len >= -margin_px
    })
}

fn plane_through(points: &[Point3<f64>]) -> Option<([f64; 4], [f64; 3])> {
    let n = points.len() as f64;
    let centroid = points
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + p.coords)
        / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p.coords - centroid;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let mut normal: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
    let mut d = -normal.dot(&centroid);
    if d > 0.0 {
        normal = -normal;
        d = -d;
    }
    let spread = [
        eig.eigenvalues[order[0]].max(0.0) / n,
        eig.eigenvalues[order[1]].max(0.0) / n,
        eig.eigenvalues[order[2]].max(0.0) / n,
    ];
    normal
        .iter()
        .all(|v| v.is_finite())
        .then_some(([normal.x, normal.y, normal.z, d], spread.map(f64::sqrt)))
}

/// The camera as this calibration estimated it: the model the reconstruction will use, and
/// the lens parameters and ray model the board poses are solved with.
pub struct EstimatedCamera<'a> {
    pub model: &'a CameraModel,
    pub k: [f64; 5],
    pub dist: [f64; 5],
    pub rays: &'a dyn RayModel,
}

/// Stripe points of one view on its board, in the camera frame.
fn view_points(
    view: &LaserView,
    cam: &EstimatedCamera,
    spec: &BoardSpec,
    detect_cfg: &DetectConfig,
    cfg: &LaserPlaneConfig,
) -> std::result::Result<(Vec<Point3<f64>>, f64), String> {
    let board_image = view.board.as_ref().unwrap_or(&view.stripe);
    let detection = match detect_board(&board_image.image, spec, detect_cfg) {
        DetectOutcome::Found(d) => d,
        DetectOutcome::NotFound { .. } => {
            return Err(format!("no {}x{} board found", spec.cols, spec.rows))
        }
    };
    let obs = ViewObservations::from_detection(&board_image.name, &detection, spec);
    let (rotation, translation, rms) =
        estimate_board_pose(&cam.k, &cam.dist, cam.rays, &obs).map_err(|e| e.to_string())?;
    let corner = |col: usize, row: usize| {
        detection
            .corners
            .iter()
            .find(|c| c.col == col && c.row == row)
            .map(|c| Point2::new(c.px[0], c.px[1]))
    };
    let (lc, lr) = (spec.cols - 1, spec.rows - 1);
    let quad = match (corner(0, 0), corner(lc, 0), corner(lc, lr), corner(0, lr)) {
        (Some(a), Some(b), Some(c), Some(d)) => [a, b, c, d],
        _ => return Err("the board's outer corners were not all found".into()),
    };
    let normal = rotation * Vector3::z();
    let plane = [normal.x, normal.y, normal.z, -normal.dot(&translation)];
    let margin_px = cfg.grid_margin_cells * detection.cell_px;
    let (stripe, _) = extract_stripe(&stripe_frame(view), &cfg.stripe);
    let points: Vec<Point3<f64>> = stripe
        .iter()
        .filter(|s| inside_grid(Point2::new(s.u, s.v), &quad, margin_px))
        .filter_map(|s| cam.model.back_project(s.u, s.v))
        .filter_map(|ray| intersect_plane(&ray, &plane, 0.05))
        .collect();
    Ok((points, rms))
}

/// Fit the light plane to the stripe views. Needs at least two board poses that are not
/// parallel, or the stripe points are one line and the plane is not determined.
pub fn fit_laser_plane(
    views: &[LaserView],
    cam: &EstimatedCamera,
    spec: &BoardSpec,
    detect_cfg: &DetectConfig,
    cfg: &LaserPlaneConfig,
) -> Result<LaserPlaneFit> {
    let mut all = Vec::new();
    let mut fits = Vec::new();
    for view in views {
        let name = view.stripe.name.clone();
        match view_points(view, cam, spec, detect_cfg, cfg) {
            Ok((pts, rms)) if pts.len() >= cfg.min_points_per_view => {
                fits.push(LaserViewFit {
                    name,
                    points: pts.len(),
                    board_rms_px: Some(rms),
                    skipped: None,
                });
                all.extend(pts);
            }
            Ok((pts, rms)) => fits.push(LaserViewFit {
                name,
                points: 0,
                board_rms_px: Some(rms),
                skipped: Some(format!(
                    "only {} stripe points on the board (need {})",
                    pts.len(),
                    cfg.min_points_per_view
                )),
            }),
            Err(reason) => fits.push(LaserViewFit {
                name,
                points: 0,
                board_rms_px: None,
                skipped: Some(reason),
            }),
        }
    }
    let used = fits.iter().filter(|f| f.points > 0).count();
    if used < 2 {
        return Err(Error::input(
            "laser views",
            format!(
                "the light plane needs the stripe on the board in at least 2 poses; {used} of {} \
                 laser view(s) were usable ({})",
                views.len(),
                fits.iter()
                    .filter_map(|f| f.skipped.as_ref().map(|s| format!("{}: {s}", f.name)))
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        ));
    }
    let (mut plane, _) = plane_through(&all)
        .ok_or_else(|| Error::Internal("light-plane fit did not converge".into()))?;
    let mut outliers = 0;
    let mut inliers = all.clone();
    for _ in 0..3 {
        let dist_of =
            |p: &Point3<f64>| (plane[0] * p.x + plane[1] * p.y + plane[2] * p.z + plane[3]).abs();
        let mut d: Vec<f64> = all.iter().map(dist_of).collect();
        d.sort_by(f64::total_cmp);
        let sigma = 1.4826 * d[d.len() / 2];
        let limit = (cfg.outlier_sigma * sigma).max(1e-7);
        inliers = all
            .iter()
            .copied()
            .filter(|p| dist_of(p) <= limit)
            .collect();
        outliers = all.len() - inliers.len();
        match plane_through(&inliers) {
            Some((p, _)) => plane = p,
            None => break,
        }
    }
    let (_, spread) = plane_through(&inliers)
        .ok_or_else(|| Error::Internal("light-plane fit did not converge".into()))?;
    let rms = spread[0];
    let mut warnings = Vec::new();
    // Points spread along one line only (all boards parallel, or one pose) leave the plane free
    // to turn about that line.
    if spread[1] < 5.0 * spread[0].max(1e-6) || spread[1] < 0.002 {
        warnings.push(format!(
            "the stripe points barely leave one line (spread across it {:.2} mm): the laser \
             views need boards at different distances or tilts, so the light plane is unreliable",
            spread[1] * 1e3
        ));
    }
    Ok(LaserPlaneFit {
        plane,
        rms_mm: rms * 1e3,
        points: inliers.len(),
        outliers,
        views: fits,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_through_recovers_an_analytic_plane() {
        let n = Vector3::new(0.0, -0.95, 0.3).normalize();
        let d = -0.1;
        let u = n.cross(&Vector3::x()).normalize();
        let v = n.cross(&u);
        let origin = n * -d;
        let pts: Vec<Point3<f64>> = (0..50)
            .map(|i| {
                let a = (i % 10) as f64 * 0.01;
                let b = (i / 10) as f64 * 0.01;
                Point3::from(origin + u * a + v * b)
            })
            .collect();
        let (plane, spread) = plane_through(&pts).unwrap();
        let got = Vector3::new(plane[0], plane[1], plane[2]);
        assert!((got.dot(&n).abs() - 1.0).abs() < 1e-12);
        assert!((plane[3].abs() - d.abs()).abs() < 1e-12);
        assert!(spread[0] < 1e-12);
        assert!(plane[3] < 0.0);
    }

    #[test]
    fn grid_membership_follows_the_quad() {
        let quad = [
            Point2::new(10.0, 10.0),
            Point2::new(50.0, 12.0),
            Point2::new(48.0, 40.0),
            Point2::new(12.0, 38.0),
        ];
        assert!(inside_grid(Point2::new(30.0, 25.0), &quad, 0.0));
        assert!(!inside_grid(Point2::new(5.0, 25.0), &quad, 0.0));
        assert!(inside_grid(Point2::new(8.0, 25.0), &quad, 5.0));
        let reversed = [quad[3], quad[2], quad[1], quad[0]];
        assert!(inside_grid(Point2::new(30.0, 25.0), &reversed, 0.0));
        assert!(!inside_grid(Point2::new(60.0, 25.0), &reversed, 0.0));
    }
}
