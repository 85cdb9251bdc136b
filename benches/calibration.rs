//! Calibration benchmark (`cargo bench --bench calibration`): board detection per view and the
//! intrinsics solve, on the real ximea photographs (when `../shared/data` is present) and on
//! the simulator's `checkerboard-water` views (1280×960). Detection is timed one view at a
//! time on one thread, against a plain pass over the same image bytes in the same process.
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;
use uwsld::calib::{
    calibrate_intrinsics, detect_board, BoardSpec, DetectConfig, DetectOutcome, IntrinsicsConfig,
    Pinhole, ViewObservations,
};

fn images(dir: &Path) -> Vec<(String, image::GrayImage)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    files.retain(|p| {
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        name.ends_with(".jpg") || name.ends_with(".png")
    });
    files.sort();
    files
        .iter()
        .filter_map(|p| {
            let img = image::open(p).ok()?.to_luma8();
            Some((p.file_name()?.to_string_lossy().into_owned(), img))
        })
        .collect()
}

fn bench(label: &str, views: &[(String, image::GrayImage)], spec: &BoardSpec) {
    if views.is_empty() {
        println!("| {label} | skipped: no images | | | |");
        return;
    }
    let (w, h) = views[0].1.dimensions();
    let reps = 3;
    let t = Instant::now();
    for _ in 0..reps {
        for (_, img) in views {
            black_box(img.as_raw().iter().map(|&v| v as u64).sum::<u64>());
        }
    }
    let plain = t.elapsed().as_secs_f64() / (reps * views.len()) as f64;
    let cfg = DetectConfig::default();
    let mut obs = Vec::new();
    let t = Instant::now();
    for _ in 0..reps {
        obs.clear();
        for (name, img) in views {
            if let DetectOutcome::Found(d) = detect_board(img, spec, &cfg) {
                obs.push(ViewObservations {
                    name: name.clone(),
                    object: d
                        .corners
                        .iter()
                        .map(|c| spec.object_point(c.col, c.row))
                        .collect(),
                    image: d.corners.iter().map(|c| c.px).collect(),
                });
            }
        }
    }
    let detect = t.elapsed().as_secs_f64() / (reps * views.len()) as f64;
    let t = Instant::now();
    let result = calibrate_intrinsics(&obs, w, h, &Pinhole, &IntrinsicsConfig::default());
    let solve = t.elapsed().as_secs_f64();
    let corners: usize = obs.iter().map(|o| o.image.len()).sum();
    println!(
        "| {label} ({w}x{h}, {} views, {} found) | {:.1} ms | {:.0}x | {:.1} ms for {corners} corners | {} |",
        views.len(),
        obs.len(),
        detect * 1e3,
        detect / plain,
        solve * 1e3,
        result.map(|r| format!("RMS {:.3} px", r.rms_px)).unwrap_or_else(|e| e.to_string()),
    );
}

fn main() {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()
        .ok();
    println!("| views | detection per view (1 thread) | vs plain pass over the bytes | intrinsics solve | result |");
    println!("|---|---|---|---|---|");
    let real = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/checkerboards/ximea_stereo_barry/left");
    let spec = BoardSpec {
        cols: 9,
        rows: 6,
        square_m: 0.025,
    };
    bench("ximea left (real)", &images(&real), &spec);
    let tmp = std::env::temp_dir().join(format!("uwsld-bench-calib-{}", std::process::id()));
    let opts = uwsld::sim::SimOptions::named("checkerboard-water", 3);
    if uwsld::sim::simulate(&opts, &tmp, &mut |_, _| {}).is_ok() {
        let views: Vec<_> = images(&tmp.join("calib"))
            .into_iter()
            .filter(|(n, _)| n.starts_with("view_"))
            .collect();
        let spec = BoardSpec {
            cols: 9,
            rows: 6,
            square_m: 0.01,
        };
        bench(
            "checkerboard-water (simulated; in-air model for timing)",
            &views,
            &spec,
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
