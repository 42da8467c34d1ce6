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

/// Fills `out` with `hit` where a uniform draw u = `rng.gen::<f64>()` is below `p` and `miss`
/// elsewhere, one draw per entry in order: the draws and results of that loop, without its
/// branch. (rand's u is (x >> 11) 2^-53 for x = `next_u64()`; p 2^53 is exact in f64, so u < p
/// exactly when the integer x >> 11 is below its ceiling.)
pub fn bernoulli_fill(rng: &mut Rng, p: f64, hit: f32, miss: f32, out: &mut [f32]) {
    use rand::RngCore as _;
    let threshold = (p * (1u64 << 53) as f64).ceil().max(0.0) as u64;
    // The draws first, then the comparisons in a loop of their own, which vectorises: compiled
    // together, the comparison became a branch, mispredicted on about half the entries.
    let mut draws = [0u64; 64];
    for chunk in out.chunks_mut(draws.len()) {
        for x in &mut draws[..chunk.len()] {
            *x = rng.next_u64();
        }
        for (o, &x) in chunk.iter_mut().zip(&draws) {
            *o = if (x >> 11) < threshold { hit } else { miss };
        }
    }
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

    /// The fill gives the draws and results of the plain `gen::<f64>() < p` loop, and leaves
    /// the stream where that loop does.
    #[test]
    fn bernoulli_fill_is_the_plain_loop() {
        for p in [0.0, 0.1, 0.4, 0.5, 1.0 / 3.0, 1.0, 1.0 + 1e-9, -0.5] {
            let (mut ours, mut plain) = (stream(5, "fill", 0), stream(5, "fill", 0));
            let mut got = vec![0f32; 4099];
            bernoulli_fill(&mut ours, p, 0.0, 2.5, &mut got);
            let want: Vec<f32> = (0..got.len())
                .map(|_| if plain.gen::<f64>() < p { 0.0 } else { 2.5 })
                .collect();
            assert_eq!(got, want, "p {p}");
            assert_eq!(
                ours.gen::<u64>(),
                plain.gen::<u64>(),
                "p {p}: the streams moved apart"
            );
            let hits = got.iter().filter(|&&x| x == 0.0).count() as f64 / got.len() as f64;
            assert!(
                (hits - p.clamp(0.0, 1.0)).abs() < 0.03,
                "p {p}: hit rate {hits}"
            );
        }
    }
}
