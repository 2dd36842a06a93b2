//! The simulator's seeded generator: xoshiro256++ (Blackman & Vigna) seeded
//! through SplitMix64, one independent stream per (seed, stream) pair.

/// xoshiro256++.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A 64-bit hash of a few integers (SplitMix64 finaliser chain): the frozen
/// random fields of the world (net knots, fouling patches).
pub fn hash3(seed: u64, a: i64, b: i64) -> u64 {
    let mut x = seed ^ 0x243F_6A88_85A3_08D3;
    let _ = splitmix64(&mut x);
    x ^= (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let _ = splitmix64(&mut x);
    x ^= (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    splitmix64(&mut x)
}

/// Uniform in [0, 1) from the top 53 bits of a hash.
pub fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

impl Rng {
    /// The stream `stream` of `seed`.
    pub fn new(seed: u64, stream: u64) -> Rng {
        let mut x = seed ^ 0x6E65_7469_6E73_7063; // "netinspc"
        let a = splitmix64(&mut x);
        let mut y = stream.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ a;
        let mut s = [0u64; 4];
        for v in &mut s {
            *v = splitmix64(&mut y);
        }
        if s == [0; 4] {
            s[0] = 1;
        }
        Rng { s }
    }

    /// Next 64 random bits.
    #[inline(always)]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = (s[0].wrapping_add(s[3])).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in (0, 1].
    pub fn uniform_open0(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * unit(self.next_u64())
    }

    /// Exponential with mean 1.
    pub fn exp1(&mut self) -> f64 {
        -self.uniform_open0().ln()
    }

    /// A count with mean `mean`: Poisson by inversion for small means, the
    /// normal approximation above 30.
    pub fn poisson(&mut self, mean: f64) -> u32 {
        if mean <= 0.0 {
            return 0;
        }
        if mean > 30.0 {
            let u1 = self.uniform_open0();
            let u2 = self.uniform_open0();
            let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            return (mean + mean.sqrt() * g).round().max(0.0) as u32;
        }
        let l = (-mean).exp();
        let mut k = 0u32;
        let mut p = 1.0;
        loop {
            p *= self.uniform_open0();
            if p <= l {
                return k;
            }
            k += 1;
        }
    }
}
