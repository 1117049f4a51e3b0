//! numpy's default random generator, as gymnasium seeds it.
//!
//! `gymnasium.utils.seeding.np_random(seed)` builds
//! `np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))`. This
//! module reproduces that chain bit for bit:
//!
//! - [`SeedSequence`]: numpy's entropy pool (4 × u32 words, hashmix / mix) and
//!   `generate_state`;
//! - [`Pcg64`]: the 128-bit LCG with the XSL-RR output function (numpy's
//!   `PCG64`, not `PCG64DXSM`), seeded from `generate_state(4, uint64)`;
//! - [`Generator::uniform`]: `low + (high - low) * next_double`, with
//!   `next_double = (next_u64 >> 11) * 2^-53`.

/// Words in numpy's default entropy pool.
const POOL_SIZE: usize = 4;
const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;

/// numpy's `SeedSequence` (no spawn key, default pool size).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SeedSequence {
    pool: [u32; POOL_SIZE],
}

/// One step of the pool hash: mixes `value` with the running constant, which it advances.
fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut v = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    v = v.wrapping_mul(*hash_const);
    v ^ (v >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let r = MIX_MULT_L
        .wrapping_mul(x)
        .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    r ^ (r >> XSHIFT)
}

impl SeedSequence {
    /// The sequence for an integer seed, as `np.random.SeedSequence(seed)`.
    pub fn new(seed: u64) -> Self {
        Self::from_u128(u128::from(seed))
    }

    /// The sequence for a non-negative integer entropy of up to 128 bits.
    pub fn from_u128(entropy: u128) -> Self {
        // numpy splits the integer into little-endian 32-bit words, dropping
        // high zero words (0 itself is one zero word).
        let mut words = [0u32; 4];
        let mut n = 0;
        let mut e = entropy;
        if e == 0 {
            n = 1;
        }
        while e > 0 {
            words[n] = e as u32;
            e >>= 32;
            n += 1;
        }
        Self::from_words(&words[..n])
    }

    /// The sequence for an entropy already split into 32-bit words (least significant first).
    pub fn from_words(entropy: &[u32]) -> Self {
        let mut pool = [0u32; POOL_SIZE];
        let mut hash_const = INIT_A;
        for (i, p) in pool.iter_mut().enumerate() {
            *p = hashmix(entropy.get(i).copied().unwrap_or(0), &mut hash_const);
        }
        for i_src in 0..POOL_SIZE {
            for i_dst in 0..POOL_SIZE {
                if i_src != i_dst {
                    let h = hashmix(pool[i_src], &mut hash_const);
                    pool[i_dst] = mix(pool[i_dst], h);
                }
            }
        }
        for &word in entropy.iter().skip(POOL_SIZE) {
            for p in pool.iter_mut() {
                let h = hashmix(word, &mut hash_const);
                *p = mix(*p, h);
            }
        }
        SeedSequence { pool }
    }

    /// 128 bits of fresh entropy from the OS (as `SeedSequence(None)`), falling
    /// back on the clock and std's per-process hasher keys.
    pub fn from_os_entropy() -> Self {
        Self::from_u128(os_entropy())
    }

    /// The hashed entropy pool (numpy's `SeedSequence.pool`).
    pub fn pool(&self) -> [u32; POOL_SIZE] {
        self.pool
    }

    /// `generate_state(n_words, np.uint32)`.
    pub fn generate_state_u32(&self, n_words: usize) -> Vec<u32> {
        let mut hash_const = INIT_B;
        (0..n_words)
            .map(|i| {
                let mut v = self.pool[i % POOL_SIZE] ^ hash_const;
                hash_const = hash_const.wrapping_mul(MULT_B);
                v = v.wrapping_mul(hash_const);
                v ^ (v >> XSHIFT)
            })
            .collect()
    }

    /// `generate_state(n_words, np.uint64)`: pairs of u32 words, little-endian.
    pub fn generate_state_u64(&self, n_words: usize) -> Vec<u64> {
        self.generate_state_u32(2 * n_words)
            .chunks_exact(2)
            .map(|w| u64::from(w[0]) | (u64::from(w[1]) << 32))
            .collect()
    }
}

fn os_entropy() -> u128 {
    use std::io::Read;
    let mut buf = [0u8; 16];
    if let Ok(mut f) = std::fs::File::open("/dev/urandom")
        && f.read_exact(&mut buf).is_ok()
    {
        return u128::from_le_bytes(buf);
    }
    use std::hash::{BuildHasher, Hasher};
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(nanos);
    let hi = h.finish();
    h.write_u32(std::process::id());
    let lo = h.finish();
    (u128::from(hi) << 64) | u128::from(lo)
}

/// PCG's default 128-bit multiplier.
const PCG_MULT: u128 = 0x2360_ed05_1fc6_5da4_4385_df64_9fcc_f645;

/// numpy's `PCG64`: a 128-bit LCG with the XSL-RR 64-bit output.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pcg64 {
    state: u128,
    inc: u128,
}

impl Pcg64 {
    /// `np.random.PCG64(seed_seq)`: state and increment from `generate_state(4, uint64)`.
    pub fn from_seed_sequence(seq: &SeedSequence) -> Self {
        let w = seq.generate_state_u64(4);
        let seed = (u128::from(w[0]) << 64) | u128::from(w[1]);
        let inc = (u128::from(w[2]) << 64) | u128::from(w[3]);
        Self::from_state_inc(seed, inc)
    }

