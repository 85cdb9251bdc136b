//! The paper's uniform translation mode (eqs. 11–12): a known constant platform speed along the
//! vehicle's x axis at constant attitude, anchored at the first camera frame; and the platform's
//! small departures from that line as the images measured them ([`UniformDeviation`]). Every
//! other motion comes from `fusion`.
use super::visual::median;
use super::VisualDisplacement;
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::HashMap;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniformMotion {
    pub speed_m_s: f64,
    /// Camera stamp of the first frame: the world origin.
    pub t0_ns: i64,
}

impl UniformMotion {
    pub fn position_at(&self, stamp_ns: i64) -> Vector3<f64> {
        Vector3::new(
            self.speed_m_s * (stamp_ns - self.t0_ns) as f64 * 1e-9,
            0.0,
            0.0,
        )
    }

    pub fn velocity(&self) -> Vector3<f64> {
        Vector3::new(self.speed_m_s, 0.0, 0.0)
    }
}

/// Every tunable of [`UniformDeviation::from_image_aid`].
#[derive(Debug, Clone, PartialEq)]
pub struct DeviationConfig {
    /// The measured deviation is used only when the images placed at least this share of the
    /// frames. Default 0.5: a chain with more holes than links is no track of the sway.
    pub min_coverage: f64,
    /// A measurement whose displacement departs from the uniform line's over the same time by
    /// more than this rate × its time span (or `min_departure_m`, whichever is larger) is a
    /// false match, not sway, and is dropped; a dropped keyframe link breaks the chain there.
    /// Default 1 mm/s: ten times the simulated platform's sway (0.02° of roll at 0.3 m over
    /// 6.3 s is 0.1 mm/s), a third of a 3 mm/s scan; the image aid's false links at the pipe
    /// ends and over sand jumped 0.6–2 mm within 0.1–0.3 s on the 640×480 runs.
    pub max_departure_m_s: f64,
    /// … and at least this, so that the image aid's own noise (≈ 8 µm) between close frames is
    /// not taken for a false match. Default 0.1 mm.
    pub min_departure_m: f64,
    /// A piece of chain shorter than this is left out (the uniform line stands there): its own
    /// straight line would take up the sway it should show. Default 20 s, two periods of a
    /// slow sway.
    pub min_piece_s: f64,
    /// A piece of chain that strays further than this from its own line, once the line is
    /// taken out, went wrong somewhere and is left out. Default 2 mm, twenty times the
    /// simulated sway.
    pub max_offset_m: f64,
    /// The deviation is the chain less the straight line fitted over this window round each
    /// frame: what changes within the window is sway, what changes slower is left to the
    /// known speed (and with it the images' slow drift: a scale off by the depth model's
    /// error where the scene changes, 0.6 mm rms along the pipe on leakage-a, seed 2, at
    /// 640×480). Default 20 s: it passes the sway that moves a defect's edges (its passage
    /// takes 4–12 s at 3 mm/s) and a sway period of 13 s with at most 20 % gain error.
    pub window_s: f64,
    /// Frames whose high-passed deviation lies beyond this many robust σ (per axis, over the
    /// run) are false matches, … Default 4.
    pub outlier_sigmas: f64,
    /// … and so are the frames within this of them (a keyframe with a wrong depth spoils the
    /// frames measured against it, about a second's worth). Default 1 s.
    pub outlier_margin_s: f64,
    /// Rounds of that rejection. Default 3.
    pub outlier_passes: usize,
    /// Heave reaches the images only as a change of scale, which they measure poorly: the
    /// vertical component is used only when the measurements' median σ along the vertical is
    /// at most this. Default 20 µm, half the simulated platform's heave (60 µm amplitude):
    /// below it the images' heave helps (1280×960: depth errors ≤ 0.7 % against ≤ 3.2 %
    /// without), above it it hurts (640×480 on attachment-a, seed 2: σ 51 µm, its heave
    /// correlated 0.33 with the truth and had 2.5 times its scatter, and the pipe read 1 mm
    /// long).
    pub max_heave_sigma_m: f64,
}

impl Default for DeviationConfig {
    fn default() -> Self {
        DeviationConfig {
            min_coverage: 0.5,
            max_departure_m_s: 1e-3,
            min_departure_m: 1e-4,
            min_piece_s: 20.0,
            max_offset_m: 2e-3,
            window_s: 20.0,
            outlier_sigmas: 4.0,
            outlier_margin_s: 1.0,
            outlier_passes: 3,
            max_heave_sigma_m: 20e-6,
        }
    }
}

