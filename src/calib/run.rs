//! `uwsld calibrate`: views in, `calib.json` out. Finds the board in every view, estimates the
//! lens (in air, or behind a flat port whose geometry the housing's drawing gives), and, when
//! the input holds stripe-on-board views, the laser's light plane.
use super::detect::{detect_board, BoardSpec, DetectConfig, DetectOutcome};
use super::intrinsics::{
    calibrate_intrinsics, IntrinsicsConfig, IntrinsicsResult, Pinhole, RayModel, ViewObservations,
};
use super::laser::log_views::find_laser_views;
use super::laser::{fit_laser_plane, EstimatedCamera, LaserPlaneConfig, LaserPlaneFit};
use super::views::{load_views, LogViewOptions, Skipped, View};
use super::{CalibrationFile, CameraCalib, Extrinsics, FlatPort, CALIBRATION_FORMAT};
use crate::camera::CameraModel;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where the flat-port geometry comes from.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum PortSource {
    /// `port.json` in the input folder when there is one, else in air.
    #[default]
    Auto,
    /// In air (or refraction folded into the lens model): `pinhole-brown`.
    None,
    /// A `port.json` file.
    File(PathBuf),
}

/// Every option of a calibration run; defaults in `Default`.
#[derive(Debug, Clone, Default)]
pub struct CalibrateConfig {
    /// The board; None reads `board.json` from the input folder.
    pub board: Option<BoardSpec>,
    pub port: PortSource,
    /// Frame selection when the input is a log.
    pub log: LogViewOptions,
    /// A calibration file (the vehicle's mounting drawing, or an earlier calibration) whose
    /// `extrinsics` this run copies: it does not estimate them. None: `mounting.json` in the
    /// input folder when there is one.
    pub extrinsics_from: Option<PathBuf>,
    /// Write every view with its corners and residual arrows here.
    pub debug_dir: Option<PathBuf>,
    pub detect: DetectConfig,
    pub intrinsics: IntrinsicsConfig,
    pub laser: LaserPlaneConfig,
}

/// Progress of a run, for a progress bar.
#[derive(Debug, Clone)]
pub enum Progress {
    Stage(String),
    Views { done: usize, total: usize },
}

/// One row of the per-view table.
#[derive(Debug, Clone, Serialize)]
pub struct ViewRow {
    pub name: String,
    /// "used", "no board", or why the view was not used.
    pub status: String,
    pub corners: usize,
    pub complete: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_px: Option<f64>,
    pub outliers: usize,
    pub detect_ms: f64,
}

/// Everything a calibration run measured, for the table on stderr and `--json`.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationReport {
    pub input: PathBuf,
    pub board: BoardSpec,
    pub model: String,
    pub width: u32,
    pub height: u32,
    #[serde(rename = "K")]
    pub k: [f64; 5],
    pub dist: [f64; 5],
    #[serde(rename = "std_dev_K")]
    pub std_dev_k: [f64; 5],
    pub std_dev_dist: [f64; 5],
    pub rms_px: f64,
    pub reliable: bool,
    /// Views in which the board was found.
    pub views_found: usize,
    /// Views the intrinsics were estimated from (found, and not mostly outliers).
    pub views_used: usize,
    pub views_total: usize,
    pub outliers_dropped: usize,
    pub iterations: usize,
    pub converged: bool,
    /// The figures behind `reliable` (tilt spread, image coverage, conditioning).
    pub diagnostics: super::intrinsics::IntrinsicsDiagnostics,
    pub views: Vec<ViewRow>,
    pub skipped: Vec<Skipped>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub laser: Option<LaserPlaneFit>,
    pub warnings: Vec<String>,
    pub timings_s: BTreeMap<String, f64>,
}

pub struct CalibrateOutcome {
    pub calibration: CalibrationFile,
    pub report: CalibrationReport,
    /// Per-view residuals, kept for the debug pictures.
    pub intrinsics: IntrinsicsResult,
}

/// The air-side ray through a flat port, exactly (Snell at both glass faces).
pub struct FlatPortRays {
    pub port: FlatPort,
}

