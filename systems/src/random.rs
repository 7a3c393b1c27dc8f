//! Counter-based randomness: the same numbers from the same keys, whatever the
//! thread count, the order of the particles or a resume.

/// SplitMix64's output function (Steele, Lea & Flood 2014): a bijective mix of the 64
/// bits of `z`, so that neighbouring keys give unrelated numbers at once.
#[inline]
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The published first outputs of SplitMix64 from the state 0 (the generator
    /// adds the golden gamma before each output).
    #[test]
    fn matches_the_reference_sequence() {
        assert_eq!(splitmix64(0), 0xe220_a839_7b1d_cdaf);
        assert_eq!(splitmix64(0x9e37_79b9_7f4a_7c15), 0x6e78_9e6a_a1b9_65f4);
    }
}
