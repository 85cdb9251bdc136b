//! Defects and seabed states of a report against the simulator's truth: defects matched one to
//! one by where they lie on the true pipe, misses and false alarms counted, dimensions
//! compared; segment states, gaps and free-span lengths compared segment by segment.
//!
//! Both documents are read as JSON with the field names they share (`axial_mm`, `clock_deg`,
//! `length_mm`, `width_mm`, `depth_mm` / `height_mm`, `state`, `gap_mm`, `span_length_mm`), so
//! either side may carry more fields than this reads.
use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;

use crate::assess::frame::wrap180;
use crate::report::SegmentReport;
use crate::sim::truth::{DefectTruth, SegmentTruth};

use crate::sim::scene::Scene;

/// A defect as both documents write it (report.json `defects[]` carries more fields, which
/// are not read here).
pub(crate) type DefectEntry = DefectTruth;

fn size_mm(d: &DefectEntry) -> Option<f64> {
    d.depth_mm.or(d.height_mm)
}

#[derive(Debug, Clone, Serialize)]
pub struct DefectMatch {
    pub truth_id: String,
    pub measured_id: String,
    pub truth_kind: String,
    pub measured_kind: String,
    pub kind_correct: bool,
    /// Centre of the measured defect on the true pipe minus the true centre.
    pub axial_error_mm: f64,
    pub clock_error_deg: f64,
    pub length_truth_mm: f64,
    pub length_error_mm: f64,
    pub width_truth_mm: f64,
    pub width_error_mm: f64,
    /// Depth (depressions) or height (attachments); absent for openings.
    pub size_truth_mm: Option<f64>,
    pub size_error_mm: Option<f64>,
    pub size_relative_error_pct: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct DefectEvaluation {
    pub truth: usize,
    pub reported: usize,
    pub matched: Vec<DefectMatch>,
    /// Truth ids with no reported defect where they lie.
    pub missed: Vec<String>,
    /// Reported ids where the truth has no defect.
    pub false_alarms: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct StateComparison {
    /// 1-based, in order along the pipe.
    pub segment: usize,
    pub kind: String,
    pub truth_state: Option<String>,
    pub measured_state: Option<String>,
    pub correct: bool,
    pub embedment_error_mm: Option<f64>,
    /// The reconstruction's stated standard uncertainty of its embedment.
    pub embedment_sigma_mm: Option<f64>,
    pub gap_truth_mm: Option<f64>,
    pub gap_error_mm: Option<f64>,
    pub span_length_truth_mm: Option<f64>,
    pub span_length_error_mm: Option<f64>,
}

/// A section's out-of-roundness against the truth.
#[derive(Debug, Clone, Serialize)]
pub struct OvalityComparison {
    /// 1-based, in order along the pipe.
    pub segment: usize,
    pub truth_mm: f64,
    /// Absent when the report gives none (the seen arc was too short).
    pub measured_mm: Option<f64>,
    pub sigma_mm: Option<f64>,
    pub error_mm: Option<f64>,
    pub truth_major_axis_clock_deg: Option<f64>,
    /// Measured minus true major axis, deg in (−90, 90] (the axis is a line).
    pub major_axis_error_deg: Option<f64>,
}

/// Section by section (the caller has checked both sides have the same segments); truth
/// segments without an out-of-roundness (flanges) are skipped.
pub(crate) fn compare_ovality(
    truth: &[SegmentTruth],
    measured: &[SegmentReport],
) -> Vec<OvalityComparison> {
    truth
        .iter()
        .zip(measured)
        .enumerate()
        .filter_map(|(i, (t, m))| {
            let truth_mm = t.out_of_roundness_mm?;
            Some(OvalityComparison {
                segment: i + 1,
                truth_mm,
                measured_mm: m.out_of_roundness_mm,
                sigma_mm: m.out_of_roundness_sigma_mm,
                error_mm: m.out_of_roundness_mm.map(|v| v - truth_mm),
                truth_major_axis_clock_deg: t.major_axis_clock_deg,
                // An axis is a line: its angles wrap at 180°.
                major_axis_error_deg: m
                    .major_axis_clock_deg
                    .zip(t.major_axis_clock_deg)
                    .map(|(m, t)| 0.5 * wrap180(2.0 * (m - t))),
            })
        })
        .collect()
}

/// Where the report's pipe-local position lies in the truth's pipe-local frame: the report's
/// (axial, clock) is placed on its own fitted axis in the world frame, carried into the sim
/// frame, and read back in the true pipe's frame.
pub(crate) struct ReportAxis {
    pub point: Point3<f64>,
    pub direction: Vector3<f64>,
    pub radius_mm: f64,
}

impl ReportAxis {
    fn world_point(&self, axial_mm: f64, clock_deg: f64) -> Point3<f64> {
        let d = self.direction.normalize();
        let mut up = Vector3::z() - d * d.z;
        if up.norm() < 1e-9 {
            up = Vector3::y() - d * d.y;
        }
        let up = up.normalize();
        let right = d.cross(&up);
        let c = clock_deg.to_radians();
        self.point
            + d * (axial_mm * 1e-3)
            + (up * c.cos() + right * c.sin()) * (self.radius_mm * 1e-3)
    }
}

/// Angle difference in (−180, 180].
fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 {
        180.0
    } else {
        w
    }
}

/// Matches reported defects to true ones. A pair may match when the measured centre, carried
/// onto the true pipe, lies within half the true defect's length plus 5 mm along the axis and
/// half its angular width plus 10° round it; pairs are taken nearest first (in units of those
/// allowances), each defect at most once.
pub(crate) fn compare_defects(
    truth: &[DefectEntry],
    measured: &[DefectEntry],
    axis: Option<&ReportAxis>,
    scene: &Scene,
    t_sim_world: &Isometry3<f64>,
    section_radius_mm: f64,
) -> DefectEvaluation {
    let placed: Vec<Option<(f64, f64)>> = measured
        .iter()
        .map(|m| {
            let a = axis?;
            let p_sim = t_sim_world * a.world_point(m.axial_mm, m.clock_deg);
            let l = scene.to_local(&p_sim);
            Some((l.x * 1e3, Scene::clock_angle(l.y, l.z).to_degrees()))
        })
        .collect();
    let mut pairs: Vec<(f64, usize, usize, f64, f64)> = Vec::new();
    for (ti, t) in truth.iter().enumerate() {
        let axial_allow = 0.5 * t.length_mm + 5.0;
        let clock_allow = (0.5 * t.width_mm / section_radius_mm).to_degrees() + 10.0;
        for (mi, p) in placed.iter().enumerate() {
            let Some((a, c)) = p else { continue };
            let da = a - t.axial_mm;
            let dc = wrap_deg(c - t.clock_deg);
            if da.abs() <= axial_allow && dc.abs() <= clock_allow {
                let score = (da / axial_allow).hypot(dc / clock_allow);
                pairs.push((score, ti, mi, da, dc));
            }
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut truth_used = vec![false; truth.len()];
    let mut measured_used = vec![false; measured.len()];
    let mut matched = Vec::new();
    for (_, ti, mi, da, dc) in pairs {
        if truth_used[ti] || measured_used[mi] {
            continue;
        }
        truth_used[ti] = true;
        measured_used[mi] = true;
        let (t, m) = (&truth[ti], &measured[mi]);
        let size_truth = size_mm(t);
        let size_error = match (size_truth, size_mm(m)) {
            (Some(st), Some(sm)) => Some(sm - st),
            _ => None,
        };
        matched.push(DefectMatch {
            truth_id: t.id.clone(),
            measured_id: m.id.clone(),
            truth_kind: t.kind.clone(),
            measured_kind: m.kind.clone(),
            kind_correct: t.kind == m.kind,
            axial_error_mm: da,
            clock_error_deg: dc,
            length_truth_mm: t.length_mm,
            length_error_mm: m.length_mm - t.length_mm,
            width_truth_mm: t.width_mm,
            width_error_mm: m.width_mm - t.width_mm,
            size_truth_mm: size_truth,
            size_error_mm: size_error,
            size_relative_error_pct: size_error.zip(size_truth).map(|(e, st)| 100.0 * e / st),
        });
    }
    matched.sort_by(|a, b| a.truth_id.cmp(&b.truth_id));
    DefectEvaluation {
        truth: truth.len(),
        reported: measured.len(),
        matched,
        missed: truth
            .iter()
            .zip(&truth_used)
            .filter(|(_, u)| !**u)
            .map(|(t, _)| t.id.clone())
            .collect(),
        false_alarms: measured
            .iter()
            .zip(&measured_used)
            .filter(|(_, u)| !**u)
            .map(|(m, _)| m.id.clone())
            .collect(),
    }
}

/// Segment by segment (the caller has checked both sides have the same segments). Truth
/// segments without a state are skipped.
pub(crate) fn compare_states(
    truth: &[SegmentTruth],
    measured: &[SegmentReport],
) -> Vec<StateComparison> {
    let diff = |m: Option<f64>, t: Option<f64>| m.zip(t).map(|(m, t)| m - t);
    truth
        .iter()
        .zip(measured)
        .enumerate()
        .filter(|(_, (t, _))| !t.state.is_empty())
        .map(|(i, (t, m))| StateComparison {
            segment: i + 1,
            kind: t.kind.clone(),
            truth_state: Some(t.state.clone()),
            measured_state: m.state.clone(),
            correct: m.state.as_deref() == Some(t.state.as_str()),
            embedment_error_mm: diff(m.embedment_mm, Some(t.embedment_mm)),
            embedment_sigma_mm: m.embedment_sigma_mm,
            gap_truth_mm: t.gap_mm,
            gap_error_mm: diff(m.gap_mm, t.gap_mm),
            span_length_truth_mm: t.span_length_mm,
            span_length_error_mm: diff(m.span_length_mm, t.span_length_mm),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::{PipeSpec, SceneSpec, SeabedSpec, SegmentKind, SegmentSpec};

    fn scene() -> Scene {
        Scene::new(&SceneSpec {
            pipe: Some(PipeSpec {
                start: [0.0, 0.0, 0.1],
                direction: [1.0, 0.0, 0.0],
                bend: None,
                segments: vec![SegmentSpec {
                    kind: SegmentKind::Section,
                    start_m: 0.0,
                    length_m: 0.3,
                    radius_m: 0.025,
                    wall_m: None,
                    ovality: None,
                }],
            }),
            block: None,
            defects: Vec::new(),
            seabed: SeabedSpec {
                seed: 1,
                octaves: Vec::new(),
                grid_m: 0.01,
                x_range: [-0.1, 0.4],
                y_range: [-0.2, 0.2],
                relief: None,
            },
            texture_seed: 1,
        })
    }

    fn entry(id: &str, kind: &str, axial: f64, clock: f64, depth: Option<f64>) -> DefectEntry {
        DefectEntry {
            id: id.into(),
            kind: kind.into(),
            axial_mm: axial,
            clock_deg: clock,
            length_mm: 20.0,
            width_mm: 15.0,
            depth_mm: depth,
            height_mm: None,
            depth_pct_od: None,
        }
    }

    #[test]
    fn defects_match_where_they_lie_on_the_true_pipe_and_the_rest_are_counted() {
        let scene = scene();
        // The report's axis starts 2 mm further along the true pipe.
        let axis = ReportAxis {
            point: Point3::new(0.002, 0.0, 0.1),
            direction: Vector3::x(),
            radius_mm: 25.0,
        };
        let truth = vec![
            entry("D1", "depression", 80.0, 10.0, Some(3.0)),
            entry("D2", "depression", 200.0, 350.0, Some(2.0)),
        ];
        let measured = vec![
            // D2 seen at 198 mm from the report's start = 200 mm on the true pipe, 5° across
            // the top from it.
            entry("m1", "depression", 198.0, 5.0, Some(2.1)),
            entry("m2", "attachment", 150.0, 0.0, None),
        ];
        let e = compare_defects(
            &truth,
            &measured,
            Some(&axis),
            &scene,
            &Isometry3::identity(),
            25.0,
        );
        assert_eq!(e.matched.len(), 1);
        let m = &e.matched[0];
        assert_eq!((m.truth_id.as_str(), m.measured_id.as_str()), ("D2", "m1"));
        assert!(m.axial_error_mm.abs() < 1e-9, "{}", m.axial_error_mm);
        assert!(
            (m.clock_error_deg - 15.0).abs() < 1e-9,
            "{}",
            m.clock_error_deg
        );
        assert!((m.size_error_mm.unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(e.missed, vec!["D1".to_string()]);
        assert_eq!(e.false_alarms, vec!["m2".to_string()]);
    }

    #[test]
    fn wrapped_angles_are_signed_the_short_way() {
        assert!((wrap_deg(355.0) + 5.0).abs() < 1e-12);
        assert!((wrap_deg(-350.0) - 10.0).abs() < 1e-12);
        assert_eq!(wrap_deg(180.0), 180.0);
    }
}
