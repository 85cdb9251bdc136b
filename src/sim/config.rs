//! Scenario configuration. Every default lives in [`ScenarioConfig::pipeline_a`]; the other
//! scenarios start from it and change only what makes them what they are, so a reader finds
//! each number in one place.
use serde::{Deserialize, Serialize};

use super::block::TierSpec;
use super::curved::{BendPiece, BendSpec, CurvedConfig};
use super::scene::{DefectKind, DefectSpec, OvalitySpec};

/// Everything that defines one simulated run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ScenarioConfig {
    pub name: String,
    pub camera: CameraConfig,
    pub laser: LaserConfig,
    pub water: WaterConfig,
    pub motion: MotionConfig,
    pub scene: SceneConfig,
    pub imu: ImuConfig,
    pub dvl: DvlConfig,
    pub servo: ServoConfig,
    pub render: RenderConfig,
    pub calib: CalibViewsConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CameraConfig {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// fx = fy = focal_per_width · width (in-air intrinsics scale with resolution).
    pub focal_per_width: f64,
    /// Principal point offset from the image centre as a fraction of (width, height).
    pub principal_offset: [f64; 2],
    /// Brown–Conrady [k1, k2, p1, p2, k3] on normalised in-air coordinates (OpenCV order).
    pub dist: [f64; 5],
    /// Lens centre to inner glass face along the port normal, m.
    pub port_d0_m: f64,
    pub glass_thickness_m: f64,
    pub n_glass: f64,
    pub n_water: f64,
    /// Port normal tilt about camera x then camera y, degrees (0 = normal along the optical axis).
    pub port_tilt_deg: [f64; 2],
    /// Camera position in `base`, m. Orientation is fixed: looking straight down.
    pub t_base_camera_m: [f64; 3],
    pub stamp_jitter_s: f64,
    /// Kalibr convention: t_imu = t_camera_stamp + offset.
    pub time_offset_camera_imu_s: f64,
    /// Recorded only: at these speeds the motion during exposure is far below a pixel.
    pub exposure_s: f64,
    pub camera_info_hz: f64,
    pub read_noise_dn: f64,
    /// Conversion gain; shot noise variance in DN² is `gain · signal_DN`.
    pub gain_dn_per_electron: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct LaserConfig {
    /// Emitter position in the camera frame, m.
    pub emitter_camera_m: [f64; 3],
    /// The sheet contains camera x and crosses the optical axis at this depth, m.
    pub cross_axis_z_m: f64,
    /// Gaussian thickness σ at `sigma_ref_range_m` from the emitter; it grows linearly with range.
    pub sigma_m: f64,
    pub sigma_ref_range_m: f64,
    /// Servo axis (parallel to camera x) passes through emitter + this offset, camera frame, m.
    pub servo_axis_offset_m: [f64; 3],
    /// The line laser rolled in its holder about its beam (the aim direction), degrees: the
    /// sheet's normal leans this far towards the servo axis, so the sheets of a sweep turn on
    /// a cone, not a great circle, and the axis is not parallel to the sheet. 0 (the default,
    /// and every fixed-laser scenario): the sheet contains camera x, parallel to the axis.
    #[serde(default)]
    pub sheet_axis_tilt_deg: f64,
    /// Fixed servo angle of this scenario, degrees.
    pub servo_angle_deg: f64,
    /// Auto-exposure target: expected stripe peak on the pipe top, DN.
    pub stripe_peak_dn: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WaterConfig {
    /// Beer–Lambert attenuation coefficient, 1/m (applied on the laser and the camera paths).
    pub attenuation_per_m: f64,
    /// Forward-scatter point spread, Gaussian σ in pixels.
    pub forward_scatter_px: f64,
    /// Backscatter veil of the ambient light at infinite range, DN.
    pub backscatter_dn: f64,
    /// Laser light scattered toward the camera from inside the sheet, per metre of path.
    pub laser_inscatter_per_m: f64,
    /// Suspended sand grains drawn per frame in the camera's view volume.
    pub particles_per_frame: u32,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MotionConfig {
    pub speed_m_s: f64,
    /// Camera height above the seabed mean (z = 0), m.
    pub camera_height_m: f64,
    /// Lateral (sim y) offset of the vehicle track from the pipe axis, m.
    pub lateral_offset_m: f64,
    /// How far beyond each pipe end the whole stripe travels, m.
    pub margin_m: f64,
    /// Attitude sway amplitudes [roll, pitch, yaw], degrees.
    pub sway_deg: [f64; 3],
    pub sway_period_s: [f64; 3],
    /// Position wobble amplitudes [x, y, z], m.
    pub wobble_m: [f64; 3],
    pub wobble_period_s: [f64; 3],
    pub speed_fluctuation: SpeedFluctuationConfig,
}

/// Variable speed (paper 7.1: "the initial velocity is 3 mm/s, followed by irregular random
/// fluctuations"): the speed holds `speed_m_s` for a while, then a sum of sines with random
/// periods, phases and amplitudes (from the seed's speed stream) is faded in.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SpeedFluctuationConfig {
    /// Off: constant speed.
    pub enabled: bool,
    /// Sim time the speed holds at its start value, s.
    pub hold_s: f64,
    /// Length of the smooth fade-in after the hold, s.
    pub fade_s: f64,
    /// Number of sines.
    pub components: usize,
    /// Periods are drawn log-uniformly, one per equal log-width band of this range, so they
    /// spread over it and are incommensurate, s.
    pub period_range_s: [f64; 2],
    /// The amplitudes sum to this (relative to the start speed), which bounds |v/v₀ − 1|.
    pub max_relative: f64,
    /// Each amplitude's share is drawn uniformly in [this, 1] before normalising.
    pub min_share: f64,
}

/// How the DVL reports an outage window.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DvlOutageMode {
    /// Pings keep coming, marked invalid (NaN velocity, covariance[0] = −1), as a DVL that has
    /// lost bottom lock does.
    Invalid,
    /// No messages at all, as a DVL that has stopped or lost its link does.
    Absent,
}

/// The message type the DVL publishes.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DvlMessageType {
    /// `marine_acoustic_msgs/msg/Dvl`, with beam ranges and velocities.
    MarineAcoustic,
    /// `geometry_msgs/msg/TwistWithCovarianceStamped`: velocity in the DVL frame, covariance
    /// diagonal σ², invalid = NaN velocity and covariance[0] = −1.
    Twist,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SceneConfig {
    pub pipe_diameter_m: f64,
    pub flange_diameter_m: f64,
    pub section_length_m: f64,
    pub flange_length_m: f64,
    pub sections: usize,
    pub defects: Vec<DefectSpec>,
    /// Seabed relief as value-noise octaves [wavelength m, amplitude m].
    pub seabed_octaves: Vec<[f64; 2]>,
    pub seabed_grid_m: f64,
    /// The stepped block instead of the pipe (`None`: the pipe).
    pub block: Option<BlockConfig>,
    /// Wall thickness of the sections, m: hollow sections, needed by leakage openings
    /// (`None`: solid; a leakage scene without one gets a fifth of the radius).
    #[serde(default)]
    pub wall_thickness_m: Option<f64>,
    /// Sand levels per section (`None`: the base seabed alone, the pipe resting on its
    /// highest supports).
    #[serde(default)]
    pub relief: Option<ReliefConfig>,
    /// A curved pipe (its own sections; `None`: the straight pipe of equal sections above).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curved: Option<CurvedConfig>,
    /// Out-of-roundness of each straight section in order (missing or `None`: round).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub section_ovality: Vec<Option<OvalitySpec>>,
}

// ---- SIMDEF: seabed relief per section ----

/// Seabed relief set per pipe section relative to the section's bottom ([`super::relief`]).
/// The pipe keeps the height it has on the base seabed; the sand is raised or lowered.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ReliefConfig {
    /// Designed embedment e of each section in order along the pipe: seabed level under the
    /// axis minus the section's bottom, mean over its central 60 % (negative: a gap), m. The
    /// relief level is set so that the truth's e (roughness included) is exactly this.
    pub section_embedment_m: Vec<f64>,
    /// Designed embedment of each flange (against its own bottom), m; empty: each step is
    /// centred on its flange and the flange gets the halfway level. A flange sits on the step
    /// between its sections, so its level is set by moving the step's centre along the axis
    /// (within `max_step_shift_m`), which the base roughness would otherwise leave to chance.
    #[serde(default)]
    pub flange_embedment_m: Vec<f64>,
    /// Farthest a step may move off its flange's centre, m.
    pub max_step_shift_m: f64,
    /// Width of the step between two sections' levels, centred on the joint (the flange's
    /// centre), m.
    pub blend_m: f64,
    /// Width of the step from the first and last section's level back to the base seabed,
    /// centred this half-width beyond the pipe end (so the end sections are level), m.
    pub end_blend_m: f64,
    /// The relief is laterally flat within ± this many section ODs of the axis …
    pub flat_half_width_od: f64,
    /// … and fades into the base seabed over this much further out, m.
    pub lateral_blend_m: f64,
}

