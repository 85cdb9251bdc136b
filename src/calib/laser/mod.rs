//! Light-plane calibration: the stripe on a board of known pose gives 3-D points on the light
//! plane; a plane through the points of several board poses is the sheet. For a rotating laser
//! the views are grouped by servo reading, a plane is fitted per reading, and the rotation axis
//! and reading offset follow from all of them ([`axis`]).
//!
//! Each board pose comes from the estimated intrinsics (`estimate_board_pose`), and each stripe
//! pixel is triangulated with the same camera model the reconstruction uses, so a calibration
//! error shows here exactly as it will in the cloud.
pub mod axis;
pub mod cross_ratio;
pub mod log_views;

use super::detect::{detect_board, BoardSpec, DetectConfig, DetectOutcome};
use super::file::LaserCalib;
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
    /// Views whose servo readings lie within this of their neighbour's are one servo angle:
    /// the readings of one resting angle differ by their noise (a mean of 50 readings, well
    /// under 0.1°), a calibration's angles by degrees. Default 0.5° (8.7 mrad).
    pub same_reading_rad: f64,
    /// The rotation axis and the joint sheet refinement.
    pub axis: axis::AxisConfig,
    /// Finding the laser views and their readings in a calibration log.
    pub log: log_views::LogLaserConfig,
    /// Let the sheet lean towards the axis (its normal off the plane perpendicular to the
    /// axis, [`axis::Freedoms::cone`]): Some(true) always, Some(false) never (the axis
    /// parallel to the sheet, as the paper takes it). Default None: decided by observability.
    /// The lean shows only in how the normals' path curves away from a great circle, which
    /// grows with the square of the sweep; the lean and the axis direction are taken from the
    /// cone through the planes' normals when the lean's standard deviation is at most
    /// `cone_max_sd_deg`, else the lean is fixed at 0 with a warning (over a narrow sweep,
    /// freed, it wanders by degrees while the planes barely change).
    pub cone: Option<bool>,
    /// The largest standard deviation (degrees, from the scatter of the planes' normals about
    /// their cone, [`axis::normal_cone`]) at which the lean is fitted rather than fixed. Default 0.1°, the
    /// axis direction target: a lean fixed at 0 puts the axis off by the laser's true lean in
    /// its holder, a free one by its standard deviation, so freeing pays once that is smaller
    /// than the leans a hand-aligned holder leaves (a few tenths of a degree).
    pub cone_max_sd_deg: f64,
    /// A laser without servo readings is one fixed sheet; a view whose stripe points lie
    /// farther than this (median, mm) from the plane through all views means the sheet moved
    /// between the views, and the readings are missing. Default 1 mm: a board pose's error
    /// shifts a view by a few tenths of a millimetre, a servo step of a degree by millimetres.
    pub fixed_sheet_max_view_offset_mm: f64,
    /// Refine the sheet model on the per-reading planes (each stripe point moved onto its
    /// reading's plane, so the planes count over the area their points cover) rather than on
    /// the raw points. A board pose's error shifts all of that view's points together by up to
    /// a few tenths of a mm; a reading's plane through three or more boards averages those
    /// shifts, and on raw points the model follows each view's shift weighted by its point
    /// count instead. Readings with a line only (one board) count with their raw points.
    /// Default true.
    pub refine_on_planes: bool,
    /// Weigh each reading in the joint refinement by how well its boards' poses should fix it,
    /// not by its point count: a board pose's depth error grows with the square of its
    /// distance (the board shrinks in the image), so a view at depth z stands for 1/z⁴ of
    /// information, a reading's plane for the sum over its views, shared among its points.
    /// Default false: measured on the simulated sessions it makes the sheets worse (worst
    /// offset at 0.45 m 0.0977 → 0.1022 mm on `laser-rotation-calib`, 0.136 → 0.167 mm on the
    /// clustered 35° session, docs/LASER-CALIBRATION.md): the far boards' planes are not the
    /// worse ones there, their offsets at their own depths are as good as the near boards'.
    pub weight_by_depth: bool,
    /// Drop a stripe centre when the rows within this many pixels of it, up and down its
    /// column, reach across a square edge of the board as placed by the board's pose. The
    /// laser light comes back in proportion to the albedo, so where a black/white edge runs
    /// under the stripe the profile is lopsided and its centre moves toward the white side: on
    /// the simulated sessions, with the true board poses and camera, centres inside one square
    /// lie within 0.01–0.04 mm of the true sheet's line, those within 1.5 mm of an edge up to
    /// 0.42 mm off on average over a view. Such offsets vary with each board's pose and the
    /// stripe's place on it, and bent the sheets' normals enough to halve the fitted lean.
    /// A view left with fewer than `min_points_per_view` centres keeps them all, with a
    /// warning (its squares are too small in the image for edge-free windows). Default
    /// Some(5.0): the centre window's ± `stripe.half_window` (4) rows and a pixel of blur.
    /// None keeps every centre.
    pub square_edge_reach_px: Option<f64>,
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
            same_reading_rad: 0.5f64.to_radians(),
            axis: axis::AxisConfig::default(),
            log: log_views::LogLaserConfig::default(),
            cone: None,
            cone_max_sd_deg: 0.1,
            fixed_sheet_max_view_offset_mm: 1.0,
            refine_on_planes: true,
            weight_by_depth: false,
            square_edge_reach_px: Some(5.0),
        }
    }
}

