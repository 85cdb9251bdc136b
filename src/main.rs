//! `uwsld` command line: argument parsing and printing only; all work is in the library.
use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use uwsld::pipeline::{self, Mode, Progress, ReconstructConfig};
use uwsld::{eval, sim, Error};

#[derive(Parser)]
#[command(
    name = "uwsld",
    version,
    about = "Underwater structured-light pipeline inspection: ROS 2 MCAP log in, calibrated 3D \
             point cloud and measurement report out",
    long_about = "Underwater structured-light pipeline inspection.\n\n\
        Turns the log of a laser-stripe inspection (camera, IMU, DVL, laser servo; a ROS 2 bag \
        in MCAP) into a registered 3D point cloud of the pipeline and a measurement report.\n\n\
        Human-readable output goes to stderr; --json prints machine output on stdout.\n\
        Exit codes: 0 success, 2 bad usage or bad input, 1 internal failure."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Reconstruct a log: stripe → 3D → world frame → pipe model; writes cloud.ply,
    /// report.json and trajectory.csv into --out.
    Reconstruct(ReconstructArgs),
    /// Simulate an inspection: writes DIR/log.mcap, DIR/truth.json, DIR/truth_calib.json and the
    /// calibration views in DIR/calib/.
    Simulate(SimulateArgs),
    /// Compare a reconstruction (its --out directory) with the simulator's truth.json.
    Evaluate(EvaluateArgs),
    /// Topics, types, message counts, rates, time span and gaps of a log (like `ros2 bag info`).
    Info(InfoArgs),
    /// The end-to-end tour: simulate a small scenario, reconstruct it, evaluate the result.
    Demo(DemoArgs),
}

#[derive(Args)]
struct ReconstructArgs {
    /// The log: an .mcap file or a rosbag2 directory.
    log: PathBuf,
    /// Calibration file (calib.json, format uwsld-calibration/1) with the camera and laser plane.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Imaging mode; auto picks translation when the laser does not rotate.
    #[arg(long, value_enum, default_value_t = ModeArg::Auto)]
    mode: ModeArg,
    /// Known uniform platform speed in m/s along the vehicle's x axis (the paper's uniform
    /// translation mode). Without it the DVL velocity is integrated.
    #[arg(long, value_name = "M_PER_S", allow_negative_numbers = true)]
    speed: Option<f64>,
    /// Output directory (created if missing).
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Camera topic, needed when the log has several image topics.
    #[arg(long, value_name = "TOPIC")]
    topic_camera: Option<String>,
    /// DVL topic, needed when the log has several DVL topics.
    #[arg(long, value_name = "TOPIC")]
    topic_dvl: Option<String>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    Auto,
    Translation,
    Rotation,
    TranslationRotation,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Mode {
        match m {
            ModeArg::Auto => Mode::Auto,
            ModeArg::Translation => Mode::Translation,
            ModeArg::Rotation => Mode::Rotation,
            ModeArg::TranslationRotation => Mode::TranslationRotation,
        }
    }
}

