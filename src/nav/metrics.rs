//! Trajectory errors against ground truth, per axis as the paper's tables 4–6 give them (MAE,
//! ME = maximum absolute error, SD of the signed error, RMSE), plus distance and end-point error.
use crate::error::{Error, Result};
use crate::nav::sync::PoseTrack;
use crate::nav::types::Pose;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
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
    /// The same errors after the best rigid alignment of the fused positions onto the truth
    /// (Kabsch/Horn, as trajectory benchmarks align): what remains is drift and shape error,
    /// without the constant tilt that an unobservable horizontal accelerometer bias puts on the
    /// level frame (b/g ≈ 0.1° for the design's IMU), which tilts a whole cloud rigidly and
    /// changes no length.
    pub aligned: AlignedErrors,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct AlignedErrors {
    pub axes: [AxisErrors; 3],
    pub final_error_m: f64,
    pub max_error_m: f64,
}

/// Compares `track` with `truth` at every truth stamp inside the track's span. The truth is
/// re-expressed in the fused world frame first: its pose at the track's first stamp moves to the
/// origin and its yaw there is removed (the fused world's x is the initial heading; roll and
/// pitch stay, since both frames are level).
pub fn compare(track: &PoseTrack, truth: &[Pose]) -> Result<TrajectoryErrors> {
    Ok(compare_series(track, truth)?.0)
}

/// One compared stamp: (stamp ns, level-frame error, aligned error), m.
pub type ErrorSample = (i64, Vector3<f64>, Vector3<f64>);

/// [`compare`] plus the per-sample errors (stamp, level-frame error, aligned error).
pub fn compare_series(
    track: &PoseTrack,
    truth: &[Pose],
) -> Result<(TrajectoryErrors, Vec<ErrorSample>)> {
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
    let mut pairs: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
    let mut stamps: Vec<i64> = Vec::new();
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
        pairs.push((fused.position, position));
        stamps.push(p.stamp_ns);
    }
    if pairs.is_empty() {
        return Err(Error::input(
            "/ground_truth/pose",
            "no ground-truth pose lies inside the fused trajectory's time span",
        ));
    }
    let errors: Vec<Vector3<f64>> = pairs.iter().map(|(f, g)| f - g).collect();
    let (rotation, translation) = kabsch(&pairs);
    let aligned: Vec<Vector3<f64>> = pairs
        .iter()
        .map(|(f, g)| rotation * f + translation - g)
        .collect();
    let series = stamps
        .iter()
        .zip(errors.iter().zip(&aligned))
        .map(|(&s, (e, a))| (s, *e, *a))
        .collect();
    let summary = TrajectoryErrors {
        axes: axis_errors(&errors),
        distance_m: distance,
        final_error_m: errors.last().map(|e| e.norm()).unwrap_or(0.0),
        max_error_m: max_norm(&errors),
        samples: errors.len(),
        aligned: AlignedErrors {
            axes: axis_errors(&aligned),
            final_error_m: aligned.last().map(|e| e.norm()).unwrap_or(0.0),
            max_error_m: max_norm(&aligned),
        },
    };
    Ok((summary, series))
}

fn max_norm(errors: &[Vector3<f64>]) -> f64 {
    errors.iter().fold(0.0, |m, e| m.max(e.norm()))
}

fn axis_errors(errors: &[Vector3<f64>]) -> [AxisErrors; 3] {
    let n = errors.len().max(1) as f64;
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
    axes
}

/// The rotation and translation taking the first points of `pairs` onto the second in the
/// least-squares sense (Kabsch: SVD of the cross-covariance, reflection excluded).
fn kabsch(pairs: &[(Vector3<f64>, Vector3<f64>)]) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let n = pairs.len().max(1) as f64;
    let cf = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n;
    let cg = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (f, g) in pairs {
        h += (f - cf) * (g - cg).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (UnitQuaternion::identity(), Vector3::zeros());
    };
    let mut d = Matrix3::identity();
    if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = v_t.transpose() * d * u.transpose();
    let q = UnitQuaternion::from_matrix(&r);
    (q, cg - q * cf)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kabsch_recovers_a_rigid_motion_exactly() {
        let q = UnitQuaternion::from_euler_angles(0.01, -0.02, 0.3);
        let t = Vector3::new(0.1, -0.2, 0.05);
        let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = (0..50)
            .map(|i| {
                let s = i as f64 * 0.01;
                let f = Vector3::new(s, 0.2 * s * s, (3.0 * s).sin() * 0.01);
                (f, q * f + t)
            })
            .collect();
        let (r, tr) = kabsch(&pairs);
        assert!(r.angle_to(&q) < 1e-9, "{}", r.angle_to(&q));
        assert!((tr - t).norm() < 1e-9);
    }
}