/// How one laser view contributed.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LaserViewFit {
    pub name: String,
    /// Servo reading of the view, rad, when the input gives one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reading_rad: Option<f64>,
    /// Stripe points on the board used in the fit (0 when the view was not used).
    pub points: usize,
    /// Reprojection RMS of the board pose, px.
    pub board_rms_px: Option<f64>,
    /// Why the view was not used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
    /// What limits a used view's points, for the report's warnings.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The fitted light plane.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LaserPlaneFit {
    /// a x + b y + c z + d = 0 in the camera frame; (a, b, c) unit, d in m, d < 0 so the normal
    /// points away from the camera side of the plane.
    pub plane: [f64; 4],
    /// RMS distance of the points from the plane (rotating: from the model's sheet at each
    /// point's reading), mm.
    pub rms_mm: f64,
    pub points: usize,
    pub outliers: usize,
    pub views: Vec<LaserViewFit>,
    /// What `calib.json` gets: the plane alone for a fixed laser, the sheet model for a
    /// rotating one.
    pub laser: LaserCalib,
    /// Per-angle planes and the axis, when the views were taken at several servo readings.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotation: Option<RotationFit>,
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

/// One view's stripe on its board: what the plane fits and the cross-ratio method use.
pub struct ViewStripe {
    /// Stripe points on the board plane, camera frame, m.
    pub points: Vec<Point3<f64>>,
    /// The stripe's sub-pixel centres inside the board's corner grid, px.
    pub pixels: Vec<Point2<f64>>,
    pub detection: super::detect::BoardDetection,
    /// Board to camera: rotation and translation from the estimated intrinsics.
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    pub board_rms_px: f64,
    /// Too few centres lay clear of the square edges, so all were kept
    /// ([`LaserPlaneConfig::square_edge_reach_px`]).
    pub edge_centres_kept: bool,
}

/// The stripe's sub-pixel centres (laser-on minus laser-off) inside the board's corner grid,
/// `grid_margin_cells` outside it allowed.
pub fn stripe_pixels_on_board(
    view: &LaserView,
    detection: &super::detect::BoardDetection,
    spec: &BoardSpec,
    cfg: &LaserPlaneConfig,
) -> std::result::Result<Vec<Point2<f64>>, String> {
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
    let margin_px = cfg.grid_margin_cells * detection.cell_px;
    let (stripe, _) = extract_stripe(&stripe_frame(view), &cfg.stripe);
    Ok(stripe
        .iter()
        .map(|s| Point2::new(s.u, s.v))
        .filter(|p| inside_grid(*p, &quad, margin_px))
        .collect())
}

