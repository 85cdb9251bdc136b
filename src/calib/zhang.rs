//! Zhang's closed-form camera initialisation ("A flexible new technique for camera
//! calibration", 2000): one homography per planar view, the linear constraints they put on
//! B = K⁻ᵀK⁻¹, K from B, and each view's pose from K⁻¹H.
use nalgebra::{DMatrix, Matrix3, Rotation3, Vector3};

/// Similarity that moves a point set's centroid to the origin and its mean distance to √2
/// (Hartley's normalisation, which keeps the DLT well conditioned).
fn hartley_normalisation(points: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(sx, sy), p| (sx + p[0], sy + p[1]));
    let (mx, my) = (mx / n, my / n);
    let mean_dist = points
        .iter()
        .map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    if !(mean_dist > 0.0 && mean_dist.is_finite()) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    Some(Matrix3::new(
        s,
        0.0,
        -s * mx,
        0.0,
        s,
        -s * my,
        0.0,
        0.0,
        1.0,
    ))
}

/// Homography mapping `from` (x, y, 1) to `to` by the normalised DLT, scaled to unit Frobenius
/// norm. None for fewer than 4 points or a (nearly) collinear configuration, where the
/// homography is not determined.
pub fn homography_dlt(from: &[[f64; 2]], to: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if from.len() != to.len() || from.len() < 4 {
        return None;
    }
    let t_from = hartley_normalisation(from)?;
    let t_to = hartley_normalisation(to)?;
    let mut a = DMatrix::<f64>::zeros(2 * from.len(), 9);
    for (i, (p, q)) in from.iter().zip(to).enumerate() {
        let pn = t_from * Vector3::new(p[0], p[1], 1.0);
        let qn = t_to * Vector3::new(q[0], q[1], 1.0);
        let (x, y) = (pn.x, pn.y);
        let (u, v) = (qn.x, qn.y);
        let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for c in 0..9 {
            a[(2 * i, c)] = r0[c];
            a[(2 * i + 1, c)] = r1[c];
        }
    }
    let (h, sv) = smallest_right_singular_vector(&a)?;
    // The null space must be one-dimensional: a second tiny singular value means the points
    // are collinear (or coincide) and any of a family of homographies fits them.
    if sv.len() < 9 || sv[7] < 1e-6 * sv[0] {
        return None;
    }
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let h = t_to.try_inverse()? * hn * t_from;
    let norm = h.norm();
    if !(norm > 0.0 && norm.is_finite()) {
        return None;
    }
    Some(h / norm)
}

/// The right singular vector of the smallest singular value and all singular values in
/// descending order (padded with zeros when `a` has fewer rows than columns).
fn smallest_right_singular_vector(a: &DMatrix<f64>) -> Option<(Vec<f64>, Vec<f64>)> {
    // Through AᵀA so the full right basis is available even for short matrices; the inputs
    // are normalised, so squaring the condition number costs nothing that matters here.
    let ata = a.transpose() * a;
    let eig = ata.symmetric_eigen();
    let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let last = *order.last()?;
    let v: Vec<f64> = eig.eigenvectors.column(last).iter().copied().collect();
    let sv: Vec<f64> = order
        .iter()
        .map(|&i| eig.eigenvalues[i].max(0.0).sqrt())
        .collect();
    if v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    Some((v, sv))
}

/// What Zhang's closed form gave.
#[derive(Debug, Clone)]
pub struct ZhangInit {
    /// Pinhole camera matrix [[fx, skew, cx], [0, fy, cy], [0, 0, 1]].
    pub k: Matrix3<f64>,
    /// False when B was not positive definite (the views do not constrain K, or noise
    /// dominates) and K came from the fallback with the principal point at the image centre.
    pub closed_form_ok: bool,
    /// Ratio of the two smallest singular values of the B system (second smallest over
    /// smallest, after normalisation); near 1 means B is not determined by the views.
    pub null_space_ratio: f64,
}

/// Zhang's constraint row v_ij for homography columns i and j.
fn v_ij(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let hi = h.column(i);
    let hj = h.column(j);
    [
        hi[0] * hj[0],
        hi[0] * hj[1] + hi[1] * hj[0],
        hi[1] * hj[1],
        hi[2] * hj[0] + hi[0] * hj[2],
        hi[2] * hj[1] + hi[1] * hj[2],
        hi[2] * hj[2],
    ]
}

