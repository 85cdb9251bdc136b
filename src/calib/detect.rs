//! Checkerboard detection: find the inner-corner grid of a board of known size, label it in a
//! view-independent way and refine every corner to sub-pixel accuracy.
//!
//! Board FINDING (ChESS X-junctions, grid growth and integer labelling) is done by the
//! `calib-targets-chessboard` crate, whose labels are verified by geometric invariants. Its corner
//! positions are only ~0.15 px accurate, so every corner is re-estimated here by gradient
//! orthogonality ([`super::subpix`]) with a window scaled to the local square size.
//!
//! Labels are reported only when provable: the labelled grid must span the full `cols × rows`
//! extent of the board (interior holes are allowed). A grid that is one row short could sit at
//! either end of the board, so it is rejected rather than reported with shifted labels.
use super::subpix::{refine_corner, RefineParams, RefineScratch};
use calib_targets_chessboard::{
    detect_corners, ChessCorner, ChessboardAdvancedTuning, ChessboardDetector, ChessboardParams,
    GrayImageView,
};
use chess_corners::{DetectorConfig, UpscaleConfig};
use image::GrayImage;
use serde::{Deserialize, Serialize};

/// A checkerboard target: its INNER-corner counts (as OpenCV counts them) and square size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoardSpec {
    pub cols: usize,
    pub rows: usize,
    pub square_m: f64,
}

impl BoardSpec {
    /// Board-frame position of inner corner (`col`, `row`): the board plane is z = 0.
    pub fn object_point(&self, col: usize, row: usize) -> [f64; 3] {
        [col as f64 * self.square_m, row as f64 * self.square_m, 0.0]
    }
}

/// Every tunable of [`detect_board`]; defaults in the `Default` impl.
#[derive(Debug, Clone)]
pub struct DetectConfig {
    /// ChESS response floor for corner candidates (absolute response units).
    pub chess_threshold: f32,
    /// Corners weaker than this are not used to build the grid (ChESS response units).
    pub min_corner_strength: f32,
    /// Image upscaling factors tried in order (1 = none; 2–4 allowed) until a board of the right
    /// size is found: small boards in low-resolution images need the ChESS ring to fit a square.
    pub upscale_factors: Vec<u32>,
    /// Also retry the grid builder with tighter and looser angular tolerances when the default
    /// one finds no board of the right size (strong perspective or distortion).
    pub tolerance_sweep: bool,
    /// Minimum fraction of the `cols × rows` corners that must be labelled (and, after
    /// refinement, survive) for a view to count as found.
    pub min_corner_fraction: f64,
    /// Refinement half-window as a fraction of the local square size in pixels (the shortest
    /// distance to a neighbouring corner).
    pub refine_window_fraction: f64,
    /// Smallest refinement half-window (pixels).
    pub refine_min_half_window: f64,
    /// Largest refinement half-window (pixels): beyond this more pixels only add lens-curvature
    /// and cost, not accuracy.
    pub refine_max_half_window: f64,
    /// Iteration budget of one corner refinement.
    pub refine_max_iterations: usize,
    /// A refinement has converged when an update moves the corner by less than this (pixels).
    pub refine_epsilon_px: f64,
    /// A refined corner further than this fraction of the local square size from the finder's
    /// estimate is rejected (it locked onto something else).
    pub refine_max_shift_fraction: f64,
    /// Smallest accepted ratio of the structure tensor's eigenvalues (corner vs edge).
    pub refine_min_eigen_ratio: f64,
    /// Gaussian smoothing (sigma, pixels) before the refinement's gradients.
    pub refine_gradient_sigma: f64,
    /// A labelled grid is accepted only if a homography from its grid coordinates to its
    /// corners leaves no corner farther off than this fraction of the median square side; a
    /// corner labelled one square off is a whole square off. Lens distortion bends a real grid
    /// by well under this (≤ 0.1 square on the real sets). Default 0.3.
    pub max_grid_residual_fraction: f64,
}

