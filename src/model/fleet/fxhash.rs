//! A fast hasher for the searches' memo keys (serving orders, laid-out lines): the
//! standard SipHash was most of the cost of a memo hit (docs/fleet.md §8). The keys are
//! the searches' own numbers, not input an adversary chooses, so a hash that resists
//! collisions by design is not needed; a collision costs a comparison, not a result.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// The multiplier of the Fx hash (rustc's).
const SEED: u64 = 0x51_7c_c1_b7_27_22_0a_95;

/// A word-at-a-time multiplicative hasher, with a final mix of all bits into the top
/// ones (which the hash table's control bytes read).
#[derive(Debug, Default, Clone, Copy)]
pub struct FxHasher {
    hash: u64,
}

impl FxHasher {
    #[inline]
    fn add(&mut self, word: u64) {
        self.hash = (self.hash.rotate_left(5) ^ word).wrapping_mul(SEED);
    }
}

impl Hasher for FxHasher {
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for c in &mut chunks {
            let mut w = [0u8; 8];
            w.copy_from_slice(c);
            self.add(u64::from_le_bytes(w));
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let mut w = [0u8; 8];
            w[..rest.len()].copy_from_slice(rest);
            self.add(u64::from_le_bytes(w) ^ ((rest.len() as u64) << 59));
        }
    }

    #[inline]
    fn write_u8(&mut self, i: u8) {
        self.add(u64::from(i));
    }

    #[inline]
    fn write_u32(&mut self, i: u32) {
        self.add(u64::from(i));
    }

    #[inline]
    fn write_u64(&mut self, i: u64) {
        self.add(i);
    }

    #[inline]
    fn write_usize(&mut self, i: usize) {
        self.add(i as u64);
    }

    #[inline]
    fn finish(&self) -> u64 {
        // MurmurHash3's finaliser.
        let mut h = self.hash;
        h ^= h >> 33;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
        h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        h ^ (h >> 33)
    }
}

/// A hash map keyed by [`FxHasher`].
pub type FxHashMap<K, V> = HashMap<K, V, BuildHasherDefault<FxHasher>>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::hash::{BuildHasher, Hash};

    fn hash_of<T: Hash>(t: &T) -> u64 {
        BuildHasherDefault::<FxHasher>::default().hash_one(t)
    }

    #[test]
    fn equal_keys_hash_alike_and_near_keys_apart() {
        let a = (3usize, vec![[1u64, 2, 3, 4, 5, 6, 7]]);
        assert_eq!(hash_of(&a), hash_of(&a.clone()));
        let b = (3usize, vec![[1u64, 2, 3, 4, 5, 6, 8]]);
        assert_ne!(hash_of(&a), hash_of(&b));
        assert_ne!(
            hash_of(&(0usize, vec![1usize, 2])),
            hash_of(&(0usize, vec![2usize, 1]))
        );
        let mut m: FxHashMap<(usize, Vec<usize>), u32> = FxHashMap::default();
        for i in 0..1000usize {
            m.insert((i % 7, vec![i, i + 1]), i as u32);
        }
        assert_eq!(m.len(), 1000);
        assert_eq!(m[&(5, vec![12, 13])], 12);
    }
}
