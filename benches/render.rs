//! Renderer benchmark (`cargo bench --bench render [-- FRAMES WIDTH HEIGHT]`): frames from the
//! middle of a run, where the pipe fills the view, rendered on one thread for the straight
//! `pipeline-a` (the baseline, its pipe traced analytically) and the bent `curved-a` and
//! `curved-b` (their tube traced as cylinders and torus sectors, `sim::curved`), at the same camera
//! in the same process. Prints markdown.
use std::hint::black_box;
use std::time::Instant;
use uwsld::sim::render::Renderer;
use uwsld::sim::SimOptions;

fn seconds_per_frame(scenario: &str, frames: usize, size: Option<(u32, u32)>) -> (f64, u32, u32) {
    let mut opts = SimOptions::named(scenario, 1);
    if let Some((w, h)) = size {
        opts.width = Some(w);
        opts.height = Some(h);
    }
    let plan = uwsld::sim::plan(&opts).expect("a built-in scenario plans");
    let renderer = Renderer::new(&plan.cfg, plan.cam.clone(), &plan.scene);
    let start = Instant::now();
    for i in 0..frames {
        // 35–65 % of the run: the pipe, not the approach over bare sand.
        let t = plan.t_end * (0.35 + 0.3 * i as f64 / frames as f64);
        black_box(renderer.render_at(&plan.traj.pose(t), plan.servo.angle(t), 1, i as u64));
    }
    (
        start.elapsed().as_secs_f64() / frames as f64,
        plan.cam.width,
        plan.cam.height,
    )
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let frames: usize = args
        .first()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3)
        .max(1);
    let size = match (args.get(1), args.get(2)) {
        (Some(w), Some(h)) => w.parse().ok().zip(h.parse().ok()),
        _ => None,
    };
    let base = seconds_per_frame("pipeline-a", frames, size);
    println!("| scenario | camera | s per frame (one thread) | ratio to pipeline-a |");
    println!("|---|---|---|---|");
    println!(
        "| pipeline-a | {}×{} | {:.3} | 1.00× |",
        base.1, base.2, base.0
    );
    for name in ["curved-a", "curved-b"] {
        let (s, w, h) = seconds_per_frame(name, frames, size);
        println!("| {name} | {w}×{h} | {s:.3} | {:.2}× |", s / base.0);
    }
}