impl Default for DetectConfig {
    fn default() -> Self {
        Self {
            // calib-targets' own tuned floor: low enough for ~40 DN contrast boards.
            chess_threshold: 15.0,
            // Below calib-targets' 33 so low-contrast boards keep their weak corners; the grid
            // invariants, not the strength, guard against false corners.
            min_corner_strength: 10.0,
            upscale_factors: vec![1, 2],
            tolerance_sweep: true,
            min_corner_fraction: 0.5,
            // Of the SHORTEST local side: measured on rendered boards (tilts 0-50 deg, squares
            // 8-40 px, noise 2 DN), 0.4-0.5 is best; 0.6 starts to reach the next junctions on
            // strongly foreshortened boards.
            refine_window_fraction: 0.4,
            refine_min_half_window: 2.0,
            refine_max_half_window: 12.0,
            refine_max_iterations: 50,
            refine_epsilon_px: 1e-3,
            refine_max_shift_fraction: 0.25,
            refine_min_eigen_ratio: 0.05,
            // About one pixel makes 3-tap gradients of sharp edges independent of their
            // sub-pixel phase and halves the noise; measured best among 0.5-1.5 px on rendered
            // boards, and small against the smallest useful square (~8 px).
            refine_gradient_sigma: 1.0,
            max_grid_residual_fraction: 0.3,
        }
    }
}

/// One labelled inner corner: `px` is its image position (pixel centres at integers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardCorner {
    pub col: usize,
    pub row: usize,
    pub px: [f64; 2],
}

/// A found board: refined corners sorted by (row, col); `complete` when all `cols × rows` are
/// present; `cell_px` the median distance between neighbouring corners.
#[derive(Debug, Clone)]
pub struct BoardDetection {
    pub corners: Vec<BoardCorner>,
    pub complete: bool,
    pub cell_px: f64,
}

#[derive(Debug, Clone)]
pub enum DetectOutcome {
    Found(BoardDetection),
    /// `seen_grid`: the (cols, rows) extent of the largest labelled grid seen when it does not
    /// fit the requested board, ordered like the spec (larger first when `cols >= rows`).
    NotFound {
        seen_grid: Option<(usize, usize)>,
    },
}

/// The finder's labelled grid, rebased so labels start at (0, 0).
struct RawGrid {
    width: usize,
    height: usize,
    /// Row-major `width × height`, `None` where the finder labelled no corner.
    cells: Vec<Option<[f64; 2]>>,
    count: usize,
}

impl RawGrid {
    fn from_detection(corners: &[calib_targets_chessboard::ChessboardCorner]) -> Option<Self> {
        let min_u = corners.iter().map(|c| c.grid.u).min()?;
        let min_v = corners.iter().map(|c| c.grid.v).min()?;
        let max_u = corners.iter().map(|c| c.grid.u).max()?;
        let max_v = corners.iter().map(|c| c.grid.v).max()?;
        let width = usize::try_from(max_u - min_u).ok()? + 1;
        let height = usize::try_from(max_v - min_v).ok()? + 1;
        // A runaway labelling cannot be a board we can use; avoid a huge allocation.
        if width.saturating_mul(height) > 100_000 {
            return None;
        }
        let mut cells = vec![None; width * height];
        let mut count = 0;
        for c in corners {
            let u = (c.grid.u - min_u) as usize;
            let v = (c.grid.v - min_v) as usize;
            let p = [f64::from(c.position.x), f64::from(c.position.y)];
            if !(p[0].is_finite() && p[1].is_finite()) {
                continue;
            }
            if cells[v * width + u].replace(p).is_none() {
                count += 1;
            }
        }
        Some(Self {
            width,
            height,
            cells,
            count,
        })
    }

    fn at(&self, u: usize, v: usize) -> Option<[f64; 2]> {
        self.cells[v * self.width + u]
    }
}

/// A map from the finder's (u, v) to board (col, row): optional swap, then optional flips.
#[derive(Debug, Clone, Copy)]
struct Labelling {
    swap: bool,
    flip_col: bool,
    flip_row: bool,
}

