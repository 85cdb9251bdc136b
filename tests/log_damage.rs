#[path = "support/log_samples.rs"]
mod samples;

use samples::*;
use uwsld::log::*;

/// Deterministic xorshift, so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

/// Reads everything a damaged log offers; must never panic.
fn drain(path: &std::path::Path) -> Option<(Vec<LogItem>, Vec<String>)> {
    let r = LogReader::open(path).ok()?;
    let _ = r.topics();
    let _ = r.find_topic(MessageKind::Image, None);
    let mut ok = Vec::new();
    let mut errs = Vec::new();
    for item in r.messages(&[]) {
        match item {
            Ok(i) => {
                if matches!(i.msg, Message::Image(_) | Message::CompressedImage(_)) {
                    let _ = decode_gray(&i.msg);
                }
                ok.push(i);
            }
            Err(e) => errs.push(e.to_string()),
        }
    }
    let _ = r.summary();
    Some((ok, errs))
}

#[test]
fn truncated_logs_yield_complete_messages_then_one_error() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.mcap");
    // Small chunks: many chunk boundaries to cut between.
    let written = write_log(&full, 12, false, 1500);
    let bytes = std::fs::read(&full).unwrap();
    let cut_path = dir.path().join("cut.mcap");
    let mut saw_partial = false;
    let mut cuts: Vec<usize> = (0..bytes.len()).step_by(97).collect();
    cuts.extend([8, 9, bytes.len() / 2, bytes.len() - 1]);
    for cut in cuts {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let Some((ok, errs)) = drain(&cut_path) else {
            assert!(cut < 8, "a file with the magic opens (cut {cut})");
            continue;
        };
        // Delivered messages are exactly the first ones written.
        for (got, want) in ok.iter().zip(&written) {
            assert_eq!(
                (&got.topic, got.log_time_ns, &got.msg),
                (&want.0, want.1, &want.2)
            );
        }
        if ok.len() < written.len() {
            assert_eq!(errs.len(), 1, "cut {cut}: {errs:?}");
            assert!(errs[0].contains("byte offset"), "{}", errs[0]);
            assert!(
                errs[0].contains(&format!("after {} messages", ok.len())),
                "{}",
                errs[0]
            );
            if !ok.is_empty() {
                saw_partial = true;
            }
        } else {
            assert!(errs.len() <= 1, "cut {cut}: {errs:?}");
        }
        let r = LogReader::open(&cut_path).unwrap();
        if ok.len() < written.len() {
            assert!(r.damage().is_some());
            assert!(r.summary().unwrap().damage.is_some());
        }
    }
    assert!(saw_partial, "some cut must fall between chunks");
}

#[test]
fn random_byte_flips_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.mcap");
    write_log(&full, 4, true, 800);
    let bytes = std::fs::read(&full).unwrap();
    let path = dir.path().join("flipped.mcap");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for _ in 0..300 {
        let mut b = bytes.clone();
        let flips = 1 + rng.next() % 4;
        for _ in 0..flips {
            let at = (rng.next() % b.len() as u64) as usize;
            b[at] ^= 1 << (rng.next() % 8);
        }
        std::fs::write(&path, &b).unwrap();
        let _ = drain(&path);
    }
}

#[test]
fn uncompressed_corrupt_payloads_decode_to_errors() {
    // Chunk CRCs hide payload damage from the decoder; flip bytes inside the CDR itself.
    for (_, msg) in one_of_each(2) {
        let bytes = uwsld::log::cdr::encode(&msg, false).unwrap();
        let mut rng = Rng(msg.header().stamp_ns as u64 | 1);
        for _ in 0..200 {
            let mut b = bytes.clone();
            let at = (rng.next() % b.len() as u64) as usize;
            b[at] = rng.next() as u8;
            if let Ok(m) = uwsld::log::cdr::decode(msg.kind(), &b) {
                let _ = decode_gray(&m);
            }
        }
    }
}

/// A log without chunks (messages straight in the data section), written with the mcap crate.
fn write_unchunked(path: &std::path::Path, rounds: i64) -> Vec<(String, i64, Message)> {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .use_chunks(false)
        .create(file)
        .unwrap();
    let mut ids = std::collections::HashMap::new();
    let mut out = Vec::new();
    for i in 0..rounds {
        for (k, (topic, msg)) in one_of_each(i).into_iter().enumerate() {
            let kind = msg.kind();
            let id = *ids.entry(topic).or_insert_with(|| {
                let def = uwsld::log::schema::definition(kind);
                let s = w
                    .add_schema(kind.ros_type(), "ros2msg", def.as_bytes())
                    .unwrap();
                w.add_channel(s, topic, "cdr", &Default::default()).unwrap()
            });
            let t = 5_000 + i * 100 + k as i64;
            let data = uwsld::log::cdr::encode(&msg, i % 2 == 1).unwrap();
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: 0,
                log_time: t as u64,
                publish_time: t as u64,
            };
            w.write_to_known_channel(&header, &data).unwrap();
            out.push((topic.to_string(), t, msg));
        }
    }
    w.finish().unwrap();
    out
}

#[test]
fn unchunked_logs_read_whole_and_truncated() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("loose.mcap");
    let written = write_unchunked(&full, 5);
    let (ok, errs) = drain(&full).unwrap();
    assert!(errs.is_empty(), "{errs:?}");
    let got: Vec<_> = ok
        .into_iter()
        .map(|i| (i.topic, i.log_time_ns, i.msg))
        .collect();
    assert_eq!(got, written);

    let bytes = std::fs::read(&full).unwrap();
    let cut_path = dir.path().join("cut.mcap");
    for cut in (8..bytes.len()).step_by(61) {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let (ok, errs) = drain(&cut_path).unwrap();
        for (got, want) in ok.iter().zip(&written) {
            assert_eq!((&got.topic, &got.msg), (&want.0, &want.2));
        }
        if ok.len() < written.len() {
            assert_eq!(errs.len(), 1, "cut {cut}: {errs:?}");
        }
    }
}

#[test]
fn random_byte_flips_in_an_unchunked_log_never_panic() {
    // No chunk CRC here: damaged CDR payloads reach the decoder.
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("loose.mcap");
    write_unchunked(&full, 3);
    let bytes = std::fs::read(&full).unwrap();
    let path = dir.path().join("flipped.mcap");
    let mut rng = Rng(0x0123_4567_89AB_CDEF);
    for _ in 0..300 {
        let mut b = bytes.clone();
        for _ in 0..1 + rng.next() % 3 {
            let at = (rng.next() % b.len() as u64) as usize;
            b[at] = rng.next() as u8;
        }
        if rng.next() % 4 == 0 {
            b.truncate((rng.next() % b.len() as u64) as usize);
        }
        std::fs::write(&path, &b).unwrap();
        let _ = drain(&path);
    }
}