/// Detect the board, solve its pose and put the view's stripe on it.
pub fn view_stripe(
    view: &LaserView,
    cam: &EstimatedCamera,
    spec: &BoardSpec,
    detect_cfg: &DetectConfig,
    cfg: &LaserPlaneConfig,
) -> std::result::Result<ViewStripe, String> {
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
    let mut pixels = stripe_pixels_on_board(view, &detection, spec, cfg)?;
    let normal = rotation * Vector3::z();
    let plane = [normal.x, normal.y, normal.z, -normal.dot(&translation)];
    let on_board = |u: f64, v: f64| {
        let ray = cam.model.back_project(u, v)?;
        intersect_plane(&ray, &plane, 0.05)
    };
    let mut edge_centres_kept = false;
    if let Some(reach) = cfg.square_edge_reach_px {
        // Squares are counted from the one beyond corner (0, 0): the board frame's origin is
        // that corner, so square i spans x ∈ [(i − 1) s, i s).
        let square_of = |p: Point3<f64>| {
            let b = rotation.inverse_transform_vector(&(p.coords - translation));
            (
                ((b.x + spec.square_m) / spec.square_m).floor() as i64,
                ((b.y + spec.square_m) / spec.square_m).floor() as i64,
            )
        };
        let clear: Vec<Point2<f64>> = pixels
            .iter()
            .copied()
            .filter(
                |p| match (on_board(p.x, p.y - reach), on_board(p.x, p.y + reach)) {
                    (Some(a), Some(b)) => square_of(a) == square_of(b),
                    _ => false,
                },
            )
            .collect();
        if clear.len() >= cfg.min_points_per_view {
            pixels = clear;
        } else {
            edge_centres_kept = !pixels.is_empty();
        }
    }
    let points: Vec<Point3<f64>> = pixels.iter().filter_map(|p| on_board(p.x, p.y)).collect();
    Ok(ViewStripe {
        points,
        pixels,
        detection,
        rotation: *rotation.matrix(),
        translation,
        board_rms_px: rms,
        edge_centres_kept,
    })
}

/// A plane through points with outliers dropped.
struct RobustPlane {
    plane: [f64; 4],
    /// Spread of the inliers along the normal, across the stripe, and along it, m.
    spread: [f64; 3],
    inliers: usize,
    outliers: usize,
}

fn robust_plane(all: &[Point3<f64>], outlier_sigma: f64) -> Option<RobustPlane> {
    if all.len() < 3 {
        return None;
    }
    let (mut plane, _) = plane_through(all)?;
    let mut inliers = all.to_vec();
    for _ in 0..3 {
        let dist_of =
            |p: &Point3<f64>| (plane[0] * p.x + plane[1] * p.y + plane[2] * p.z + plane[3]).abs();
        let mut d: Vec<f64> = all.iter().map(dist_of).collect();
        d.sort_by(f64::total_cmp);
        let sigma = 1.4826 * d[d.len() / 2];
        let limit = (outlier_sigma * sigma).max(1e-7);
        inliers = all
            .iter()
            .copied()
            .filter(|p| dist_of(p) <= limit)
            .collect();
        match plane_through(&inliers) {
            Some((p, _)) if inliers.len() >= 3 => plane = p,
            _ => break,
        }
    }
    let (_, spread) = plane_through(&inliers)?;
    Some(RobustPlane {
        plane,
        spread,
        inliers: inliers.len(),
        outliers: all.len() - inliers.len(),
    })
}

/// A plane through points, outliers beyond `outlier_sigma` robust sigmas dropped: the plane
/// and the inliers' RMS about it, m. None when the points are too few or one line.
pub fn fit_plane(points: &[Point3<f64>], outlier_sigma: f64) -> Option<([f64; 4], f64)> {
    robust_plane(points, outlier_sigma)
        .filter(|f| !is_line(&f.spread))
        .map(|f| (f.plane, f.spread[0]))
}

/// Points spread along one line only (all boards parallel, or one pose) leave a plane free to
/// turn about that line.
fn is_line(spread: &[f64; 3]) -> bool {
    spread[1] < 5.0 * spread[0].max(1e-6) || spread[1] < 0.002
}

