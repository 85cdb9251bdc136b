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
    /// Reconstruct a log: stripe → light plane of the frame → 3D → world frame → pipe model
    /// or block dimensions; writes cloud.ply, report.json, report.html (one self-contained
    /// page) and trajectory.csv into --out.
    Reconstruct(ReconstructArgs),
    /// Calibrate the camera (and the laser plane) from checkerboard views: a folder of images
    /// or a log; writes calib.json plus ROS camera_info and OpenCV YAML beside it.
    #[command(long_about = CALIBRATE_HELP)]
    Calibrate(CalibrateArgs),
    /// Simulate an inspection: writes DIR/log.mcap, DIR/truth.json, DIR/truth_calib.json and
    /// the calibration views in DIR/calib/.
    Simulate(SimulateArgs),
    /// Compare a reconstruction (its --out directory) with the simulator's truth.json.
    Evaluate(EvaluateArgs),
    /// The pose stage alone: fuse IMU, DVL and image-aided velocity (dead reckoning, EKF or
    /// AEKF), write trajectory.csv into --out, and print the stream health, DVL outages and,
    /// when the log has /ground_truth/pose, the per-axis errors.
    Fuse(FuseArgs),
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
    /// Imaging mode (docs/MODES.md). auto: rotation when the servo sweeps and the platform
    /// stays put, translation-rotation when both move, translation when the servo holds still;
    /// report.json says which and why.
    #[arg(long, value_enum, default_value_t = ModeArg::Auto)]
    mode: ModeArg,
    /// The servo's angle feedback topic (sensor_msgs/msg/JointState), needed when the log has
    /// several.
    #[arg(long, value_name = "TOPIC")]
    topic_servo: Option<String>,
    /// How long the servo's angle feedback lags the sheet, in ms (its datasheet figure): each
    /// frame's sheet is taken at the reading this much later. Default 8, the design's servo.
    #[arg(
        long,
        value_name = "MS",
        default_value_t = 8.0,
        allow_negative_numbers = true
    )]
    servo_latency_ms: f64,
    /// Known uniform platform speed in m/s along the vehicle's x axis (the paper's uniform
    /// translation mode, constant attitude). With --image-aid on, the platform's sway about
    /// that line (its small departures over seconds, which move every profile along the pipe)
    /// is measured from the images and added; the speed stays the mean. Without --speed the
    /// pose comes from the fusion of the IMU, the DVL and (with --image-aid on) the images.
    #[arg(long, value_name = "M_PER_S", allow_negative_numbers = true)]
    speed: Option<f64>,
    /// Output directory (created if missing).
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Camera topic, needed when the log has several image topics.
    #[arg(long, value_name = "TOPIC")]
    topic_camera: Option<String>,
    #[command(flatten)]
    fusion: FusionArgs,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// `uwsld calibrate --help`.
const CALIBRATE_HELP: &str = "Calibrate the camera from views of a checkerboard.\n\n\
        INPUT is a folder of images (png, jpg, bmp, tif; gray or colour, all the same size) or \
        an MCAP log / rosbag2 folder with an image topic. Views without a board are skipped and \
        listed. The board is --board COLSxROWS --square METRES (inner corners, as OpenCV counts \
        them), or board.json ({\"cols\", \"rows\", \"square_m\"}) in the folder.\n\n\
        In air the model is pinhole-brown. Under water, give the flat port's geometry (--port \
        port.json, or port.json in the folder: normal, d0_m, glass_thickness_m, n_glass, \
        n_water) and the lens is estimated behind an exact refraction model (flat-port).\n\n\
        Files named laser_NN.png show the laser stripe on the board (laser_NN_board.png: the \
        same pose, laser off); with two or more poses the light plane is fitted too. A rotating \
        laser: angles.csv beside them (header file,angle_rad, one row per laser_NN.png: the \
        servo reading of the view), at least 2 readings with the stripe on 2 or more boards \
        each.\n\n\
        In a log (e.g. calib/laser_session.mcap) a frame is a laser view when the frame before \
        it shows the board at the same pose and the difference holds a stripe on the board; \
        its reading is the robust mean of JointState position[0] (e.g. /laser/joint_states) \
        within 0.4 s of the pair, camera stamps shifted by the extrinsics' \
        time_offset_camera_imu_s. Without a JointState topic the laser is fixed, and stripes \
        that do not share one plane are an error. board.json, port.json and mounting.json \
        are read beside the log as beside images.\n\n\
        The laser part of calib.json: a fixed laser's plane; a rotating laser's sheet at the \
        calibration reading nearest 0 (plane), its servo axis (point, direction), \
        angle_offset_rad (minus that reading) and calibrated_range_rad (the readings seen); \
        the sheet's lean towards the axis is fitted only when the sweep makes it observable \
        (else a warning).\n\n\
        `uwsld calibrate port` computes the lens-to-glass distance d0 of the single-viewpoint \
        approximation (paper section 4.1).";

