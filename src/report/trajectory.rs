//! `trajectory.csv`: one row per camera frame with the pose the reconstruction used.
use crate::error::Result;
use std::io::Write;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectorySample {
    pub t_s: f64,
    pub position: [f64; 3],
    /// [x, y, z, w]
    pub orientation: [f64; 4],
    pub velocity: [f64; 3],
}

pub fn write_trajectory_csv(path: &Path, samples: &[TrajectorySample], source: &str) -> Result<()> {
    crate::fsutil::write_atomic_with(path, |w| {
        writeln!(w, "t_s,x_m,y_m,z_m,qx,qy,qz,qw,vx_m_s,vy_m_s,vz_m_s,source")?;
        for s in samples {
            let [x, y, z] = s.position;
            let [qx, qy, qz, qw] = s.orientation;
            let [vx, vy, vz] = s.velocity;
            writeln!(
                w,
                "{:.6},{x:.6},{y:.6},{z:.6},{qx:.8},{qy:.8},{qz:.8},{qw:.8},{vx:.6},{vy:.6},{vz:.6},{source}",
                s.t_s
            )?;
        }
        Ok(())
    })
}