impl RayModel for FlatPortRays {
    fn normalized(&self, p_cam: &Vector3<f64>) -> Option<Vector2<f64>> {
        let d = crate::camera::port::air_direction(&self.port, p_cam)?;
        (d.z > 1e-9).then(|| Vector2::new(d.x / d.z, d.y / d.z))
    }
    fn paraxial_magnification(&self) -> f64 {
        // Near the axis Snell's law scales the tangent of the angle by n_water / n_air.
        self.port.n_water
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::input(path, format!("not a valid {what}: {e}")))
}

/// The `extrinsics` section of any JSON file that has one (a calib.json, or a mounting file
/// holding only that section), checked to be rigid.
fn load_extrinsics(path: &Path) -> Result<Extrinsics> {
    #[derive(serde::Deserialize)]
    struct WithExtrinsics {
        extrinsics: Option<Extrinsics>,
    }
    let file: WithExtrinsics = read_json(path, "file with an extrinsics section")?;
    let e = file
        .extrinsics
        .ok_or_else(|| Error::input(path, "has no extrinsics section to copy"))?;
    if let Some(why) = e.problem() {
        return Err(Error::input(path, format!("extrinsics.{why}")));
    }
    Ok(e)
}

fn validate_board(b: &BoardSpec, origin: &Path) -> Result<()> {
    if b.cols < 2 || b.rows < 2 {
        return Err(Error::input(
            origin,
            format!(
                "board {}x{}: a board needs at least 2x2 inner corners",
                b.cols, b.rows
            ),
        ));
    }
    if !(b.square_m.is_finite() && b.square_m > 0.0) {
        return Err(Error::input(
            origin,
            format!("square size {} m must be a positive number", b.square_m),
        ));
    }
    Ok(())
}

fn resolve_board(cfg: &CalibrateConfig, folder: Option<&Path>, input: &Path) -> Result<BoardSpec> {
    if let Some(b) = cfg.board {
        validate_board(&b, Path::new("--board"))?;
        return Ok(b);
    }
    let path = folder.map(|f| f.join("board.json")).filter(|p| p.exists());
    let Some(path) = path else {
        return Err(Error::input(
            input,
            "no board given: pass --board COLSxROWS --square METRES (inner corners, as OpenCV \
             counts them), or put a board.json ({\"cols\", \"rows\", \"square_m\"}) in the folder",
        ));
    };
    let b: BoardSpec = read_json(&path, "board.json ({\"cols\", \"rows\", \"square_m\"})")?;
    validate_board(&b, &path)?;
    Ok(b)
}

fn resolve_port(cfg: &CalibrateConfig, folder: Option<&Path>) -> Result<Option<FlatPort>> {
    let path = match &cfg.port {
        PortSource::None => return Ok(None),
        PortSource::File(p) => p.clone(),
        PortSource::Auto => match folder.map(|f| f.join("port.json")).filter(|p| p.exists()) {
            Some(p) => p,
            None => return Ok(None),
        },
    };
    let port: FlatPort = read_json(
        &path,
        "port.json ({\"normal\", \"d0_m\", \"glass_thickness_m\", \"n_glass\", \"n_water\"})",
    )?;
    if let Some(why) = port.problem() {
        return Err(Error::input(&path, format!("port: {why}")));
    }
    Ok(Some(port))
}

struct Detected {
    obs: Option<ViewObservations>,
    complete: bool,
    seen_grid: Option<(usize, usize)>,
    ms: f64,
}

fn detect_all(
    views: &[View],
    board: &BoardSpec,
    cfg: &DetectConfig,
    progress: &mut dyn FnMut(Progress),
) -> Vec<Detected> {
    let mut out = Vec::with_capacity(views.len());
    // Batches keep the progress bar moving without sharing the callback across threads.
    let batch = rayon::current_num_threads().max(1) * 2;
    progress(Progress::Views {
        done: 0,
        total: views.len(),
    });
    for chunk in views.chunks(batch) {
        let found: Vec<Detected> = chunk
            .par_iter()
            .map(|v| {
                let started = Instant::now();
                let outcome = detect_board(&v.image, board, cfg);
                let ms = started.elapsed().as_secs_f64() * 1e3;
                match outcome {
                    DetectOutcome::Found(d) => Detected {
                        obs: Some(ViewObservations::from_detection(&v.name, &d, board)),
                        complete: d.complete,
                        seen_grid: None,
                        ms,
                    },
                    DetectOutcome::NotFound { seen_grid } => Detected {
                        obs: None,
                        complete: false,
                        seen_grid,
                        ms,
                    },
                }
            })
            .collect();
        out.extend(found);
        progress(Progress::Views {
            done: out.len(),
            total: views.len(),
        });
    }
    out
}