/// Where the platform was off the uniform line at each camera frame (world frame, m; the
/// vertical only where the images measure heave well enough), as the images measured it.
///
/// A platform moving "at constant speed and attitude" still sways and wobbles: 0.01–0.02° of
/// pitch at 0.3 m range moves the sheet 0.05–0.1 mm along the pipe and back over seconds, which
/// the uniform model puts into every axial edge. The images see it: the image aid measures each
/// frame's camera displacement from its keyframe, and a tilt the prior leaves out reads as the
/// translation (range × tilt) that moves the stripe over the scene, which is what places a
/// profile. Chained keyframe to keyframe and high-passed ([`DeviationConfig::window_s`]: the
/// known speed stays the mean speed, and the images' slow drift goes with what is taken out), it
/// is what the uniform model misses.
#[derive(Debug, Clone, PartialEq)]
pub struct UniformDeviation {
    stamps_ns: Vec<i64>,
    offsets_m: Vec<Vector3<f64>>,
}

/// Why no deviation was taken from the images: too few frames placed by pieces of chain that
/// held together.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviationRefused {
    pub placed: usize,
    pub frames: usize,
    /// Measurements dropped as false matches.
    pub dropped: usize,
}

impl std::fmt::Display for DeviationRefused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the images placed only {} of {} frames ({} measurements departed from the \
             uniform line faster than a swaying platform can)",
            self.placed, self.frames, self.dropped
        )
    }
}

impl UniformDeviation {
    /// The deviation from the image aid's measurements over frames with the given camera
    /// stamps. `r_world_camera` is the camera's constant orientation in the uniform model's world.
    /// A keyframe is measured against the one before it, so the keyframes chain; where a link
    /// failed or was dropped, a new piece of chain starts, and each piece is high-passed on its
    /// own.
    pub fn from_image_aid(
        line: &UniformMotion,
        measurements: &[VisualDisplacement],
        camera_stamps_ns: &[i64],
        r_world_camera: &UnitQuaternion<f64>,
        cfg: &DeviationConfig,
    ) -> Result<UniformDeviation, DeviationRefused> {
        let mut sorted: Vec<&VisualDisplacement> = measurements.iter().collect();
        sorted.sort_by_key(|m| (m.from_ns, m.to_ns));
        // Where the images' heave is noisy in stretches, its excursions take too many frames
        // out (leakage-a at 1280×960: 1726 of 3844 left); the level deviation alone stands.
        let heave_measured = median_vertical_sigma(&sorted, r_world_camera)
            .is_some_and(|s| s <= cfg.max_heave_sigma_m);
        if heave_measured {
            if let Ok(d) = Self::chained(line, &sorted, camera_stamps_ns, r_world_camera, cfg, true)
            {
                return Ok(d);
            }
        }
        Self::chained(line, &sorted, camera_stamps_ns, r_world_camera, cfg, false)
    }