impl Labelling {
    fn apply(&self, u: usize, v: usize, cols: usize, rows: usize) -> (usize, usize) {
        let (a, b) = if self.swap { (v, u) } else { (u, v) };
        let col = if self.flip_col { cols - 1 - a } else { a };
        let row = if self.flip_row { rows - 1 - b } else { b };
        (col, row)
    }
}

/// Least-squares affine fit `px ≈ origin + col·col_dir + row·row_dir` over labelled corners.
fn affine_fit(points: &[(f64, f64, [f64; 2])]) -> Option<([f64; 2], [f64; 2], [f64; 2])> {
    let n = points.len() as f64;
    if points.len() < 3 {
        return None;
    }
    let (mut sc, mut sr, mut scc, mut scr, mut srr) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut s = [[0.0; 3]; 2];
    for &(c, r, p) in points {
        sc += c;
        sr += r;
        scc += c * c;
        scr += c * r;
        srr += r * r;
        for k in 0..2 {
            s[k][0] += p[k];
            s[k][1] += c * p[k];
            s[k][2] += r * p[k];
        }
    }
    let m = nalgebra::Matrix3::new(n, sc, sr, sc, scc, scr, sr, scr, srr);
    let inv = m.try_inverse()?;
    let mut origin = [0.0; 2];
    let mut col_dir = [0.0; 2];
    let mut row_dir = [0.0; 2];
    for k in 0..2 {
        let sol = inv * nalgebra::Vector3::new(s[k][0], s[k][1], s[k][2]);
        origin[k] = sol[0];
        col_dir[k] = sol[1];
        row_dir[k] = sol[2];
    }
    Some((origin, col_dir, row_dir))
}

/// Choose the labelling of `grid` as a `cols × rows` board: right-handed in the image, then
/// corner (0, 0) nearest the image's top-left. `None` when the grid does not span the board.
fn choose_labelling(grid: &RawGrid, cols: usize, rows: usize) -> Option<Labelling> {
    let mut best: Option<(f64, Labelling)> = None;
    let mut points = Vec::with_capacity(grid.count);
    for swap in [false, true] {
        let (span_a, span_b) = if swap {
            (grid.height, grid.width)
        } else {
            (grid.width, grid.height)
        };
        if span_a != cols || span_b != rows {
            continue;
        }
        for flip_col in [false, true] {
            for flip_row in [false, true] {
                let lab = Labelling {
                    swap,
                    flip_col,
                    flip_row,
                };
                points.clear();
                for v in 0..grid.height {
                    for u in 0..grid.width {
                        if let Some(p) = grid.at(u, v) {
                            let (c, r) = lab.apply(u, v, cols, rows);
                            points.push((c as f64, r as f64, p));
                        }
                    }
                }
                let Some((origin, col_dir, row_dir)) = affine_fit(&points) else {
                    continue;
                };
                // Image y points down, so x-right/y-down has a positive cross product.
                if col_dir[0] * row_dir[1] - col_dir[1] * row_dir[0] <= 0.0 {
                    continue;
                }
                let first = points
                    .iter()
                    .find(|&&(c, r, _)| c == 0.0 && r == 0.0)
                    .map_or(origin, |&(_, _, p)| p);
                let dist = first[0].hypot(first[1]);
                if best.is_none_or(|(d, _)| dist < d) {
                    best = Some((dist, lab));
                }
            }
        }
    }
    best.map(|(_, lab)| lab)
}

/// Shortest distance from (u, v) to its labelled 4-neighbours, if any: under foreshortening the
/// short side is what bounds a window that must not reach the next junction.
fn local_cell(grid: &RawGrid, u: usize, v: usize, p: [f64; 2]) -> Option<f64> {
    let mut shortest = f64::INFINITY;
    let neighbours = [
        (u.wrapping_sub(1), v),
        (u + 1, v),
        (u, v.wrapping_sub(1)),
        (u, v + 1),
    ];
    for (nu, nv) in neighbours {
        if nu < grid.width && nv < grid.height {
            if let Some(q) = grid.at(nu, nv) {
                shortest = shortest.min((q[0] - p[0]).hypot(q[1] - p[1]));
            }
        }
    }
    shortest.is_finite().then_some(shortest)
}

fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    Some(values[values.len() / 2])
}

