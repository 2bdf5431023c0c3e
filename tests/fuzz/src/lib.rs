#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod backends;
pub mod targets;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

/// One decoder under test.
#[derive(Debug, Clone, Copy)]
pub struct Target {
    /// Name on the command line.
    pub name: &'static str,
    /// Feeds one input to the decoder; must return (an error is fine) for every input.
    pub run: fn(&[u8]),
    /// Real samples the mutations start from.
    pub seeds: fn() -> Vec<Vec<u8>>,
}

/// What a run found.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// Inputs run.
    pub cases: u64,
    /// Inputs that panicked (at most [`MAX_CRASHES`] kept), with the panic message.
    pub crashes: Vec<(Vec<u8>, String)>,
}

/// Crashing inputs kept per run.
pub const MAX_CRASHES: usize = 16;

/// Inputs are capped at this size (the largest seed, an episode file, is far smaller).
const MAX_INPUT: usize = 1 << 20;

/// splitmix64: small, seeded, reproducible.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator started from `seed`.
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// A number in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }
}

const INTERESTING: [u8; 10] = [0, 1, 0x7f, 0x80, 0xff, 0xfe, 0x20, 0x0a, b'"', b'='];

/// One mutation of `data`, in place; `other` is another sample for splices.
fn mutate_once(rng: &mut Rng, data: &mut Vec<u8>, other: &[u8]) {
    let len = data.len();
    match rng.below(10) {
        0 if len > 0 => {
            let i = rng.below(len);
            data[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            data[i] = rng.next_u64() as u8;
        }
        2 if len > 0 => {
            let i = rng.below(len);
            data[i] = INTERESTING[rng.below(INTERESTING.len())];
        }
        3 => {
            let i = rng.below(len + 1);
            let n = 1 + rng.below(8);
            for _ in 0..n {
                data.insert(i, rng.next_u64() as u8);
            }
        }
        4 if len > 0 => {
            let i = rng.below(len);
            let n = 1 + rng.below((len - i).min(64));
            data.drain(i..i + n);
        }
        5 if len > 0 => {
            // Duplicate a run (lengths and counts that disagree with their data).
            let i = rng.below(len);
            let n = 1 + rng.below((len - i).min(64));
            let run: Vec<u8> = data[i..i + n].to_vec();
            let at = rng.below(len + 1);
            data.splice(at..at, run);
        }
        6 if len > 0 => data.truncate(rng.below(len)),
        7 if !other.is_empty() => {
            // Splice: the head of this sample, the tail of another.
            let cut = rng.below(len + 1);
            let from = rng.below(other.len());
            data.truncate(cut);
            data.extend_from_slice(&other[from..]);
        }
        8 if len >= 4 => {
            // A 16- or 32-bit field set to an extreme, either byte order.
            let i = rng.below(len - 3);
            let v: u32 = match rng.below(4) {
                0 => 0,
                1 => u32::MAX,
                2 => 0x8000_0000,
                _ => rng.next_u64() as u32 & 0xffff,
            };
            let bytes = if rng.below(2) == 0 {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            };
            let w = if rng.below(2) == 0 { 2 } else { 4 };
            data[i..i + w].copy_from_slice(&bytes[..w]);
        }
        _ if len > 0 => {
            // A burst of random bytes.
            let i = rng.below(len);
            let n = 1 + rng.below((len - i).min(16));
            for b in &mut data[i..i + n] {
                *b = rng.next_u64() as u8;
            }
        }
        _ => data.push(rng.next_u64() as u8),
    }
    data.truncate(MAX_INPUT);
}

/// A new input: one of the first `seeds` entries of `pool` (the real samples) half of the
/// time, any entry (an earlier mutant) otherwise, with 1 to 8 mutations stacked.
pub fn mutant(rng: &mut Rng, pool: &[Vec<u8>], seeds: usize) -> Vec<u8> {
    let base = if rng.below(2) == 0 {
        rng.below(seeds.min(pool.len()))
    } else {
        rng.below(pool.len())
    };
    let mut data = pool.get(base).cloned().unwrap_or_default();
    let other = pool.get(rng.below(pool.len())).cloned().unwrap_or_default();
    for _ in 0..1 + rng.below(8) {
        mutate_once(rng, &mut data, &other);
    }
    data
}

/// Runs `data` through `target`; the panic message if it panicked.
pub fn run_one(target: &Target, data: &[u8]) -> Option<String> {
    catch_unwind(AssertUnwindSafe(|| (target.run)(data)))
        .err()
        .map(|p| {
            p.downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "panic".into())
        })
}

