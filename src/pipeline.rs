//! The stage sequence of `reconstruct`: log → frames → stripe → triangulation → world frame via
//! motion → pipe model → output files. Each stage is called through its module's public API.
use crate::assess::{fit_pipe, PipeFitConfig, PipeModel};
use crate::calib::CalibrationFile;
use crate::camera::CameraModel;
use crate::error::{Error, Result};
use crate::log::{decode_gray, LogReader, Message, MessageKind};
use crate::nav::{AnchoredMotion, MotionModel};
use crate::register::{remove_small_components, OutlierConfig};
use crate::report::{self, CloudPoint, TrajectorySample};
use crate::scan::{extract_stripe, triangulate, RejectCounts, StripeConfig};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Imaging mode (paper section 6). Only translation exists until the rotating laser lands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    Auto,
    Translation,
    Rotation,
    TranslationRotation,
}

/// Every option of `reconstruct` with its default, in one place.
#[derive(Debug, Clone)]
pub struct ReconstructConfig {
    pub calib: Option<PathBuf>,
    pub out_dir: PathBuf,
    pub mode: Mode,
    /// Known uniform platform speed along the vehicle's x axis (the paper's uniform translation
    /// mode). None: integrate the DVL.
    pub speed_m_s: Option<f64>,
    pub topic_camera: Option<String>,
    pub topic_dvl: Option<String>,
    pub stripe: StripeConfig,
    pub pipe: PipeFitConfig,
    pub outliers: OutlierConfig,
    /// Triangulated points farther than this from the camera are discarded (default 2 m: the
    /// laser is invisible beyond ~1.5 m in turbid water, so such points are mismatches).
    pub max_range_m: f64,
    /// Frames decoded and processed together; bounds memory to a batch of images.
    pub batch_frames: usize,
}

impl Default for ReconstructConfig {
    fn default() -> Self {
        ReconstructConfig {
            calib: None,
            out_dir: PathBuf::from("out"),
            mode: Mode::Auto,
            speed_m_s: None,
            topic_camera: None,
            topic_dvl: None,
            stripe: StripeConfig::default(),
            pipe: PipeFitConfig::default(),
            outliers: OutlierConfig::default(),
            max_range_m: 2.0,
            batch_frames: 64,
        }
    }
}