/// Refine and relabel a grid already known to span the board.
fn finish(
    img: &GrayImage,
    grid: &RawGrid,
    lab: Labelling,
    spec: &BoardSpec,
    cfg: &DetectConfig,
) -> Option<BoardDetection> {
    let mut raw_cells: Vec<f64> = Vec::with_capacity(grid.count);
    for v in 0..grid.height {
        for u in 0..grid.width {
            if let Some(p) = grid.at(u, v) {
                if let Some(c) = local_cell(grid, u, v, p) {
                    raw_cells.push(c);
                }
            }
        }
    }
    let global_cell = median(&mut raw_cells)?;
    let mut corners = Vec::with_capacity(grid.count);
    let mut scratch = RefineScratch::default();
    for v in 0..grid.height {
        for u in 0..grid.width {
            let Some(p) = grid.at(u, v) else { continue };
            let cell = local_cell(grid, u, v, p).unwrap_or(global_cell);
            let params = RefineParams {
                half_window: (cfg.refine_window_fraction * cell)
                    .clamp(cfg.refine_min_half_window, cfg.refine_max_half_window),
                max_iterations: cfg.refine_max_iterations,
                epsilon_px: cfg.refine_epsilon_px,
                max_shift_px: cfg.refine_max_shift_fraction * cell,
                min_eigen_ratio: cfg.refine_min_eigen_ratio,
                gradient_sigma: cfg.refine_gradient_sigma,
            };
            if let Ok(px) = refine_corner(img, p, &params, &mut scratch) {
                let (col, row) = lab.apply(u, v, spec.cols, spec.rows);
                corners.push(BoardCorner { col, row, px });
            }
        }
    }
    let total = spec.cols * spec.rows;
    if (corners.len() as f64) < cfg.min_corner_fraction * total as f64 {
        return None;
    }
    corners.sort_by_key(|c| (c.row, c.col));
    let mut spacings = Vec::with_capacity(2 * corners.len());
    for (i, a) in corners.iter().enumerate() {
        for b in &corners[i + 1..] {
            let adjacent =
                (b.row == a.row && b.col == a.col + 1) || (b.col == a.col && b.row == a.row + 1);
            if adjacent {
                spacings.push((b.px[0] - a.px[0]).hypot(b.px[1] - a.px[1]));
            }
            if b.row > a.row + 1 {
                break;
            }
        }
    }
    let cell_px = median(&mut spacings).unwrap_or(global_cell);
    Some(BoardDetection {
        complete: corners.len() == total,
        corners,
        cell_px,
    })
}

/// Every (upscale factor, grid-builder parameters) attempt, in the order they are tried.
fn attempts(cfg: &DetectConfig) -> Vec<(u32, ChessboardParams)> {
    let mut base = ChessboardParams::default();
    base.min_corner_strength = cfg.min_corner_strength;
    let mut params = vec![base.clone()];
    if cfg.tolerance_sweep {
        // The two alternatives of calib-targets' own sweep preset; looser first, since strong
        // perspective and distortion are what defeats the default here.
        for (cluster_tol_deg, attach_axis_tol_deg) in [(16.0, 18.0), (9.0, 12.0)] {
            let mut tuning: ChessboardAdvancedTuning = base.effective_tuning().into_owned();
            tuning.cluster_tol_deg = cluster_tol_deg;
            tuning.attach_axis_tol_deg = attach_axis_tol_deg;
            params.push(base.clone().with_advanced(tuning));
        }
    }
    let mut out = Vec::new();
    for &factor in &cfg.upscale_factors {
        for p in &params {
            out.push((factor, p.clone()));
        }
    }
    out
}

fn chess_corners_for(img: &GrayImage, cfg: &DetectConfig, factor: u32) -> Vec<ChessCorner> {
    let upscale = if (2..=4).contains(&factor) {
        UpscaleConfig::Fixed(factor)
    } else {
        UpscaleConfig::Disabled
    };
    let chess_cfg = DetectorConfig::chess()
        .with_threshold(cfg.chess_threshold)
        .with_upscale(upscale);
    let view = GrayImageView {
        width: img.width() as usize,
        height: img.height() as usize,
        data: img.as_raw(),
    };
    detect_corners(&view, &chess_cfg)
}

