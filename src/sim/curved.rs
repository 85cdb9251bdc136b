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
//! Rays are traced analytically. Within reach of the centreline (ρ < 1/κ) that set is the
//! union of the normal discs of radius r(s), so it splits into sweeps, one segment's radius over
//! one centreline piece: a finite cylinder on a straight piece, a sector of a solid torus on an
//! arc. A ray's first entry into the pipe is its first crossing of a sweep's side (a quadratic
//! on a cylinder; on a torus a quartic, its real roots bracketed between the turning points and
//! polished by Newton) or of a face (an end cap or a flange's shoulder, planes at fixed s); a
//! sweep's end disc inside its neighbour is never crossed first. Hits land within 1e-9 m of the
//! analytic surface (`tests/sim_curved.rs`).
//!
//! The scene file keeps the straight pipe's description (`PipeSpec`: start, direction and
//! segments, now measured along the centreline) and adds the bend ([`BendSpec`]); `direction`
//! is the chord, start → end, which fixes the centreline's initial heading.
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::config::SceneConfig;
use super::scene::{
    cylinder_roots, material, Hit, PipeSpec, Scene, SceneSpec, SeabedSpec, SegmentKind, SegmentSpec,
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
    /// (cos, sin) of `ha`, kept because tube coordinates are asked for every sand pixel.
    dir_a: [f64; 2],
}

impl Piece {
    fn new(s0: f64, s1: f64, s_a: f64, pa: [f64; 2], ha: f64, k: f64) -> Piece {
        Piece {
            s0,
            s1,
            s_a,
            pa,
            ha,
            k,
            dir_a: [ha.cos(), ha.sin()],
        }
    }

    fn heading(&self, s: f64) -> f64 {
        self.ha + self.k * (s - self.s_a)
    }

    fn point(&self, s: f64) -> [f64; 2] {
        let ds = s - self.s_a;
        if self.k == 0.0 {
            return [
                self.pa[0] + ds * self.dir_a[0],
                self.pa[1] + ds * self.dir_a[1],
            ];
        }
        let th = self.heading(s);
        [
            self.pa[0] + (th.sin() - self.ha.sin()) / self.k,
            self.pa[1] + (self.ha.cos() - th.cos()) / self.k,
        ]
    }

    /// Centre of an arc piece's circle (k ≠ 0).
    fn centre(&self) -> [f64; 2] {
        [
            self.pa[0] - self.ha.sin() / self.k,
            self.pa[1] + self.ha.cos() / self.k,
        ]
    }

    /// The piece's point nearest to (x, y): its s, the point, and the unit heading there.
    fn foot(&self, x: f64, y: f64) -> (f64, [f64; 2], [f64; 2]) {
        if self.k == 0.0 {
            let along = (x - self.pa[0]) * self.dir_a[0] + (y - self.pa[1]) * self.dir_a[1];
            let s = (self.s_a + along).clamp(self.s0, self.s1);
            let ds = s - self.s_a;
            let f = [
                self.pa[0] + ds * self.dir_a[0],
                self.pa[1] + ds * self.dir_a[1],
            ];
            return (s, f, self.dir_a);
        }
        let s = self.nearest_s(x, y);
        let c = self.centre();
        let (dx, dy) = (x - c[0], y - c[1]);
        let dist = dx.hypot(dy);
        let inner = s > self.s0 && s < self.s1 && dist > 1e-12;
        if inner {
            // Unclamped, the foot lies on the radius through the point: no trigonometry.
            let (ux, uy) = (dx / dist, dy / dist);
            let big_r = 1.0 / self.k.abs();
            let sign = self.k.signum();
            return (
                s,
                [c[0] + big_r * ux, c[1] + big_r * uy],
                [-sign * uy, sign * ux],
            );
        }
        let h = self.heading(s);
        (s, self.point(s), [h.cos(), h.sin()])
    }

