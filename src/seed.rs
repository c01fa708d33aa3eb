//! Deterministic seed derivation.
//!
//! Every stochastic part of a run takes an explicit seed. Seeds of sub-streams
//! (training episodes, evaluation poses, negatives sampling, …) are derived from
//! one base seed and a stream name, so adding a stream never shifts another.

/// One round of the SplitMix64 finaliser: a bijective 64-bit mixer.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a hash of a stream name.
fn fnv1a(s: &str) -> u64 {
    crate::io::fnv1a(s.as_bytes())
}

/// The seed of element `index` of stream `stream` under `base`.
pub fn derive(base: u64, stream: &str, index: u64) -> u64 {
    splitmix64(splitmix64(base ^ fnv1a(stream)).wrapping_add(splitmix64(index)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_and_are_stable() {
        assert_eq!(derive(1, "train", 0), derive(1, "train", 0));
        assert_ne!(derive(1, "train", 0), derive(1, "eval", 0));
        assert_ne!(derive(1, "train", 0), derive(1, "train", 1));
        assert_ne!(derive(1, "train", 0), derive(2, "train", 0));
    }
}
