//! Looks at the unrolled surface of a reconstructed cloud around given positions and runs the
//! defect search on it, to see why a defect is fragmented or missed.
//!
//! `cargo run --release --example defect_debug -- CLOUD.ply [--truth TRUTH.json] [AXIAL_MM CLOCK_DEG]...`
//!
//! With `--truth`, each true defect is matched to the nearest found one (centre within half
//! its length + 5 mm along the axis and half its width + 5 mm around) and the errors printed;
//! unmatched found ones are false alarms.
//!
//! Per position: the grid of cell deviations (one character per cell: `.` no data, `-`/`+`
//! within ±0.25 mm, digits 1–9 the inward displacement in 0.5 mm steps, letters a–i outward)
//! with the region labels, then every defect found.
use std::path::PathBuf;

use nalgebra::Point3;
use uwsld::assess::{
    find_defects, fit_pipe_profiles, unroll, DefectConfig, PipeFitConfig, PipeFrame, StraightFrame,
    UnrollConfig,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let truth = match args.iter().position(|a| a == "--truth") {
        Some(k) if k + 1 < args.len() => {
            let path = args.remove(k + 1);
            args.remove(k);
            Some(serde_json::from_str::<serde_json::Value>(
                &std::fs::read_to_string(path)?,
            )?)
        }
        _ => None,
    };
    let Some(cloud) = args.first() else {
        return Err("usage: defect_debug CLOUD.ply [AXIAL_MM CLOCK_DEG]...".into());
    };
    let raw = uwsld::report::read_ply(&PathBuf::from(cloud))?;
    let points: Vec<Point3<f64>> = raw
        .iter()
        .map(|c| Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64))
        .collect();
    let frames: Vec<u32> = raw.iter().map(|c| c.frame).collect();
    let model = fit_pipe_profiles(&points, &frames, &PipeFitConfig::default())?;
    for s in &model.segments {
        println!(
            "segment {:?} {:.2}–{:.2} mm, diameter {:.2}",
            s.kind, s.start_mm, s.end_mm, s.diameter_mm
        );
    }
    let frame = StraightFrame::new(&model);
    let surface = unroll(&points, &frame, &UnrollConfig::default())?;
    println!(
        "grid {} × {}, cells {:.3} mm × {:.3}°, noise {:.3} mm",
        surface.cols(),
        surface.rows(),
        surface.axial_step_mm,
        surface.clock_step_deg,
        surface.noise_mm
    );
    let positions: Vec<f64> = args[1..].iter().filter_map(|a| a.parse().ok()).collect();
    for pair in positions.chunks(2) {
        let [axial, clock] = pair else { continue };
        println!("\n=== around {axial} mm, {clock}° (rows = clock, top row smallest)");
        let half_rows =
            (25.0 / (surface.clock_step_deg.to_radians() * surface.section_radius_mm)) as isize;
        let half_cols = (22.0 / surface.axial_step_mm) as isize;
        let Some(c0) = surface.col_of(*axial) else {
            continue;
        };
        let r0 = surface.row_of(*clock) as isize;
        for dr in -half_rows..=half_rows {
            let r = (r0 + dr).rem_euclid(surface.rows() as isize) as usize;
            let mut line = format!("{:6.1}° ", surface.clock_deg[r]);
            for dc in -half_cols..=half_cols {
                let c = c0 as isize + dc;
                if c < 0 || c >= surface.cols() as isize {
                    line.push(' ');
                    continue;
                }
                let c = c as usize;
                let i = r * surface.cols() + c;
                let d = surface.deviation_mm[i];
                let ch = if surface.excluded[c] {
                    '|'
                } else if !d.is_finite() {
                    '.'
                } else if d.abs() <= 0.25 {
                    if d < 0.0 {
                        '-'
                    } else {
                        '+'
                    }
                } else {
                    let k = ((d.abs() / 0.5).ceil() as u8).min(9);
                    if d < 0.0 {
                        (b'0' + k) as char
                    } else {
                        (b'a' + k - 1) as char
                    }
                };
                line.push(ch);
            }
            println!("{line}");
        }
        // The largest cell deviations in the window (an outlier cell can pass for the peak).
        let mut top: Vec<(f64, f64, f64, u32)> = Vec::new();
        for dr in -half_rows..=half_rows {
            let r = (r0 + dr).rem_euclid(surface.rows() as isize) as usize;
            for dc in -half_cols..=half_cols {
                let c = c0 as isize + dc;
                if c < 0 || c >= surface.cols() as isize {
                    continue;
                }
                let i = r * surface.cols() + c as usize;
                let d = surface.deviation_mm[i];
                if d.is_finite() {
                    top.push((
                        d.abs(),
                        surface.axial_mm[c as usize],
                        surface.clock_deg[r],
                        surface.count[i],
                    ));
                }
            }
        }
        top.sort_by(|a, b| b.0.total_cmp(&a.0));
        let text: Vec<String> = top
            .iter()
            .take(12)
            .map(|(d, s, c, n)| format!("{d:.2}@{s:.1},{c:.1}°(n{n})"))
            .collect();
        println!("largest |cell| deviations: {}", text.join(" "));
        // The points on the lines through the position, along the axis and around the pipe.
        let r = surface.section_radius_mm;
        let mut along = Vec::new();
        let mut across = Vec::new();
        for p in &points {
            let Some((s, c, rad)) = frame.to_pipe(p) else {
                continue;
            };
            let dev = rad - frame.nominal_radius_mm(s);
            let y = (c - clock + 540.0).rem_euclid(360.0) - 180.0;
            let y = y.to_radians() * r;
            if dev.abs() > 0.5 * r {
                continue;
            }
            if y.abs() <= 0.4 && (s - axial).abs() <= 20.0 {
                along.push((s - axial, dev));
            }
            if (s - axial).abs() <= 0.4 && y.abs() <= 25.0 {
                across.push((y, dev));
            }
        }
        for (name, mut v) in [("along the axis", along), ("around the pipe", across)] {
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            println!("points {name} (offset mm, deviation mm):");
            let text: Vec<String> = v.iter().map(|(x, d)| format!("{x:.2}:{d:.2}")).collect();
            println!("{}", text.join(" "));
        }
    }
    let found = find_defects(
        &points,
        None,
        None,
        &frame,
        &surface,
        &DefectConfig::default(),
    )?;
    println!(
        "\n{} defects; refused: {:?}",
        found.defects.len(),
        found.refused
    );
    for d in &found.defects {
        println!(
            "{} {:?} at {:.2} mm {:.1}°: {:.2} × {:.2} mm, depth {:?} height {:?}, cut_off {}, \
             outline {:.1}–{:.1} mm {:.0}–{:.0}°",
            d.id,
            d.kind,
            d.axial_mm,
            d.clock_deg,
            d.length_mm,
            d.width_mm,
            d.depth_mm.map(|v| (v * 1000.0).round() / 1000.0),
            d.height_mm.map(|v| (v * 1000.0).round() / 1000.0),
            d.cut_off,
            d.outline_axial_mm[0],
            d.outline_axial_mm[1],
            d.outline_clock_deg[0],
            d.outline_clock_deg[1]
        );
    }
    if let Some(truth) = truth {
        compare_with_truth(&found.defects, &truth, &frame);
    }
    Ok(())
}