fn no_board_error(source: &Path, board: &BoardSpec, detected: &[Detected]) -> Error {
    let mut seen: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    for d in detected {
        if let Some(g) = d.seen_grid {
            *seen.entry(g).or_default() += 1;
        }
    }
    let found = if seen.is_empty() {
        "no checkerboard grid of any size was recognised either".to_string()
    } else {
        let list: Vec<String> = seen
            .iter()
            .map(|((c, r), n)| format!("a {c}x{r} grid in {n} image(s)"))
            .collect();
        format!(
            "found instead {} (is --board wrong? it counts inner corners, as OpenCV does)",
            list.join(", ")
        )
    };
    Error::input(
        source,
        format!(
            "no {}x{} board was found in any of the {} image(s); {found}",
            board.cols,
            board.rows,
            detected.len()
        ),
    )
}

/// Run a calibration on a folder of images or a log.
pub fn calibrate(
    input: &Path,
    cfg: &CalibrateConfig,
    progress: &mut dyn FnMut(Progress),
) -> Result<CalibrateOutcome> {
    let started = Instant::now();
    let mut timings = BTreeMap::new();
    progress(Progress::Stage("reading".into()));
    let mut set = load_views(input, &cfg.log)?;
    let folder = set.folder.clone();
    let board = resolve_board(cfg, folder.as_deref(), input)?;
    let port = resolve_port(cfg, folder.as_deref())?;
    if set.views.is_empty() {
        let why = set
            .skipped
            .iter()
            .map(|s| format!("{}: {}", s.name, s.reason))
            .collect::<Vec<_>>()
            .join("; ");
        return Err(Error::input(
            &set.source,
            format!("no readable board image ({why})"),
        ));
    }
    let (width, height) = set.views[0].image.dimensions();
    let mut early_warnings = Vec::new();
    if set.log.is_some() && set.every > 1 && cfg.log.every.is_none() {
        early_warnings.push(format!(
            "used every {}th camera frame ({} views) to stay within {} views; pass --every to choose",
            set.every,
            set.views.len(),
            cfg.log.max_views
        ));
    }
    timings.insert("read".to_string(), started.elapsed().as_secs_f64());

    progress(Progress::Stage("detecting".into()));
    let t = Instant::now();
    let detected = detect_all(&set.views, &board, &cfg.detect, progress);
    timings.insert("detect".to_string(), t.elapsed().as_secs_f64());
    let extrinsics_path = cfg.extrinsics_from.clone().or_else(|| {
        folder
            .as_ref()
            .map(|f| f.join("mounting.json"))
            .filter(|p| p.exists())
    });
    let extrinsics = extrinsics_path
        .as_deref()
        .map(load_extrinsics)
        .transpose()?;
    // A log's laser views are found among its frames; a folder's are named laser_NN.png.
    let (laser_views, laser_frames, readings_source) = match &set.log {
        Some(log) => {
            let boards: Vec<Option<&ViewObservations>> =
                detected.iter().map(|d| d.obs.as_ref()).collect();
            let found = find_laser_views(
                &set.views,
                &boards,
                &board,
                &cfg.detect,
                log.servo.as_ref(),
                extrinsics
                    .as_ref()
                    .map_or(0.0, |e| e.time_offset_camera_imu_s),
                &cfg.laser,
            )?;
            early_warnings.extend(found.warnings);
            if !found.views.is_empty() && log.servo.is_none() {
                early_warnings.push(format!(
                    "{} laser view(s) but no JointState topic in the log: the laser is taken as \
                     fixed (one sheet)",
                    found.views.len()
                ));
            }
            let source = format!(
                "the log has no JointState (sensor_msgs/msg/JointState) topic such as \
                 /laser/joint_states to give them; {}",
                log.topic_list
            );
            (found.views, found.laser_frames, source)
        }
        None => (
            std::mem::take(&mut set.laser),
            Vec::new(),
            format!(
                "put an angles.csv (file,angle_rad) beside the laser views in {}",
                set.source.display()
            ),
        ),
    };
    let observations: Vec<ViewObservations> = detected
        .iter()
        .enumerate()
        .filter(|(i, _)| !laser_frames.contains(i))
        .filter_map(|(_, d)| d.obs.clone())
        .collect();
    if observations.is_empty() {
        return Err(no_board_error(&set.source, &board, &detected));
    }
    if observations.len() < 3 {
        return Err(Error::input(
            &set.source,
            format!(
                "a board was found in only {} of {} view(s); the intrinsics need at least 3 \
                 views of the board at different tilts",
                observations.len(),
                set.views.len()
            ),
        ));
    }

    progress(Progress::Stage("estimating".into()));
    let t = Instant::now();
    let rays: Box<dyn RayModel> = match &port {
        Some(p) => Box::new(FlatPortRays { port: p.clone() }),
        None => Box::new(Pinhole),
    };
    let intr = calibrate_intrinsics(&observations, width, height, rays.as_ref(), &cfg.intrinsics)?;
    timings.insert("intrinsics".to_string(), t.elapsed().as_secs_f64());

    let mut warnings = early_warnings;
    warnings.extend(intr.warnings.iter().cloned());
    let model = if port.is_some() {
        "flat-port"
    } else {
        "pinhole-brown"
    };
    let camera = CameraCalib {
        model: model.to_string(),
        width,
        height,
        k: intr.k,
        dist: intr.dist,
        port: port.clone(),
        rms_px: Some(intr.rms_px),
        per_view_rms_px: intr.views.iter().map(|v| v.rms_px).collect(),
        std_dev: Some(
            intr.std_dev_k
                .iter()
                .chain(intr.std_dev_dist.iter())
                .copied()
                .collect(),
        ),
    };
    if !intr.reliable {
        warnings.insert(
            0,
            "UNRELIABLE CALIBRATION: the views do not constrain the intrinsics (see the \
             warnings below); take more views at varied tilts and positions across the image"
                .to_string(),
        );
    }

    let mut laser_fit = None;
    let mut laser = None;
    if !laser_views.is_empty() {
        progress(Progress::Stage("light plane".into()));
        let t = Instant::now();
        let model = CameraModel::from_calib(&camera);
        let cam = EstimatedCamera {
            model: &model,
            k: intr.k,
            dist: intr.dist,
            rays: rays.as_ref(),
        };
        let fit = fit_laser_plane(
            &laser_views,
            &cam,
            &board,
            &cfg.detect,
            &cfg.laser,
            &readings_source,
        )?;
        timings.insert("laser".to_string(), t.elapsed().as_secs_f64());
        warnings.extend(fit.warnings.iter().cloned());
        laser = Some(fit.laser.clone());
        laser_fit = Some(fit);
    }
    if let Some(p) = &extrinsics_path {
        warnings.push(format!(
            "extrinsics copied from {} (not estimated by this run)",
            p.display()
        ));
    }

    let mut rows = Vec::with_capacity(set.views.len());
    let result_of = |name: &str| intr.views.iter().find(|v| v.name == name);
    for (i, (view, det)) in set.views.iter().zip(&detected).enumerate() {
        let row = match &det.obs {
            Some(obs) if laser_frames.contains(&i) => ViewRow {
                name: view.name.clone(),
                status: "laser view".into(),
                corners: obs.image.len(),
                complete: det.complete,
                rms_px: None,
                outliers: 0,
                detect_ms: det.ms,
            },
            Some(obs) => {
                let r = result_of(&view.name);
                ViewRow {
                    name: view.name.clone(),
                    status: match r {
                        Some(r) if r.corners_used == 0 => "dropped (mostly outliers)".into(),
                        Some(_) => "used".into(),
                        None => "unusable (see warnings)".into(),
                    },
                    corners: obs.image.len(),
                    complete: det.complete,
                    rms_px: r.map(|r| r.rms_px),
                    outliers: r.map(|r| r.outliers).unwrap_or(0),
                    detect_ms: det.ms,
                }
            }
            None => ViewRow {
                name: view.name.clone(),
                status: match det.seen_grid {
                    Some((c, r)) => format!("no board ({c}x{r} grid seen)"),
                    None => "no board".into(),
                },
                corners: 0,
                complete: false,
                rms_px: None,
                outliers: 0,
                detect_ms: det.ms,
            },
        };
        rows.push(row);
    }

    if let Some(dir) = &cfg.debug_dir {
        progress(Progress::Stage("debug images".into()));
        write_debug_views(dir, &set.views, &detected, &intr)?;
    }
    timings.insert("total".to_string(), started.elapsed().as_secs_f64());
    let report = CalibrationReport {
        input: set.source.clone(),
        board,
        model: model.to_string(),
        width,
        height,
        k: intr.k,
        dist: intr.dist,
        std_dev_k: intr.std_dev_k,
        std_dev_dist: intr.std_dev_dist,
        rms_px: intr.rms_px,
        reliable: intr.reliable,
        views_found: observations.len(),
        views_used: intr.views.iter().filter(|v| v.corners_used > 0).count(),
        views_total: set.views.len(),
        outliers_dropped: intr.outliers_dropped,
        iterations: intr.iterations,
        converged: intr.converged,
        diagnostics: intr.diagnostics.clone(),
        views: rows,
        skipped: set.skipped.clone(),
        laser: laser_fit,
        warnings,
        timings_s: timings,
    };
    Ok(CalibrateOutcome {
        calibration: CalibrationFile {
            format: CALIBRATION_FORMAT.to_string(),
            camera,
            laser,
            extrinsics,
        },
        report,
        intrinsics: intr,
    })
}

