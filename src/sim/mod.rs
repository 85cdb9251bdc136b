//! The simulator: the project's ground truth. It renders what a downward-looking camera behind a
//! flat port sees of a laser sheet sweeping a flanged pipe on a sandy seabed (or the stepped
//! calibration block of the paper's table 9 on a flat floor, [`block`]), the sheet fixed or
//! turned by the servo ([`servo`]), and what the IMU, DVL and laser servo report, from its own physics (exact flat-port refraction, Brown–Conrady
//! distortion, sensor noise models), never from the reconstruction's code.
//!
//! Frames: sim world (z up, seabed mean at z = 0, pipe axis along +x at y = 0); `base` (REP-103,
//! = IMU) moves along +x; camera optical frame looks straight down (camera x = base −y,
//! camera y = base −x, camera z = base −z).
//!
//! Clocks: sim time 0 is header stamp [`sensors::EPOCH_NS`]; IMU, DVL, servo and ground truth
//! are stamped in sim time; camera stamps follow Kalibr's convention
//! t_imu = t_camera_stamp + `time_offset_camera_imu_s` (plus σ 0.3 ms jitter), and each image
//! shows the scene at that true time.
//!
//! Scenarios and all their defaults: [`config::ScenarioConfig::pipeline_a`].
//!
//! Outputs of [`simulate`]: `log.mcap` (topics in [`TOPICS`], log time = header stamp),
//! `truth.json` ([`Truth`]), `truth_calib.json` (the true calibration) and `calib/`, the
//! calibration session at the scenario's camera ([`board`]). A calibration-only scenario
//! (`checkerboard-water`) writes only `calib/` and `truth_calib.json`.
pub mod block;
pub mod board;
pub mod config;
pub mod curved;
pub mod motion;
pub mod noise;
pub mod optics;
pub mod relief;
pub mod render;
pub mod scene;
pub mod sensors;
pub mod servo;
pub mod truth;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use config::ScenarioConfig;
pub use scene::{Scene, SceneSpec};
pub use truth::Truth;

use crate::calib::{
    Axis, CalibrationFile, CameraCalib, Extrinsics, FlatPort as CalibPort, LaserCalib,
    CALIBRATION_FORMAT,
};
use crate::error::{Error, Result};
use crate::log::msg::{CameraInfoMsg, Header, ImageMsg, Message, MessageKind};
use crate::log::{LogWriter, TopicId, WriterOptions};
use optics::{BrownConrady, CameraModel, FlatPort, Intrinsics};
use scene::{DefectKind, PipeSpec, SeabedSpec, SegmentKind, SegmentSpec};

/// What the user asks for; `None` keeps the scenario's value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimOptions {
    pub scenario: String,
    pub seed: u64,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub fps: Option<f64>,
    pub speed_m_s: Option<f64>,
}

impl SimOptions {
    /// A named scenario at its own settings.
    pub fn named(scenario: &str, seed: u64) -> Self {
        SimOptions {
            scenario: scenario.into(),
            seed,
            ..SimOptions::default()
        }
    }
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            scenario: "pipeline-a".into(),
            seed: 1,
            width: None,
            height: None,
            fps: None,
            speed_m_s: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    /// 0 for a calibration-only scenario.
    pub frames: usize,
    pub duration_s: f64,
    /// `None` for a calibration-only scenario.
    pub log_path: Option<PathBuf>,
    pub truth_path: Option<PathBuf>,
    /// truth_calib.json.
    pub calib_path: PathBuf,
    /// The calibration views (`DIR/calib/`).
    pub calib_dir: PathBuf,
    pub calib_views: usize,
    pub laser_views: usize,
}

pub fn scenario_names() -> &'static [&'static str] {
    config::SCENARIOS
}

/// The scenario configuration with the user's overrides applied and checked.
pub fn scenario_config(opts: &SimOptions) -> Result<ScenarioConfig> {
    let mut cfg = ScenarioConfig::by_name(&opts.scenario).ok_or_else(|| {
        Error::Usage(format!(
            "unknown scenario \"{}\" (known: {})",
            opts.scenario,
            scenario_names().join(", ")
        ))
    })?;
    if let Some(w) = opts.width {
        if !(16..=8192).contains(&w) {
            return Err(Error::Usage(format!("width {w} out of range 16..=8192")));
        }
        cfg.camera.width = w;
    }
    if let Some(h) = opts.height {
        if !(16..=8192).contains(&h) {
            return Err(Error::Usage(format!("height {h} out of range 16..=8192")));
        }
        cfg.camera.height = h;
    }
    if let Some(f) = opts.fps {
        if !(f.is_finite() && f > 0.0 && f <= 1000.0) {
            return Err(Error::Usage(format!("fps {f} must be in (0, 1000]")));
        }
        cfg.camera.fps = f;
    }
    if let Some(s) = opts.speed_m_s {
        if !(s.is_finite() && s > 0.0 && s <= 2.0) {
            return Err(Error::Usage(format!("speed {s} m/s must be in (0, 2]")));
        }
        cfg.motion.speed_m_s = s;
    }
    Ok(cfg)
}

