//! Issue 6's targets on the simulator: each assessment scenario is simulated, calibrated from
//! its own simulated views, reconstructed in translation mode at its known speed, and evaluated
//! against truth.json — defects (matches, misses, false alarms, dimension errors), seabed
//! states and gaps, and lengths.
//!
//! `cargo run --release --example assess_scenarios -- [--width W] [--height H] [--fps F]
//! [--seed S | --seeds S1,S2,…] [--out DIR] [--only SCENARIO] [--reuse] [--true-calib]` prints
//! markdown tables, then the targets counted per seed: a rule tuned on one noise
//! realization shows up as a target met on that seed only. Defaults: 640×480, 10 fps, seed 1,
//! DIR = $TMP/uwsld-assess (DIR/seed-S/SCENARIO with several seeds).
//!
//! The defaults keep a full pass to about an hour and a half on 2 cores, but they are coarser
//! than the scenarios' own camera. `--width 1280 --height 960 --fps 30` runs the scenarios as
//! they are (about 75 CPU minutes and 4.5 GB for each 500 mm run), and there the axial
//! dimensions read differently (`docs/DEFECTS.md`, "Session 19").
use std::path::PathBuf;
use uwsld::eval::scenario::{run_scenario, ScenarioOptions, ScenarioRun};
use uwsld::pipeline::Mode;
use uwsld::sim::SimOptions;

const SCENARIOS: [&str; 10] = [
    "pipeline-a",
    "pipeline-a-defects",
    "pipeline-b-defects",
    "leakage-a",
    "attachment-a",
    "seabed-states-a",
    "seabed-states-b",
    "curved-a",
    "curved-b",
    "ovality-a",
];

struct Args {
    width: u32,
    height: u32,
    fps: f64,
    seeds: Vec<u64>,
    out: PathBuf,
    only: Option<String>,
    reuse: bool,
    true_calib: bool,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        width: 640,
        height: 480,
        fps: 10.0,
        seeds: vec![1],
        out: std::env::temp_dir().join("uwsld-assess"),
        only: None,
        reuse: false,
        true_calib: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--width" => a.width = value()?.parse().map_err(|e| format!("--width: {e}"))?,
            "--height" => a.height = value()?.parse().map_err(|e| format!("--height: {e}"))?,
            "--fps" => a.fps = value()?.parse().map_err(|e| format!("--fps: {e}"))?,
            "--seed" => a.seeds = vec![value()?.parse().map_err(|e| format!("--seed: {e}"))?],
            "--seeds" => {
                a.seeds = value()?
                    .split(',')
                    .map(|v| v.trim().parse().map_err(|e| format!("--seeds: {e}")))
                    .collect::<Result<_, _>>()?
            }
            "--out" => a.out = PathBuf::from(value()?),
            "--only" => a.only = Some(value()?),
            "--reuse" => a.reuse = true,
            "--true-calib" => a.true_calib = true,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
}

