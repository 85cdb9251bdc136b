//! `report.html` built from a real reconstruction of the committed log (`testdata/tiny`, with its
//! committed true calibration, fused motion so the DVL timeline is there) and from synthetic
//! height maps whose defects sit at known places: every section present, nothing that could reach
//! the network, hostile text escaped, SVGs well-formed XML, defects outlined where they are.
#[path = "support/trajectory_csv.rs"]
mod trajectory_csv;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use uwsld::pipeline::{reconstruct, ReconstructConfig};
use uwsld::report::{
    render_html, write_html, DefectOutline, HeightMap, HtmlInput, HtmlLayout, ProfileSeries,
    Report, Supplied, TrajectorySample,
};

struct Run {
    report: Report,
    trajectory: Vec<TrajectorySample>,
}

/// One reconstruction shared by every test (0.4 s; the tests run in parallel threads).
fn tiny_run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/tiny");
        let out = tempfile::tempdir().unwrap();
        let cfg = ReconstructConfig {
            calib: Some(data.join("truth_calib.json")),
            out_dir: out.path().to_path_buf(),
            ..ReconstructConfig::default()
        };
        let outcome = reconstruct(&data.join("log.mcap"), &cfg, &mut |_| {}).unwrap();
        let trajectory = trajectory_csv::read_trajectory_csv(&outcome.trajectory_path);
        Run {
            report: outcome.report,
            trajectory,
        }
    })
}

const SECTIONS: &[&str] = &[
    "warnings",
    "summary",
    "defects",
    "dimensions",
    "segments",
    "height-map",
    "profile",
    "trajectory",
    "dvl-health",
    "image-aid",
    "quality",
    "timings",
];

/// The HTML of one `<section id="...">`.
fn section<'p>(page: &'p str, id: &str) -> &'p str {
    let start = page
        .find(&format!("<section id=\"{id}\""))
        .unwrap_or_else(|| panic!("no section {id}"));
    let end = page[start..].find("</section>").expect("section closed") + start;
    &page[start..end]
}

fn svgs(html: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = html;
    while let Some(s) = rest.find("<svg") {
        let e = rest[s..].find("</svg>").expect("svg closed") + s + "</svg>".len();
        out.push(&rest[s..e]);
        rest = &rest[e..];
    }
    out
}

/// Nothing on the page may make a browser fetch: no URL anywhere, and no tag or style that loads a
/// resource. Escaped text may well read "src=" (a hostile topic name), so tags are checked apart
/// from text.
fn assert_offline(page: &str) {
    let lower = page.to_ascii_lowercase();
    for needle in ["http://", "https://", "ftp://", "file:", "data:"] {
        assert!(!lower.contains(needle), "page contains {needle:?}");
    }
    let mut markup = String::new();
    let mut rest = lower.as_str();
    while let Some(s) = rest.find('<') {
        let e = rest[s..].find('>').expect("tag closed") + s + 1;
        markup.push_str(&rest[s..e]);
        rest = &rest[e..];
    }
    let style_start = lower.find("<style>").expect("style") + 7;
    let style_end = lower.find("</style>").expect("style closed");
    markup.push_str(&lower[style_start..style_end]);
    for needle in [
        "<link",
        "src=",
        "<script",
        "<iframe",
        "<object",
        "<embed",
        "<img",
        "<image",
        "<use",
        "<video",
        "<audio",
        "<base",
        "url(",
        "@import",
        "@font-face",
        " on",
    ] {
        assert!(!markup.contains(needle), "markup contains {needle:?}");
    }
    // Only in-page anchors.
    for (i, _) in markup.match_indices("href=") {
        assert!(markup[i..].starts_with("href=\"#"), "link {}", &markup[i..]);
    }
}

