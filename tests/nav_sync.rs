//! Time sync: decoding, ordering, duplicates, gaps, interpolation and stamp matching.
use nalgebra::{UnitQuaternion, Vector3};
use uwsld::log::{Header, ImuMsg, Message, TwistCovMsg};
use uwsld::nav::sync::{dvl_from_messages, imu_from_messages, match_stamps, PoseTrack};
use uwsld::nav::Pose;

fn imu(stamp_ns: i64, gx: f64) -> Message {
    Message::Imu(ImuMsg {
        header: Header {
            stamp_ns,
            frame_id: "imu".into(),
        },
        orientation: [0.0, 0.0, 0.0, 1.0],
        orientation_covariance: [0.0; 9],
        angular_velocity: [gx, 0.0, 0.0],
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: [0.0, 0.0, 9.81],
        linear_acceleration_covariance: [0.0; 9],
    })
}

#[test]
fn imu_nan_skipped_backwards_sorted_duplicates_dropped_gaps_found() {
    let ms = 1_000_000i64;
    let mut msgs: Vec<Message> = (0..100).map(|i| imu(i * 5 * ms, i as f64)).collect();
    msgs.swap(10, 11); // one pair backwards
    msgs.push(imu(20 * 5 * ms, -1.0)); // repeats stamp 20, arrives last
    msgs.push(imu(101 * 5 * ms, f64::NAN));
    msgs.push(imu(102 * 5 * ms, f64::INFINITY));
    msgs.push(imu(200 * 5 * ms, 200.0)); // a gap of 101 intervals
    let (s, r) = imu_from_messages(&msgs, "/imu");
    assert_eq!(r.invalid, 2);
    assert_eq!(r.duplicates, 1);
    assert_eq!(r.out_of_order, 2); // the swapped one and the late repeat
    assert_eq!(s.len(), 101);
    assert!(s.windows(2).all(|w| w[0].stamp_ns < w[1].stamp_ns));
    assert_eq!(s[20].gyro.x, 20.0, "the first of a repeated stamp is kept");
    assert!((r.rate_hz - 200.0).abs() < 1e-9);
    assert_eq!(r.gaps, vec![(99 * 5 * ms, 200 * 5 * ms)]);
    assert!(r.jitter_s > 0.0);
}

#[test]
fn dvl_invalid_pings_are_kept_as_invalid() {
    let tw = |stamp_ns: i64, vx: f64, c0: f64| {
        let mut covariance = [0.0; 36];
        covariance[0] = c0;
        Message::TwistCov(TwistCovMsg {
            header: Header {
                stamp_ns,
                frame_id: "dvl".into(),
            },
            linear: [vx, 0.0, 0.0],
            angular: [0.0; 3],
            covariance,
        })
    };
    let msgs = vec![
        tw(0, 0.1, 4e-6),
        tw(200, f64::NAN, 1e-6),
        tw(400, 0.1, -1.0),
        tw(600, 0.1, 0.0),
    ];
    let (s, r) = dvl_from_messages(&msgs, "/dvl");
    assert_eq!(r.invalid, 2);
    assert_eq!(s.len(), 4);
    assert!((s[0].sigma_m_s.unwrap() - 2e-3).abs() < 1e-12);
    assert!(s[1].velocity.is_none() && s[2].velocity.is_none());
    assert_eq!(s[3].sigma_m_s, None, "zero covariance reports no σ");
}

#[test]
fn pose_track_interpolates_linearly_and_by_slerp() {
    let q0 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2);
    let q1 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.6);
    let track = PoseTrack::new(vec![
        Pose {
            stamp_ns: 2000,
            position: Vector3::new(2.0, 0.0, 0.0),
            orientation: q1,
            velocity: Vector3::new(1.0, 0.0, 0.0),
        },
        Pose {
            stamp_ns: 1000,
            position: Vector3::new(1.0, 0.0, 0.0),
            orientation: q0,
            velocity: Vector3::zeros(),
        },
    ]);
    let p = track.at(1250).unwrap();
    assert!((p.position.x - 1.25).abs() < 1e-12);
    assert!((p.velocity.x - 0.25).abs() < 1e-12);
    assert!((p.orientation.euler_angles().2 - 0.3).abs() < 1e-12);
    assert!(track.at(999).is_none() && track.at(2001).is_none());
    assert_eq!(track.at(2000).unwrap().position.x, 2.0);
    assert_eq!(track.span_ns(), Some((1000, 2000)));
}

#[test]
fn match_stamps_takes_the_nearest_within_the_threshold() {
    let reference = [100, 0, 200, 300];
    let m = match_stamps(&[-5, 49, 51, 160, 420, 250], &reference, 40);
    assert_eq!(m, vec![Some(1), None, None, Some(2), None, None]);
    let m = match_stamps(&[149, 151, 250], &reference, 60);
    assert_eq!(
        m,
        vec![Some(0), Some(2), Some(2)],
        "ties go to the earlier stamp"
    );
}
