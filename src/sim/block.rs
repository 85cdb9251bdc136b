//! The stepped calibration block of the paper's table 9: axis-aligned boxes (tiers) standing on
//! a flat floor, in a block frame turned by a yaw about the vertical. Rays meet it exactly (slab
//! method per box: a ray from outside enters the union of boxes where it first enters any box).
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// One tier: the box [u0, u1] × [v0, v1] × [0, top] of the block frame, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TierSpec {
    pub u: [f64; 2],
    pub v: [f64; 2],
    pub top_m: f64,
}

/// The block frame: u along `yaw_rad` from sim +x, v 90° left of it, z up from the floor
/// (sim z = 0); `origin` is (u, v) = (0, 0) in sim (x, y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlockSpec {
    pub origin: [f64; 2],
    pub yaw_rad: f64,
    pub tiers: Vec<TierSpec>,
}

/// A block hit in sim coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockHit {
    pub t: f64,
    pub point: Point3<f64>,
    /// Outward normal of the face entered (it faces the ray).
    pub normal: Vector3<f64>,
    pub tier: usize,
    /// The top face (not a side).
    pub top: bool,
    /// Texture coordinates on the face: (u, v) on a top, (along the face, z) on a side, m.
    pub uv: (f64, f64),
}

impl BlockSpec {
    fn axes(&self) -> (Vector3<f64>, Vector3<f64>) {
        let (s, c) = self.yaw_rad.sin_cos();
        (Vector3::new(c, s, 0.0), Vector3::new(-s, c, 0.0))
    }

    /// A sim point in the block frame (u, v, z).
    pub fn to_block(&self, p: &Point3<f64>) -> Vector3<f64> {
        let (eu, ev) = self.axes();
        let d = Vector3::new(p.x - self.origin[0], p.y - self.origin[1], p.z);
        Vector3::new(eu.dot(&d), ev.dot(&d), p.z)
    }

    /// A block-frame point (u, v, z) in sim coordinates.
    pub fn to_sim(&self, b: &Vector3<f64>) -> Point3<f64> {
        let (eu, ev) = self.axes();
        let xy = eu * b.x + ev * b.y;
        Point3::new(self.origin[0] + xy.x, self.origin[1] + xy.y, b.z)
    }

    fn dir_to_block(&self, d: &Vector3<f64>) -> Vector3<f64> {
        let (eu, ev) = self.axes();
        Vector3::new(eu.dot(d), ev.dot(d), d.z)
    }

    fn dir_to_sim(&self, d: &Vector3<f64>) -> Vector3<f64> {
        let (eu, ev) = self.axes();
        eu * d.x + ev * d.y + Vector3::z() * d.z
    }

    pub fn top_z(&self) -> f64 {
        self.tiers.iter().map(|t| t.top_m).fold(0.0, f64::max)
    }

    /// The sim x range the block covers, m.
    pub fn x_range(&self) -> [f64; 2] {
        let mut r = [f64::INFINITY, f64::NEG_INFINITY];
        for t in &self.tiers {
            for u in t.u {
                for v in t.v {
                    let x = self.to_sim(&Vector3::new(u, v, 0.0)).x;
                    r = [r[0].min(x), r[1].max(x)];
                }
            }
        }
        r
    }

    /// Nearest entry into the block with t in (t_min, t_max) of a ray in sim coordinates
    /// (`dir` unit).
    pub fn intersect(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        t_min: f64,
        t_max: f64,
    ) -> Option<BlockHit> {
        let o = self.to_block(origin);
        let d = self.dir_to_block(dir);
        let mut best: Option<(f64, usize, usize, f64)> = None;
        for (i, tier) in self.tiers.iter().enumerate() {
            let lo = [tier.u[0], tier.v[0], 0.0];
            let hi = [tier.u[1], tier.v[1], tier.top_m];
            let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
            // The axis whose slab the ray enters last is the face it comes in through.
            let (mut axis, mut sign) = (0usize, 0.0);
            let mut missed = false;
            for k in 0..3 {
                if d[k].abs() < 1e-15 {
                    if o[k] < lo[k] || o[k] > hi[k] {
                        missed = true;
                        break;
                    }
                    continue;
                }
                let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
                let (near, far) = if a < b { (a, b) } else { (b, a) };
                if near > t0 {
                    t0 = near;
                    axis = k;
                    sign = if d[k] > 0.0 { -1.0 } else { 1.0 };
                }
                t1 = t1.min(far);
            }
            if missed || t0 > t1 || t0 <= t_min || t0 >= t_max {
                continue;
            }
            if best.is_none_or(|b| t0 < b.0) {
                best = Some((t0, i, axis, sign));
            }
        }
        let (t, tier, axis, sign) = best?;
        let pb = o + d * t;
        let mut nb = Vector3::zeros();
        nb[axis] = sign;
        let uv = match axis {
            2 => (pb.x, pb.y),
            0 => (pb.y, pb.z),
            _ => (pb.x, pb.z),
        };
        Some(BlockHit {
            t,
            point: origin + dir * t,
            normal: self.dir_to_sim(&nb),
            tier,
            top: axis == 2,
            uv,
        })
    }

    /// Whether the block blocks the straight segment between two sim points.
    pub fn blocks(&self, from: &Point3<f64>, to: &Point3<f64>) -> bool {
        let v = to - from;
        let len = v.norm();
        if len < 1e-12 {
            return false;
        }
        self.intersect(from, &(v / len), 1e-9, len).is_some()
    }

    /// Distance from a sim point to the block's surface, m: exact outside (the nearest box),
    /// inside the deepest box's depth (exact except near the inner corners of the steps, where
    /// it is a lower bound).
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        let b = self.to_block(p);
        let mut outside = f64::INFINITY;
        let mut inside: f64 = 0.0;
        for t in &self.tiers {
            let lo = [t.u[0], t.v[0], 0.0];
            let hi = [t.u[1], t.v[1], t.top_m];
            let mut gap = Vector3::zeros();
            let mut depth = f64::INFINITY;
            for k in 0..3 {
                gap[k] = (lo[k] - b[k]).max(b[k] - hi[k]).max(0.0);
                // The bottom face stands on the floor: it is no surface.
                let to_lo = if k == 2 { f64::INFINITY } else { b[k] - lo[k] };
                depth = depth.min(to_lo).min(hi[k] - b[k]);
            }
            if gap.norm() > 0.0 {
                outside = outside.min(gap.norm());
            } else {
                inside = inside.max(depth);
            }
        }
        if inside > 0.0 {
            inside
        } else {
            outside
        }
    }
}
