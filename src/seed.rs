//! seed: one `--seed` derives every random stream of a run.
//!
//! Each consumer asks for its stream by name ("collect/walk", "task/goals", "agent/actor", ...),
//! so adding a new stream never shifts the numbers an existing one draws.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// SplitMix64 finaliser: a bijective 64-bit mix with good avalanche.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of the stream called `name` under the master seed.
pub fn derive(master: u64, name: &str) -> u64 {
    // FNV-1a of the name, then mixed with the master seed.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    mix64(mix64(master) ^ h)
}

/// A ChaCha8 generator for the stream called `name` under the master seed.
pub fn rng(master: u64, name: &str) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(derive(master, name))
}

/// Parses a list of seeds: comma-separated seeds and inclusive ranges, `0-9` or `0,3,7-9`.
/// Each seed is at most `max`; the list is kept in order and may not repeat a seed.
pub fn parse_seed_list(text: &str, max: u64) -> Result<Vec<u64>, String> {
    let mut seeds: Vec<u64> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    let num = |t: &str| {
        t.trim()
            .parse::<u64>()
            .ok()
            .filter(|&s| s <= max)
            .ok_or_else(|| {
                format!("{t:?} in the seed list {text:?} is not an integer in [0, {max}]")
            })
    };
    for part in text.split(',') {
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (num(a)?, num(b)?),
            None => {
                let s = num(part)?;
                (s, s)
            }
        };
        if a > b {
            return Err(format!(
                "{part:?} in the seed list {text:?} is an empty range (write low-high)"
            ));
        }
        if seeds.len() as u64 + (b - a) >= 1_000_000 {
            return Err(format!(
                "the seed list {text:?} holds more than 1,000,000 seeds"
            ));
        }
        for s in a..=b {
            if !seen.insert(s) {
                return Err(format!("seed {s} is listed twice in {text:?}"));
            }
            seeds.push(s);
        }
    }
    Ok(seeds)
}

/// Writes seeds as [`parse_seed_list`] reads them, runs of consecutive seeds as ranges:
/// `[0, 1, 2, 5]` -> `0-2,5`.
pub fn format_seed_list(seeds: &[u64]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < seeds.len() {
        let mut j = i;
        while j + 1 < seeds.len() && seeds[j].checked_add(1) == Some(seeds[j + 1]) {
            j += 1;
        }
        parts.push(match j - i {
            0 => seeds[i].to_string(),
            _ => format!("{}-{}", seeds[i], seeds[j]),
        });
        i = j + 1;
    }
    parts.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_and_repeat() {
        assert_eq!(derive(1, "a"), derive(1, "a"));
        assert_ne!(derive(1, "a"), derive(1, "b"));
        assert_ne!(derive(1, "a"), derive(2, "a"));
    }

    #[test]
    fn seed_lists_parse_ranges_and_lists_and_format_back() {
        assert_eq!(parse_seed_list("0-4", 100).unwrap(), [0, 1, 2, 3, 4]);
        assert_eq!(parse_seed_list("7", 100).unwrap(), [7]);
        assert_eq!(parse_seed_list("3, 0,5-6", 100).unwrap(), [3, 0, 5, 6]);
        assert_eq!(format_seed_list(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
        assert_eq!(format_seed_list(&[4]), "4");
        assert_eq!(format_seed_list(&[]), "");
        for s in [
            vec![0, 1, 2, 5],
            vec![9, 3, 4],
            vec![u64::MAX - 1, u64::MAX],
        ] {
            assert_eq!(parse_seed_list(&format_seed_list(&s), u64::MAX).unwrap(), s);
        }
        for (bad, says) in [
            ("", "not an integer"),
            ("a", "not an integer"),
            ("5-2", "empty range"),
            ("1,1", "listed twice"),
            ("0-3,2", "listed twice"),
            ("101", "[0, 100]"),
            ("-1", "not an integer"),
        ] {
            let e = parse_seed_list(bad, 100).unwrap_err();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
        assert!(parse_seed_list("0-1000000", u64::MAX)
            .unwrap_err()
            .contains("more than"));
    }
}
