//! `report.html`: one self-contained page an integrity engineer can open from a USB stick on a
//! ship with no network, read without JavaScript and print. Plots are inline SVG drawn with
//! plotters; nothing is fetched (a Content-Security-Policy forbids it even if some text slipped
//! through unescaped), and every piece of text from the log, the calibration or the command line is
//! HTML-escaped.
//!
//! The report is read through its JSON form (`serde_json::to_value`), not its Rust fields: the
//! page is a view of `report.json`, whose field names are the documented contract, so stages that
//! add fields (dimensions, segment states, defects) appear on the page without this module
//! changing, and unknown top-level fields are listed rather than dropped.
use super::json::Report;
use super::trajectory::TrajectorySample;
use crate::error::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::Path;

/// Radial deviation of the pipe surface from the fitted surface, unrolled onto (axial position,
/// clock angle). Axes are cell centres in increasing order.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightMap {
    pub axial_mm: Vec<f64>,
    pub clock_deg: Vec<f64>,
    /// Row-major, one row per clock angle: `deviation_mm[row * axial_mm.len() + col]` is the
    /// deviation at (`axial_mm[col]`, `clock_deg[row]`); positive outward; NaN = no data.
    pub deviation_mm: Vec<f32>,
}

/// A defect's bounding box on the unrolled surface. `clock_deg[0] > clock_deg[1]` means the box
/// wraps through 360°/0°.
#[derive(Debug, Clone, PartialEq)]
pub struct DefectOutline {
    pub id: String,
    pub kind: String,
    pub axial_mm: [f64; 2],
    pub clock_deg: [f64; 2],
}

/// The pipe's side profile along its axis: heights in one vertical frame (mm), NaN = not seen.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileSeries {
    pub axial_mm: Vec<f64>,
    pub pipe_top_mm: Vec<f64>,
    pub pipe_bottom_mm: Vec<f64>,
    pub seabed_mm: Vec<f64>,
    /// (start_mm, end_mm, state): "normal", "buried", "exposed", "suspended", ...
    pub states: Vec<(f64, f64, String)>,
}

/// A part of the page the run may or may not have produced: when missing, the page says why
/// instead of leaving the section out.
#[derive(Debug, Clone)]
pub enum Supplied<'a, T> {
    Data(&'a T),
    Missing { why: String },
}

impl<T> Supplied<'_, T> {
    pub fn missing(why: impl Into<String>) -> Self {
        Supplied::Missing { why: why.into() }
    }
}

/// Sizes of the page's plots, with every default in one place.
#[derive(Debug, Clone, PartialEq)]
pub struct HtmlLayout {
    /// Width of every plot in CSS pixels (default 960: fits a laptop screen and an A4 page at
    /// print scale; the SVGs scale down with the window).
    pub plot_width_px: u32,
    /// Cells of the height map after block-averaging (default 6000). Each cell is one SVG
    /// rectangle (~90 bytes) before runs of one colour are merged, so this bounds the page at
    /// roughly half a megabyte whatever the map's resolution; defect outlines are drawn at their
    /// exact positions, not snapped to the coarser cells.
    pub max_height_map_cells: usize,
    /// Points per plotted line (trajectory, profile; default 2000): far more than a plot's
    /// pixel width, so the decimation is invisible.
    pub max_line_points: usize,
    /// Colour steps on each side of zero in the height map (default 10): quantising lets runs of
    /// one colour share a rectangle and makes the legend exact.
    pub colour_levels_per_side: u32,
}

impl Default for HtmlLayout {
    fn default() -> Self {
        HtmlLayout {
            plot_width_px: 960,
            max_height_map_cells: 6000,
            max_line_points: 2000,
            colour_levels_per_side: 10,
        }
    }
}

/// Everything the page shows, borrowed from the run.
#[derive(Debug, Clone)]
pub struct HtmlInput<'a> {
    pub report: &'a Report,
    pub trajectory: &'a [TrajectorySample],
    pub height_map: Supplied<'a, HeightMap>,
    pub defect_outlines: &'a [DefectOutline],
    pub profile: Supplied<'a, ProfileSeries>,
    pub layout: HtmlLayout,
}

impl<'a> HtmlInput<'a> {
    /// A page with only what every run has: the report and the trajectory.
    pub fn new(report: &'a Report, trajectory: &'a [TrajectorySample]) -> Self {
        HtmlInput {
            report,
            trajectory,
            height_map: Supplied::missing("the assess stage did not produce an unrolled surface"),
            defect_outlines: &[],
            profile: Supplied::missing("the assess stage did not produce a pipe profile"),
            layout: HtmlLayout::default(),
        }
    }
}

pub fn write_html(path: &Path, input: &HtmlInput) -> Result<()> {
    crate::fsutil::write_atomic(path, render_html(input).as_bytes())
}

/// Top-level report fields the page shows in their own sections; any other field is listed
/// under "Other report fields".
const SHOWN_FIELDS: &[&str] = &[
    "format",
    "tool",
    "input",
    "calibration",
    "mode",
    "motion",
    "pipe",
    "defects",
    "dimensions",
    "quality",
    "timings_s",
    "warnings",
];

