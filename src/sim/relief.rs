//! Seabed relief per pipe segment: the sand level raised or lowered along stretches of the pipe
//! (buried, normal, exposed, a free span), laterally flat near the axis and blending smoothly
//! into the base seabed beyond and between stretches. The base seabed's sand roughness stays on
//! top: the relief is added to it. Also the seabed-state definitions the truth is classified by.
use serde::{Deserialize, Serialize};

/// One stretch of constant relief level along sim x.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReliefZone {
    /// [start, end] along sim x, m. Where one zone's end equals the next zone's start they
    /// share a step of `blend_m`; a free end steps to the base seabed over `end_blend_m`.
    pub x: [f64; 2],
    /// Height added to the base seabed over the stretch, m.
    pub level_m: f64,
}

/// Relief added to the base height field: Σ_k level_k · X_k(x) · Y(y), about the line y = 0
/// (the straight pipe's axis), C² everywhere (quintic smoothsteps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReliefSpec {
    pub zones: Vec<ReliefZone>,
    /// Width of the step between two neighbouring zones, centred on their common boundary, m.
    pub blend_m: f64,
    /// Width of the step from a free zone end to the base seabed, centred on the end, m.
    pub end_blend_m: f64,
    /// The relief is at its full level for |y| ≤ this, m.
    pub flat_half_width_m: f64,
    /// … and fades to nothing over this much further out, m.
    pub lateral_blend_m: f64,
}

/// Quintic smoothstep from 0 (u ≤ −½) to 1 (u ≥ ½) and its derivative in u.
#[inline]
fn step(u: f64) -> (f64, f64) {
    let s = (u + 0.5).clamp(0.0, 1.0);
    let s2 = s * s;
    (
        s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
        30.0 * s2 * (1.0 - s) * (1.0 - s),
    )
}

impl ReliefSpec {
    /// Whether a zone boundary at `x` is shared with a neighbouring zone.
    fn shared(&self, x: f64) -> bool {
        self.zones
            .iter()
            .filter(|z| (z.x[0] - x).abs() < 1e-12 || (z.x[1] - x).abs() < 1e-12)
            .count()
            > 1
    }

    /// Level along the axis line and its derivative in x, m and m/m.
    pub fn along(&self, x: f64) -> (f64, f64) {
        let (mut l, mut lx) = (0.0, 0.0);
        for z in &self.zones {
            let w = |b: f64| {
                if self.shared(b) {
                    self.blend_m
                } else {
                    self.end_blend_m
                }
                .max(1e-6)
            };
            let (wa, wb) = (w(z.x[0]), w(z.x[1]));
            let (sa, da) = step((x - z.x[0]) / wa);
            let (sb, db) = step((x - z.x[1]) / wb);
            l += z.level_m * (sa - sb);
            lx += z.level_m * (da / wa - db / wb);
        }
        (l, lx)
    }

    /// Lateral weight and its derivative in y.
    fn across(&self, y: f64) -> (f64, f64) {
        let w = self.lateral_blend_m.max(1e-6);
        let (s, ds) = step((y.abs() - self.flat_half_width_m) / w - 0.5);
        (1.0 - s, -ds / w * y.signum())
    }

    /// (height, ∂/∂x, ∂/∂y) added to the base seabed at (x, y), sim world, m.
    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let (wy, dwy) = self.across(y);
        if wy == 0.0 && dwy == 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let (l, lx) = self.along(x);
        (l * wy, lx * wy, l * dwy)
    }

    /// Largest |level| of any zone, m (bounds the relief's height either way).
    pub fn max_abs_level(&self) -> f64 {
        self.zones
            .iter()
            .map(|z| z.level_m.abs())
            .fold(0.0, f64::max)
    }
}

/// The seabed state of a pipe segment from its embedment e (seabed level under the axis minus
/// the pipe bottom, mean over the segment's central 60 %), per the session-6 contract:
/// suspended e < −3 mm; exposed −3 mm ≤ e < 0.15·OD; normal 0.15·OD ≤ e < 0.5·OD; buried
/// e ≥ 0.5·OD (OD of the segment itself). The simulator keeps its own copy of the definition
/// (it never uses the reconstruction's code); `assess::state` holds the measuring side's.
pub fn state_of(embedment_mm: f64, od_mm: f64) -> &'static str {
    if embedment_mm < SUSPENDED_BELOW_MM {
        "suspended"
    } else if embedment_mm < NORMAL_FROM_OD * od_mm {
        "exposed"
    } else if embedment_mm < BURIED_FROM_OD * od_mm {
        "normal"
    } else {
        "buried"
    }
}

/// The class thresholds of [`state_of`].
pub const SUSPENDED_BELOW_MM: f64 = -3.0;
pub const NORMAL_FROM_OD: f64 = 0.15;
pub const BURIED_FROM_OD: f64 = 0.5;

/// Distance (mm) from `embedment_mm` to the nearest class threshold of [`state_of`].
pub fn threshold_margin_mm(embedment_mm: f64, od_mm: f64) -> f64 {
    [
        SUSPENDED_BELOW_MM,
        NORMAL_FROM_OD * od_mm,
        BURIED_FROM_OD * od_mm,
    ]
    .iter()
    .map(|t| (embedment_mm - t).abs())
    .fold(f64::INFINITY, f64::min)
}

/// The central part of a segment the embedment is averaged over (fraction of its length).
pub const CENTRAL_FRACTION: f64 = 0.6;

/// Samples per segment of the embedment mean: 0.4 mm apart over a 160 mm section's central
/// part, far finer than the roughness's shortest wavelength (20 mm).
const MEAN_SAMPLES: usize = 241;

/// The axial positions the embedment is averaged over: the central [`CENTRAL_FRACTION`] of
/// [x0, x1] (pipe-local, m).
fn central_samples(x0: f64, x1: f64) -> impl Iterator<Item = f64> {
    let margin = 0.5 * (1.0 - CENTRAL_FRACTION) * (x1 - x0);
    let (a, b) = (x0 + margin, x1 - margin);
    (0..MEAN_SAMPLES).map(move |k| a + (b - a) * k as f64 / (MEAN_SAMPLES - 1) as f64)
}

/// Mean seabed height (sim z, m) under the pipe axis over the central part of [x0, x1].
pub fn mean_seabed_under_axis(scene: &super::Scene, x0: f64, x1: f64) -> f64 {
    let sum: f64 = central_samples(x0, x1)
        .map(|x| {
            let p = scene.axis_point(x);
            scene.seabed_height(p.x, p.y).0
        })
        .sum();
    sum / MEAN_SAMPLES as f64
}

/// Mean relief level along y = 0 over the same samples (a straight pipe along sim +x from
/// the origin, as the simulator lays them).
pub fn mean_along_axis(relief: &ReliefSpec, x0: f64, x1: f64) -> f64 {
    central_samples(x0, x1)
        .map(|x| relief.along(x).0)
        .sum::<f64>()
        / MEAN_SAMPLES as f64
}
