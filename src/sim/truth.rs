//! `truth.json` (`"format": "uwsld-truth/1"`): what the simulated log really shows. Field names
//! match report.json wherever both hold the same quantity (`pipe.diameter_mm`, `length_mm`, …).
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};
use std::path::Path;

use super::block::{BlockSpec, TierSpec};
use super::motion::Trajectory;
use super::relief;
use super::scene::{DefectKind, Scene, SceneSpec, SegmentKind, SegmentSpec};
use super::sensors::{DvlTruth, ImuTruth};
use super::servo::ServoMotion;
use super::SimOptions;
use crate::calib::CalibrationFile;
use crate::error::{Error, Result};

pub const TRUTH_FORMAT: &str = "uwsld-truth/1";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    pub format: String,
    pub scenario: String,
    pub seed: u64,
    pub options: SimOptions,
    /// Absent in a block scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipe: Option<PipeTruth>,
    pub defects: Vec<DefectTruth>,
    pub motion: MotionTruth,
    pub world: WorldTruth,
    /// Camera height above the seabed mean at the first frame, m.
    pub camera_height_m: f64,
    /// Everything needed to rebuild the analytic surface (`Truth::scene`).
    pub scene: SceneSpec,
    /// The true calibration (also written alone as truth_calib.json).
    pub calibration: CalibrationFile,
    pub sensors: SensorTruth,
    pub frames: usize,
    pub duration_s: f64,
    /// Header stamp of the first camera message, ns.
    pub first_camera_stamp_ns: i64,
    /// Header stamp that corresponds to sim time 0, ns.
    pub epoch_ns: i64,
    /// Laser power the auto-exposure chose (renderer units: DN of a white surface facing the
    /// emitter at the reference range, on the sheet's centre plane, before attenuation).
    pub laser_level: f64,
    /// "rotation" | "translation" | "translation-rotation"; absent in the fixed-laser pipe
    /// scenarios (translation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<String>,
    /// The servo's encoder model and the true sweep; absent where `mode` is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo: Option<ServoTruth>,
    /// The block's measurable dimensions (paper table 9); empty (absent) in a pipe scene.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dimensions: Vec<DimensionTruth>,
}

/// The laser servo: readings are φ(t − latency_s) − zero_offset_rad + N(0, noise_rad²),
/// quantised to step_rad, at rate_hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServoTruth {
    pub zero_offset_rad: f64,
    pub latency_s: f64,
    pub noise_rad: f64,
    pub step_rad: f64,
    pub rate_hz: f64,
    /// The true sheet angle φ(t) (sim time).
    pub sweep: ServoMotion,
}

/// One measurable dimension of the block (names and definitions: the issue-5 contract).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DimensionTruth {
    pub name: String,
    pub description: String,
    pub truth_mm: f64,
}

