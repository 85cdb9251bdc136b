//! Paper table 9 replicated on the simulator: each block scenario is simulated, calibrated from
//! its own simulated views (as `uwsld calibrate DIR/calib` does; never truth_calib.json),
//! reconstructed in its imaging mode and evaluated against truth.json's dimensions.
//!
//! `cargo run --release --example table9 -- [--width W] [--height H] [--fps F] [--seed S]
//! [--out DIR] [--only SCENARIO] [--reuse] [--true-calib]` prints a markdown table (dimension, truth, measured, absolute
//! and relative error per mode). Defaults: the scenarios' own resolution and 30 fps. `--reuse`
//! reconstructs the logs and calibrations an earlier run left in DIR; `--true-calib` reconstructs with
//! the simulator's truth_calib.json instead (a diagnostic: it separates calibration error from
//! imaging and measurement error).
use std::path::PathBuf;
use uwsld::eval::scenario::{run_scenario, ScenarioOptions};
use uwsld::pipeline::{Mode, ReconstructConfig};
use uwsld::sim::SimOptions;

struct Args {
    width: Option<u32>,
    height: Option<u32>,
    fps: Option<f64>,
    seed: u64,
    out: PathBuf,
    only: Option<String>,
    reuse: bool,
    true_calib: bool,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        width: None,
        height: None,
        fps: None,
        seed: 1,
        out: std::env::temp_dir().join("uwsld-table9"),
        only: None,
        reuse: false,
        true_calib: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--width" => a.width = Some(value()?.parse().map_err(|e| format!("--width: {e}"))?),
            "--height" => a.height = Some(value()?.parse().map_err(|e| format!("--height: {e}"))?),
            "--fps" => a.fps = Some(value()?.parse().map_err(|e| format!("--fps: {e}"))?),
            "--seed" => a.seed = value()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--out" => a.out = PathBuf::from(value()?),
            "--only" => a.only = Some(value()?),
            "--reuse" => a.reuse = true,
            "--true-calib" => a.true_calib = true,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
}

/// The scenarios of table 9 with the mode each is reconstructed in, and whether the known
/// uniform speed is used (μ = 0) or the fusion (μ = 1).
const RUNS: [(&str, Mode, bool); 4] = [
    ("block-translation", Mode::Translation, true),
    ("block-rotation", Mode::Rotation, false),
    (
        "block-translation-rotation",
        Mode::TranslationRotation,
        true,
    ),
    (
        "block-translation-rotation-variable",
        Mode::TranslationRotation,
        false,
    ),
];

fn run_one(
    a: &Args,
    scenario: &str,
    mode: Mode,
    known_speed: bool,
) -> Result<(String, Vec<uwsld::eval::LengthError>), Box<dyn std::error::Error>> {
    let o = ScenarioOptions {
        sim: SimOptions {
            width: a.width,
            height: a.height,
            fps: a.fps,
            ..SimOptions::named(scenario, a.seed)
        },
        dir: a.out.join(scenario),
        reuse: a.reuse,
        true_calib: a.true_calib,
    };
    eprintln!("{scenario}: {} mode", mode.name());
    let run = run_scenario(&o, |truth, cfg| ReconstructConfig {
        mode,
        speed_m_s: if known_speed {
            truth.motion.speed_m_s.filter(|v| *v > 0.0)
        } else {
            None
        },
        ..cfg
    })?;
    for w in &run.outcome.report.warnings {
        eprintln!("  warning: {w}");
    }
    let label = format!(
        "{} ({}, {})",
        run.outcome.report.mode,
        scenario,
        if known_speed {
            "μ = 0, known speed"
        } else if mode == Mode::Rotation {
            "stationary"
        } else {
            "μ = 1, fused"
        }
    );
    Ok((label, run.evaluation.dimensions))
}

fn table(rows: &[(String, Vec<uwsld::eval::LengthError>)]) -> String {
    let mut s = String::from(
        "| Mode | Dimension | Truth / mm | Measured / mm | Abs. error / mm | Rel. error / % |\n\
         |---|---|---:|---:|---:|---:|\n",
    );
    for (label, dims) in rows {
        for d in dims {
            s += &format!(
                "| {label} | {} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
                d.name,
                d.truth_mm,
                d.measured_mm,
                d.error_mm.abs(),
                d.relative_error_pct.abs()
            );
        }
        let worst = dims
            .iter()
            .map(|d| d.relative_error_pct.abs())
            .fold(0.0, f64::max);
        s += &format!("| {label} | **max** | | | | **{worst:.2}** |\n");
    }
    s
}

fn main() {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("table9: {e}");
            std::process::exit(2);
        }
    };
    let mut rows = Vec::new();
    for (scenario, mode, known_speed) in RUNS {
        if a.only.as_deref().is_some_and(|o| o != scenario) {
            continue;
        }
        match run_one(&a, scenario, mode, known_speed) {
            Ok(r) => rows.push(r),
            Err(e) => eprintln!("{scenario}: failed: {e}"),
        }
    }
    print!("{}", table(&rows));
}
