//! Counter-based random numbers: each voxel's draw depends only on the
//! seed and its index, so phantoms are identical whatever the thread count.

/// SplitMix64's finaliser: a good 64-bit mix of `seed` and `counter`.
pub fn hash(seed: u64, counter: u64) -> u64 {
    let mut z = seed ^ counter.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform in (0, 1], never 0 (so its logarithm is finite).
pub fn uniform(seed: u64, counter: u64) -> f64 {
    ((hash(seed, counter) >> 11) as f64 + 1.0) / (1u64 << 53) as f64
}

/// Two independent standard normal values (Box–Muller).
pub fn normal_pair(seed: u64, counter: u64) -> (f64, f64) {
    let u1 = uniform(seed, counter.wrapping_mul(2));
    let u2 = uniform(seed, counter.wrapping_mul(2).wrapping_add(1));
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_unit_moments() {
        let n = 200_000u64;
        let (mut sum, mut sq) = (0.0, 0.0);
        for i in 0..n {
            let (a, b) = normal_pair(7, i);
            sum += a + b;
            sq += a * a + b * b;
        }
        let mean = sum / (2 * n) as f64;
        let var = sq / (2 * n) as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.01, "{var}");
    }

    #[test]
    fn deterministic_per_seed() {
        assert_eq!(hash(1, 2), hash(1, 2));
        assert_ne!(hash(1, 2), hash(2, 2));
        assert!(uniform(3, 4) > 0.0 && uniform(3, 4) <= 1.0);
    }
}
