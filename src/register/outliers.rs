//! Small, isolated clusters are not surfaces: a sand grain drifting through the laser sheet is
//! triangulated correctly, but where it floats, not on the pipe or seabed. Surfaces scanned by
//! a moving sheet form large connected sets; such specks form tiny ones. Connectivity is taken
//! on a voxel grid (26-neighbourhood), which costs one hash insert per point.
use std::collections::HashMap;

/// Every default of outlier removal, in one place.
#[derive(Debug, Clone, PartialEq)]
pub struct OutlierConfig {
    /// Voxel edge, m. Must exceed the spacing between consecutive stripes so that a surface
    /// stays connected from frame to frame; the pipeline raises it to 1.2× that spacing.
    pub voxel_m: f64,
    /// Components with fewer points than this are removed...
    pub min_component_points: usize,
    /// ...or with fewer than this fraction of all points (a grain lit over many frames of a
    /// slow scan can hold a few dozen points; a surface patch holds thousands).
    pub min_component_fraction: f64,
}

impl Default for OutlierConfig {
    fn default() -> Self {
        OutlierConfig {
            voxel_m: 0.002,
            min_component_points: 50,
            min_component_fraction: 0.002,
        }
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Returns a keep-mask over `points` and the number of points removed.
pub fn remove_small_components(points: &[[f32; 3]], cfg: &OutlierConfig) -> (Vec<bool>, usize) {
    let inv = 1.0 / cfg.voxel_m.max(1e-6);
    let key = |p: &[f32; 3]| {
        (
            (p[0] as f64 * inv).floor() as i64,
            (p[1] as f64 * inv).floor() as i64,
            (p[2] as f64 * inv).floor() as i64,
        )
    };
    let mut voxels: HashMap<(i64, i64, i64), u32> = HashMap::new();
    let mut point_voxel = Vec::with_capacity(points.len());
    let mut voxel_count: Vec<u32> = Vec::new();
    for p in points {
        if !p.iter().all(|c| c.is_finite()) {
            point_voxel.push(u32::MAX);
            continue;
        }
        let next = voxels.len() as u32;
        let v = *voxels.entry(key(p)).or_insert(next);
        if v == next {
            voxel_count.push(0);
        }
        voxel_count[v as usize] += 1;
        point_voxel.push(v);
    }
    let mut parent: Vec<u32> = (0..voxels.len() as u32).collect();
    for (&(x, y, z), &v) in &voxels {
        // Half of the 26 neighbours: each pair is visited once.
        for dx in -1..=1i64 {
            for dy in -1..=1i64 {
                for dz in -1..=1i64 {
                    if (dx, dy, dz) <= (0, 0, 0) {
                        continue;
                    }
                    if let Some(&w) = voxels.get(&(x + dx, y + dy, z + dz)) {
                        let (a, b) = (find(&mut parent, v), find(&mut parent, w));
                        if a != b {
                            parent[a.max(b) as usize] = a.min(b);
                        }
                    }
                }
            }
        }
    }
    let mut component_points = vec![0usize; voxels.len()];
    for v in 0..voxels.len() as u32 {
        let root = find(&mut parent, v);
        component_points[root as usize] += voxel_count[v as usize] as usize;
    }
    let finite = point_voxel.iter().filter(|&&v| v != u32::MAX).count();
    let threshold = cfg
        .min_component_points
        .max((cfg.min_component_fraction * finite as f64).ceil() as usize);
    let keep: Vec<bool> = point_voxel
        .iter()
        .map(|&v| v != u32::MAX && component_points[find(&mut parent, v) as usize] >= threshold)
        .collect();
    let removed = keep.iter().filter(|k| !**k).count();
    (keep, removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_floating_speck_is_removed_and_the_surface_kept() {
        // A 100 × 100 mm plane sampled every 0.5 mm, and a 1 mm speck 30 mm above it.
        let mut pts = Vec::new();
        for i in 0..200 {
            for j in 0..200 {
                pts.push([i as f32 * 5e-4, j as f32 * 5e-4, 0.0]);
            }
        }
        let plane = pts.len();
        for k in 0..20 {
            pts.push([0.05 + k as f32 * 5e-5, 0.05, 0.03]);
        }
        let (keep, removed) = remove_small_components(&pts, &OutlierConfig::default());
        assert_eq!(removed, 20);
        assert!(keep[..plane].iter().all(|k| *k));
    }

    #[test]
    fn stripes_farther_apart_than_a_voxel_are_not_connected() {
        let mut pts = Vec::new();
        for s in 0..3 {
            for j in 0..100 {
                pts.push([s as f32 * 0.01, j as f32 * 5e-4, 0.0]);
            }
        }
        let cfg = OutlierConfig {
            min_component_points: 150,
            min_component_fraction: 0.0,
            ..OutlierConfig::default()
        };
        assert_eq!(remove_small_components(&pts, &cfg).1, 300);
        let cfg = OutlierConfig {
            voxel_m: 0.012,
            ..cfg
        };
        assert_eq!(remove_small_components(&pts, &cfg).1, 0);
    }
}