pub fn render_html(input: &HtmlInput) -> String {
    let report = serde_json::to_value(input.report).unwrap_or_else(|e| {
        // Serializing plain structs cannot fail short of a map with non-string keys; the page
        // still renders, saying what went wrong.
        serde_json::json!({ "warnings": [format!("report could not be serialized: {e}")] })
    });
    let mut page = String::with_capacity(256 * 1024);
    let file_name = report
        .pointer("/input/path")
        .and_then(Value::as_str)
        .map(|p| {
            Path::new(p)
                .file_name()
                .map_or(p.to_string(), |n| n.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "unknown input".into());
    let _ = write!(
        page,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>uwsld inspection report: {}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n",
        esc(&file_name)
    );
    header(&mut page, &report, &file_name);
    warnings(&mut page, &report);
    summary(&mut page, &report);
    defects(&mut page, &report);
    dimensions(&mut page, &report);
    segments(&mut page, &report);
    height_map_section(&mut page, input);
    profile_section(&mut page, input);
    trajectory_section(&mut page, input);
    dvl_health(&mut page, &report, &input.layout);
    image_aid(&mut page, &report);
    quality(&mut page, &report);
    timings(&mut page, &report);
    other_fields(&mut page, &report);
    page.push_str("</body>\n</html>\n");
    page
}

const STYLE: &str = "
body{font-family:system-ui,'Segoe UI',Roboto,'DejaVu Sans',Arial,sans-serif;color:#1a1a1a;
 max-width:1000px;margin:0 auto;padding:1rem 1.5rem;line-height:1.4}
h1{font-size:1.6rem;margin-bottom:.2rem}h2{font-size:1.25rem;border-bottom:2px solid #345;
 padding-bottom:.15rem;margin-top:1.8rem}h3{font-size:1rem;margin-bottom:.3rem}
table{border-collapse:collapse;margin:.4rem 0;font-size:.88rem}
.wide{overflow-x:auto;max-width:100%}
th,td{border:1px solid #aab;padding:.2rem .5rem;text-align:left;vertical-align:top}
th{background:#e8ecf2}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.key{font-weight:600;white-space:nowrap}code{word-break:break-all;font-size:.85rem}
.na{color:#555;font-style:italic}
.warnings{border:3px solid #b3261e;background:#fdecea;padding:.4rem 1rem;margin:1rem 0}
.warnings h2{border:none;color:#b3261e;margin-top:.3rem}
.nowarn{border:2px solid #2e7d32;background:#edf7ee;padding:.4rem 1rem;margin:1rem 0}
.swatch{display:inline-block;width:.9rem;height:.9rem;border:1px solid #444;
 vertical-align:middle;margin:0 .25rem 0 .8rem}
nav{font-size:.9rem}nav a{margin-right:.8rem}
figure{margin:.5rem 0;break-inside:avoid}figcaption{font-size:.85rem;color:#333}
svg{max-width:100%;height:auto;display:block}.maprow{display:flex;align-items:flex-start}
.maprow svg{min-width:0}tr{break-inside:avoid}
@media print{body{max-width:none;padding:0}nav{display:none}a{color:inherit;text-decoration:none}
 *{-webkit-print-color-adjust:exact;print-color-adjust:exact}h2{break-after:avoid}}
";

const SECTIONS: &[(&str, &str)] = &[
    ("warnings", "Warnings"),
    ("summary", "Summary"),
    ("defects", "Defects"),
    ("dimensions", "Dimensions"),
    ("segments", "Pipe segments"),
    ("height-map", "Unrolled height map"),
    ("profile", "Pipe profile"),
    ("trajectory", "Trajectory"),
    ("dvl-health", "DVL health"),
    ("image-aid", "Image aid"),
    ("quality", "Quality"),
    ("timings", "Stage timings"),
];

fn header(page: &mut String, report: &Value, file_name: &str) {
    let tool = report.get("tool");
    let _ = write!(
        page,
        "<header>\n<h1>Pipeline inspection report: {}</h1>\n<p>{} {}, report format {}</p>\n<nav>",
        esc(file_name),
        esc(&text_at(tool, "name")),
        esc(&text_at(tool, "version")),
        esc(&text_at(Some(report), "format")),
    );
    for (id, title) in SECTIONS {
        let _ = write!(page, "<a href=\"#{id}\">{title}</a>");
    }
    page.push_str("</nav>\n</header>\n");
}

fn warnings(page: &mut String, report: &Value) {
    let list: Vec<String> = report
        .get("warnings")
        .and_then(Value::as_array)
        .map(|w| w.iter().map(show).collect())
        .unwrap_or_default();
    if list.is_empty() {
        page.push_str(
            "<section id=\"warnings\" class=\"nowarn\"><h2>Warnings</h2><p>No warnings: \
             every stage ran as configured.</p></section>\n",
        );
        return;
    }
    let _ = write!(
        page,
        "<section id=\"warnings\" class=\"warnings\"><h2>Warnings ({})</h2>\n<ul>",
        list.len()
    );
    for w in &list {
        let _ = write!(page, "<li>{}</li>", esc(w));
    }
    page.push_str("</ul></section>\n");
}

fn summary(page: &mut String, report: &Value) {
    let input = report.get("input");
    let calib = report.get("calibration");
    let camera = calib.and_then(|c| c.get("camera"));
    let motion = report.get("motion");
    let quality = report.get("quality");
    let mut rows: Vec<(&str, String)> =
        vec![
            ("Input", text_at(input, "path")),
            ("SHA-256", text_at(input, "sha256")),
            ("Camera topic", text_at(input, "camera_topic")),
            (
                "Time span",
                format!(
                    "{} s (stamps {} … {} ns)",
                    text_at(input, "duration_s"),
                    text_at(input, "start_stamp_ns"),
                    text_at(input, "end_stamp_ns")
                ),
            ),
            ("Mode", report.get("mode").map_or_else(|| "—".into(), show)),
            ("Calibration", text_at(calib, "path")),
            (
                "Camera",
                match camera {
                    Some(c) => format!(
                        "{}, {} × {} px, f = {} px{}",
                        text_at(Some(c), "model"),
                        text_at(Some(c), "width"),
                        text_at(Some(c), "height"),
                        c.pointer("/K/0").map_or_else(|| "—".into(), show),
                        c.get("rms_px").filter(|v| !v.is_null()).map_or_else(
                            String::new,
                            |v| format!(", reprojection RMS {} px", show(v))
                        )
                    ),
                    None => "—".into(),
                },
            ),
            ("Laser plane", text_at(calib, "laser_plane")),
            (
                "Frames",
                format!(
                    "{} used of {} ({} dropped)",
                    text_at(input, "frames_used"),
                    text_at(input, "frames_total"),
                    text_at(input, "frames_dropped")
                ),
            ),
            (
                "Points",
                format!(
                    "{} in the cloud, {} on the pipe",
                    text_at(quality, "points"),
                    text_at(quality, "pipe_points")
                ),
            ),
            ("Motion source", text_at(motion, "source")),
            (
                "Speed",
                match motion
                    .and_then(|m| m.get("speed_m_s"))
                    .filter(|v| !v.is_null())
                {
                    Some(v) => format!("{} m/s (given)", show(v)),
                    None => "not given: measured by the motion source".into(),
                },
            ),
            ("Distance", format!("{} m", text_at(motion, "distance_m"))),
        ];
    if let Some(calib) = calib.and_then(Value::as_object) {
        for (k, v) in calib {
            if !matches!(k.as_str(), "path" | "camera" | "laser_plane") {
                rows.push(("Calibration field", format!("{k}: {}", show(v))));
            }
        }
    }
    match report.get("pipe").filter(|p| !p.is_null()) {
        Some(pipe) => rows.push((
            "Pipe",
            format!(
                "diameter {} mm, length {} mm, fit RMSE {} mm",
                text_at(Some(pipe), "diameter_mm"),
                text_at(Some(pipe), "length_mm"),
                text_at(Some(pipe), "fit_rmse_mm")
            ),
        )),
        None => rows.push(("Pipe", "no pipe was fitted to the cloud".into())),
    }
    page.push_str("<section id=\"summary\"><h2>Summary</h2>\n<table>");
    for (k, v) in rows {
        let cell = if k == "SHA-256" || k == "Input" || k == "Calibration" {
            format!("<code>{}</code>", esc(&v))
        } else {
            esc(&v)
        };
        let _ = write!(page, "<tr><td class=\"key\">{k}</td><td>{cell}</td></tr>");
    }
    page.push_str("</table></section>\n");
}

/// A table column: its heading and the report fields that fill it, first present wins.
struct Column {
    heading: &'static str,
    keys: &'static [&'static str],
}

const DEFECT_COLUMNS: &[Column] = &[
    Column {
        heading: "id",
        keys: &["id"],
    },
    Column {
        heading: "kind",
        keys: &["kind"],
    },
    Column {
        heading: "axial position (mm)",
        keys: &["axial_mm"],
    },
    Column {
        heading: "clock (deg)",
        keys: &["clock_deg"],
    },
    Column {
        heading: "length (mm)",
        keys: &["length_mm"],
    },
    Column {
        heading: "width (mm)",
        keys: &["width_mm"],
    },
    Column {
        heading: "depth / height (mm)",
        keys: &["depth_mm", "height_mm"],
    },
    Column {
        heading: "% OD",
        keys: &["depth_pct_od"],
    },
    Column {
        heading: "uncertainty (mm)",
        keys: &["uncertainty_mm"],
    },
];

const SEGMENT_COLUMNS: &[Column] = &[
    Column {
        heading: "kind",
        keys: &["kind"],
    },
    Column {
        heading: "start (mm)",
        keys: &["start_mm"],
    },
    Column {
        heading: "end (mm)",
        keys: &["end_mm"],
    },
    Column {
        heading: "length (mm)",
        keys: &["length_mm"],
    },
    Column {
        heading: "diameter (mm)",
        keys: &["diameter_mm"],
    },
    Column {
        heading: "state",
        keys: &["state"],
    },
    Column {
        heading: "gap / cover (mm)",
        keys: &["gap_mm", "cover_mm"],
    },
    Column {
        heading: "span length (mm)",
        keys: &["span_length_mm"],
    },
    Column {
        heading: "embedment (mm)",
        keys: &["embedment_mm"],
    },
    Column {
        heading: "embedment σ (mm)",
        keys: &["embedment_sigma_mm"],
    },
    Column {
        heading: "out of round (mm)",
        keys: &["out_of_roundness_mm"],
    },
    Column {
        heading: "out of round σ (mm)",
        keys: &["out_of_roundness_sigma_mm"],
    },
    Column {
        heading: "ovality (% OD)",
        keys: &["ovality_pct"],
    },
    Column {
        heading: "major axis (deg)",
        keys: &["major_axis_clock_deg"],
    },
    Column {
        heading: "seen arc (deg)",
        keys: &["ovality_arc_deg"],
    },
];

const STREAM_COLUMNS: &[Column] = &[
    Column {
        heading: "sensor",
        keys: &["sensor"],
    },
    Column {
        heading: "topic",
        keys: &["topic"],
    },
    Column {
        heading: "messages",
        keys: &["messages"],
    },
    Column {
        heading: "rate (Hz)",
        keys: &["rate_hz"],
    },
    Column {
        heading: "jitter (ms)",
        keys: &["jitter_ms"],
    },
    Column {
        heading: "gaps",
        keys: &["gaps"],
    },
    Column {
        heading: "duplicates",
        keys: &["duplicates"],
    },
    Column {
        heading: "out of order",
        keys: &["out_of_order"],
    },
    Column {
        heading: "invalid",
        keys: &["invalid"],
    },
];

fn defects(page: &mut String, report: &Value) {
    page.push_str("<section id=\"defects\"><h2>Defects</h2>\n");
    let rows = report.get("defects").and_then(Value::as_array);
    match rows {
        Some(rows) => table(page, rows, DEFECT_COLUMNS, "no defects reported"),
        None => not_available(page, "the report has no defect list"),
    }
    page.push_str("</section>\n");
}

fn dimensions(page: &mut String, report: &Value) {
    page.push_str("<section id=\"dimensions\"><h2>Dimensions</h2>\n");
    match report.get("dimensions").and_then(Value::as_array) {
        Some(rows) => table(page, rows, &[], "no dimensions measured"),
        None => not_available(
            page,
            "this run measured no object dimensions (only block scenes have them)",
        ),
    }
    page.push_str("</section>\n");
}

fn segments(page: &mut String, report: &Value) {
    page.push_str("<section id=\"segments\"><h2>Pipe segments</h2>\n");
    match report.pointer("/pipe/segments").and_then(Value::as_array) {
        Some(rows) => {
            if !rows.iter().any(|r| r.get("state").is_some()) {
                page.push_str(
                    "<p class=\"na\">Seabed state (normal / buried / exposed / suspended): not \
                     available (this run did not assess the seabed).</p>\n",
                );
            }
            table(page, rows, SEGMENT_COLUMNS, "no segments found");
        }
        None => not_available(page, "no pipe was fitted to the cloud"),
    }
    page.push_str("</section>\n");
}

/// A table of report objects: the given columns (all of them, so an empty table still shows
/// what would be measured), then any other field the rows carry under its report name.
fn table(page: &mut String, rows: &[Value], columns: &[Column], empty: &str) {
    let mut extra: Vec<&str> = Vec::new();
    for row in rows {
        if let Some(obj) = row.as_object() {
            for k in obj.keys() {
                let known = columns.iter().any(|c| c.keys.contains(&k.as_str()));
                if !known && !extra.contains(&k.as_str()) {
                    extra.push(k);
                }
            }
        }
    }
    // Wide tables scroll inside the page instead of running past its edge.
    page.push_str("<div class=\"wide\"><table><tr>");
    for c in columns {
        let _ = write!(page, "<th>{}</th>", c.heading);
    }
    for k in &extra {
        let _ = write!(page, "<th>{}</th>", esc(k));
    }
    page.push_str("</tr>\n");
    if rows.is_empty() {
        let _ = writeln!(
            page,
            "<tr><td colspan=\"{}\" class=\"na\">{}</td></tr>",
            (columns.len() + extra.len()).max(1),
            esc(empty)
        );
    }
    for row in rows {
        page.push_str("<tr>");
        for c in columns {
            let v = c.keys.iter().find_map(|k| row.get(*k));
            cell(page, v);
        }
        for k in &extra {
            cell(page, row.get(*k));
        }
        page.push_str("</tr>\n");
    }
    page.push_str("</table></div>\n");
}

fn cell(page: &mut String, v: Option<&Value>) {
    match v {
        Some(n @ Value::Number(_)) => {
            let _ = write!(page, "<td class=\"num\">{}</td>", esc(&show(n)));
        }
        Some(v) => {
            let _ = write!(page, "<td>{}</td>", esc(&show(v)));
        }
        None => page.push_str("<td>—</td>"),
    }
}

fn key_value_table(page: &mut String, obj: &serde_json::Map<String, Value>) {
    page.push_str("<table>");
    for (k, v) in obj {
        let _ = write!(page, "<tr><td class=\"key\">{}</td>", esc(k));
        cell(page, Some(v));
        page.push_str("</tr>");
    }
    page.push_str("</table>\n");
}

fn not_available(page: &mut String, why: &str) {
    let _ = writeln!(page, "<p class=\"na\">Not available ({}).</p>", esc(why));
}

fn figure(page: &mut String, svg: std::result::Result<String, String>, caption: &str) {
    match svg {
        Ok(svg) => {
            let _ = writeln!(
                page,
                "<figure>{svg}<figcaption>{}</figcaption></figure>",
                esc(caption)
            );
        }
        Err(e) => not_available(page, &format!("the plot could not be drawn: {e}")),
    }
}

fn height_map_section(page: &mut String, input: &HtmlInput) {
    page.push_str("<section id=\"height-map\"><h2>Unrolled height map</h2>\n");
    match &input.height_map {
        Supplied::Data(map) => match Grid::from_map(map, input.layout.max_height_map_cells) {
            Ok(grid) => {
                let svg = height_map_svg(&grid, input.defect_outlines, &input.layout);
                figure(
                    page,
                    svg,
                    &format!(
                        "Radial deviation from the fitted pipe surface (blue inward, red outward; \
                         grey: no data), {} × {} cells shown of {} × {}; defects outlined at \
                         their measured extent.",
                        grid.cols,
                        grid.rows,
                        map.axial_mm.len(),
                        map.clock_deg.len()
                    ),
                );
            }
            Err(why) => not_available(page, &why),
        },
        Supplied::Missing { why } => {
            not_available(page, why);
            if !input.defect_outlines.is_empty() {
                let _ = writeln!(
                    page,
                    "<p class=\"na\">{} defect outlines not drawn (no map to draw them on).</p>",
                    input.defect_outlines.len()
                );
            }
        }
    }
    page.push_str("</section>\n");
}

fn profile_section(page: &mut String, input: &HtmlInput) {
    page.push_str("<section id=\"profile\"><h2>Pipe profile</h2>\n");
    match &input.profile {
        Supplied::Data(p) => match profile_svg(p, &input.layout) {
            Ok(svg) => {
                let _ = writeln!(
                    page,
                    "<figure>{svg}<figcaption>Pipe top and bottom and the seabed along the \
                     pipe; the band at the foot shows each stretch's state:{}</figcaption>\
                     </figure>",
                    state_legend(&p.states)
                );
            }
            Err(why) => not_available(page, &why),
        },
        Supplied::Missing { why } => not_available(page, why),
    }
    page.push_str("</section>\n");
}

fn trajectory_section(page: &mut String, input: &HtmlInput) {
    page.push_str("<section id=\"trajectory\"><h2>Trajectory</h2>\n");
    let samples: Vec<&TrajectorySample> = input
        .trajectory
        .iter()
        .filter(|s| s.t_s.is_finite() && s.position.iter().all(|c| c.is_finite()))
        .collect();
    if samples.is_empty() {
        not_available(page, "the run produced no finite trajectory samples");
    } else {
        let kept = decimate(&samples, input.layout.max_line_points);
        // In mm like every length the report gives: drift across track is millimetres.
        let plan: Vec<(f64, f64)> = kept
            .iter()
            .map(|s| (s.position[0] * 1e3, s.position[1] * 1e3))
            .collect();
        let height: Vec<(f64, f64)> = kept.iter().map(|s| (s.t_s, s.position[2] * 1e3)).collect();
        let w = input.layout.plot_width_px;
        figure(
            page,
            line_plot(&plan, (w, w * 2 / 5), "x (mm)", "y (mm)"),
            &format!(
                "Plan view of the camera's path (world x–y; the axes are scaled independently so \
                 drift across track shows), {} samples.",
                samples.len()
            ),
        );
        figure(
            page,
            line_plot(&height, (w, w / 4), "time (s)", "z (mm)"),
            "Height (world z) over time.",
        );
    }
    page.push_str("</section>\n");
}

fn dvl_health(page: &mut String, report: &Value, layout: &HtmlLayout) {
    page.push_str("<section id=\"dvl-health\"><h2>DVL health</h2>\n");
    let nav = report
        .pointer("/motion/navigation")
        .filter(|n| !n.is_null());
    let Some(nav) = nav else {
        let why = format!(
            "motion source \"{}\": no pose fusion ran, so no sensor was assessed",
            text_at(report.get("motion"), "source")
        );
        not_available(page, &why);
        page.push_str("</section>\n");
        return;
    };
    let mut streams = Vec::new();
    if let Some(imu) = nav.get("imu").filter(|v| v.is_object()) {
        streams.push(with_first_field("sensor", "IMU", imu));
    }
    if let Some(dvl) = nav.pointer("/dvl/stream").filter(|v| v.is_object()) {
        streams.push(with_first_field("sensor", "DVL", dvl));
    }
    let _ = writeln!(
        page,
        "<p>Fusion method {}, bias states {}.</p>",
        esc(&text_at(Some(nav), "method")),
        esc(&text_at(Some(nav), "bias_states"))
    );
    table(page, &streams, STREAM_COLUMNS, "no sensor streams");
    match nav.get("dvl").filter(|d| d.is_object()) {
        Some(dvl) => {
            let _ = writeln!(
                page,
                "<p>Pings accepted {}, rejected by the consistency gate {}, marked invalid by \
                 the DVL {}; longest outage {} s.</p>",
                esc(&text_at(Some(dvl), "accepted")),
                esc(&text_at(Some(dvl), "rejected")),
                esc(&text_at(Some(dvl), "invalid")),
                esc(&text_at(Some(dvl), "outage_s"))
            );
            let runs = health_runs(dvl);
            let outages = outage_spans(dvl);
            if runs.is_empty() {
                not_available(page, "the DVL timeline is empty");
            } else {
                let svg = dvl_timeline_svg(&runs, &outages, layout);
                let caption = format!(
                    "Upper band: DVL pings by status over time (s since the first frame); lower \
                     band: {} outage(s) longer than the outage limit.",
                    outages.len()
                );
                match svg {
                    Ok(svg) => {
                        let _ = writeln!(
                            page,
                            "<figure>{svg}<figcaption>{}{}</figcaption></figure>",
                            esc(&caption),
                            swatches(&[
                                ("accepted", health_colour("accepted")),
                                ("rejected", health_colour("rejected")),
                                ("invalid", health_colour("invalid")),
                                ("outage", OUTAGE),
                            ])
                        );
                    }
                    Err(e) => not_available(page, &format!("the plot could not be drawn: {e}")),
                }
            }
        }
        None => not_available(page, "the log has no DVL stream"),
    }
    page.push_str("</section>\n");
}

fn with_first_field(key: &str, value: &str, obj: &Value) -> Value {
    let mut m = serde_json::Map::new();
    m.insert(key.into(), Value::String(value.into()));
    if let Some(o) = obj.as_object() {
        m.extend(o.iter().map(|(k, v)| (k.clone(), v.clone())));
    }
    Value::Object(m)
}

fn image_aid(page: &mut String, report: &Value) {
    page.push_str("<section id=\"image-aid\"><h2>Image aid</h2>\n");
    match report
        .pointer("/motion/navigation/image_aid")
        .and_then(Value::as_object)
    {
        Some(aid) => {
            let mut counts = aid.clone();
            let failures = counts.remove("failures");
            key_value_table(page, &counts);
            match failures.as_ref().and_then(Value::as_object) {
                Some(f) if !f.is_empty() => {
                    page.push_str("<h3>Frames without a measurement, by reason</h3>\n");
                    key_value_table(page, f);
                }
                _ => page.push_str("<p>Every frame gave a measurement or none was tried.</p>\n"),
            }
        }
        None => match report.pointer("/motion/sway").and_then(Value::as_object) {
            Some(sway) => {
                page.push_str(
                    "<p>With the known speed, the images measured the platform's sway about \
                     the uniform line, which was added to it:</p>\n",
                );
                key_value_table(page, sway);
            }
            None => not_available(page, "no pose fusion ran, so the images did not aid it"),
        },
    }
    page.push_str("</section>\n");
}

fn quality(page: &mut String, report: &Value) {
    page.push_str("<section id=\"quality\"><h2>Quality</h2>\n");
    match report.get("quality").and_then(Value::as_object) {
        Some(q) => key_value_table(page, q),
        None => not_available(page, "the report has no quality block"),
    }
    page.push_str("</section>\n");
}

fn timings(page: &mut String, report: &Value) {
    page.push_str("<section id=\"timings\"><h2>Stage timings (s)</h2>\n");
    match report.get("timings_s").and_then(Value::as_object) {
        Some(t) => key_value_table(page, t),
        None => not_available(page, "the report has no timings"),
    }
    page.push_str("</section>\n");
}

fn other_fields(page: &mut String, report: &Value) {
    let Some(obj) = report.as_object() else {
        return;
    };
    let mut other = serde_json::Map::new();
    for (k, v) in obj {
        if !SHOWN_FIELDS.contains(&k.as_str()) {
            other.insert(k.clone(), v.clone());
        }
    }
    if !other.is_empty() {
        page.push_str("<section id=\"other\"><h2>Other report fields</h2>\n");
        key_value_table(page, &other);
        page.push_str("</section>\n");
    }
}

// ---- text ----

/// Escapes text for HTML element content and double- or single-quoted attribute values.
pub fn escape_html(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn esc(s: &str) -> String {
    escape_html(s)
}

/// A report field as text, "—" when absent or null.
fn text_at(obj: Option<&Value>, key: &str) -> String {
    obj.and_then(|o| o.get(key))
        .map_or_else(|| "—".into(), show)
}

/// A JSON value as a reader would want it: numbers to a sensible precision, lists and objects
/// inline.
fn show(v: &Value) -> String {
    match v {
        Value::Null => "—".into(),
        Value::Bool(b) => if *b { "yes" } else { "no" }.into(),
        Value::Number(n) => match (n.as_i64(), n.as_u64(), n.as_f64()) {
            (Some(i), _, _) => i.to_string(),
            (_, Some(u), _) => u.to_string(),
            (_, _, Some(x)) => number(x),
            _ => n.to_string(),
        },
        Value::String(s) => s.clone(),
        Value::Array(items) => {
            const SHOWN: usize = 12;
            let mut parts: Vec<String> = items.iter().take(SHOWN).map(show).collect();
            if items.len() > SHOWN {
                parts.push(format!("… ({} items)", items.len()));
            }
            format!("[{}]", parts.join(", "))
        }
        Value::Object(m) => m
            .iter()
            .map(|(k, v)| format!("{k}: {}", show(v)))
            .collect::<Vec<_>>()
            .join("; "),
    }
}

/// An axis tick without trailing zeros ("350", "0.0005").
fn tick(v: &f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

fn number(x: f64) -> String {
    let a = x.abs();
    if !x.is_finite() {
        "—".into()
    } else if x == x.trunc() && a < 1e15 {
        format!("{x:.0}")
    } else if !(1e-4..1e6).contains(&a) {
        format!("{x:.3e}")
    } else if a >= 100.0 {
        format!("{x:.1}")
    } else if a >= 1.0 {
        format!("{x:.3}")
    } else {
        format!("{x:.4}")
    }
}

// ---- plots ----

type PlotResult = std::result::Result<(), Box<dyn std::error::Error>>;

/// Draws into an SVG string. The SVG namespace attribute is dropped: inline SVG in HTML does not
/// need it, and the page then holds no URL at all.
fn svg_plot(
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> PlotResult,
) -> std::result::Result<String, String> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(buf.replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1))
}

const AXIS_FONT: (&str, u32) = ("sans-serif", 15);

/// A finite range around `values` with a margin, never empty: a constant series (a stationary
/// platform's height) gets at least ±1 unit so its axis still reads as numbers near the value.
fn padded_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return 0.0..1.0;
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.04 * span
    } else {
        (lo.abs() * 0.01).max(1.0)
    };
    (lo - pad)..(hi + pad)
}

fn decimate<T: Copy>(items: &[T], max: usize) -> Vec<T> {
    let stride = items.len().div_ceil(max.max(2)).max(1);
    let mut kept: Vec<T> = items.iter().step_by(stride).copied().collect();
    // The last sample is where the run ended: keep it whatever the stride.
    if let Some(last) = items.last() {
        if (items.len() - 1) % stride != 0 {
            kept.push(*last);
        }
    }
    kept
}

fn line_plot(
    points: &[(f64, f64)],
    size: (u32, u32),
    x_desc: &str,
    y_desc: &str,
) -> std::result::Result<String, String> {
    let xr = padded_range(points.iter().map(|p| p.0));
    let yr = padded_range(points.iter().map(|p| p.1));
    svg_plot(size, |root| {
        let mut chart = ChartBuilder::on(root)
            .margin(12)
            .margin_right(28)
            .x_label_area_size(44)
            .y_label_area_size(78)
            .build_cartesian_2d(xr, yr)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .label_style(AXIS_FONT)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        chart.draw_series(LineSeries::new(
            points.iter().copied(),
            RGBColor(21, 78, 140).stroke_width(2),
        ))?;
        if let (Some(first), Some(last)) = (points.first(), points.last()) {
            chart.draw_series([
                Circle::new(*first, 4, RGBColor(46, 125, 50).filled()),
                Circle::new(*last, 4, RGBColor(179, 38, 30).filled()),
            ])?;
        }
        Ok(())
    })
}

/// The height map block-averaged to at most the layout's cell count, with each output cell's
/// edges.
struct Grid {
    cols: usize,
    rows: usize,
    /// Edges along the axis, mm: cols + 1 of them.
    axial_edges: Vec<f64>,
    /// Edges along the clock, deg: rows + 1 of them.
    clock_edges: Vec<f64>,
    /// Row-major like the input; NaN = no data.
    values: Vec<f64>,
}

impl Grid {
    fn from_map(map: &HeightMap, max_cells: usize) -> std::result::Result<Grid, String> {
        let (nx, ny) = (map.axial_mm.len(), map.clock_deg.len());
        if nx == 0 || ny == 0 {
            return Err("the height map is empty".into());
        }
        if map.deviation_mm.len() != nx * ny {
            return Err(format!(
                "the height map has {} values for {nx} axial × {ny} clock cells",
                map.deviation_mm.len()
            ));
        }
        let increasing =
            |a: &[f64]| a.iter().all(|v| v.is_finite()) && a.windows(2).all(|w| w[1] > w[0]);
        if !increasing(&map.axial_mm) || !increasing(&map.clock_deg) {
            return Err("the height map's axes are not finite and increasing".into());
        }
        // Aim for cells about square on screen (the plot is about twice as wide as tall), so
        // neither direction is starved when one axis has far more cells than the other; rows
        // the columns leave unused go back to the clock direction.
        let budget = max_cells.max(1);
        let target_rows = ((budget as f64 / PLOT_ASPECT).sqrt().floor() as usize).max(1);
        let mut by = ny.div_ceil(ny.min(target_rows));
        let bx = nx.div_ceil(nx.min((budget / ny.div_ceil(by)).max(1)));
        by = by.min(ny.div_ceil(ny.min((budget / nx.div_ceil(bx)).max(1))));
        let (cols, rows) = (nx.div_ceil(bx), ny.div_ceil(by));
        let ax = cell_edges(&map.axial_mm);
        let cl = cell_edges(&map.clock_deg);
        let axial_edges: Vec<f64> = (0..=cols).map(|c| ax[(c * bx).min(nx)]).collect();
        let clock_edges: Vec<f64> = (0..=rows).map(|r| cl[(r * by).min(ny)]).collect();
        let mut values = vec![f64::NAN; cols * rows];
        for r in 0..rows {
            for c in 0..cols {
                let (mut sum, mut n) = (0.0, 0usize);
                for y in r * by..((r + 1) * by).min(ny) {
                    for x in c * bx..((c + 1) * bx).min(nx) {
                        let v = map.deviation_mm[y * nx + x];
                        if v.is_finite() {
                            sum += v as f64;
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    values[r * cols + c] = sum / n as f64;
                }
            }
        }
        Ok(Grid {
            cols,
            rows,
            axial_edges,
            clock_edges,
            values,
        })
    }
}

/// Edges between cell centres; the outer edges half a spacing beyond the end centres.
/// Width over height of the height map's plotting area.
const PLOT_ASPECT: f64 = 2.0;

fn cell_edges(centres: &[f64]) -> Vec<f64> {
    let n = centres.len();
    if n == 1 {
        return vec![centres[0] - 0.5, centres[0] + 0.5];
    }
    let mut e = Vec::with_capacity(n + 1);
    e.push(centres[0] - 0.5 * (centres[1] - centres[0]));
    for w in centres.windows(2) {
        e.push(0.5 * (w[0] + w[1]));
    }
    e.push(centres[n - 1] + 0.5 * (centres[n - 1] - centres[n - 2]));
    e
}

/// Half-width of the colour scale, mm: the largest |deviation| shown, so no cell is clipped and
/// a colour always means what the legend says (a percentile would clip exactly the defects,
/// which cover a tiny fraction of a sound pipe), rounded up to a round number for the legend.
fn colour_limit(values: &[f64]) -> f64 {
    let largest = values
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(0.05);
    // Dividing by 10^-k keeps 0.3 exactly 0.3, where multiplying by 0.1 would not.
    let exponent = largest.log10().floor() as i32;
    let scaled = |m: f64| {
        if exponent >= 0 {
            m * 10f64.powi(exponent)
        } else {
            m / 10f64.powi(-exponent)
        }
    };
    [1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0]
        .into_iter()
        .map(scaled)
        .find(|&v| v >= largest * (1.0 - 1e-9))
        .unwrap_or_else(|| scaled(10.0))
}

const NO_DATA: RGBColor = RGBColor(200, 200, 200);
const INWARD: (f64, f64, f64) = (33.0, 102.0, 172.0);
const OUTWARD: (f64, f64, f64) = (178.0, 24.0, 43.0);

/// The colour of quantised level `l` in −levels..=levels: white at zero, blue inward, red outward.
fn level_colour(l: i32, levels: u32) -> RGBColor {
    let t = (l.unsigned_abs() as f64 / levels.max(1) as f64).min(1.0);
    let end = if l < 0 { INWARD } else { OUTWARD };
    let mix = |e: f64| (255.0 + (e - 255.0) * t).round() as u8;
    RGBColor(mix(end.0), mix(end.1), mix(end.2))
}

fn level_of(v: f64, limit: f64, levels: u32) -> i32 {
    let k = levels.max(1) as f64;
    (v / limit * k).round().clamp(-k, k) as i32
}

/// The map and its colour scale as two SVGs side by side, so the scale keeps its size when the
/// page narrows the map.
fn height_map_svg(
    grid: &Grid,
    outlines: &[DefectOutline],
    layout: &HtmlLayout,
) -> std::result::Result<String, String> {
    let levels = layout.colour_levels_per_side;
    let limit = colour_limit(&grid.values);
    let legend_w = 110;
    let w = layout.plot_width_px.saturating_sub(legend_w).max(200);
    let h = w / 2;
    let ax0 = grid.axial_edges[0];
    let ax1 = grid.axial_edges[grid.cols];
    let cl0 = grid.clock_edges[0];
    let cl1 = grid.clock_edges[grid.rows];
    let map = svg_plot((w, h), |root| {
        let mut chart = ChartBuilder::on(root)
            .margin(12)
            .margin_right(28)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(ax0..ax1, cl0..cl1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("axial position (mm)")
            .y_desc("clock position (deg)")
            .label_style(AXIS_FONT)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .draw()?;
        // Runs of one colour along a row share a rectangle: most of a sound pipe is one level.
        let mut cells = Vec::new();
        for r in 0..grid.rows {
            let level_at = |c: usize| {
                let v = grid.values[r * grid.cols + c];
                v.is_finite().then(|| level_of(v, limit, levels))
            };
            let mut c = 0;
            while c < grid.cols {
                let level = level_at(c);
                let mut end = c + 1;
                while end < grid.cols && level_at(end) == level {
                    end += 1;
                }
                let colour = level.map_or(NO_DATA, |l| level_colour(l, levels));
                cells.push(Rectangle::new(
                    [
                        (grid.axial_edges[c], grid.clock_edges[r]),
                        (grid.axial_edges[end], grid.clock_edges[r + 1]),
                    ],
                    colour.filled(),
                ));
                c = end;
            }
        }
        chart.draw_series(cells)?;
        for o in outlines {
            // A box through 360°/0° is drawn as its two pieces at the map's top and bottom.
            let pieces = if o.clock_deg[0] <= o.clock_deg[1] {
                vec![(o.clock_deg[0], o.clock_deg[1])]
            } else {
                vec![(o.clock_deg[0], cl1), (cl0, o.clock_deg[1])]
            };
            for (c0, c1) in &pieces {
                chart.draw_series([Rectangle::new(
                    [(o.axial_mm[0], *c0), (o.axial_mm[1], *c1)],
                    BLACK.stroke_width(2),
                )])?;
            }
            // Above the box's upper edge, where it hides no data of its own defect.
            let (_, label_clock) = pieces[0];
            chart.draw_series([Text::new(
                format!("{} {}", o.id, o.kind),
                (o.axial_mm[0].min(o.axial_mm[1]), label_clock),
                ("sans-serif", 14)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Left, VPos::Bottom)),
            )])?;
        }
        Ok(())
    })?;
    let legend = svg_plot((legend_w, h), |root| {
        let mut legend = ChartBuilder::on(root)
            .margin_top(30)
            .margin_bottom(56)
            .margin_left(8)
            .margin_right(8)
            .right_y_label_area_size(56)
            .build_cartesian_2d(0.0..1.0, -limit..limit)?;
        legend
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .label_style(AXIS_FONT)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .y_labels(9)
            .draw()?;
        let step = limit / levels.max(1) as f64;
        legend.draw_series((-(levels as i32)..=levels as i32).map(|l| {
            let lo = ((l as f64 - 0.5) * step).max(-limit);
            let hi = ((l as f64 + 0.5) * step).min(limit);
            Rectangle::new([(0.0, lo), (1.0, hi)], level_colour(l, levels).filled())
        }))?;
        legend.draw_series([Rectangle::new(
            [(0.0, -limit), (1.0, limit)],
            BLACK.stroke_width(1),
        )])?;
        root.draw(&Text::new(
            "deviation (mm)",
            (4, 8),
            ("sans-serif", 13).into_font().color(&BLACK),
        ))?;
        Ok(())
    })?;
    Ok(format!("<div class=\"maprow\">{map}{legend}</div>"))
}

fn state_colour(state: &str) -> RGBColor {
    match state {
        "normal" => RGBColor(120, 170, 120),
        "buried" => RGBColor(140, 100, 60),
        "exposed" => RGBColor(230, 160, 40),
        "suspended" => RGBColor(200, 50, 50),
        _ => RGBColor(150, 150, 150),
    }
}

fn health_colour(status: &str) -> RGBColor {
    match status {
        "accepted" => RGBColor(76, 160, 80),
        "rejected" => RGBColor(235, 160, 30),
        "invalid" => RGBColor(200, 40, 40),
        _ => RGBColor(150, 150, 150),
    }
}

const OUTAGE: RGBColor = RGBColor(90, 90, 90);

fn hex(c: RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

fn swatches(items: &[(&str, RGBColor)]) -> String {
    let mut s = String::new();
    for (name, colour) in items {
        let _ = write!(
            s,
            "<span class=\"swatch\" style=\"background:{}\"></span>{}",
            hex(*colour),
            esc(name)
        );
    }
    s
}

fn state_legend(states: &[(f64, f64, String)]) -> String {
    let mut names: Vec<&str> = Vec::new();
    for (_, _, s) in states {
        if !names.contains(&s.as_str()) {
            names.push(s);
        }
    }
    if names.is_empty() {
        return " none assessed.".into();
    }
    let items: Vec<(&str, RGBColor)> = names.iter().map(|n| (*n, state_colour(n))).collect();
    swatches(&items)
}

/// Stretches of consecutive finite points: a NaN breaks the line instead of drawing through it.
fn finite_runs(x: &[f64], y: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![Vec::new()];
    for (&a, &b) in x.iter().zip(y) {
        if a.is_finite() && b.is_finite() {
            if let Some(run) = runs.last_mut() {
                run.push((a, b));
            }
        } else if runs.last().is_some_and(|r| !r.is_empty()) {
            runs.push(Vec::new());
        }
    }
    runs.retain(|r| !r.is_empty());
    runs
}

fn profile_svg(p: &ProfileSeries, layout: &HtmlLayout) -> std::result::Result<String, String> {
    let n = p.axial_mm.len();
    if n == 0 && p.states.is_empty() {
        return Err("the profile is empty".into());
    }
    for (name, len) in [
        ("pipe_top_mm", p.pipe_top_mm.len()),
        ("pipe_bottom_mm", p.pipe_bottom_mm.len()),
        ("seabed_mm", p.seabed_mm.len()),
    ] {
        if len != n {
            return Err(format!(
                "the profile's {name} has {len} values for {n} axial positions"
            ));
        }
    }
    let idx: Vec<usize> = decimate(&(0..n).collect::<Vec<_>>(), layout.max_line_points);
    let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let ax = pick(&p.axial_mm);
    let series = [
        ("pipe top", pick(&p.pipe_top_mm), RGBColor(21, 78, 140)),
        (
            "pipe bottom",
            pick(&p.pipe_bottom_mm),
            RGBColor(21, 78, 140),
        ),
        ("seabed", pick(&p.seabed_mm), RGBColor(140, 100, 60)),
    ];
    let states: Vec<&(f64, f64, String)> = p
        .states
        .iter()
        .filter(|s| s.0.is_finite() && s.1.is_finite())
        .collect();
    let xr = padded_range(
        ax.iter()
            .copied()
            .chain(states.iter().flat_map(|s| [s.0, s.1])),
    );
    let yr0 = padded_range(series.iter().flat_map(|s| s.1.iter().copied()));
    // Room under the curves for the state band.
    let band = 0.12 * (yr0.end - yr0.start);
    let yr = (yr0.start - band)..yr0.end;
    let w = layout.plot_width_px;
    svg_plot((w, w * 7 / 20), |root| {
        let mut chart = ChartBuilder::on(root)
            .margin(12)
            .margin_right(28)
            .x_label_area_size(44)
            .y_label_area_size(78)
            .build_cartesian_2d(xr.clone(), yr.clone())?;
        chart
            .configure_mesh()
            .x_desc("axial position (mm)")
            .y_desc("height (mm)")
            .label_style(AXIS_FONT)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (_, values, colour) in &series {
            for run in finite_runs(&ax, values) {
                chart.draw_series(LineSeries::new(run, colour.stroke_width(2)))?;
            }
        }
        for (a, b, state) in &states {
            let (lo, hi) = (a.min(*b), a.max(*b));
            chart.draw_series([Rectangle::new(
                [(lo, yr.start), (hi, yr.start + 0.7 * band)],
                state_colour(state).filled(),
            )])?;
            chart.draw_series([Text::new(
                state.clone(),
                (lo, yr.start + 0.7 * band),
                ("sans-serif", 13).into_font().color(&BLACK),
            )])?;
        }
        Ok(())
    })
}

struct HealthSpan {
    start_s: f64,
    end_s: f64,
    status: String,
}

/// The timeline's runs, each drawn until the next one starts: a run of one ping has zero length
/// but stands for the time until the next ping.
fn health_runs(dvl: &Value) -> Vec<HealthSpan> {
    let mut spans: Vec<HealthSpan> = dvl
        .get("timeline")
        .and_then(Value::as_array)
        .map(|runs| {
            runs.iter()
                .filter_map(|r| {
                    let start = r.get("start_s")?.as_f64()?;
                    let end = r.get("end_s")?.as_f64()?;
                    (start.is_finite() && end.is_finite()).then(|| HealthSpan {
                        start_s: start,
                        end_s: end.max(start),
                        status: show(r.get("status").unwrap_or(&Value::Null)),
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    for i in 1..spans.len() {
        let next = spans[i].start_s;
        if next > spans[i - 1].end_s {
            spans[i - 1].end_s = next;
        }
    }
    spans
}

fn outage_spans(dvl: &Value) -> Vec<(f64, f64)> {
    dvl.get("outages_s")
        .and_then(Value::as_array)
        .map(|o| {
            o.iter()
                .filter_map(|pair| {
                    let a = pair.get(0)?.as_f64()?;
                    let b = pair.get(1)?.as_f64()?;
                    (a.is_finite() && b.is_finite()).then_some((a.min(b), a.max(b)))
                })
                .collect()
        })
        .unwrap_or_default()
}

fn dvl_timeline_svg(
    runs: &[HealthSpan],
    outages: &[(f64, f64)],
    layout: &HtmlLayout,
) -> std::result::Result<String, String> {
    let xr = padded_range(
        runs.iter()
            .flat_map(|r| [r.start_s, r.end_s])
            .chain(outages.iter().flat_map(|o| [o.0, o.1])),
    );
    let w = layout.plot_width_px;
    svg_plot((w, 150), |root| {
        let mut chart = ChartBuilder::on(root)
            .margin(12)
            .margin_right(28)
            .x_label_area_size(44)
            .y_label_area_size(78)
            .build_cartesian_2d(xr, 0.0..2.0)?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(0)
            .x_desc("time (s)")
            .label_style(AXIS_FONT)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .draw()?;
        chart.draw_series(runs.iter().map(|r| {
            Rectangle::new(
                [(r.start_s, 1.1), (r.end_s, 1.9)],
                health_colour(&r.status).filled(),
            )
        }))?;
        chart.draw_series(
            outages
                .iter()
                .map(|o| Rectangle::new([(o.0, 0.1), (o.1, 0.9)], OUTAGE.filled())),
        )?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escaping_covers_every_markup_character() {
        assert_eq!(
            escape_html(r#"<a href='x'>"&"</a>"#),
            "&lt;a href=&#39;x&#39;&gt;&quot;&amp;&quot;&lt;/a&gt;"
        );
    }

    #[test]
    fn colour_limit_covers_every_value_with_a_round_number() {
        let mut v: Vec<f64> = (0..1000).map(|i| (i as f64 * 0.37).sin() * 0.1).collect();
        v.push(-3.2); // a dent covering a tiny fraction of the map must not be clipped
        assert_eq!(colour_limit(&v), 4.0);
        assert_eq!(colour_limit(&[0.0, 0.12, -0.3, f64::NAN]), 0.3);
        assert_eq!(colour_limit(&[0.0]), 0.05);
    }

    #[test]
    fn block_averaging_respects_the_cell_budget_and_keeps_the_extent() {
        let nx = 1000;
        let ny = 72;
        let map = HeightMap {
            axial_mm: (0..nx).map(|i| i as f64).collect(),
            clock_deg: (0..ny).map(|j| 2.5 + 5.0 * j as f64).collect(),
            deviation_mm: vec![1.0; nx * ny],
        };
        let g = Grid::from_map(&map, 6000).unwrap();
        assert!(g.cols * g.rows <= 6000, "{} × {}", g.cols, g.rows);
        assert!(g.rows >= 20, "clock direction starved: {} rows", g.rows);
        assert_eq!(g.axial_edges[0], -0.5);
        assert_eq!(*g.axial_edges.last().unwrap(), 999.5);
        assert_eq!(g.clock_edges[0], 0.0);
        assert_eq!(*g.clock_edges.last().unwrap(), 360.0);
        assert!(g.values.iter().all(|&v| v == 1.0));
    }

    #[test]
    fn fields_other_stages_add_appear_without_this_module_knowing_them() {
        let report = serde_json::json!({
            "dimensions": [
                {"name": "X1", "description": "tier 1 width", "measured_mm": 60.12, "uncertainty_mm": 0.08}
            ],
            "pipe": {"segments": [
                {"kind": "section", "start_mm": 0.0, "end_mm": 250.0, "length_mm": 250.0,
                 "diameter_mm": 305.1, "state": "suspended", "gap_mm": 42.5,
                 "span_length_mm": 180.0, "wall_loss_pct": 0.4,
                 "out_of_roundness_mm": 0.6}
            ]},
            "mode": {"chosen": "rotation", "why": "servo moved 23.4 deg, platform still"}
        });
        let mut page = String::new();
        dimensions(&mut page, &report);
        for text in [
            "<th>measured_mm</th>",
            "X1",
            "tier 1 width",
            ">60.120<",
            ">0.0800<",
        ] {
            assert!(page.contains(text), "{text} in {page}");
        }
        let mut page = String::new();
        segments(&mut page, &report);
        for text in [
            ">suspended<",
            ">42.500<",
            ">180<",
            "<th>wall_loss_pct</th>",
            ">0.4000<",
            "<th>out of round (mm)</th>",
        ] {
            assert!(page.contains(text), "{text} in {page}");
        }
        assert!(!page.contains("did not assess the seabed"));
        let mut page = String::new();
        summary(&mut page, &report);
        assert!(page.contains("chosen: rotation; why: servo moved 23.4 deg, platform still"));
        let mut page = String::new();
        other_fields(
            &mut page,
            &serde_json::json!({"warnings": [], "features": [{"kind": "flange"}]}),
        );
        assert!(
            page.contains("features") && page.contains("kind: flange"),
            "{page}"
        );
    }

    #[test]
    fn decimation_keeps_the_ends() {
        let v: Vec<usize> = (0..10_001).collect();
        let d = decimate(&v, 2000);
        assert!(d.len() <= 2001);
        assert_eq!(d[0], 0);
        assert_eq!(*d.last().unwrap(), 10_000);
    }
}
