//! Deterministic randomness: seeded generator streams and hash-based value noise. Only integer
//! hashing and basic float arithmetic, so the same seed gives the same bytes on every platform.
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Independent generator streams of one run.
pub mod stream {
    pub const IMU: u64 = 1;
    pub const DVL: u64 = 2;
    pub const SERVO: u64 = 3;
    pub const CAMERA_TIMING: u64 = 4;
    pub const FRAME: u64 = 5;
    pub const SCENE: u64 = 6;
    pub const MOTION: u64 = 7;
    /// Calibration views: board poses and lighting, sensor noise, subsample jitter.
    pub const CALIB_POSE: u64 = 8;
    pub const CALIB_NOISE: u64 = 9;
    pub const CALIB_JITTER: u64 = 10;
    /// Variable speed: the fluctuation's periods, phases and amplitudes.
    pub const SPEED: u64 = 11;
    /// DVL outage windows.
    pub const DVL_OUTAGE: u64 = 12;
    /// The calibration session's servo readings (angles.csv, laser_session.mcap).
    pub const CALIB_SERVO: u64 = 13;
}

pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

pub fn mix(a: u64, b: u64) -> u64 {
    splitmix64(a ^ splitmix64(b))
}

/// The generator for stream `stream`, item `index` of a run seeded with `seed`.
pub fn rng_for(seed: u64, stream: u64, index: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix(mix(seed, stream), index))
}

#[inline]
fn lattice(seed: u64, ix: i64, iy: i64) -> f64 {
    // One multiply-xorshift round: plenty for texture, and far cheaper than splitmix chains.
    let mut h = seed
        ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h = (h ^ (h >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    // 53 random bits → [-1, 1).
    (h >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

/// `floor` without the libm call (inputs are far inside the i64 range).
#[inline]
pub fn fast_floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

#[inline]
fn quintic(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Smooth value noise in [-1, 1] with unit lattice spacing.
#[inline]
pub fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let fx = fast_floor(x);
    let fy = fast_floor(y);
    let (ix, iy) = (fx as i64, fy as i64);
    let (tx, ty) = (quintic(x - fx), quintic(y - fy));
    let a = lattice(seed, ix, iy);
    let b = lattice(seed, ix + 1, iy);
    let c = lattice(seed, ix, iy + 1);
    let d = lattice(seed, ix + 1, iy + 1);
    let ab = a + (b - a) * tx;
    let cd = c + (d - c) * tx;
    ab + (cd - ab) * ty
}

/// A seeded 256×256 lattice of values in [-1, 1] for texture: table lookups instead of hashing
/// keep texturing cheap. Each octave and material reads the table at its own offset, so the
/// sum has no visible period at the scales the camera sees.
#[derive(Debug, Clone)]
pub struct NoiseTable {
    v: Vec<f32>,
}

const TABLE: usize = 256;

impl NoiseTable {
    pub fn new(seed: u64) -> NoiseTable {
        let v = (0..TABLE * TABLE)
            .map(|i| {
                let h = splitmix64(seed ^ splitmix64(i as u64));
                ((h >> 40) as f64 * (2.0 / (1u64 << 24) as f64) - 1.0) as f32
            })
            .collect();
        NoiseTable { v }
    }

    #[inline]
    fn at(&self, ix: i64, iy: i64) -> f64 {
        let i = (ix as usize) & (TABLE - 1);
        let j = (iy as usize) & (TABLE - 1);
        self.v.get(j * TABLE + i).copied().unwrap_or(0.0) as f64
    }

    /// Smooth value noise with unit lattice spacing; `offset` selects an independent layer.
    #[inline]
    pub fn value_noise(&self, x: f64, y: f64, offset: (i64, i64)) -> f64 {
        let fx = fast_floor(x);
        let fy = fast_floor(y);
        let (ix, iy) = (fx as i64 + offset.0, fy as i64 + offset.1);
        let (tx, ty) = (quintic(x - fx), quintic(y - fy));
        let a = self.at(ix, iy);
        let b = self.at(ix + 1, iy);
        let c = self.at(ix, iy + 1);
        let d = self.at(ix + 1, iy + 1);
        let ab = a + (b - a) * tx;
        let cd = c + (d - c) * tx;
        ab + (cd - ab) * ty
    }

    /// Band-limited multi-octave texture ([wavelength m, amplitude] per octave): octaves whose
    /// wavelength is under about two footprints fade out, so a coarse pixel sees the local mean
    /// instead of aliased grain.
    pub fn fbm(&self, layer: u64, x: f64, y: f64, octaves: &[[f64; 2]], footprint: f64) -> f64 {
        let mut sum = 0.0;
        for (k, o) in octaves.iter().enumerate() {
            let (lambda, amp) = (o[0], o[1]);
            let w = (lambda / (2.0 * footprint) - 1.0).clamp(0.0, 1.0);
            if w <= 0.0 {
                continue;
            }
            let h = splitmix64(layer * 64 + k as u64);
            let off = ((h & 0xFF) as i64, ((h >> 8) & 0xFF) as i64);
            // Rotate each octave's lattice a little so the octaves' grids do not line up.
            let (ca, sa) = ROT[k % ROT.len()];
            let (u, v) = ((ca * x - sa * y) / lambda, (sa * x + ca * y) / lambda);
            sum += w * amp * self.value_noise(u, v, off);
        }
        sum
    }
}

/// (cos, sin) of a few unrelated angles.
const ROT: [(f64, f64); 6] = [
    (1.0, 0.0),
    (0.819_152_044_288_991_8, 0.573_576_436_351_046),
    (0.275_637_355_816_999_2, 0.961_261_695_938_318_9),
    (-0.422_618_261_740_699_4, 0.906_307_787_036_649_9),
    (0.939_692_620_785_908_4, -0.342_020_143_325_668_7),
    (0.544_639_035_015_027_1, -0.838_670_567_945_424),
];

/// Abramowitz–Stegun 7.1.26 (|error| < 1.5e-7), enough for a scattering integral.
pub fn erf(x: f64) -> f64 {
    let s = x.signum();
    let x = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    s * y
}
