//! The motion stage of `reconstruct`: a known uniform speed, or pose fusion (IMU, DVL and, when
//! enabled, image-aided displacements) anchored so the world origin is the base at the first
//! camera frame, level, with x along the heading there.
use super::ReconstructConfig;
use crate::error::{Error, Result};
use crate::fuse_run::{read_nav_streams, Mounting, NavStreams};
use crate::log::{LogReader, MessageKind};
use crate::nav::fusion::{fuse, FusionInputs, FusionOutcome};
use crate::nav::motion::UniformDeviation;
use crate::nav::sync::{PoseTrack, StreamReport};
use crate::nav::{Pose, UniformMotion, VisualDisplacement};
use crate::report::{DvlHealthReport, HealthRun, ImageAidReport, NavigationReport, StreamHealth};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// What the motion stage knows before the frames are scanned.
pub(crate) enum MotionPlan {
    Uniform { speed_m_s: f64 },
    Fused(Box<FusedPlan>),
}

pub(crate) struct FusedPlan {
    pub streams: NavStreams,
    pub mounting: Mounting,
    /// IMU + DVL without images: the image aid's prior, and the answer without images.
    pub coarse: FusionOutcome,
}

/// Whether the log has an IMU or a DVL stream (the explicit topics checked).
pub(crate) fn has_navigation(reader: &LogReader, cfg: &ReconstructConfig) -> Result<bool> {
    let has_imu = reader
        .find_topic(MessageKind::Imu, cfg.topic_imu.as_deref())?
        .is_some();
    let has_dvl = reader
        .find_topic_of(
            &[MessageKind::Dvl, MessageKind::TwistWithCovarianceStamped],
            cfg.topic_dvl.as_deref(),
            "--topic-dvl",
        )?
        .is_some();
    Ok(has_imu || has_dvl)
}

/// Reads the navigation streams and runs the image-free fusion, before any frame is processed,
/// so a log that cannot be placed in the world fails in a second, not after the whole scan.
pub(crate) fn plan_motion(
    reader: &LogReader,
    cfg: &ReconstructConfig,
    mounting: Mounting,
    warnings: &mut Vec<String>,
) -> Result<MotionPlan> {
    if let Some(speed_m_s) = cfg.speed_m_s {
        if let Ok(Some(imu)) = reader.find_topic(MessageKind::Imu, cfg.topic_imu.as_deref()) {
            warnings.push(format!(
                "--speed given: IMU topic {} not used; the attitude is taken as constant \
                 (the paper's uniform translation mode), with the sway the images measure \
                 (--image-aid) added to the positions",
                imu.topic
            ));
        }
        return Ok(MotionPlan::Uniform { speed_m_s });
    }
    if !has_navigation(reader, cfg)? {
        return Err(Error::input(
            reader.path(),
            format!(
                "no IMU topic ({}) and no DVL topic ({} or {}) and no --speed given: the motion \
                 along the pipe is unknown; {}",
                MessageKind::Imu.ros_type(),
                MessageKind::Dvl.ros_type(),
                MessageKind::TwistWithCovarianceStamped.ros_type(),
                reader.topic_list()
            ),
        ));
    }
    let streams = read_nav_streams(
        reader,
        cfg.topic_imu.as_deref(),
        cfg.topic_dvl.as_deref(),
        false,
    )?;
    let coarse = fuse(&inputs(&streams, &mounting, &[]), &cfg.fusion)?;
    Ok(MotionPlan::Fused(Box::new(FusedPlan {
        streams,
        mounting,
        coarse,
    })))
}

fn inputs<'a>(
    streams: &'a NavStreams,
    m: &Mounting,
    visual: &'a [VisualDisplacement],
) -> FusionInputs<'a> {
    FusionInputs {
        imu: &streams.imu,
        dvl: &streams.dvl,
        visual,
        t_imu_dvl: m.t_imu_dvl,
        t_imu_camera: m.t_imu_camera,
        time_offset_camera_imu_s: m.offset_s,
    }
}

/// Image-aid results handed to the motion stage.
#[derive(Debug, Default)]
pub struct ImageAidResult {
    pub enabled: bool,
    pub measurements: Vec<VisualDisplacement>,
    pub failures: BTreeMap<String, usize>,
}

/// The image aid's prior for a known speed: the uniform line at constant attitude, over every
/// stamp a log can hold (the prior only predicts relative motion, so no anchor is needed; the
/// interpolation between its two ends loses ~1e-9 m, far below the images' ~8 µm).
pub(crate) fn uniform_prior(speed_m_s: f64) -> PoseTrack {
    let pose = |stamp_ns: i64| Pose {
        stamp_ns,
        position: Vector3::new(speed_m_s * stamp_ns as f64 * 1e-9, 0.0, 0.0),
        orientation: UnitQuaternion::identity(),
        velocity: Vector3::new(speed_m_s, 0.0, 0.0),
    };
    PoseTrack::new(vec![pose(i64::MIN / 2), pose(i64::MAX / 2)])
}