fn print_run(scenario: &str, r: &ScenarioRun) {
    let e = &r.evaluation;
    println!("\n### {scenario}\n");
    if let Some(l) = &e.length {
        println!(
            "- length: measured {:.2} mm, truth {:.2} mm, error {:+.3} mm ({:+.3} %)",
            l.measured_mm, l.truth_mm, l.error_mm, l.relative_error_pct
        );
    }
    for s in &e.segments {
        println!(
            "- {}: measured {:.2} mm, truth {:.2} mm, error {:+.3} mm ({:+.3} %)",
            s.name, s.measured_mm, s.truth_mm, s.error_mm, s.relative_error_pct
        );
    }
    let d = &e.defects;
    println!(
        "- defects: {} true, {} reported, {} matched; missed {:?}; false alarms {:?}",
        d.truth,
        d.reported,
        d.matched.len(),
        d.missed,
        d.false_alarms
    );
    if !d.matched.is_empty() {
        println!("\n| defect | kind (reported) | length truth / error mm | width truth / error mm | depth·height truth / error mm (%) |");
        println!("|---|---|---:|---:|---:|");
        for m in &d.matched {
            let size = match (m.size_truth_mm, m.size_error_mm, m.size_relative_error_pct) {
                (Some(t), Some(e), Some(p)) => format!("{t:.2} / {e:+.3} ({p:+.2} %)"),
                _ => "—".into(),
            };
            println!(
                "| {} | {}{} | {:.2} / {:+.3} | {:.2} / {:+.3} | {size} |",
                m.truth_id,
                m.measured_kind,
                if m.kind_correct { "" } else { " (wrong)" },
                m.length_truth_mm,
                m.length_error_mm,
                m.width_truth_mm,
                m.width_error_mm,
            );
        }
    }
    if !e.states.is_empty() {
        println!("\n| segment | state (truth) | embedment error mm | gap truth / error mm | span truth / error mm |");
        println!("|---|---|---:|---:|---:|");
        let f = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:+.2}"));
        for s in &e.states {
            println!(
                "| {} {} | {} ({}){} | {} | {} / {} | {} / {} |",
                s.kind,
                s.segment,
                s.measured_state.as_deref().unwrap_or("unknown"),
                s.truth_state.as_deref().unwrap_or("—"),
                if s.correct { "" } else { " **wrong**" },
                f(s.embedment_error_mm),
                s.gap_truth_mm.map_or("—".into(), |v| format!("{v:.2}")),
                f(s.gap_error_mm),
                s.span_length_truth_mm
                    .map_or("—".into(), |v| format!("{v:.2}")),
                f(s.span_length_error_mm),
            );
        }
    }
    if !e.ovality.is_empty() {
        println!("\n| section | out-of-roundness truth mm | measured ± σ mm | error mm | major axis error deg |");
        println!("|---|---:|---:|---:|---:|");
        let f = |v: Option<f64>, p: usize| v.map_or("—".to_string(), |v| format!("{v:+.p$}"));
        for o in &e.ovality {
            println!(
                "| {} | {:.3} | {} | {} | {} |",
                o.segment,
                o.truth_mm,
                o.measured_mm
                    .zip(o.sigma_mm)
                    .map_or("—".into(), |(m, s)| format!("{m:.3} ± {s:.3}")),
                f(o.error_mm, 3),
                f(o.major_axis_error_deg, 1),
            );
        }
    }
    for w in &e.warnings {
        println!("- evaluate: {w}");
    }
    for w in &r.outcome.report.warnings {
        println!("- reconstruct: {w}");
    }
}

/// Issue 6's targets over the scenarios run with one seed.
#[derive(Default)]
struct Targets {
    /// Lengths and widths of all matched defects.
    dims: usize,
    /// The dimensions over 0.3 mm: "defect L|W error".
    dim_misses: Vec<String>,
    /// Depths and heights of defects ≥ 3.5 mm within 5 %.
    peaks_ok: usize,
    peaks: usize,
    missed: usize,
    wrong_kind: usize,
    false_alarms: usize,
    states_ok: usize,
    states: usize,
    /// Gaps within 1 mm.
    gaps_ok: usize,
    gaps: usize,
    /// The four length scenarios within 0.1 %.
    lengths_ok: usize,
    lengths: usize,
    failed: Vec<String>,
}

const DIM_TARGET_MM: f64 = 0.3;
const PEAK_TARGET_PCT: f64 = 5.0;
/// The peak target holds for defects at least this deep or tall.
const PEAK_TARGET_FROM_MM: f64 = 3.5;
const GAP_TARGET_MM: f64 = 1.0;
const LENGTH_TARGET_PCT: f64 = 0.1;
const LENGTH_SCENARIOS: [&str; 4] = ["leakage-a", "attachment-a", "curved-a", "curved-b"];