/// Errors of the found defects against the truth's (axial from the fitted pipe start, which
/// the evaluation corrects through the world frame; lengths, widths and peaks are unaffected).
fn compare_with_truth(
    found: &[uwsld::assess::Defect],
    truth: &serde_json::Value,
    frame: &StraightFrame,
) {
    let radius = frame.nominal_radius_mm(0.5 * frame.length_mm());
    let mut used = vec![false; found.len()];
    let empty = Vec::new();
    let defects = truth["defects"].as_array().unwrap_or(&empty);
    println!("\nagainst the truth:");
    for t in defects {
        let get = |k: &str| t[k].as_f64();
        let (Some(ta), Some(tc), Some(tl), Some(tw)) = (
            get("axial_mm"),
            get("clock_deg"),
            get("length_mm"),
            get("width_mm"),
        ) else {
            continue;
        };
        let tc = tc.rem_euclid(360.0);
        let arc = |d: f64| ((d - tc + 540.0).rem_euclid(360.0) - 180.0).to_radians() * radius;
        let best = found
            .iter()
            .enumerate()
            .filter(|(k, d)| {
                !used[*k]
                    && (d.axial_mm - ta).abs() <= 0.5 * tl + 5.0
                    && arc(d.clock_deg).abs() <= 0.5 * tw + 5.0
            })
            .min_by(|a, b| {
                (a.1.axial_mm - ta)
                    .abs()
                    .total_cmp(&(b.1.axial_mm - ta).abs())
            });
        let id = t["id"].as_str().unwrap_or("?");
        let kind = t["kind"].as_str().unwrap_or("?");
        let Some((k, d)) = best else {
            println!("{id} {kind}: MISSED");
            continue;
        };
        used[k] = true;
        let peak_t = get("depth_mm").or(get("height_mm"));
        let peak_m = d.depth_mm.or(d.height_mm);
        let peak = match (peak_t, peak_m) {
            (Some(t), Some(m)) => format!("{:+.2} %", 100.0 * (m / t - 1.0)),
            _ => "-".into(),
        };
        // The true centre in the fitted frame (the cloud is in the world frame), so each axial
        // edge's error can be told apart from the fitted pipe start's.
        let edges = world_axial_mm(truth, ta, tc, frame).map(|s| {
            let lo = d.axial_mm - 0.5 * d.length_mm - (s - 0.5 * tl);
            let hi = d.axial_mm + 0.5 * d.length_mm - (s + 0.5 * tl);
            format!(", edges −s {lo:+.3} +s {hi:+.3}")
        });
        println!(
            "{id} {kind} as {} {:?}: Δaxial {:+.3}, Δclock-arc {:+.3}, ΔL {:+.3}, ΔW {:+.3}, Δpeak {peak}{}{}",
            d.id,
            d.kind,
            d.axial_mm - ta,
            arc(d.clock_deg),
            d.length_mm - tl,
            d.width_mm - tw,
            edges.unwrap_or_default(),
            if d.cut_off { " (cut_off)" } else { "" }
        );
    }
    for (k, d) in found.iter().enumerate() {
        if !used[k] {
            println!(
                "FALSE ALARM {} {:?} at {:.1} mm {:.1}°: {:.2} × {:.2}",
                d.id, d.kind, d.axial_mm, d.clock_deg, d.length_mm, d.width_mm
            );
        }
    }
}