/// What the caller is told while the pipeline runs.
#[derive(Debug, Clone)]
pub enum Progress {
    Frames { done: usize, total: usize },
    Stage(&'static str),
}

#[derive(Debug, Clone)]
pub struct ReconstructOutcome {
    pub report: report::Report,
    pub cloud_path: PathBuf,
    pub report_path: PathBuf,
    pub trajectory_path: PathBuf,
}

struct FrameResult {
    index: u32,
    points: Vec<CloudPoint>,
    rejects: RejectCounts,
}

pub fn reconstruct(
    log_path: &Path,
    cfg: &ReconstructConfig,
    progress: &mut dyn FnMut(Progress),
) -> Result<ReconstructOutcome> {
    let t_start = Instant::now();
    let mut warnings = Vec::new();
    if let Some(v) = cfg.speed_m_s {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Usage(format!(
                "--speed must be a positive number of m/s, got {v}"
            )));
        }
    }
    match cfg.mode {
        Mode::Auto | Mode::Translation => {}
        Mode::Rotation | Mode::TranslationRotation => {
            return Err(Error::Usage(
                "rotation and translation-rotation modes need the rotating-laser calibration, \
                 which this version does not have yet; use --mode translation"
                    .into(),
            ))
        }
    }

    let reader = LogReader::open(log_path)?;
    let camera_topic = reader.camera_topic(cfg.topic_camera.as_deref())?;
    let calib_path = cfg.calib.clone().ok_or_else(|| {
        Error::Usage(
            "no calibration given: pass --calib calib.json (a CameraInfo in the log has no \
             laser plane, so it cannot replace the calibration file)"
                .into(),
        )
    })?;
    let calib = CalibrationFile::load(&calib_path)?;
    let laser = calib.laser.clone().ok_or_else(|| {
        Error::input(
            &calib_path,
            "field `laser`: missing; the light plane is needed to triangulate",
        )
    })?;
    let camera = CameraModel::from_calib(&calib.camera);
    let t_base_camera = match &calib.extrinsics {
        Some(x) => x
            .imu_camera()
            .ok_or_else(|| validated_but_not_rigid("T_imu_camera"))?,
        None => {
            warnings.push(
                "calibration has no extrinsics: the camera is taken to look straight down with \
                 its x axis to the vehicle's right (T_imu_camera assumed)"
                    .to_string(),
            );
            default_t_base_camera()
        }
    };

    if let Ok(Some(imu)) = reader.find_topic(MessageKind::Imu, None) {
        warnings.push(format!(
            "IMU topic {} not used: this version assumes constant attitude (translation mode \
             without pose fusion)",
            imu.topic
        ));
    }
    // Motion first: the DVL stream is small, and every frame needs the pose at its stamp.
    progress(Progress::Stage("motion"));
    let t_motion = Instant::now();
    let motion = build_motion(&reader, cfg, &calib, &t_base_camera, &mut warnings)?;
    let motion_s = t_motion.elapsed().as_secs_f64();

    // Frames, in batches decoded and processed in parallel.
    progress(Progress::Stage("frames"));
    let t_frames = Instant::now();
    let total_frames = reader
        .topics()
        .iter()
        .find(|t| t.topic == camera_topic)
        .map(|t| t.message_count as usize)
        .unwrap_or(0);
    let mut results: Vec<FrameResult> = Vec::new();
    let mut batch: Vec<(u32, Message)> = Vec::with_capacity(cfg.batch_frames);
    let mut stamps: Vec<i64> = Vec::new();
    let mut decode_errors: Vec<String> = Vec::new();
    // The world origin is the pose at the first camera message, so motion is anchored there.
    let mut anchored: Option<AnchoredMotion> = None;
    let process =
        |batch: &mut Vec<(u32, Message)>, motion: &AnchoredMotion| -> Vec<Result<FrameResult>> {
            batch
                .par_drain(..)
                .map(|(index, msg)| {
                    process_frame(
                        index,
                        &msg,
                        &camera,
                        &laser.plane,
                        &t_base_camera,
                        motion,
                        cfg,
                    )
                })
                .collect()
        };
    // The reader yields an Err for each undecodable message and goes on, and ends the stream
    // after one Err where the file is truncated or corrupt; both are collected here.
    let mut stream_errors: Vec<Error> = Vec::new();
    for item in reader.messages(&[camera_topic.as_str()]) {
        let item = match item {
            Ok(item) => item,
            Err(e) => {
                stream_errors.push(e);
                continue;
            }
        };
        let stamp = item.msg.header().stamp_ns;
        let motion_ref = anchored.get_or_insert_with(|| AnchoredMotion {
            model: motion.clone(),
            t0_ns: stamp,
        });
        batch.push((stamps.len() as u32, item.msg));
        stamps.push(stamp);
        if batch.len() >= cfg.batch_frames {
            collect_frames(
                process(&mut batch, motion_ref),
                &mut results,
                &mut decode_errors,
            );
            progress(Progress::Frames {
                done: stamps.len(),
                total: total_frames,
            });
        }
    }
    if let Some(m) = &anchored {
        collect_frames(process(&mut batch, m), &mut results, &mut decode_errors);
    }
    let frames_seen = stamps.len();
    progress(Progress::Frames {
        done: frames_seen,
        total: total_frames.max(frames_seen),
    });
    if let Some(last) = stream_errors.last() {
        if results.iter().all(|r| r.points.is_empty()) {
            return Err(Error::input(
                log_path,
                format!("the log is unreadable before any usable frame: {last}"),
            ));
        }
        warnings.push(format!(
            "log truncated or corrupt: {} camera message(s) unreadable after {frames_seen} \
             readable frames; every complete frame was reconstructed (last error: {last})",
            stream_errors.len()
        ));
    }
    if frames_seen == 0 {
        return Err(Error::input(
            log_path,
            format!("camera topic {} holds no messages", camera_topic),
        ));
    }
    if !decode_errors.is_empty() {
        // One bad frame is a warning; a stream where no frame decodes is an input error.
        if decode_errors.len() == frames_seen {
            return Err(Error::input(log_path, decode_errors[0].clone()));
        }
        warnings.push(format!(
            "{} camera frames could not be decoded and were skipped (first: {})",
            decode_errors.len(),
            decode_errors[0]
        ));
    }
    let frames_s = t_frames.elapsed().as_secs_f64();

    let mut rejects = RejectCounts::default();
    let mut cloud = Vec::new();
    let mut frames_used = 0usize;
    results.sort_by_key(|r| r.index);
    for r in &results {
        rejects.add(&r.rejects);
        if !r.points.is_empty() {
            frames_used += 1;
        }
        cloud.extend_from_slice(&r.points);
    }
    if cloud.is_empty() {
        return Err(Error::input(
            log_path,
            format!(
                "no laser stripe found in any of {frames_seen} frames on {} (columns rejected: \
                 {} without stripe, {} saturated, {} reflections)",
                camera_topic, rejects.no_stripe, rejects.saturated, rejects.reflection
            ),
        ));
    }

    progress(Progress::Stage("outliers"));
    let anchored = anchored.ok_or_else(|| Error::Internal("frames without an anchor".into()))?;
    let travelled = match (stamps.first(), stamps.last()) {
        (Some(&a), Some(&b)) => (anchored.position_at(b) - anchored.position_at(a)).norm(),
        _ => 0.0,
    };
    let stripe_spacing_m = travelled / (frames_seen.max(2) - 1) as f64;
    let outlier_cfg = OutlierConfig {
        voxel_m: cfg.outliers.voxel_m.max(1.2 * stripe_spacing_m),
        ..cfg.outliers.clone()
    };
    let positions: Vec<[f32; 3]> = cloud.iter().map(|c| c.p).collect();
    let (keep, isolated_removed) = remove_small_components(&positions, &outlier_cfg);
    let mut keep_iter = keep.iter();
    cloud.retain(|_| *keep_iter.next().unwrap_or(&false));

    progress(Progress::Stage("pipe model"));
    let t_fit = Instant::now();
    let world: Vec<Point3<f64>> = cloud
        .iter()
        .map(|c| Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64))
        .collect();
    let pipe: Option<PipeModel> = match fit_pipe(&world, &cfg.pipe) {
        Ok(m) => {
            warnings.extend(m.warnings.iter().cloned());
            Some(m)
        }
        Err(e) => {
            warnings.push(format!("pipe model not fitted: {e}"));
            None
        }
    };
    let fit_s = t_fit.elapsed().as_secs_f64();

    progress(Progress::Stage("writing outputs"));
    let t_write = Instant::now();
    let trajectory: Vec<TrajectorySample> = stamps
        .iter()
        .map(|&s| TrajectorySample {
            t_s: (s - anchored.t0_ns) as f64 * 1e-9,
            position: anchored.position_at(s).into(),
            orientation: [0.0, 0.0, 0.0, 1.0],
            velocity: anchored.velocity_at(s).into(),
        })
        .collect();
    std::fs::create_dir_all(&cfg.out_dir).map_err(|e| Error::io(&cfg.out_dir, e))?;
    let cloud_path = cfg.out_dir.join("cloud.ply");
    let report_path = cfg.out_dir.join("report.json");
    let trajectory_path = cfg.out_dir.join("trajectory.csv");
    report::write_ply(
        &cloud_path,
        &cloud,
        &[format!(
            "uwsld {} translation-mode reconstruction",
            env!("CARGO_PKG_VERSION")
        )],
    )?;
    report::write_trajectory_csv(&trajectory_path, &trajectory, motion.source().as_str())?;
    let write_s = t_write.elapsed().as_secs_f64();

    let input = report::InputSummary::describe(
        log_path,
        &camera_topic,
        stamps.first().copied(),
        stamps.last().copied(),
        frames_seen,
        frames_used,
    )?;
    let report = report::Report {
        format: report::REPORT_FORMAT.to_string(),
        tool: report::ToolInfo::current(),
        input,
        calibration: report::CalibrationSummary::from_file(&calib_path, &calib),
        mode: "translation".to_string(),
        motion: report::MotionSummary {
            source: motion.source().as_str().to_string(),
            speed_m_s: cfg.speed_m_s,
            distance_m: trajectory
                .last()
                .map(|s| nalgebra::Vector3::from(s.position).norm())
                .unwrap_or(0.0),
        },
        pipe: pipe.as_ref().map(report::PipeReport::from_model),
        defects: Vec::new(),
        quality: report::Quality {
            points: cloud.len() as u64,
            pipe_points: pipe.as_ref().map(|p| p.pipe_points as u64),
            rejected_columns: rejects,
            isolated_points_removed: isolated_removed as u64,
            registration_rmse_mm: None,
            dvl_outage_s: motion.outage_s(),
        },
        timings_s: report::Timings {
            motion: motion_s,
            frames: frames_s,
            pipe_model: fit_s,
            write: write_s,
            total: t_start.elapsed().as_secs_f64(),
        },
        warnings,
    };
    report.save(&report_path)?;
    Ok(ReconstructOutcome {
        report,
        cloud_path,
        report_path,
        trajectory_path,
    })
}