    /// [`Self::from_image_aid`] over measurements sorted by (from, to), with or without the
    /// vertical component.
    fn chained(
        line: &UniformMotion,
        sorted: &[&VisualDisplacement],
        camera_stamps_ns: &[i64],
        r_world_camera: &UnitQuaternion<f64>,
        cfg: &DeviationConfig,
        use_heave: bool,
    ) -> Result<UniformDeviation, DeviationRefused> {
        // Camera positions by stamp, each with the chain it belongs to: (chain, position).
        let mut placed: HashMap<i64, (usize, Vector3<f64>)> = HashMap::new();
        let mut chains = 0usize;
        let mut dropped = 0usize;
        for m in sorted.iter().copied() {
            let dt = (m.to_ns - m.from_ns) as f64 * 1e-9;
            let mut moved = r_world_camera * m.translation_m;
            if !use_heave {
                moved.z = 0.0;
            }
            let departure = moved - line.velocity() * dt;
            if departure.norm() > (cfg.max_departure_m_s * dt).max(cfg.min_departure_m) {
                dropped += 1;
                continue;
            }
            let (chain, from) = match placed.get(&m.from_ns) {
                Some(&p) => p,
                None => {
                    let start = (chains, Vector3::zeros());
                    chains += 1;
                    placed.insert(m.from_ns, start);
                    start
                }
            };
            placed.entry(m.to_ns).or_insert((chain, from + moved));
        }
        let frames = camera_stamps_ns.len();
        let on_frames: Vec<(i64, usize, Vector3<f64>)> = camera_stamps_ns
            .iter()
            .filter_map(|t| placed.get(t).map(|&(k, p)| (*t, k, p)))
            .collect();
        // A keyframe measured with a wrong depth moves the whole chain after it: consecutive
        // frames that jump apart along or across the track faster than the platform sways
        // start a new piece there. Not up and down: there the images' own noise between two
        // frames reaches the bound (0.1–0.26 mm over a second of leakage-a at 1280×960), and
        // a false vertical excursion is left to the outlier rounds below.
        let t_ref = on_frames.first().map_or(0, |f| f.0);
        let mut kept: Vec<(f64, usize, Vector3<f64>)> = Vec::with_capacity(on_frames.len());
        let mut label = 0usize;
        for (i, &(t, chain, p)) in on_frames.iter().enumerate() {
            if let Some(&(t0, chain0, p0)) = i.checked_sub(1).map(|j| &on_frames[j]) {
                let dt = (t - t0) as f64 * 1e-9;
                let mut jump = p - p0 - line.velocity() * dt;
                jump.z = 0.0;
                let bound = (cfg.max_departure_m_s * dt).max(cfg.min_departure_m);
                if chain != chain0 || jump.norm() > bound {
                    label += 1;
                }
            }
            kept.push(((t - t_ref) as f64 * 1e-9, label, p));
        }
        // Each piece high-passed: less the line fitted over the window round each frame.
        let mut residual = high_pass(&kept, cfg.window_s);
        // A false match the departure test let through shows as an excursion far beyond the
        // sway's own scatter; it and the frames measured near it go, and the rest is
        // high-passed again.
        for _ in 0..cfg.outlier_passes {
            let sigma = robust_sigma(&residual);
            let bound = sigma.map(|s| (cfg.outlier_sigmas * s).max(cfg.min_departure_m));
            let bad: Vec<f64> = kept
                .iter()
                .zip(&residual)
                .filter(|(_, r)| (0..3).any(|a| r[a].abs() > bound[a]))
                .map(|((t, _, _), _)| *t)
                .collect();
            if bad.is_empty() {
                break;
            }
            let near_bad = |t: f64| {
                let i = bad.partition_point(|&b| b < t - cfg.outlier_margin_s);
                bad.get(i).is_some_and(|&b| b <= t + cfg.outlier_margin_s)
            };
            kept.retain(|(t, _, _)| !near_bad(*t));
            residual = high_pass(&kept, cfg.window_s);
        }
        // Labels rise with time, so each piece is one run of `kept`.
        let mut stamps_ns = Vec::with_capacity(kept.len());
        let mut offsets_m = Vec::with_capacity(kept.len());
        let mut start = 0;
        for piece in kept.chunk_by(|a, b| a.1 == b.1) {
            let residual = &residual[start..start + piece.len()];
            start += piece.len();
            let span = piece[piece.len() - 1].0 - piece[0].0;
            if piece.len() < 3
                || span < cfg.min_piece_s
                || residual.iter().any(|r| r.norm() > cfg.max_offset_m)
            {
                continue;
            }
            for ((t, _, _), r) in piece.iter().zip(residual) {
                stamps_ns.push(t_ref + (t * 1e9).round() as i64);
                offsets_m.push(*r);
            }
        }
        if frames == 0 || (stamps_ns.len() as f64) < cfg.min_coverage * frames as f64 {
            return Err(DeviationRefused {
                placed: stamps_ns.len(),
                frames,
                dropped,
            });
        }
        let mut order: Vec<usize> = (0..stamps_ns.len()).collect();
        order.sort_by_key(|&i| stamps_ns[i]);
        Ok(UniformDeviation {
            stamps_ns: order.iter().map(|&i| stamps_ns[i]).collect(),
            offsets_m: order.iter().map(|&i| offsets_m[i]).collect(),
        })
    }

    /// The deviation at a camera stamp: linear between the placed frames, the nearest one's
    /// beyond them.
    pub fn at(&self, stamp_ns: i64) -> Vector3<f64> {
        let i = self.stamps_ns.partition_point(|&t| t <= stamp_ns);
        match (i.checked_sub(1), self.stamps_ns.get(i)) {
            (None, _) => self
                .offsets_m
                .first()
                .copied()
                .unwrap_or_else(Vector3::zeros),
            (Some(a), None) => self.offsets_m[a],
            (Some(a), Some(&tb)) => {
                let ta = self.stamps_ns[a];
                let s = (stamp_ns - ta) as f64 / (tb - ta) as f64;
                self.offsets_m[a].lerp(&self.offsets_m[i], s)
            }
        }
    }

    /// Frames the images placed.
    pub fn frames(&self) -> usize {
        self.stamps_ns.len()
    }