#[derive(Args)]
#[command(
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    long_about = CALIBRATE_HELP
)]
struct CalibrateArgs {
    #[command(subcommand)]
    sub: Option<CalibrateSub>,
    /// Folder of checkerboard images (laser_NN.png, angles.csv), or an MCAP log / rosbag2
    /// folder (image topic, optional JointState).
    #[arg(required = true)]
    input: Option<PathBuf>,
    /// Board size in inner corners, COLSxROWS (e.g. 9x6); needs --square.
    #[arg(long, value_name = "COLSxROWS", value_parser = parse_board, requires = "square")]
    board: Option<(usize, usize)>,
    /// Square size in metres; needs --board.
    #[arg(long, value_name = "METRES", requires = "board")]
    square: Option<f64>,
    /// Output calibration file; the YAML exports are written beside it.
    #[arg(long, default_value = "calib.json")]
    out: PathBuf,
    /// Flat-port geometry (port.json); default: port.json in the input folder if present.
    #[arg(long, value_name = "FILE", conflicts_with = "in_air")]
    port: Option<PathBuf>,
    /// Ignore any port.json: a camera in air (model pinhole-brown).
    #[arg(long)]
    in_air: bool,
    /// For a log: use every N-th camera frame (default: all, or every N-th so that at most 200
    /// frames are used).
    #[arg(long, value_name = "N")]
    every: Option<usize>,
    /// For a log: the camera topic when there are several.
    #[arg(long, value_name = "TOPIC")]
    topic_camera: Option<String>,
    /// Copy the extrinsics (not estimated here) from this file: the vehicle's mounting
    /// drawing or an earlier calib.json. Default: mounting.json in the input folder, if any.
    #[arg(long, value_name = "FILE")]
    extrinsics: Option<PathBuf>,
    /// Write each view with detected corners and residual arrows into this folder.
    #[arg(long, value_name = "DIR")]
    debug_dir: Option<PathBuf>,
    /// Constrain fy = fx (square pixels).
    #[arg(long)]
    fix_aspect_ratio: bool,
    /// Estimate the skew term (default: zero skew, as in every modern sensor).
    #[arg(long)]
    estimate_skew: bool,
    /// Keep k3 at zero (advisable with few views or a narrow lens).
    #[arg(long)]
    fix_k3: bool,
    /// Keep p1, p2 at zero.
    #[arg(long)]
    fix_tangential: bool,
    /// Print every figure as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum CalibrateSub {
    /// The single-viewpoint approximation of a flat port: the lens-to-glass distance d0 that
    /// makes the refraction error vary least over the image (paper section 4.1).
    Port(PortArgs),
}