#[derive(Args)]
struct SimulateArgs {
    /// Scenario: `pipeline-a` (the paper's Pipeline A: 1280x960, 30 fps, 3 mm/s, about 5700
    /// frames), `demo` (480x360, 10 fps, 15 mm/s), `tiny` (160x120, 5 fps, 20 mm/s), or
    /// `checkerboard-water` (only the calibration views, with pipeline A's camera).
    #[arg(long, default_value = "pipeline-a")]
    scenario: String,
    /// Output directory.
    #[arg(long, default_value = "sim")]
    out: PathBuf,
    /// Random seed; the same seed gives a byte-identical log.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Image width in pixels (intrinsics scale with it).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels.
    #[arg(long)]
    height: Option<u32>,
    /// Camera frame rate in Hz.
    #[arg(long)]
    fps: Option<f64>,
    /// Platform speed in m/s.
    #[arg(long, value_name = "M_PER_S")]
    speed: Option<f64>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct EvaluateArgs {
    /// The --out directory of a reconstruction (cloud.ply, report.json).
    out_dir: PathBuf,
    /// The simulator's truth.json.
    #[arg(long)]
    truth: PathBuf,
    /// Print the evaluation as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct InfoArgs {
    /// The log: an .mcap file or a rosbag2 directory.
    log: PathBuf,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct DemoArgs {
    /// Where the demo writes its simulated log and reconstruction.
    #[arg(long, default_value = "uwsld-demo")]
    out: PathBuf,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Reconstruct(a) => run_reconstruct(a),
        Command::Simulate(a) => run_simulate(a),
        Command::Evaluate(a) => run_evaluate(a),
        Command::Info(a) => run_info(a),
        Command::Demo(a) => run_demo(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

fn print_json(value: &impl serde::Serialize) -> Result<(), Error> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::Internal(e.to_string()))?;
    println!("{text}");
    Ok(())
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} ({per_sec}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

fn reconstruct_with_progress(
    log: &Path,
    cfg: &ReconstructConfig,
) -> Result<pipeline::ReconstructOutcome, Error> {
    let pb = bar(0, "frames");
    let out = pipeline::reconstruct(log, cfg, &mut |p| match p {
        Progress::Frames { done, total } => {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        }
        Progress::Stage(s) => pb.set_message(s),
    });
    pb.finish_and_clear();
    out
}

fn run_reconstruct(a: ReconstructArgs) -> Result<(), Error> {
    let cfg = ReconstructConfig {
        calib: a.calib,
        out_dir: a.out,
        mode: a.mode.into(),
        speed_m_s: a.speed,
        topic_camera: a.topic_camera,
        topic_dvl: a.topic_dvl,
        ..ReconstructConfig::default()
    };
    let out = reconstruct_with_progress(&a.log, &cfg)?;
    print_reconstruction(&out);
    if a.json {
        print_json(&out.report)?;
    }
    Ok(())
}

fn print_reconstruction(out: &pipeline::ReconstructOutcome) {
    let r = &out.report;
    eprintln!(
        "reconstructed {} points from {} of {} frames ({} mode, motion from {}) in {:.2} s",
        r.quality.points,
        r.input.frames_used,
        r.input.frames_total,
        r.mode,
        r.motion.source,
        r.timings_s.total
    );
    match &r.pipe {
        Some(p) => {
            eprintln!(
                "pipe: diameter {:.2} mm, length {:.2} mm, fit RMSE {:.3} mm",
                p.diameter_mm, p.length_mm, p.fit_rmse_mm
            );
            for (i, s) in p.segments.iter().enumerate() {
                eprintln!(
                    "  {:>2} {:<8} {:>8.2} .. {:>8.2} mm  length {:>7.2} mm  diameter {:>6.2} mm",
                    i + 1,
                    s.kind,
                    s.start_mm,
                    s.end_mm,
                    s.length_mm,
                    s.diameter_mm
                );
            }
        }
        None => eprintln!("pipe: not found (see warnings)"),
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!("cloud:      {}", out.cloud_path.display());
    eprintln!("report:     {}", out.report_path.display());
    eprintln!("trajectory: {}", out.trajectory_path.display());
}

fn run_simulate(a: SimulateArgs) -> Result<(), Error> {
    let opts = sim::SimOptions {
        scenario: a.scenario,
        seed: a.seed,
        width: a.width,
        height: a.height,
        fps: a.fps,
        speed_m_s: a.speed,
    };
    let summary = simulate_with_progress(&opts, &a.out)?;
    eprintln!(
        "simulated {} frames ({:.1} s of log), {} calibration views and {} laser views into {}",
        summary.frames,
        summary.duration_s,
        summary.calib_views,
        summary.laser_views,
        a.out.display()
    );
    for p in [&summary.log_path, &summary.truth_path]
        .into_iter()
        .flatten()
    {
        eprintln!("  {}", p.display());
    }
    for p in [&summary.calib_path, &summary.calib_dir] {
        eprintln!("  {}", p.display());
    }
    if a.json {
        print_json(&serde_json::json!({
            "frames": summary.frames,
            "duration_s": summary.duration_s,
            "log": summary.log_path,
            "truth": summary.truth_path,
            "calibration": summary.calib_path,
            "calibration_views": summary.calib_dir,
        }))?;
    }
    Ok(())
}

fn simulate_with_progress(opts: &sim::SimOptions, out: &Path) -> Result<sim::SimSummary, Error> {
    let pb = bar(0, "rendering");
    let summary = sim::simulate(opts, out, &mut |done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    });
    pb.finish_and_clear();
    summary
}

fn run_evaluate(a: EvaluateArgs) -> Result<(), Error> {
    let e = eval::evaluate(&a.out_dir, &a.truth)?;
    print_evaluation(&e);
    if a.json {
        print_json(&e)?;
    }
    Ok(())
}

fn print_evaluation(e: &eval::Evaluation) {
    let s = &e.surface_all;
    eprintln!(
        "cloud to true surface: {} points, RMSE {:.3} mm, p95 {:.3} mm, max {:.3} mm",
        s.points, s.rmse_mm, s.p95_mm, s.max_mm
    );
    let s = &e.surface_pipe;
    eprintln!(
        "  pipe points only:    {} points, RMSE {:.3} mm, p95 {:.3} mm, max {:.3} mm",
        s.points, s.rmse_mm, s.p95_mm, s.max_mm
    );
    for l in e
        .diameter
        .iter()
        .chain(e.length.iter())
        .chain(e.segments.iter())
    {
        eprintln!(
            "{:<12} measured {:>8.2} mm  truth {:>8.2} mm  error {:>+7.3} mm ({:>+6.3} %)",
            l.name, l.measured_mm, l.truth_mm, l.error_mm, l.relative_error_pct
        );
    }
    for w in &e.warnings {
        eprintln!("warning: {w}");
    }
}

fn run_info(a: InfoArgs) -> Result<(), Error> {
    let reader = uwsld::log::LogReader::open(&a.log)?;
    let summary = reader.summary()?;
    if a.json {
        print_json(&summary)?;
    } else {
        eprint!("{}", summary.to_text());
    }
    Ok(())
}

fn run_demo(a: DemoArgs) -> Result<(), Error> {
    let started = std::time::Instant::now();
    let sim_dir = a.out.join("sim");
    let rec_dir = a.out.join("reconstruction");
    eprintln!(
        "1/3 simulating the built-in `demo` scenario into {}",
        sim_dir.display()
    );
    let opts = sim::SimOptions {
        scenario: "demo".into(),
        seed: 1,
        width: None,
        height: None,
        fps: None,
        speed_m_s: None,
    };
    simulate_with_progress(&opts, &sim_dir)?;
    let truth = sim::Truth::load(&sim_dir.join("truth.json"))?;
    eprintln!(
        "2/3 reconstructing {} (uniform speed {:.4} m/s)",
        sim_dir.join("log.mcap").display(),
        truth.motion.speed_m_s
    );
    let cfg = ReconstructConfig {
        calib: Some(sim_dir.join("truth_calib.json")),
        out_dir: rec_dir.clone(),
        speed_m_s: Some(truth.motion.speed_m_s),
        ..ReconstructConfig::default()
    };
    let out = reconstruct_with_progress(&sim_dir.join("log.mcap"), &cfg)?;
    print_reconstruction(&out);
    eprintln!(
        "3/3 evaluating against {}",
        sim_dir.join("truth.json").display()
    );
    let e = eval::evaluate(&rec_dir, &sim_dir.join("truth.json"))?;
    print_evaluation(&e);
    eprintln!(
        "demo finished in {:.1} s; outputs in {}",
        started.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
