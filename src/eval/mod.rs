//! `uwsld evaluate`: a reconstruction against the simulator's ground truth. Distances are to
//! the analytic true surface, never to another reconstruction.
pub mod assess;
pub mod calib;
pub mod scenario;
use crate::error::{Error, Result};
use crate::report::{read_ply, PipeReport};
use crate::sim::truth::DimensionTruth;
use crate::sim::Truth;
use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Serialize)]
pub struct SurfaceErrors {
    pub points: usize,
    pub rmse_mm: f64,
    pub p95_mm: f64,
    pub max_mm: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct LengthError {
    pub name: String,
    pub measured_mm: f64,
    pub truth_mm: f64,
    pub error_mm: f64,
    pub relative_error_pct: f64,
}

impl LengthError {
    pub fn new(name: impl Into<String>, measured_mm: f64, truth_mm: f64) -> Self {
        LengthError {
            name: name.into(),
            measured_mm,
            truth_mm,
            error_mm: measured_mm - truth_mm,
            relative_error_pct: 100.0 * (measured_mm - truth_mm) / truth_mm,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// Every cloud point against the nearest true surface (pipe or seabed).
    pub surface_all: SurfaceErrors,
    /// Points nearer the pipe than the seabed, against the pipe surface.
    pub surface_pipe: SurfaceErrors,
    pub diameter: Option<LengthError>,
    pub length: Option<LengthError>,
    pub segments: Vec<LengthError>,
    /// The block's dimensions (report.json `dimensions[]` against truth.json's, by name).
    pub dimensions: Vec<LengthError>,
    /// Reported defects against the true ones.
    pub defects: assess::DefectEvaluation,
    /// Seabed state of each segment against the truth (same segmentation only).
    pub states: Vec<assess::StateComparison>,
    /// Each section's out-of-roundness against the truth (same segmentation only).
    pub ovality: Vec<assess::OvalityComparison>,
    pub warnings: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
struct MeasuredDimension {
    name: String,
    measured_mm: f64,
}

/// Each measured dimension against the true one of the same name; names on one side only are
/// warned about.
fn compare_dimensions(
    measured: &[MeasuredDimension],
    truth: &[DimensionTruth],
    warnings: &mut Vec<String>,
) -> Vec<LengthError> {
    let mut out = Vec::new();
    for t in truth {
        match measured.iter().find(|m| m.name == t.name) {
            Some(m) => out.push(LengthError::new(&t.name, m.measured_mm, t.truth_mm)),
            None => warnings.push(format!("dimension {}: not in the report", t.name)),
        }
    }
    for m in measured {
        if !truth.iter().any(|t| t.name == m.name) {
            warnings.push(format!("dimension {}: not in the truth", m.name));
        }
    }
    out
}

fn stats(mut d_mm: Vec<f64>) -> SurfaceErrors {
    if d_mm.is_empty() {
        return SurfaceErrors {
            points: 0,
            rmse_mm: f64::NAN,
            p95_mm: f64::NAN,
            max_mm: f64::NAN,
        };
    }
    let n = d_mm.len();
    let rmse = (d_mm.iter().map(|d| d * d).sum::<f64>() / n as f64).sqrt();
    d_mm.sort_by(f64::total_cmp);
    let p95 = d_mm[((n as f64 * 0.95).ceil() as usize).clamp(1, n) - 1];
    SurfaceErrors {
        points: n,
        rmse_mm: rmse,
        p95_mm: p95,
        max_mm: d_mm[n - 1],
    }
}

pub fn evaluate(out_dir: &Path, truth_path: &Path) -> Result<Evaluation> {
    let truth = Truth::load(truth_path)?;
    let cloud_path = out_dir.join("cloud.ply");
    let report_path = out_dir.join("report.json");
    let cloud = read_ply(&cloud_path)?;
    let report_text =
        std::fs::read_to_string(&report_path).map_err(|e| Error::io(&report_path, e))?;
    let report: serde_json::Value = serde_json::from_str(&report_text)
        .map_err(|e| Error::input(&report_path, format!("not valid JSON: {e}")))?;
    if report.get("format").and_then(|f| f.as_str()) != Some(crate::report::REPORT_FORMAT) {
        return Err(Error::input(
            &report_path,
            "field `format`: not a uwsld-report/1 file",
        ));
    }
    let measured: Vec<MeasuredDimension> = entries(&report, "/dimensions", &report_path)?;
    let pipe: Option<PipeReport> = match report.get("pipe") {
        Some(v) if !v.is_null() => Some(
            serde_json::from_value(v.clone())
                .map_err(|e| Error::input(&report_path, format!("field `pipe`: {e}")))?,
        ),
        _ => None,
    };
    let scene = truth.scene();
    let t_sim_world = truth.t_sim_world();
    let (all, pipe_only): (Vec<f64>, Vec<Option<f64>>) = cloud
        .par_iter()
        .map(|c| {
            let p = t_sim_world * Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64);
            // The same minimum `surface_distance` takes, without evaluating the pipe twice.
            let d_pipe = scene.object_surface_distance(p);
            let d_all = d_pipe.min(scene.seabed_distance(p));
            (
                d_all * 1e3,
                (d_pipe <= d_all + 1e-12).then_some(d_pipe * 1e3),
            )
        })
        .unzip();
    let mut warnings = Vec::new();
    let dimensions = compare_dimensions(&measured, &truth.dimensions, &mut warnings);
    let (diameter, length, segments) = match (&pipe, &truth.pipe) {
        (None, None) if !dimensions.is_empty() => (None, None, Vec::new()),
        (None, _) | (_, None) => {
            warnings.push(
                "the report or the truth has no pipe: only surface errors are evaluated".into(),
            );
            (None, None, Vec::new())
        }
        (Some(p), Some(t)) => {
            let mut segs = Vec::new();
            if p.segments.len() == t.segments.len() {
                for (i, (m, s)) in p.segments.iter().zip(&t.segments).enumerate() {
                    if m.kind != s.kind {
                        warnings.push(format!(
                            "segment {i}: measured {} but truth is {}",
                            m.kind, s.kind
                        ));
                    }
                    segs.push(LengthError::new(
                        format!("{} {}", s.kind, i + 1),
                        m.length_mm,
                        s.length_mm,
                    ));
                }
            } else {
                warnings.push(format!(
                    "the report has {} segments, the truth {}: segments not compared one by one",
                    p.segments.len(),
                    t.segments.len()
                ));
            }
            (
                Some(LengthError::new("diameter", p.diameter_mm, t.diameter_mm)),
                Some(LengthError::new("length", p.length_mm, t.length_mm)),
                segs,
            )
        }
    };
    let measured_defects: Vec<assess::DefectEntry> = entries(&report, "/defects", &report_path)?;
    let report_axis = pipe.as_ref().map(|p| assess::ReportAxis {
        point: Point3::from(p.axis.point),
        direction: nalgebra::Vector3::from(p.axis.direction),
        radius_mm: 0.5 * p.diameter_mm,
    });
    if report_axis.is_none() && !measured_defects.is_empty() {
        warnings.push("the report has defects but no pipe axis: they cannot be placed".into());
    }
    let section_radius_mm = truth.pipe.as_ref().map_or(25.0, |t| 0.5 * t.diameter_mm);
    let defects = assess::compare_defects(
        &truth.defects,
        &measured_defects,
        report_axis.as_ref(),
        &scene,
        &t_sim_world,
        section_radius_mm,
    );
    let (states, ovality) = match (&pipe, &truth.pipe) {
        (Some(p), Some(t)) if p.segments.len() == t.segments.len() => (
            assess::compare_states(&t.segments, &p.segments),
            assess::compare_ovality(&t.segments, &p.segments),
        ),
        _ => (Vec::new(), Vec::new()),
    };
    Ok(Evaluation {
        surface_all: stats(all),
        surface_pipe: stats(pipe_only.into_iter().flatten().collect()),
        diameter,
        length,
        segments,
        dimensions,
        defects,
        states,
        ovality,
        warnings,
    })
}

/// The array at a JSON pointer as entries of one kind; absent or null: none.
fn entries<T: serde::de::DeserializeOwned>(
    doc: &serde_json::Value,
    pointer: &str,
    path: &Path,
) -> Result<Vec<T>> {
    match doc.pointer(pointer) {
        None | Some(serde_json::Value::Null) => Ok(Vec::new()),
        Some(v) => serde_json::from_value(v.clone()).map_err(|e| {
            Error::input(
                path,
                format!(
                    "field `{}`: {e}",
                    pointer.trim_start_matches('/').replace('/', ".")
                ),
            )
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dimensions_are_compared_by_name_and_strays_warned() {
        let measured = vec![
            MeasuredDimension {
                name: "X1".into(),
                measured_mm: 60.3,
            },
            MeasuredDimension {
                name: "Q".into(),
                measured_mm: 1.0,
            },
        ];
        let truth = vec![
            DimensionTruth {
                name: "Z1".into(),
                description: String::new(),
                truth_mm: 25.0,
            },
            DimensionTruth {
                name: "X1".into(),
                description: String::new(),
                truth_mm: 60.0,
            },
        ];
        let mut warnings = Vec::new();
        let d = compare_dimensions(&measured, &truth, &mut warnings);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].name, "X1");
        assert!((d[0].error_mm - 0.3).abs() < 1e-12);
        assert!((d[0].relative_error_pct - 0.5).abs() < 1e-9);
        assert_eq!(warnings.len(), 2, "{warnings:?}");
    }
}