/// One servo reading's views and plane.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AngleFit {
    /// Mean reading of the views, rad.
    pub reading_rad: f64,
    pub views: Vec<String>,
    /// Stripe points of the used views.
    pub points: usize,
    /// The plane of this reading alone; None when its points are one line (one board pose),
    /// which then count only in the joint fit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane: Option<[f64; 4]>,
    /// RMS of the points about that plane, mm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_rms_mm: Option<f64>,
    /// RMS of the points (inliers) about the joint sheet model at their readings, mm.
    pub model_rms_mm: f64,
    /// The model's sheet at this reading against this reading's own plane: normal angle,
    /// degrees, and offset at the points' centroid, mm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_vs_plane_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_vs_plane_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The rotating sheet's calibration.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RotationFit {
    pub angles: Vec<AngleFit>,
    pub axis_point: [f64; 3],
    pub axis_direction: [f64; 3],
    pub angle_offset_rad: f64,
    pub calibrated_range_rad: [f64; 2],
    /// Signed distance of the axis from the sheet, mm; 0 and not estimated with two planes.
    pub axis_distance_mm: f64,
    pub axis_distance_observable: bool,
    /// Formal 1-σ of the axis direction, degrees: from the normals' cone when the lean is
    /// fitted, else from the joint fit.
    pub axis_direction_sd_deg: f64,
    /// The axis from the per-angle planes alone, before the joint refinement.
    pub initial_axis_direction: [f64; 3],
    /// Whether the sheet's lean towards the axis was fitted (see `LaserPlaneConfig::cone`).
    pub cone_free: bool,
    /// 1-σ of the lean from the normals' cone, degrees (what decides `cone_free` by default).
    pub cone_sd_deg: f64,
    /// The model's lean of the sheet towards the axis, asin(n·a), degrees.
    pub sheet_lean_deg: f64,
    pub iterations: usize,
    pub converged: bool,
}

/// Fit the light plane to the stripe views. A fixed laser (no readings, or one) needs at least
/// two board poses that are not parallel, or the stripe points are one line and the plane is
/// not determined. With views at several servo readings, a plane per reading, the rotation axis
/// and the reading offset (see [`axis`]).
///
/// `readings_source` names where servo readings would have come from (`angles.csv`, the log's
/// JointState topic): views without readings whose stripes do not share one plane are an
/// error naming it.
pub fn fit_laser_plane(
    views: &[LaserView],
    cam: &EstimatedCamera,
    spec: &BoardSpec,
    detect_cfg: &DetectConfig,
    cfg: &LaserPlaneConfig,
    readings_source: &str,
) -> Result<LaserPlaneFit> {
    let mut fits = Vec::new();
    let mut used: Vec<(usize, Vec<Point3<f64>>)> = Vec::new();
    for (index, view) in views.iter().enumerate() {
        let name = view.stripe.name.clone();
        match view_stripe(view, cam, spec, detect_cfg, cfg) {
            Ok(vs) if vs.points.len() >= cfg.min_points_per_view => {
                fits.push(LaserViewFit {
                    name,
                    reading_rad: view.reading_rad,
                    points: vs.points.len(),
                    board_rms_px: Some(vs.board_rms_px),
                    skipped: None,
                    note: vs.edge_centres_kept.then(|| {
                        "its board's squares are too small in the image for stripe centres \
                         clear of their edges, so centres next to square edges were kept \
                         (they lean toward the white squares; closer boards fix it)"
                            .to_string()
                    }),
                });
                used.push((index, vs.points));
            }
            Ok(vs) => fits.push(LaserViewFit {
                name,
                reading_rad: view.reading_rad,
                points: 0,
                board_rms_px: Some(vs.board_rms_px),
                skipped: Some(format!(
                    "only {} stripe points on the board (need {}): no stripe on the board",
                    vs.points.len(),
                    cfg.min_points_per_view
                )),
                note: None,
            }),
            Err(reason) => fits.push(LaserViewFit {
                name,
                reading_rad: view.reading_rad,
                points: 0,
                board_rms_px: None,
                skipped: Some(reason),
                note: None,
            }),
        }
    }
    fit_laser_plane_to_points(views, fits, used, cfg, readings_source)
}

