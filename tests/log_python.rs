//! `testdata/python_writer.mcap` was written by the official `mcap-ros2-support` Python writer
//! (`testdata/make_python_log.py`); every value below is the one the script wrote. This guards
//! against the reader agreeing only with uwsld's own writer.
#[path = "support/log_samples.rs"]
mod samples;

use std::collections::HashMap;
use std::path::Path;
use uwsld::log::*;

const FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/testdata/python_writer.mcap");

fn ns(sec: i64, nanosec: i64) -> i64 {
    sec * 1_000_000_000 + nanosec
}

fn by_topic() -> HashMap<String, Vec<LogItem>> {
    let r = LogReader::open(FILE).unwrap();
    let mut m: HashMap<String, Vec<LogItem>> = HashMap::new();
    for item in r.messages(&[]) {
        let item = item.unwrap();
        m.entry(item.topic.clone()).or_default().push(item);
    }
    m
}

fn f32s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

#[test]
fn topics_of_the_python_log() {
    let r = LogReader::open(FILE).unwrap();
    assert!(r.damage().is_none());
    assert!(r.used_summary());
    assert_eq!(r.message_count(), 15);
    assert_eq!(r.topics().len(), 13);
    let imu = r.topics().iter().find(|t| t.topic == "/imu/data").unwrap();
    assert_eq!(imu.kind, Some(MessageKind::Imu));
    assert_eq!(imu.type_name, "sensor_msgs/msg/Imu");
    assert_eq!(imu.message_count, 3);
    assert_eq!(imu.first_log_time_ns, Some(1_000_000_300));
    assert_eq!(imu.last_log_time_ns, Some(1_000_001_000));
    // Log-time order across all topics.
    let times: Vec<i64> = r.messages(&[]).map(|i| i.unwrap().log_time_ns).collect();
    let mut sorted = times.clone();
    sorted.sort();
    assert_eq!(times, sorted);
    let s = r.summary().unwrap();
    assert_eq!(s.message_count, 15);
}

fn check_imu(m: &Message) {
    let Message::Imu(m) = m else { panic!("{m:?}") };
    assert_eq!(m.header.stamp_ns, ns(1700000001, 5));
    assert_eq!(m.header.frame_id, "imu_link");
    assert_eq!(m.orientation, [0.01, -0.02, 0.7, 0.71]);
    let oc: Vec<f64> = (0..9).map(|i| 0.1 * i as f64).collect();
    assert_eq!(m.orientation_covariance.to_vec(), oc);
    assert_eq!(m.angular_velocity, [1.25e-3, -3.5e-4, 0.0123]);
    assert_eq!(
        m.angular_velocity_covariance,
        [-1.0, 0., 0., 0., 0., 0., 0., 0., 0.]
    );
    assert_eq!(m.linear_acceleration, [0.05, -0.15, 9.80665]);
    let lc: Vec<f64> = (0..9).map(|i| 1e-4 * (i + 1) as f64).collect();
    assert_eq!(m.linear_acceleration_covariance.to_vec(), lc);
}

fn check_dvl(m: &Message) {
    let Message::Dvl(m) = m else { panic!("{m:?}") };
    assert_eq!(m.header.stamp_ns, ns(1700000002, 999999999));
    assert_eq!(m.header.frame_id, "dvl_link");
    assert_eq!((m.velocity_mode, m.dvl_type), (1, 0));
    assert_eq!(m.velocity, [0.0031, -0.0007, 0.00012]);
    assert_eq!(
        m.velocity_covariance,
        [1e-6, 0., 0., 0., 2e-6, 0., 0., 0., 3e-6]
    );
    assert_eq!(
        (m.altitude, m.course_gnd, m.speed_gnd),
        (0.4375, -0.2213, 0.00318)
    );
    assert_eq!(m.num_good_beams, 3);
    assert_eq!(m.sound_speed, 1487.25);
    assert!(m.beam_ranges_valid);
    assert!(!m.beam_velocities_valid);
    let c = 0.8660254;
    assert_eq!(
        m.beam_unit_vec,
        vec![[0.5, 0.0, c], [-0.5, 0.0, c], [0.0, 0.5, c], [0.0, -0.5, c]]
    );
    assert_eq!(m.range, vec![0.505, 0.51, 0.515, 0.52]);
    assert_eq!(m.range_covariance, vec![0.5, 0.25, 0.125, -1.0]);
    assert_eq!(m.beam_velocity, f32s(&[0.0015, -0.0015, 0.25, -0.75]));
    assert_eq!(
        m.beam_velocity_covariance,
        vec![-1.0, -1.0, 0.0625, 0.03125]
    );
}