#[derive(Args)]
struct PortArgs {
    /// Glass thickness in metres (the paper: 5 mm JGS-2 quartz).
    #[arg(long, value_name = "METRES", default_value_t = 0.005)]
    glass_thickness: f64,
    /// Refractive index of the glass (JGS-2 quartz: 1.458).
    #[arg(long, default_value_t = 1.458)]
    n_glass: f64,
    /// Refractive index of the water (sea water about 1.34, fresh 1.333).
    #[arg(long, default_value_t = 1.333)]
    n_water: f64,
    /// Half the field of view the fit covers, degrees (in air, at the image corner).
    #[arg(long, value_name = "DEGREES", conflicts_with = "calib")]
    half_fov_deg: Option<f64>,
    /// Take the field of view from this calibration's lens and image size instead.
    #[arg(long, value_name = "FILE")]
    calib: Option<PathBuf>,
    /// Minimise the range (max − min) of the refraction error instead of its least-squares
    /// spread.
    #[arg(long)]
    range: bool,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn parse_board(s: &str) -> Result<(usize, usize), String> {
    let (c, r) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{s}' is not COLSxROWS (e.g. 9x6)"))?;
    let c: usize = c
        .trim()
        .parse()
        .map_err(|_| format!("'{c}' is not a number of columns"))?;
    let r: usize = r
        .trim()
        .parse()
        .map_err(|_| format!("'{r}' is not a number of rows"))?;
    if c < 2 || r < 2 {
        return Err(format!("{c}x{r}: a board has at least 2x2 inner corners"));
    }
    Ok((c, r))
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
    /// Scenario: `pipeline-a` (the paper's Pipeline A, defect-free: 1280x960, 30 fps, 3 mm/s,
    /// about 5700 frames), `pipeline-a-defects` / `pipeline-b-defects` (table 15's defects),
    /// `leakage-a` / `attachment-a` (305 and 452 mm plain pipes), `seabed-states-a` /
    /// `seabed-states-b` (buried, normal, exposed, suspended sections), `curved-a` /
    /// `curved-b` (bent pipes), `ovality-a` (pipeline A with two out-of-round sections),
    /// `pipeline-a-variable` (pipeline A starting at 3 mm/s, then fluctuating
    /// irregularly, with 0.1° attitude sway), `dvl-outage` (pipeline-a-variable at 320x240 and
    /// 10 fps with the DVL invalid for 20-40 s), `demo` (480x360, 10 fps, 15 mm/s), `tiny`
    /// (160x120, 5 fps, 20 mm/s), or `checkerboard-water` (only the calibration views, with
    /// pipeline A's camera). `--speed` sets the start speed of a variable-speed scenario.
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

#[derive(Clone, Copy, ValueEnum)]
enum MethodArg {
    Dr,
    Ekf,
    Aekf,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum OnOff {
    On,
    Off,
}

/// Pose-fusion flags, shared by `reconstruct` and `fuse`.
#[derive(Args)]
struct FusionArgs {
    /// Pose estimator: dead reckoning (paper eqs. 8-9), EKF, or the paper's adaptive EKF
    /// (Algorithm 2, with a covariance safeguard). `--fusion` and `--method` are the same flag.
    #[arg(long = "fusion", visible_alias = "method", value_enum, default_value_t = MethodArg::Aekf)]
    method: MethodArg,
    /// Estimate gyro and accelerometer biases in the filter (the paper's filter has none).
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    bias_states: OnOff,
    /// Measure the camera's motion from the ambient-lit images (stripe masked out, scaled by
    /// the laser's range) and fuse it; needs the calibration's camera and light plane. Off:
    /// IMU and DVL only (a DVL with ~1 mm/s noise drifts ~1 % of length at 3 mm/s). With
    /// --speed: on measures the sway about the uniform line, off keeps the line alone.
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    image_aid: OnOff,
    /// IMU topic, needed when the log has several.
    #[arg(long, value_name = "TOPIC")]
    topic_imu: Option<String>,
    /// DVL topic, needed when the log has several.
    #[arg(long, value_name = "TOPIC")]
    topic_dvl: Option<String>,
}

impl FusionArgs {
    fn config(&self) -> uwsld::nav::fusion::FusionConfig {
        use uwsld::nav::fusion::{FusionConfig, Method};
        FusionConfig {
            method: match self.method {
                MethodArg::Dr => Method::Dr,
                MethodArg::Ekf => Method::Ekf,
                MethodArg::Aekf => Method::Aekf,
            },
            bias_states: self.bias_states == OnOff::On,
            ..FusionConfig::default()
        }
    }
}

#[derive(Args)]
struct FuseArgs {
    /// The log: an .mcap file or a rosbag2 directory.
    log: PathBuf,
    #[command(flatten)]
    fusion: FusionArgs,
    /// Camera topic for the image aid, needed when the log has several image topics.
    #[arg(long, value_name = "TOPIC")]
    topic_camera: Option<String>,
    /// Calibration file with T_imu_camera, T_camera_dvl and the camera-IMU time offset, and
    /// the camera and light plane the image aid needs. Without it the DVL frame is taken as the
    /// IMU frame and there is no image aid.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Output directory for trajectory.csv (created if missing).
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Print the result as JSON on stdout.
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
        Command::Calibrate(a) => run_calibrate(a),
        Command::Simulate(a) => run_simulate(a),
        Command::Evaluate(a) => run_evaluate(a),
        Command::Fuse(a) => run_fuse(a),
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
    if !(a.servo_latency_ms.is_finite() && (0.0..=1000.0).contains(&a.servo_latency_ms)) {
        return Err(Error::Usage(format!(
            "--servo-latency-ms must be between 0 and 1000, got {}",
            a.servo_latency_ms
        )));
    }
    let defaults = ReconstructConfig::default();
    let cfg = ReconstructConfig {
        servo: uwsld::scan::ServoConfig {
            latency_s: a.servo_latency_ms * 1e-3,
            ..defaults.servo.clone()
        },
        calib: a.calib,
        out_dir: a.out,
        mode: a.mode.into(),
        speed_m_s: a.speed,
        topic_camera: a.topic_camera,
        topic_servo: a.topic_servo,
        fusion: a.fusion.config(),
        image_aid: a.fusion.image_aid == OnOff::On,
        topic_imu: a.fusion.topic_imu,
        topic_dvl: a.fusion.topic_dvl,
        ..defaults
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
    eprintln!("mode {}: {}", r.mode, r.mode_selection.reason);
    if let Some(s) = &r.servo {
        eprintln!(
            "servo {}: {} readings, {:.2}° .. {:.2}°; sheet {}; frames dropped: {} without a \
             reading, {} outside the calibrated range",
            s.topic,
            s.readings,
            s.min_reading_deg,
            s.max_reading_deg,
            if s.sheet_follows_servo {
                "follows the servo"
            } else {
                "fixed"
            },
            s.frames_without_reading,
            s.frames_out_of_range
        );
    }
    if let Some(n) = &r.motion.navigation {
        let failures: usize = n.image_aid.failures.values().sum();
        let dvl = n
            .dvl
            .as_ref()
            .map(|d| {
                format!(
                    "DVL {} accepted, {} rejected, {} invalid, {:.1} s of outage",
                    d.accepted, d.rejected, d.invalid, d.outage_s
                )
            })
            .unwrap_or_else(|| "no DVL".into());
        eprintln!(
            "pose: {}{}; image aid {} ({} measurements used, {} gated out, {} frames without); {}",
            n.method,
            if n.bias_states { " + bias states" } else { "" },
            if n.image_aid.enabled { "on" } else { "off" },
            n.image_aid.used,
            n.image_aid.rejected,
            failures,
            dvl
        );
    }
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
        None if r.dimensions.is_empty() => eprintln!("pipe: not found (see warnings)"),
        None => {}
    }
    if let Some(b) = &r.block {
        eprintln!(
            "block: heading {:.2}°, floor sigma {:.3} mm",
            b.yaw_deg, b.floor_sigma_mm
        );
    }
    for d in &r.dimensions {
        eprintln!(
            "  {:<3} {:>8.2} ± {:.2} mm  {}",
            d.name, d.measured_mm, d.uncertainty_mm, d.description
        );
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!("cloud:      {}", out.cloud_path.display());
    eprintln!("report:     {}", out.report_path.display());
    eprintln!("page:       {}", out.html_path.display());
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
        .chain(e.dimensions.iter())
    {
        eprintln!(
            "{:<12} measured {:>8.2} mm  truth {:>8.2} mm  error {:>+7.3} mm ({:>+6.3} %)",
            l.name, l.measured_mm, l.truth_mm, l.error_mm, l.relative_error_pct
        );
    }
    let d = &e.defects;
    if d.truth + d.reported > 0 {
        eprintln!(
            "defects: {} true, {} reported, {} matched, missed {:?}, false alarms {:?}",
            d.truth,
            d.reported,
            d.matched.len(),
            d.missed,
            d.false_alarms
        );
        for m in &d.matched {
            let size = match (m.size_error_mm, m.size_relative_error_pct) {
                (Some(e), Some(p)) => format!("  depth/height {e:+.3} mm ({p:+.2} %)"),
                _ => String::new(),
            };
            eprintln!(
                "  {:<6} as {:<6} {:<10}{} at {:+.2} mm {:+.1}°  length {:+.3} mm  width {:+.3} mm{size}",
                m.truth_id,
                m.measured_id,
                m.measured_kind,
                if m.kind_correct { "" } else { " (WRONG KIND)" },
                m.axial_error_mm,
                m.clock_error_deg,
                m.length_error_mm,
                m.width_error_mm,
            );
        }
    }
    for s in &e.states {
        let opt = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:+.2} mm"));
        eprintln!(
            "{} {:<2} state {:<10} truth {:<10}{}  embedment {}{}  gap {}  span {}",
            s.kind,
            s.segment,
            s.measured_state.as_deref().unwrap_or("unknown"),
            s.truth_state.as_deref().unwrap_or("—"),
            if s.correct { "" } else { " WRONG" },
            opt(s.embedment_error_mm),
            s.embedment_sigma_mm
                .map_or(String::new(), |v| format!(" (σ {v:.2})")),
            opt(s.gap_error_mm),
            opt(s.span_length_error_mm)
        );
    }
    for o in &e.ovality {
        let measured = match (o.measured_mm, o.sigma_mm) {
            (Some(m), Some(s)) => format!("{m:.3} ± {s:.3} mm"),
            _ => "not measured".into(),
        };
        let axis = o
            .major_axis_error_deg
            .map_or(String::new(), |a| format!("  major axis {a:+.1}°"));
        eprintln!(
            "section {:<2} out-of-roundness {measured}  truth {:.3} mm{}{axis}",
            o.segment,
            o.truth_mm,
            o.error_mm
                .map_or(String::new(), |e| format!("  error {e:+.3} mm"))
        );
    }
    for w in &e.warnings {
        eprintln!("warning: {w}");
    }
}

fn run_fuse(a: FuseArgs) -> Result<(), Error> {
    use uwsld::fuse_run::{self, FuseRunConfig};
    let cfg = FuseRunConfig {
        fusion: a.fusion.config(),
        calib: a.calib,
        out_dir: a.out,
        image_aid: a.fusion.image_aid == OnOff::On,
        topic_camera: a.topic_camera.clone(),
        topic_imu: a.fusion.topic_imu.clone(),
        topic_dvl: a.fusion.topic_dvl.clone(),
    };
    let out = fuse_run::run(&a.log, &cfg)?;
    for s in &out.streams {
        eprintln!(
            "{:<20} {:>7} samples  {:>7.2} Hz  jitter {:.2e} s  gaps {}  duplicates {}  \
             out of order {}  invalid {}",
            s.topic,
            s.count,
            s.rate_hz,
            s.jitter_s,
            s.gaps.len(),
            s.duplicates,
            s.out_of_order,
            s.invalid
        );
    }
    let h = &out.dvl_health;
    eprintln!(
        "DVL health: {} accepted, {} rejected, {} invalid; {} outage(s), {:.1} s",
        h.accepted,
        h.rejected,
        h.invalid,
        h.outages.len(),
        h.outage_s
    );
    eprintln!(
        "method {}{}: gyro bias [{:+.2e}, {:+.2e}, {:+.2e}] rad/s, accel bias [{:+.2e}, \
         {:+.2e}, {:+.2e}] m/s²",
        out.method.as_str(),
        if out.bias_states {
            " (bias states)"
        } else {
            ""
        },
        out.gyro_bias_rad_s[0],
        out.gyro_bias_rad_s[1],
        out.gyro_bias_rad_s[2],
        out.accel_bias_m_s2[0],
        out.accel_bias_m_s2[1],
        out.accel_bias_m_s2[2]
    );
    if out.visual_used + out.visual_rejected > 0 || !out.image_aid_failures.is_empty() {
        let failures: Vec<String> = out
            .image_aid_failures
            .iter()
            .map(|(k, n)| format!("{n} {k}"))
            .collect();
        eprintln!(
            "image aid: {} measurements used, {} gated out; frames without one: {}",
            out.visual_used,
            out.visual_rejected,
            if failures.is_empty() {
                "none".to_string()
            } else {
                failures.join(", ")
            }
        );
    }
    if let Some(e) = &out.errors {
        eprintln!(
            "errors against {} ({} poses, {:.3} m travelled):",
            fuse_run::GROUND_TRUTH_TOPIC,
            e.samples,
            e.distance_m
        );
        eprintln!("axis      MAE/m       ME/m       SD/m     RMSE/m");
        for (name, ax) in ["x", "y", "z"].iter().zip(&e.axes) {
            eprintln!(
                "{name:<4} {:>10.6} {:>10.6} {:>10.6} {:>10.6}",
                ax.mae_m, ax.me_m, ax.sd_m, ax.rmse_m
            );
        }
        eprintln!(
            "final error {:.6} m, max error {:.6} m ({:.3} % of the distance travelled)",
            e.final_error_m,
            e.max_error_m,
            100.0 * e.max_error_m / e.distance_m.max(1e-12)
        );
        let a = &e.aligned;
        eprintln!(
            "after rigid alignment (removes the level frame's constant tilt): MAE x/y/z \
             {:.6} {:.6} {:.6} m, max error {:.6} m ({:.3} % of the distance travelled)",
            a.axes[0].mae_m,
            a.axes[1].mae_m,
            a.axes[2].mae_m,
            a.max_error_m,
            100.0 * a.max_error_m / e.distance_m.max(1e-12)
        );
    }
    for w in &out.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!(
        "trajectory: {} ({} rows)",
        out.trajectory_path.display(),
        out.trajectory_rows
    );
    if a.json {
        print_json(&out)?;
    }
    Ok(())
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
    use uwsld::calib::run::{self as calrun, CalibrateConfig};
    let started = std::time::Instant::now();
    let sim_dir = a.out.join("sim");
    let rec_dir = a.out.join("reconstruction");
    let calib_path = a.out.join("calib.json");
    eprintln!(
        "1/4 simulating the built-in `demo` scenario into {}",
        sim_dir.display()
    );
    let opts = sim::SimOptions::named("demo", 1);
    simulate_with_progress(&opts, &sim_dir)?;
    let views = sim_dir.join("calib");
    eprintln!(
        "2/4 calibrating the camera and laser from the simulated views in {}",
        views.display()
    );
    let pb = bar(0, "views");
    let outcome = calrun::calibrate(&views, &CalibrateConfig::default(), &mut |p| {
        if let calrun::Progress::Views { done, total } = p {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        }
    });
    pb.finish_and_clear();
    let outcome = outcome?;
    calrun::write_calibration(&outcome.calibration, &calib_path)?;
    let r = &outcome.report;
    eprintln!(
        "    {} of {} views, reprojection RMS {:.3} px, {}",
        r.views_used,
        r.views_total,
        r.rms_px,
        if r.reliable { "reliable" } else { "UNRELIABLE" }
    );
    let truth_calib = uwsld::calib::CalibrationFile::load(&sim_dir.join("truth_calib.json"))?;
    let ce = eval::calib::compare(&outcome.calibration, &truth_calib);
    eprintln!(
        "    against the simulator's truth: fx {:+.3} %, fy {:+.3} %, cx {:+.3} %, cy {:+.3} %, \
         lens up to {:.3} px{}",
        ce.fx_pct,
        ce.fy_pct,
        ce.cx_pct,
        ce.cy_pct,
        ce.max_lens_displacement_px,
        match (ce.plane_normal_deg, ce.plane_offset_mm) {
            (Some(a), Some(d)) => format!(", light plane {a:.3}° / {d:.3} mm"),
            _ => String::new(),
        }
    );
    for w in &r.warnings {
        eprintln!("    warning: {w}");
    }
    eprintln!(
        "3/4 reconstructing {} with {} (pose: AEKF over IMU, DVL and image-aided velocity)",
        sim_dir.join("log.mcap").display(),
        calib_path.display(),
    );
    let cfg = ReconstructConfig {
        calib: Some(calib_path.clone()),
        out_dir: rec_dir.clone(),
        ..ReconstructConfig::default()
    };
    let out = reconstruct_with_progress(&sim_dir.join("log.mcap"), &cfg)?;
    print_reconstruction(&out);
    eprintln!(
        "4/4 evaluating against {}",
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

fn run_calibrate(a: CalibrateArgs) -> Result<(), Error> {
    use uwsld::calib::run::{self as calrun, CalibrateConfig, PortSource};
    if let Some(CalibrateSub::Port(p)) = a.sub {
        return run_calibrate_port(p);
    }
    let input = a
        .input
        .ok_or_else(|| Error::Usage("give the folder of checkerboard images or a log".into()))?;
    let mut cfg = CalibrateConfig {
        board: match (a.board, a.square) {
            (Some((cols, rows)), Some(square_m)) => Some(uwsld::calib::BoardSpec {
                cols,
                rows,
                square_m,
            }),
            _ => None,
        },
        port: match (a.port, a.in_air) {
            (Some(p), _) => PortSource::File(p),
            (None, true) => PortSource::None,
            (None, false) => PortSource::Auto,
        },
        extrinsics_from: a.extrinsics,
        debug_dir: a.debug_dir,
        ..CalibrateConfig::default()
    };
    cfg.log.every = a.every;
    cfg.log.topic_camera = a.topic_camera;
    cfg.intrinsics.fix_aspect_ratio = a.fix_aspect_ratio;
    cfg.intrinsics.fix_skew = !a.estimate_skew;
    cfg.intrinsics.fix_k3 = a.fix_k3;
    cfg.intrinsics.fix_tangential = a.fix_tangential;

    let pb = bar(0, "views");
    let outcome = calrun::calibrate(&input, &cfg, &mut |p| match p {
        calrun::Progress::Views { done, total } => {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        }
        calrun::Progress::Stage(s) => pb.set_message(s),
    });
    pb.finish_and_clear();
    let outcome = outcome?;
    let written = calrun::write_calibration(&outcome.calibration, &a.out)?;
    print_calibration(&outcome.report);
    for p in &written {
        eprintln!("wrote {}", p.display());
    }
    if a.json {
        print_json(&outcome.report)?;
    }
    Ok(())
}

fn print_calibration(r: &uwsld::calib::run::CalibrationReport) {
    eprintln!(
        "{:<28} {:>8} {:>8} {:>9} {:>8} {:>9}",
        "view", "status", "corners", "rms px", "outliers", "detect ms"
    );
    for v in &r.views {
        let rms = v
            .rms_px
            .map(|x| format!("{x:.4}"))
            .unwrap_or_else(|| "-".into());
        let status = if v.status == "used" && !v.complete {
            "partial".to_string()
        } else {
            v.status.clone()
        };
        eprintln!(
            "{:<28} {:>8} {:>8} {:>9} {:>8} {:>9.1}",
            v.name, status, v.corners, rms, v.outliers, v.detect_ms
        );
    }
    for s in &r.skipped {
        eprintln!("skipped {}: {}", s.name, s.reason);
    }
    let [fx, fy, cx, cy, skew] = r.k;
    let [sfx, sfy, scx, scy, _] = r.std_dev_k;
    eprintln!(
        "{} board {}x{} ({} m squares): {} of {} views used, {} corner outliers dropped",
        r.model,
        r.board.cols,
        r.board.rows,
        r.board.square_m,
        r.views_used,
        r.views_total,
        r.outliers_dropped
    );
    eprintln!(
        "fx {fx:.3} ± {sfx:.3}  fy {fy:.3} ± {sfy:.3}  cx {cx:.3} ± {scx:.3}  cy {cy:.3} ± {scy:.3}  skew {skew:.4}"
    );
    let d = r.dist;
    let s = r.std_dev_dist;
    eprintln!(
        "k1 {:.5} ± {:.5}  k2 {:.5} ± {:.5}  p1 {:.6} ± {:.6}  p2 {:.6} ± {:.6}  k3 {:.5} ± {:.5}",
        d[0], s[0], d[1], s[1], d[2], s[2], d[3], s[3], d[4], s[4]
    );
    eprintln!(
        "reprojection RMS {:.4} px ({} LM iterations{})",
        r.rms_px,
        r.iterations,
        if r.converged { "" } else { ", NOT converged" }
    );
    if let Some(l) = &r.laser {
        match &l.rotation {
            None => eprintln!(
                "light plane [{:.6}, {:.6}, {:.6}, {:.6}] from {} points, RMS {:.3} mm",
                l.plane[0], l.plane[1], l.plane[2], l.plane[3], l.points, l.rms_mm
            ),
            Some(rot) => {
                eprintln!("rotating laser: {} servo readings", rot.angles.len());
                for a in &rot.angles {
                    let own = match (a.plane_rms_mm, a.model_vs_plane_deg, a.model_vs_plane_mm) {
                        (Some(rms), Some(deg), Some(mm)) => format!(
                            "own plane RMS {rms:.3} mm, model {deg:.4}° / {mm:.3} mm from it"
                        ),
                        _ => "a line only (joint fit)".to_string(),
                    };
                    eprintln!(
                        "  reading {:+.4} rad ({:+.2}°): {} view(s), {} points, model RMS {:.3} mm, {own}",
                        a.reading_rad,
                        a.reading_rad.to_degrees(),
                        a.views.len(),
                        a.points,
                        a.model_rms_mm
                    );
                }
                let [dx, dy, dz] = rot.axis_direction;
                let [px, py, pz] = rot.axis_point;
                eprintln!(
                    "axis direction [{dx:.6}, {dy:.6}, {dz:.6}] (± {:.4}° formal) through \
                     [{:.2}, {:.2}, {:.2}] mm, {:.3} mm from the sheet{}; angle offset {:.5} rad",
                    rot.axis_direction_sd_deg,
                    px * 1e3,
                    py * 1e3,
                    pz * 1e3,
                    rot.axis_distance_mm,
                    if rot.axis_distance_observable {
                        ""
                    } else {
                        " (assumed)"
                    },
                    rot.angle_offset_rad
                );
                eprintln!(
                    "sheet lean towards the axis {:.3}° ({}, ± {:.2}° when free)",
                    rot.sheet_lean_deg,
                    if rot.cone_free { "fitted" } else { "fixed" },
                    rot.cone_sd_deg
                );
                eprintln!(
                    "sheet model from {} points, RMS {:.3} mm, calibrated readings {:.4} .. {:.4} rad",
                    l.points,
                    l.rms_mm,
                    rot.calibrated_range_rad[0],
                    rot.calibrated_range_rad[1]
                );
            }
        }
    }
    let g = &r.diagnostics;
    eprintln!(
        "view spread: board normals up to {:.1}° apart, {:.0} % of the image covered, field of view {:.1}°",
        g.tilt_spread_deg,
        100.0 * g.coverage,
        g.fov_deg
    );
    if !r.reliable {
        eprintln!("WARNING: this calibration is UNRELIABLE");
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
}

fn run_calibrate_port(a: PortArgs) -> Result<(), Error> {
    use uwsld::camera::port::{
        optimal_d0, optimal_d0_for_image, PortSpec, SpreadCriterion, SvpConfig,
    };
    let spec = PortSpec {
        glass_thickness_m: a.glass_thickness,
        n_glass: a.n_glass,
        n_water: a.n_water,
    };
    let cfg = SvpConfig {
        criterion: if a.range {
            SpreadCriterion::Range
        } else {
            SpreadCriterion::LeastSquares
        },
        ..SvpConfig::default()
    };
    let fit = match (&a.calib, a.half_fov_deg) {
        (Some(path), _) => {
            let c = uwsld::calib::CalibrationFile::load(path)?;
            let lens = uwsld::camera::PinholeBrown::from_calib(&c.camera);
            optimal_d0_for_image(&spec, &lens, c.camera.width, c.camera.height, &cfg)?
        }
        (None, Some(deg)) => optimal_d0(&spec, deg.to_radians(), &cfg)?,
        (None, None) => {
            return Err(Error::Usage(
                "give the field of view: --half-fov-deg DEGREES, or --calib calib.json for a \
                 calibrated lens"
                    .into(),
            ))
        }
    };
    eprintln!(
        "glass {:.4} m, n_glass {}, n_water {}, half field of view {:.2}°",
        spec.glass_thickness_m,
        spec.n_glass,
        spec.n_water,
        fit.max_air_angle_rad.to_degrees()
    );
    eprintln!(
        "optimal lens-to-glass distance d0 = {:.4} mm; refraction error Δd then spans {:.4} .. \
         {:.4} mm (mean {:.4}, sd {:.5} mm)",
        fit.d0_m * 1e3,
        fit.delta_d_min_m * 1e3,
        fit.delta_d_max_m * 1e3,
        fit.delta_d_mean_m * 1e3,
        fit.delta_d_std_m * 1e3
    );
    if a.json {
        print_json(&serde_json::json!({
            "glass_thickness_m": spec.glass_thickness_m,
            "n_glass": spec.n_glass,
            "n_water": spec.n_water,
            "half_fov_rad": fit.max_air_angle_rad,
            "criterion": if a.range { "range" } else { "least-squares" },
            "d0_m": fit.d0_m,
            "delta_d_min_m": fit.delta_d_min_m,
            "delta_d_max_m": fit.delta_d_max_m,
            "delta_d_mean_m": fit.delta_d_mean_m,
            "delta_d_std_m": fit.delta_d_std_m,
        }))?;
    }
    Ok(())
}