/// K from the homographies (board plane → pixels) of at least three views. `fix_skew` adds
/// the constraint B12 = 0 (zero skew) and, with it, `fix_aspect_ratio` adds B11 = B22 (fx = fy).
pub fn intrinsics_from_homographies(
    homographies: &[Matrix3<f64>],
    width: u32,
    height: u32,
    fix_skew: bool,
    fix_aspect_ratio: bool,
) -> ZhangInit {
    // Pixels scaled to ~unit range about the image centre: B's entries then have comparable
    // magnitudes, which the SVD needs to resolve them.
    let scale = 0.5 * (width as f64 + height as f64);
    let (c0x, c0y) = (0.5 * width as f64, 0.5 * height as f64);
    let to_unit = Matrix3::new(
        1.0 / scale,
        0.0,
        -c0x / scale,
        0.0,
        1.0 / scale,
        -c0y / scale,
        0.0,
        0.0,
        1.0,
    );
    let from_unit = Matrix3::new(scale, 0.0, c0x, 0.0, scale, c0y, 0.0, 0.0, 1.0);
    let hs: Vec<Matrix3<f64>> = homographies
        .iter()
        .map(|h| {
            let hn = to_unit * h;
            hn / hn.norm()
        })
        .collect();

    let mut rows: Vec<[f64; 6]> = Vec::with_capacity(2 * hs.len() + 2);
    for h in &hs {
        let v12 = v_ij(h, 0, 1);
        let v11 = v_ij(h, 0, 0);
        let v22 = v_ij(h, 1, 1);
        rows.push(v12);
        rows.push(std::array::from_fn(|c| v11[c] - v22[c]));
    }
    // Hard constraints, weighted well above the data rows so they hold almost exactly.
    let weight = 10.0 * rows.len() as f64;
    if fix_skew {
        rows.push([0.0, weight, 0.0, 0.0, 0.0, 0.0]);
        if fix_aspect_ratio {
            rows.push([weight, 0.0, -weight, 0.0, 0.0, 0.0]);
        }
    }
    let v = DMatrix::from_fn(rows.len(), 6, |r, c| rows[r][c]);
    let solved = smallest_right_singular_vector(&v);
    let null_space_ratio = solved
        .as_ref()
        .map(|(_, sv)| {
            let n = sv.len();
            if n >= 2 && sv[n - 1] > 0.0 {
                sv[n - 2] / sv[n - 1]
            } else {
                f64::INFINITY
            }
        })
        .unwrap_or(1.0);
    let closed = solved.and_then(|(b, _)| k_from_b(&b));
    match closed {
        Some(k_unit) => ZhangInit {
            k: from_unit * k_unit,
            closed_form_ok: true,
            null_space_ratio,
        },
        None => ZhangInit {
            k: from_unit * focal_with_centred_principal_point(&hs, fix_aspect_ratio),
            closed_form_ok: false,
            null_space_ratio,
        },
    }
}

/// Zhang's extraction of K from b = [B11, B12, B22, B13, B23, B33]; None when B is not
/// positive definite.
fn k_from_b(b: &[f64]) -> Option<Matrix3<f64>> {
    let sign = if b[0] < 0.0 { -1.0 } else { 1.0 };
    let [b11, b12, b22, b13, b23, b33] = std::array::from_fn(|i| sign * b[i]);
    let den = b11 * b22 - b12 * b12;
    if !(b11 > 0.0 && den > 0.0) {
        return None;
    }
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    if lambda.is_nan() || lambda <= 0.0 {
        return None;
    }
    let alpha = (lambda / b11).sqrt();
    let beta = (lambda * b11 / den).sqrt();
    let gamma = -b12 * alpha * alpha * beta / lambda;
    let u0 = gamma * v0 / beta - b13 * alpha * alpha / lambda;
    let k = Matrix3::new(alpha, gamma, u0, 0.0, beta, v0, 0.0, 0.0, 1.0);
    k.iter().all(|x| x.is_finite()).then_some(k)
}

/// Fallback when the closed form fails: principal point at the (normalised) image centre, zero
/// skew, and the focal lengths from the two orthogonality constraints, which are then linear
/// in 1/fx² and 1/fy². Falls back further to a ~53° field of view if even that is not
/// positive, so the optimiser has somewhere to start.
fn focal_with_centred_principal_point(hs: &[Matrix3<f64>], fix_aspect_ratio: bool) -> Matrix3<f64> {
    // Rows a·(1/fx²) + b·(1/fy²) = -c.
    let mut rows: Vec<[f64; 3]> = Vec::new();
    for h in hs {
        let (h1, h2) = (h.column(0), h.column(1));
        rows.push([h1[0] * h2[0], h1[1] * h2[1], h1[2] * h2[2]]);
        rows.push([
            h1[0] * h1[0] - h2[0] * h2[0],
            h1[1] * h1[1] - h2[1] * h2[1],
            h1[2] * h1[2] - h2[2] * h2[2],
        ]);
    }
    let inv_sq = if fix_aspect_ratio {
        let (num, den) = rows.iter().fold((0.0, 0.0), |(n, d), r| {
            let a = r[0] + r[1];
            (n - a * r[2], d + a * a)
        });
        let x = num / den;
        Some((x, x))
    } else {
        let a = DMatrix::from_fn(rows.len(), 2, |r, c| rows[r][c]);
        let rhs = nalgebra::DVector::from_fn(rows.len(), |r, _| -rows[r][2]);
        let ata = a.transpose() * &a;
        ata.try_inverse()
            .map(|inv| inv * a.transpose() * rhs)
            .map(|x| (x[0], x[1]))
    };
    // ~53° horizontal field of view on the unit-scaled image (half-width ≈ 0.57).
    let default_focal = 1.15;
    let (fx, fy) = match inv_sq {
        Some((a, b)) if a > 0.0 && b > 0.0 && a.is_finite() && b.is_finite() => {
            (1.0 / a.sqrt(), 1.0 / b.sqrt())
        }
        _ => (default_focal, default_focal),
    };
    Matrix3::new(fx, 0.0, 0.0, 0.0, fy, 0.0, 0.0, 0.0, 1.0)
}