    /// s of the piece's point nearest to (x, y).
    fn nearest_s(&self, x: f64, y: f64) -> f64 {
        if self.k == 0.0 {
            let along = (x - self.pa[0]) * self.dir_a[0] + (y - self.pa[1]) * self.dir_a[1];
            return (self.s_a + along).clamp(self.s0, self.s1);
        }
        let c = self.centre();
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
    /// The centreline point at s and the heading there (the face's normal), set once the
    /// centreline is built.
    centre: Point3<f64>,
    normal: Vector3<f64>,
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
    sweeps: Vec<Sweep>,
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
                centre: Point3::origin(),
                normal: Vector3::zeros(),
            });
            faces.push(Face {
                s: last.s1,
                r_in: 0.0,
                r_out: last.r,
                centre: Point3::origin(),
                normal: Vector3::zeros(),
            });
        }
        for w in tops.windows(2) {
            if (w[0].r - w[1].r).abs() > 1e-12 {
                faces.push(Face {
                    s: w[0].s1,
                    r_in: w[0].r.min(w[1].r),
                    r_out: w[0].r.max(w[1].r),
                    centre: Point3::origin(),
                    normal: Vector3::zeros(),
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
        let z0 = pipe.start[2];
        for face in &mut faces {
            let c = chain_point(&chain, face.s);
            let h = piece_at(&chain, face.s).map_or(0.0, |p| p.heading(face.s));
            face.centre = Point3::new(c[0], c[1], z0);
            face.normal = Vector3::new(h.cos(), h.sin(), 0.0);
        }
        let mut sweeps = Vec::new();
        for (top_index, top) in tops.iter().enumerate() {
            for piece in &chain {
                let (a, b) = (top.s0.max(piece.s0), top.s1.min(piece.s1));
                if b - a <= 1e-12 {
                    continue;
                }
                // Sweeps no longer than the tube's diameter keep their bounding spheres tight,
                // so a ray over the sand beside the pipe skips every quartic.
                let n = ((b - a) / (2.0 * top.r)).ceil().max(1.0) as usize;
                for i in 0..n {
                    let s0 = a + (b - a) * i as f64 / n as f64;
                    let s1 = a + (b - a) * (i + 1) as f64 / n as f64;
                    let mid = piece.point(0.5 * (s0 + s1));
                    let (pa, pb) = (piece.point(s0), piece.point(s1));
                    let half_chord = 0.5 * (pb[0] - pa[0]).hypot(pb[1] - pa[1]);
                    let sagitta = if piece.k == 0.0 {
                        0.0
                    } else {
                        let big_r = 1.0 / piece.k.abs();
                        big_r - (big_r * big_r - half_chord * half_chord).max(0.0).sqrt()
                    };
                    sweeps.push(Sweep {
                        chord_a: Point3::new(pa[0], pa[1], z0),
                        chord: Vector3::new(pb[0] - pa[0], pb[1] - pa[1], 0.0),
                        reach: top.r + sagitta + 1e-9,
                        shape: SweepShape::of(piece, s0, z0),
                        top: top_index,
                        s0,
                        s1,
                        r: top.r,
                        bound_c: Point3::new(mid[0], mid[1], z0),
                        bound_r: 0.5 * (s1 - s0) + top.r + 1e-6,
                    });
                }
            }
        }
        CurvedPipe {
            z0,
            chain,
            tops,
            faces,
            length,
            r_max,
            r_section,
            sweeps,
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
        let mut best = (f64::INFINITY, 0.0, [p.x, p.y], [1.0, 0.0], 0.0);
        for piece in &self.chain {
            let (s, f, dir) = piece.foot(p.x, p.y);
            let d2 = (p.x - f[0]).powi(2) + (p.y - f[1]).powi(2);
            if d2 < best.0 {
                best = (d2, s, f, dir, piece.heading(s));
            }
        }
        let (_, s, f, dir, h) = best;
        let lateral = -(p.x - f[0]) * dir[1] + (p.y - f[1]) * dir[0];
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
    /// (negative inside the pipe).
    fn profile(&self, s: f64, rho: f64) -> f64 {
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
        let sides = self.tops.iter().map(|t| seg((t.s0, t.r), (t.s1, t.r)));
        let faces = self
            .faces
            .iter()
            .map(|f| seg((f.s, f.r_in), (f.s, f.r_out)));
        let nearest = sides.chain(faces).fold(f64::INFINITY, f64::min);
        let inside = s >= 0.0 && s <= self.length && rho <= self.radius_at(s);
        if inside {
            -nearest
        } else {
            nearest
        }
    }

    /// Unsigned distance from a point to the pipe surface, m: exact radially (off the sides),
    /// within a factor 1 ± κρ along the centreline (off the faces).
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        let c = self.coords(p);
        self.profile(c.s, c.rho).abs()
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

    /// Nearest pipe hit of a ray (sim world, `d` unit) with t in (EPS, t_max): the first
    /// crossing of any sweep's side or any face.
    pub fn intersect(&self, o: &Point3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<Hit> {
        if self.tops.is_empty() {
            return None;
        }
        // The pipe lies in the slab |z − z0| ≤ r_max: most rays miss it or cross it briefly.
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
        // The ray's horizontal extent within the slab: sweeps whose bounds lie outside it are
        // skipped without a sphere test.
        let (pa, pb) = (o + d * t0, o + d * t1);
        let ray_box = [
            pa.x.min(pb.x),
            pa.x.max(pb.x),
            pa.y.min(pb.y),
            pa.y.max(pb.y),
        ];
        let mut best: Option<(f64, SurfaceHit)> = None;
        let mut t_best = t1;
        for sweep in &self.sweeps {
            let [x, y] = [sweep.bound_c.x, sweep.bound_c.y];
            if x + sweep.bound_r < ray_box[0]
                || x - sweep.bound_r > ray_box[1]
                || y + sweep.bound_r < ray_box[2]
                || y - sweep.bound_r > ray_box[3]
            {
                continue;
            }
            let Some((ta, tb)) = sweep.bound_span(o, d, t0, t_best) else {
                continue;
            };
            if !sweep.chord_reached(o, d) {
                continue;
            }
            if let Some((t, s)) = sweep.side_hit(o, d, ta, tb) {
                t_best = t;
                best = Some((t, SurfaceHit::Side { top: sweep.top, s }));
            }
        }
        for (j, face) in self.faces.iter().enumerate() {
            let dn = d.dot(&face.normal);
            if dn.abs() < 1e-12 {
                continue;
            }
            let t = (face.centre - o).dot(&face.normal) / dn;
            if t <= t0 || t >= t_best {
                continue;
            }
            let rho = (o + d * t - face.centre).norm();
            if rho >= face.r_in && rho <= face.r_out {
                t_best = t;
                best = Some((t, SurfaceHit::Face(j)));
            }
        }
        let (t, surface) = best?;
        let point = o + d * t;
        let (s, material) = match surface {
            SurfaceHit::Side { top, s } => (s, self.tops[top].material),
            SurfaceHit::Face(j) => (self.faces[j].s, material::FACE),
        };
        let h = self.heading(s);
        let foot = self.axis_point(s);
        let off = point - foot;
        let mut normal = match surface {
            SurfaceHit::Side { .. } => off.try_normalize(1e-15).unwrap_or_else(Vector3::z),
            SurfaceHit::Face(_) => Vector3::new(h.cos(), h.sin(), 0.0),
        };
        if normal.dot(d) > 0.0 {
            normal = -normal;
        }
        let lateral = -off.x * h.sin() + off.y * h.cos();
        let clock = (-lateral).atan2(off.z);
        Some(Hit {
            t,
            point,
            normal,
            material,
            uv: (s, clock * self.r_section),
        })
    }
}

/// Which surface a ray met: a sweep's side (the segment `top`, at centreline arc length `s`),
/// or a face.
#[derive(Debug, Clone, Copy)]
enum SurfaceHit {
    Side { top: usize, s: f64 },
    Face(usize),
}

/// The solid tube of one segment's radius over one centreline piece: a finite cylinder on a
/// straight piece, a sector of a solid torus on an arc. The pipe is their union, and a ray's
/// first entry into the union is the first crossing of a side or a face: any other crossing
/// (a sweep's end disc inside its neighbour) comes after the ray has entered the neighbour.
#[derive(Debug, Clone)]
struct Sweep {
    shape: SweepShape,
    /// Index of the segment in `tops`.
    top: usize,
    s0: f64,
    s1: f64,
    r: f64,
    /// Every point of the sweep lies within `bound_r` of `bound_c` (the centreline's middle
    /// point: half the arc length, plus the radius).
    bound_c: Point3<f64>,
    bound_r: f64,
    /// The centreline's chord from its s0 point, and how far from that chord the sweep
    /// reaches (the radius plus the arc's sagitta).
    chord_a: Point3<f64>,
    chord: Vector3<f64>,
    reach: f64,
}

impl Sweep {
    /// Whether the ray's line passes within `reach` of the chord: a line misses the sweep
    /// otherwise, so the quartic is only solved for rays that can meet the tube.
    fn chord_reached(&self, o: &Point3<f64>, d: &Vector3<f64>) -> bool {
        let w = self.chord_a - o;
        let w_perp = w - d * w.dot(d);
        let e_perp = self.chord - d * self.chord.dot(d);
        let e2 = e_perp.norm_squared();
        let u = if e2 > 0.0 {
            (-w_perp.dot(&e_perp) / e2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (w_perp + e_perp * u).norm_squared() <= self.reach * self.reach
    }

    /// The part of (t0, t1) the ray spends within the bounding sphere, if any.
    fn bound_span(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        t0: f64,
        t1: f64,
    ) -> Option<(f64, f64)> {
        let w = self.bound_c - o;
        let along = w.dot(d);
        let miss2 = w.norm_squared() - along * along;
        let r2 = self.bound_r * self.bound_r;
        if miss2 > r2 {
            return None;
        }
        let half = (r2 - miss2).sqrt();
        let (ta, tb) = (t0.max(along - half), t1.min(along + half));
        (ta < tb).then_some((ta, tb))
    }

    /// The first crossing of the sweep's side with t in (t0, t1), and its arc length.
    fn side_hit(&self, o: &Point3<f64>, d: &Vector3<f64>, t0: f64, t1: f64) -> Option<(f64, f64)> {
        match self.shape {
            SweepShape::Cylinder { start, along } => {
                // In the frame of the axis (x along it), the straight pipe's cylinder roots.
                let side = Vector3::new(-along.y, along.x, 0.0);
                let w = o - start;
                let (wh, dh) = (w.dot(&along), d.dot(&along));
                let local_o = Vector3::new(wh, w.dot(&side), w.z);
                let local_d = Vector3::new(dh, d.dot(&side), d.z);
                let (ra, rb) = cylinder_roots(&local_o, &local_d, self.r)?;
                [ra.min(rb), ra.max(rb)].into_iter().find_map(|t| {
                    let u = wh + t * dh;
                    (t > t0 && t < t1 && u >= 0.0 && u <= self.s1 - self.s0)
                        .then_some((t, self.s0 + u))
                })
            }
            SweepShape::Torus {
                centre,
                big_r,
                radial0,
                turn_sign,
            } => {
                let rel = o - centre;
                // τ = t + b measures from the ray's point nearest the torus centre, m: there
                // F(τ) = (|p|² + R² − r²)² − 4R²(px² + py²) has no cubic term.
                let b = rel.dot(d);
                let m = rel - d * b;
                let aa = m.norm_squared() + big_r * big_r - self.r * self.r;
                let four_r2 = 4.0 * big_r * big_r;
                let c2 = 2.0 * aa - four_r2 * (d.x * d.x + d.y * d.y);
                let c1 = -2.0 * four_r2 * (m.x * d.x + m.y * d.y);
                let c0 = aa * aa - four_r2 * (m.x * m.x + m.y * m.y);
                // The torus lies within R + r of its centre, so every root does.
                let bound = big_r + self.r + 1e-3;
                let (roots, n) =
                    quartic_roots(c2, c1, c0, (t0 + b).max(-bound), (t1 + b).min(bound));
                let span = (self.s1 - self.s0) / big_r;
                roots[..n].iter().find_map(|&tau| {
                    let t = tau - b;
                    let p = rel + d * t;
                    // Angle turned from the sector's first radius, in the centreline's sense.
                    let turn = turn_sign
                        * (radial0[0] * p.y - radial0[1] * p.x)
                            .atan2(radial0[0] * p.x + radial0[1] * p.y);
                    let turn = if turn < -1e-12 {
                        turn + std::f64::consts::TAU
                    } else {
                        turn.max(0.0)
                    };
                    (turn <= span + 1e-12).then(|| (t, (self.s0 + turn * big_r).min(self.s1)))
                })
            }
        }
    }
}

/// A sweep's centreline piece, in the form its ray test needs.
#[derive(Debug, Clone)]
enum SweepShape {
    /// A straight piece from `start` (its s0 point) along the unit `along`.
    Cylinder {
        start: Point3<f64>,
        along: Vector3<f64>,
    },
    /// An arc about the vertical axis through `centre` of radius `big_r`, starting along the
    /// horizontal unit `radial0` from it and turning by `turn_sign` (±1, counter-clockwise +).
    Torus {
        centre: Point3<f64>,
        big_r: f64,
        radial0: [f64; 2],
        turn_sign: f64,
    },
}

impl SweepShape {
    fn of(piece: &Piece, s0: f64, z0: f64) -> SweepShape {
        let a = piece.point(s0);
        let h = piece.heading(s0);
        if piece.k == 0.0 {
            return SweepShape::Cylinder {
                start: Point3::new(a[0], a[1], z0),
                along: Vector3::new(h.cos(), h.sin(), 0.0),
            };
        }
        let c = piece.centre();
        let big_r = 1.0 / piece.k.abs();
        SweepShape::Torus {
            centre: Point3::new(c[0], c[1], z0),
            big_r,
            radial0: [(a[0] - c[0]) / big_r, (a[1] - c[1]) / big_r],
            turn_sign: piece.k.signum(),
        }
    }
}

/// Real roots in [lo, hi], ascending, of the depressed quartic τ⁴ + c2 τ² + c1 τ + c0: each
/// bracketed between the turning points (roots of the cubic derivative) and polished by
/// safeguarded Newton. A root where the quartic only touches zero (a ray grazing the tube) is
/// found only if rounding puts the turning point's value on the far side of zero.
fn quartic_roots(c2: f64, c1: f64, c0: f64, lo: f64, hi: f64) -> ([f64; 4], usize) {
    let mut out = [0.0; 4];
    let mut n = 0;
    if lo >= hi {
        return (out, n);
    }
    let f = |x: f64| ((x * x + c2) * x + c1) * x + c0;
    let df = |x: f64| (4.0 * x * x + 2.0 * c2) * x + c1;
    let (turns, n_turns) = depressed_cubic_roots(0.5 * c2, 0.25 * c1);
    let mut edges = [lo; 5];
    let mut n_edges = 1;
    for &c in &turns[..n_turns] {
        if c > lo && c < hi {
            edges[n_edges] = c;
            n_edges += 1;
        }
    }
    edges[n_edges] = hi;
    n_edges += 1;
    for w in edges[..n_edges].windows(2) {
        let (mut a, mut b) = (w[0], w[1]);
        let (fa, fb) = (f(a), f(b));
        if fa == 0.0 {
            out[n] = a;
            n += 1;
            continue;
        }
        if fa.signum() == fb.signum() {
            continue;
        }
        let rising = fb > fa;
        let mut x = 0.5 * (a + b);
        for _ in 0..100 {
            let fx = f(x);
            if fx == 0.0 {
                break;
            }
            if (fx > 0.0) == rising {
                b = x;
            } else {
                a = x;
            }
            let dfx = df(x);
            let newton = x - fx / dfx;
            let next = if dfx != 0.0 && newton > a && newton < b {
                newton
            } else {
                0.5 * (a + b)
            };
            if (next - x).abs() <= 1e-15 * (1.0 + x.abs()) || b - a <= 1e-15 {
                x = next;
                break;
            }
            x = next;
        }
        out[n] = x;
        n += 1;
    }
    (out, n)
}

/// Real roots, ascending, of x³ + p x + q (Cardano for one, the trigonometric form for three),
/// each polished by a Newton step.
fn depressed_cubic_roots(p: f64, q: f64) -> ([f64; 3], usize) {
    let mut out = [0.0; 3];
    let disc = 0.25 * q * q + p * p * p / 27.0;
    let n = if disc > 0.0 {
        // The larger of Cardano's two cube roots, free of cancellation; their product is −p/3.
        let w = (-0.5 * q - q.signum() * disc.sqrt()).cbrt();
        out[0] = if w != 0.0 { w - p / (3.0 * w) } else { 0.0 };
        1
    } else if p == 0.0 {
        1
    } else {
        let m = 2.0 * (-p / 3.0).sqrt();
        let arg = (3.0 * q / (p * m)).clamp(-1.0, 1.0);
        let phi = arg.acos() / 3.0;
        for (k, r) in out.iter_mut().enumerate() {
            *r = m * (phi - std::f64::consts::TAU * k as f64 / 3.0).cos();
        }
        out.sort_by(f64::total_cmp);
        3
    };
    for x in &mut out[..n] {
        let dfx = 3.0 * *x * *x + p;
        if dfx != 0.0 {
            *x -= (*x * *x * *x + p * *x + q) / dfx;
        }
    }
    (out, n)
}

fn build_chain(pieces: &[(f64, f64)], start: [f64; 2], heading: f64) -> Vec<Piece> {
    let mut chain = vec![Piece::new(f64::NEG_INFINITY, 0.0, 0.0, start, heading, 0.0)];
    let (mut s, mut p, mut h) = (0.0, start, heading);
    for &(len, k) in pieces {
        let piece = Piece::new(s, s + len, s, p, h, k);
        p = piece.point(s + len);
        h = piece.heading(s + len);
        s += len;
        chain.push(piece);
    }
    chain.push(Piece::new(s, f64::INFINITY, s, p, h, 0.0));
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