/// Table 9's dimensions of a block: X1–X3 the widths (across, v) of the tiers' tops, Y1 and
/// Y2 the length (along u) of tier 1's top along its left and right edge strips, Y3 the length
/// of tier 3's top, Z1 tier 1's top above the floor, Z2 and Z3 each tier's top above the one
/// below. A block with fewer than three tiers gives the dimensions its tiers have.
pub fn block_dimensions(b: &BlockSpec) -> Vec<DimensionTruth> {
    let mut out = Vec::new();
    // Differences of millimetre values: 75 mm − 50 mm is 25 mm exactly, 0.075 m − 0.05 m is not.
    let mut push = |name: &str, description: &str, mm: f64| {
        out.push(DimensionTruth {
            name: name.into(),
            description: description.into(),
            truth_mm: mm,
        })
    };
    let width = |t: &TierSpec| t.v[1] * 1e3 - t.v[0] * 1e3;
    let length = |t: &TierSpec| t.u[1] * 1e3 - t.u[0] * 1e3;
    let t = &b.tiers;
    if let Some(t1) = t.first() {
        push("X1", "width of tier 1's top (across track)", width(t1));
    }
    if let Some(t2) = t.get(1) {
        push("X2", "width of tier 2's top (across track)", width(t2));
    }
    if let Some(t3) = t.get(2) {
        push("X3", "width of tier 3's top (across track)", width(t3));
    }
    if let Some(t1) = t.first() {
        push(
            "Y1",
            "length of tier 1's top along its left side (v in [10, 25] mm)",
            length(t1),
        );
        push(
            "Y2",
            "length of tier 1's top along its right side (v in [-25, -10] mm)",
            length(t1),
        );
    }
    if let Some(t3) = t.get(2) {
        push("Y3", "length of tier 3's top (along track)", length(t3));
    }
    let mut below = 0.0;
    for (i, tier) in t.iter().take(3).enumerate() {
        let what = if i == 0 {
            "tier 1's top above the floor".to_string()
        } else {
            format!("tier {}'s top above tier {}'s top", i + 1, i)
        };
        push(&format!("Z{}", i + 1), &what, tier.top_m * 1e3 - below);
        below = tier.top_m * 1e3;
    }
    out
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisTruth {
    pub point: [f64; 3],
    pub direction: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentTruth {
    /// "section" | "flange"
    pub kind: String,
    pub start_mm: f64,
    pub length_mm: f64,
    pub diameter_mm: f64,
    /// "normal" | "buried" | "exposed" | "suspended" ([`super::relief::state_of`]).
    #[serde(default)]
    pub state: String,
    /// Seabed level under the axis (as if the pipe were absent) minus the segment's bottom,
    /// mean over its central 60 %, mm; negative = a gap.
    #[serde(default)]
    pub embedment_mm: f64,
    /// Suspended only: −embedment, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap_mm: Option<f64>,
    /// Suspended only: summed length of the contiguous run of suspended segments this one
    /// belongs to, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub span_length_mm: Option<f64>,
    /// Sections only: D_max − D_min, mm (0 for a round section).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub out_of_roundness_mm: Option<f64>,
    /// Sections only: `out_of_roundness_mm` as a share of the diameter, %.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ovality_pct: Option<f64>,
    /// Out-of-round sections only: clock angle of the major axis, deg in [0, 180).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub major_axis_clock_deg: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PipeTruth {
    /// Outer diameter of the sections, mm.
    pub diameter_mm: f64,
    pub flange_diameter_mm: f64,
    pub length_mm: f64,
    /// Axis in the sim world; `point` is the pipe start.
    pub axis: AxisTruth,
    pub segments: Vec<SegmentTruth>,
    /// A curved pipe's length along its centreline (= `length_mm`; segments are measured
    /// along it too, and `axis` is the chord, start → end). Absent for a straight pipe.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centreline_length_mm: Option<f64>,
}

/// One defect as report.json names it (the session-6 contract): dimensions at half the peak
/// radial displacement ([`super::scene::DefectSpec::half_max_extent`]); the older names still load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DefectTruth {
    pub id: String,
    /// "depression" | "attachment" | "leakage"
    pub kind: String,
    /// Centre from the pipe start along the axis, mm.
    #[serde(alias = "axial_position_mm")]
    pub axial_mm: f64,
    /// 0 = top, clockwise looking along the axis direction, in [0, 360).
    #[serde(alias = "clock_position_deg")]
    pub clock_deg: f64,
    pub length_mm: f64,
    pub width_mm: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_mm: Option<f64>,
    /// 100 · depth / the section's OD.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        alias = "depth_percent_od"
    )]
    pub depth_pct_od: Option<f64>,
}

// ---- SIMDEF: defect and segment-state truth from the true geometry ----

/// m → mm, rounded to the nanometre so that designed values read as written (285 mm, not
/// 285.00000000000006); far below anything a measurement resolves.
fn mm(v_m: f64) -> f64 {
    (v_m * 1e9).round() / 1e6
}

/// The truth of every defect the scene draws (those whose centre lies on a section).
pub fn defect_truths(spec: &SceneSpec) -> Vec<DefectTruth> {
    let sections: Vec<&SegmentSpec> = spec
        .pipe
        .iter()
        .flat_map(|p| &p.segments)
        .filter(|s| s.kind == SegmentKind::Section)
        .collect();
    spec.defects
        .iter()
        .filter_map(|d| {
            let section = sections
                .iter()
                .find(|s| d.axial_m >= s.start_m && d.axial_m < s.start_m + s.length_m)?;
            let od_mm = 2e3 * section.radius_m;
            let (length, width) = d.half_max_extent();
            let peak_mm = mm(d.amplitude_m.abs());
            let (kind, depth, height) = match d.kind {
                DefectKind::Depression => ("depression", Some(peak_mm), None),
                DefectKind::Attachment => ("attachment", None, Some(peak_mm)),
                DefectKind::Leakage => ("leakage", None, None),
            };
            Some(DefectTruth {
                id: d.id.clone(),
                kind: kind.into(),
                axial_mm: mm(d.axial_m),
                clock_deg: d.clock_deg.rem_euclid(360.0),
                length_mm: mm(length),
                width_mm: mm(width),
                depth_mm: depth,
                height_mm: height,
                depth_pct_od: depth.map(|v| 100.0 * v / od_mm),
            })
        })
        .collect()
}

