//! The paper's tables 4–6 (DR, EKF, AEKF × MAE, ME, SD, RMSE × X, Y, Z) on the `dvl-outage`
//! scenario, averaged over seeds, plus AEKF with bias states and AEKF with bias states and
//! image aid. Each seed is simulated, calibrated from its own simulated views (the image aid
//! uses that estimated calibration), and fused five ways. Markdown on stdout.
//! Usage: cargo run --release --example fusion_table -- [SEEDS (default 10)] [WORK_DIR]
use std::path::PathBuf;
use uwsld::calib::run::{calibrate, write_calibration, CalibrateConfig};
use uwsld::fuse_run::{run, FuseRunConfig};
use uwsld::nav::fusion::{FusionConfig, Method};
use uwsld::nav::metrics::{AxisErrors, TrajectoryErrors};
use uwsld::sim::{simulate, SimOptions};

struct Variant {
    name: &'static str,
    method: Method,
    bias_states: bool,
    image_aid: bool,
}

const VARIANTS: [Variant; 5] = [
    Variant {
        name: "DR (eqs. 8–9)",
        method: Method::Dr,
        bias_states: false,
        image_aid: false,
    },
    Variant {
        name: "EKF (9 states, as the paper)",
        method: Method::Ekf,
        bias_states: false,
        image_aid: false,
    },
    Variant {
        name: "AEKF (Algorithm 2, 9 states)",
        method: Method::Aekf,
        bias_states: false,
        image_aid: false,
    },
    Variant {
        name: "AEKF + bias states",
        method: Method::Aekf,
        bias_states: true,
        image_aid: false,
    },
    Variant {
        name: "AEKF + bias states + image aid (default)",
        method: Method::Aekf,
        bias_states: true,
        image_aid: true,
    },
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: u64 = args.first().map(|s| s.parse()).transpose()?.unwrap_or(10);
    let work = args
        .get(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("uwsld-fusion-table"));
    let mut results: Vec<Vec<TrajectoryErrors>> = VARIANTS.iter().map(|_| Vec::new()).collect();
    for seed in 1..=seeds {
        let dir = work.join(format!("seed{seed}"));
        if !dir.join("truth.json").exists() {
            simulate(&SimOptions::named("dvl-outage", seed), &dir, &mut |_, _| {})?;
        }
        let calib = dir.join("calib.json");
        let outcome = calibrate(&dir.join("calib"), &CalibrateConfig::default(), &mut |_| {})?;
        write_calibration(&outcome.calibration, &calib)?;
        for (v, out) in VARIANTS.iter().zip(results.iter_mut()) {
            let cfg = FuseRunConfig {
                fusion: FusionConfig {
                    method: v.method,
                    bias_states: v.bias_states,
                    ..FusionConfig::default()
                },
                calib: Some(calib.clone()),
                out_dir: dir.join("fuse"),
                image_aid: v.image_aid,
                ..FuseRunConfig::default()
            };
            let r = run(&dir.join("log.mcap"), &cfg)?;
            let e = r.errors.ok_or("the simulated log has no ground truth")?;
            eprintln!(
                "seed {seed:>2} {:<42} RMSE x/y/z {:.4} {:.4} {:.4} m, max {:.4} m = {:.3} % of \
                 {:.3} m (aligned {:.3} %), outage {:.1} s, visual {} used",
                v.name,
                e.axes[0].rmse_m,
                e.axes[1].rmse_m,
                e.axes[2].rmse_m,
                e.max_error_m,
                100.0 * e.max_error_m / e.distance_m,
                e.distance_m,
                100.0 * e.aligned.max_error_m / e.distance_m,
                r.dvl_health.outage_s,
                r.visual_used
            );
            out.push(e);
        }
    }
    let mean = |es: &[TrajectoryErrors], f: &dyn Fn(&TrajectoryErrors) -> f64| {
        es.iter().map(f).sum::<f64>() / es.len().max(1) as f64
    };
    println!(
        "Mean over {seeds} seeds of `dvl-outage` (`cargo run --release --example fusion_table -- \
         {seeds}`); errors in m against /ground_truth/pose, in the level world frame.\n"
    );
    for (k, axis) in ["X", "Y", "Z"].iter().enumerate() {
        println!("| {axis} axis | MAE/m | ME/m | SD/m | RMSE/m |\n|---|---|---|---|---|");
        for (v, es) in VARIANTS.iter().zip(&results) {
            let a = |f: fn(&AxisErrors) -> f64| mean(es, &|e| f(&e.axes[k]));
            println!(
                "| {} | {:.5} | {:.5} | {:.5} | {:.5} |",
                v.name,
                a(|x| x.mae_m),
                a(|x| x.me_m),
                a(|x| x.sd_m),
                a(|x| x.rmse_m)
            );
        }
        println!();
    }
    println!(
        "| estimator | RMSE / distance | max error / distance | max after rigid alignment | \
         RMSE vs EKF x, y, z |\n|---|---|---|---|---|"
    );
    for (v, es) in VARIANTS.iter().zip(&results) {
        let ratio: Vec<String> = (0..3)
            .map(|k| {
                format!(
                    "{:.3}",
                    mean(es, &|e| e.axes[k].rmse_m) / mean(&results[1], &|e| e.axes[k].rmse_m)
                )
            })
            .collect();
        println!(
            "| {} | {:.3} % | {:.3} % | {:.3} % | {} |",
            v.name,
            mean(es, &|e| 100.0 * e.position_rmse_m() / e.distance_m),
            mean(es, &|e| 100.0 * e.max_error_m / e.distance_m),
            mean(es, &|e| 100.0 * e.aligned.max_error_m / e.distance_m),
            ratio.join(", ")
        );
    }
    Ok(())
}