#[test]
fn page_of_a_real_run_has_every_section_and_reaches_nothing() {
    let run = tiny_run();
    let page = render_html(&HtmlInput::new(&run.report, &run.trajectory));
    assert!(page.starts_with("<!DOCTYPE html>"));
    for id in SECTIONS {
        section(&page, id);
    }
    assert_offline(&page);
    let summary = section(&page, "summary");
    assert!(summary.contains(&run.report.input.sha256));
    assert!(summary.contains(&format!(
        "{} used of {}",
        run.report.input.frames_used, run.report.input.frames_total
    )));
    assert!(summary.contains(&run.report.motion.source));
    let defects = section(&page, "defects");
    assert!(defects.contains("no defects reported"));
    for column in [
        "id",
        "kind",
        "axial position (mm)",
        "clock (deg)",
        "length (mm)",
        "width (mm)",
        "depth / height (mm)",
        "% OD",
        "uncertainty (mm)",
    ] {
        assert!(defects.contains(&format!("<th>{column}</th>")), "{column}");
    }
    // One table row per segment of the fitted pipe.
    let pipe = run.report.pipe.as_ref().expect("tiny has a pipe");
    let segments = section(&page, "segments");
    assert_eq!(
        segments.matches("<tr>").count(),
        pipe.segments.len() + 1,
        "header + one row per segment"
    );
    // The run fused the DVL: its timeline is drawn, one rectangle per status run at least.
    let dvl = run
        .report
        .motion
        .navigation
        .as_ref()
        .and_then(|n| n.dvl.as_ref())
        .expect("tiny fuses the DVL");
    let timeline = svgs(section(&page, "dvl-health"));
    assert_eq!(timeline.len(), 1);
    assert!(timeline[0].matches("<rect").count() > dvl.timeline.len());
    // Trajectory: plan view and height, each one line through every sample (144 < the
    // decimation limit, so none may be missing).
    let plots = svgs(section(&page, "trajectory"));
    assert_eq!(plots.len(), 2);
    for plot in plots {
        let lines = data_lines(plot, &["#154E8C"]);
        assert_eq!(lines.len(), 1);
        let points = attr(lines[0], "points").unwrap();
        assert_eq!(points.split_whitespace().count(), run.trajectory.len());
    }
    for w in &run.report.warnings {
        assert!(section(&page, "warnings").contains(&escape(w)), "{w}");
    }
    let parts_missing = ["height-map", "profile"];
    for id in parts_missing {
        assert!(
            section(&page, id).contains("Not available (the assess stage did not produce"),
            "{id}"
        );
    }
    eprintln!("real page: {} bytes", page.len());
    assert!(page.len() < 200_000, "page {} bytes", page.len());
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

#[test]
fn hostile_text_from_the_log_and_the_command_line_is_escaped() {
    let run = tiny_run();
    let hostile = r#"/cam"><script>alert(1)</script><img src=x onerror=alert(2)>'&"#;
    let mut report = run.report.clone();
    report.input.camera_topic = hostile.into();
    report.input.path = format!("/logs/{hostile}.mcap");
    report.warnings.push(format!("topic {hostile} is odd"));
    if let Some(imu) = report
        .motion
        .navigation
        .as_mut()
        .and_then(|n| n.imu.as_mut())
    {
        imu.topic = hostile.into();
    }
    report.defects.push(serde_json::json!({
        "id": hostile, "kind": hostile, "axial_mm": 10.0, hostile: 1
    }));
    let outline = [DefectOutline {
        id: hostile.into(),
        kind: "depression".into(),
        axial_mm: [1.0, 2.0],
        clock_deg: [10.0, 20.0],
    }];
    let map = flat_map(50, 36);
    let profile = ProfileSeries {
        axial_mm: vec![0.0, 10.0],
        pipe_top_mm: vec![1.0, 1.0],
        pipe_bottom_mm: vec![0.0, 0.0],
        seabed_mm: vec![-1.0, -1.0],
        states: vec![(0.0, 10.0, hostile.into())],
    };
    let input = HtmlInput {
        height_map: Supplied::Data(&map),
        defect_outlines: &outline,
        profile: Supplied::Data(&profile),
        ..HtmlInput::new(&report, &run.trajectory)
    };
    let page = render_html(&input);
    assert!(!page.contains(hostile));
    assert!(!page.to_ascii_lowercase().contains("<script"));
    assert!(!page.to_ascii_lowercase().contains("<img"));
    assert_offline(&page);
    // The text is shown, not dropped: escaped in the HTML and inside the SVGs alike.
    let html_escaped = escape(hostile);
    assert!(section(&page, "summary").contains(&html_escaped));
    assert!(section(&page, "warnings").contains(&html_escaped));
    assert!(section(&page, "defects").contains(&html_escaped));
    assert!(section(&page, "dvl-health").contains(&html_escaped));
    let svg_escaped = hostile
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;");
    assert!(section(&page, "height-map").contains(&svg_escaped));
    assert!(section(&page, "profile").contains(&svg_escaped));
    for svg in svgs(&page) {
        check_xml(svg).unwrap_or_else(|e| panic!("{e}"));
    }
}

fn flat_map(nx: usize, ny: usize) -> HeightMap {
    HeightMap {
        axial_mm: (0..nx).map(|i| i as f64 + 0.5).collect(),
        clock_deg: (0..ny)
            .map(|j| (j as f64 + 0.5) * 360.0 / ny as f64)
            .collect(),
        deviation_mm: vec![0.0; nx * ny],
    }
}

/// A 600 mm × 360° map at 1 mm × 2° (108 000 cells, more than the page keeps) on a flat pipe with
/// a 3 mm dent over [200, 230] mm × [80, 110]° and a 2 mm growth over [400, 420] mm × [300, 330]°,
/// and an outline for each plus one through 360°/0°.
fn defect_map() -> (HeightMap, Vec<DefectOutline>) {
    let mut map = HeightMap {
        axial_mm: (0..600).map(|i| i as f64 + 0.5).collect(),
        clock_deg: (0..180).map(|j| 2.0 * j as f64 + 1.0).collect(),
        deviation_mm: Vec::new(),
    };
    for &c in &map.clock_deg {
        for &a in &map.axial_mm {
            let inside = |a0: f64, a1: f64, c0: f64, c1: f64| a > a0 && a < a1 && c > c0 && c < c1;
            map.deviation_mm.push(if inside(200.0, 230.0, 80.0, 110.0) {
                -3.0
            } else if inside(400.0, 420.0, 300.0, 330.0) {
                2.0
            } else {
                0.0
            });
        }
    }
    let outline = |id: &str, kind: &str, a: [f64; 2], c: [f64; 2]| DefectOutline {
        id: id.into(),
        kind: kind.into(),
        axial_mm: a,
        clock_deg: c,
    };
    let outlines = vec![
        outline("D1", "depression", [200.0, 230.0], [80.0, 110.0]),
        outline("A1", "attachment", [400.0, 420.0], [300.0, 330.0]),
        outline("W1", "depression", [500.0, 510.0], [350.0, 20.0]),
    ];
    (map, outlines)
}

#[derive(Debug, Clone, Copy)]
struct PxRect {
    x: f64,
    y: f64,
    w: f64,
    h: f64,
}

fn attr(tag: &str, name: &str) -> Option<String> {
    let key = format!(" {name}=\"");
    let s = tag.find(&key)? + key.len();
    let e = tag[s..].find('"')? + s;
    Some(tag[s..e].to_string())
}

/// Every `<rect>` of an SVG with its fill and stroke.
fn rects(svg: &str) -> Vec<(PxRect, String, String)> {
    svg.match_indices("<rect")
        .map(|(i, _)| {
            let tag = &svg[i..i + svg[i..].find('>').unwrap()];
            let num = |n: &str| attr(tag, n).unwrap().parse::<f64>().unwrap();
            (
                PxRect {
                    x: num("x"),
                    y: num("y"),
                    w: num("width"),
                    h: num("height"),
                },
                attr(tag, "fill").unwrap_or_default(),
                attr(tag, "stroke").unwrap_or_default(),
            )
        })
        .collect()
}

/// The `<polyline>` tags drawn in one of `strokes` (the page's data colours, not the axes').
fn data_lines<'s>(svg: &'s str, strokes: &[&str]) -> Vec<&'s str> {
    svg.match_indices("<polyline")
        .map(|(i, _)| &svg[i..i + svg[i..].find('>').unwrap()])
        .filter(|tag| {
            let stroke = attr(tag, "stroke").unwrap_or_default().to_uppercase();
            strokes.contains(&stroke.as_str())
        })
        .collect()
}

