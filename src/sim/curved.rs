//! Curved pipes: a flanged pipe whose centreline bends in the horizontal plane (circular arcs
//! and straights, e.g. one bend or an S), with flat end caps and flanges between its sections
//! like pipeline A's.
//!
//! Geometry: the centreline is a C¹ chain of pieces in the plane z = axis height, parametrised
//! by its arc length s from the pipe start; beyond the pipe's ends it continues straight along
//! its end tangents (so every point near the pipe has a foot on it). A point's tube coordinates
//! are (s of its nearest centreline point, distance ρ from it, clock angle); the pipe is the set
//! ρ ≤ r(s), 0 ≤ s ≤ L, with r(s) the radius of the section or flange at s, exactly the profile
//! of the straight pipe with its axis bent.
//!
//! Rays are traced on that profile. With d₂ the distance from (s, ρ) to the profile region in
//! the (s, ρ) half-plane, the true distance D to the pipe is at least d₂ · (1 − κ(ρ + d₂)) (κ
//! the largest curvature): along any path the axial coordinate moves at most 1 / (1 − κρ) times
//! as fast as the point, and ρ at most as fast. Far from the pipe, D ≥ ρ − r_max (the pipe lies
//! within r_max of its centreline). Marching by the larger bound never crosses the surface;
//! once within 0.1 µm, Newton steps on the surface met (ρ = r of that piece, or s = a face's s)
//! put the hit on it to ~1e-12 m.
//!
//! The scene file keeps the straight pipe's description (`PipeSpec`: start, direction and
//! segments, now measured along the centreline) and adds the bend ([`BendSpec`]); `direction`
//! is the chord, start → end, which fixes the centreline's initial heading.
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::config::SceneConfig;
use super::scene::{
    material, Hit, PipeSpec, Scene, SceneSpec, SeabedSpec, SegmentKind, SegmentSpec,
};

/// One piece of a bent centreline: `length_m` of circular arc with signed curvature
/// (1/m; positive turns left, toward the start heading's +y side; 0 = straight).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BendPiece {
    pub length_m: f64,
    pub curvature_per_m: f64,
}

/// The centreline's shape from the pipe start; past the last piece it runs straight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BendSpec {
    pub pieces: Vec<BendPiece>,
}

/// A curved scenario's pipe (replaces the scene config's equal sections): sections of these
/// centreline lengths, a flange (the scene config's flange length and diameter) between
/// neighbours, bent as `bend` says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvedConfig {
    pub section_lengths_m: Vec<f64>,
    pub bend: BendSpec,
}

impl CurvedConfig {
    /// The segments, sections and flanges alternating along the centreline from s = 0.
    pub fn segments(
        &self,
        section_radius_m: f64,
        flange_radius_m: f64,
        flange_length_m: f64,
    ) -> Vec<SegmentSpec> {
        let mut out = Vec::new();
        let mut s = 0.0;
        for (i, &len) in self.section_lengths_m.iter().enumerate() {
            if i > 0 {
                out.push(SegmentSpec {
                    kind: SegmentKind::Flange,
                    start_m: s,
                    length_m: flange_length_m,
                    radius_m: flange_radius_m,
                    wall_m: None,
                    ovality: None,
                });
                s += flange_length_m;
            }
            out.push(SegmentSpec {
                kind: SegmentKind::Section,
                start_m: s,
                length_m: len,
                radius_m: section_radius_m,
                wall_m: None,
                ovality: None,
            });
            s += len;
        }
        out
    }

    /// Lowest and highest lateral offset of the centreline from its chord (left positive), m.
    pub fn chord_offsets_m(
        &self,
        section_radius_m: f64,
        flange_radius_m: f64,
        flange_length_m: f64,
    ) -> [f64; 2] {
        let pipe = PipeSpec {
            start: [0.0; 3],
            direction: [1.0, 0.0, 0.0],
            segments: self.segments(section_radius_m, flange_radius_m, flange_length_m),
            bend: Some(self.bend.clone()),
        };
        let c = CurvedPipe::new(&pipe, &self.bend);
        let n = 200;
        (0..=n)
            .map(|i| c.axis_point(c.length() * i as f64 / n as f64).y)
            .fold([f64::INFINITY, f64::NEG_INFINITY], |a, y| {
                [a[0].min(y), a[1].max(y)]
            })
    }
}

