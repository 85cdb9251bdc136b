//! Image-aided odometry cost (`cargo bench --bench visual`): ms per keyframe and per tracked
//! frame at 640×480 on one thread, on frames of simulated pipeline A (10 fps, 10 mm/s), with
//! and without a motion prior. Prints markdown. Each figure is the fastest of several batches:
//! the machine is shared, and a batch slowed by another process says nothing about the code.
use nalgebra::Isometry3;
use std::hint::black_box;
use std::time::Instant;
use uwsld::camera::CameraModel;
use uwsld::log::GrayFrame;
use uwsld::nav::visual::{track, Keyframe, VisualConfig};
use uwsld::scan::{extract_stripe, StripeConfig};
use uwsld::sim::render::{t_base_camera, Renderer};
use uwsld::sim::{plan, sensors, true_calibration, SimOptions};

fn main() {
    let opts = SimOptions {
        width: Some(640),
        height: Some(480),
        fps: Some(10.0),
        speed_m_s: Some(0.01),
        ..SimOptions::default()
    };
    let p = plan(&opts).expect("plan");
    let calib = true_calibration(&p);
    let camera = CameraModel::from_calib(&calib.camera);
    let plane = calib.laser.as_ref().expect("laser").plane;
    let renderer = Renderer::new(&p.cfg, p.cam.clone(), &p.scene);
    let times = sensors::camera_times(&p.cfg.camera, p.t_first, p.frames, p.seed);
    let t_bc = t_base_camera(&p.cfg);
    let shot = |i: usize| {
        let (t, stamp) = times[i];
        let data = renderer.render(&p.traj.pose(t), p.seed, i as u64);
        let frame = GrayFrame {
            stamp_ns: stamp,
            width: p.cam.width,
            height: p.cam.height,
            pixels: data.iter().map(|&v| v as f32).collect(),
            saturation: 255.0,
        };
        let (stripe, _) = extract_stripe(&frame, &StripeConfig::default());
        (frame, stripe, p.traj.pose(t) * t_bc)
    };
    let cfg = VisualConfig::default();
    let starts = [p.frames / 4, p.frames / 2, 3 * p.frames / 4];
    let gap = 10;
    let pairs: Vec<_> = starts.iter().map(|&i| (shot(i), shot(i + gap))).collect();
    // One thread: the pipeline runs frames in parallel, each on one core.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    pool.install(|| {
        let (batches, reps) = (5, 10);
        let fastest_ms = |run: &dyn Fn()| {
            (0..batches)
                .map(|_| {
                    let t0 = Instant::now();
                    for _ in 0..reps {
                        run();
                    }
                    t0.elapsed().as_secs_f64() * 1e3 / (reps * pairs.len()) as f64
                })
                .fold(f64::INFINITY, f64::min)
        };
        let key_ms = fastest_ms(&|| {
            for ((f, s, _), _) in &pairs {
                black_box(Keyframe::new(f, s, &camera, &plane, &cfg).expect("keyframe"));
            }
        });
        let keys: Vec<_> = pairs
            .iter()
            .map(|((f, s, _), _)| Keyframe::new(f, s, &camera, &plane, &cfg).expect("keyframe"))
            .collect();
        let row = |label: &str, with_prior: bool| {
            let ms = fastest_ms(&|| {
                for (key, ((_, _, pa), (f, s, pb))) in keys.iter().zip(&pairs) {
                    let prior: Isometry3<f64> = pa.inverse() * pb;
                    let prior = with_prior.then_some(&prior);
                    black_box(track(key, f, s, &camera, prior, &cfg).expect("track"));
                }
            });
            println!("| track {label} | {ms:.2} |");
        };
        println!("| 640×480, one thread | ms |\n|---|---|");
        println!(
            "| keyframe ({} patches) | {key_ms:.2} |",
            keys.iter().map(|k| k.patch_count()).sum::<usize>() / keys.len()
        );
        row("with prior (10 frames apart)", true);
        row("without prior (10 frames apart)", false);
    });
}