/// (width, height, labelled corners) of a grid that did not fit the requested board.
type GridExtent = (usize, usize, usize);

/// Search every attempt for a labelled grid spanning the board. Returns the matching grid with
/// its labelling, or the extent of the largest grid seen.
/// Does one plane's perspective explain the grid? A homography from grid coordinates to the
/// raw corners must leave every corner within `max_fraction` of a square of where it predicts.
fn grid_is_projective(grid: &RawGrid, max_fraction: f64) -> bool {
    let mut from = Vec::with_capacity(grid.count);
    let mut to = Vec::with_capacity(grid.count);
    let mut cells = Vec::with_capacity(grid.count);
    for v in 0..grid.height {
        for u in 0..grid.width {
            if let Some(p) = grid.at(u, v) {
                from.push([u as f64, v as f64]);
                to.push(p);
                if let Some(c) = local_cell(grid, u, v, p) {
                    cells.push(c);
                }
            }
        }
    }
    let (Some(h), Some(cell)) = (super::zhang::homography_dlt(&from, &to), median(&mut cells))
    else {
        return false;
    };
    from.iter().zip(&to).all(|(f, t)| {
        let q = h * nalgebra::Vector3::new(f[0], f[1], 1.0);
        q.z.abs() > 1e-12 && (q.x / q.z - t[0]).hypot(q.y / q.z - t[1]) <= max_fraction * cell
    })
}

fn find_grid(
    img: &GrayImage,
    spec: &BoardSpec,
    cfg: &DetectConfig,
) -> Result<(RawGrid, Labelling), Option<GridExtent>> {
    // Reported from the first attempt that labels any grid: later attempts (upscaled, looser)
    // are likelier to attach the board's outer L-corners and overstate its size.
    let mut largest: Option<GridExtent> = None;
    let mut largest_from: Option<usize> = None;
    let mut corners_factor: Option<(u32, Vec<ChessCorner>)> = None;
    let total = (spec.cols * spec.rows) as f64;
    for (attempt, (factor, params)) in attempts(cfg).into_iter().enumerate() {
        if corners_factor.as_ref().is_none_or(|(f, _)| *f != factor) {
            corners_factor = Some((factor, chess_corners_for(img, cfg, factor)));
        }
        let Some((_, corners)) = corners_factor.as_ref() else {
            continue;
        };
        if corners.len() < 4 {
            continue;
        }
        let Ok(detector) = ChessboardDetector::new(params) else {
            continue;
        };
        for component in detector.detect_all(corners) {
            let Some(grid) = RawGrid::from_detection(&component.corners) else {
                continue;
            };
            if (grid.count as f64) >= cfg.min_corner_fraction * total
                && grid_is_projective(&grid, cfg.max_grid_residual_fraction)
            {
                if let Some(lab) = choose_labelling(&grid, spec.cols, spec.rows) {
                    return Ok((grid, lab));
                }
            }
            let same_attempt = largest_from.is_none_or(|a| a == attempt);
            if same_attempt && largest.is_none_or(|(_, _, n)| grid.count > n) {
                largest = Some((grid.width, grid.height, grid.count));
                largest_from = Some(attempt);
            }
        }
    }
    Err(largest)
}

/// Find the `spec` board in `img`, label it and refine its corners. Single-threaded; call it
/// per view from the caller's thread pool.
pub fn detect_board(img: &GrayImage, spec: &BoardSpec, cfg: &DetectConfig) -> DetectOutcome {
    // The smallest image in which a 2×2-corner board with 3 px squares could appear.
    if spec.cols < 2 || spec.rows < 2 || img.width() < 12 || img.height() < 12 {
        return DetectOutcome::NotFound { seen_grid: None };
    }
    let seen_in_spec_order = |(w, h, _): GridExtent| {
        let (big, small) = (w.max(h), w.min(h));
        if spec.cols >= spec.rows {
            (big, small)
        } else {
            (small, big)
        }
    };
    match find_grid(img, spec, cfg) {
        Ok((grid, lab)) => match finish(img, &grid, lab, spec, cfg) {
            Some(det) => DetectOutcome::Found(det),
            None => DetectOutcome::NotFound {
                seen_grid: Some(seen_in_spec_order((grid.width, grid.height, grid.count))),
            },
        },
        Err(largest) => DetectOutcome::NotFound {
            seen_grid: largest.map(seen_in_spec_order),
        },
    }
}