/// A curved scenario's scene: the pipe's start at the sim origin with its chord along +x,
/// resting on whichever supports (its flanges, or its ends without one) stand highest on the
/// sand under the centreline. Defects are not modelled on a curved pipe.
pub fn scene_spec(
    sc: &SceneConfig,
    curved: &CurvedConfig,
    seabed: SeabedSpec,
    texture_seed: u64,
) -> SceneSpec {
    let (rp, rf) = (0.5 * sc.pipe_diameter_m, 0.5 * sc.flange_diameter_m);
    let mut pipe = PipeSpec {
        start: [0.0; 3],
        direction: [1.0, 0.0, 0.0],
        segments: curved.segments(rp, rf, sc.flange_length_m),
        bend: Some(curved.bend.clone()),
    };
    let mut spec = SceneSpec {
        pipe: Some(pipe.clone()),
        block: None,
        defects: Vec::new(),
        seabed,
        texture_seed,
    };
    let probe = Scene::new(&spec);
    let length = probe.pipe_length();
    let mut supports: Vec<(f64, f64)> = pipe
        .segments
        .iter()
        .filter(|g| g.kind == SegmentKind::Flange)
        .map(|g| (g.start_m + 0.5 * g.length_m, g.radius_m))
        .collect();
    if supports.is_empty() {
        supports = vec![(0.0, rp), (length, rp)];
    }
    let axis_z = supports
        .iter()
        .map(|&(s, r)| {
            (-4..=4)
                .map(|k| {
                    let p = probe.axis_point(s + k as f64 * 0.25 * sc.flange_length_m);
                    probe.seabed_height(p.x, p.y).0
                })
                .fold(f64::MIN, f64::max)
                + r
        })
        .fold(f64::MIN, f64::max);
    pipe.start[2] = axis_z;
    spec.pipe = Some(pipe);
    spec
}

/// Curvature magnitudes above this are clamped (a hand-edited scene file cannot ask for a bend
/// tighter than the tube coordinates stay valid for): 1/m.
const MAX_CURVATURE_PER_M: f64 = 5.0;
/// Sphere tracing stops this close to the profile, m.
const HIT_TOL: f64 = 1e-7;
const MAX_STEPS: usize = 20_000;
const EPS_T: f64 = 1e-9;

/// A centreline piece: the point and heading at s = `s_a`, valid for s in [s0, s1].
#[derive(Debug, Clone)]
struct Piece {
    s0: f64,
    s1: f64,
    s_a: f64,
    pa: [f64; 2],
    ha: f64,
    k: f64,
}

impl Piece {
    fn heading(&self, s: f64) -> f64 {
        self.ha + self.k * (s - self.s_a)
    }

    fn point(&self, s: f64) -> [f64; 2] {
        let ds = s - self.s_a;
        if self.k == 0.0 {
            return [
                self.pa[0] + ds * self.ha.cos(),
                self.pa[1] + ds * self.ha.sin(),
            ];
        }
        let th = self.heading(s);
        [
            self.pa[0] + (th.sin() - self.ha.sin()) / self.k,
            self.pa[1] + (self.ha.cos() - th.cos()) / self.k,
        ]
    }

    /// s of the piece's point nearest to (x, y).
    fn nearest_s(&self, x: f64, y: f64) -> f64 {
        if self.k == 0.0 {
            let along = (x - self.pa[0]) * self.ha.cos() + (y - self.pa[1]) * self.ha.sin();
            return (self.s_a + along).clamp(self.s0, self.s1);
        }
        let c = [
            self.pa[0] - self.ha.sin() / self.k,
            self.pa[1] + self.ha.cos() / self.k,
        ];
        let (dx, dy) = (x - c[0], y - c[1]);
        let s_mid = 0.5 * (self.s0 + self.s1);
        if dx.hypot(dy) < 1e-12 {
            return s_mid;
        }
        // The radius vector from the centre is the heading turned by −90° (left turn) or +90°.
        let quarter = std::f64::consts::FRAC_PI_2 * self.k.signum();
        let th_q = dy.atan2(dx) + quarter;
        let th_mid = self.heading(s_mid);
        let dth = (th_q - th_mid + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        (s_mid + dth / self.k).clamp(self.s0, self.s1)
    }
}

/// Profile surfaces in the (s, ρ) half-plane.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Feature {
    /// The outer surface ρ = r of segment i.
    Side(usize),
    /// The annular face at s (an end cap or a flange's shoulder), index into `faces`.
    Face(usize),
}

