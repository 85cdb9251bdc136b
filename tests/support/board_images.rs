//! Checkerboard photographs with an analytic truth: an ideal pinhole camera (no distortion)
//! looking at a planar board, rendered by supersampling, so the true intrinsics are known
//! exactly. Independent of the crate's own camera and simulator code.
#![allow(dead_code)]
use image::GrayImage;
use nalgebra::{Matrix3, Rotation3, Vector3};

pub struct PinholeTruth {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// A board of `cols` x `rows` inner corners (so cols+1 x rows+1 squares) with a white margin
/// of one square, seen from pose (R, t) board→camera.
#[allow(clippy::too_many_arguments)]
pub fn render_board(
    w: u32,
    h: u32,
    k: &PinholeTruth,
    cols: usize,
    rows: usize,
    square: f64,
    rot: &Rotation3<f64>,
    t: &Vector3<f64>,
) -> GrayImage {
    let r: Matrix3<f64> = *rot.matrix();
    let rt = r.transpose();
    let origin_board = -(rt * t); // camera centre in the board frame
    let ss = 4;
    GrayImage::from_fn(w, h, |u, v| {
        let mut acc = 0.0;
        for sy in 0..ss {
            for sx in 0..ss {
                // Pixel centres at integer coordinates (OpenCV convention).
                let pu = u as f64 - 0.5 + (sx as f64 + 0.5) / ss as f64;
                let pv = v as f64 - 0.5 + (sy as f64 + 0.5) / ss as f64;
                let dir_cam = Vector3::new((pu - k.cx) / k.fx, (pv - k.cy) / k.fy, 1.0);
                let d = rt * dir_cam;
                acc += if d.z.abs() < 1e-12 {
                    90.0
                } else {
                    let s = -origin_board.z / d.z;
                    if s <= 0.0 {
                        90.0
                    } else {
                        let x = origin_board.x + s * d.x;
                        let y = origin_board.y + s * d.y;
                        // Squares span [-1, cols] x [-1, rows] in square units around the
                        // inner corners at 0..cols-1; one more square of white margin.
                        let i = (x / square).floor() as i64;
                        let j = (y / square).floor() as i64;
                        let in_board = i >= -1 && i < cols as i64 && j >= -1 && j < rows as i64;
                        let in_margin = i >= -2 && i <= cols as i64 && j >= -2 && j <= rows as i64;
                        if in_board {
                            if (i + j).rem_euclid(2) == 0 {
                                30.0
                            } else {
                                220.0
                            }
                        } else if in_margin {
                            220.0
                        } else {
                            90.0
                        }
                    }
                };
            }
        }
        image::Luma([(acc / (ss * ss) as f64).round() as u8])
    })
}

/// `n` varied poses of a board about 0.5 m away, tilted up to ~35° about varied axes.
pub fn varied_poses(
    n: usize,
    cols: usize,
    rows: usize,
    square: f64,
) -> Vec<(Rotation3<f64>, Vector3<f64>)> {
    let centre = Vector3::new(
        (cols - 1) as f64 * square / 2.0,
        (rows - 1) as f64 * square / 2.0,
        0.0,
    );
    (0..n)
        .map(|i| {
            let a = i as f64 * 2.399_963; // golden angle: axes spread round the circle
            let tilt = 0.25 + 0.35 * ((i % 3) as f64 / 2.0);
            let axis = Vector3::new(a.cos(), a.sin(), 0.0);
            let rot = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), tilt)
                * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.1 * (i as f64 - n as f64 / 2.0));
            let shift = Vector3::new(0.03 * a.sin(), 0.02 * a.cos(), 0.45 + 0.03 * (i % 4) as f64);
            let t = shift - rot * centre;
            (rot, t)
        })
        .collect()
}
