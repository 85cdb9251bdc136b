//! Throughput benchmark (`cargo bench --bench throughput`): stripe extraction at 2048×1536 mono8
//! and `reconstruct` end to end, each beside one plain pass over the same image bytes measured
//! in the same run, so the ratio says how close to memory speed each stage runs.
use std::hint::black_box;
use std::time::Instant;
use uwsld::log::{decode_gray, Header, ImageMsg, Message};
use uwsld::pipeline::{reconstruct, ReconstructConfig};
use uwsld::scan::{extract_stripe, StripeConfig};

/// A 2048×1536 mono8 frame: textured background and a Gaussian stripe whose row wanders.
fn synthetic_frame(w: usize, h: usize, seed: u32) -> Message {
    let mut data = vec![0u8; w * h];
    let mut state = seed.wrapping_mul(2654435761).max(1);
    for r in 0..h {
        for c in 0..w {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            let texture = 30.0
                + 20.0 * ((c as f64 * 0.05).sin() * (r as f64 * 0.07).cos())
                + (state % 7) as f64;
            let centre = h as f64 * 0.5 + 80.0 * (c as f64 * 0.004 + seed as f64).sin();
            let stripe = 170.0 * (-((r as f64 - centre).powi(2)) / (2.0 * 1.6 * 1.6)).exp();
            data[r * w + c] = (texture + stripe).min(255.0) as u8;
        }
    }
    Message::Image(ImageMsg {
        header: Header {
            stamp_ns: seed as i64,
            frame_id: "camera".into(),
        },
        height: h as u32,
        width: w as u32,
        encoding: "mono8".into(),
        is_bigendian: false,
        step: w as u32,
        data,
    })
}

fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    let start = Instant::now();
    for _ in 0..reps {
        black_box(f());
    }
    start.elapsed().as_secs_f64() / reps as f64
}

fn main() {
    let (w, h) = (2048, 1536);
    let frames: Vec<Message> = (0..4).map(|i| synthetic_frame(w, h, i)).collect();
    let cfg = StripeConfig::default();
    let reps = 10;
    let mut k = 0;
    let plain = time(reps * frames.len(), || {
        k = (k + 1) % frames.len();
        let Message::Image(img) = &frames[k] else {
            unreachable!()
        };
        img.data.iter().map(|&b| b as u64).sum::<u64>()
    });
    let decode = time(reps * frames.len(), || {
        k = (k + 1) % frames.len();
        decode_gray(&frames[k]).map(|f| f.pixels.len()).unwrap_or(0)
    });
    let grays: Vec<_> = frames
        .iter()
        .map(|m| decode_gray(m).expect("synthetic frame decodes"))
        .collect();
    let stripe = time(reps * frames.len(), || {
        k = (k + 1) % grays.len();
        extract_stripe(&grays[k], &cfg).0.len()
    });
    println!("stripe extraction, {w}x{h} mono8, one core:");
    println!(
        "  plain pass over the bytes  {:>8.2} ms/frame  {:>8.1} frames/s",
        plain * 1e3,
        1.0 / plain
    );
    println!(
        "  decode to gray             {:>8.2} ms/frame  {:>8.1} frames/s",
        decode * 1e3,
        1.0 / decode
    );
    println!(
        "  stripe extraction          {:>8.2} ms/frame  {:>8.1} frames/s  ({:.1}x the plain pass)",
        stripe * 1e3,
        1.0 / stripe,
        stripe / plain
    );
    println!(
        "  decode + extraction        {:>8.2} ms/frame  {:>8.1} frames/s",
        (decode + stripe) * 1e3,
        1.0 / (decode + stripe)
    );

    // End to end on the simulator's demo scenario.
    let dir = std::env::temp_dir().join(format!("uwsld-bench-{}", std::process::id()));
    let opts = uwsld::sim::SimOptions {
        scenario: "demo".into(),
        seed: 7,
        width: None,
        height: None,
        fps: None,
        speed_m_s: None,
    };
    let summary = uwsld::sim::simulate(&opts, &dir, &mut |_, _| {}).expect("simulate demo");
    let log = dir.join("log.mcap");
    let reader = uwsld::log::LogReader::open(&log).expect("open log");
    let camera = reader
        .find_topic(uwsld::log::MessageKind::Image, None)
        .expect("topic lookup")
        .expect("camera topic")
        .topic
        .clone();
    let t = Instant::now();
    let mut bytes = 0u64;
    let mut n = 0usize;
    for item in reader.messages(&[camera.as_str()]).flatten() {
        if let Message::Image(img) = &item.msg {
            bytes += img.data.iter().map(|&b| b as u64).sum::<u64>();
            n += 1;
        }
    }
    black_box(bytes);
    let plain_log = t.elapsed().as_secs_f64();
    let truth = uwsld::sim::Truth::load(&dir.join("truth.json")).expect("truth");
    let cfg = ReconstructConfig {
        calib: Some(dir.join("truth_calib.json")),
        out_dir: dir.join("out"),
        speed_m_s: truth.motion.speed_m_s,
        ..ReconstructConfig::default()
    };
    let t = Instant::now();
    let out = reconstruct(&log, &cfg, &mut |_| {}).expect("reconstruct");
    let rec = t.elapsed().as_secs_f64();
    println!(
        "reconstruct end to end, demo scenario ({} frames, {}x{}), {} threads:",
        summary.frames,
        out.report.calibration.camera.width,
        out.report.calibration.camera.height,
        rayon::current_num_threads()
    );
    println!(
        "  plain pass over the log's image bytes  {:>8.3} s  {:>8.1} frames/s",
        plain_log,
        n as f64 / plain_log
    );
    println!("  reconstruct                            {:>8.3} s  {:>8.1} frames/s  ({:.1}x the plain pass)", rec, n as f64 / rec, rec / plain_log);
    let _ = std::fs::remove_dir_all(&dir);
}