#[derive(Debug, Clone)]
struct Top {
    s0: f64,
    s1: f64,
    r: f64,
    material: u8,
}

#[derive(Debug, Clone)]
struct Face {
    s: f64,
    r_in: f64,
    r_out: f64,
}

/// Where a point lies relative to the centreline.
#[derive(Debug, Clone, Copy)]
pub struct TubeCoords {
    /// Arc length of the foot from the pipe start (negative before it, beyond L after it), m.
    pub s: f64,
    /// Distance from the centreline, m.
    pub rho: f64,
    /// Horizontal offset to the left of the centreline (looking along it), m.
    pub lateral: f64,
    /// Height above the centreline, m.
    pub vertical: f64,
    /// Centreline heading at the foot (from sim +x, counter-clockwise), rad.
    pub heading: f64,
    pub foot: Point3<f64>,
}

impl TubeCoords {
    /// Clock angle, rad: 0 at the top, positive toward the right-hand side looking along s
    /// (the straight pipe's `Scene::clock_angle` convention).
    pub fn clock(&self) -> f64 {
        (-self.lateral).atan2(self.vertical)
    }
}

/// The curved pipe ready for ray queries.
#[derive(Debug, Clone)]
pub struct CurvedPipe {
    z0: f64,
    chain: Vec<Piece>,
    tops: Vec<Top>,
    faces: Vec<Face>,
    length: f64,
    r_max: f64,
    r_section: f64,
    kappa_max: f64,
}

impl CurvedPipe {
    pub fn new(pipe: &PipeSpec, bend: &BendSpec) -> CurvedPipe {
        let tops: Vec<Top> = pipe
            .segments
            .iter()
            .map(|g| Top {
                s0: g.start_m,
                s1: g.start_m + g.length_m,
                r: g.radius_m,
                material: g.kind.material(),
            })
            .collect();
        let length = tops.last().map_or(0.0, |t| t.s1);
        let mut faces = Vec::new();
        if let (Some(first), Some(last)) = (tops.first(), tops.last()) {
            faces.push(Face {
                s: first.s0,
                r_in: 0.0,
                r_out: first.r,
            });
            faces.push(Face {
                s: last.s1,
                r_in: 0.0,
                r_out: last.r,
            });
        }
        for w in tops.windows(2) {
            if (w[0].r - w[1].r).abs() > 1e-12 {
                faces.push(Face {
                    s: w[0].s1,
                    r_in: w[0].r.min(w[1].r),
                    r_out: w[0].r.max(w[1].r),
                });
            }
        }
        let r_max = tops.iter().map(|t| t.r).fold(0.0, f64::max);
        let r_section = tops
            .iter()
            .find(|t| t.material == material::SECTION)
            .map_or(r_max, |t| t.r);
        // Pieces past the pipe end are cut there: beyond its ends the centreline runs straight.
        let mut pieces: Vec<(f64, f64)> = Vec::new();
        let mut covered = 0.0;
        for p in &bend.pieces {
            let room = length - covered;
            if !(p.length_m.is_finite() && p.length_m > 0.0) || room <= 0.0 {
                continue;
            }
            let k = if p.curvature_per_m.is_finite() {
                p.curvature_per_m
                    .clamp(-MAX_CURVATURE_PER_M, MAX_CURVATURE_PER_M)
            } else {
                0.0
            };
            pieces.push((p.length_m.min(room), k));
            covered += p.length_m.min(room);
        }
        let kappa_max = pieces.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
        // The chain with heading 0 from the origin, then turned so its chord lies along the
        // spec's direction.
        let canonical = build_chain(&pieces, [0.0, 0.0], 0.0);
        let end = chain_point(&canonical, length);
        let chord_angle = if end[0].hypot(end[1]) > 1e-12 {
            end[1].atan2(end[0])
        } else {
            0.0
        };
        let dir = pipe.direction;
        let dir_angle = if dir[0].hypot(dir[1]) > 1e-12 {
            dir[1].atan2(dir[0])
        } else {
            0.0
        };
        let chain = build_chain(
            &pieces,
            [pipe.start[0], pipe.start[1]],
            dir_angle - chord_angle,
        );
        CurvedPipe {
            z0: pipe.start[2],
            chain,
            tops,
            faces,
            length,
            r_max,
            r_section,
            kappa_max,
        }
    }

    /// Centreline length, m.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// The centreline point at arc length s (continued straight beyond the ends).
    pub fn axis_point(&self, s: f64) -> Point3<f64> {
        let p = chain_point(&self.chain, s);
        Point3::new(p[0], p[1], self.z0)
    }

