//! The pose stage on its own (`uwsld fuse`): read the IMU, DVL and (when present) ground truth
//! from a log, fuse them, write `trajectory.csv`, and compare with the truth.
use crate::calib::CalibrationFile;
use crate::error::{Error, Result};
use crate::log::{LogReader, MessageKind};
use crate::nav::fusion::{fuse, DvlHealth, FilterStats, FusionConfig, FusionInputs, Method};
use crate::nav::metrics::{compare, TrajectoryErrors};
use crate::nav::{DvlSample, ImuSample, Pose};
use crate::nav::sync::{
    dvl_from_messages, imu_from_messages, poses_from_messages, PoseTrack, StreamReport,
};
use crate::report::{write_trajectory_csv, TrajectorySample};
use nalgebra::Isometry3;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The topic simulated logs carry their truth on.
pub const GROUND_TRUTH_TOPIC: &str = "/ground_truth/pose";

#[derive(Debug, Clone)]
pub struct FuseRunConfig {
    /// The estimator and its noise model. Default: `FusionConfig::default()` (AEKF).
    pub fusion: FusionConfig,
    /// calib.json with `T_imu_camera`, `T_camera_dvl` and the time offset. Default None: the
    /// DVL frame is taken as the IMU frame (with a warning).
    pub calib: Option<PathBuf>,
    /// Where `trajectory.csv` goes (created if missing). Default `out`.
    pub out_dir: PathBuf,
    /// Ask for image-aided fusion. Default false; not wired to `nav::visual` here yet, so it
    /// only adds a warning.
    pub image_aid: bool,
    /// Explicit IMU / DVL topics when a log has several. Default None (found by type).
    pub topic_imu: Option<String>,
    pub topic_dvl: Option<String>,
}

