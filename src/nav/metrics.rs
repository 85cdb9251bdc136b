//! Trajectory errors against ground truth, per axis as the paper's tables 4–6 give them (MAE,
//! ME = maximum absolute error, SD of the signed error, RMSE), plus distance and end-point error.
use crate::error::{Error, Result};
use crate::nav::sync::PoseTrack;
use crate::nav::types::Pose;
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// Errors along one world axis, m.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AxisErrors {
    pub mae_m: f64,
    /// Maximum absolute error (the paper's "ME").
    pub me_m: f64,
    /// Standard deviation of the signed error.
    pub sd_m: f64,
    pub rmse_m: f64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TrajectoryErrors {
    /// x, y, z of the fused world frame.
    pub axes: [AxisErrors; 3],
    /// Path length of the truth over the compared span, m.
    pub distance_m: f64,
    /// Position error norm at the last compared stamp, m.
    pub final_error_m: f64,
    pub max_error_m: f64,
    pub samples: usize,
}

/// Compares `track` with `truth` at every truth stamp inside the track's span. The truth is
/// re-expressed in the fused world frame first: its pose at the track's first stamp moves to the
/// origin and its yaw there is removed (the fused world's x is the initial heading; roll and
/// pitch stay, since both frames are level).
pub fn compare(track: &PoseTrack, truth: &[Pose]) -> Result<TrajectoryErrors> {
    let (t0, t1) = track
        .span_ns()
        .ok_or_else(|| Error::input("trajectory", "the fused trajectory is empty"))?;
    let truth = PoseTrack::new(truth.to_vec());
    let start = truth.at(t0).ok_or_else(|| {
        Error::input(
            "/ground_truth/pose",
            "ground truth does not cover the start of the fused trajectory",
        )
    })?;
    let (_, _, yaw0) = start.orientation.euler_angles();
    let unyaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -yaw0);
    let mut errors: Vec<Vector3<f64>> = Vec::new();
    let mut distance = 0.0;
    let mut previous: Option<Vector3<f64>> = None;
    for p in truth
        .poses
        .iter()
        .filter(|p| p.stamp_ns >= t0 && p.stamp_ns <= t1)
    {
        let Some(fused) = track.at(p.stamp_ns) else {
            continue;
        };
        let position = unyaw * (p.position - start.position);
        if let Some(prev) = previous {
            distance += (position - prev).norm();
        }
        previous = Some(position);
        errors.push(fused.position - position);
    }
    if errors.is_empty() {
        return Err(Error::input(
            "/ground_truth/pose",
            "no ground-truth pose lies inside the fused trajectory's time span",
        ));
    }
    let n = errors.len() as f64;
    let mut axes = [AxisErrors::default(); 3];
    for (k, axis) in axes.iter_mut().enumerate() {
        let e: Vec<f64> = errors.iter().map(|v| v[k]).collect();
        let mean = e.iter().sum::<f64>() / n;
        *axis = AxisErrors {
            mae_m: e.iter().map(|x| x.abs()).sum::<f64>() / n,
            me_m: e.iter().fold(0.0, |m, x| m.max(x.abs())),
            sd_m: (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt(),
            rmse_m: (e.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        };
    }
    Ok(TrajectoryErrors {
        axes,
        distance_m: distance,
        final_error_m: errors.last().map(|e| e.norm()).unwrap_or(0.0),
        max_error_m: errors.iter().fold(0.0, |m, e| m.max(e.norm())),
        samples: errors.len(),
    })
}

impl TrajectoryErrors {
    /// RMSE of the position error norm, m.
    pub fn position_rmse_m(&self) -> f64 {
        self.axes
            .iter()
            .map(|a| a.rmse_m * a.rmse_m)
            .sum::<f64>()
            .sqrt()
    }
}
