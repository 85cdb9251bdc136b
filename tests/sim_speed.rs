//! Render cost per frame (ignored in normal runs; prints CPU time of this thread):
//! `SIM_WIDTH=640 SIM_HEIGHT=480 cargo test --release --test sim_speed -- --ignored --nocapture`
use uwsld::sim::render::Renderer;
use uwsld::sim::{plan, SimOptions};

/// CPU time of the calling thread (Linux), so other load on the machine does not count.
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

#[test]
#[ignore]
fn render_cost_per_frame() {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse().ok());
    let opts = SimOptions {
        scenario: std::env::var("SIM_SCENARIO").unwrap_or_else(|_| "demo".into()),
        seed: 1,
        width: env("SIM_WIDTH").or(Some(640)),
        height: env("SIM_HEIGHT").or(Some(480)),
        fps: None,
        speed_m_s: None,
    };
    let p = plan(&opts).unwrap();
    let t0 = std::time::Instant::now();
    let mut r = Renderer::new(&p.cfg, p.cam.clone(), &p.scene);
    let x0 = p.traj.position(0.0).x;
    let x1 = p.traj.position(p.t_end).x;
    r.cache_sand(
        [x0 - 0.15, x1 + 0.15],
        [-0.15, 0.15],
        p.cfg.motion.camera_height_m,
    );
    let setup = t0.elapsed();
    let n: u64 = std::env::var("SIM_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    let c0 = thread_cpu_ns();
    let w0 = std::time::Instant::now();
    for i in 0..n {
        let t = p.t_first
            + (0.2 + 0.6 * i as f64 / n as f64) * (p.frames - 1) as f64 / p.cfg.camera.fps;
        let img = r.render(&p.traj.pose(t), 1, i);
        assert_eq!(img.len(), (p.cam.width * p.cam.height) as usize);
    }
    let wall = w0.elapsed().as_secs_f64() * 1e3 / n as f64;
    let cpu = match (c0, thread_cpu_ns()) {
        (Some(a), Some(b)) => format!("{:.1}", (b - a) as f64 / 1e6 / n as f64),
        _ => "n/a".into(),
    };
    eprintln!(
        "{}×{}: setup {:.2} s, {cpu} ms CPU/frame ({wall:.1} ms wall)",
        p.cam.width,
        p.cam.height,
        setup.as_secs_f64()
    );
}
