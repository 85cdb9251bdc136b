//! The stage sequence of `reconstruct`: log → frames → stripe → triangulation → world frame via
//! motion → pipe model → output files. Each stage is called through its module's public API.
use crate::assess::frame::wrap180;
use crate::assess::{
    assess_states, find_defects, fit_centreline, fit_pipe_profiles, measure_block,
    refit_axis_about_round_sections, section_ovality, significant_curves, unroll, BlockConfig,
    CentrelineConfig, CentrelineModel, Defect, DefectConfig, OvalSurfaceFrame, Ovality,
    OvalityConfig, PipeFitConfig, PipeFrame, PipeModel, Segment, StateAssessment, StateConfig,
    StraightFrame, UnrollConfig, UnrolledSurface,
};
use crate::calib::CalibrationFile;
use crate::camera::CameraModel;
use crate::error::{Error, Result};
use crate::fuse_run::Mounting;
use crate::log::{decode_gray, LogReader, Message};
use crate::nav::fusion::FusionConfig;
use crate::nav::motion::DeviationConfig;
use crate::nav::visual::VisualConfig;
use crate::register::{remove_small_components, OutlierConfig};
use crate::report::{self, CloudPoint, TrajectorySample};
use crate::scan::{
    extract_stripe, triangulate, CameraPoint, RejectCounts, ServoConfig, ServoTrack, StripeConfig,
};
use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Imaging mode (paper section 6; `docs/MODES.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Chosen from whether the servo and the platform move.
    Auto,
    /// A fixed sheet (at the servo's reading when the laser has an axis) and a moving platform.
    Translation,
    /// A stationary platform and the sheet swept by the servo: one pose for every frame.
    Rotation,
    /// Both (eq. 15): the sheet per frame and the platform's pose per frame, from a known
    /// uniform speed (μ = 0) or the fusion (μ = 1).
    TranslationRotation,
}

impl Mode {
    /// The `--mode` value and report.json `mode`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Auto => "auto",
            Mode::Translation => "translation",
            Mode::Rotation => "rotation",
            Mode::TranslationRotation => "translation-rotation",
        }
    }
}

/// What the cloud is measured as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Target {
    /// The pipe when a cylinder fits the cloud closely (`auto_pipe_rmse_of_radius`), else the
    /// block when the cloud is one (floor and three flat tier tops), else the pipe.
    Auto,
    Pipe,
    Block,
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
    /// Pose fusion (method, bias states, noise model) when no --speed is given. Default: the
    /// AEKF with bias states (`FusionConfig::default()`).
    pub fusion: FusionConfig,
    /// Measure the camera's motion from the images and fuse it (default true): the DVL alone
    /// cannot hold millimetres over a slow scan. With a known speed, the images measure the
    /// platform's sway about the uniform line instead.
    pub image_aid: bool,
    pub visual: VisualConfig,
    /// When the images' measure of the sway about a known speed's line is used.
    pub deviation: DeviationConfig,
    pub topic_camera: Option<String>,
    pub topic_imu: Option<String>,
    pub topic_dvl: Option<String>,
    /// The servo's JointState topic; None: the log's one JointState topic, if any.
    pub topic_servo: Option<String>,
    /// How the servo reading at a frame stamp is estimated (`ServoConfig::default()`).
    pub servo: ServoConfig,
    /// Frames whose servo reading lies further than this outside the calibration's
    /// `calibrated_range_rad` are dropped (the axis model extrapolated further is unverified).
    /// Default 1° (0.01745 rad): the sweep may overrun the outermost calibration angles a
    /// little, and a degree of extrapolation moves the sheet by far less than its own error.
    pub servo_range_margin_rad: f64,
    /// `--mode auto`: the servo counts as moving when its readings span more than this. Default
    /// 1° (0.01745 rad): a servo at rest spans its noise and one or two encoder steps
    /// (≈ 0.3° over a long log), a sweep tens of degrees.
    pub servo_moving_rad: f64,
    /// `--mode auto`: the platform counts as moving when the image-free fusion moves it
    /// further than this over the log. Default 20 mm: a stationary platform's IMU/DVL drift
    /// stays at a few mm over minutes, a scan moves it hundreds.
    pub platform_moving_m: f64,
    /// Pipe or block measurement (default Auto).
    pub target: Target,
    /// `--target auto` takes the pipe without trying the block when the cylinder's inlier RMS
    /// residual is at most this share of its radius. Default 0.1: a pipe's residual is the
    /// scanner's noise (0.07–0.1 mm on 25–55 mm radii in the simulated scans) and a bent
    /// pipe's straight fit stays within 0.05 R (curved-a: 2.7 mm on 66 mm), while a stepped
    /// block "fits" a cylinder only with residuals near a third of its radius (8.6–9.6 mm on
    /// 25–26 mm). Sand terraces beside a pipe look like a block's tiers to the block test, so
    /// the pipe has to be asked first.
    pub auto_pipe_rmse_of_radius: f64,
    pub block: BlockConfig,
    pub stripe: StripeConfig,
    pub pipe: PipeFitConfig,
    /// Seabed relation per segment (`assess::state`).
    pub states: StateConfig,
    /// A bent pipe's centreline (`assess::centreline`); its per-profile pipe ends are switched
    /// on when the sheet sweeps (the profiles are then unevenly spaced).
    pub centreline: CentrelineConfig,
    /// The pipe surface unrolled onto (axial, clock) (`assess::unroll`).
    pub unroll: UnrollConfig,
    /// Defect segmentation and measurement (`assess::defect`).
    pub defects: DefectConfig,
    /// Each section's out-of-roundness from the unrolled surface (`assess::ovality`).
    pub ovality: OvalityConfig,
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
            fusion: FusionConfig::default(),
            image_aid: true,
            visual: VisualConfig::default(),
            deviation: DeviationConfig::default(),
            topic_camera: None,
            topic_imu: None,
            topic_dvl: None,
            topic_servo: None,
            servo: ServoConfig::default(),
            servo_range_margin_rad: 1f64.to_radians(),
            servo_moving_rad: 1f64.to_radians(),
            platform_moving_m: 0.02,
            target: Target::Auto,
            auto_pipe_rmse_of_radius: 0.1,
            block: BlockConfig::default(),
            stripe: StripeConfig::default(),
            pipe: PipeFitConfig::default(),
            states: StateConfig::default(),
            centreline: CentrelineConfig::default(),
            unroll: UnrollConfig::default(),
            defects: DefectConfig::default(),
            ovality: OvalityConfig::default(),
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
    pub html_path: PathBuf,
}

/// One frame after the scan stage: stripe points in the camera frame, not yet placed in the
/// world (the motion stage may need every frame before any pose is known).
struct FrameScan {
    index: u32,
    stamp_ns: i64,
    points: Vec<CameraPoint>,
    rejects: RejectCounts,
    /// Why the frame has no sheet to triangulate with, when it has none.
    no_sheet: Option<NoSheet>,
}

mod image_aid;
mod motion;
mod sheet;
use image_aid::{AidFrame, ImageAid};
pub use motion::ImageAidResult;
use motion::{build_motion, plan_motion, FrameMotion, MotionPlan};
pub use sheet::ModeChoice;
use sheet::{choose_mode, sheet_source, ModeEvidence, NoSheet, SheetSource};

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
    if cfg.mode == Mode::Rotation && cfg.speed_m_s.is_some() {
        return Err(Error::Usage(
            "--speed contradicts --mode rotation, whose platform is stationary".into(),
        ));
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

    let mounting = Mounting {
        t_imu_camera: t_base_camera,
        t_imu_dvl: match &calib.extrinsics {
            Some(x) => {
                t_base_camera
                    * x.camera_dvl()
                        .ok_or_else(|| validated_but_not_rigid("T_camera_dvl"))?
            }
            None => Isometry3::identity(),
        },
        offset_s: calib
            .extrinsics
            .as_ref()
            .map_or(0.0, |x| x.time_offset_camera_imu_s),
    };
    progress(Progress::Stage("motion"));
    let t_plan = Instant::now();
    let servo = ServoTrack::read(&reader, cfg.topic_servo.as_deref(), &cfg.servo)?;
    // A stationary platform needs no navigation: without it, rotation mode keeps the base level.
    let motion_plan = if cfg.mode == Mode::Rotation && !motion::has_navigation(&reader, cfg)? {
        warnings.push(
            "rotation mode without IMU or DVL: the platform is taken as level at the world origin"
                .into(),
        );
        None
    } else {
        Some(plan_motion(&reader, cfg, mounting, &mut warnings)?)
    };
    let choice = choose_mode(
        cfg.mode,
        ModeEvidence {
            servo_span_rad: servo.as_ref().map(ServoTrack::span_rad),
            displacement_m: motion_plan.as_ref().and_then(MotionPlan::displacement_m),
            speed_given: cfg.speed_m_s.is_some(),
        },
        cfg.servo_moving_rad,
        cfg.platform_moving_m,
        log_path,
    )?;
    let offset_ns = (mounting.offset_s * 1e9).round() as i64;
    let sheet = sheet_source(
        choice.mode,
        &laser,
        servo.as_ref(),
        offset_ns,
        cfg.servo_range_margin_rad,
        &calib_path,
        log_path,
    )?;
    if let (Some(track), false) = (&servo, sheet.is_servo()) {
        if track.span_rad() > cfg.servo_moving_rad {
            return Err(Error::input(
                &calib_path,
                format!(
                    "field `laser.axis`: missing, but the servo on {} turns the sheet through                      {:.1}°: a fixed light plane cannot triangulate this log",
                    track.report.topic,
                    track.span_rad().to_degrees()
                ),
            ));
        }
    }
    let plan_s = t_plan.elapsed().as_secs_f64();
    // The image aid measures the platform's motion; a stationary platform has none to measure.
    let uniform_prior = match &motion_plan {
        Some(MotionPlan::Uniform { speed_m_s }) => Some(motion::uniform_prior(*speed_m_s)),
        _ => None,
    };
    let mut image_aid = match (&motion_plan, cfg.image_aid, choice.mode) {
        (_, _, Mode::Rotation) => None,
        (Some(MotionPlan::Fused(plan)), true, _) => Some(ImageAid::new(
            &cfg.visual,
            &camera,
            &plan.coarse.track,
            t_base_camera,
            mounting.offset_s,
        )),
        (Some(MotionPlan::Uniform { .. }), true, _) => uniform_prior.as_ref().map(|prior| {
            ImageAid::new(
                &cfg.visual,
                &camera,
                prior,
                t_base_camera,
                mounting.offset_s,
            )
        }),
        _ => None,
    };

    progress(Progress::Stage("frames"));
    let t_frames = Instant::now();
    let ScanOutcome {
        scans,
        frames_seen,
        frames_used,
        rejects,
        sheet_drops,
    } = scan_stage(
        &reader,
        &camera_topic,
        &camera,
        &sheet,
        cfg,
        image_aid.as_mut(),
        &mut warnings,
        progress,
    )?;
    let frames_s = t_frames.elapsed().as_secs_f64();
    let aid = match image_aid {
        Some(a) => ImageAidResult {
            enabled: true,
            measurements: a.measurements,
            failures: a.failures,
        },
        None => ImageAidResult::default(),
    };
    let stamps: Vec<i64> = scans.iter().map(|s| s.stamp_ns).collect();

    progress(Progress::Stage("motion"));
    let t_motion = Instant::now();
    let motion = match motion_plan {
        Some(plan) => build_motion(
            plan,
            cfg,
            aid,
            &stamps,
            &t_base_camera.rotation,
            &mut warnings,
        )?,
        None => FrameMotion::Stationary {
            pose: Isometry3::identity(),
            source: "stationary",
            navigation: None,
        },
    };
    let motion = match choice.mode {
        Mode::Rotation => motion.frozen_at(stamps[0]),
        _ => motion,
    };
    let motion_s = plan_s + t_motion.elapsed().as_secs_f64();

    // Every frame into the world frame with the pose at its stamp. Where the camera stood is
    // kept per frame: the defect stage follows lines of sight to tell what hid a gap.
    let mut cloud: Vec<CloudPoint> = Vec::new();
    let mut camera_centres: HashMap<u32, Point3<f64>> = HashMap::with_capacity(scans.len());
    for scan in &scans {
        let t_world_camera = motion.pose_at(scan.stamp_ns) * t_base_camera;
        camera_centres.insert(scan.index, Point3::from(t_world_camera.translation.vector));
        cloud.extend(scan.points.iter().map(|cp| {
            let w = t_world_camera * cp.p;
            CloudPoint {
                p: [w.x as f32, w.y as f32, w.z as f32],
                intensity: cp.intensity,
                frame: scan.index,
            }
        }));
    }
    drop(scans);

    progress(Progress::Stage("outliers"));
    let travelled = match (stamps.first(), stamps.last()) {
        (Some(&a), Some(&b)) => {
            (motion.pose_at(b).translation.vector - motion.pose_at(a).translation.vector).norm()
        }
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
    let seen_from: Vec<Point3<f64>> = cloud
        .iter()
        .map(|c| camera_centres.get(&c.frame).copied())
        .collect::<Option<_>>()
        .ok_or_else(|| Error::Internal("a cloud point's frame has no camera pose".into()))?;

    progress(Progress::Stage("pipe model"));
    let t_fit = Instant::now();
    let world: Vec<Point3<f64>> = cloud
        .iter()
        .map(|c| Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64))
        .collect();
    let frames: Vec<u32> = cloud.iter().map(|c| c.frame).collect();
    let pipe_cfg = PipeFitConfig {
        steady_pass: cfg.speed_m_s.is_some(),
        ..cfg.pipe.clone()
    };
    let pipe_fit = match cfg.target {
        Target::Block => None,
        Target::Auto | Target::Pipe => Some(fit_pipe_profiles(&world, &frames, &pipe_cfg)),
    };
    let pipe_fits_closely = matches!(&pipe_fit, Some(Ok(m))
        if m.rmse_mm <= cfg.auto_pipe_rmse_of_radius * 0.5 * m.diameter_mm);
    let block = match cfg.target {
        Target::Pipe => None,
        Target::Auto if pipe_fits_closely => None,
        Target::Auto | Target::Block => match measure_block(&world, &frames, &cfg.block) {
            Ok(b) => {
                warnings.extend(b.warnings.iter().cloned());
                Some(b)
            }
            Err(e) if cfg.target == Target::Block => {
                warnings.push(format!("block not measured: {e}"));
                None
            }
            Err(_) => None,
        },
    };
    // No fit under `--target block`; a block measured under auto leaves the fit unused.
    let pipe: Option<PipeModel> = match (&block, pipe_fit) {
        (Some(_), _) | (_, None) => None,
        (None, Some(Ok(m))) => {
            warnings.extend(m.warnings.iter().cloned());
            Some(m)
        }
        (None, Some(Err(e))) => {
            warnings.push(format!("pipe model not fitted: {e}"));
            None
        }
    };
    let centreline: Option<CentrelineModel> = pipe.as_ref().and_then(|m| {
        let ccfg = CentrelineConfig {
            // Per-profile ends only where the sheet sweeps (uneven profile spacing); in
            // translation a servo-following sheet is still fixed to within its jitter, and
            // per-profile ends on a bent pipe are biased (curved-a with the simulator's
            // true laser, which has an axis: −0.21 % against −0.05 % by the point count).
            profile_ends: cfg.centreline.profile_ends || choice.mode != Mode::Translation,
            ..cfg.centreline.clone()
        };
        match fit_centreline(&world, Some(&frames), m, &ccfg) {
            Ok(c) => {
                if let Some(c) = &c {
                    warnings.retain(|w| w != crate::assess::CYLINDER_NOT_CONVERGED);
                    warnings.push(format!(
                        "the pipe bends (up to {:.1} mm off its chord, tightest bend radius \
                         {:.2} m): measured along a fitted centreline, the straight cylinder \
                         only seeding it",
                        c.max_deviation_from_chord_mm, c.min_bend_radius_m
                    ));
                    warnings.extend(c.warnings.iter().cloned());
                }
                c
            }
            Err(e) => {
                warnings.push(format!(
                    "centreline not fitted (the pipe is taken as straight): {e}"
                ));
                None
            }
        }
    });
    // A straight pipe's axis is one line: out-of-round sections would pull it off the round
    // ones, so it is refitted to those.
    let pipe = match (&centreline, pipe) {
        (None, Some(m)) => match refit_axis_about_round_sections(
            &world,
            Some(&frames),
            &m,
            &pipe_cfg,
            &cfg.unroll,
            &cfg.ovality,
        ) {
            Ok(Some((refit, _))) => {
                warnings.extend(
                    refit
                        .warnings
                        .iter()
                        .filter(|w| !m.warnings.contains(w))
                        .cloned(),
                );
                Some(refit)
            }
            Ok(None) => Some(m),
            Err(e) => {
                warnings.push(format!(
                    "pipe axis not refitted about the round sections: {e}"
                ));
                Some(m)
            }
        },
        (_, pipe) => pipe,
    };
    let straight_frame = pipe.as_ref().map(StraightFrame::new);
    // One frame for every surface stage: the centreline when the pipe bends, else the axis.
    let frame: Option<&dyn PipeFrame> = match (&centreline, &straight_frame) {
        (Some(c), _) => Some(c),
        (None, Some(f)) => Some(f),
        _ => None,
    };
    let segments = centreline
        .as_ref()
        .map(|c| c.segments.as_slice())
        .or(pipe.as_ref().map(|m| m.segments.as_slice()));
    let states: Option<StateAssessment> = pipe.as_ref().zip(frame).and_then(|(m, frame)| {
        match assess_states(
            &world,
            frame,
            segments.unwrap_or_default(),
            m.diameter_mm,
            &cfg.states,
        ) {
            Ok(a) => {
                warnings.extend(a.warnings.iter().cloned());
                Some(a)
            }
            Err(e) => {
                warnings.push(format!("seabed states not assessed: {e}"));
                None
            }
        }
    });
    let seen = SeenPoints {
        world: &world,
        sight: &seen_from,
        cloud: &cloud,
    };
    let surface = frame.map(|frame| {
        assess_surface(
            &seen,
            frame,
            segments.unwrap_or_default(),
            states.as_ref(),
            cfg,
            &mut warnings,
        )
    });
    let fit_s = t_fit.elapsed().as_secs_f64();

    progress(Progress::Stage("writing outputs"));
    let t_write = Instant::now();
    let t0 = stamps[0];
    let trajectory: Vec<TrajectorySample> = stamps
        .iter()
        .map(|&s| {
            let pose = motion.pose_at(s);
            let q = pose.rotation;
            TrajectorySample {
                t_s: (s - t0) as f64 * 1e-9,
                position: pose.translation.vector.into(),
                orientation: [q.i, q.j, q.k, q.w],
                velocity: motion.velocity_at(s).into(),
            }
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
            "uwsld {} {}-mode reconstruction",
            env!("CARGO_PKG_VERSION"),
            choice.mode.name()
        )],
    )?;
    report::write_trajectory_csv(&trajectory_path, &trajectory, motion.source())?;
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
        mode: choice.mode.name().to_string(),
        mode_selection: report::ModeSelection {
            requested: cfg.mode.name().to_string(),
            reason: choice.reason.clone(),
        },
        servo: servo.as_ref().map(|t| report::ServoSummary {
            topic: t.report.topic.clone(),
            readings: t.report.messages,
            invalid: t.report.invalid,
            duplicates: t.report.duplicates,
            out_of_order: t.report.out_of_order,
            min_reading_deg: t.report.min_rad.to_degrees(),
            max_reading_deg: t.report.max_rad.to_degrees(),
            sheet_follows_servo: sheet.is_servo(),
            frames_without_reading: sheet_drops.no_reading,
            frames_out_of_range: sheet_drops.out_of_range,
        }),
        motion: report::MotionSummary {
            source: motion.source().to_string(),
            speed_m_s: cfg.speed_m_s,
            distance_m: trajectory
                .last()
                .map(|s| nalgebra::Vector3::from(s.position).norm())
                .unwrap_or(0.0),
            navigation: motion.navigation(),
            sway: motion.deviation().map(|d| report::SwaySummary {
                frames_placed: d.frames(),
                rms_mm: d.rms_m() * 1e3,
            }),
        },
        pipe: pipe.as_ref().map(|m| {
            let mut r = report::PipeReport::from_model(m);
            if let Some(c) = &centreline {
                r.set_centreline(c);
            }
            if let Some(a) = &states {
                r.set_states(a);
            }
            if let Some(f) = &surface {
                r.set_ovality(&f.ovality);
            }
            r
        }),
        dimensions: block
            .as_ref()
            .map(|b| b.dimensions.clone())
            .unwrap_or_default(),
        block: block.as_ref().map(report::BlockReport::from_measurement),
        defects: surface
            .as_ref()
            .map(|f| {
                f.defects
                    .iter()
                    .filter_map(|d| serde_json::to_value(d).ok())
                    .collect()
            })
            .unwrap_or_default(),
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
    let html_path = cfg.out_dir.join("report.html");
    let profile = pipe
        .as_ref()
        .map(|m| pipe_profile(m, segments.unwrap_or_default(), states.as_ref()));
    let mut html = report::HtmlInput::new(&report, &trajectory);
    html.profile = match &profile {
        Some(p) => report::Supplied::Data(p),
        None => report::Supplied::missing("no pipe was fitted to this cloud"),
    };
    let height_map = surface
        .as_ref()
        .and_then(|f| f.unrolled.as_ref())
        .map(height_map);
    let outlines: Vec<report::DefectOutline> = surface
        .as_ref()
        .map(|f| f.defects.iter().map(defect_outline).collect())
        .unwrap_or_default();
    html.height_map = match (&height_map, &surface) {
        (Some(h), _) => report::Supplied::Data(h),
        (None, Some(f)) => report::Supplied::missing(f.why_no_surface.clone()),
        (None, None) => report::Supplied::missing("no pipe was fitted to this cloud"),
    };
    html.defect_outlines = &outlines;
    report::write_html(&html_path, &html)?;
    Ok(ReconstructOutcome {
        report,
        cloud_path,
        report_path,
        trajectory_path,
        html_path,
    })
}

/// What the pipe's surface showed: the unrolled map and the defects measured on it.
struct SurfaceFindings {
    unrolled: Option<UnrolledSurface>,
    defects: Vec<Defect>,
    /// Each segment's ovality (empty without a surface).
    ovality: Vec<Option<Ovality>>,
    /// Why there is no unrolled surface (for the page), when there is none.
    why_no_surface: String,
}

/// The cloud's points (world frame, m), each with where it was seen from (the camera's
/// centre); `cloud` holds them as measured, with how brightly each one's stripe was lit (DN).
struct SeenPoints<'a> {
    world: &'a [Point3<f64>],
    sight: &'a [Point3<f64>],
    cloud: &'a [CloudPoint],
}

/// Unrolls the pipe's surface and finds its defects. Sand that meets a partly buried pipe
/// would read as growth along the contact line, so points below the seabed level beside the
/// pipe (plus the state stage's sand clearance) are left out first. Failures become warnings:
/// the cloud and the pipe model stand without them.
fn assess_surface(
    seen: &SeenPoints,
    frame: &dyn PipeFrame,
    segments: &[Segment],
    states: Option<&StateAssessment>,
    cfg: &ReconstructConfig,
    warnings: &mut Vec<String>,
) -> SurfaceFindings {
    let SeenPoints {
        world,
        sight,
        cloud,
    } = *seen;
    let above_sand_index: Vec<usize> = match states {
        Some(a) if a.profile.iter().any(|b| b.level_mm.is_finite()) => {
            let bin = cfg.states.bin_mm;
            (0..world.len())
                .filter(|&i| {
                    let p = &world[i];
                    let Some((s, clock, r)) = frame.to_pipe(p) else {
                        return false;
                    };
                    let level = r * clock.to_radians().cos();
                    let k = (s / bin).floor();
                    let sand = (k >= 0.0)
                        .then(|| a.profile.get(k as usize))
                        .flatten()
                        .map_or(f64::NAN, |b| b.level_mm);
                    sand.is_nan() || level >= sand + cfg.states.sand_clearance_mm
                })
                .collect()
        }
        _ => (0..world.len()).collect(),
    };
    let above_sand: Vec<Point3<f64>> = above_sand_index.iter().map(|&i| world[i]).collect();
    let above_sand_sight: Vec<Point3<f64>> = above_sand_index.iter().map(|&i| sight[i]).collect();
    let above_sand_brightness: Vec<f32> = above_sand_index
        .iter()
        .map(|&i| cloud[i].intensity)
        .collect();
    let unrolled = match unroll(&above_sand, frame, &cfg.unroll) {
        Ok(u) => u,
        Err(e) => {
            warnings.push(format!("pipe surface not unrolled, no defect search: {e}"));
            return SurfaceFindings {
                unrolled: None,
                defects: Vec::new(),
                ovality: Vec::new(),
                why_no_surface: format!("the pipe surface could not be unrolled: {e}"),
            };
        }
    };
    // A first reading with the defects still in, to know which sections to search about
    // their own cross-sections; the reported one leaves the defects found out.
    let first_ovality = section_ovality(&above_sand, frame, &unrolled, segments, &[], &cfg.ovality)
        .unwrap_or_else(|e| {
            warnings.push(format!("ovality not measured: {e}"));
            Vec::new()
        });
    // Out-of-round sections are searched about their fitted cross-sections, so their flanks
    // do not pose as growths or dents.
    let curves = significant_curves(&first_ovality, &cfg.ovality);
    let base_frame = frame;
    let round_unrolled = unrolled;
    let oval_frame = (!curves.is_empty()).then(|| OvalSurfaceFrame::new(frame, curves));
    let oval_unrolled = oval_frame.as_ref().and_then(|f| {
        unroll(&above_sand, f, &cfg.unroll)
            .map_err(|e| {
                warnings.push(format!(
                    "out-of-round sections not unrolled about their cross-sections: {e}"
                ))
            })
            .ok()
    });
    let (frame, unrolled): (&dyn PipeFrame, &UnrolledSurface) = match (&oval_frame, &oval_unrolled)
    {
        (Some(f), Some(u)) => (f, u),
        _ => (base_frame, &round_unrolled),
    };
    let defects = match find_defects(
        &above_sand,
        Some(&above_sand_sight),
        Some(&above_sand_brightness),
        frame,
        unrolled,
        &cfg.defects,
    ) {
        Ok(f) => {
            warnings.extend(f.warnings);
            if let Some(why) = f.refused {
                warnings.push(format!("defects not measured: {why}"));
            }
            f.defects
        }
        Err(e) => {
            warnings.push(format!("defect search failed: {e}"));
            Vec::new()
        }
    };
    let ovality = if first_ovality.is_empty() || defects.is_empty() {
        first_ovality
    } else {
        section_ovality(
            &above_sand,
            base_frame,
            &round_unrolled,
            segments,
            &defects,
            &cfg.ovality,
        )
        .unwrap_or(first_ovality)
    };
    SurfaceFindings {
        unrolled: Some(oval_unrolled.unwrap_or(round_unrolled)),
        defects,
        ovality,
        why_no_surface: String::new(),
    }
}

/// The unrolled surface for report.html: rows reordered to signed clock angles (top in the
/// middle) and cut to the rows that hold data.
fn height_map(u: &UnrolledSurface) -> report::HeightMap {
    let cols = u.axial_mm.len();
    let mut rows: Vec<(f64, usize)> = u
        .clock_deg
        .iter()
        .enumerate()
        .filter(|(r, _)| {
            u.deviation_mm[r * cols..(r + 1) * cols]
                .iter()
                .any(|v| v.is_finite())
        })
        .map(|(r, &c)| (wrap180(c), r))
        .collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    report::HeightMap {
        axial_mm: u.axial_mm.clone(),
        clock_deg: rows.iter().map(|r| r.0).collect(),
        deviation_mm: rows
            .iter()
            .flat_map(|&(_, r)| u.deviation_mm[r * cols..(r + 1) * cols].iter())
            .map(|&v| v as f32)
            .collect(),
    }
}

fn defect_outline(d: &Defect) -> report::DefectOutline {
    let [c0, c1] = d.outline_clock_deg;
    let (mut a, b) = (wrap180(c0), wrap180(c1));
    if a > b {
        a -= 360.0;
    }
    report::DefectOutline {
        id: d.id.clone(),
        kind: serde_json::to_value(d.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        axial_mm: d.outline_axial_mm,
        clock_deg: [a, b],
    }
}

/// The pipe's side view for report.html: its top from the radius profile, its bottom from the
/// fitted diameter (a downward-looking scanner never sees the underside) and the seabed under
/// the axis, all as heights in the world frame. The seabed is the one read beside the pipe for
/// its states where there is one (it follows the sand along the pipe), else the smooth seabed
/// surface of the pipe fit.
fn pipe_profile(
    pipe: &PipeModel,
    segments: &[crate::assess::Segment],
    states: Option<&StateAssessment>,
) -> report::ProfileSeries {
    let radius_mm = 0.5 * pipe.diameter_mm;
    let axis_z_mm =
        |axial_mm: f64| (pipe.axis.point + pipe.axis.direction * (axial_mm * 1e-3)).z * 1e3;
    let mut out = report::ProfileSeries {
        axial_mm: Vec::new(),
        pipe_top_mm: Vec::new(),
        pipe_bottom_mm: Vec::new(),
        seabed_mm: Vec::new(),
        states: Vec::new(),
    };
    let beside = states.filter(|a| a.profile.iter().any(|b| b.level_mm.is_finite()));
    for bin in &pipe.profile.bins {
        let on_axis = pipe.axis.point + pipe.axis.direction * (bin.axial_mm * 1e-3);
        let axis_mm = on_axis.z * 1e3;
        out.axial_mm.push(bin.axial_mm);
        out.pipe_top_mm.push(axis_mm + bin.median_radius_mm);
        out.pipe_bottom_mm.push(axis_mm - radius_mm);
        let seabed = match beside {
            // The state profile's bins are coarser; the nearest holds this position.
            Some(a) => a
                .profile
                .iter()
                .min_by(|x, y| {
                    (x.axial_mm - bin.axial_mm)
                        .abs()
                        .total_cmp(&(y.axial_mm - bin.axial_mm).abs())
                })
                .map(|b| axis_z_mm(b.axial_mm) + b.level_mm)
                .unwrap_or(f64::NAN),
            None => pipe.seabed.height_at(on_axis.x, on_axis.y) * 1e3,
        };
        out.seabed_mm.push(seabed);
    }
    if let Some(a) = states {
        for (g, st) in segments.iter().zip(&a.segments) {
            if let Some(state) = st.state {
                out.states
                    .push((g.start_mm, g.end_mm, state.as_str().to_string()));
            }
        }
    }
    out
}

/// The image-aid measurements of a whole log: the scan stage without the cloud (`uwsld fuse`).
/// `prior` is the image-free fusion, `mounting` the sensors' placement.
pub fn measure_image_aid(
    reader: &LogReader,
    calib_path: &Path,
    calib: &CalibrationFile,
    prior: &crate::nav::sync::PoseTrack,
    mounting: Mounting,
    topic_camera: Option<&str>,
) -> Result<ImageAidResult> {
    let cfg = ReconstructConfig::default();
    let laser = calib.laser.clone().ok_or_else(|| {
        Error::input(
            calib_path,
            "field `laser`: missing; the image aid takes its scale from the light plane",
        )
    })?;
    let camera = CameraModel::from_calib(&calib.camera);
    let camera_topic = reader.camera_topic(topic_camera)?;
    // A rotating laser's sheet per frame; translation is the mode that needs no axis.
    let servo = match laser.axis {
        Some(_) => ServoTrack::read(reader, None, &cfg.servo)?,
        None => None,
    };
    let sheet = sheet_source(
        Mode::Translation,
        &laser,
        servo.as_ref(),
        (mounting.offset_s * 1e9).round() as i64,
        cfg.servo_range_margin_rad,
        calib_path,
        reader.path(),
    )?;
    let mut aid = ImageAid::new(
        &cfg.visual,
        &camera,
        prior,
        mounting.t_imu_camera,
        mounting.offset_s,
    );
    let mut warnings = Vec::new();
    scan_stage(
        reader,
        &camera_topic,
        &camera,
        &sheet,
        &cfg,
        Some(&mut aid),
        &mut warnings,
        &mut |_| {},
    )?;
    Ok(ImageAidResult {
        enabled: true,
        measurements: aid.measurements,
        failures: aid.failures,
    })
}

/// What the scan stage hands on: every frame's stripe in the camera frame.
struct ScanOutcome {
    scans: Vec<FrameScan>,
    frames_seen: usize,
    frames_used: usize,
    rejects: RejectCounts,
    sheet_drops: SheetDrops,
}

/// Frames left untriangulated because their sheet is unknown.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct SheetDrops {
    /// No servo reading around the frame's stamp.
    no_reading: usize,
    /// Reading outside the calibrated range (beyond the margin); and the extreme readings.
    out_of_range: usize,
    out_of_range_min_rad: f64,
    out_of_range_max_rad: f64,
}

/// Frames, in batches decoded and processed in parallel; points stay in the camera frame until
/// the motion stage (which may need image measurements from every frame) has run.
#[allow(clippy::too_many_arguments)]
fn scan_stage(
    reader: &LogReader,
    camera_topic: &str,
    camera: &CameraModel,
    sheet: &SheetSource,
    cfg: &ReconstructConfig,
    mut image_aid: Option<&mut ImageAid>,
    warnings: &mut Vec<String>,
    progress: &mut dyn FnMut(Progress),
) -> Result<ScanOutcome> {
    let total_frames = reader
        .topics()
        .iter()
        .find(|t| t.topic == camera_topic)
        .map(|t| t.message_count as usize)
        .unwrap_or(0);
    let mut scans: Vec<FrameScan> = Vec::new();
    let mut batch: Vec<(u32, Message)> = Vec::with_capacity(cfg.batch_frames);
    let mut frames_seen = 0usize;
    let mut decode_errors: Vec<String> = Vec::new();
    let keep_frames = image_aid.is_some();
    let process = |batch: &mut Vec<(u32, Message)>,
                   image_aid: &mut Option<&mut ImageAid>|
     -> Vec<Result<FrameScan>> {
        let scanned: Vec<Result<(FrameScan, Option<AidFrame>)>> = batch
            .par_drain(..)
            .map(|(index, msg)| scan_frame(index, &msg, camera, sheet, cfg, keep_frames))
            .collect();
        let mut aid_frames = Vec::new();
        let mut out = Vec::with_capacity(scanned.len());
        for r in scanned {
            match r {
                Ok((scan, frame)) => {
                    aid_frames.extend(frame);
                    out.push(Ok(scan));
                }
                Err(e) => out.push(Err(e)),
            }
        }
        if let Some(aid) = image_aid.as_mut() {
            aid.feed(&aid_frames);
        }
        out
    };
    // The reader yields an Err for each undecodable message and goes on, and ends the stream
    // after one Err where the file is truncated or corrupt; both are collected here.
    let mut stream_errors: Vec<Error> = Vec::new();
    for item in reader.messages(&[camera_topic]) {
        let item = match item {
            Ok(item) => item,
            Err(e) => {
                stream_errors.push(e);
                continue;
            }
        };
        batch.push((frames_seen as u32, item.msg));
        frames_seen += 1;
        if batch.len() >= cfg.batch_frames {
            collect_frames(
                process(&mut batch, &mut image_aid),
                &mut scans,
                &mut decode_errors,
            );
            progress(Progress::Frames {
                done: frames_seen,
                total: total_frames,
            });
        }
    }
    collect_frames(
        process(&mut batch, &mut image_aid),
        &mut scans,
        &mut decode_errors,
    );
    progress(Progress::Frames {
        done: frames_seen,
        total: total_frames.max(frames_seen),
    });
    scans.sort_by_key(|r| r.index);
    if let Some(last) = stream_errors.last() {
        if scans.iter().all(|r| r.points.is_empty()) {
            return Err(Error::input(
                reader.path(),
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
            reader.path(),
            format!("camera topic {} holds no messages", camera_topic),
        ));
    }
    if !decode_errors.is_empty() {
        // One bad frame is a warning; a stream where no frame decodes is an input error.
        if decode_errors.len() == frames_seen {
            return Err(Error::input(reader.path(), decode_errors[0].clone()));
        }
        warnings.push(format!(
            "{} camera frames could not be decoded and were skipped (first: {})",
            decode_errors.len(),
            decode_errors[0]
        ));
    }

    let mut rejects = RejectCounts::default();
    let mut frames_used = 0usize;
    let mut drops = SheetDrops {
        out_of_range_min_rad: f64::INFINITY,
        out_of_range_max_rad: f64::NEG_INFINITY,
        ..SheetDrops::default()
    };
    for r in &scans {
        rejects.add(&r.rejects);
        if !r.points.is_empty() {
            frames_used += 1;
        }
        match r.no_sheet {
            Some(NoSheet::NoReading) => drops.no_reading += 1,
            Some(NoSheet::OutOfRange(a)) => {
                drops.out_of_range += 1;
                drops.out_of_range_min_rad = drops.out_of_range_min_rad.min(a);
                drops.out_of_range_max_rad = drops.out_of_range_max_rad.max(a);
            }
            None => {}
        }
    }
    if drops.no_reading > 0 {
        warnings.push(format!(
            "{} frames have no servo reading around their stamp (before or after the servo \
             stream, or in a gap of it) and were dropped",
            drops.no_reading
        ));
    }
    if drops.out_of_range > 0 {
        warnings.push(format!(
            "{} frames were taken at servo readings outside the calibrated range (readings \
             {:.2}° to {:.2}°; margin {:.2}°) and were dropped",
            drops.out_of_range,
            drops.out_of_range_min_rad.to_degrees(),
            drops.out_of_range_max_rad.to_degrees(),
            cfg.servo_range_margin_rad.to_degrees()
        ));
    }
    if frames_used == 0 && drops.no_reading + drops.out_of_range == frames_seen {
        return Err(Error::input(
            reader.path(),
            format!(
                "no frame could be triangulated: {} without a servo reading, {} outside the \
                 calibrated servo range",
                drops.no_reading, drops.out_of_range
            ),
        ));
    }
    if frames_used == 0 {
        return Err(Error::input(
            reader.path(),
            format!(
                "no laser stripe found in any of {frames_seen} frames on {} (columns rejected: \
                 {} without stripe, {} saturated, {} reflections)",
                camera_topic, rejects.no_stripe, rejects.saturated, rejects.reflection
            ),
        ));
    }
    Ok(ScanOutcome {
        scans,
        frames_seen,
        frames_used,
        rejects,
        sheet_drops: drops,
    })
}

fn collect_frames(
    batch: Vec<Result<FrameScan>>,
    results: &mut Vec<FrameScan>,
    errors: &mut Vec<String>,
) {
    for r in batch {
        match r {
            Ok(f) => results.push(f),
            Err(e) => errors.push(e.to_string()),
        }
    }
}

fn scan_frame(
    index: u32,
    msg: &Message,
    camera: &CameraModel,
    sheet: &SheetSource,
    cfg: &ReconstructConfig,
    keep_frame: bool,
) -> Result<(FrameScan, Option<AidFrame>)> {
    let frame = decode_gray(msg)?;
    if frame.width != camera.width || frame.height != camera.height {
        return Err(Error::Usage(format!(
            "camera frame {index} is {}x{} but the calibration is for {}x{}",
            frame.width, frame.height, camera.width, camera.height
        )));
    }
    let plane = match sheet.plane_at(frame.stamp_ns) {
        Ok(p) => p,
        Err(why) => {
            let scan = FrameScan {
                index,
                stamp_ns: frame.stamp_ns,
                points: Vec::new(),
                rejects: RejectCounts::default(),
                no_sheet: Some(why),
            };
            return Ok((scan, None));
        }
    };
    let (stripe, rejects) = extract_stripe(&frame, &cfg.stripe);
    let scan = FrameScan {
        index,
        stamp_ns: frame.stamp_ns,
        points: triangulate(camera, &plane, &stripe, cfg.max_range_m),
        rejects,
        no_sheet: None,
    };
    Ok((
        scan,
        keep_frame.then_some(AidFrame {
            frame,
            stripe,
            plane,
        }),
    ))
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
