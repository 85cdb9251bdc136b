#[path = "support/log_samples.rs"]
mod samples;

use samples::*;
use uwsld::log::*;

fn collect(r: &LogReader, topics: &[&str]) -> Vec<(String, i64, Message)> {
    r.messages(topics)
        .map(|i| i.unwrap())
        .map(|i| (i.topic, i.log_time_ns, i.msg))
        .collect()
}

#[test]
fn every_type_round_trips_in_both_endiannesses() {
    let dir = tempfile::tempdir().unwrap();
    for big_endian in [false, true] {
        let path = dir.path().join(format!("rt_{big_endian}.mcap"));
        let written = write_log(&path, 3, big_endian, LogWriter::DEFAULT_CHUNK_SIZE);
        let r = LogReader::open(&path).unwrap();
        assert!(r.used_summary(), "a clean log is read through its summary");
        assert!(r.damage().is_none());
        assert_eq!(r.topics().len(), 8);
        assert_eq!(r.message_count(), 24);
        for t in r.topics() {
            assert_eq!(t.message_count, 3, "{}", t.topic);
            let kind = t.kind.expect("every written type is known");
            assert_eq!(t.type_name, kind.ros_type());
            assert_eq!(t.message_encoding, "cdr");
            assert!(t.first_log_time_ns.unwrap() < t.last_log_time_ns.unwrap());
        }
        assert_eq!(collect(&r, &[]), written);
        // A topic subset keeps log-time order and drops the rest.
        let imu: Vec<_> = written
            .iter()
            .filter(|w| w.0 == "/imu/data")
            .cloned()
            .collect();
        assert_eq!(collect(&r, &["/imu/data"]), imu);
    }
}

#[test]
fn cdr_encapsulation_and_alignment() {
    let msg = Message::Pose(PoseStampedMsg {
        header: header(5_000_000_007, "world"),
        position: [1.0, 2.0, 3.0],
        orientation: [0.0, 0.0, 0.0, 1.0],
    });
    for (be, id) in [(false, [0u8, 1]), (true, [0u8, 0])] {
        let bytes = uwsld::log::cdr::encode(&msg, be).unwrap();
        assert_eq!(bytes[..2], id);
        // sec, nanosec, frame_id (4 + "world\0"), pad to 8 after the encapsulation, 7 f64.
        assert_eq!(bytes.len(), 4 + 24 + 56);
        let f0: [u8; 8] = bytes[28..36].try_into().unwrap();
        let x = if be {
            f64::from_be_bytes(f0)
        } else {
            f64::from_le_bytes(f0)
        };
        assert_eq!(x, 1.0);
        let len: [u8; 4] = bytes[12..16].try_into().unwrap();
        let len = if be {
            u32::from_be_bytes(len)
        } else {
            u32::from_le_bytes(len)
        };
        assert_eq!(len, 6, "string length counts the NUL");
        assert_eq!(
            uwsld::log::cdr::decode(MessageKind::PoseStamped, &bytes).unwrap(),
            msg
        );
    }
}

#[test]
fn cdr_decode_rejects_bad_payloads_without_panicking() {
    for (_, msg) in one_of_each(1) {
        let bytes = uwsld::log::cdr::encode(&msg, false).unwrap();
        for cut in 0..bytes.len() {
            // Some cuts only drop trailing padding; any result is fine, a panic is not.
            let _ = uwsld::log::cdr::decode(msg.kind(), &bytes[..cut]);
        }
        let mut huge = bytes.clone();
        // A string length near u32::MAX must be refused, not allocated.
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(uwsld::log::cdr::decode(msg.kind(), &huge).is_err());
    }
    assert!(uwsld::log::cdr::decode(MessageKind::Imu, &[0, 2, 0, 0]).is_err());
}

