//! The simulator's random draws: one seeded stream per purpose, normal variates from it.
//! A leaf, so every model draws the same way.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// Independent random streams: one per purpose, so that adding a fault does not change the
/// noise of another sensor.
pub fn stream(seed: u64, a: u64, b: u64) -> rand::rngs::StdRng {
    // splitmix64 of the three words, so nearby seeds give unrelated streams.
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    rand::rngs::StdRng::seed_from_u64(z ^ (z >> 31))
}

/// Draws N(0, σ²); σ = 0 gives 0 without consuming the generator's sequence differently.
pub fn normal<R: Rng>(rng: &mut R, sigma: f64) -> f64 {
    // Normal::new fails only for a non-finite σ, which Scenario::check rejects.
    let z: f64 = Normal::new(0.0, 1.0).map(|n| n.sample(rng)).unwrap_or(0.0);
    z * sigma
}