impl Default for ReliefConfig {
    fn default() -> Self {
        ReliefConfig {
            section_embedment_m: Vec::new(),
            flange_embedment_m: Vec::new(),
            // With the 60 mm step a 6.5 mm shift still keeps it 1.5 mm short of a 160 mm
            // section's central 60 %.
            max_step_shift_m: 0.0065,
            // 60 mm: the step reaches 25 mm into a 160 mm section beside a 10 mm flange,
            // short of its central 60 % (which starts 32 mm in), and keeps the sand's slope
            // ≤ 1.9·Δlevel/60 mm.
            blend_m: 0.06,
            end_blend_m: 0.15,
            flat_half_width_od: 3.0,
            lateral_blend_m: 0.10,
        }
    }
}

// ---- end SIMDEF ----

/// The stepped calibration block (paper table 9). Its frame: u along the direction of travel,
/// v across, z up from the floor; tiers stand on the floor.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BlockConfig {
    /// Tiers bottom to top, block frame, m.
    pub tiers: Vec<TierSpec>,
    /// The block's u axis from sim +x, degrees (the measurement must not assume 0).
    pub yaw_deg: f64,
    /// Sim x of the block's centre, m (its centre line is under the vehicle track, y = 0).
    pub centre_x_m: f64,
}

impl BlockConfig {
    /// Table 9's block: three 60 mm wide tiers, 200, 125 and 50 mm long, each 25 mm higher.
    pub fn table9() -> BlockConfig {
        let tier = |u0: f64, u1: f64, top: f64| TierSpec {
            u: [u0 * 1e-3, u1 * 1e-3],
            v: [-0.030, 0.030],
            top_m: top * 1e-3,
        };
        BlockConfig {
            tiers: vec![
                tier(0.0, 200.0, 25.0),
                tier(37.5, 162.5, 50.0),
                tier(75.0, 125.0, 75.0),
            ],
            yaw_deg: 0.0,
            centre_x_m: 0.1,
        }
    }
}