#[test]
fn zero_header_stamp_falls_back_to_log_time() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("zero.mcap");
    let mut w = LogWriter::create(&path, WriterOptions::default()).unwrap();
    let id = w.add_topic("/servo", MessageKind::JointState).unwrap();
    let mut m = JointStateMsg {
        header: header(0, ""),
        name: vec!["a".into()],
        position: vec![0.5],
        velocity: vec![],
        effort: vec![],
    };
    w.write(id, 42_000, &Message::JointState(m.clone()))
        .unwrap();
    m.header.stamp_ns = 7;
    w.write(id, 43_000, &Message::JointState(m)).unwrap();
    w.finish().unwrap();
    let r = LogReader::open(&path).unwrap();
    let items: Vec<LogItem> = r.messages(&[]).map(|i| i.unwrap()).collect();
    assert_eq!(items[0].stamp_ns, 42_000);
    assert_eq!(items[0].msg.header().stamp_ns, 42_000);
    assert_eq!(items[1].stamp_ns, 7);
}

#[test]
fn output_is_deterministic_and_drop_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    write_log(&a, 4, false, 2000);
    write_log(&b, 4, false, 2000);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());

    let c = dir.path().join("c.mcap");
    {
        let mut w = LogWriter::create(&c, WriterOptions::default()).unwrap();
        let id = w.add_topic("/imu", MessageKind::Imu).unwrap();
        let (_, m) = one_of_each(0).swap_remove(2);
        w.write(id, 1, &m).unwrap();
    }
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!left.iter().any(|n| n.starts_with("c.mcap")), "{left:?}");
}

#[test]
fn writer_rejects_wrong_kind_and_bad_fixed_arrays() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = LogWriter::create(dir.path().join("x.mcap"), WriterOptions::default()).unwrap();
    let id = w.add_topic("/imu", MessageKind::Imu).unwrap();
    let each = one_of_each(0);
    assert!(w.write(id, 1, &each[0].1).is_err());
    let dvl_id = w.add_topic("/dvl", MessageKind::Dvl).unwrap();
    let Message::Dvl(mut d) = each[3].1.clone() else {
        panic!()
    };
    d.range_covariance = vec![0.0; 16];
    assert!(w.write(dvl_id, 1, &Message::Dvl(d)).is_err());
    assert!(w.write(id, -5, &each[2].1).is_err());
}

#[test]
fn messages_come_in_log_time_order_across_overlapping_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("order.mcap");
    let mut w = LogWriter::create_with_chunk_size(&path, WriterOptions::default(), 300).unwrap();
    let id = w.add_topic("/servo", MessageKind::JointState).unwrap();
    // Written out of order, so consecutive chunks overlap in time.
    let times: Vec<i64> = (0..60).map(|i| (i * 37 % 60) * 1000 + 1).collect();
    for &t in &times {
        let m = JointStateMsg {
            header: header(t, ""),
            name: vec!["s".into()],
            position: vec![t as f64],
            velocity: vec![],
            effort: vec![],
        };
        w.write(id, t, &Message::JointState(m)).unwrap();
    }
    w.finish().unwrap();
    let r = LogReader::open(&path).unwrap();
    let got: Vec<i64> = r.messages(&[]).map(|i| i.unwrap().log_time_ns).collect();
    let mut sorted = times.clone();
    sorted.sort();
    assert_eq!(got, sorted);
}

#[test]
fn rosbag2_directory_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("dive_01");
    std::fs::create_dir(&bag).unwrap();
    write_log(&bag.join("dive_01_0.mcap"), 1, false, 1 << 20);
    let r = LogReader::open(&bag).unwrap();
    assert_eq!(r.message_count(), 8);
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths:\n    - dive_01_0.mcap\n  duration:\n    nanoseconds: 1\n",
    )
    .unwrap();
    write_log(&bag.join("other.mcap"), 2, false, 1 << 20);
    let r = LogReader::open(&bag).unwrap();
    assert_eq!(r.message_count(), 8, "metadata.yaml names the file");
    std::fs::remove_file(bag.join("metadata.yaml")).unwrap();
    assert!(
        LogReader::open(&bag).is_err(),
        "two .mcap files, none named"
    );
}