/// The true camera of a scenario (in-air intrinsics scale with the resolution).
pub fn camera_model(cfg: &ScenarioConfig) -> CameraModel {
    let c = &cfg.camera;
    let (w, h) = (c.width as f64, c.height as f64);
    let f = c.focal_per_width * w;
    let tilt = Rotation3::from_euler_angles(
        c.port_tilt_deg[0].to_radians(),
        c.port_tilt_deg[1].to_radians(),
        0.0,
    );
    CameraModel {
        width: c.width,
        height: c.height,
        k: Intrinsics {
            fx: f,
            fy: f,
            cx: 0.5 * (w - 1.0) + c.principal_offset[0] * w,
            cy: 0.5 * (h - 1.0) + c.principal_offset[1] * h,
            skew: 0.0,
        },
        dist: BrownConrady::from_array(c.dist),
        port: FlatPort {
            normal: tilt * Vector3::z(),
            d0: c.port_d0_m,
            thickness: c.glass_thickness_m,
            n_glass: c.n_glass,
            n_water: c.n_water,
        },
    }
}

/// Pipeline geometry: sections and flanges along +x from x = 0, resting on the flanges.
pub fn scene_spec(cfg: &ScenarioConfig, seed: u64) -> SceneSpec {
    let sc = &cfg.scene;
    let seabed = SeabedSpec {
        seed: noise::mix(seed, noise::stream::SCENE),
        octaves: sc.seabed_octaves.clone(),
        grid_m: sc.seabed_grid_m,
        x_range: [-0.45, 0.95],
        y_range: [-0.35, 0.35],
        relief: None,
    };
    let texture_seed = noise::mix(seed, noise::stream::SCENE + 100);
    if let Some(b) = &sc.block {
        return block_scene_spec(b, seabed, texture_seed);
    }
    if let Some(c) = &sc.curved {
        return curved::scene_spec(sc, c, seabed, texture_seed);
    }
    let (rp, rf) = (0.5 * sc.pipe_diameter_m, 0.5 * sc.flange_diameter_m);
    let mut segments = Vec::new();
    let mut x = 0.0;
    for i in 0..sc.sections.max(1) {
        if i > 0 {
            segments.push(SegmentSpec {
                kind: SegmentKind::Flange,
                start_m: x,
                length_m: sc.flange_length_m,
                radius_m: rf,
                wall_m: None,
                ovality: None,
            });
            x += sc.flange_length_m;
        }
        segments.push(SegmentSpec {
            kind: SegmentKind::Section,
            start_m: x,
            length_m: sc.section_length_m,
            radius_m: rp,
            wall_m: sc.wall_thickness_m,
            ovality: sc.section_ovality.get(i).copied().flatten(),
        });
        x += sc.section_length_m;
    }
    let mut pipe = PipeSpec {
        start: [0.0, 0.0, 0.0],
        direction: [1.0, 0.0, 0.0],
        segments,
        bend: None,
    };
    let mut spec = SceneSpec {
        pipe: Some(pipe.clone()),
        block: None,
        defects: sc.defects.clone(),
        seabed,
        texture_seed,
    };
    // The pipe rests on whichever supports stand highest on the local sand.
    let probe = Scene::new(&spec);
    let supports: Vec<(f64, f64)> = pipe
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Flange)
        .map(|s| (s.start_m + 0.5 * s.length_m, s.radius_m))
        .collect();
    let supports = if supports.is_empty() {
        vec![(0.0, rp), (x, rp)]
    } else {
        supports
    };
    let axis_z = supports
        .iter()
        .map(|&(sx, r)| {
            // Highest sand under the support's footprint.
            (-4..=4)
                .map(|k| {
                    probe
                        .seabed_height(sx + k as f64 * 0.25 * sc.flange_length_m, 0.0)
                        .0
                })
                .fold(f64::MIN, f64::max)
                + r
        })
        .fold(f64::MIN, f64::max);
    pipe.start = [0.0, 0.0, axis_z];
    spec.pipe = Some(pipe);
    if let Some(relief) = &sc.relief {
        spec.seabed.relief = Some(relief_spec(relief, &spec));
    }
    spec
}

// ---- SIMDEF: seabed relief per section ----

