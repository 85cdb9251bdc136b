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
    let n: u64 = std::env::var("N")
        .ok()
        .map(|v| v.parse().unwrap())
        .unwrap_or(5);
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

#[test]
#[ignore]
fn scratch_parts() {
    let opts = SimOptions {
        scenario: "demo".into(),
        seed: 1,
        width: Some(640),
        height: Some(480),
        fps: None,
        speed_m_s: None,
    };
    let plan = plan(&opts).unwrap();
    let r = render::Renderer::new(&plan.cfg, plan.cam.clone(), &plan.scene);
    let t = plan.t_first + 0.5 * (plan.frames as f64 - 1.0) / plan.cfg.camera.fps;
    let cam = plan.traj.pose(t) * r.t_base_cam();
    let rays: Vec<_> = (0..480)
        .flat_map(|y| (0..640).map(move |x| (x, y)))
        .map(|(x, y)| plan.cam.pixel_ray(x as f64, y as f64).unwrap())
        .map(|ray| (cam * ray.origin, cam.rotation * ray.dir))
        .collect();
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
    let mut acc = 0.0;
    for _ in 0..5 {
        for (o, d) in &rays {
            if let Some(h) = plan.scene.intersect(o, d, 10.0) {
                acc += h.t;
            }
        }
    }
    eprintln!(
        "intersect {} ns/ray",
        (cpu() - c0) as f64 / 5.0 / rays.len() as f64
    );
    let hits: Vec<_> = rays
        .iter()
        .filter_map(|(o, d)| plan.scene.intersect(o, d, 10.0))
        .collect();
    let c0 = cpu();
    for _ in 0..5 {
        for h in &hits {
            acc += plan.scene.albedo(h, 3e-4).0;
        }
    }
    eprintln!(
        "albedo {} ns/hit",
        (cpu() - c0) as f64 / 5.0 / hits.len() as f64
    );
    let c0 = cpu();
    for _ in 0..5 {
        for h in &hits {
            acc += plan.scene.ambient_visibility(&h.point, h.material);
        }
    }
    eprintln!(
        "vis {} ns/hit",
        (cpu() - c0) as f64 / 5.0 / hits.len() as f64
    );
    let c0 = cpu();
    for _ in 0..5 {
        for (o, d) in &rays {
            acc += plan.scene.seabed_height(o.x + d.x * 0.4, o.y + d.y * 0.4).0;
        }
    }
    eprintln!(
        "seabed eval {} ns",
        (cpu() - c0) as f64 / 5.0 / rays.len() as f64
    );
    let c0 = cpu();
    let pose = plan.traj.pose(t);
    let img = r.render_radiance(&pose, None);
    eprintln!("render_radiance {} ms", (cpu() - c0) as f64 / 1e6);
    let c0 = cpu();
    let img2 = r.render(&pose, 1, 0);
    eprintln!(
        "render {} ms {}",
        (cpu() - c0) as f64 / 1e6,
        acc + img[0] as f64 + img2[0] as f64
    );
}

#[test]
#[ignore]
fn scratch_dump_log_frame() {
    let path = std::env::var("LOG").unwrap();
    let k: usize = std::env::var("K")
        .ok()
        .map(|v| v.parse().unwrap())
        .unwrap_or(0);
    let r = uwsld::log::LogReader::open(&path).unwrap();
    let mut n = 0;
    for item in r.messages(&["/camera/image_raw"]) {
        if let uwsld::log::Message::Image(m) = item.unwrap().msg {
            if n == k {
                let hist_max = m.data.iter().copied().max().unwrap();
                let sat = m.data.iter().filter(|&&v| v == 255).count();
                eprintln!("max {hist_max} saturated {sat}");
                image::GrayImage::from_raw(m.width, m.height, m.data)
                    .unwrap()
                    .save("/tmp/log_frame.png")
                    .unwrap();
                return;
            }
            n += 1;
        }
    }
}
