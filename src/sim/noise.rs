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

/// Band-limited multi-octave texture: octaves whose wavelength is under about two footprints
/// fade out, so a coarse pixel sees the local mean instead of aliased grain.
pub fn fbm(seed: u64, x: f64, y: f64, octaves: &[[f64; 2]], footprint: f64) -> f64 {
    let mut sum = 0.0;
    for (k, o) in octaves.iter().enumerate() {
        let (lambda, amp) = (o[0], o[1]);
        let w = (lambda / (2.0 * footprint) - 1.0).clamp(0.0, 1.0);
        if w <= 0.0 {
            continue;
        }
        sum += w
            * amp
            * value_noise(
                seed.wrapping_add((k as u64).wrapping_mul(0x632B_E59B_D9B4_E019)),
                x / lambda,
                y / lambda,
            );
    }
    sum
}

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
