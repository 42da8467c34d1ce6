//! Every random stream of a run is derived here from the run seed, a label and an index.

use rand::SeedableRng;

/// The generator used everywhere: small, fast, serialisable, identical on every platform.
pub type Rng = rand_pcg::Pcg64;

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A seed for stream `label`/`index` of run seed `seed` (stable across versions and platforms).
pub fn derive_seed(seed: u64, label: &str, index: u64) -> u64 {
    let mut h = splitmix(seed);
    for b in label.bytes() {
        h = splitmix(h ^ u64::from(b));
    }
    splitmix(h ^ splitmix(index))
}

/// A generator for stream `label`/`index` of run seed `seed`.
pub fn stream(seed: u64, label: &str, index: u64) -> Rng {
    Rng::seed_from_u64(derive_seed(seed, label, index))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(7, "env", 3).gen();
        let b: u64 = stream(7, "env", 3).gen();
        assert_eq!(a, b);
        assert_ne!(derive_seed(7, "env", 3), derive_seed(7, "env", 4));
        assert_ne!(derive_seed(7, "env", 3), derive_seed(7, "enw", 3));
        assert_ne!(derive_seed(7, "env", 3), derive_seed(8, "env", 3));
    }
}