    /// RMS of the deviation's norm, m.
    pub fn rms_m(&self) -> f64 {
        let n = self.offsets_m.len().max(1) as f64;
        (self.offsets_m.iter().map(|o| o.norm_squared()).sum::<f64>() / n).sqrt()
    }
}

/// Each sample (time s, piece, value) less the least-squares line through the samples of its
/// piece within `window_s` centred on it, evaluated at its time. `samples` are in time order.
fn high_pass(samples: &[(f64, usize, Vector3<f64>)], window_s: f64) -> Vec<Vector3<f64>> {
    let half = 0.5 * window_s;
    let mut lo = 0;
    let mut hi = 0;
    samples
        .iter()
        .map(|&(t, piece, value)| {
            while samples[lo].0 < t - half {
                lo += 1;
            }
            while hi < samples.len() && samples[hi].0 <= t + half {
                hi += 1;
            }
            let window: Vec<&(f64, usize, Vector3<f64>)> =
                samples[lo..hi].iter().filter(|s| s.1 == piece).collect();
            let n = window.len() as f64;
            let tm = window.iter().map(|s| s.0).sum::<f64>() / n;
            let vm = window.iter().map(|s| s.2).sum::<Vector3<f64>>() / n;
            let stt: f64 = window.iter().map(|s| (s.0 - tm).powi(2)).sum();
            let slope = if stt > 0.0 {
                window
                    .iter()
                    .map(|s| (s.2 - vm) * (s.0 - tm))
                    .sum::<Vector3<f64>>()
                    / stt
            } else {
                Vector3::zeros()
            };
            value - vm - slope * (t - tm)
        })
        .collect()
}

/// The median over the measurements of σ of their translation along the world vertical, m.
fn median_vertical_sigma(
    measurements: &[&VisualDisplacement],
    r_world_camera: &UnitQuaternion<f64>,
) -> Option<f64> {
    let up = r_world_camera.inverse() * Vector3::z();
    let mut v: Vec<f64> = measurements
        .iter()
        .map(|m| (up.dot(&(m.translation_cov * up))).max(0.0).sqrt())
        .filter(|s| s.is_finite())
        .collect();
    median(&mut v)
}