/// Kalibr IMU noise model (continuous-time densities).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ImuConfig {
    pub rate_hz: f64,
    /// rad/s/√Hz
    pub gyro_noise_density: f64,
    /// rad/s²/√Hz
    pub gyro_random_walk: f64,
    /// m/s²/√Hz
    pub accel_noise_density: f64,
    /// m/s³/√Hz
    pub accel_random_walk: f64,
    /// σ of the per-axis bias at switch-on.
    pub gyro_turn_on_bias_deg_s: f64,
    pub accel_turn_on_bias_m_s2: f64,
    pub gravity_m_s2: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct DvlConfig {
    pub rate_hz: f64,
    /// Per-ping σ per axis = noise_const + noise_prop · speed.
    pub noise_const_m_s: f64,
    pub noise_prop: f64,
    /// Constant per-axis bias drawn uniformly in ± bias_prop_max · nominal speed.
    pub bias_prop_max: f64,
    pub dropout_prob: f64,
    pub altitude_noise_m: f64,
    /// DVL position in `base`, m.
    pub t_base_dvl_m: [f64; 3],
    /// DVL orientation in `base` as roll, pitch, yaw (Rz·Ry·Rx), degrees.
    pub rpy_base_dvl_deg: [f64; 3],
    /// Janus beam angle from the DVL z axis, degrees.
    pub beam_angle_deg: f64,
    /// Outage windows per run, drawn from the seed's outage stream inside the middle 80 % of
    /// the run (none in its first or last 10 %), apart from each other.
    pub outages: usize,
    /// Each outage lasts a duration drawn uniformly in this range, s.
    pub outage_duration_s: [f64; 2],
    pub outage_mode: DvlOutageMode,
    pub message: DvlMessageType,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ServoConfig {
    pub rate_hz: f64,
    pub noise_deg: f64,
    /// Encoder resolution: 2π / 2^bits per step.
    pub bits: u32,
    pub latency_s: f64,
    /// The encoder's zero: a reading is the sheet angle φ(t − latency) minus this (plus noise,
    /// quantised), so calib.json's `angle_offset_rad` is this in radians. Degrees.
    pub zero_offset_deg: f64,
    /// `None`: the servo holds `laser.servo_angle_deg` for the whole run.
    pub sweep: Option<SweepConfig>,
}

/// A triangle-wave sweep of the sheet angle: from `from_deg` to `to_deg` and back at a constant
/// rate, resting `hold_s` at each end ([`super::servo::ServoMotion`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SweepConfig {
    /// Sheet angles (not readings) of the two ends, degrees; the run starts at rest at `from_deg`.
    pub from_deg: f64,
    pub to_deg: f64,
    pub rate_deg_s: f64,
    pub hold_s: f64,
    /// One-way passes; a stationary run lasts exactly these. `None`: back and forth for as long
    /// as the motion lasts.
    pub passes: Option<u32>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RenderConfig {
    /// S×S subsamples for pixels near the laser sheet.
    pub supersample: u32,
    /// S×S subsamples at silhouettes away from the sheet (ambient only, so fewer suffice).
    pub edge_supersample: u32,
    /// DN of a white, upward-facing surface at zero range under the ambient light.
    pub ambient_dn: f64,
}

/// The calibration session `simulate` writes into `DIR/calib/`: checkerboard views in water
/// through the exact port, and board views lit by the laser sheet. Ranges `[lo, hi]` are drawn
/// uniformly per view from the calibration streams of the seed.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CalibViewsConfig {
    /// The scenario is a calibration session only: no log, no truth.json.
    pub calibration_only: bool,
    /// Inner corners along the board's x axis and y axis (OpenCV's pattern size).
    pub board_cols: u32,
    pub board_rows: u32,
    pub square_m: f64,
    /// White border around the outer squares, in squares.
    pub border_squares: f64,
    /// Checkerboard views in all, including the partial and the empty ones.
    pub views: usize,
    /// Views where part of the board is outside the frame.
    pub partial_views: usize,
    /// Views of open water with no board.
    pub empty_views: usize,
    /// Whole-board views turned by about 90° and 180° about the board normal (the rest stay
    /// within ±`max_roll_deg`).
    pub turned_views: usize,
    /// Board poses with the laser sheet on (each also rendered with the laser off), per servo
    /// angle.
    pub laser_views: usize,
    /// Sheet angles φ of the laser views, degrees; empty: the scenario's fixed
    /// `laser.servo_angle_deg` alone (no angles.csv, no laser_session.mcap).
    pub laser_angles_deg: Vec<f64>,
    /// Board size in the image of the laser views (as `fill`). A sweeping sheet reaches the
    /// image edge only far from the camera, so rotating scenarios allow smaller boards.
    pub laser_fill: [f64; 2],
    /// Board fill per sheet angle (in `laser_angles_deg`'s order), where one angle needs other
    /// boards than the rest: at a sweep's far ends the stripe is in view only near the camera
    /// (large boards) or far from it (small ones). Angles beyond the list use `laser_fill`.
    #[serde(default)]
    pub laser_fill_by_angle: Vec<[f64; 2]>,
    /// Board tilt (angle between its normal and the optical axis) of the whole-board views.
    pub max_tilt_deg: f64,
    pub max_roll_deg: f64,
    pub laser_tilt_deg: [f64; 2],
    /// Board size in the image: max(bbox width / W, bbox height / H) of the squares.
    pub fill: [f64; 2],
    /// No two neighbouring inner corners closer than this in the image.
    pub min_corner_spacing_px: f64,
    /// Whole-board views keep the squares this far inside the image.
    pub edge_margin_px: f64,
    /// N×N stratified subsamples in pixels crossed by a square edge or near the laser sheet.
    pub supersample: u32,
    /// Defocus plus forward scatter, Gaussian σ in pixels.
    pub blur_px: [f64; 2],
    /// Exposure: a white square at the board centre reads this (before vignetting), DN.
    pub white_dn: [f64; 2],
    pub black_albedo: [f64; 2],
    pub white_albedo: [f64; 2],
    /// The diver's lamp, camera frame, m; aimed at the board centre give or take the jitter.
    pub lamp_camera_m: [f64; 3],
    pub lamp_aim_jitter_deg: f64,
    /// Gaussian angular σ of the lamp's beam, degrees.
    pub lamp_width_deg: [f64; 2],
    /// Share of the light that is diffuse (tank light) rather than from the lamp.
    pub diffuse_fraction: [f64; 2],
    /// Backscatter veil at infinite range relative to `water.backscatter_dn`.
    pub backscatter_scale: [f64; 2],
    /// Laser views: the ambient light is dimmed so that white reads this, DN.
    pub laser_ambient_white_dn: f64,
    /// `laser_session.mcap`: laser views this far apart, s; each view's laser-off frame, then
    /// its laser-on frame `session_on_delay_s` later.
    pub session_view_spacing_s: f64,
    pub session_on_delay_s: f64,
    /// The servo rests at a view's angle from this long before its laser-off frame to this long
    /// after its laser-on frame, and turns to the next angle in between, s.
    pub session_rest_margin_s: f64,
    /// angles.csv holds the mean of the readings over this window, centred between a view's two
    /// frames (a user averaging the encoder while the servo rests), s.
    pub session_reading_window_s: f64,
}