fn svg_size(svg: &str) -> (f64, f64) {
    let tag = &svg[..svg.find('>').unwrap()];
    (
        attr(tag, "width").unwrap().parse().unwrap(),
        attr(tag, "height").unwrap().parse().unwrap(),
    )
}

fn union(rs: &[PxRect]) -> PxRect {
    let x0 = rs.iter().map(|r| r.x).fold(f64::INFINITY, f64::min);
    let y0 = rs.iter().map(|r| r.y).fold(f64::INFINITY, f64::min);
    let x1 = rs
        .iter()
        .map(|r| r.x + r.w)
        .fold(f64::NEG_INFINITY, f64::max);
    let y1 = rs
        .iter()
        .map(|r| r.y + r.h)
        .fold(f64::NEG_INFINITY, f64::max);
    PxRect {
        x: x0,
        y: y0,
        w: x1 - x0,
        h: y1 - y0,
    }
}

#[test]
fn height_map_shows_each_defect_outlined_where_it_is() {
    let run = tiny_run();
    let (map, outlines) = defect_map();
    let input = HtmlInput {
        height_map: Supplied::Data(&map),
        defect_outlines: &outlines,
        ..HtmlInput::new(&run.report, &run.trajectory)
    };
    let page = render_html(&input);
    assert_offline(&page);
    let sec = section(&page, "height-map");
    let figures = svgs(sec);
    assert_eq!(figures.len(), 2, "map and colour scale");
    let (map_svg, legend_svg) = (figures[0], figures[1]);
    for svg in &figures {
        check_xml(svg).unwrap_or_else(|e| panic!("{e}"));
    }
    let (w, h) = svg_size(map_svg);
    let all = rects(map_svg);
    // The first rectangle is the canvas background; outlines are stroked, cells filled.
    let cells: Vec<(PxRect, String)> = all
        .iter()
        .filter(|(r, fill, _)| {
            fill != "none" && !(r.x == 0.0 && r.y == 0.0 && r.w == w && r.h == h)
        })
        .map(|(r, fill, _)| (*r, fill.to_uppercase()))
        .collect();
    let boxes: Vec<PxRect> = all
        .iter()
        .filter(|(_, fill, stroke)| fill == "none" && stroke == "#000000")
        .map(|(r, _, _)| *r)
        .collect();
    let layout = HtmlLayout::default();
    assert!(
        cells.len() <= layout.max_height_map_cells,
        "{} cells",
        cells.len()
    );
    // The cells tile the map's extent: 0..600 mm × 0..360°; that gives the pixel scale.
    let area = union(&cells.iter().map(|c| c.0).collect::<Vec<_>>());
    let px_x = |mm: f64| area.x + mm / 600.0 * area.w;
    // Clock increases upwards, pixel y downwards.
    let px_y = |deg: f64| area.y + area.h - deg / 360.0 * area.h;
    assert_eq!(boxes.len(), 4, "D1, A1 and W1 in two pieces: {boxes:?}");
    let expect = |a0: f64, a1: f64, c0: f64, c1: f64| PxRect {
        x: px_x(a0),
        y: px_y(c1),
        w: px_x(a1) - px_x(a0),
        h: px_y(c0) - px_y(c1),
    };
    let wanted = [
        expect(200.0, 230.0, 80.0, 110.0),
        expect(400.0, 420.0, 300.0, 330.0),
        expect(500.0, 510.0, 350.0, 360.0),
        expect(500.0, 510.0, 0.0, 20.0),
    ];
    let mut worst_px = 0.0f64;
    for (want, got) in wanted.iter().zip(&boxes) {
        // Plotters snaps to whole pixels.
        for (a, b) in [
            (want.x, got.x),
            (want.y, got.y),
            (want.w, got.w),
            (want.h, got.h),
        ] {
            worst_px = worst_px.max((a - b).abs());
            assert!((a - b).abs() <= 1.5, "outline {got:?}, expected {want:?}");
        }
    }
    // The map's deepest colour is the dent's and lies inside its outline, covering most of it
    // (cells at its rim average dent and sound pipe).
    let deepest = "#2166AC";
    let dent: Vec<PxRect> = cells
        .iter()
        .filter(|c| c.1 == deepest)
        .map(|c| c.0)
        .collect();
    assert!(!dent.is_empty(), "no cell has the deepest colour");
    let d = union(&dent);
    let o = boxes[0];
    assert!(
        d.x >= o.x - 1.0
            && d.y >= o.y - 1.0
            && d.x + d.w <= o.x + o.w + 1.0
            && d.y + d.h <= o.y + o.h + 1.0,
        "dent cells {d:?} outside outline {o:?}"
    );
    assert!(
        d.w * d.h >= 0.6 * o.w * o.h,
        "dent cells {d:?} cover little of {o:?}"
    );
    // The growth is red; nothing outside the two defects is coloured.
    let reds = cells.iter().filter(|c| {
        let rgb = u32::from_str_radix(&c.1[1..], 16).unwrap();
        (rgb >> 16) > (rgb & 0xff) + 20
    });
    let g = union(&reds.map(|c| c.0).collect::<Vec<_>>());
    let o = boxes[1];
    assert!(
        g.x >= o.x - 1.0 && g.x + g.w <= o.x + o.w + 1.0,
        "growth cells {g:?} outside outline {o:?}"
    );
    // Labels and the colour scale in mm: the dent's 3 mm is inside the scale.
    for label in ["D1 depression", "A1 attachment", "W1 depression"] {
        assert!(map_svg.contains(label), "{label}");
    }
    assert!(legend_svg.contains("deviation (mm)"));
    assert!(
        legend_svg.contains(">\n-3\n<") || legend_svg.contains(">\n-4\n<"),
        "scale reaches the dent"
    );
    eprintln!(
        "height map: {} rectangles drawn for {} cells, outlines within {worst_px:.2} px, page {} bytes",
        cells.len(),
        map.deviation_mm.len(),
        page.len()
    );
    assert!(page.len() < 400_000, "page {} bytes", page.len());
}

