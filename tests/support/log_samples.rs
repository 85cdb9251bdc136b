//! Sample messages shared by the log tests (included with `#[path]` from tests/support, so
//! cargo does not build it as a test crate of its own).
#![allow(dead_code)]

use uwsld::log::*;

pub fn header(stamp_ns: i64, frame: &str) -> Header {
    Header {
        stamp_ns,
        frame_id: frame.to_string(),
    }
}

/// One message of every supported type, with distinctive values (`i` varies them).
pub fn one_of_each(i: i64) -> Vec<(&'static str, Message)> {
    let t = 1_700_000_000_123_456_789 + i * 10_000_000;
    let f = i as f64;
    vec![
        (
            "/camera/image_raw",
            Message::Image(ImageMsg {
                header: header(t, "camera"),
                height: 3,
                width: 5,
                encoding: "mono8".into(),
                is_bigendian: false,
                step: 5,
                data: (0..15u8)
                    .map(|k| k.wrapping_mul(17).wrapping_add(i as u8))
                    .collect(),
            }),
        ),
        (
            "/camera/compressed",
            Message::CompressedImage(CompressedImageMsg {
                header: header(t + 1, "camera_optical"),
                format: "png".into(),
                data: vec![0x89, b'P', b'N', b'G', 1, 2, 3, i as u8],
            }),
        ),
        (
            "/imu/data",
            Message::Imu(ImuMsg {
                header: header(t + 2, "imu_link"),
                orientation: [0.1 + f, -0.2, 0.3, 0.9],
                orientation_covariance: std::array::from_fn(|k| k as f64 * 1e-3),
                angular_velocity: [1.5e-3, -2.25e-2, 3.125 + f],
                angular_velocity_covariance: std::array::from_fn(|k| -(k as f64)),
                linear_acceleration: [0.01, -0.02, 9.81],
                linear_acceleration_covariance: std::array::from_fn(|k| k as f64 * 0.5),
            }),
        ),
        (
            "/dvl/data",
            Message::Dvl(DvlMsg {
                header: header(t + 3, "dvl_link"),
                velocity_mode: 1,
                dvl_type: 1,
                velocity: [0.003 + f, -0.0004, 1e-5],
                velocity_covariance: std::array::from_fn(|k| if k % 4 == 0 { 1e-6 } else { 0.0 }),
                altitude: 0.512,
                course_gnd: -0.25,
                speed_gnd: 0.003,
                num_good_beams: 4,
                sound_speed: 1500.5,
                beam_ranges_valid: true,
                beam_velocities_valid: false,
                beam_unit_vec: vec![
                    [0.5, 0.0, 0.866],
                    [-0.5, 0.0, 0.866],
                    [0.0, 0.5, 0.866],
                    [0.0, -0.5, 0.866],
                ],
                range: vec![0.59, 0.6, 0.61, 0.62],
                range_covariance: vec![0.25, 0.5, 0.75, 1.0],
                beam_velocity: vec![0.125, -0.25, 0.5, -1.0],
                beam_velocity_covariance: vec![-1.0, 2.0, 4.0, 8.0],
            }),
        ),
        (
            "/dvl/twist",
            Message::TwistCov(TwistCovMsg {
                header: header(t + 4, "dvl_link"),
                linear: [0.0031, -0.0002, 0.00001 + f],
                angular: [0.0, 0.001, -0.002],
                covariance: std::array::from_fn(|k| k as f64 * 0.01),
            }),
        ),
        (
            "/laser/joint_states",
            Message::JointState(JointStateMsg {
                header: header(t + 5, ""),
                name: vec!["laser_servo".into(), "unused_joint_é".into()],
                position: vec![0.123 + f, -1.5],
                velocity: vec![],
                effort: vec![2.5],
            }),
        ),
        (
            "/ground_truth/pose",
            Message::Pose(PoseStampedMsg {
                header: header(t + 6, "world"),
                position: [1.25, -2.5, 0.375 + f],
                orientation: [0.0, 0.0, 0.6, 0.8],
            }),
        ),
        (
            "/camera/camera_info",
            Message::CameraInfo(CameraInfoMsg {
                header: header(t + 7, "camera_optical"),
                height: 480,
                width: 640,
                distortion_model: "plumb_bob".into(),
                d: vec![-0.28, 0.07, 0.0002, -0.0001, 0.0],
                k: [600.5, 0.0, 320.25, 0.0, 601.5, 240.75, 0.0, 0.0, 1.0],
                r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                p: [
                    600.5, 0.0, 320.25, 0.0, 0.0, 601.5, 240.75, 0.0, 0.0, 0.0, 1.0, 0.0,
                ],
                binning_x: 1,
                binning_y: 2,
                roi: (10, 20, 30, 40, true),
            }),
        ),
    ]
}

/// Writes `n` rounds of `one_of_each` to `path`; returns what was written in log-time order.
pub fn write_log(
    path: &std::path::Path,
    n: i64,
    big_endian: bool,
    chunk_size: u64,
) -> Vec<(String, i64, Message)> {
    let mut w =
        LogWriter::create_with_chunk_size(path, WriterOptions { big_endian }, chunk_size).unwrap();
    let mut ids = std::collections::HashMap::new();
    let mut out = Vec::new();
    for i in 0..n {
        for (k, (topic, msg)) in one_of_each(i).into_iter().enumerate() {
            let id = *ids
                .entry(topic)
                .or_insert_with(|| w.add_topic(topic, msg.kind()).unwrap());
            let log_time = 1_700_000_000_000_000_000 + i * 10_000_000 + k as i64 * 1000;
            w.write(id, log_time, &msg).unwrap();
            out.push((topic.to_string(), log_time, msg));
        }
    }
    w.finish().unwrap();
    out
}