    /// PCG's `srandom(initstate, initseq)`.
    pub fn from_state_inc(initstate: u128, initseq: u128) -> Self {
        let mut g = Pcg64 {
            state: 0,
            inc: (initseq << 1) | 1,
        };
        g.step();
        g.state = g.state.wrapping_add(initstate);
        g.step();
        g
    }

    /// The raw `(state, inc)` pair, as numpy's `bit_generator.state` reports it.
    pub fn state_inc(&self) -> (u128, u128) {
        (self.state, self.inc)
    }

    #[inline]
    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// The next 64 random bits (numpy's `random_raw`).
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.step();
        let s = self.state;
        let rot = (s >> 122) as u32;
        (((s >> 64) as u64) ^ (s as u64)).rotate_right(rot)
    }

    /// A double in [0, 1) from the top 53 bits of the next draw.
    #[inline]
    pub fn next_double(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
}

/// `np.random.Generator` over [`Pcg64`], with the draws the classic-control tasks use.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Generator {
    bitgen: Pcg64,
}

impl Generator {
    /// `gymnasium.utils.seeding.np_random(seed)` (`None`: fresh OS entropy).
    pub fn np_random(seed: Option<u64>) -> Self {
        let seq = match seed {
            Some(s) => SeedSequence::new(s),
            None => SeedSequence::from_os_entropy(),
        };
        Generator {
            bitgen: Pcg64::from_seed_sequence(&seq),
        }
    }

    pub fn bit_generator(&mut self) -> &mut Pcg64 {
        &mut self.bitgen
    }

    /// `Generator.uniform(low, high)` for one scalar draw.
    #[inline]
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        let range = high - low;
        low + range * self.bitgen.next_double()
    }

    /// `Generator.random()`: a double in [0, 1).
    #[inline]
    pub fn random(&mut self) -> f64 {
        self.bitgen.next_double()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Reference values printed by numpy 2.4.6:
    //   ss = np.random.SeedSequence(s); ss.pool; ss.generate_state(4, np.uint64)
    //   PCG64(ss).state; PCG64(ss).random_raw(3)
    //   Generator(PCG64(ss)).uniform(-0.05, 0.05, size=(4,))

    #[test]
    fn seed_sequence_pool_matches_numpy() {
        assert_eq!(
            SeedSequence::new(0).pool(),
            [0xfe40eb07, 0x4f363a36, 0x4eb2009d, 0xc89a7aa7]
        );
        assert_eq!(
            SeedSequence::new(42).pool(),
            [0x631d3606, 0x07ae90ae, 0x6fc4be28, 0x2ced5c75]
        );
        // Two-word entropy.
        assert_eq!(
            SeedSequence::new((1 << 32) + 7).pool(),
            [0x0435442a, 0xc639718b, 0xb39472d6, 0xe0d90f98]
        );
        assert_eq!(
            SeedSequence::new(u64::MAX).pool(),
            [0xfaf3ecf4, 0xfa0f8930, 0xe9f89a67, 0x0e23d1f9]
        );
    }

    #[test]
    fn generate_state_matches_numpy() {
        assert_eq!(
            SeedSequence::new(0).generate_state_u64(4),
            vec![
                0xdb2cd7e7b0f478be,
                0xabf4641a2c71ba49,
                0x20c6ed6d9d7b8d41,
                0x2c4099de223c39d4
            ]
        );
        assert_eq!(
            SeedSequence::new(1).generate_state_u64(4),
            vec![
                0x672d8ee56d6791ff,
                0x8ae19ca14eb1072c,
                0x4915796d1322fc4a,
                0xd0cc2bdcaba049bd
            ]
        );
    }

    #[test]
    fn pcg64_state_and_raw_draws_match_numpy() {
        let mut g = Pcg64::from_seed_sequence(&SeedSequence::new(0));
        assert_eq!(
            g.state_inc(),
            (
                0x1aa1b5345996452d09585eb7a69561e3,
                0x418ddadb3af71a82588133bc447873a9
            )
        );
        assert_eq!(
            [g.next_u64(), g.next_u64(), g.next_u64()],
            [0xa30febcfd9c2825f, 0x4510bdf882d9d721, 0x0a7d3da94ecde8b8]
        );
        let mut g = Pcg64::from_seed_sequence(&SeedSequence::new(u64::MAX));
        assert_eq!(
            g.state_inc(),
            (
                0xddc419442aebde794d8b0a3b048acdb0,
                0x37762aacb3cc854f4ed623c7d18951ed
            )
        );
        assert_eq!(
            [g.next_u64(), g.next_u64(), g.next_u64()],
            [0xae163a7a8c47568f, 0xd86659f5f3382359, 0x01e52b195bc2d24a]
        );
    }

    #[test]
    fn uniform_matches_numpy() {
        let mut g = Generator::np_random(Some(42));
        let v: Vec<f64> = (0..4).map(|_| g.uniform(-0.05, 0.05)).collect();
        let want = [0.0273956, -0.00611216, 0.03585979, 0.0197368];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 5e-9, "{v:?}");
        }
    }

    #[test]
    fn unseeded_generators_differ() {
        let mut a = Generator::np_random(None);
        let mut b = Generator::np_random(None);
        assert_ne!(a.bit_generator().next_u64(), b.bit_generator().next_u64());
    }
}