#[test]
fn pipe_profile_shows_seabed_and_states() {
    let run = tiny_run();
    let xs: Vec<f64> = (0..=5000).map(|i| i as f64 * 0.2).collect();
    let profile = ProfileSeries {
        pipe_top_mm: xs.iter().map(|_| 250.0).collect(),
        pipe_bottom_mm: xs.iter().map(|_| 0.0).collect(),
        seabed_mm: xs
            .iter()
            .map(|&a| {
                if a < 300.0 {
                    40.0
                } else if a < 700.0 {
                    -60.0
                } else {
                    f64::NAN
                }
            })
            .collect(),
        axial_mm: xs,
        states: vec![
            (0.0, 300.0, "buried".into()),
            (300.0, 700.0, "suspended".into()),
            (700.0, 1000.0, "exposed".into()),
        ],
    };
    let input = HtmlInput {
        profile: Supplied::Data(&profile),
        ..HtmlInput::new(&run.report, &run.trajectory)
    };
    let page = render_html(&input);
    let sec = section(&page, "profile");
    let figure = svgs(sec);
    assert_eq!(figure.len(), 1);
    check_xml(figure[0]).unwrap_or_else(|e| panic!("{e}"));
    for state in ["buried", "suspended", "exposed"] {
        assert!(figure[0].contains(state), "{state} labelled");
        assert!(
            sec.contains(&format!("</span>{state}")),
            "{state} in the legend"
        );
    }
    // Top, bottom, and the seabed broken where it is unknown: 3 lines of data, each decimated.
    let lines = data_lines(figure[0], &["#154E8C", "#8C643C"]);
    assert_eq!(lines.len(), 3, "top, bottom, seabed: {lines:?}");
    let points: usize = lines
        .iter()
        .map(|tag| attr(tag, "points").unwrap().split_whitespace().count())
        .sum();
    assert!(
        points <= 3 * (HtmlLayout::default().max_line_points + 1),
        "{points} points"
    );
}