impl Default for FuseRunConfig {
    fn default() -> Self {
        FuseRunConfig {
            fusion: FusionConfig::default(),
            calib: None,
            out_dir: PathBuf::from("out"),
            image_aid: false,
            topic_imu: None,
            topic_dvl: None,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct FuseRunOutput {
    pub method: Method,
    pub bias_states: bool,
    pub streams: Vec<StreamReport>,
    pub dvl_health: DvlHealth,
    pub visual_used: usize,
    pub visual_rejected: usize,
    /// Against `/ground_truth/pose` when the log has it.
    pub errors: Option<TrajectoryErrors>,
    pub gyro_bias_rad_s: [f64; 3],
    pub accel_bias_m_s2: [f64; 3],
    pub stats: FilterStats,
    pub warnings: Vec<String>,
    pub trajectory_path: PathBuf,
    /// Rows in trajectory.csv (camera frames, or every fused pose without a camera).
    pub trajectory_rows: usize,
    #[serde(skip)]
    pub track: PoseTrack,
}

/// Where the sensors sit on the IMU and how the camera clock relates to it.
#[derive(Debug, Clone, Copy)]
pub struct Mounting {
    pub t_imu_dvl: Isometry3<f64>,
    pub t_imu_camera: Isometry3<f64>,
    /// Kalibr: t_imu = t_camera + offset, s.
    pub offset_s: f64,
}

fn mounting(calib: Option<&Path>, warnings: &mut Vec<String>) -> Result<Mounting> {
    let Some(path) = calib else {
        warnings.push(
            "no --calib: the DVL frame is taken as the IMU frame (no lever arm, no rotation) \
             and the camera clock as the IMU clock"
                .into(),
        );
        return Ok(Mounting {
            t_imu_dvl: Isometry3::identity(),
            t_imu_camera: Isometry3::identity(),
            offset_s: 0.0,
        });
    };
    let file = CalibrationFile::load(path)?;
    file.validate(path)?;
    mounting_of(path, &file, warnings)
}

/// The mounting a calibration file gives (its extrinsics; identity with a warning without).
pub fn mounting_of(
    path: &Path,
    file: &CalibrationFile,
    warnings: &mut Vec<String>,
) -> Result<Mounting> {
    let Some(ext) = &file.extrinsics else {
        warnings.push(format!(
            "{} has no extrinsics: the DVL frame is taken as the IMU frame",
            path.display()
        ));
        return Ok(Mounting {
            t_imu_dvl: Isometry3::identity(),
            t_imu_camera: Isometry3::identity(),
            offset_s: 0.0,
        });
    };
    let bad =
        |field: &str| Error::input(path, format!("extrinsics.{field} is not a rigid transform"));
    let t_imu_camera = ext.imu_camera().ok_or_else(|| bad("T_imu_camera"))?;
    let t_camera_dvl = ext.camera_dvl().ok_or_else(|| bad("T_camera_dvl"))?;
    Ok(Mounting {
        t_imu_dvl: t_imu_camera * t_camera_dvl,
        t_imu_camera,
        offset_s: ext.time_offset_camera_imu_s,
    })
}

/// Reads `log`, fuses with `cfg.fusion`, writes `cfg.out_dir/trajectory.csv` (atomically).
pub fn run(log: &Path, cfg: &FuseRunConfig) -> Result<FuseRunOutput> {
    let reader = LogReader::open(log)?;
    let mut warnings = Vec::new();
    let streams_read = read_nav_streams(
        &reader,
        cfg.topic_imu.as_deref(),
        cfg.topic_dvl.as_deref(),
        None,
    )?;
    let NavStreams {
        imu,
        dvl,
        truth,
        camera_stamps,
        ..
    } = &streams_read;
    warnings.extend(streams_read.warnings.iter().cloned());
    let streams: Vec<StreamReport> = streams_read
        .imu_report
        .iter()
        .chain(streams_read.dvl_report.iter())
        .cloned()
        .collect();
    let m = mounting(cfg.calib.as_deref(), &mut warnings)?;
    if cfg.image_aid {
        warnings.push(
            "--image-aid on: image-aided displacements are not wired into `fuse` yet (needs \
             nav::visual); fused without them"
                .into(),
        );
    }
    let inputs = FusionInputs {
        imu,
        dvl,
        visual: &[],
        t_imu_dvl: m.t_imu_dvl,
        t_imu_camera: m.t_imu_camera,
        time_offset_camera_imu_s: m.offset_s,
    };
    let outcome = fuse(&inputs, &cfg.fusion)?;
    for w in outcome.warnings {
        // Name the topic in the fusion's IMU warnings.
        let imu_topic = streams_read.imu_report.as_ref().map(|r| r.topic.as_str());
        match (w.strip_prefix("IMU "), imu_topic) {
            (Some(rest), Some(t)) => warnings.push(format!("IMU {t}: {rest}")),
            _ => warnings.push(w),
        }
    }
    let track = outcome.track;
    let (t0, _) = track
        .span_ns()
        .ok_or_else(|| Error::input(log, "fusion produced no poses"))?;
    let offset_ns = (m.offset_s * 1e9).round() as i64;
    let rows: Vec<TrajectorySample> = if camera_stamps.is_empty() {
        track.poses.iter().map(|p| sample(p, t0)).collect()
    } else {
        camera_stamps
            .iter()
            .filter_map(|&s| track.at(s + offset_ns))
            .map(|p| sample(&p, t0))
            .collect()
    };
    let trajectory_path = cfg.out_dir.join("trajectory.csv");
    std::fs::create_dir_all(&cfg.out_dir).map_err(|e| Error::io(&cfg.out_dir, e))?;
    write_trajectory_csv(&trajectory_path, &rows, cfg.fusion.method.as_str())?;
    let errors = if truth.is_empty() {
        None
    } else {
        Some(compare(&track, truth)?)
    };
    Ok(FuseRunOutput {
        method: cfg.fusion.method,
        bias_states: cfg.fusion.bias_states,
        streams,
        dvl_health: outcome.dvl_health,
        visual_used: outcome.visual_used,
        visual_rejected: outcome.visual_rejected,
        errors,
        gyro_bias_rad_s: outcome.gyro_bias.into(),
        accel_bias_m_s2: outcome.accel_bias.into(),
        stats: outcome.stats,
        warnings,
        trajectory_path,
        trajectory_rows: rows.len(),
        track,
    })
}

/// The navigation streams of a log, decoded and put in stamp order.
#[derive(Debug, Clone)]
pub struct NavStreams {
    pub imu: Vec<ImuSample>,
    pub dvl: Vec<DvlSample>,
    /// `/ground_truth/pose` when the log has it (simulated logs).
    pub truth: Vec<Pose>,
    /// Header stamps of the camera topic (camera clock).
    pub camera_stamps: Vec<i64>,
    pub imu_report: Option<StreamReport>,
    pub dvl_report: Option<StreamReport>,
    pub warnings: Vec<String>,
}

/// Reads the IMU, DVL, ground truth and camera stamps (`camera_topic`, or the only image topic
/// when None) in one pass. Errors when the log has neither an IMU nor a DVL.
pub fn read_nav_streams(
    reader: &LogReader,
    topic_imu: Option<&str>,
    topic_dvl: Option<&str>,
    camera_topic: Option<&str>,
) -> Result<NavStreams> {
    let mut warnings = Vec::new();
    let imu_topic = reader
        .find_topic(MessageKind::Imu, topic_imu)?
        .map(|t| t.topic.clone());
    let dvl_topic = reader
        .find_topic_of(
            &[MessageKind::Dvl, MessageKind::TwistWithCovarianceStamped],
            topic_dvl,
            "--topic-dvl",
        )?
        .map(|t| t.topic.clone());
    if imu_topic.is_none() && dvl_topic.is_none() {
        return Err(Error::input(
            reader.path(),
            format!(
                "no IMU (sensor_msgs/msg/Imu) and no DVL (marine_acoustic_msgs/msg/Dvl or \
                 geometry_msgs/msg/TwistWithCovarianceStamped) topic; {}",
                reader.topic_list()
            ),
        ));
    }
    let truth_topic = reader
        .topics()
        .iter()
        .find(|t| t.topic == GROUND_TRUTH_TOPIC && t.kind == Some(MessageKind::PoseStamped))
        .map(|t| t.topic.clone());
    // The camera's stamps only choose the trajectory.csv rows; an ambiguous camera stream just
    // means every fused pose is written.
    let camera_topic = match camera_topic {
        Some(t) => Some(t.to_string()),
        None => reader
            .find_topic_of(
                &[MessageKind::Image, MessageKind::CompressedImage],
                None,
                "--topic-camera",
            )
            .ok()
            .flatten()
            .map(|t| t.topic.clone()),
    };
    let mut topics: Vec<&str> = Vec::new();
    topics.extend(imu_topic.as_deref());
    topics.extend(dvl_topic.as_deref());
    topics.extend(truth_topic.as_deref());
    topics.extend(camera_topic.as_deref());
    let (mut imu_msgs, mut dvl_msgs, mut truth_msgs) = (Vec::new(), Vec::new(), Vec::new());
    let mut camera_stamps = Vec::new();
    for item in reader.messages(&topics) {
        let item = match item {
            Ok(item) => item,
            Err(e) => {
                warnings.push(format!("{e}; fused what was read before it"));
                break;
            }
        };
        let topic = Some(item.topic.as_str());
        if topic == camera_topic.as_deref() {
            camera_stamps.push(item.stamp_ns);
        } else if topic == imu_topic.as_deref() {
            imu_msgs.push(item.msg);
        } else if topic == dvl_topic.as_deref() {
            dvl_msgs.push(item.msg);
        } else if topic == truth_topic.as_deref() {
            truth_msgs.push(item.msg);
        }
    }
    let (imu, imu_report) = imu_from_messages(&imu_msgs, imu_topic.as_deref().unwrap_or("(none)"));
    let (dvl, dvl_report) = dvl_from_messages(&dvl_msgs, dvl_topic.as_deref().unwrap_or("(none)"));
    for r in [&imu_report, &dvl_report] {
        if r.topic == "(none)" {
            continue;
        }
        if r.out_of_order > 0 {
            warnings.push(format!(
                "{}: {} messages arrived with stamps earlier than the one before; sorted",
                r.topic, r.out_of_order
            ));
        }
        if r.duplicates > 0 {
            warnings.push(format!(
                "{}: {} messages repeated a stamp and were dropped",
                r.topic, r.duplicates
            ));
        }
    }
    if imu_report.invalid > 0 {
        warnings.push(format!(
            "{}: {} samples with NaN or infinite values were skipped",
            imu_report.topic, imu_report.invalid
        ));
    }
    Ok(NavStreams {
        imu,
        dvl,
        truth: poses_from_messages(&truth_msgs),
        camera_stamps,
        imu_report: imu_topic.is_some().then_some(imu_report),
        dvl_report: dvl_topic.is_some().then_some(dvl_report),
        warnings,
    })
}

fn sample(p: &crate::nav::Pose, t0: i64) -> TrajectorySample {
    let q = p.orientation.coords;
    TrajectorySample {
        t_s: (p.stamp_ns - t0) as f64 * 1e-9,
        position: p.position.into(),
        orientation: [q.x, q.y, q.z, q.w],
        velocity: p.velocity.into(),
    }
}