/// The final motion: the fusion re-run with the image measurements (or the image-free one); for
/// a known speed, the uniform line plus the sway the images measured when they could.
pub(crate) fn build_motion(
    plan: MotionPlan,
    cfg: &ReconstructConfig,
    aid: ImageAidResult,
    camera_stamps_ns: &[i64],
    r_base_camera: &UnitQuaternion<f64>,
    warnings: &mut Vec<String>,
) -> Result<FrameMotion> {
    let first_camera_stamp_ns = camera_stamps_ns.first().copied().unwrap_or(0);
    match plan {
        MotionPlan::Uniform { speed_m_s } => {
            let line = UniformMotion {
                speed_m_s,
                t0_ns: first_camera_stamp_ns,
            };
            let deviation = if aid.enabled {
                match UniformDeviation::from_image_aid(
                    &line,
                    &aid.measurements,
                    camera_stamps_ns,
                    r_base_camera,
                    &cfg.deviation,
                ) {
                    Ok(d) => Some(d),
                    Err(why) => {
                        warnings.push(format!(
                            "image aid: {why}; the positions follow the uniform line alone, \
                             so the platform's sway stays in the cloud"
                        ));
                        None
                    }
                }
            } else {
                None
            };
            Ok(FrameMotion::Uniform { line, deviation })
        }
        MotionPlan::Fused(plan) => {
            let FusedPlan {
                streams,
                mounting,
                coarse,
            } = *plan;
            warnings.extend(streams.warnings.iter().cloned());
            let outcome = if aid.measurements.is_empty() {
                if aid.enabled {
                    warnings.push(
                        "image aid gave no measurement (see motion.navigation.image_aid): the \
                         pose comes from the IMU and DVL alone"
                            .into(),
                    );
                }
                coarse
            } else {
                fuse(&inputs(&streams, &mounting, &aid.measurements), &cfg.fusion)?
            };
            warnings.extend(outcome.warnings.iter().cloned());
            let offset_ns = (mounting.offset_s * 1e9).round() as i64;
            let t0_imu = first_camera_stamp_ns + offset_ns;
            let track = outcome.track.clone();
            let p0 = pose_clamped(&track, t0_imu)
                .ok_or_else(|| Error::Internal("the fusion produced an empty trajectory".into()))?;
            let (_, _, yaw0) = p0.orientation.euler_angles();
            let t_fused_world = Isometry3::from_parts(
                Translation3::from(p0.position),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw0),
            );
            let navigation = navigation_report(&streams, &outcome, cfg, &aid, t0_imu);
            Ok(FrameMotion::Fused {
                track,
                t_world_fused: t_fused_world.inverse(),
                offset_ns,
                method: cfg.fusion.method.as_str(),
                outage_s: outcome.dvl_health.outage_s,
                navigation: Box::new(navigation),
            })
        }
    }
}

impl FrameMotion {
    /// Rotation mode's motion: this motion's pose at the first camera frame for every frame.
    pub fn frozen_at(self, first_camera_stamp_ns: i64) -> FrameMotion {
        let pose = self.pose_at(first_camera_stamp_ns);
        let navigation = self.navigation().map(Box::new);
        let source = match &self {
            FrameMotion::Fused { .. } => "stationary (fused attitude at the first frame)",
            _ => "stationary",
        };
        FrameMotion::Stationary {
            pose,
            source,
            navigation,
        }
    }
}

impl MotionPlan {
    /// How far the image-free fusion moves the platform between its first and last pose, m;
    /// None for a known speed.
    pub fn displacement_m(&self) -> Option<f64> {
        match self {
            MotionPlan::Uniform { .. } => None,
            MotionPlan::Fused(plan) => {
                let poses = &plan.coarse.track.poses;
                Some(match (poses.first(), poses.last()) {
                    (Some(a), Some(b)) => (b.position - a.position).norm(),
                    _ => 0.0,
                })
            }
        }
    }
}

/// The track's pose at a stamp; outside its span the end pose moved on at its velocity.
fn pose_clamped(track: &PoseTrack, stamp_ns: i64) -> Option<Pose> {
    if let Some(p) = track.at(stamp_ns) {
        return Some(p);
    }
    let (first, _) = track.span_ns()?;
    let end = if stamp_ns < first {
        track.poses.first()?
    } else {
        track.poses.last()?
    };
    let dt = (stamp_ns - end.stamp_ns) as f64 * 1e-9;
    Some(Pose {
        stamp_ns,
        position: end.position + end.velocity * dt,
        ..*end
    })
}

/// Where the base was at each camera stamp, as the motion stage produced it.
pub(crate) enum FrameMotion {
    /// Rotation mode: the platform is stationary by definition, so every frame has the pose of
    /// the first (the fused attitude there, or level without navigation); the fusion's drift
    /// over the sweep is not let into the cloud.
    Stationary {
        pose: Isometry3<f64>,
        source: &'static str,
        navigation: Option<Box<NavigationReport>>,
    },
    /// Translation only at constant attitude (known uniform speed), plus the platform's
    /// departures from the line when the images measured them.
    Uniform {
        line: UniformMotion,
        deviation: Option<UniformDeviation>,
    },
    /// The fused track (IMU clock), re-anchored at the first camera frame.
    Fused {
        track: PoseTrack,
        t_world_fused: Isometry3<f64>,
        offset_ns: i64,
        method: &'static str,
        outage_s: f64,
        navigation: Box<NavigationReport>,
    },
}