#[test]
fn missing_or_malformed_parts_say_why() {
    let run = tiny_run();
    let mut bad = flat_map(10, 10);
    bad.deviation_mm.pop();
    let outline = [DefectOutline {
        id: "D9".into(),
        kind: "depression".into(),
        axial_mm: [1.0, 2.0],
        clock_deg: [1.0, 2.0],
    }];
    let page = render_html(&HtmlInput {
        height_map: Supplied::Data(&bad),
        profile: Supplied::missing("no seabed in view"),
        defect_outlines: &outline,
        ..HtmlInput::new(&run.report, &[])
    });
    assert!(section(&page, "height-map")
        .contains("Not available (the height map has 99 values for 10 axial × 10 clock cells)"));
    assert!(section(&page, "profile").contains("Not available (no seabed in view)"));
    assert!(section(&page, "trajectory").contains("Not available (the run produced no finite"));
    let mut no_pipe = run.report.clone();
    no_pipe.pipe = None;
    no_pipe.motion.navigation = None;
    no_pipe.motion.sway = None;
    let page = render_html(&HtmlInput::new(&no_pipe, &run.trajectory));
    assert!(section(&page, "segments").contains("Not available (no pipe was fitted"));
    assert!(section(&page, "dvl-health").contains("Not available (motion source"));
    assert!(section(&page, "image-aid").contains("Not available"));
    // A known speed with the images' sway: the section says what they measured.
    no_pipe.motion.sway = Some(uwsld::report::SwaySummary {
        frames_placed: 377,
        rms_mm: 0.1234,
    });
    let page = render_html(&HtmlInput::new(&no_pipe, &run.trajectory));
    let aid = section(&page, "image-aid");
    assert!(
        aid.contains("sway") && aid.contains("377") && aid.contains("0.1234"),
        "{aid}"
    );
}