/// The finder's own corner positions for the board, labelled exactly as [`detect_board`] labels
/// them but NOT refined: lets tests and diagnostics measure what the refinement adds.
pub fn detect_board_unrefined(
    img: &GrayImage,
    spec: &BoardSpec,
    cfg: &DetectConfig,
) -> Option<Vec<BoardCorner>> {
    if spec.cols < 2 || spec.rows < 2 || img.width() < 12 || img.height() < 12 {
        return None;
    }
    let (grid, lab) = find_grid(img, spec, cfg).ok()?;
    let mut out = Vec::with_capacity(grid.count);
    for v in 0..grid.height {
        for u in 0..grid.width {
            if let Some(px) = grid.at(u, v) {
                let (col, row) = lab.apply(u, v, spec.cols, spec.rows);
                out.push(BoardCorner { col, row, px });
            }
        }
    }
    out.sort_by_key(|c| (c.row, c.col));
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma};

    fn spec(cols: usize, rows: usize) -> BoardSpec {
        BoardSpec {
            cols,
            rows,
            square_m: 0.02,
        }
    }

    #[test]
    fn object_points_lie_on_the_board_plane_at_square_spacing() {
        assert_eq!(spec(9, 6).object_point(3, 2), [0.06, 0.04, 0.0]);
    }

    #[test]
    fn no_board_in_blank_noise_or_tiny_images_and_no_panic() {
        let cfg = DetectConfig::default();
        let blank = GrayImage::from_pixel(320, 240, Luma([128]));
        // Deterministic pseudo-random texture (xorshift), no board structure.
        let mut state = 0x2545_f491_u32;
        let noise = GrayImage::from_fn(320, 240, |_, _| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            Luma([(state >> 24) as u8])
        });
        for img in [&blank, &noise] {
            assert!(matches!(
                detect_board(img, &spec(9, 6), &cfg),
                DetectOutcome::NotFound { .. }
            ));
        }
        for (w, h) in [(0, 0), (1, 1), (5, 5), (12, 12), (40, 3)] {
            let tiny = GrayImage::from_pixel(w, h, Luma([77]));
            assert!(matches!(
                detect_board(&tiny, &spec(9, 6), &cfg),
                DetectOutcome::NotFound { seen_grid: None }
            ));
        }
        // Degenerate specs are refused rather than searched for.
        assert!(matches!(
            detect_board(&blank, &spec(1, 6), &cfg),
            DetectOutcome::NotFound { seen_grid: None }
        ));
    }

    #[test]
    fn labelling_is_right_handed_and_starts_nearest_the_top_left() {
        // A 3x2 grid seen rotated by half a turn: u runs right-to-left, v bottom-to-top.
        let mut cells = vec![None; 6];
        for v in 0..2 {
            for u in 0..3 {
                cells[v * 3 + u] = Some([100.0 - 10.0 * u as f64, 50.0 - 10.0 * v as f64]);
            }
        }
        let grid = RawGrid {
            width: 3,
            height: 2,
            cells,
            count: 6,
        };
        let lab = choose_labelling(&grid, 3, 2).unwrap();
        // (u, v) = (2, 1) is the image point (80, 40), nearest the top-left: it must be (0, 0).
        assert_eq!(lab.apply(2, 1, 3, 2), (0, 0));
        assert_eq!(lab.apply(0, 0, 3, 2), (2, 1));
        // The same grid cannot be a 2x3 board along these axes without swapping them.
        let swapped = choose_labelling(&grid, 2, 3).unwrap();
        assert!(swapped.swap);
        assert!(choose_labelling(&grid, 4, 2).is_none());
    }
}