/// The fitted frame's axial position of the truth's surface point at `axial_mm`, `clock_deg`
/// on its straight axis (clock 0 = up, 90° = right looking along the axis), when the truth
/// gives the axis and the simulator-to-world transform.
fn world_axial_mm(
    truth: &serde_json::Value,
    axial_mm: f64,
    clock_deg: f64,
    frame: &StraightFrame,
) -> Option<f64> {
    let axis = &truth["pipe"]["axis"];
    let v = |k: &str| -> Option<nalgebra::Vector3<f64>> {
        let a = axis[k].as_array()?;
        Some(nalgebra::Vector3::new(
            a.first()?.as_f64()?,
            a.get(1)?.as_f64()?,
            a.get(2)?.as_f64()?,
        ))
    };
    let (origin, dir) = (v("point")?, v("direction")?.try_normalize(1e-12)?);
    let radius_m = 0.5e-3 * truth["pipe"]["diameter_mm"].as_f64()?;
    let up0 = nalgebra::Vector3::z();
    let up = (up0 - dir * dir.dot(&up0)).try_normalize(1e-9)?;
    let right = dir.cross(&up);
    let c = clock_deg.to_radians();
    let p = origin + dir * (1e-3 * axial_mm) + (up * c.cos() + right * c.sin()) * radius_m;
    // The cloud is in the run's world frame; the truth's pipe in the simulator's.
    let t = truth["world"]["T_sim_world"].as_array()?;
    let m: Vec<f64> = t.iter().filter_map(|v| v.as_f64()).collect();
    if m.len() != 16 {
        return None;
    }
    let rotation = nalgebra::Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let shift = nalgebra::Vector3::new(m[3], m[7], m[11]);
    let p = rotation.transpose() * (p - shift);
    frame.to_pipe(&Point3::from(p)).map(|(s, _, _)| s)
}
