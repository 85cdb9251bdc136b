use uwsld::sim::*;
#[test]
#[ignore]
fn scratch_render() {
    let scen = std::env::var("SCEN").unwrap_or("demo".into());
    let opts = SimOptions {
        scenario: scen,
        seed: 1,
        width: std::env::var("W").ok().map(|v| v.parse().unwrap()),
        height: std::env::var("H").ok().map(|v| v.parse().unwrap()),
        fps: None,
        speed_m_s: None,
    };
    let plan = plan(&opts).unwrap();
    let ts = std::time::Instant::now();
    let r = render::Renderer::new(&plan.cfg, plan.cam.clone(), &plan.scene);
    eprintln!("setup {:?}", ts.elapsed());
    eprintln!("frames {} laser_level {}", plan.frames, r.laser_level());
    let frac: f64 = std::env::var("FRAC")
        .ok()
        .map(|v| v.parse().unwrap())
        .unwrap_or(0.5);
    let t = plan.t_first + frac * (plan.frames as f64 - 1.0) / plan.cfg.camera.fps;
    let pose = plan.traj.pose(t);
    let cpu = || {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse::<u64>()
            .unwrap()
    };
    let c0 = cpu();
    let t0 = std::time::Instant::now();
    let n = 5;
    let mut img = vec![];
    for i in 0..n {
        img = r.render(&pose, 1, i);
    }
    eprintln!("cpu per frame {} ms", (cpu() - c0) as f64 / 1e6 / n as f64);
    eprintln!("render {:?}/frame", t0.elapsed() / n as u32);
    let w = plan.cam.width;
    let h = plan.cam.height;
    image::GrayImage::from_raw(w, h, img)
        .unwrap()
        .save("/tmp/sim_frame.png")
        .unwrap();
}