fn write_debug_views(
    dir: &Path,
    views: &[View],
    detected: &[Detected],
    intr: &IntrinsicsResult,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let max_residual = intr
        .views
        .iter()
        .flat_map(|v| v.residuals.iter())
        .map(|r| r[0].hypot(r[1]))
        .fold(0.0f64, f64::max);
    // Arrows of the largest residual reach ~15 px, so sub-pixel errors stay visible.
    let gain = if max_residual > 0.0 {
        (15.0 / max_residual).min(200.0)
    } else {
        1.0
    };
    for (view, det) in views.iter().zip(detected) {
        let (corners, residuals, inlier) = match &det.obs {
            Some(obs) => match intr.views.iter().find(|v| v.name == view.name) {
                Some(r) => (obs.image.clone(), r.residuals.clone(), r.inlier.clone()),
                None => (obs.image.clone(), vec![], vec![]),
            },
            None => (vec![], vec![], vec![]),
        };
        let img = super::debug::draw_view(&view.image, &corners, &residuals, &inlier, gain);
        let stem = view.name.replace(['/', '#'], "_");
        let path = dir.join(format!(
            "{}.debug.png",
            Path::new(&stem).with_extension("").display()
        ));
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|e| Error::Internal(format!("encoding {}: {e}", path.display())))?;
        write_atomic(&path, &bytes)?;
    }
    Ok(())
}

/// `calib.json` plus the camera part as ROS `camera_info` YAML and OpenCV YAML beside it;
/// returns the paths written. Each file is written atomically.
pub fn write_calibration(calibration: &CalibrationFile, path: &Path) -> Result<Vec<PathBuf>> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "calib".into());
    let info = path.with_file_name(format!("{stem}.camera_info.yaml"));
    let ocv = path.with_file_name(format!("{stem}.opencv.yaml"));
    calibration.save(path)?;
    write_atomic(
        &info,
        super::export::camera_info_yaml(&calibration.camera, "uwsld").as_bytes(),
    )?;
    write_atomic(
        &ocv,
        super::export::opencv_yaml(&calibration.camera).as_bytes(),
    )?;
    Ok(vec![path.to_path_buf(), info, ocv])
}