    /// Centreline heading at s, rad from sim +x.
    pub fn heading(&self, s: f64) -> f64 {
        piece_at(&self.chain, s).map_or(0.0, |p| p.heading(s))
    }

    /// Tube coordinates of a point (foot on the centreline chain, continued beyond the ends).
    pub fn coords(&self, p: &Point3<f64>) -> TubeCoords {
        let mut best = (f64::INFINITY, 0.0, [p.x, p.y], 0.0);
        for piece in &self.chain {
            let s = piece.nearest_s(p.x, p.y);
            let f = piece.point(s);
            let d2 = (p.x - f[0]).powi(2) + (p.y - f[1]).powi(2);
            if d2 < best.0 {
                best = (d2, s, f, piece.heading(s));
            }
        }
        let (_, s, f, h) = best;
        let lateral = -(p.x - f[0]) * h.sin() + (p.y - f[1]) * h.cos();
        let vertical = p.z - self.z0;
        TubeCoords {
            s,
            rho: lateral.hypot(vertical),
            lateral,
            vertical,
            heading: h,
            foot: Point3::new(f[0], f[1], self.z0),
        }
    }

    /// Nominal radius at s (0 off the pipe).
    pub fn radius_at(&self, s: f64) -> f64 {
        self.tops
            .iter()
            .find(|t| s >= t.s0 && s <= t.s1)
            .map_or(0.0, |t| t.r)
    }

    /// Signed distance from (s, ρ) to the profile's boundary in the (s, ρ) half-plane
    /// (negative inside the pipe), and the nearest surface.
    fn profile(&self, s: f64, rho: f64) -> (f64, Feature) {
        let seg = |a: (f64, f64), b: (f64, f64)| -> f64 {
            let (vx, vr) = (b.0 - a.0, b.1 - a.1);
            let len2 = vx * vx + vr * vr;
            let u = if len2 > 0.0 {
                (((s - a.0) * vx + (rho - a.1) * vr) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (s - a.0 - u * vx).hypot(rho - a.1 - u * vr)
        };
        let mut best = (f64::INFINITY, Feature::Face(0));
        for (i, t) in self.tops.iter().enumerate() {
            let d = seg((t.s0, t.r), (t.s1, t.r));
            if d < best.0 {
                best = (d, Feature::Side(i));
            }
        }
        for (j, f) in self.faces.iter().enumerate() {
            let d = seg((f.s, f.r_in), (f.s, f.r_out));
            if d < best.0 {
                best = (d, Feature::Face(j));
            }
        }
        let inside = s >= 0.0 && s <= self.length && rho <= self.radius_at(s);
        (if inside { -best.0 } else { best.0 }, best.1)
    }

    /// Unsigned distance from a point to the pipe surface, m: exact radially (off the sides),
    /// within a factor 1 ± κρ along the centreline (off the faces).
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        let c = self.coords(p);
        self.profile(c.s, c.rho).0.abs()
    }

    /// (arc length of the foot, distance from the centreline) of a point, m.
    pub fn axial_and_distance(&self, p: &Point3<f64>) -> (f64, f64) {
        let c = self.coords(p);
        (c.s, c.rho)
    }

    /// Range of chord-frame x the pipe covers when the chord starts at the origin along +x
    /// (the straight pipe's [0, L]), m.
    pub fn chord_extent(&self, start: &Point3<f64>, chord_dir: &Vector3<f64>) -> [f64; 2] {
        let u = Vector3::new(chord_dir.x, chord_dir.y, 0.0)
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::x);
        let n = 64usize;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..=n {
            let s = self.length * i as f64 / n as f64;
            let x = (self.axis_point(s) - start).dot(&u);
            // The tube's rim at s reaches r·|sin(heading − chord)| beyond its centreline point.
            let h = Vector3::new(self.heading(s).cos(), self.heading(s).sin(), 0.0);
            let reach = self.radius_at(s) * h.cross(&u).norm();
            lo = lo.min(x - reach);
            hi = hi.max(x + reach);
        }
        [lo, hi]
    }

