//! `report.json` (`"format": "uwsld-report/1"`): what an integrity team reads. Lengths are mm
//! and say so in their names; `truth.json` uses the same names for the same quantities.
use crate::assess::{BlockMeasurement, Dimension, PipeModel, SegmentKind};
use crate::calib::{Axis, CalibrationFile, CameraCalib};
use crate::error::{Error, Result};
use crate::scan::RejectCounts;
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::Path;

pub const REPORT_FORMAT: &str = "uwsld-report/1";

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub format: String,
    pub tool: ToolInfo,
    pub input: InputSummary,
    pub calibration: CalibrationSummary,
    /// The imaging mode used: "translation", "rotation" or "translation-rotation".
    pub mode: String,
    pub mode_selection: ModeSelection,
    /// The servo's angle feedback, when the log has it.
    pub servo: Option<ServoSummary>,
    pub motion: MotionSummary,
    pub pipe: Option<PipeReport>,
    /// The calibration block's table-9 dimensions (block scenes; empty otherwise).
    pub dimensions: Vec<Dimension>,
    pub block: Option<BlockReport>,
    pub defects: Vec<serde_json::Value>,
    pub quality: Quality,
    pub timings_s: Timings,
    pub warnings: Vec<String>,
}

impl Report {
    pub fn save(&self, path: &Path) -> Result<()> {
        let text =
            serde_json::to_string_pretty(self).map_err(|e| Error::Internal(e.to_string()))?;
        crate::fsutil::write_atomic(path, text.as_bytes())
    }
}