/// Per axis, 1.4826 × the median absolute value (the residuals have mean zero).
fn robust_sigma(residual: &[Vector3<f64>]) -> Vector3<f64> {
    Vector3::from_fn(|a, _| {
        let mut v: Vec<f64> = residual.iter().map(|r| r[a].abs()).collect();
        1.4826 * median(&mut v).unwrap_or(0.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    use nalgebra::Matrix3;

    const SPEED: f64 = 0.003;
    const FRAME_NS: i64 = 100_000_000;

    /// Camera stamps at 10 fps for `secs`, and the true along-track sway (m) at each: 0.1 mm at
    /// a 7 s period, like the simulated platform's pitch at 0.3 m range.
    fn sway_run(secs: f64) -> (Vec<i64>, Vec<f64>) {
        let n = (secs * 1e9 / FRAME_NS as f64) as usize;
        let stamps: Vec<i64> = (0..n as i64).map(|k| k * FRAME_NS).collect();
        let sway = stamps
            .iter()
            .map(|&t| 1e-4 * (2.0 * std::f64::consts::PI * t as f64 * 1e-9 / 7.0).sin())
            .collect();
        (stamps, sway)
    }

    /// A camera-frame displacement along world x (the identity camera orientation is used).
    fn displacement(from_ns: i64, to_ns: i64, along_m: f64) -> VisualDisplacement {
        VisualDisplacement {
            from_ns,
            to_ns,
            translation_m: Vector3::new(along_m, 0.0, 0.0),
            rotation: UnitQuaternion::identity(),
            translation_cov: Matrix3::identity() * 1e-12,
            rotation_sigma_rad: Vector3::zeros(),
            inliers: 100,
            tilt_jacobian: nalgebra::Matrix3x2::zeros(),
        }
    }

    /// Keyframes every 10 frames, each frame measured against its keyframe, each keyframe
    /// against the one before; `err(k)` is added to frame k's measured displacement.
    fn chain(stamps: &[i64], sway: &[f64], err: impl Fn(usize) -> f64) -> Vec<VisualDisplacement> {
        let x = |k: usize| SPEED * stamps[k] as f64 * 1e-9 + sway[k];
        let mut out = Vec::new();
        let mut key = 0;
        for k in 1..stamps.len() {
            out.push(displacement(stamps[key], stamps[k], x(k) - x(key) + err(k)));
            if k % 10 == 0 {
                key = k;
            }
        }
        out
    }

    /// The largest along-track miss of the true sway, away from the ends (where the window
    /// is one-sided).
    fn worst_along_track(dev: &UniformDeviation, stamps: &[i64], sway: &[f64]) -> f64 {
        (100..stamps.len() - 100)
            .map(|k| (dev.at(stamps[k]).x - sway[k]).abs())
            .fold(0.0, f64::max)
    }

    /// The deviation with the identity camera orientation and the default config.
    fn deviation_of(
        m: &[VisualDisplacement],
        stamps: &[i64],
    ) -> Result<UniformDeviation, DeviationRefused> {
        UniformDeviation::from_image_aid(
            &line(),
            m,
            stamps,
            &UnitQuaternion::identity(),
            &DeviationConfig::default(),
        )
    }

    fn line() -> UniformMotion {
        UniformMotion {
            speed_m_s: SPEED,
            t0_ns: 0,
        }
    }

    #[test]
    fn the_sway_about_the_line_is_recovered_and_a_slow_drift_left_out() {
        let (stamps, sway) = sway_run(120.0);
        let m = chain(&stamps, &sway, |_| 0.0);
        // The images' scale 0.5 % off: a drift of 1.8 mm over the run, slow next to the sway.
        let mut scaled = m.clone();
        for d in &mut scaled {
            d.translation_m *= 1.005;
        }
        let r = UnitQuaternion::identity();
        let cfg = DeviationConfig::default();
        for measurements in [&m, &scaled] {
            let dev = UniformDeviation::from_image_aid(&line(), measurements, &stamps, &r, &cfg)
                .expect("deviation");
            assert_eq!(dev.frames(), stamps.len());
            let worst = worst_along_track(&dev, &stamps, &sway);
            assert!(worst < 1.5e-5, "worst {worst:e} m");
        }
    }

    #[test]
    fn a_false_match_is_dropped_and_the_frames_round_it_follow_their_neighbours() {
        let (stamps, sway) = sway_run(120.0);
        // Frames 600–609 measured 0.5 mm long against their keyframe, as a wrong depth gives.
        let m = chain(&stamps, &sway, |k| {
            if (600..610).contains(&k) {
                5e-4
            } else {
                0.0
            }
        });
        let dev = deviation_of(&m, &stamps).expect("deviation");
        assert!(dev.frames() <= stamps.len() - 10, "{} placed", dev.frames());
        let worst = worst_along_track(&dev, &stamps, &sway);
        assert!(worst < 3e-5, "worst {worst:e} m");
    }

    #[test]
    fn heave_is_used_only_where_the_images_measure_it_well() {
        let (stamps, sway) = sway_run(120.0);
        let heave_of = |m: &VisualDisplacement| {
            let at = |t: i64| 0.5 * sway[(t / FRAME_NS) as usize];
            at(m.to_ns) - at(m.from_ns)
        };
        let r = UnitQuaternion::identity();
        let cfg = DeviationConfig::default();
        for (sigma, used) in [(10e-6, true), (50e-6, false)] {
            let mut m = chain(&stamps, &sway, |_| 0.0);
            for d in &mut m {
                d.translation_m.z = heave_of(d);
                d.translation_cov = Matrix3::identity() * sigma * sigma;
            }
            let dev = UniformDeviation::from_image_aid(&line(), &m, &stamps, &r, &cfg).unwrap();
            let worst = (100..stamps.len() - 100)
                .map(|k| (dev.at(stamps[k]).z - if used { 0.5 * sway[k] } else { 0.0 }).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1.5e-5, "σ {sigma:e}: worst {worst:e} m");
        }
    }

    #[test]
    fn too_few_placed_frames_are_refused() {
        let (stamps, sway) = sway_run(120.0);
        let m: Vec<VisualDisplacement> = chain(&stamps, &sway, |_| 0.0)
            .into_iter()
            .filter(|d| d.to_ns < stamps[400])
            .collect();
        let refused = deviation_of(&m, &stamps).expect_err("a third of the frames");
        assert_eq!(refused.frames, stamps.len());
        assert!(refused.placed <= 400, "{refused}");
    }

    #[test]
    fn position_grows_at_the_speed_from_the_anchor() {
        let m = UniformMotion {
            speed_m_s: 0.003,
            t0_ns: 5_000_000_000,
        };
        assert_eq!(m.position_at(5_000_000_000), Vector3::zeros());
        assert!((m.position_at(7_500_000_000).x - 0.0075).abs() < 1e-15);
    }
}