    /// Nearest pipe hit of a ray (sim world, `d` unit) with t in (EPS, t_max).
    pub fn intersect(&self, o: &Point3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<Hit> {
        if self.tops.is_empty() {
            return None;
        }
        // Only the slab the pipe occupies in height needs marching.
        let (z_lo, z_hi) = (self.z0 - self.r_max - 1e-6, self.z0 + self.r_max + 1e-6);
        let (mut t0, mut t1) = (EPS_T, t_max);
        if d.z.abs() < 1e-12 {
            if o.z < z_lo || o.z > z_hi {
                return None;
            }
        } else {
            let (ta, tb) = ((z_lo - o.z) / d.z, (z_hi - o.z) / d.z);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        if t0 >= t1 {
            return None;
        }
        let mut t = t0;
        for _ in 0..MAX_STEPS {
            let p = o + d * t;
            let c = self.coords(&p);
            let (f, feature) = self.profile(c.s, c.rho);
            if f < HIT_TOL {
                return self.refine(o, d, t, feature, t_max);
            }
            let far = c.rho - self.r_max;
            if far > t1 - t {
                return None;
            }
            let grow = self.kappa_max * (c.rho + f);
            let near = if grow < 0.5 { f * (1.0 - grow) } else { 0.0 };
            t += far.max(near);
            if t > t1 {
                return None;
            }
        }
        None
    }

    /// Newton steps from a marched point onto the surface met; the hit with its normal.
    fn refine(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        t_march: f64,
        feature: Feature,
        t_max: f64,
    ) -> Option<Hit> {
        let g = |t: f64| -> f64 {
            let c = self.coords(&(o + d * t));
            match feature {
                Feature::Side(i) => c.rho - self.tops[i].r,
                Feature::Face(j) => c.s - self.faces[j].s,
            }
        };
        let mut t = t_march;
        for _ in 0..8 {
            let h = 1e-8;
            let (g0, g1) = (g(t), g(t + h));
            let dg = (g1 - g0) / h;
            if dg.abs() < 1e-9 {
                break;
            }
            let step = g0 / dg;
            t -= step;
            if step.abs() < 1e-13 {
                break;
            }
        }
        let c = self.coords(&(o + d * t));
        let on_feature = match feature {
            Feature::Side(i) => c.s >= self.tops[i].s0 - 1e-9 && c.s <= self.tops[i].s1 + 1e-9,
            Feature::Face(j) => {
                c.rho >= self.faces[j].r_in - 1e-9 && c.rho <= self.faces[j].r_out + 1e-9
            }
        };
        // Newton can leave the surface piece it started on (at a rim); the marched point is
        // then within HIT_TOL of the surface and is kept.
        if !on_feature || !t.is_finite() || (t - t_march).abs() > 1e-5 {
            t = t_march;
        }
        if t <= EPS_T || t > t_max {
            return None;
        }
        let point = o + d * t;
        let c = self.coords(&point);
        let (mut normal, material) = match feature {
            Feature::Side(i) => (
                (point - c.foot)
                    .try_normalize(1e-15)
                    .unwrap_or_else(Vector3::z),
                self.tops[i].material,
            ),
            Feature::Face(_) => (
                Vector3::new(c.heading.cos(), c.heading.sin(), 0.0),
                material::FACE,
            ),
        };
        if normal.dot(d) > 0.0 {
            normal = -normal;
        }
        Some(Hit {
            t,
            point,
            normal,
            material,
            uv: (c.s, c.clock() * self.r_section),
        })
    }
}

fn build_chain(pieces: &[(f64, f64)], start: [f64; 2], heading: f64) -> Vec<Piece> {
    let mut chain = vec![Piece {
        s0: f64::NEG_INFINITY,
        s1: 0.0,
        s_a: 0.0,
        pa: start,
        ha: heading,
        k: 0.0,
    }];
    let (mut s, mut p, mut h) = (0.0, start, heading);
    for &(len, k) in pieces {
        let piece = Piece {
            s0: s,
            s1: s + len,
            s_a: s,
            pa: p,
            ha: h,
            k,
        };
        p = piece.point(s + len);
        h = piece.heading(s + len);
        s += len;
        chain.push(piece);
    }
    chain.push(Piece {
        s0: s,
        s1: f64::INFINITY,
        s_a: s,
        pa: p,
        ha: h,
        k: 0.0,
    });
    chain
}

fn piece_at(chain: &[Piece], s: f64) -> Option<&Piece> {
    chain
        .iter()
        .find(|p| s >= p.s0 && s <= p.s1)
        .or_else(|| chain.last())
}

fn chain_point(chain: &[Piece], s: f64) -> [f64; 2] {
    piece_at(chain, s).map_or([0.0, 0.0], |p| p.point(s))
}
