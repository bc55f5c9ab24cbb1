//! Seeded random streams.
//!
//! Every random choice in the renderer draws from a [`Rng`] keyed by `(seed, domain, index)`:
//! the pixel, the light path, the slice… So a result never depends on which thread ran first,
//! and the same scene, settings and seed give the same image at any thread count.
//! The generator is PCG32 (O'Neill 2014, XSH-RR output); keys are mixed with SplitMix64.

/// The domains of random streams, so that pixel 7 and light path 7 get different streams.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Domain {
    /// Sub-pixel positions of gather points.
    Pixel = 1,
    /// One light path of VPL generation.
    LightPath = 2,
    /// Choices while building the light tree.
    LightTree = 3,
    /// Per-slice choices of a method.
    Slice = 4,
    /// Per-row or per-gather-point choices of a method.
    Row = 5,
    /// Anything global to a method.
    Method = 6,
    /// The seed of a grid tile's streams ([`crate::tiles::tile_seed`]).
    Tile = 7,
    /// Sub-pixel positions of the emitted light's own camera samples
    /// ([`crate::scene::CameraSettings::emission_spp`]).
    Emission = 8,
}

/// A PCG32 stream.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Rng {
    /// The stream of `index` in `domain` for `seed`.
    pub fn new(seed: u64, domain: Domain, index: u64) -> Self {
        let a = splitmix64(seed ^ splitmix64(domain as u64));
        let b = splitmix64(a ^ splitmix64(index.wrapping_add(0x632b_e59b_d9b4_e019)));
        let mut rng = Rng {
            state: 0,
            inc: (splitmix64(b ^ 0xda3e_39cb_94b9_5bdb) << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(b);
        rng.next_u32();
        rng
    }

    /// The next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// A uniform float in [0, 1).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// A uniform integer in `0..n` (`n > 0`), without modulo bias (Lemire 2019).
    #[inline]
    pub fn below(&mut self, n: u32) -> u32 {
        debug_assert!(n > 0);
        let mut m = self.next_u32() as u64 * n as u64;
        if (m as u32) < n {
            let threshold = n.wrapping_neg() % n;
            while (m as u32) < threshold {
                m = self.next_u32() as u64 * n as u64;
            }
        }
        (m >> 32) as u32
    }

    /// Shuffle a slice in place (Fisher–Yates).
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i as u32 + 1) as usize;
            items.swap(i, j);
        }
    }

    /// Put a uniform random choice of `k` of `items` (all of them if there are fewer), in
    /// random order, in its first `k` places: the first `k` steps of a forward Fisher–Yates,
    /// `k` draws where a whole shuffle takes one per item.
    pub fn choose_into_front<T>(&mut self, items: &mut [T], k: usize) {
        let n = items.len();
        for i in 0..k.min(n.saturating_sub(1)) {
            let j = i + self.below((n - i) as u32) as usize;
            items.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_keyed_and_repeatable() {
        let a: Vec<u32> = {
            let mut r = Rng::new(1, Domain::Pixel, 7);
            (0..8).map(|_| r.next_u32()).collect()
        };
        let b: Vec<u32> = {
            let mut r = Rng::new(1, Domain::Pixel, 7);
            (0..8).map(|_| r.next_u32()).collect()
        };
        assert_eq!(a, b);
        let mut c = Rng::new(1, Domain::LightPath, 7);
        let mut d = Rng::new(2, Domain::Pixel, 7);
        let mut e = Rng::new(1, Domain::Pixel, 8);
        assert_ne!(a[0], c.next_u32());
        assert_ne!(a[0], d.next_u32());
        assert_ne!(a[0], e.next_u32());
    }

    #[test]
    fn uniform_moments() {
        let mut r = Rng::new(3, Domain::Method, 0);
        let n = 200_000;
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        let mut buckets = [0u32; 10];
        for _ in 0..n {
            let x = r.next_f32() as f64;
            assert!((0.0..1.0).contains(&x));
            s += x;
            s2 += x * x;
            buckets[r.below(10) as usize] += 1;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
        assert!((var - 1.0 / 12.0).abs() < 0.002, "{var}");
        for b in buckets {
            assert!(
                (b as f64 - n as f64 / 10.0).abs() < 0.03 * n as f64 / 10.0,
                "{buckets:?}"
            );
        }
    }

    #[test]
    fn the_chosen_front_is_uniform_and_loses_nothing() {
        let mut r = Rng::new(5, Domain::Slice, 0);
        let (n, k, trials) = (10usize, 3usize, 60_000usize);
        // counts[item][place]: every item should reach every front place 1/n of the time.
        let mut counts = [[0u32; 3]; 10];
        for _ in 0..trials {
            let mut items: Vec<usize> = (0..n).collect();
            r.choose_into_front(&mut items, k);
            let mut sorted = items.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..n).collect::<Vec<_>>());
            for (place, &item) in items[..k].iter().enumerate() {
                counts[item][place] += 1;
            }
        }
        let expected = trials as f64 / n as f64;
        for row in counts {
            for c in row {
                assert!((c as f64 - expected).abs() < 0.05 * expected, "{counts:?}");
            }
        }
        // Fewer items than k, and none, are left whole.
        let mut few = vec![7, 8];
        r.choose_into_front(&mut few, 5);
        few.sort_unstable();
        assert_eq!(few, [7, 8]);
        r.choose_into_front(&mut Vec::<u8>::new(), 2);
    }
}