impl Targets {
    fn add(&mut self, scenario: &str, r: &ScenarioRun) {
        let e = &r.evaluation;
        let d = &e.defects;
        self.missed += d.missed.len();
        self.false_alarms += d.false_alarms.len();
        for m in &d.matched {
            self.wrong_kind += usize::from(!m.kind_correct);
            for (axis, err) in [("L", m.length_error_mm), ("W", m.width_error_mm)] {
                self.dims += 1;
                if err.abs() > DIM_TARGET_MM {
                    self.dim_misses
                        .push(format!("{} {axis} {err:+.3}", m.truth_id));
                }
            }
            if let (Some(t), Some(p)) = (m.size_truth_mm, m.size_relative_error_pct) {
                if t >= PEAK_TARGET_FROM_MM {
                    self.peaks += 1;
                    self.peaks_ok += usize::from(p.abs() <= PEAK_TARGET_PCT);
                }
            }
        }
        for s in &e.states {
            self.states += 1;
            self.states_ok += usize::from(s.correct);
            if let Some(g) = s.gap_error_mm {
                self.gaps += 1;
                self.gaps_ok += usize::from(g.abs() <= GAP_TARGET_MM);
            }
        }
        if let (true, Some(l)) = (LENGTH_SCENARIOS.contains(&scenario), &e.length) {
            self.lengths += 1;
            self.lengths_ok += usize::from(l.relative_error_pct.abs() <= LENGTH_TARGET_PCT);
        }
    }

    fn row(&self, seed: u64) -> String {
        let listed = |v: &[String]| {
            if v.is_empty() {
                "—".to_string()
            } else {
                v.join(", ")
            }
        };
        format!(
            "| {seed} | {}/{} | {} | {}/{} | {} / {} / {} | {}/{} | {}/{} | {}/{} | {} |",
            self.dims - self.dim_misses.len(),
            self.dims,
            listed(&self.dim_misses),
            self.peaks_ok,
            self.peaks,
            self.missed,
            self.wrong_kind,
            self.false_alarms,
            self.states_ok,
            self.states,
            self.gaps_ok,
            self.gaps,
            self.lengths_ok,
            self.lengths,
            listed(&self.failed),
        )
    }
}

fn main() {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("assess_scenarios: {e}");
            std::process::exit(2);
        }
    };
    let mut summary = Vec::new();
    for &seed in &a.seeds {
        let mut targets = Targets::default();
        let root = if a.seeds.len() > 1 {
            a.out.join(format!("seed-{seed}"))
        } else {
            a.out.clone()
        };
        println!("\n## seed {seed}");
        for scenario in SCENARIOS {
            if a.only.as_deref().is_some_and(|o| o != scenario) {
                continue;
            }
            eprintln!(
                "{scenario} (seed {seed}): simulating, calibrating, reconstructing, evaluating"
            );
            let o = ScenarioOptions {
                sim: SimOptions {
                    width: Some(a.width),
                    height: Some(a.height),
                    fps: Some(a.fps),
                    ..SimOptions::named(scenario, seed)
                },
                dir: root.join(scenario),
                reuse: a.reuse,
                true_calib: a.true_calib,
            };
            let run = run_scenario(&o, |truth, cfg| uwsld::pipeline::ReconstructConfig {
                mode: Mode::Translation,
                speed_m_s: truth.motion.speed_m_s.filter(|v| *v > 0.0),
                ..cfg
            });
            match run {
                Ok(r) => {
                    print_run(scenario, &r);
                    targets.add(scenario, &r);
                }
                Err(e) => {
                    println!("\n### {scenario} (seed {seed})\n\n- failed: {e}");
                    targets.failed.push(scenario.to_string());
                }
            }
        }
        summary.push((seed, targets));
    }
    println!(
        "\n## Targets per seed\n\n| seed | L, W within {DIM_TARGET_MM} mm | over | depth/height ≥ \
         {PEAK_TARGET_FROM_MM} mm within \
         {PEAK_TARGET_PCT} % | missed / wrong kind / false alarms | states correct | gaps within \
         {GAP_TARGET_MM} mm | lengths within {LENGTH_TARGET_PCT} % | failed |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (seed, t) in &summary {
        println!("{}", t.row(*seed));
    }
}