#[test]
fn not_an_mcap_and_empty_logs() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    std::fs::write(&p, b"this is not an mcap file at all, just some text").unwrap();
    let e = LogReader::open(&p).unwrap_err().to_string();
    assert!(
        e.contains("not an MCAP file") && e.contains("x.mcap"),
        "{e}"
    );
    assert_eq!(LogReader::open(&p).unwrap_err().exit_code(), 2);
    std::fs::write(&p, b"").unwrap();
    assert!(LogReader::open(&p)
        .unwrap_err()
        .to_string()
        .contains("not an MCAP"));
    assert!(LogReader::open(dir.path().join("missing.mcap")).is_err());

    let empty = dir.path().join("empty.mcap");
    LogWriter::create(&empty, WriterOptions::default())
        .unwrap()
        .finish()
        .unwrap();
    let r = LogReader::open(&empty).unwrap();
    assert!(r.is_empty());
    assert!(r.topics().is_empty());
    assert_eq!(r.messages(&[]).count(), 0);

    let silent = dir.path().join("silent.mcap");
    let mut w = LogWriter::create(&silent, WriterOptions::default()).unwrap();
    w.add_topic("/imu", MessageKind::Imu).unwrap();
    w.finish().unwrap();
    let r = LogReader::open(&silent).unwrap();
    assert!(r.is_empty());
    assert_eq!(r.topics().len(), 1);
    assert_eq!(r.topics()[0].message_count, 0);
    let s = r.summary().unwrap();
    assert_eq!(s.message_count, 0);
}