impl FrameMotion {
    /// T_world_base at a camera stamp.
    pub fn pose_at(&self, camera_stamp_ns: i64) -> Isometry3<f64> {
        match self {
            FrameMotion::Stationary { pose, .. } => *pose,
            FrameMotion::Uniform { line, deviation } => Isometry3::from_parts(
                Translation3::from(
                    line.position_at(camera_stamp_ns)
                        + deviation
                            .as_ref()
                            .map_or_else(Vector3::zeros, |d| d.at(camera_stamp_ns)),
                ),
                UnitQuaternion::identity(),
            ),
            FrameMotion::Fused {
                track,
                t_world_fused,
                offset_ns,
                ..
            } => match pose_clamped(track, camera_stamp_ns + offset_ns) {
                Some(p) => {
                    t_world_fused
                        * Isometry3::from_parts(Translation3::from(p.position), p.orientation)
                }
                None => Isometry3::identity(),
            },
        }
    }

    /// World-frame velocity of the base at a camera stamp.
    pub fn velocity_at(&self, camera_stamp_ns: i64) -> Vector3<f64> {
        match self {
            FrameMotion::Stationary { .. } => Vector3::zeros(),
            FrameMotion::Uniform { line, .. } => line.velocity(),
            FrameMotion::Fused {
                track,
                t_world_fused,
                offset_ns,
                ..
            } => pose_clamped(track, camera_stamp_ns + offset_ns)
                .map(|p| t_world_fused.rotation * p.velocity)
                .unwrap_or_else(Vector3::zeros),
        }
    }

    /// The `source` column of trajectory.csv and `motion.source` of the report.
    pub fn source(&self) -> &'static str {
        match self {
            FrameMotion::Stationary { source, .. } => source,
            FrameMotion::Uniform {
                deviation: None, ..
            } => "speed",
            FrameMotion::Uniform {
                deviation: Some(_), ..
            } => "speed+images",
            FrameMotion::Fused { method, .. } => method,
        }
    }

    /// The sway the images measured against the known speed, when it was applied.
    pub fn deviation(&self) -> Option<&UniformDeviation> {
        match self {
            FrameMotion::Uniform { deviation, .. } => deviation.as_ref(),
            _ => None,
        }
    }

    pub fn outage_s(&self) -> Option<f64> {
        match self {
            FrameMotion::Stationary { .. } | FrameMotion::Uniform { .. } => None,
            FrameMotion::Fused { outage_s, .. } => Some(*outage_s),
        }
    }

    pub fn navigation(&self) -> Option<NavigationReport> {
        match self {
            FrameMotion::Stationary { navigation, .. } => navigation.as_deref().cloned(),
            FrameMotion::Uniform { .. } => None,
            FrameMotion::Fused { navigation, .. } => Some((**navigation).clone()),
        }
    }
}

fn stream_health(r: &StreamReport) -> StreamHealth {
    StreamHealth {
        topic: r.topic.clone(),
        messages: r.count,
        rate_hz: r.rate_hz,
        jitter_ms: r.jitter_s * 1e3,
        gaps: r.gaps.len(),
        duplicates: r.duplicates,
        out_of_order: r.out_of_order,
        invalid: r.invalid,
    }
}

fn navigation_report(
    streams: &NavStreams,
    outcome: &FusionOutcome,
    cfg: &ReconstructConfig,
    aid: &ImageAidResult,
    t0_imu_ns: i64,
) -> NavigationReport {
    let secs = |s: i64| (s - t0_imu_ns) as f64 * 1e-9;
    let h = &outcome.dvl_health;
    NavigationReport {
        method: cfg.fusion.method.as_str().to_string(),
        bias_states: cfg.fusion.bias_states,
        imu: streams.imu_report.as_ref().map(stream_health),
        dvl: streams.dvl_report.as_ref().map(|r| DvlHealthReport {
            stream: stream_health(r),
            accepted: h.accepted,
            rejected: h.rejected,
            invalid: h.invalid,
            outage_s: h.outage_s,
            outages_s: h.outages.iter().map(|&(a, b)| [secs(a), secs(b)]).collect(),
            timeline: HealthRun::runs(h.timeline.iter().map(|e| {
                let status = match e.status {
                    crate::nav::fusion::DvlStatus::Accepted => "accepted",
                    crate::nav::fusion::DvlStatus::Rejected => "rejected",
                    crate::nav::fusion::DvlStatus::Invalid => "invalid",
                };
                (secs(e.stamp_ns), status)
            })),
        }),
        image_aid: ImageAidReport {
            enabled: aid.enabled,
            used: outcome.visual_used,
            rejected: outcome.visual_rejected,
            failures: aid.failures.clone(),
        },
        gyro_bias_rad_s: outcome.gyro_bias.into(),
        accel_bias_m_s2: outcome.accel_bias.into(),
    }
}
