//! Seeded byte mutations of valid files: the classic stages of mutation fuzzers (bit flips,
//! interesting values, arithmetic on integers, block deletion, duplication and splicing,
//! truncation), stacked a few at a time.

use rand::Rng;

/// Values that break length fields and counts most often (little-endian 4- and 8-byte forms
/// are written too).
const INTERESTING: [i64; 14] = [
    0,
    1,
    -1,
    2,
    16,
    127,
    128,
    255,
    256,
    65535,
    i32::MAX as i64,
    i32::MIN as i64,
    u32::MAX as i64,
    i64::MAX,
];

/// A mutated copy of `seed`, drawn with `rng`; `other` is a second seed to splice from.
pub fn mutate(seed: &[u8], other: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut v = seed.to_vec();
    let rounds = 1 + rng.random_range(0..4u32).pow(2) / 3;
    for _ in 0..rounds {
        let n = v.len();
        match rng.random_range(0..10u32) {
            0 | 1 if n > 0 => {
                let i = rng.random_range(0..n);
                v[i] ^= 1 << rng.random_range(0..8);
            }
            2 if n > 0 => {
                let i = rng.random_range(0..n);
                v[i] = rng.random();
            }
            3 if n > 0 => {
                let i = rng.random_range(0..n);
                let x = INTERESTING[rng.random_range(0..INTERESTING.len())];
                let width = [1usize, 2, 4, 8][rng.random_range(0..4)];
                let bytes = x.to_le_bytes();
                let w = width.min(n - i);
                v[i..i + w].copy_from_slice(&bytes[..w]);
            }
            4 if n > 0 => {
                // Arithmetic on a little-endian u32.
                let i = rng.random_range(0..n);
                if i + 4 <= n {
                    let x = u32::from_le_bytes(v[i..i + 4].try_into().expect("4 bytes"));
                    let d = rng.random_range(1..=35u32);
                    let y = if rng.random() {
                        x.wrapping_add(d)
                    } else {
                        x.wrapping_sub(d)
                    };
                    v[i..i + 4].copy_from_slice(&y.to_le_bytes());
                }
            }
            5 if n > 1 => {
                let a = rng.random_range(0..n);
                let len = rng.random_range(1..=(n - a).min(64));
                v.drain(a..a + len);
            }
            6 if n > 0 => {
                let a = rng.random_range(0..n);
                let len = rng.random_range(1..=(n - a).min(64));
                let block: Vec<u8> = v[a..a + len].to_vec();
                let at = rng.random_range(0..=n);
                v.splice(at..at, block);
            }
            7 if n > 0 => {
                v.truncate(rng.random_range(0..n));
            }
            8 if !other.is_empty() && n > 0 => {
                let a = rng.random_range(0..other.len());
                let len = rng.random_range(1..=(other.len() - a).min(256));
                let at = rng.random_range(0..n);
                let end = (at + len).min(n);
                v.splice(at..end, other[a..a + len].iter().copied());
            }
            _ => {
                // Insert random bytes.
                let at = rng.random_range(0..=n);
                let len = rng.random_range(1..=16);
                let bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
                v.splice(at..at, bytes);
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn mutations_are_seeded_and_change_the_input() {
        let seed = b"the quick brown fox jumps over the lazy dog".to_vec();
        let run = |s| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s);
            (0..100)
                .map(|_| mutate(&seed, b"xyz", &mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert!(run(1).iter().filter(|m| **m != seed).count() > 90);
    }
}