fn check_joint_state(m: &Message) {
    let Message::JointState(m) = m else {
        panic!("{m:?}")
    };
    assert_eq!(m.header.stamp_ns, ns(1700000004, 250000000));
    assert_eq!(m.header.frame_id, "");
    assert_eq!(m.name, vec!["laser_servo", "pan"]);
    assert_eq!(m.position, vec![0.4125, -0.1]);
    assert!(m.velocity.is_empty());
    assert_eq!(m.effort, vec![0.5]);
}

fn check_camera_info(m: &Message) {
    let Message::CameraInfo(m) = m else {
        panic!("{m:?}")
    };
    assert_eq!(m.header.stamp_ns, ns(1700000006, 42));
    assert_eq!(m.header.frame_id, "camera_optical");
    assert_eq!((m.height, m.width), (1024, 1280));
    assert_eq!(m.distortion_model, "plumb_bob");
    assert_eq!(m.d, vec![-0.2841, 0.0712, 0.00031, -0.00017, 0.0]);
    assert_eq!(
        m.k,
        [1105.5, 0.0, 640.25, 0.0, 1106.75, 511.5, 0.0, 0.0, 1.0]
    );
    assert_eq!(m.r, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    assert_eq!(
        m.p,
        [1105.5, 0.0, 640.25, 0.0, 0.0, 1106.75, 511.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    );
    assert_eq!((m.binning_x, m.binning_y), (2, 3));
    assert_eq!(m.roi, (4, 5, 6, 7, true));
}

#[test]
fn every_field_of_every_type() {
    let t = by_topic();
    let one = |topic: &str| -> &LogItem {
        let v = &t[topic];
        assert_eq!(v.len(), 1, "{topic}");
        &v[0]
    };

    let item = one("/camera/image_mono");
    assert_eq!(item.log_time_ns, 1_000_000_000);
    assert_eq!(item.stamp_ns, ns(1700000000, 123456789));
    let Message::Image(m) = &item.msg else {
        panic!()
    };
    assert_eq!(m.header.frame_id, "camera_optical");
    assert_eq!((m.height, m.width, m.step), (2, 3, 4));
    assert_eq!(m.encoding, "mono8");
    assert!(!m.is_bigendian);
    assert_eq!(m.data, vec![1, 2, 3, 0, 250, 251, 252, 0]);
    let g = decode_gray(&item.msg).unwrap();
    assert_eq!(g.pixels, vec![1.0, 2.0, 3.0, 250.0, 251.0, 252.0]);

    let item = one("/camera/image_rgb");
    let Message::Image(m) = &item.msg else {
        panic!()
    };
    assert_eq!(m.header.stamp_ns, ns(1700000000, 223456789));
    assert_eq!((m.height, m.width, m.step), (1, 2, 6));
    assert_eq!(m.encoding, "rgb8");
    assert_eq!(m.data, vec![255, 0, 0, 0, 0, 255]);
    let g = decode_gray(&item.msg).unwrap();
    assert!((g.pixels[0] - 0.299 * 255.0).abs() < 1e-3);
    assert!((g.pixels[1] - 0.114 * 255.0).abs() < 1e-3);

    let item = one("/camera/compressed");
    let Message::CompressedImage(m) = &item.msg else {
        panic!()
    };
    assert_eq!(m.header.stamp_ns, ns(1700000000, 323456789));
    assert_eq!(m.header.frame_id, "camera_optical");
    assert_eq!(m.format, "mono8; png compressed");
    assert_eq!(&m.data[..8], b"\x89PNG\r\n\x1a\n");
    let g = decode_gray(&item.msg).unwrap();
    assert_eq!((g.width, g.height), (3, 2));
    assert_eq!(g.pixels, vec![10.0, 20.0, 30.0, 200.0, 250.0, 255.0]);

    let imu = &t["/imu/data"];
    assert_eq!(imu.len(), 3);
    check_imu(&imu[0].msg);
    let Message::Imu(m) = &imu[1].msg else {
        panic!()
    };
    assert_eq!(m.header.stamp_ns, ns(1700000001, 5_000_005));
    assert_eq!(m.angular_velocity, [-1e-6, 2e-6, -3e-6]);
    assert_eq!(m.linear_acceleration, [0.0, 0.0, 9.81]);
    // Zero header stamp: the log time stands in.
    assert_eq!(imu[2].stamp_ns, 1_000_001_000);
    assert_eq!(imu[2].msg.header().stamp_ns, 1_000_001_000);

    check_dvl(&one("/dvl/data").msg);

    let Message::TwistCov(m) = &one("/dvl/twist").msg else {
        panic!()
    };
    assert_eq!(m.header.stamp_ns, ns(1700000003, 1));
    assert_eq!(m.header.frame_id, "dvl_link");
    assert_eq!(m.linear, [0.0029, 0.0001, -0.0002]);
    assert_eq!(m.angular, [0.0, 0.0, 0.015]);
    let cov: Vec<f64> = (0..36).map(|i| i as f64 * 0.001).collect();
    assert_eq!(m.covariance.to_vec(), cov);

    check_joint_state(&one("/laser/joint_states").msg);

    let Message::Pose(m) = &one("/ground_truth/pose").msg else {
        panic!()
    };
    assert_eq!(m.header.stamp_ns, ns(1700000005, 0));
    assert_eq!(m.header.frame_id, "world");
    assert_eq!(m.position, [1.5, -0.25, -0.375]);
    assert_eq!(m.orientation, [0.0, 0.0, 0.3826834324, 0.9238795325]);

    check_camera_info(&one("/camera/camera_info").msg);
}

#[test]
fn big_endian_messages_from_the_python_cdr_writer() {
    let t = by_topic();
    check_imu(&t["/be/imu"][0].msg);
    check_dvl(&t["/be/dvl"][0].msg);
    check_joint_state(&t["/be/joint_states"][0].msg);
    check_camera_info(&t["/be/camera_info"][0].msg);
}

#[test]
fn python_decodes_what_uwsld_writes() {
    // The reverse direction needs python3 with mcap-ros2-support; skipped where it is missing.
    let have = std::process::Command::new("python3")
        .args(["-c", "import mcap_ros2"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        eprintln!("skipped: python3 with mcap-ros2-support is not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/make_python_log.py");
    for big_endian in [false, true] {
        let path = dir.path().join(format!("uwsld_{big_endian}.mcap"));
        samples::write_log(&path, 2, big_endian, 1 << 20);
        let out = std::process::Command::new("python3")
            .arg(&script)
            .arg("--check")
            .arg(&path)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("16 messages decoded"), "{stdout}");
        // Spot checks of values the Python decoder saw.
        assert!(stdout.contains("sound_speed=1500.5"), "{stdout}");
        assert!(stdout.contains("distortion_model=plumb_bob"), "{stdout}");
        assert!(
            stdout.contains("name=['laser_servo', 'unused_joint_é']"),
            "{stdout}"
        );
        assert!(stdout.contains("roi=RegionOfInterest(x_offset=10, y_offset=20, height=30, width=40, do_rectify=True)"), "{stdout}");
    }
}