#[test]
fn write_html_replaces_the_file_whole() {
    let run = tiny_run();
    let dir = tempfile::tempdir().unwrap();
    let path: PathBuf = dir.path().join("sub/report.html");
    let input = HtmlInput::new(&run.report, &run.trajectory);
    write_html(&path, &input).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), render_html(&input));
    let leftovers: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
    // A path that cannot be written (its folder is a file) is an error naming it, not a panic.
    let blocked = dir.path().join("sub/report.html/inside.html");
    let err = write_html(&blocked, &input).unwrap_err().to_string();
    assert!(err.contains("sub/report.html"), "{err}");
}

/// A strict well-formedness check (elements nest and close, attributes quoted and unique, `&`
/// only in entity references, no stray `<`): what an XML parser needs to accept the SVG.
fn check_xml(doc: &str) -> Result<(), String> {
    let b = doc.as_bytes();
    let mut i = 0;
    let mut stack: Vec<String> = Vec::new();
    let mut seen_root = false;
    let name_char = |c: u8| c.is_ascii_alphanumeric() || b"_:-.".contains(&c);
    let check_text = |t: &str, at: usize| -> Result<(), String> {
        if t.contains('<') {
            return Err(format!("stray < at {at}"));
        }
        let mut rest = t;
        while let Some(p) = rest.find('&') {
            let after = &rest[p + 1..];
            let end = after.find(';').ok_or(format!("bare & at {at}"))?;
            let ent = &after[..end];
            let ok = matches!(ent, "amp" | "lt" | "gt" | "quot" | "apos")
                || (ent.starts_with("#x") && u32::from_str_radix(&ent[2..], 16).is_ok())
                || (ent.starts_with('#') && ent[1..].parse::<u32>().is_ok());
            if !ok {
                return Err(format!("bad entity &{ent}; at {at}"));
            }
            rest = &after[end + 1..];
        }
        Ok(())
    };
    while i < b.len() {
        let next = doc[i..].find('<').map_or(b.len(), |p| p + i);
        let text = &doc[i..next];
        if stack.is_empty() && !text.trim().is_empty() {
            return Err(format!("text outside the root at {i}"));
        }
        check_text(text, i)?;
        i = next;
        if i >= b.len() {
            break;
        }
        if doc[i..].starts_with("<!--") {
            i = doc[i..].find("-->").ok_or("open comment")? + i + 3;
            continue;
        }
        if doc[i..].starts_with("</") {
            let s = i + 2;
            let mut e = s;
            while e < b.len() && name_char(b[e]) {
                e += 1;
            }
            let name = &doc[s..e];
            while e < b.len() && b[e].is_ascii_whitespace() {
                e += 1;
            }
            if b.get(e) != Some(&b'>') {
                return Err(format!("bad end tag at {i}"));
            }
            match stack.pop() {
                Some(open) if open == name => {}
                other => return Err(format!("</{name}> closes {other:?} at {i}")),
            }
            i = e + 1;
            continue;
        }
        let s = i + 1;
        let mut e = s;
        while e < b.len() && name_char(b[e]) {
            e += 1;
        }
        if e == s {
            return Err(format!("bad tag at {i}"));
        }
        let name = doc[s..e].to_string();
        if stack.is_empty() {
            if seen_root {
                return Err(format!("second root <{name}> at {i}"));
            }
            seen_root = true;
        }
        let mut attrs: Vec<String> = Vec::new();
        loop {
            let ws = e;
            while e < b.len() && b[e].is_ascii_whitespace() {
                e += 1;
            }
            match b.get(e) {
                Some(b'>') => {
                    stack.push(name);
                    e += 1;
                    break;
                }
                Some(b'/') if b.get(e + 1) == Some(&b'>') => {
                    e += 2;
                    break;
                }
                Some(_) => {
                    if ws == e {
                        return Err(format!("attributes run together in <{name}> at {e}"));
                    }
                    let a0 = e;
                    while e < b.len() && name_char(b[e]) {
                        e += 1;
                    }
                    let attr = doc[a0..e].to_string();
                    if attr.is_empty() || b.get(e) != Some(&b'=') {
                        return Err(format!("bad attribute in <{name}> at {a0}"));
                    }
                    let q = *b.get(e + 1).ok_or("eof")?;
                    if q != b'"' && q != b'\'' {
                        return Err(format!("unquoted attribute {attr} at {a0}"));
                    }
                    let v0 = e + 2;
                    let v1 = doc[v0..].find(q as char).ok_or("open attribute")? + v0;
                    check_text(&doc[v0..v1], v0)?;
                    if attrs.contains(&attr) {
                        return Err(format!("duplicate attribute {attr} in <{name}>"));
                    }
                    attrs.push(attr);
                    e = v1 + 1;
                }
                None => return Err("eof in tag".into()),
            }
        }
        i = e;
    }
    if !stack.is_empty() {
        return Err(format!("unclosed {stack:?}"));
    }
    if !seen_root {
        return Err("no element".into());
    }
    Ok(())
}

#[test]
fn the_xml_check_rejects_what_a_parser_would() {
    assert!(check_xml("<svg><g a=\"1\" b='2'/><text>x &amp; y</text></svg>").is_ok());
    for bad in [
        "<svg><g></svg>",
        "<svg a=1></svg>",
        "<svg a=\"1\" a=\"2\"></svg>",
        "<svg>x & y</svg>",
        "<svg>a < b</svg>",
        "<svg></svg><svg></svg>",
        "<svg a=\"<\"></svg>",
        "<svg",
    ] {
        assert!(check_xml(bad).is_err(), "accepted {bad}");
    }
}