/// Every segment with its seabed state: the embedment measured on the true seabed under the
/// axis against the segment's true bottom.
pub fn segment_truths(scene: &Scene) -> Vec<SegmentTruth> {
    let Some(pipe) = &scene.spec().pipe else {
        return Vec::new();
    };
    let mut out: Vec<SegmentTruth> = pipe
        .segments
        .iter()
        .map(|s| {
            let mid = scene.axis_point(s.start_m + 0.5 * s.length_m);
            let bottom_radius = s.radius_m
                + s.ovality
                    .map_or(0.0, |o| o.radius_offset_m(std::f64::consts::PI).0);
            let bottom = mid.z - bottom_radius;
            let sand = relief::mean_seabed_under_axis(scene, s.start_m, s.start_m + s.length_m);
            let embedment_mm = mm(sand - bottom);
            let diameter_mm = 2e3 * s.radius_m;
            let state = relief::state_of(embedment_mm, diameter_mm);
            let section = s.kind == SegmentKind::Section;
            let oor_mm = s.ovality.map_or(0.0, |o| mm(o.out_of_roundness_m.abs()));
            SegmentTruth {
                kind: match s.kind {
                    SegmentKind::Section => "section".into(),
                    SegmentKind::Flange => "flange".into(),
                },
                start_mm: s.start_m * 1e3,
                length_mm: s.length_m * 1e3,
                diameter_mm,
                state: state.into(),
                embedment_mm,
                gap_mm: (state == "suspended").then_some(-embedment_mm),
                span_length_mm: None,
                out_of_roundness_mm: section.then_some(oor_mm),
                ovality_pct: section.then(|| 100.0 * oor_mm / diameter_mm),
                major_axis_clock_deg: s
                    .ovality
                    .filter(|o| section && o.out_of_roundness_m != 0.0)
                    .map(|o| o.major_axis_clock_deg.rem_euclid(180.0)),
            }
        })
        .collect();
    // Runs of suspended neighbours form one free span.
    let mut i = 0;
    while i < out.len() {
        if out[i].state != "suspended" {
            i += 1;
            continue;
        }
        let j = (i..out.len())
            .find(|&k| out[k].state != "suspended")
            .unwrap_or(out.len());
        let span: f64 = out[i..j].iter().map(|s| s.length_mm).sum();
        out[i..j]
            .iter_mut()
            .for_each(|s| s.span_length_mm = Some(span));
        i = j;
    }
    out
}

// ---- end SIMDEF ----

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionTruth {
    /// The constant speed of a uniform run, m/s. A variable-speed run has none (and no field
    /// in the file), so nothing can take its start speed for a constant one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_m_s: Option<f64>,
    /// The analytic base trajectory in the sim world (time = sim time, s).
    pub trajectory: Trajectory,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldTruth {
    /// Pose of the reconstruction's world frame in the sim frame, 4×4 row-major. That world is
    /// level (z up), with its origin at the true base position at the first camera message's
    /// header stamp (read as sim/IMU time, without the camera–IMU offset) and its x axis along
    /// the base heading there.
    #[serde(rename = "T_sim_world")]
    pub t_sim_world: [f64; 16],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorTruth {
    pub imu: ImuTruth,
    pub dvl: DvlTruth,
}

impl Truth {
    pub fn load(path: &Path) -> Result<Truth> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let t: Truth = serde_json::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a valid truth file: {e}")))?;
        if t.format != TRUTH_FORMAT {
            return Err(Error::input(
                path,
                format!(
                    "field `format`: expected \"{TRUTH_FORMAT}\", found \"{}\"",
                    t.format
                ),
            ));
        }
        if crate::calib::rigid_from_row_major(&t.world.t_sim_world).is_none() {
            return Err(Error::input(
                path,
                "field `world.T_sim_world`: not a rigid transform",
            ));
        }
        Ok(t)
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let text =
            serde_json::to_string_pretty(self).map_err(|e| Error::Internal(e.to_string()))?;
        crate::fsutil::write_atomic(path, text.as_bytes())
    }

    pub fn t_sim_world(&self) -> Isometry3<f64> {
        // `load` has checked the pose is rigid; a Truth built in memory comes from the
        // simulator, which writes only rigid poses.
        crate::calib::rigid_from_row_major(&self.world.t_sim_world)
            .unwrap_or_else(Isometry3::identity)
    }

    pub fn scene(&self) -> Scene {
        Scene::new(&self.scene)
    }

    /// True pose of `base` in the sim world at a header stamp (IMU clock), ns.
    pub fn base_pose_at(&self, stamp_ns: i64) -> Isometry3<f64> {
        self.motion
            .trajectory
            .pose((stamp_ns - self.epoch_ns) as f64 * 1e-9)
    }

    /// A point given in the reconstruction's world frame, in the sim frame.
    pub fn world_to_sim(&self, p_world: &Point3<f64>) -> Point3<f64> {
        self.t_sim_world() * p_world
    }
}