/// The relief that gives each section its designed embedment over the base seabed of `spec`
/// (which has none yet): one zone per section from joint to joint (joints at the flanges'
/// centres), each level set against the base sand's mean under that section's central 60 %.
fn relief_spec(cfg: &config::ReliefConfig, spec: &SceneSpec) -> relief::ReliefSpec {
    let base = Scene::new(spec);
    let segments = spec
        .pipe
        .as_ref()
        .map(|p| p.segments.as_slice())
        .unwrap_or_default();
    let axis_z = spec.pipe.as_ref().map(|p| p.start[2]).unwrap_or(0.0);
    let end = base.pipe_length();
    let sections: Vec<&SegmentSpec> = segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Section)
        .collect();
    // A joint is the middle of whatever lies between two sections.
    let joints: Vec<f64> = sections
        .windows(2)
        .map(|w| 0.5 * (w[0].start_m + w[0].length_m + w[1].start_m))
        .collect();
    let zones = sections
        .iter()
        .zip(&cfg.section_embedment_m)
        .enumerate()
        .map(|(i, (s, &e))| {
            let x0 = if i == 0 {
                -0.5 * cfg.end_blend_m
            } else {
                joints[i - 1]
            };
            let x1 = joints
                .get(i)
                .copied()
                .unwrap_or(end + 0.5 * cfg.end_blend_m);
            let bottom = axis_z - s.radius_m;
            let sand = relief::mean_seabed_under_axis(&base, s.start_m, s.start_m + s.length_m);
            relief::ReliefZone {
                x: [x0, x1],
                level_m: bottom + e - sand,
            }
        })
        .collect();
    let od = sections.first().map(|s| 2.0 * s.radius_m).unwrap_or(0.0);
    let mut out = relief::ReliefSpec {
        zones,
        blend_m: cfg.blend_m,
        end_blend_m: cfg.end_blend_m,
        flat_half_width_m: cfg.flat_half_width_od * od,
        lateral_blend_m: cfg.lateral_blend_m,
    };
    let flanges = segments.iter().filter(|s| s.kind == SegmentKind::Flange);
    for (i, (f, &target)) in flanges.zip(&cfg.flange_embedment_m).enumerate() {
        let (Some(&joint), true) = (joints.get(i), i + 1 < out.zones.len()) else {
            break;
        };
        let (x0, x1) = (f.start_m, f.start_m + f.length_m);
        let base_sand = relief::mean_seabed_under_axis(&base, x0, x1);
        let bottom = axis_z - f.radius_m;
        // The flange's embedment with the step centred at `joint + shift`; monotonic in the
        // shift (the step's level difference has one sign).
        let embedment = |out: &mut relief::ReliefSpec, shift: f64| {
            out.zones[i].x[1] = joint + shift;
            out.zones[i + 1].x[0] = joint + shift;
            base_sand + relief::mean_along_axis(out, x0, x1) - bottom
        };
        let (mut lo, mut hi) = (-cfg.max_step_shift_m, cfg.max_step_shift_m);
        let rising = embedment(&mut out, hi) > embedment(&mut out, lo);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if (embedment(&mut out, mid) < target) == rising {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        embedment(&mut out, 0.5 * (lo + hi));
    }
    out
}

// ---- end SIMDEF ----

/// The block scene: the block's centre at (`centre_x_m`, 0) on the floor, turned by its yaw.
fn block_scene_spec(b: &config::BlockConfig, seabed: SeabedSpec, texture_seed: u64) -> SceneSpec {
    let (mut u, mut v) = (
        [f64::INFINITY, f64::NEG_INFINITY],
        [f64::INFINITY, f64::NEG_INFINITY],
    );
    for t in &b.tiers {
        u = [u[0].min(t.u[0]), u[1].max(t.u[1])];
        v = [v[0].min(t.v[0]), v[1].max(t.v[1])];
    }
    let (uc, vc) = (0.5 * (u[0] + u[1]), 0.5 * (v[0] + v[1]));
    let yaw = b.yaw_deg.to_radians();
    let (s, c) = yaw.sin_cos();
    SceneSpec {
        pipe: None,
        block: Some(block::BlockSpec {
            origin: [b.centre_x_m - (c * uc - s * vc), -(s * uc + c * vc)],
            yaw_rad: yaw,
            tiers: b.tiers.clone(),
        }),
        defects: Vec::new(),
        seabed,
        texture_seed,
    }
}

/// Everything derived from the options before any pixel is rendered.
pub struct Plan {
    pub cfg: ScenarioConfig,
    pub seed: u64,
    pub spec: SceneSpec,
    pub scene: Scene,
    pub cam: CameraModel,
    pub traj: motion::Trajectory,
    /// The true sheet angle φ(t).
    pub servo: servo::ServoMotion,
    pub t_base_dvl: Isometry3<f64>,
    pub frames: usize,
    /// Sim time of the first exposure and the end of all sensor streams, s.
    pub t_first: f64,
    pub t_end: f64,
}

