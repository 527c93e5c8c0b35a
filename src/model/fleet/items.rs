//! What a robot's time line is made of: the items it means to do in its serving order
//! ([`Item`]), which `timeline.rs` books onto the chargers, and the segments that result
//! ([`Seg`]), which the robots' plans (`robots.rs`) and costs (`cost.rs`) read; and the
//! fast hasher of the searches' memo keys made of them ([`FxHashMap`]).

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use super::result::SegmentKind;

/// One thing a robot means to do, in its serving order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Item {
    /// Drive a group at a speed, not before its release nor `planned_start_s`.
    Drive {
        /// The group's index.
        group: usize,
        /// m/s.
        speed_mps: f64,
        /// When the robot means to start it.
        planned_start_s: f64,
    },
    /// Charge up to an SOC at a C-rate.
    Charge {
        /// S̄, the SOC at the end.
        to_soc: f64,
        /// 1/h.
        c_rate: f64,
        /// When the robot means to start it.
        planned_start_s: f64,
    },
}

impl Item {
    pub(super) fn planned_start_s(&self) -> f64 {
        match *self {
            Item::Drive {
                planned_start_s, ..
            }
            | Item::Charge {
                planned_start_s, ..
            } => planned_start_s,
        }
    }
}

/// One segment of a robot's time line, with indices for its group and charger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seg {
    /// Idle, drive or charge.
    pub kind: SegmentKind,
    /// Start in s.
    pub start: f64,
    /// End in s.
    pub end: f64,
    /// SOC at the start.
    pub soc0: f64,
    /// SOC at the end.
    pub soc1: f64,
    /// The group (drive) or charger (charge) index; 0 for idle.
    pub what: usize,
    /// Speed (drive) or C-rate (charge); 0 for idle.
    pub rate: f64,
}

// The searches' memo keys are made of items' and segments' numbers (serving orders,
// laid-out lines): they hash with a fast word-at-a-time hash, since the standard
// SipHash was most of the cost of a memo hit (docs/fleet.md §8). The keys are the
// searches' own numbers, not input an adversary chooses, so a hash that resists
// collisions by design is not needed; a collision costs a comparison, not a result.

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
mod fx_tests {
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
