//! Image-aided odometry scheduling: which frame is a keyframe and which keyframe each frame is
//! measured against. The measurement itself is `nav::visual`; this module only sequences it
//! over the batches the scan stage decodes, so every frame is decoded once.
use crate::camera::CameraModel;
use crate::log::GrayFrame;
use crate::nav::sync::PoseTrack;
use crate::nav::visual::{needs_keyframe, track, Keyframe, VisualConfig};
use crate::nav::VisualDisplacement;
use crate::scan::{triangulate, StripePoint};
use nalgebra::{Isometry3, Matrix3x2, Translation3, Vector3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The images' own velocity predicts the next frames' translation for this long, s.
const VISUAL_VELOCITY_MAX_AGE_S: f64 = 10.0;

/// A decoded frame with its stripe and its light plane (camera frame; a rotating sheet has
/// one per frame), kept for the image aid while its batch is processed.
pub(crate) struct AidFrame {
    pub frame: GrayFrame,
    pub stripe: Vec<StripePoint>,
    pub plane: [f64; 4],
}

/// A frame to measure: its keyframe, the keyframe's stripe depth, its place in the batch and
/// the predicted motion.
type TrackJob = (Arc<Keyframe>, f64, usize, Option<Isometry3<f64>>);

pub(crate) struct ImageAid<'a> {
    cfg: &'a VisualConfig,
    camera: &'a CameraModel,
    /// The IMU/DVL fusion without images: it predicts each frame's camera motion (the search
    /// prior and the pitch and roll the images cannot resolve).
    prior: &'a PoseTrack,
    t_base_camera: Isometry3<f64>,
    offset_ns: i64,
    /// The keyframe and the mean depth of its stripe (camera z, m).
    key: Option<(Arc<Keyframe>, f64)>,
    frames_since_key: usize,
    /// Camera velocity (camera frame, m/s) and camera stamp of the latest measurement: the
    /// translation prior. The image-free fusion's translation is only the fallback, since during
    /// a DVL outage it drifts by metres and would send the search out of range.
    visual_velocity: Option<(Vector3<f64>, i64)>,
    pub measurements: Vec<VisualDisplacement>,
    /// Frames without a measurement, by reason (`VisualFailure::kind`).
    pub failures: BTreeMap<String, usize>,
}

impl<'a> ImageAid<'a> {
    pub fn new(
        cfg: &'a VisualConfig,
        camera: &'a CameraModel,
        prior: &'a PoseTrack,
        t_base_camera: Isometry3<f64>,
        time_offset_camera_imu_s: f64,
    ) -> Self {
        ImageAid {
            cfg,
            camera,
            prior,
            t_base_camera,
            offset_ns: (time_offset_camera_imu_s * 1e9).round() as i64,
            key: None,
            frames_since_key: 0,
            visual_velocity: None,
            measurements: Vec::new(),
            failures: BTreeMap::new(),
        }
    }

    fn camera_pose(&self, camera_stamp_ns: i64) -> Option<Isometry3<f64>> {
        let p = self.prior.at(camera_stamp_ns + self.offset_ns)?;
        Some(
            Isometry3::from_parts(Translation3::from(p.position), p.orientation)
                * self.t_base_camera,
        )
    }

    /// Predicted T_from_to of the camera between two camera stamps: the gyro's relative
    /// rotation, and the images' own recent velocity for the translation when there is one.
    fn predicted(&self, from_ns: i64, to_ns: i64) -> Option<Isometry3<f64>> {
        let fused = self.camera_pose(from_ns)?.inverse() * self.camera_pose(to_ns)?;
        match self.visual_velocity {
            Some((v, at)) if (to_ns - at).abs() as f64 * 1e-9 <= VISUAL_VELOCITY_MAX_AGE_S => {
                let dt = (to_ns - from_ns) as f64 * 1e-9;
                Some(Isometry3::from_parts(
                    Translation3::from(v * dt),
                    fused.rotation,
                ))
            }
            _ => Some(fused),
        }
    }

    fn count(&mut self, kind: &str) {
        *self.failures.entry(kind.to_string()).or_insert(0) += 1;
    }

    /// Measures the frames of one batch (in frame order): keyframes are chosen in sequence, the
    /// tracking runs in parallel. The frame that becomes a keyframe is first measured against
    /// the previous one, so the keyframes form a chain.
    pub fn feed(&mut self, frames: &[AidFrame]) {
        let mut jobs: Vec<TrackJob> = Vec::new();
        for (pos, f) in frames.iter().enumerate() {
            let Some((key, depth)) = self.key.clone() else {
                self.start_keyframe(f);
                continue;
            };
            self.frames_since_key += 1;
            let prior = self.predicted(key.stamp_ns, f.frame.stamp_ns);
            let shift = prior
                .as_ref()
                .and_then(|p| key.image_shift_px(self.camera, p))
                .unwrap_or(0.0);
            jobs.push((key, depth, pos, prior));
            if needs_keyframe(self.frames_since_key, shift, self.cfg) {
                self.start_keyframe(f);
            }
        }
        let results: Vec<_> = jobs
            .par_iter()
            .map(|(key, depth, pos, prior)| {
                let f = &frames[*pos];
                track(
                    key,
                    &f.frame,
                    &f.stripe,
                    self.camera,
                    prior.as_ref(),
                    self.cfg,
                )
                .map(|mut m| {
                    m.tilt_jacobian = tilt_jacobian(*depth);
                    m
                })
            })
            .collect();
        for r in results {
            match r {
                Ok(m) => {
                    let dt = (m.to_ns - m.from_ns) as f64 * 1e-9;
                    if dt > 0.0 {
                        self.visual_velocity = Some((m.translation_m / dt, m.to_ns));
                    }
                    self.measurements.push(m)
                }
                Err(e) => self.count(e.kind()),
            }
        }
    }

    /// Makes `f` the keyframe; when it cannot be one the old keyframe stays in use.
    fn start_keyframe(&mut self, f: &AidFrame) {
        // The keyframe's depth comes from its own sheet: the measurement's scale is the range
        // the stripe gives where the sheet was when the keyframe was taken.
        match Keyframe::new(&f.frame, &f.stripe, self.camera, &f.plane, self.cfg) {
            Ok(k) => {
                let points = triangulate(self.camera, &f.plane, &f.stripe, f64::INFINITY);
                let depth = points.iter().map(|p| p.p.z).sum::<f64>() / points.len().max(1) as f64;
                self.key = Some((Arc::new(k), depth));
                self.frames_since_key = 0;
            }
            Err(e) => self.count(&format!("keyframe {}", e.kind())),
        }
    }
}

/// A pitch or roll error δ of the rotation a translation was solved with shifts the image like
/// a sideways translation of depth·δ (narrow field of view): the coupling the fusion needs to
/// treat the translation and the gyro's relative attitude together. Signs checked against the
/// simulator's truth (`examples/image_aid_check.rs`): the along-track and lateral errors of the
/// measured translations fall from 0.12 and 0.08 mm to 0.015 and 0.010 mm RMS once corrected.
fn tilt_jacobian(depth_m: f64) -> Matrix3x2<f64> {
    Matrix3x2::new(0.0, -depth_m, depth_m, 0.0, 0.0, 0.0)
}