/// How the imaging mode was chosen.
#[derive(Debug, Clone, Serialize)]
pub struct ModeSelection {
    /// The `--mode` given ("auto" or a mode).
    pub requested: String,
    /// The evidence: the servo readings' span and the platform's displacement.
    pub reason: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct ServoSummary {
    pub topic: String,
    pub readings: usize,
    /// Messages without a finite position: skipped.
    pub invalid: usize,
    pub duplicates: usize,
    pub out_of_order: usize,
    pub min_reading_deg: f64,
    pub max_reading_deg: f64,
    /// Whether the light plane followed the servo (the calibration has an axis).
    pub sheet_follows_servo: bool,
    /// Frames dropped: no reading around their stamp / reading outside the calibrated range.
    pub frames_without_reading: usize,
    pub frames_out_of_range: usize,
}

/// How the block was found (its dimensions are `Report::dimensions`).
#[derive(Debug, Clone, Serialize)]
pub struct BlockReport {
    /// Heading of the block's length from world +x, degrees.
    pub yaw_deg: f64,
    pub floor_sigma_mm: f64,
    /// Points on the floor and on tier tops 1–3.
    pub level_points: [usize; 4],
}

impl BlockReport {
    pub fn from_measurement(m: &BlockMeasurement) -> Self {
        BlockReport {
            yaw_deg: m.yaw_deg,
            floor_sigma_mm: m.floor_sigma_mm,
            level_points: m.level_points,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct ToolInfo {
    pub name: String,
    pub version: String,
}

impl ToolInfo {
    pub fn current() -> Self {
        ToolInfo {
            name: "uwsld".into(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct InputSummary {
    pub path: String,
    pub sha256: String,
    pub camera_topic: String,
    pub start_stamp_ns: Option<i64>,
    pub end_stamp_ns: Option<i64>,
    pub duration_s: f64,
    pub frames_total: usize,
    pub frames_used: usize,
    pub frames_dropped: usize,
}

impl InputSummary {
    pub fn describe(
        log_path: &Path,
        camera_topic: &str,
        start: Option<i64>,
        end: Option<i64>,
        frames_total: usize,
        frames_used: usize,
    ) -> Result<Self> {
        Ok(InputSummary {
            path: log_path.display().to_string(),
            sha256: sha256_of_log(log_path)?,
            camera_topic: camera_topic.to_string(),
            start_stamp_ns: start,
            end_stamp_ns: end,
            duration_s: match (start, end) {
                (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
                _ => 0.0,
            },
            frames_total,
            frames_used,
            frames_dropped: frames_total - frames_used,
        })
    }
}

/// SHA-256 of the `.mcap` (for a rosbag2 directory, of every `.mcap` in it, in name order).
fn sha256_of_log(path: &Path) -> Result<String> {
    use sha2::Digest;
    let mut files = Vec::new();
    if path.is_dir() {
        let entries = std::fs::read_dir(path).map_err(|e| Error::io(path, e))?;
        for e in entries.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "mcap") {
                files.push(p);
            }
        }
        files.sort();
    } else {
        files.push(path.to_path_buf());
    }
    let mut hasher = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    for f in files {
        let mut file = std::fs::File::open(&f).map_err(|e| Error::io(&f, e))?;
        loop {
            let n = file.read(&mut buf).map_err(|e| Error::io(&f, e))?;
            if n == 0 {
                break;
            }
            hasher.update(&buf[..n]);
        }
    }
    Ok(hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

#[derive(Debug, Clone, Serialize)]
pub struct CalibrationSummary {
    pub path: String,
    pub camera: CameraCalib,
    /// The sheet at angle 0 (camera frame).
    pub laser_plane: Option<[f64; 4]>,
    /// The servo axis the sheet turns about, for a rotating laser.
    pub laser_axis: Option<Axis>,
}

impl CalibrationSummary {
    pub fn from_file(path: &Path, c: &CalibrationFile) -> Self {
        CalibrationSummary {
            path: path.display().to_string(),
            camera: c.camera.clone(),
            laser_plane: c.laser.as_ref().map(|l| l.plane),
            laser_axis: c.laser.as_ref().and_then(|l| l.axis.clone()),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct MotionSummary {
    /// "speed" (known uniform speed), "speed+images" (known speed plus the sway the images
    /// measured), "dvl" (integrated DVL velocity), or the fusion method ("dr", "ekf", "aekf").
    pub source: String,
    pub speed_m_s: Option<f64>,
    pub distance_m: f64,
    /// With a known speed: the platform's sway about the uniform line as the images measured
    /// it (level components; source "speed+images"). None when not measured or not used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sway: Option<SwaySummary>,
    /// The pose-fusion stage's account of its sensors; None without fusion.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub navigation: Option<NavigationReport>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SwaySummary {
    /// Frames the images placed (the others take the deviation interpolated between them).
    pub frames_placed: usize,
    /// RMS of the deviation from the uniform line, mm.
    pub rms_mm: f64,
}

/// How the pose was estimated and how far each sensor could be trusted. Times are seconds since
/// the first camera frame.
#[derive(Debug, Clone, Serialize)]
pub struct NavigationReport {
    pub method: String,
    pub bias_states: bool,
    pub imu: Option<StreamHealth>,
    pub dvl: Option<DvlHealthReport>,
    pub image_aid: ImageAidReport,
    /// Estimated sensor biases at the end of the run (zero without bias states).
    pub gyro_bias_rad_s: [f64; 3],
    pub accel_bias_m_s2: [f64; 3],
}

#[derive(Debug, Clone, Serialize)]
pub struct StreamHealth {
    pub topic: String,
    pub messages: usize,
    pub rate_hz: f64,
    pub jitter_ms: f64,
    pub gaps: usize,
    pub duplicates: usize,
    pub out_of_order: usize,
    pub invalid: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct DvlHealthReport {
    pub stream: StreamHealth,
    pub accepted: usize,
    /// Valid pings the fusion's consistency gate refused.
    pub rejected: usize,
    /// Pings the DVL itself marked invalid.
    pub invalid: usize,
    pub outage_s: f64,
    /// [start_s, end_s] of each stretch without an accepted ping longer than the outage limit.
    pub outages_s: Vec<[f64; 2]>,
    /// Consecutive pings of the same status merged: the DVL health timeline.
    pub timeline: Vec<HealthRun>,
}

#[derive(Debug, Clone, Serialize)]
pub struct HealthRun {
    pub start_s: f64,
    pub end_s: f64,
    /// "accepted", "rejected" or "invalid".
    pub status: String,
    pub pings: usize,
}

impl HealthRun {
    /// Merges a per-ping timeline (time s, status) into runs of one status.
    pub fn runs<'a>(pings: impl IntoIterator<Item = (f64, &'a str)>) -> Vec<HealthRun> {
        let mut runs: Vec<HealthRun> = Vec::new();
        for (t, status) in pings {
            match runs.last_mut() {
                Some(r) if r.status == status => {
                    r.end_s = t;
                    r.pings += 1;
                }
                _ => runs.push(HealthRun {
                    start_s: t,
                    end_s: t,
                    status: status.to_string(),
                    pings: 1,
                }),
            }
        }
        runs
    }
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct ImageAidReport {
    pub enabled: bool,
    /// Frame-to-keyframe measurements the fusion used.
    pub used: usize,
    /// Measurements the fusion's gate refused.
    pub rejected: usize,
    /// Frames where the images gave no measurement, by reason.
    pub failures: std::collections::BTreeMap<String, usize>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SegmentReport {
    /// "section" or "flange"
    pub kind: String,
    pub start_mm: f64,
    pub end_mm: f64,
    pub length_mm: f64,
    pub diameter_mm: f64,
    /// Relation to the seabed: "normal", "buried", "exposed" or "suspended"
    /// (`assess::state`); absent when no sand was seen beside the segment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<String>,
    /// Seabed level under the axis minus the pipe bottom, mm (negative: a gap).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub embedment_mm: Option<f64>,
    /// Standard error of `embedment_mm`, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub embedment_sigma_mm: Option<f64>,
    /// Suspended: the gap between the pipe bottom and the seabed, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap_mm: Option<f64>,
    /// Suspended: length of the free span the segment lies in, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub span_length_mm: Option<f64>,
    /// Sections: D_max − D_min over the section (`assess::ovality`), mm; absent when the seen
    /// arc is too short to tell ovality from an axis shift.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub out_of_roundness_mm: Option<f64>,
    /// Standard error of `out_of_roundness_mm`, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub out_of_roundness_sigma_mm: Option<f64>,
    /// `out_of_roundness_mm` over the diameter, %.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ovality_pct: Option<f64>,
    /// Clock angle of the major axis, deg in [0, 180).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub major_axis_clock_deg: Option<f64>,
    /// The seen arc the ovality was fitted on, deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ovality_arc_deg: Option<f64>,
}

/// A free span: where the pipe clears the seabed by more than the suspension gap.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SpanReport {
    pub start_mm: f64,
    pub end_mm: f64,
    pub length_mm: f64,
    pub max_gap_mm: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PipeReport {
    pub diameter_mm: f64,
    /// Point on the axis at the pipe start and unit direction, world frame, m.
    pub axis: Axis,
    pub length_mm: f64,
    pub segments: Vec<SegmentReport>,
    /// Free spans along the pipe (empty when it rests on or in the seabed throughout).
    #[serde(default)]
    pub free_spans: Vec<SpanReport>,
    pub fit_rmse_mm: f64,
    pub points: u64,
    /// A bent pipe: its centreline's shape. Absent for a straight pipe; then `axis` is the
    /// pipe's axis, else the chord from the centreline's start to its end, and `length_mm`
    /// and the segments are measured along the centreline.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centreline: Option<CentrelineReport>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CentrelineReport {
    pub chord_length_mm: f64,
    pub max_deviation_from_chord_mm: f64,
    pub min_bend_radius_m: f64,
}

impl PipeReport {
    /// A bent pipe's length, segments and chord from its centreline fit (the straight fit's
    /// numbers it replaces are those of a cylinder that does not fit).
    pub fn set_centreline(&mut self, c: &crate::assess::CentrelineModel) {
        self.diameter_mm = c.diameter_mm;
        self.length_mm = c.length_mm;
        self.segments = segment_reports(&c.segments);
        let d = c.end - c.start;
        self.axis = Axis {
            point: c.start.into(),
            direction: d.try_normalize(1e-12).unwrap_or(d).into(),
        };
        self.fit_rmse_mm = c.sigma_mm;
        self.centreline = Some(CentrelineReport {
            chord_length_mm: c.chord_length_mm,
            max_deviation_from_chord_mm: c.max_deviation_from_chord_mm,
            min_bend_radius_m: c.min_bend_radius_m,
        });
    }

    /// Adds the seabed relation ([`crate::assess::assess_states`], one state per segment of
    /// the model this report came from).
    pub fn set_states(&mut self, states: &crate::assess::StateAssessment) {
        for (seg, st) in self.segments.iter_mut().zip(&states.segments) {
            seg.state = st.state.map(|s| s.as_str().to_string());
            seg.embedment_mm = st.embedment_mm;
            seg.embedment_sigma_mm = st.embedment_sigma_mm;
            seg.gap_mm = st.gap_mm;
            seg.span_length_mm = st.span_length_mm;
        }
        self.free_spans = states
            .spans
            .iter()
            .map(|s| SpanReport {
                start_mm: s.start_mm,
                end_mm: s.end_mm,
                length_mm: s.length_mm,
                max_gap_mm: s.max_gap_mm,
            })
            .collect();
    }

    /// Adds each section's ovality ([`crate::assess::section_ovality`], one entry per
    /// segment of the model this report came from).
    pub fn set_ovality(&mut self, ovality: &[Option<crate::assess::Ovality>]) {
        for (seg, o) in self.segments.iter_mut().zip(ovality) {
            seg.out_of_roundness_mm = o.map(|o| o.out_of_roundness_mm);
            seg.out_of_roundness_sigma_mm = o.map(|o| o.out_of_roundness_sigma_mm);
            seg.ovality_pct = o.map(|o| o.ovality_pct);
            seg.major_axis_clock_deg = o.map(|o| o.major_axis_clock_deg);
            seg.ovality_arc_deg = o.map(|o| o.arc_deg);
        }
    }

    pub fn from_model(m: &PipeModel) -> Self {
        PipeReport {
            diameter_mm: m.diameter_mm,
            axis: Axis {
                point: m.axis.point.into(),
                direction: m.axis.direction.into(),
            },
            length_mm: m.length_mm,
            segments: segment_reports(&m.segments),
            free_spans: Vec::new(),
            centreline: None,
            fit_rmse_mm: m.rmse_mm,
            points: m.pipe_points as u64,
        }
    }
}

fn segment_reports(segments: &[crate::assess::Segment]) -> Vec<SegmentReport> {
    segments
        .iter()
        .map(|s| SegmentReport {
            kind: match s.kind {
                SegmentKind::Section => "section",
                SegmentKind::Flange => "flange",
            }
            .to_string(),
            start_mm: s.start_mm,
            end_mm: s.end_mm,
            length_mm: s.length_mm,
            diameter_mm: s.diameter_mm,
            state: None,
            embedment_mm: None,
            embedment_sigma_mm: None,
            gap_mm: None,
            span_length_mm: None,
            out_of_roundness_mm: None,
            out_of_roundness_sigma_mm: None,
            ovality_pct: None,
            major_axis_clock_deg: None,
            ovality_arc_deg: None,
        })
        .collect()
}

#[derive(Debug, Clone, Serialize)]
pub struct Quality {
    pub points: u64,
    pub pipe_points: Option<u64>,
    pub rejected_columns: RejectCounts,
    /// Points in clusters too small to be a surface (particles in the water).
    pub isolated_points_removed: u64,
    pub registration_rmse_mm: Option<f64>,
    pub dvl_outage_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Timings {
    pub motion: f64,
    pub frames: f64,
    pub pipe_model: f64,
    pub write: f64,
    pub total: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn health_runs_merge_consecutive_pings_of_one_status() {
        let pings = [
            (0.0, "accepted"),
            (0.2, "accepted"),
            (0.4, "invalid"),
            (0.6, "invalid"),
            (0.8, "invalid"),
            (1.0, "accepted"),
        ];
        let runs = HealthRun::runs(pings);
        let summary: Vec<(f64, f64, &str, usize)> = runs
            .iter()
            .map(|r| (r.start_s, r.end_s, r.status.as_str(), r.pings))
            .collect();
        assert_eq!(
            summary,
            vec![
                (0.0, 0.2, "accepted", 2),
                (0.4, 0.8, "invalid", 3),
                (1.0, 1.0, "accepted", 1)
            ]
        );
    }
}