/// Fuzzes `target` for `duration` or `max_cases` inputs, whichever comes first: the seeds
/// themselves first, then mutants. Reproducible for a given `seed` and case count.
pub fn fuzz(target: &Target, duration: Duration, max_cases: u64, seed: u64) -> Outcome {
    let mut rng = Rng::new(seed ^ fnv(target.name.as_bytes()));
    let seeds = (target.seeds)();
    let n_seeds = seeds.len();
    let mut pool = seeds.clone();
    let mut out = Outcome::default();
    let start = Instant::now();
    let mut queue = seeds.into_iter();
    while out.cases < max_cases && start.elapsed() < duration {
        let input = queue
            .next()
            .unwrap_or_else(|| mutant(&mut rng, &pool, n_seeds));
        out.cases += 1;
        if let Some(msg) = run_one(target, &input) {
            if out.crashes.len() < MAX_CRASHES {
                out.crashes.push((input, msg));
            }
        } else if rng.below(64) == 0 && pool.len() < 256 {
            // Without coverage feedback, an occasional survivor lets mutations stack
            // further from the seeds.
            pool.push(input);
        }
    }
    out
}

/// FNV-1a: a per-target offset of the seed, and the names of saved crashes.
pub fn fnv(s: &[u8]) -> u64 {
    s.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Silences the default panic message while fuzzing (each panic is caught and reported).
pub fn quiet_panics() {
    std::panic::set_hook(Box::new(|_| {}));
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn corpus(name: &str) -> Vec<(std::path::PathBuf, Vec<u8>)> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("regressions")
            .join(name);
        let mut v = Vec::new();
        if let Ok(rd) = std::fs::read_dir(&dir) {
            for e in rd.flatten() {
                v.push((e.path(), std::fs::read(e.path()).unwrap()));
            }
        }
        v
    }

    /// Every crash ever found (regressions/<target>/) and every seed runs without a panic.
    #[test]
    fn regressions_and_seeds_do_not_panic() {
        for t in targets::TARGETS {
            let seeds = (t.seeds)();
            assert!(!seeds.is_empty(), "{}: no seed", t.name);
            for (i, s) in seeds.iter().enumerate() {
                assert_eq!(run_one(t, s), None, "{} seed {i} panics", t.name);
            }
            for (path, data) in corpus(t.name) {
                assert_eq!(run_one(t, &data), None, "{} panics", path.display());
            }
        }
    }

    #[test]
    fn a_short_run_of_every_target_completes_its_cases() {
        for t in targets::TARGETS {
            let out = fuzz(t, Duration::from_secs(60), 50, 1);
            assert_eq!(out.cases, 50, "{}", t.name);
            assert!(
                out.crashes.is_empty(),
                "{}: {:?}",
                t.name,
                out.crashes.first().map(|c| &c.1)
            );
        }
    }

    #[test]
    fn the_engine_catches_a_panicking_decoder_and_keeps_the_input() {
        fn boom(d: &[u8]) {
            assert!(!d.starts_with(b"BO"), "found it");
        }
        let t = Target {
            name: "boom",
            run: boom,
            seeds: || vec![b"AOOM".to_vec(), b"BA".to_vec()],
        };
        quiet_panics();
        let out = fuzz(&t, Duration::from_secs(30), 20_000, 3);
        let _ = std::panic::take_hook();
        assert!(!out.crashes.is_empty(), "no crash in {} cases", out.cases);
        assert!(
            out.crashes
                .iter()
                .all(|(d, m)| d.starts_with(b"BO") && m == "found it")
        );
    }

    #[test]
    fn runs_are_reproducible_from_their_seed() {
        let pool = vec![b"hello world".to_vec(), b"0123".to_vec()];
        let a: Vec<_> = {
            let mut r = Rng::new(9);
            (0..50).map(|_| mutant(&mut r, &pool, 2)).collect()
        };
        let b: Vec<_> = {
            let mut r = Rng::new(9);
            (0..50).map(|_| mutant(&mut r, &pool, 2)).collect()
        };
        assert_eq!(a, b);
        assert!(a.iter().any(|m| m != &pool[0] && m != &pool[1]));
    }
}
