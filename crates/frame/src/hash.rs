//! A small, fast, non-cryptographic hasher for the per-frame hashes and maps
//! (structure hashes, transient signatures, lookups by resource id).
//!
//! The standard `DefaultHasher` (SipHash) resists hash flooding, which
//! these keys, all made by the program itself, do not need; for many small
//! fields it costs several times more. This is the multiply-add scheme of
//! `rustc-hash` (FxHash): every step is a bijection of the state, so
//! changing one word of an input of the same length always changes the
//! hash. A collision is never trusted anyway: the plan cache confirms a
//! hash hit field by field.

use std::hash::{BuildHasherDefault, Hasher};

/// Odd multiplier of `rustc-hash` 2.
const K: u64 = 0xf135_7aea_2e62_a9c5;

/// FxHash-style [`Hasher`] (see the module docs).
#[derive(Clone, Copy, Default)]
pub(crate) struct FastHasher {
    hash: u64,
}

impl FastHasher {
    fn add(&mut self, word: u64) {
        self.hash = self.hash.wrapping_add(word).wrapping_mul(K);
    }
}

impl Hasher for FastHasher {
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for chunk in &mut chunks {
            let mut word = [0; 8];
            word.copy_from_slice(chunk);
            self.add(u64::from_le_bytes(word));
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let mut word = [0; 8];
            word[..rest.len()].copy_from_slice(rest);
            // The length tells "ab" from "ab\0".
            self.add(u64::from_le_bytes(word) ^ ((rest.len() as u64) << 59));
        }
    }

    fn write_u8(&mut self, i: u8) {
        self.add(u64::from(i));
    }

    fn write_u16(&mut self, i: u16) {
        self.add(u64::from(i));
    }

    fn write_u32(&mut self, i: u32) {
        self.add(u64::from(i));
    }

    fn write_u64(&mut self, i: u64) {
        self.add(i);
    }

    fn write_usize(&mut self, i: usize) {
        self.add(i as u64);
    }

    fn finish(&self) -> u64 {
        // The last multiply leaves the low bits weakest; hash maps use them.
        self.hash.rotate_left(26)
    }
}

/// A `HashMap` using [`FastHasher`].
pub(crate) type FastMap<K, V> = std::collections::HashMap<K, V, BuildHasherDefault<FastHasher>>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::hash::Hash;

    fn hash(v: impl Hash) -> u64 {
        let mut h = FastHasher::default();
        v.hash(&mut h);
        h.finish()
    }

    #[test]
    fn distinguishes_small_changes() {
        assert_ne!(hash("pass1"), hash("pass2"));
        assert_ne!(hash("ab"), hash("ab\0"));
        assert_ne!(hash((1u32, 2u32)), hash((2u32, 1u32)));
        assert_ne!(hash(0u64), hash(1u64));
        assert_eq!(hash("same"), hash("same"));
    }
}
