//! Regenerates a simulated log on demand (ignored in normal runs):
//! `SIM_SCENARIO=tiny SIM_SEED=7 SIM_OUT=testdata/tiny cargo test --release --test sim_make_testdata -- --ignored`
use std::path::PathBuf;
use uwsld::sim::{simulate, SimOptions};

#[test]
#[ignore]
fn make_simulated_log() {
    let env = |k: &str| std::env::var(k).ok();
    let opts = SimOptions {
        scenario: env("SIM_SCENARIO").unwrap_or_else(|| "tiny".into()),
        seed: env("SIM_SEED").and_then(|v| v.parse().ok()).unwrap_or(7),
        width: env("SIM_WIDTH").and_then(|v| v.parse().ok()),
        height: env("SIM_HEIGHT").and_then(|v| v.parse().ok()),
        fps: env("SIM_FPS").and_then(|v| v.parse().ok()),
        speed_m_s: env("SIM_SPEED").and_then(|v| v.parse().ok()),
    };
    let out = PathBuf::from(env("SIM_OUT").unwrap_or_else(|| "testdata/tiny".into()));
    let t = std::time::Instant::now();
    let s = simulate(&opts, &out, &mut |_, _| {}).expect("simulate");
    eprintln!(
        "{} frames, {:.1} s simulated, {:.2} s wall, log {} bytes",
        s.frames,
        s.duration_s,
        t.elapsed().as_secs_f64(),
        std::fs::metadata(&s.log_path).map(|m| m.len()).unwrap_or(0)
    );
}