impl CalibViewsConfig {
    /// The board fill range of the laser views at sheet angle number `angle_index` (in
    /// `laser_angles_deg`'s order): its entry in `laser_fill_by_angle`, else `laser_fill`.
    pub fn laser_fill_of(&self, angle_index: usize) -> [f64; 2] {
        self.laser_fill_by_angle
            .get(angle_index)
            .copied()
            .unwrap_or(self.laser_fill)
    }
}

/// `n` angles evenly from `from − margin` to `to + margin` (degrees), so the calibrated range
/// holds the sweep's ends with the readings' noise around them.
pub fn spread_deg(from: f64, to: f64, n: usize, margin: f64) -> Vec<f64> {
    let (lo, hi) = (from.min(to) - margin, from.max(to) + margin);
    match n {
        0 => Vec::new(),
        1 => vec![0.5 * (lo + hi)],
        _ => (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

pub const SCENARIOS: &[&str] = &[
    "pipeline-a",
    "pipeline-a-variable",
    "dvl-outage",
    "demo",
    "tiny",
    "checkerboard-water",
    "pipeline-a-tr",
    "laser-rotation-calib",
    "block-rotation",
    "block-translation",
    "block-translation-rotation",
    "block-translation-rotation-variable",
    "pipeline-a-defects",
    "pipeline-b-defects",
    "leakage-a",
    "attachment-a",
    "seabed-states-a",
    "seabed-states-b",
    "curved-a",
    "curved-b",
];

/// block-rotation's sweep, sheet angles (degrees): from the stripe 10 mm beyond the block's far
/// end on the floor to 10 mm beyond its near end (the camera 0.52 m up; docs/SIMULATOR.md).
pub const BLOCK_SWEEP_DEG: (f64, f64) = (-4.8, 18.6);

/// The rotating scenarios' line laser is rolled this far in its holder (degrees,
/// [`LaserConfig::sheet_axis_tilt_deg`]): a mounting error of the size a hand-aligned holder
/// leaves, so the true sheet is not the calibration's "axis parallel to the sheet" model.
pub const ROTATING_LASER_TILT_DEG: f64 = 0.3;

impl ScenarioConfig {
    /// Paper-faithful pipeline A (paper section 7): shallow tank, 3 mm/s, 30 fps.
    /// This is the one place the defaults are written down.
    pub fn pipeline_a() -> Self {
        ScenarioConfig {
            name: "pipeline-a".into(),
            camera: CameraConfig {
                width: 1280,
                height: 960,
                fps: 30.0,
                focal_per_width: 1.2,
                principal_offset: [0.006, -0.005],
                dist: [-0.12, 0.08, 5e-4, -3e-4, 0.0],
                port_d0_m: 0.545e-3,
                glass_thickness_m: 5e-3, // JGS-2 quartz
                n_glass: 1.458,
                n_water: 1.333,
                port_tilt_deg: [0.0, 0.0],
                t_base_camera_m: [0.02, 0.0, -0.03],
                stamp_jitter_s: 0.3e-3,
                time_offset_camera_imu_s: 8e-3,
                exposure_s: 5e-3,
                camera_info_hz: 1.0,
                read_noise_dn: 1.5,
                gain_dn_per_electron: 0.04,
            },
            laser: LaserConfig {
                emitter_camera_m: [0.0, -0.10, 0.0],
                cross_axis_z_m: 0.32,
                sigma_m: 0.4e-3,
                sigma_ref_range_m: 0.4,
                servo_axis_offset_m: [0.0, 0.0, -0.006],
                sheet_axis_tilt_deg: 0.0,
                servo_angle_deg: 0.0,
                stripe_peak_dn: 185.0,
            },
            water: WaterConfig {
                attenuation_per_m: 0.6,
                forward_scatter_px: 0.7,
                backscatter_dn: 60.0,
                laser_inscatter_per_m: 2.0,
                particles_per_frame: 12,
            },
            motion: MotionConfig {
                speed_m_s: 0.003,
                camera_height_m: 0.375,
                lateral_offset_m: 0.004,
                margin_m: 0.02,
                sway_deg: [0.02, 0.015, 0.01],
                sway_period_s: [6.3, 8.9, 13.1],
                wobble_m: [3e-5, 6e-5, 5e-5],
                wobble_period_s: [4.7, 7.1, 5.3],
                speed_fluctuation: SpeedFluctuationConfig {
                    enabled: false,
                    hold_s: 5.0,
                    fade_s: 10.0,
                    components: 5,
                    period_range_s: [4.0, 40.0],
                    max_relative: 0.5,
                    min_share: 0.5,
                },
            },
            scene: SceneConfig {
                pipe_diameter_m: 0.05,
                flange_diameter_m: 0.08,
                section_length_m: 0.16,
                flange_length_m: 0.01,
                sections: 3,
                defects: Vec::new(),
                seabed_octaves: vec![[0.12, 1.6e-3], [0.05, 0.8e-3], [0.02, 0.35e-3]],
                seabed_grid_m: 0.004,
                block: None,
                wall_thickness_m: None,
                relief: None,
                curved: None,
                section_ovality: Vec::new(),
            },
            imu: ImuConfig {
                rate_hz: 200.0,
                gyro_noise_density: 1.87e-4,
                gyro_random_walk: 2.66e-5,
                accel_noise_density: 1.86e-3,
                accel_random_walk: 4.33e-4,
                gyro_turn_on_bias_deg_s: 0.05,
                accel_turn_on_bias_m_s2: 0.02,
                gravity_m_s2: 9.81,
            },
            dvl: DvlConfig {
                rate_hz: 5.0,
                noise_const_m_s: 1e-3,
                noise_prop: 3e-3,
                bias_prop_max: 1e-3,
                dropout_prob: 0.02,
                altitude_noise_m: 3e-3,
                t_base_dvl_m: [-0.06, 0.05, -0.04],
                rpy_base_dvl_deg: [180.0, 0.0, 0.4],
                beam_angle_deg: 25.0,
                outages: 0,
                outage_duration_s: [20.0, 40.0],
                outage_mode: DvlOutageMode::Invalid,
                message: DvlMessageType::MarineAcoustic,
            },
            servo: ServoConfig {
                rate_hz: 50.0,
                noise_deg: 0.05,
                bits: 12,
                latency_s: 8e-3,
                zero_offset_deg: 0.0,
                sweep: None,
            },
            render: RenderConfig {
                supersample: 4,
                edge_supersample: 2,
                ambient_dn: 190.0,
            },
            calib: CalibViewsConfig {
                calibration_only: false,
                // 10×7 squares of 10 mm: a 9×6 board fills 35–65 % of the view at 0.25–0.45 m,
                // around the scan's working range. Odd×even squares are not 180°-symmetric.
                board_cols: 9,
                board_rows: 6,
                square_m: 0.010,
                border_squares: 1.0,
                views: 20,
                partial_views: 2,
                empty_views: 1,
                turned_views: 2,
                laser_views: 6,
                max_tilt_deg: 50.0,
                max_roll_deg: 30.0,
                laser_tilt_deg: [10.0, 40.0],
                fill: [0.35, 0.65],
                min_corner_spacing_px: 8.0,
                edge_margin_px: 3.0,
                supersample: 16,
                blur_px: [0.5, 1.0],
                white_dn: [150.0, 215.0],
                black_albedo: [0.05, 0.12],
                white_albedo: [0.75, 0.9],
                lamp_camera_m: [0.06, -0.05, 0.0],
                lamp_aim_jitter_deg: 8.0,
                lamp_width_deg: [15.0, 25.0],
                diffuse_fraction: [0.25, 0.5],
                backscatter_scale: [0.6, 1.2],
                laser_ambient_white_dn: 50.0,
                laser_angles_deg: Vec::new(),
                laser_fill: [0.35, 0.65],
                laser_fill_by_angle: Vec::new(),
                session_view_spacing_s: 2.0,
                session_on_delay_s: 0.5,
                session_rest_margin_s: 0.4,
                session_reading_window_s: 1.0,
            },
        }
    }

    /// Calibration session in water with pipeline A's camera, port and lens: only `DIR/calib/`
    /// and `truth_calib.json`.
    pub fn checkerboard_water() -> Self {
        let mut c = Self::pipeline_a();
        c.name = "checkerboard-water".into();
        c.calib.calibration_only = true;
        c
    }

    /// Quick look for `uwsld demo`: smaller images and faster motion (1.5 mm between
    /// profiles), so the whole tour takes well under a minute on 2 cores. At 320×240 and 2 mm
    /// the flange lengths were off by up to 0.9 mm; 480×360 keeps every segment within 0.3 mm.
    pub fn demo() -> Self {
        let mut c = Self::pipeline_a();
        c.name = "demo".into();
        c.camera.width = 480;
        c.camera.height = 360;
        c.camera.fps = 10.0;
        c.motion.speed_m_s = 0.015;
        c.water.particles_per_frame = 6;
        // At 480×360 a corner's 0.02 px spans 2.7 times the angle it does at 1280×960: with 20
        // views the estimated camera cost the demo's cloud 0.13 mm RMSE, with 40 it costs 0.01.
        c.calib.views = 40;
        c
    }

    /// The committed test log: whole pipe, a few MB.
    pub fn tiny() -> Self {
        let mut c = Self::pipeline_a();
        c.name = "tiny".into();
        c.camera.width = 160;
        c.camera.height = 120;
        c.camera.fps = 5.0;
        c.motion.speed_m_s = 0.020;
        c.water.particles_per_frame = 2;
        // At 160×120 a 9×6 board would put corners 5 px apart: 6×5 squares of 15 mm, shown
        // larger and tilted less, keep them ≥ 8 px apart.
        c.calib.board_cols = 5;
        c.calib.board_rows = 4;
        c.calib.square_m = 0.015;
        c.calib.fill = [0.45, 0.7];
        c.calib.laser_fill = c.calib.fill;
        c.calib.max_tilt_deg = 45.0;
        c.calib.laser_tilt_deg = [10.0, 35.0];
        c.scene.defects = tiny_defects();
        c
    }

    /// Paper 7.1's variable-speed run: 3 mm/s at the start, then irregular fluctuation
    /// (bounded by ±50 %, so never under half the start speed). The attitude sway is raised
    /// from the motion platform's 0.01–0.02° to about 0.1° in roll, pitch and yaw (same
    /// periods), what an ROV holding station over a pipe shows, so pose fusion has real
    /// attitude to track.
    pub fn pipeline_a_variable() -> Self {
        let mut c = Self::pipeline_a();
        c.name = "pipeline-a-variable".into();
        c.motion.speed_fluctuation.enabled = true;
        c.motion.sway_deg = [0.1, 0.1, 0.1];
        // The pose-fusion study's scene as it was measured (issue 4): pipeline A with the
        // two smooth defects it carried before pipeline-a itself became the defect-free
        // false-alarm check.
        c.scene.defects = tiny_defects();
        c
    }

    /// Fusion study: pipeline-a-variable's motion and scene with the DVL invalid (lost bottom
    /// lock) for one random 20–40 s window. 320×240 at 10 fps keeps a seed to about 75 s of
    /// CPU (1900 frames), so ten seeds make a study; the images are still rendered, so
    /// image-aided velocity can bridge the outage.
    pub fn dvl_outage() -> Self {
        let mut c = Self::pipeline_a_variable();
        c.name = "dvl-outage".into();
        c.camera.width = 320;
        c.camera.height = 240;
        c.camera.fps = 10.0;
        c.dvl.outages = 1;
        c
    }

    /// Pipeline A in translation-rotation mode: the servo sweeps the sheet back and forth while
    /// the vehicle moves at 3 mm/s. ±6° turns the stripe about ±37 mm along the pipe top
    /// (0.33 m away); at 1.2°/s it moves up to 9.3 mm/s on the seabed relative to the camera, so
    /// with the vehicle's 3 mm/s neighbouring profiles are ≤ 0.41 mm apart at 30 fps.
    pub fn pipeline_a_tr() -> Self {
        let mut c = Self::pipeline_a();
        c.name = "pipeline-a-tr".into();
        c.servo.zero_offset_deg = 1.3;
        c.servo.sweep = Some(SweepConfig {
            from_deg: -6.0,
            to_deg: 6.0,
            rate_deg_s: 1.2,
            hold_s: 0.3,
            passes: None,
        });
        c.laser.sheet_axis_tilt_deg = ROTATING_LASER_TILT_DEG;
        c.calib.laser_views = 3;
        c.calib.laser_angles_deg = spread_deg(-6.0, 6.0, 7, 0.5);
        c
    }

    /// The rotating laser's calibration session alone (pipeline-a-tr's camera and rolled
    /// laser), made to measure the sheet's lean towards the servo axis and so the axis itself:
    /// 8 servo angles × 6 board poses clustered at both ends and the middle of the sweep the
    /// camera can see (the design that best fixes the quadratic term through which the lean
    /// shows), from −13° (the first angle whose stripe crosses a whole board at every planned
    /// fill) to 19.1° (the widest scan's end, block-rotation's, where the 0.45 m point is in
    /// view), the far three with boards at fill 0.3–0.5 (beyond ~0.6 m only smaller ones see
    /// the stripe, and their poses carry 2–3× the depth error). It covers every scan's sweep,
    /// so what it measures holds for each (docs/LASER-CALIBRATION.md, "Session 8").
    /// `DIR/calib/` with angles.csv and laser_session.mcap, and truth_calib.json.
    pub fn laser_rotation_calib() -> Self {
        let mut c = Self::pipeline_a_tr();
        c.name = "laser-rotation-calib".into();
        c.calib.calibration_only = true;
        c.calib.laser_views = 6;
        c.calib.laser_angles_deg = vec![-13.0, -12.0, -11.0, 3.0, 4.0, 17.1, 18.1, 19.1];
        c.calib.laser_fill = [0.15, 0.75];
        c.calib.laser_fill_by_angle = [[0.15, 0.75]; 5]
            .into_iter()
            .chain([[0.3, 0.5]; 3])
            .collect();
        c
    }

    /// 7 servo angles × 3 board poses over block-rotation's sweep plus 0.5° each side.
    fn use_block_calibration_angles(&mut self) {
        let (from, to) = BLOCK_SWEEP_DEG;
        self.calib.laser_views = 3;
        self.calib.laser_angles_deg = spread_deg(from, to, 7, 0.5);
        // Near the sweep's ends the stripe is in view only beyond ~0.5 m: smaller boards.
        self.calib.laser_fill = [0.15, 0.45];
    }

    /// What every block scenario shares: the table 9 block on a flat tank floor, the camera
    /// 0.52 m above the floor (the in-water field of view along track, ±0.235·depth, then spans
    /// ±122 mm there: the 200 mm block and 10 mm beyond each end), the rotating laser calibrated
    /// at 7 servo angles over block-rotation's sweep, a 1.3° encoder zero offset, and the laser
    /// rolled [`ROTATING_LASER_TILT_DEG`] in its holder.
    fn block_scene(name: &str) -> Self {
        let mut c = Self::pipeline_a();
        c.name = name.into();
        c.scene.block = Some(BlockConfig::table9());
        c.scene.defects = Vec::new();
        // A flat floor: the sand texture without relief.
        c.scene.seabed_octaves = Vec::new();
        c.motion.camera_height_m = 0.52;
        c.motion.lateral_offset_m = 0.0;
        c.servo.zero_offset_deg = 1.3;
        c.laser.sheet_axis_tilt_deg = ROTATING_LASER_TILT_DEG;
        c.use_block_calibration_angles();
        c
    }

    /// Table 9, rotation mode: the platform holds still over the block's centre (no sway, no
    /// wobble) while the servo sweeps the sheet once across the block and 10 mm beyond.
    pub fn block_rotation() -> Self {
        let mut c = Self::block_scene("block-rotation");
        c.motion.speed_m_s = 0.0;
        c.motion.sway_deg = [0.0; 3];
        c.motion.wobble_m = [0.0; 3];
        let (from, to) = BLOCK_SWEEP_DEG;
        c.servo.sweep = Some(SweepConfig {
            from_deg: from,
            to_deg: to,
            rate_deg_s: 1.2,
            hold_s: 0.0,
            passes: Some(1),
        });
        c
    }

    /// Table 9, translation mode: 3 mm/s over the block, the sheet fixed at 6° (reading 4.7°,
    /// inside the calibrated range).
    pub fn block_translation() -> Self {
        let mut c = Self::block_scene("block-translation");
        c.laser.servo_angle_deg = 6.0;
        c
    }

    /// Table 9, translation-rotation mode: 3 mm/s and the sheet swept back and forth over
    /// 0–12° at 1°/s (the stripe moves ≤ 10 mm/s on the floor relative to the camera: with the
    /// vehicle's 3 mm/s ≤ 0.44 mm between profiles at 30 fps).
    pub fn block_translation_rotation() -> Self {
        let mut c = Self::block_scene("block-translation-rotation");
        c.servo.sweep = Some(SweepConfig {
            from_deg: 0.0,
            to_deg: 12.0,
            rate_deg_s: 1.0,
            hold_s: 0.2,
            passes: None,
        });
        c
    }

    /// As block-translation-rotation with pipeline-a-variable's speed fluctuation.
    pub fn block_translation_rotation_variable() -> Self {
        let mut c = Self::block_translation_rotation();
        c.name = "block-translation-rotation-variable".into();
        c.motion.speed_fluctuation.enabled = true;
        c
    }

    // ---- curved pipes (src/sim/curved.rs) ----

    /// Paper table 11's Curved A: sections of 200 and 280 mm along the centreline joined by
    /// pipeline A's flange, on one horizontal bend of radius 1.0 m (the centreline sags 30 mm
    /// from its chord).
    pub fn curved_a() -> Self {
        Self::curved(
            "curved-a",
            vec![0.200, 0.280],
            vec![BendPiece {
                length_m: 0.490,
                curvature_per_m: 1.0,
            }],
        )
    }

    /// Paper table 11's Curved B: sections of 243 and 335 mm, an S: the first section and half
    /// the flange bend left, the rest right, both at radius 0.8 m.
    pub fn curved_b() -> Self {
        Self::curved(
            "curved-b",
            vec![0.243, 0.335],
            vec![
                BendPiece {
                    length_m: 0.248,
                    curvature_per_m: 1.25,
                },
                BendPiece {
                    length_m: 0.340,
                    curvature_per_m: -1.25,
                },
            ],
        )
    }

    /// Pipeline A's camera, sensors and 3 mm/s, no defects, the curved pipe resting on its
    /// flange. The track runs parallel to the chord, moved sideways to the middle of the
    /// centreline's deviation from the chord (plus pipeline A's 4 mm), so the pipe stays within
    /// ±15 mm (curved-a) of the track: the in-water view spans ±0.31 · range across track,
    /// ±100 mm at the pipe top.
    fn curved(name: &str, section_lengths_m: Vec<f64>, pieces: Vec<BendPiece>) -> Self {
        let mut c = Self::pipeline_a();
        c.name = name.into();
        c.scene.defects = Vec::new();
        let curved = CurvedConfig {
            section_lengths_m,
            bend: BendSpec { pieces },
        };
        let [lo, hi] = curved.chord_offsets_m(
            0.5 * c.scene.pipe_diameter_m,
            0.5 * c.scene.flange_diameter_m,
            c.scene.flange_length_m,
        );
        c.motion.lateral_offset_m += 0.5 * (lo + hi);
        c.scene.curved = Some(curved);
        c
    }

    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "pipeline-a" => Some(Self::pipeline_a()),
            "pipeline-a-variable" => Some(Self::pipeline_a_variable()),
            "dvl-outage" => Some(Self::dvl_outage()),
            "demo" => Some(Self::demo()),
            "tiny" => Some(Self::tiny()),
            "checkerboard-water" => Some(Self::checkerboard_water()),
            "pipeline-a-tr" => Some(Self::pipeline_a_tr()),
            "block-rotation" => Some(Self::block_rotation()),
            "block-translation" => Some(Self::block_translation()),
            "block-translation-rotation" => Some(Self::block_translation_rotation()),
            "block-translation-rotation-variable" => {
                Some(Self::block_translation_rotation_variable())
            }
            "laser-rotation-calib" => Some(Self::laser_rotation_calib()),
            "pipeline-a-defects" => Some(Self::pipeline_a_defects()),
            "pipeline-b-defects" => Some(Self::pipeline_b_defects()),
            "leakage-a" => Some(Self::leakage_a()),
            "attachment-a" => Some(Self::attachment_a()),
            "seabed-states-a" => Some(Self::seabed_states_a()),
            "seabed-states-b" => Some(Self::seabed_states_b()),
            "curved-a" => Some(Self::curved_a()),
            "curved-b" => Some(Self::curved_b()),
            "ovality-a" => Some(Self::ovality_a()),
            _ => None,
        }
    }
}

// ---- SIMDEF: defect and seabed-state scenarios ----

/// The two smooth defects `tiny` has always had (pipeline A had them too before it became the
/// defect-free false-alarm check); kept so `testdata/tiny/log.mcap` keeps its bytes.
fn tiny_defects() -> Vec<DefectSpec> {
    vec![
        DefectSpec {
            id: "D1".into(),
            kind: DefectKind::Depression,
            axial_m: 0.08,
            clock_deg: 0.0,
            length_m: 0.020,
            width_m: 0.015,
            amplitude_m: 0.003,
            profile_exponent: 4.0,
            rim_m: None,
        },
        DefectSpec {
            id: "A1".into(),
            kind: DefectKind::Attachment,
            axial_m: 0.42,
            clock_deg: 20.0,
            length_m: 0.025,
            width_m: 0.020,
            amplitude_m: 0.004,
            profile_exponent: 6.0,
            rim_m: None,
        },
    ]
}

/// Rim of the defects with definite edges: a 1.2 mm cosine ramp across the shorter axis.
pub const DEFECT_RIM_M: f64 = 1.2e-3;

/// A defect with definite edges from table-15 style numbers: mm, degrees.
fn table_defect(
    id: &str,
    kind: DefectKind,
    axial_mm: f64,
    clock_deg: f64,
    length_mm: f64,
    width_mm: f64,
    amplitude_mm: f64,
) -> DefectSpec {
    DefectSpec::flat(
        id,
        kind,
        axial_mm * 1e-3,
        clock_deg,
        length_mm * 1e-3,
        width_mm * 1e-3,
        amplitude_mm * 1e-3,
        DEFECT_RIM_M,
    )
}

impl ScenarioConfig {
    /// Pipeline A with table 15's pipeline-A defects (length × width at half the peak,
    /// depth/height): A1 12×11×2.0, A2 16×17×2.5, A3 23×21×3.0 depressions, A4 a 30×35×5
    /// attachment, A5 a 27×21×3.5 depression, spread over the three sections within ±40° of
    /// the top. A4, 80° wide on this OD 50 mm pipe, sits on the top so that both its flanks are
    /// in the scanner's view (its edges at ±40°); a defect past the seen arc is the cut-off
    /// case, which `assess_defects` tests on its own.
    pub fn pipeline_a_defects() -> Self {
        use DefectKind::{Attachment, Depression};
        let mut c = Self::pipeline_a();
        c.name = "pipeline-a-defects".into();
        c.scene.defects = vec![
            table_defect("A1", Depression, 45.0, -25.0, 12.0, 11.0, 2.0),
            table_defect("A2", Depression, 115.0, 20.0, 16.0, 17.0, 2.5),
            table_defect("A3", Depression, 215.0, 10.0, 23.0, 21.0, 3.0),
            table_defect("A4", Attachment, 285.0, 0.0, 30.0, 35.0, 5.0),
            table_defect("A5", Depression, 420.0, 30.0, 27.0, 21.0, 3.5),
        ];
        c
    }

    /// Pipeline A with two out-of-round sections: the first round, the second flattened by
    /// 1.0 mm (D_max − D_min, 2 % of OD 50; major axis across, at 90°), the third 0.5 mm out of
    /// round with its major axis at 30°.
    pub fn ovality_a() -> Self {
        let mut c = Self::pipeline_a();
        c.name = "ovality-a".into();
        let oval = |mm: f64, axis_deg: f64| {
            Some(OvalitySpec {
                out_of_roundness_m: mm * 1e-3,
                major_axis_clock_deg: axis_deg,
            })
        };
        c.scene.section_ovality = vec![None, oval(1.0, 90.0), oval(0.5, 30.0)];
        c
    }

    /// Pipeline B: three 160 mm sections of OD 60 mm (5 mm wall) and two 10 mm flanges of OD
    /// 90 mm (500 mm), with table 15's pipeline-B defects: B1 a 15×13 leakage opening, B2 a
    /// 21×12×3.0 depression, B3 a 33×31×5 attachment, B4 a 15×12×4.0 depression.
    pub fn pipeline_b_defects() -> Self {
        use DefectKind::{Attachment, Depression};
        let mut c = Self::pipeline_a();
        c.name = "pipeline-b-defects".into();
        c.scene.pipe_diameter_m = 0.060;
        c.scene.flange_diameter_m = 0.090;
        c.scene.wall_thickness_m = Some(0.005);
        c.scene.defects = vec![
            DefectSpec::leakage("B1", 0.080, -15.0, 0.015, 0.013),
            table_defect("B2", Depression, 215.0, 20.0, 21.0, 12.0, 3.0),
            table_defect("B3", Attachment, 285.0, -10.0, 33.0, 31.0, 5.0),
            table_defect("B4", Depression, 420.0, 25.0, 15.0, 12.0, 4.0),
        ];
        c
    }

    /// One plain pipe `length_m` long of OD 110 mm (no flanges), lying 5 mm deep in the sand
    /// (exposed, mid-class: resting on its ends alone it would hover 1–2.5 mm above the sand
    /// between them, next to the −3 mm suspended threshold).
    fn plain_pipe(name: &str, length_m: f64) -> Self {
        let mut c = Self::pipeline_a();
        c.name = name.into();
        c.scene.pipe_diameter_m = 0.110;
        c.scene.sections = 1;
        c.scene.section_length_m = length_m;
        c.scene.relief = Some(ReliefConfig {
            section_embedment_m: vec![0.005],
            ..ReliefConfig::default()
        });
        c
    }

    /// Paper table 11's leakage pipe: 305 mm, OD 110 mm, 6 mm wall, with L1 a 20×16 mm
    /// leakage opening on the top and D1 a 25×20×3.0 depression.
    pub fn leakage_a() -> Self {
        let mut c = Self::plain_pipe("leakage-a", 0.305);
        c.scene.wall_thickness_m = Some(0.006);
        c.scene.defects = vec![
            DefectSpec::leakage("L1", 0.110, 5.0, 0.020, 0.016),
            table_defect("D1", DefectKind::Depression, 215.0, -15.0, 25.0, 20.0, 3.0),
        ];
        c
    }

    /// Paper table 11's attachment pipe: 452 mm, OD 110 mm, with three attachments T1
    /// 30×25×5, T2 40×30×4, T3 20×18×3.5.
    pub fn attachment_a() -> Self {
        use DefectKind::Attachment;
        let mut c = Self::plain_pipe("attachment-a", 0.452);
        c.scene.defects = vec![
            table_defect("T1", Attachment, 110.0, -10.0, 30.0, 25.0, 5.0),
            table_defect("T2", Attachment, 250.0, 20.0, 40.0, 30.0, 4.0),
            table_defect("T3", Attachment, 370.0, 0.0, 20.0, 18.0, 3.5),
        ];
        c
    }

    /// Pipeline A's pipe with the sand set per section: buried (e = 40 mm, 0.8 OD), normal
    /// (20 mm, 0.4 OD), exposed (1 mm); the flanges (OD 80 mm), on the steps between, buried
    /// (47 mm) and normal (25 mm).
    pub fn seabed_states_a() -> Self {
        let mut c = Self::pipeline_a();
        c.name = "seabed-states-a".into();
        c.scene.relief = Some(ReliefConfig {
            section_embedment_m: vec![0.040, 0.020, 0.001],
            flange_embedment_m: vec![0.047, 0.025],
            ..ReliefConfig::default()
        });
        c
    }

    /// Pipeline A's pipe with the sand set per section: buried (e = 40 mm), a free span with a
    /// 16 mm gap under the middle section (e = −16 mm), normal (20 mm); both flanges normal
    /// (27 and 18 mm).
    pub fn seabed_states_b() -> Self {
        let mut c = Self::pipeline_a();
        c.name = "seabed-states-b".into();
        c.scene.relief = Some(ReliefConfig {
            section_embedment_m: vec![0.040, -0.016, 0.020],
            flange_embedment_m: vec![0.027, 0.018],
            ..ReliefConfig::default()
        });
        c
    }
}

// ---- end SIMDEF ----