/// The light plane, or the sheets and the rotation axis, from the stripe points each view
/// put on its board (`used`: view index, points in the camera frame, m) and what every view
/// gave (`fits`); the second half of [`fit_laser_plane`], open so that stripe points from
/// elsewhere (the simulator's true board poses, say) can be fitted the same way.
pub fn fit_laser_plane_to_points(
    views: &[LaserView],
    fits: Vec<LaserViewFit>,
    used: Vec<(usize, Vec<Point3<f64>>)>,
    cfg: &LaserPlaneConfig,
    readings_source: &str,
) -> Result<LaserPlaneFit> {
    let mut warnings: Vec<String> = fits
        .iter()
        .filter_map(|f| match (&f.skipped, &f.note) {
            (Some(s), _) => Some(format!("laser view {} skipped: {s}", f.name)),
            (None, Some(n)) => Some(format!("laser view {}: {n}", f.name)),
            (None, None) => None,
        })
        .collect();
    let skipped_list = || {
        fits.iter()
            .filter_map(|f| f.skipped.as_ref().map(|s| format!("{}: {s}", f.name)))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let every_view: Vec<(usize, Vec<Point3<f64>>)> =
        (0..views.len()).map(|i| (i, Vec::new())).collect();
    let readings_taken = group_readings(views, &every_view, cfg.same_reading_rad).len();
    if readings_taken >= 2 {
        let groups = group_readings(views, &used, cfg.same_reading_rad);
        let rotation = fit_rotation(
            views,
            &used,
            &groups,
            readings_taken,
            cfg,
            &mut warnings,
            &skipped_list(),
        )?;
        let (calib, rotation, rms, inliers, outliers) = rotation;
        return Ok(LaserPlaneFit {
            plane: calib.plane,
            rms_mm: rms * 1e3,
            points: inliers,
            outliers,
            views: fits,
            laser: calib,
            rotation: Some(rotation),
            warnings,
        });
    }
    if used.len() < 2 {
        return Err(Error::input(
            "laser views",
            format!(
                "the light plane needs the stripe on the board in at least 2 poses; {} of {} \
                 laser view(s) were usable ({})",
                used.len(),
                views.len(),
                skipped_list()
            ),
        ));
    }
    let all: Vec<Point3<f64>> = used.iter().flat_map(|(_, p)| p.iter().copied()).collect();
    let fit = robust_plane(&all, cfg.outlier_sigma)
        .ok_or_else(|| Error::Internal("light-plane fit did not converge".into()))?;
    check_one_sheet(views, &used, &fit.plane, cfg, readings_source)?;
    if is_line(&fit.spread) {
        warnings.push(format!(
            "the stripe points barely leave one line (spread across it {:.2} mm): the laser \
             views need boards at different distances or tilts, so the light plane is unreliable",
            fit.spread[1] * 1e3
        ));
    }
    Ok(LaserPlaneFit {
        plane: fit.plane,
        rms_mm: fit.spread[0] * 1e3,
        points: fit.inliers,
        outliers: fit.outliers,
        views: fits,
        laser: LaserCalib {
            plane: fit.plane,
            axis: None,
            angle_offset_rad: 0.0,
            calibrated_range_rad: None,
        },
        rotation: None,
        warnings,
    })
}

/// Views without servo readings must show one sheet: the median distance of each view's
/// stripe points from the plane through all of them stays within
/// `fixed_sheet_max_view_offset_mm`, or the sheet moved and the readings are missing.
fn check_one_sheet(
    views: &[LaserView],
    used: &[(usize, Vec<Point3<f64>>)],
    plane: &[f64; 4],
    cfg: &LaserPlaneConfig,
    readings_source: &str,
) -> Result<()> {
    let offsets: Vec<(String, f64)> = used
        .iter()
        .map(|(i, pts)| {
            let mut d: Vec<f64> = pts
                .iter()
                .map(|p| plane[0] * p.x + plane[1] * p.y + plane[2] * p.z + plane[3])
                .collect();
            let mid = d.len() / 2;
            let median = d.select_nth_unstable_by(mid, f64::total_cmp).1.abs();
            (views[*i].stripe.name.clone(), median * 1e3)
        })
        .collect();
    let far: Vec<String> = offsets
        .iter()
        .filter(|(_, mm)| *mm > cfg.fixed_sheet_max_view_offset_mm)
        .map(|(name, mm)| format!("{name} {mm:.1} mm"))
        .collect();
    if far.is_empty() {
        return Ok(());
    }
    Err(Error::input(
        "laser views",
        format!(
            "the laser views carry no servo readings, so they are taken as one fixed sheet, but \
             their stripes do not lie on one plane (off it by more than {} mm: {}): the sheet \
             moved between the views. Give each view its servo reading: {readings_source}",
            cfg.fixed_sheet_max_view_offset_mm,
            far.join(", ")
        ),
    ))
}

/// Used views grouped by servo reading: sorted, and split wherever two neighbouring readings
/// are more than `gap` apart. Views without a reading form no group.
fn group_readings(
    views: &[LaserView],
    used: &[(usize, Vec<Point3<f64>>)],
    gap: f64,
) -> Vec<Vec<usize>> {
    let mut with_reading: Vec<(f64, usize)> = used
        .iter()
        .enumerate()
        .filter_map(|(k, (i, _))| views[*i].reading_rad.map(|r| (r, k)))
        .collect();
    with_reading.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut last = f64::NEG_INFINITY;
    for (r, k) in with_reading {
        match groups.last_mut() {
            Some(g) if r - last <= gap => g.push(k),
            _ => groups.push(vec![k]),
        }
        last = r;
    }
    groups
}

type RotationOutcome = (LaserCalib, RotationFit, f64, usize, usize);

fn fit_rotation(
    views: &[LaserView],
    used: &[(usize, Vec<Point3<f64>>)],
    groups: &[Vec<usize>],
    readings_taken: usize,
    cfg: &LaserPlaneConfig,
    warnings: &mut Vec<String>,
    skipped: &str,
) -> Result<RotationOutcome> {
    let reading_of = |k: usize| views[used[k].0].reading_rad.unwrap_or(0.0);
    let name_of = |k: usize| views[used[k].0].stripe.name.clone();
    let mut angles = Vec::with_capacity(groups.len());
    let mut planes = Vec::new();
    for g in groups {
        let reading = g.iter().map(|&k| reading_of(k)).sum::<f64>() / g.len() as f64;
        let pts: Vec<Point3<f64>> = g.iter().flat_map(|&k| used[k].1.iter().copied()).collect();
        let names: Vec<String> = g.iter().map(|&k| name_of(k)).collect();
        let fitted = if g.len() >= 2 {
            robust_plane(&pts, cfg.outlier_sigma).filter(|f| !is_line(&f.spread))
        } else {
            None
        };
        let note = match (&fitted, g.len()) {
            (Some(_), _) => None,
            (None, 1) => Some(
                "one board pose only: its stripe is a line, not a plane; its points count in \
                 the joint fit only"
                    .to_string(),
            ),
            (None, _) => Some(
                "the boards' stripes are one line (parallel boards): no plane; the points count \
                 in the joint fit only"
                    .to_string(),
            ),
        };
        if let Some(n) = &note {
            warnings.push(format!(
                "servo reading {:.4} rad ({}): {n}",
                reading,
                names.join(", ")
            ));
        }
        if let Some(f) = &fitted {
            planes.push(axis::ReadingPlane {
                reading_rad: reading,
                plane: f.plane,
            });
        }
        angles.push(AngleFit {
            reading_rad: reading,
            views: names,
            points: pts.len(),
            plane: fitted.as_ref().map(|f| f.plane),
            plane_rms_mm: fitted.as_ref().map(|f| f.spread[0] * 1e3),
            model_rms_mm: 0.0,
            model_vs_plane_deg: None,
            model_vs_plane_mm: None,
            note,
        });
    }
    if planes.len() < 2 {
        let per_angle: Vec<String> = angles
            .iter()
            .map(|a| {
                format!(
                    "reading {:.4} rad: {} ({})",
                    a.reading_rad,
                    a.views.join(", "),
                    a.note.as_deref().unwrap_or("plane fitted")
                )
            })
            .collect();
        return Err(Error::input(
            "laser views",
            format!(
                "the laser views were taken at {} servo readings, so the laser rotates, but only \
                 {} light plane(s) could be fitted and the rotation axis needs at least 2 (each \
                 reading needs the stripe on 2 or more boards at different distances or tilts): \
                 {}{}",
                readings_taken,
                planes.len(),
                per_angle.join("; "),
                if skipped.is_empty() {
                    String::new()
                } else {
                    format!("; skipped: {skipped}")
                }
            ),
        ));
    }
    check_turn(&planes, &angles)?;
    let (start, observable) = axis::initial_model(&planes)
        .ok_or_else(|| Error::Internal("rotation axis: the planes do not determine it".into()))?;
    if !observable {
        warnings.push(
            "two light planes only: the rotation axis is taken as their intersection line (the \
             paper's assumption that the axis lies in the sheet); an axis offset from the sheet \
             is not observable without a third servo reading"
                .to_string(),
        );
    }
    let mut sheet_points = Vec::new();
    let mut group_of_point = Vec::new();
    let information_of_view = |k: usize| {
        let pts = &used[k].1;
        let depth = pts.iter().map(|p| p.z).sum::<f64>() / pts.len().max(1) as f64;
        if cfg.weight_by_depth && depth > 0.0 {
            depth.powi(-4)
        } else {
            1.0
        }
    };
    for (gi, g) in groups.iter().enumerate() {
        let on_plane = angles[gi].plane.is_some() && cfg.refine_on_planes;
        let group_information: f64 = g.iter().map(|&k| information_of_view(k)).sum();
        for &k in g {
            let own = angles[gi].plane.filter(|_| cfg.refine_on_planes);
            // On its plane a point stands for the reading's plane, else for its view's line;
            // unweighted, every point counts alike.
            let weight = match (cfg.weight_by_depth, on_plane) {
                (false, _) => 1.0,
                (true, true) => group_information / angles[gi].points.max(1) as f64,
                (true, false) => information_of_view(k) / used[k].1.len().max(1) as f64,
            };
            for p in &used[k].1 {
                let point = match own {
                    Some(pl) => {
                        let n = Vector3::new(pl[0], pl[1], pl[2]);
                        p.coords - n * (n.dot(&p.coords) + pl[3])
                    }
                    None => p.coords,
                };
                sheet_points.push(axis::SheetPoint {
                    reading_rad: reading_of(k),
                    point,
                    weight,
                });
                group_of_point.push(gi);
            }
        }
    }
    let mean_weight =
        sheet_points.iter().map(|p| p.weight).sum::<f64>() / sheet_points.len().max(1) as f64;
    for p in &mut sheet_points {
        p.weight /= mean_weight.max(1e-300);
    }
    // Each plane's points share its error (three numbers); a line-only reading's points share
    // each view's (two: the line in the sheet).
    let independent: usize = groups
        .iter()
        .zip(&angles)
        .map(|(g, a)| match a.plane {
            Some(_) if cfg.refine_on_planes => 3,
            _ => 2 * g.len(),
        })
        .sum();
    // The lean is decided on the normals alone ([`axis::normal_cone`]): fitted, the axis
    // direction and the lean are the normals' cone and the points refine the rest; fixed at
    // 0, the points refine the direction too.
    let cone = axis::normal_cone(&planes);
    let cone_sd_deg = cone.as_ref().map_or(f64::INFINITY, |c| c.lean_sd_deg);
    let cone_free = cone.is_some() && cfg.cone.unwrap_or(cone_sd_deg <= cfg.cone_max_sd_deg);
    let refined = match cone.as_ref().filter(|_| cone_free) {
        Some(c) => axis::refine(
            &start.on_cone(c),
            &sheet_points,
            axis::Freedoms {
                axis_distance: observable,
                cone: true,
                direction: false,
            },
            &cfg.axis,
            Some(independent),
        ),
        None => axis::refine(
            &start,
            &sheet_points,
            axis::Freedoms {
                axis_distance: observable,
                cone: false,
                direction: true,
            },
            &cfg.axis,
            Some(independent),
        ),
    };
    if !cone_free && cfg.cone.is_none() {
        let (lo, hi) = (
            angles.first().map_or(0.0, |a| a.reading_rad),
            angles.last().map_or(0.0, |a| a.reading_rad),
        );
        // The lean's sd falls with the square of the sweep (the sagitta) and with the
        // square root of the planes: what it would take, in either currency.
        let short = cone_sd_deg / cfg.cone_max_sd_deg;
        warnings.push(format!(
            "the sheet's lean towards the servo axis is not observable from this sweep ({:.1}° \
             over {} planes: ± {cone_sd_deg:.2}° against the {:.2}° needed), so the axis is taken \
             parallel to the sheet; the planes inside the calibrated readings hold, but the axis \
             direction is off by the laser's lean in its holder. Observing it takes about {:.1}× \
             this sweep, or {:.0}× the board poses at this sweep",
            (hi - lo).to_degrees(),
            planes.len(),
            cfg.cone_max_sd_deg,
            short.sqrt(),
            short * short
        ));
    }
    if cfg.cone == Some(true) && !cone_free {
        warnings.push(format!(
            "the sheet's lean was asked for, but {} plane(s) give no cone of normals: the axis is \
             taken parallel to the sheet",
            planes.len()
        ));
    }
    if !refined.converged {
        warnings.push(format!(
            "the joint sheet refinement did not converge in {} iterations",
            refined.iterations
        ));
    }
    let readings: Vec<f64> = used
        .iter()
        .filter_map(|(i, _)| views[*i].reading_rad)
        .collect();
    let range = [
        readings.iter().copied().fold(f64::INFINITY, f64::min),
        readings.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ];
    let calib = refined.model.to_laser_calib(Some(range));
    for (gi, a) in angles.iter_mut().enumerate() {
        let res: Vec<f64> = refined
            .residuals
            .iter()
            .zip(&refined.inlier)
            .zip(&group_of_point)
            .filter(|((_, &inl), &g)| inl && g == gi)
            .map(|((r, _), _)| *r)
            .collect();
        a.model_rms_mm = rms(&res) * 1e3;
        if let Some(own) = a.plane {
            let model = calib.plane_at(a.reading_rad);
            let pts = groups[gi].iter().flat_map(|&k| used[k].1.iter());
            let (sum, n) = pts.fold((Vector3::zeros(), 0usize), |(s, n), p| {
                (s + p.coords, n + 1)
            });
            let centroid = sum / n.max(1) as f64;
            let (nm, no) = (
                Vector3::new(model[0], model[1], model[2]),
                Vector3::new(own[0], own[1], own[2]),
            );
            a.model_vs_plane_deg = Some(axis::direction_angle_deg(&nm, &no));
            // Where the model's sheet and this plane cross the ray to the points' centroid.
            let along = |pl: &[f64; 4], n: &Vector3<f64>| -pl[3] / n.dot(&centroid.normalize());
            a.model_vs_plane_mm = Some((along(&model, &nm) - along(&own, &no)).abs() * 1e3);
        }
    }
    let inlier_res: Vec<f64> = refined
        .residuals
        .iter()
        .zip(&refined.inlier)
        .filter(|(_, &i)| i)
        .map(|(r, _)| *r)
        .collect();
    let inliers = inlier_res.len();
    let m = &refined.model;
    let fit = RotationFit {
        angles,
        axis_point: m.point.into(),
        axis_direction: m.direction.into(),
        angle_offset_rad: calib.angle_offset_rad,
        calibrated_range_rad: range,
        axis_distance_mm: m.axis_distance_m * 1e3,
        axis_distance_observable: observable,
        axis_direction_sd_deg: match (&cone, cone_free) {
            (Some(c), true) => c.direction_sd_deg,
            _ => refined.direction_sd_deg,
        },
        initial_axis_direction: start.direction.into(),
        cone_free,
        cone_sd_deg,
        sheet_lean_deg: m
            .normal
            .dot(&m.direction)
            .clamp(-1.0, 1.0)
            .asin()
            .to_degrees(),
        iterations: refined.iterations,
        converged: refined.converged,
    };
    Ok((
        calib,
        fit,
        rms(&inlier_res),
        inliers,
        sheet_points.len() - inliers,
    ))
}

/// The sheet must turn by what the readings say: planes that stay put (or turn much more or
/// less) while the readings change mean the readings do not belong to the views.
fn check_turn(planes: &[axis::ReadingPlane], angles: &[AngleFit]) -> Result<()> {
    let by_reading =
        |a: &&axis::ReadingPlane, b: &&axis::ReadingPlane| a.reading_rad.total_cmp(&b.reading_rad);
    let (Some(lo), Some(hi)) = (
        planes.iter().min_by(by_reading),
        planes.iter().max_by(by_reading),
    ) else {
        return Ok(());
    };
    let normal = |p: &axis::ReadingPlane| Vector3::new(p.plane[0], p.plane[1], p.plane[2]);
    let turned = axis::direction_angle_deg(&normal(lo), &normal(hi));
    let span = (hi.reading_rad - lo.reading_rad).to_degrees();
    if (turned - span).abs() > (0.2 * span).max(0.5) {
        let names = |r: f64| {
            angles
                .iter()
                .find(|a| a.reading_rad == r)
                .map(|a| a.views.join(", "))
                .unwrap_or_default()
        };
        return Err(Error::input(
            "laser views",
            format!(
                "the light planes at servo readings {:.4} rad ({}) and {:.4} rad ({}) are \
                 {turned:.2}° apart, but the readings differ by {span:.2}°: the readings do not \
                 match the views (a wrong angles.csv or JointState, or a servo that did not move)",
                lo.reading_rad,
                names(lo.reading_rad),
                hi.reading_rad,
                names(hi.reading_rad)
            ),
        ));
    }
    Ok(())
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    (v.iter().map(|r| r * r).sum::<f64>() / v.len() as f64).sqrt()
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