#[test]
fn ambiguous_image_topics_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two_cams.mcap");
    let mut w = LogWriter::create(&path, WriterOptions::default()).unwrap();
    let each = one_of_each(0);
    for topic in ["/cam_left/image", "/cam_right/image"] {
        let id = w.add_topic(topic, MessageKind::Image).unwrap();
        w.write(id, 10, &each[0].1).unwrap();
    }
    let id = w.add_topic("/imu", MessageKind::Imu).unwrap();
    w.write(id, 11, &each[2].1).unwrap();
    w.finish().unwrap();
    let r = LogReader::open(&path).unwrap();

    let e = r
        .find_topic(MessageKind::Image, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/cam_left/image")
            && e.contains("/cam_right/image")
            && e.contains("--topic-camera"),
        "{e}"
    );
    let e = r
        .find_topic_of(
            &[MessageKind::Image, MessageKind::CompressedImage],
            None,
            "--camera",
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("--camera"), "{e}");
    let t = r
        .find_topic(MessageKind::Image, Some("/cam_right/image"))
        .unwrap()
        .unwrap();
    assert_eq!(t.topic, "/cam_right/image");
    let e = r
        .find_topic(MessageKind::Image, Some("/nope"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nope") && e.contains("/imu"), "{e}");
    let e = r
        .find_topic(MessageKind::Image, Some("/imu"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/imu") && e.contains("sensor_msgs/msg/Image"),
        "{e}"
    );
    assert_eq!(
        r.find_topic(MessageKind::Imu, None).unwrap().unwrap().topic,
        "/imu"
    );
    assert!(r.find_topic(MessageKind::Dvl, None).unwrap().is_none());
    let first = r.messages(&["/missing"]).next().unwrap();
    assert!(first.is_err());
}

#[test]
fn summary_reports_rates_gaps_and_stamp_anomalies() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gaps.mcap");
    let mut w = LogWriter::create(&path, WriterOptions::default()).unwrap();
    let id = w.add_topic("/imu", MessageKind::Imu).unwrap();
    let (_, proto) = one_of_each(0).swap_remove(2);
    let Message::Imu(proto) = proto else { panic!() };
    // 100 Hz for 1 s, a 0.5 s hole, a duplicate and an out-of-order stamp.
    let mut stamps: Vec<i64> = (0..100).map(|i| 1_000_000_000 + i * 10_000_000).collect();
    stamps.extend((0..50).map(|i| 2_500_000_000 + i * 10_000_000));
    stamps.push(*stamps.last().unwrap());
    stamps.push(stamps[stamps.len() - 3]);
    for (k, s) in stamps.iter().enumerate() {
        let mut m = proto.clone();
        m.header.stamp_ns = *s;
        w.write(id, 5_000_000_000 + k as i64 * 1000, &Message::Imu(m))
            .unwrap();
    }
    w.finish().unwrap();
    let s = LogReader::open(&path).unwrap().summary().unwrap();
    assert_eq!(s.message_count, stamps.len() as u64);
    let t = &s.topics[0];
    assert_eq!(t.count, 152);
    assert!((t.median_period_s.unwrap() - 0.01).abs() < 1e-9);
    assert_eq!(t.gap_count, 1);
    assert_eq!(t.largest_gaps[0].start_ns, 1_990_000_000);
    assert!((t.largest_gaps[0].length_s - 0.51).abs() < 1e-9);
    assert!((t.max_gap_s.unwrap() - 0.51).abs() < 1e-9);
    assert_eq!(t.duplicates, 1);
    assert_eq!(t.out_of_order, 1);
    assert!((s.duration_s - 1.99).abs() < 1e-9);
    assert!(s.damage.is_none());
    let json = serde_json::to_string(&s).unwrap();
    assert!(json.contains("\"largest_gaps\""));
    let text = s.to_text();
    assert!(
        text.contains("/imu") && text.contains("gap of 0.510 s"),
        "{text}"
    );
    assert!(
        text.contains("1 stamps out of order, 1 duplicated"),
        "{text}"
    );
}

#[test]
fn unknown_types_are_listed_but_skipped_and_bad_payloads_name_their_message() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mixed.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(file)
        .unwrap();
    let s = w
        .add_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        .unwrap();
    let strings = w
        .add_channel(s, "/chatter", "cdr", &Default::default())
        .unwrap();
    let def = uwsld::log::schema::definition(MessageKind::Imu);
    let s = w
        .add_schema("sensor_msgs/msg/Imu", "ros2msg", def.as_bytes())
        .unwrap();
    let imu = w
        .add_channel(s, "/imu", "cdr", &Default::default())
        .unwrap();
    let (_, good) = one_of_each(0).swap_remove(2);
    let good = uwsld::log::cdr::encode(&good, false).unwrap();
    let put = |w: &mut mcap::Writer<_>, ch, t: u64, data: &[u8]| {
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&h, data).unwrap();
    };
    put(&mut w, strings, 1, &[0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0]);
    put(&mut w, imu, 2, &good);
    put(&mut w, imu, 3, &good[..40]);
    put(&mut w, imu, 4, &good);
    w.finish().unwrap();
    drop(w);

    let r = LogReader::open(&path).unwrap();
    let chatter = r.topics().iter().find(|t| t.topic == "/chatter").unwrap();
    assert_eq!(chatter.kind, None);
    assert_eq!(chatter.type_name, "std_msgs/msg/String");
    assert_eq!(chatter.message_count, 1);
    let items: Vec<_> = r.messages(&[]).collect();
    assert_eq!(items.len(), 3, "the String message is skipped");
    assert!(items[0].is_ok() && items[2].is_ok());
    let e = items[1].as_ref().unwrap_err().to_string();
    assert!(
        e.contains("/imu") && e.contains("sensor_msgs/msg/Imu") && e.contains("log time 3"),
        "{e}"
    );
    let s = r.summary().unwrap();
    let chatter = s.topics.iter().find(|t| t.topic == "/chatter").unwrap();
    assert_eq!((chatter.count, chatter.decoded), (1, false));
}

#[test]
fn reader_and_streams_can_cross_threads() {
    fn send<T: Send>(_: &T) {}
    fn sync<T: Sync>(_: &T) {}
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    write_log(&path, 1, false, 1 << 20);
    let r = LogReader::open(&path).unwrap();
    sync(&r);
    send(&r);
    let it = r.messages(&[]);
    send(&it);
    let n = std::thread::scope(|s| s.spawn(move || it.count()).join().unwrap());
    assert_eq!(n, 8);
}