fn collect_frames(
    batch: Vec<Result<FrameResult>>,
    results: &mut Vec<FrameResult>,
    errors: &mut Vec<String>,
) {
    for r in batch {
        match r {
            Ok(f) => results.push(f),
            Err(e) => errors.push(e.to_string()),
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn process_frame(
    index: u32,
    msg: &Message,
    camera: &CameraModel,
    plane: &[f64; 4],
    t_base_camera: &Isometry3<f64>,
    motion: &AnchoredMotion,
    cfg: &ReconstructConfig,
) -> Result<FrameResult> {
    let frame = decode_gray(msg)?;
    if frame.width != camera.width || frame.height != camera.height {
        return Err(Error::Usage(format!(
            "camera frame {index} is {}x{} but the calibration is for {}x{}",
            frame.width, frame.height, camera.width, camera.height
        )));
    }
    let (stripe, rejects) = extract_stripe(&frame, &cfg.stripe);
    // Translation mode: the vehicle keeps its attitude, so the world pose is a pure translation.
    let offset = motion.position_at(frame.stamp_ns);
    let points = triangulate(camera, plane, &stripe, cfg.max_range_m)
        .into_iter()
        .map(|cp| {
            let w = t_base_camera * cp.p + offset;
            CloudPoint {
                p: [w.x as f32, w.y as f32, w.z as f32],
                intensity: cp.intensity,
                frame: index,
            }
        })
        .collect();
    Ok(FrameResult {
        index,
        points,
        rejects,
    })
}

/// The vehicle's motion: the known uniform speed, or the DVL's along-track speed integrated.
fn build_motion(
    reader: &LogReader,
    cfg: &ReconstructConfig,
    calib: &CalibrationFile,
    t_base_camera: &Isometry3<f64>,
    warnings: &mut Vec<String>,
) -> Result<MotionModel> {
    Ok(match cfg.speed_m_s {
        Some(v) => MotionModel::uniform(v),
        None => {
            let dvl_topic = find_dvl_topic(reader, cfg.topic_dvl.as_deref())?.ok_or_else(|| {
                Error::input(
                    reader.path(),
                    format!(
                        "no DVL topic (types {} or {}) and no --speed given: the motion along the \
                         pipe is unknown; {}",
                        MessageKind::Dvl.ros_type(),
                        MessageKind::TwistWithCovarianceStamped.ros_type(),
                        reader.topic_list()
                    ),
                )
            })?;
            let r_base_dvl = match &calib.extrinsics {
                Some(x) => {
                    let t_camera_dvl = x
                        .camera_dvl()
                        .ok_or_else(|| validated_but_not_rigid("T_camera_dvl"))?;
                    (t_base_camera * t_camera_dvl).rotation
                }
                None => UnitQuaternion::identity(),
            };
            let mut samples = Vec::new();
            let mut unreadable = Vec::new();
            for item in reader.messages(&[dvl_topic.as_str()]) {
                match item {
                    Ok(item) => samples.push(item.msg),
                    Err(e) => unreadable.push(e),
                }
            }
            if let Some(last) = unreadable.last() {
                warnings.push(format!(
                    "{} DVL message(s) on {dvl_topic} unreadable (last: {last})",
                    unreadable.len()
                ));
            }
            let (model, dvl_warnings) =
                MotionModel::from_dvl(&samples, &r_base_dvl, &dvl_topic, true)?;
            warnings.extend(dvl_warnings);
            warnings.push(format!(
                "motion integrated from the DVL alone ({dvl_topic}, along-track speed only): \
                 DVL noise of ~1 mm/s integrates to about 1 % of length at slow scan speeds; \
                 give --speed for a calibrated motion platform"
            ));
            model
        }
    })
}

fn find_dvl_topic(reader: &LogReader, explicit: Option<&str>) -> Result<Option<String>> {
    let kinds = [MessageKind::Dvl, MessageKind::TwistWithCovarianceStamped];
    Ok(reader
        .find_topic_of(&kinds, explicit, "--topic-dvl")?
        .map(|t| t.topic.clone()))
}

/// `CalibrationFile::load` rejects non-rigid extrinsics, so reaching this is a bug.
fn validated_but_not_rigid(field: &str) -> Error {
    Error::Internal(format!(
        "extrinsics.{field} passed validation but is not rigid"
    ))
}

/// Camera looking straight down, image x to the vehicle's right, image y backwards.
fn default_t_base_camera() -> Isometry3<f64> {
    let r = nalgebra::Matrix3::new(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
    )
}