pub fn t_base_dvl(cfg: &ScenarioConfig) -> Isometry3<f64> {
    let d = &cfg.dvl;
    let r = Rotation3::from_euler_angles(
        d.rpy_base_dvl_deg[0].to_radians(),
        d.rpy_base_dvl_deg[1].to_radians(),
        d.rpy_base_dvl_deg[2].to_radians(),
    );
    Isometry3::from_parts(
        Translation3::from(Vector3::from(d.t_base_dvl_m)),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// The extrinsics as the vehicle's mounting drawing states them, which is what a user has
/// before any extrinsic calibration: lever arms as designed, orientations at their nominal
/// right angles (the simulated DVL is mounted a fraction of a degree off its drawing), and no
/// knowledge of the camera–IMU time offset.
pub fn mounting_drawing(cfg: &ScenarioConfig) -> Extrinsics {
    let mut nominal = cfg.clone();
    for a in nominal.dvl.rpy_base_dvl_deg.iter_mut() {
        *a = (*a / 90.0).round() * 90.0;
    }
    let t_bc = render::t_base_camera(&nominal);
    let t_cd = t_bc.inverse() * t_base_dvl(&nominal);
    Extrinsics {
        t_imu_camera: crate::calib::row_major_from_rigid(&t_bc),
        t_camera_dvl: crate::calib::row_major_from_rigid(&t_cd),
        time_offset_camera_imu_s: 0.0,
    }
}

pub fn plan(opts: &SimOptions) -> Result<Plan> {
    plan_for(scenario_config(opts)?, opts.seed)
}

/// [`plan`] for a scenario configuration given in full (a named scenario altered, e.g. to
/// compare two motions over one scene).
pub fn plan_for(cfg: ScenarioConfig, seed: u64) -> Result<Plan> {
    use rand::RngExt;
    let spec = scene_spec(&cfg, seed);
    let scene = Scene::new(&spec);
    let cam = camera_model(&cfg);
    let m = &cfg.motion;
    let t_bc = render::t_base_camera(&cfg);
    let t_first = 0.2;
    let servo_motion = servo::ServoMotion::from_config(&cfg, t_first);
    let base_z = m.camera_height_m - cfg.camera.t_base_camera_m[2];
    // Where the stripe meets the pipe axis line, relative to the base, for the lowest and
    // highest surface heights and the sheet at both ends of its sweep: the run starts with the
    // whole stripe before the pipe and ends with it past the far end.
    let cam0 = Isometry3::translation(0.0, m.lateral_offset_m, base_z) * t_bc;
    let top = match &spec.pipe {
        Some(pipe) => pipe.start[2] + scene_top_above_axis(&spec) + 0.005,
        None => scene.object_top_z() + 0.005,
    };
    let (mut a_lo, mut a_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for angle in servo_motion.range() {
        let sheet = render::LaserSheet::from_config(&cfg, angle);
        let e = cam0 * sheet.emitter;
        let n = cam0.rotation * sheet.normal;
        if n.x.abs() < 1e-6 {
            return Err(Error::Usage(
                "the laser sheet is parallel to the direction of travel".into(),
            ));
        }
        let stripe_x = |z: f64| e.x - (n.y * (0.0 - e.y) + n.z * (z - e.z)) / n.x;
        for x in [stripe_x(-0.01), stripe_x(top)] {
            a_lo = a_lo.min(x);
            a_hi = a_hi.max(x);
        }
    }
    let object_x = match scene.block() {
        Some(b) => b.x_range(),
        None => scene.pipe_axial_extent(),
    };
    let stationary = m.speed_m_s == 0.0;
    let x_start = if stationary {
        // Over the object's centre: the camera (not the base) above it.
        0.5 * (object_x[0] + object_x[1]) - cfg.camera.t_base_camera_m[0]
    } else {
        object_x[0] - m.margin_m - a_hi
    };
    let x_end = object_x[1] + m.margin_m - a_lo;
    let speed_profile = m
        .speed_fluctuation
        .enabled
        .then(|| speed_profile(&m.speed_fluctuation, seed));
    // The stripe crosses the scene between the first exposure and the time the track's
    // progress has covered it at the start speed (progress is t itself at constant speed).
    let progress = |t: f64| match &speed_profile {
        None => t,
        Some(s) => t + s.integral(t),
    };
    let duration = match &speed_profile {
        _ if stationary => match servo_motion.end_s() {
            Some(end) if !servo_motion.is_fixed() => end - t_first,
            _ => {
                return Err(Error::Usage(format!(
                "scenario {}: a stationary platform needs a servo sweep with a number of passes",
                cfg.name
            )))
            }
        },
        None => (x_end - x_start) / m.speed_m_s,
        Some(s) => {
            let target = progress(t_first) + (x_end - x_start) / m.speed_m_s;
            solve_increasing(
                progress,
                target,
                t_first,
                1.0 - s.amplitude.iter().sum::<f64>(),
            )
            .ok_or_else(|| {
                Error::Usage(format!(
                    "scenario {}: the speed fluctuation stops the vehicle",
                    cfg.name
                ))
            })? - t_first
        }
    };
    let frames = (duration * cfg.camera.fps).ceil() as usize + 1;
    let t_end = t_first + (frames - 1) as f64 / cfg.camera.fps + 0.2;
    let mut rng = noise::rng_for(seed, noise::stream::MOTION, 0);
    let mut phase = || rng.random::<f64>() * std::f64::consts::TAU;
    let traj = motion::Trajectory {
        start: [
            x_start - m.speed_m_s * progress(t_first),
            m.lateral_offset_m,
            base_z,
        ],
        velocity: [m.speed_m_s, 0.0, 0.0],
        heading_rad: 0.0,
        sway_amp_rad: m.sway_deg.map(f64::to_radians),
        sway_period_s: m.sway_period_s,
        sway_phase_rad: [phase(), phase(), phase()],
        wobble_amp_m: m.wobble_m,
        wobble_period_s: m.wobble_period_s,
        wobble_phase_rad: [phase(), phase(), phase()],
        speed_profile,
    };
    Ok(Plan {
        t_base_dvl: t_base_dvl(&cfg),
        seed,
        cfg,
        spec,
        scene,
        cam,
        traj,
        servo: servo_motion,
        frames,
        t_first,
        t_end,
    })
}

/// A variable-speed run's fluctuation, from the seed's speed stream.
pub fn speed_profile(cfg: &config::SpeedFluctuationConfig, seed: u64) -> motion::SpeedProfile {
    use rand::RngExt;
    let mut rng = noise::rng_for(seed, noise::stream::SPEED, 0);
    let n = cfg.components.max(1);
    let [p_lo, p_hi] = cfg.period_range_s;
    let (l_lo, l_hi) = (p_lo.max(1e-3).ln(), p_hi.max(p_lo).max(1e-3).ln());
    let band = (l_hi - l_lo) / n as f64;
    let mut period_s = Vec::with_capacity(n);
    let mut phase_rad = Vec::with_capacity(n);
    let mut share = Vec::with_capacity(n);
    for i in 0..n {
        period_s.push((l_lo + (i as f64 + rng.random::<f64>()) * band).exp());
        phase_rad.push(rng.random::<f64>() * std::f64::consts::TAU);
        share.push(cfg.min_share + rng.random::<f64>() * (1.0 - cfg.min_share));
    }
    let total: f64 = share.iter().sum();
    motion::SpeedProfile {
        hold_until_s: cfg.hold_s,
        fade_s: cfg.fade_s,
        amplitude: share.iter().map(|s| cfg.max_relative * s / total).collect(),
        period_s,
        phase_rad,
    }
}

/// The t ≥ `t0` where the increasing `f` reaches `target`, given f' ≥ `min_rate` > 0.
fn solve_increasing(f: impl Fn(f64) -> f64, target: f64, t0: f64, min_rate: f64) -> Option<f64> {
    if min_rate.is_nan() || min_rate <= 0.0 {
        return None;
    }
    // f(t0 + Δ) ≥ f(t0) + min_rate·Δ brackets the root; bisection to well under a nanosecond.
    let (mut lo, mut hi) = (t0, t0 + (target - f(t0)).max(0.0) / min_rate);
    for _ in 0..200 {
        if hi - lo < 1e-10 {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if f(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(hi)
}

fn scene_top_above_axis(spec: &SceneSpec) -> f64 {
    spec.pipe
        .iter()
        .flat_map(|p| &p.segments)
        .map(|s| s.radius_m)
        .fold(0.0, f64::max)
        + spec
            .defects
            .iter()
            .filter(|d| d.kind == DefectKind::Attachment)
            .map(|d| d.amplitude_m)
            .fold(0.0, f64::max)
}

/// The true calibration in calib.json form.
pub fn true_calibration(plan: &Plan) -> CalibrationFile {
    calibration_of(&plan.cfg, &plan.cam)
}

/// The true calibration of a scenario's camera, laser and vehicle.
pub fn calibration_of(cfg: &ScenarioConfig, cam: &CameraModel) -> CalibrationFile {
    let sheet = render::LaserSheet::from_config(cfg, 0.0);
    let t_bc = render::t_base_camera(cfg);
    let t_cd = t_bc.inverse() * t_base_dvl(cfg);
    let axis_p = sheet.emitter + Vector3::from(cfg.laser.servo_axis_offset_m);
    CalibrationFile {
        format: CALIBRATION_FORMAT.into(),
        camera: CameraCalib {
            model: "flat-port".into(),
            width: cam.width,
            height: cam.height,
            k: [cam.k.fx, cam.k.fy, cam.k.cx, cam.k.cy, cam.k.skew],
            dist: cam.dist.to_array(),
            port: Some(CalibPort {
                normal: cam.port.normal.into(),
                d0_m: cam.port.d0,
                glass_thickness_m: cam.port.thickness,
                n_glass: cam.port.n_glass,
                n_water: cam.port.n_water,
            }),
            rms_px: None,
            per_view_rms_px: Vec::new(),
            std_dev: None,
        },
        laser: Some(LaserCalib {
            plane: sheet.plane(),
            axis: Some(Axis {
                point: axis_p.coords.into(),
                direction: [1.0, 0.0, 0.0],
            }),
            angle_offset_rad: cfg.servo.zero_offset_deg.to_radians(),
            calibrated_range_rad: None,
        }),
        extrinsics: Some(Extrinsics {
            t_imu_camera: crate::calib::row_major_from_rigid(&t_bc),
            t_camera_dvl: crate::calib::row_major_from_rigid(&t_cd),
            time_offset_camera_imu_s: cfg.camera.time_offset_camera_imu_s,
        }),
    }
}

/// Where a message goes; the MCAP writer in production, anything in tests.
pub trait LogSink {
    fn add_topic(&mut self, topic: &str, kind: MessageKind) -> Result<usize>;
    fn write(&mut self, topic: usize, log_time_ns: i64, msg: &Message) -> Result<()>;
}

/// The topics of a log; `/dvl/data` carries `TwistWithCovarianceStamped` instead when the
/// scenario's DVL publishes that ([`config::DvlMessageType`]).
pub const TOPICS: [(&str, MessageKind); 6] = [
    ("/camera/image_raw", MessageKind::Image),
    ("/camera/camera_info", MessageKind::CameraInfo),
    ("/imu/data", MessageKind::Imu),
    ("/dvl/data", MessageKind::Dvl),
    ("/laser/joint_states", MessageKind::JointState),
    ("/ground_truth/pose", MessageKind::PoseStamped),
];

fn camera_info(cam: &CameraModel, stamp: i64) -> CameraInfoMsg {
    let k = &cam.k;
    CameraInfoMsg {
        header: Header {
            stamp_ns: stamp,
            frame_id: "camera_optical_frame".into(),
        },
        height: cam.height,
        width: cam.width,
        distortion_model: "plumb_bob".into(),
        d: cam.dist.to_array().to_vec(),
        k: [k.fx, k.skew, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            k.fx, k.skew, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: (0, 0, 0, 0, false),
    }
}

/// Run a plan into any sink; returns the truth record. Frames are rendered in parallel batches
/// (each from its own generator) and written in stamp order, so output is deterministic.
pub fn run_into(
    plan: &Plan,
    sink: &mut dyn LogSink,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Truth> {
    use rayon::prelude::*;
    let cfg = &plan.cfg;
    let seed = plan.seed;
    let mut ids = [0usize; 6];
    for (k, (topic, kind)) in TOPICS.iter().enumerate() {
        let kind = match (*kind, cfg.dvl.message) {
            (MessageKind::Dvl, config::DvlMessageType::Twist) => {
                MessageKind::TwistWithCovarianceStamped
            }
            (kind, _) => kind,
        };
        ids[k] = sink.add_topic(topic, kind)?;
    }
    let cams = sensors::camera_times(&cfg.camera, plan.t_first, plan.frames, seed);
    let (imu, imu_truth) = sensors::imu_samples(&cfg.imu, &plan.traj, 0.0, plan.t_end, seed);
    let (dvl, dvl_truth) = sensors::dvl_samples(
        &cfg.dvl,
        &plan.traj,
        &plan.scene,
        &plan.t_base_dvl,
        cfg.motion.speed_m_s,
        0.0,
        plan.t_end,
        seed,
    );
    let zero = cfg.servo.zero_offset_deg.to_radians();
    let servo = if plan.servo.is_fixed() && zero == 0.0 {
        // The fixed laser's stream as it always was (velocity 0), so older logs keep their bytes.
        let angle = plan.servo.from_rad;
        sensors::servo_samples(&cfg.servo, |_| angle, 0.0, plan.t_end, seed)
    } else {
        let mut rng = noise::rng_for(seed, noise::stream::SERVO, 0);
        sensors::servo_readings(
            &cfg.servo,
            |t| plan.servo.angle(t) - zero,
            |t| plan.servo.rate(t),
            0.0,
            plan.t_end,
            &mut rng,
        )
    };
    let gt = sensors::ground_truth_poses(&plan.traj, 100.0, 0.0, plan.t_end);
    let mut others: Vec<(i64, usize, Message)> = Vec::new();
    let first_stamp = cams.first().map(|c| c.1).unwrap_or(sensors::EPOCH_NS);
    let info_period = 1.0 / cfg.camera.camera_info_hz.max(1e-3);
    let mut t_info = 0.0;
    while t_info <= plan.t_end {
        let s = first_stamp + (t_info * 1e9).round() as i64;
        others.push((s, 1, Message::CameraInfo(camera_info(&plan.cam, s))));
        t_info += info_period;
    }
    others.extend(
        imu.into_iter()
            .map(|m| (m.header.stamp_ns, 2, Message::Imu(m))),
    );
    let twist = cfg.dvl.message == config::DvlMessageType::Twist;
    others.extend(dvl.into_iter().map(|m| {
        let msg = if twist {
            Message::TwistCov(sensors::twist_from_dvl(&m))
        } else {
            Message::Dvl(m)
        };
        (msg.header().stamp_ns, 3, msg)
    }));
    others.extend(
        servo
            .into_iter()
            .map(|m| (m.header.stamp_ns, 4, Message::JointState(m))),
    );
    others.extend(
        gt.into_iter()
            .map(|m| (m.header.stamp_ns, 5, Message::Pose(m))),
    );
    others.sort_by_key(|a| (a.0, a.1));

    let mut renderer = render::Renderer::new(cfg, plan.cam.clone(), &plan.scene);
    {
        // The seabed area the camera sweeps: the base track plus the half field of view.
        let half = 0.5 * cfg.camera.width.max(cfg.camera.height) as f64
            / (cfg.camera.focal_per_width * cfg.camera.width as f64)
            * (cfg.motion.camera_height_m + 0.02)
            + 0.03;
        let xa = plan.traj.position(0.0).x;
        let xb = plan.traj.position(plan.t_end).x;
        let y = cfg.motion.lateral_offset_m;
        renderer.cache_sand(
            [xa.min(xb) - half, xa.max(xb) + half],
            [y - half, y + half],
            cfg.motion.camera_height_m,
        );
    }
    let batch = (rayon::current_num_threads() * 2).max(2);
    let mut next_other = 0;
    let total = cams.len();
    for chunk_start in (0..total).step_by(batch) {
        let idx: Vec<usize> = (chunk_start..(chunk_start + batch).min(total)).collect();
        let images: Vec<Vec<u8>> = idx
            .par_iter()
            .map(|&i| {
                let t = cams[i].0;
                renderer.render_at(&plan.traj.pose(t), plan.servo.angle(t), seed, i as u64)
            })
            .collect();
        for (&i, data) in idx.iter().zip(images) {
            let stamp = cams[i].1;
            while next_other < others.len() && others[next_other].0 <= stamp {
                let (s, k, m) = &others[next_other];
                sink.write(ids[*k], *s, m)?;
                next_other += 1;
            }
            let msg = Message::Image(ImageMsg {
                header: Header {
                    stamp_ns: stamp,
                    frame_id: "camera_optical_frame".into(),
                },
                height: plan.cam.height,
                width: plan.cam.width,
                encoding: "mono8".into(),
                is_bigendian: false,
                step: plan.cam.width,
                data,
            });
            sink.write(ids[0], stamp, &msg)?;
            progress(i + 1, total);
        }
    }
    for (s, k, m) in &others[next_other..] {
        sink.write(ids[*k], *s, m)?;
    }
    Ok(build_truth(
        plan,
        &renderer,
        first_stamp,
        imu_truth,
        dvl_truth,
    ))
}

fn build_truth(
    plan: &Plan,
    renderer: &render::Renderer,
    first_stamp: i64,
    imu: sensors::ImuTruth,
    dvl: sensors::DvlTruth,
) -> Truth {
    let cfg = &plan.cfg;
    let spec = &plan.spec;
    let t0 = sensors::sim_time(first_stamp);
    let p0 = plan.traj.position(t0);
    let (_, _, yaw) = plan.traj.rotation(t0).euler_angles();
    let t_sim_world = Isometry3::from_parts(
        Translation3::from(p0.coords),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    let rp = 0.5 * cfg.scene.pipe_diameter_m;
    let cam_pos = (plan.traj.pose(plan.t_first) * renderer.t_base_cam()) * Point3::origin();
    let pipe = spec.pipe.as_ref().map(|pipe| truth::PipeTruth {
        diameter_mm: 2e3 * rp,
        flange_diameter_mm: cfg.scene.flange_diameter_m * 1e3,
        length_mm: plan.scene.pipe_length() * 1e3,
        axis: truth::AxisTruth {
            point: pipe.start,
            direction: pipe.direction,
        },
        segments: truth::segment_truths(&plan.scene),
        centreline_length_mm: pipe.bend.is_some().then(|| plan.scene.pipe_length() * 1e3),
    });
    let defects = truth::defect_truths(spec);
    Truth {
        format: truth::TRUTH_FORMAT.into(),
        scenario: cfg.name.clone(),
        seed: plan.seed,
        options: SimOptions {
            scenario: cfg.name.clone(),
            seed: plan.seed,
            width: Some(cfg.camera.width),
            height: Some(cfg.camera.height),
            fps: Some(cfg.camera.fps),
            speed_m_s: Some(cfg.motion.speed_m_s),
        },
        pipe,
        defects,
        motion: truth::MotionTruth {
            speed_m_s: plan
                .traj
                .speed_profile
                .is_none()
                .then_some(cfg.motion.speed_m_s),
            trajectory: plan.traj.clone(),
        },
        world: truth::WorldTruth {
            t_sim_world: crate::calib::row_major_from_rigid(&t_sim_world),
        },
        camera_height_m: cam_pos.z,
        scene: spec.clone(),
        calibration: true_calibration(plan),
        sensors: truth::SensorTruth { imu, dvl },
        frames: plan.frames,
        duration_s: plan.t_end,
        first_camera_stamp_ns: first_stamp,
        epoch_ns: sensors::EPOCH_NS,
        laser_level: renderer.laser_level(),
        mode: servo_era(cfg).then(|| imaging_mode(plan).into()),
        servo: servo_era(cfg).then(|| truth::ServoTruth {
            zero_offset_rad: cfg.servo.zero_offset_deg.to_radians(),
            latency_s: cfg.servo.latency_s,
            noise_rad: cfg.servo.noise_deg.to_radians(),
            step_rad: sensors::servo_step_rad(&cfg.servo),
            rate_hz: cfg.servo.rate_hz,
            sweep: plan.servo.clone(),
        }),
        dimensions: spec
            .block
            .as_ref()
            .map(truth::block_dimensions)
            .unwrap_or_default(),
    }
}

/// Whether a scenario has the rotating-laser era's truth fields (`mode`, `servo`): the fixed-laser
/// pipe scenarios predate them, and their truth files keep their bytes.
fn servo_era(cfg: &ScenarioConfig) -> bool {
    cfg.servo.sweep.is_some() || cfg.servo.zero_offset_deg != 0.0 || cfg.scene.block.is_some()
}

/// "rotation" (stationary platform, sweeping servo), "translation" (fixed sheet) or
/// "translation-rotation".
pub fn imaging_mode(plan: &Plan) -> &'static str {
    match (plan.cfg.motion.speed_m_s == 0.0, plan.servo.is_fixed()) {
        (true, _) => "rotation",
        (false, true) => "translation",
        (false, false) => "translation-rotation",
    }
}

/// Simulate a scenario into `out_dir`: log.mcap, truth.json, truth_calib.json and calib/
/// (each file written under a temporary name and renamed); a calibration-only scenario writes
/// truth_calib.json and calib/ alone. `progress(done, total)` counts frames, then calibration
/// images.
pub fn simulate(
    opts: &SimOptions,
    out_dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<SimSummary> {
    let calib_path = out_dir.join("truth_calib.json");
    let calib_dir = out_dir.join("calib");
    let cfg = scenario_config(opts)?;
    if cfg.calib.calibration_only {
        let cam = camera_model(&cfg);
        std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
        let set = board::write_calibration_set(&cfg, &cam, opts.seed, &calib_dir, progress)?;
        calibration_of(&cfg, &cam).save(&calib_path)?;
        return Ok(SimSummary {
            frames: 0,
            duration_s: 0.0,
            log_path: None,
            truth_path: None,
            calib_path,
            calib_dir,
            calib_views: set.views,
            laser_views: set.laser_views,
        });
    }
    let plan = plan(opts)?;
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let log_path = out_dir.join("log.mcap");
    let truth_path = out_dir.join("truth.json");
    let truth = write_log(&plan, &log_path, progress)?;
    truth.save(&truth_path)?;
    truth.calibration.save(&calib_path)?;
    let set = board::write_calibration_set(&plan.cfg, &plan.cam, opts.seed, &calib_dir, progress)?;
    Ok(SimSummary {
        frames: truth.frames,
        duration_s: truth.duration_s,
        log_path: Some(log_path),
        truth_path: Some(truth_path),
        calib_path,
        calib_dir,
        calib_views: set.views,
        laser_views: set.laser_views,
    })
}

/// Runs `plan` into an MCAP log at `path` (the writer renames its temporary file into place only
/// on finish) and returns the truth.
pub fn write_log(
    plan: &Plan,
    path: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Truth> {
    let mut sink = McapSink {
        writer: LogWriter::create(path, WriterOptions { big_endian: false })?,
        ids: Vec::new(),
    };
    let truth = run_into(plan, &mut sink, progress)?;
    sink.writer.finish()?;
    Ok(truth)
}

struct McapSink {
    writer: LogWriter,
    ids: Vec<TopicId>,
}

impl LogSink for McapSink {
    fn add_topic(&mut self, topic: &str, kind: MessageKind) -> Result<usize> {
        self.ids.push(self.writer.add_topic(topic, kind)?);
        Ok(self.ids.len() - 1)
    }
    fn write(&mut self, topic: usize, log_time_ns: i64, msg: &Message) -> Result<()> {
        let id = *self
            .ids
            .get(topic)
            .ok_or_else(|| Error::Internal(format!("unknown topic index {topic}")))?;
        self.writer.write(id, log_time_ns, msg)
    }
}