/// Board → camera pose from a homography H ~ K [r1 r2 t], with R projected onto SO(3) by
/// SVD and the board put in front of the camera. None if K⁻¹H is degenerate.
pub fn pose_from_homography(
    k_inv: &Matrix3<f64>,
    h: &Matrix3<f64>,
) -> Option<(Rotation3<f64>, Vector3<f64>)> {
    let m = k_inv * h;
    let (c1, c2, c3) = (m.column(0), m.column(1), m.column(2));
    let n1 = c1.norm();
    let n2 = c2.norm();
    if !(n1 > 0.0 && n2 > 0.0) {
        return None;
    }
    // Geometric mean of the two column norms: neither column is privileged by noise.
    let mut lambda = 1.0 / (n1 * n2).sqrt();
    if c3[2] * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = c1 * lambda;
    let r2 = c2 * lambda;
    let r3 = r1.cross(&r2);
    let t = c3 * lambda;
    let q = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = q.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u = u;
        u.column_mut(2).neg_mut();
        r = u * vt;
    }
    if !r.iter().chain(t.iter()).all(|x| x.is_finite()) {
        return None;
    }
    Some((Rotation3::from_matrix_unchecked(r), Vector3::from(t)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn project(k: &Matrix3<f64>, r: &Rotation3<f64>, t: &Vector3<f64>, x: f64, y: f64) -> [f64; 2] {
        let p = k * (r * Vector3::new(x, y, 0.0) + t);
        [p.x / p.z, p.y / p.z]
    }

    #[test]
    fn closed_form_recovers_an_exact_pinhole_and_its_poses() {
        let k = Matrix3::new(800.0, 0.0, 330.0, 0.0, 790.0, 236.0, 0.0, 0.0, 1.0);
        let board: Vec<[f64; 2]> = (0..6)
            .flat_map(|r| (0..8).map(move |c| [0.03 * c as f64, 0.03 * r as f64]))
            .collect();
        let poses = [
            (Vector3::new(0.4, 0.1, 0.0), Vector3::new(-0.1, -0.07, 0.6)),
            (
                Vector3::new(-0.3, 0.4, 0.2),
                Vector3::new(-0.12, -0.05, 0.7),
            ),
            (
                Vector3::new(0.1, -0.5, -0.1),
                Vector3::new(-0.08, -0.1, 0.5),
            ),
            (Vector3::new(0.6, 0.0, 0.3), Vector3::new(-0.1, -0.06, 0.8)),
        ];
        let mut hs = Vec::new();
        for (rv, t) in &poses {
            let r = Rotation3::new(*rv);
            let img: Vec<[f64; 2]> = board
                .iter()
                .map(|p| project(&k, &r, t, p[0], p[1]))
                .collect();
            hs.push(homography_dlt(&board, &img).expect("homography"));
        }
        let init = intrinsics_from_homographies(&hs, 640, 480, true, false);
        assert!(init.closed_form_ok);
        for (a, b) in init.k.iter().zip(k.iter()) {
            assert!((a - b).abs() < 1e-6 * 800.0, "{} vs {}", init.k, k);
        }
        let k_inv = init.k.try_inverse().expect("invertible");
        for (h, (rv, t)) in hs.iter().zip(&poses) {
            let (r, te) = pose_from_homography(&k_inv, h).expect("pose");
            assert!((r.matrix() - Rotation3::new(*rv).matrix()).norm() < 1e-8);
            assert!((te - t).norm() < 1e-8);
        }
    }

    #[test]
    fn collinear_points_have_no_homography() {
        let from: Vec<[f64; 2]> = (0..6).map(|i| [i as f64, 2.0 * i as f64]).collect();
        let to: Vec<[f64; 2]> = (0..6).map(|i| [3.0 * i as f64, i as f64 + 1.0]).collect();
        assert!(homography_dlt(&from, &to).is_none());
    }
}
