//! The one digest of the swarm crates: FNV-1a, 64 bit, over a byte stream.
//!
//! The replay folds every encoded output record into it (`crate::replay`), and
//! the host uses the same function wherever it digests a stream, so that two
//! digests of the same bytes agree on every platform. Not cryptographic: it
//! only has to notice an accidental difference.

/// Something that accepts bytes: a `Vec` on the host, a [`Digest`] or a
/// semihosting stream on the MCU.
pub trait Emit {
    /// Appends `bytes`.
    fn emit(&mut self, bytes: &[u8]);
}

impl<F: FnMut(&[u8])> Emit for F {
    fn emit(&mut self, bytes: &[u8]) {
        self(bytes)
    }
}

/// FNV-1a, 64 bit. `Digest::new()`, then [`Emit::emit`] (or [`Digest::update`])
/// the bytes, then read `.0`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Digest(pub u64);

impl Digest {
    /// The FNV-1a offset basis.
    pub const OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
    /// The FNV-1a 64-bit prime.
    pub const PRIME: u64 = 0x0000_0100_0000_01b3;

    /// The digest of no bytes.
    pub const fn new() -> Self {
        Digest(Self::OFFSET_BASIS)
    }

    /// Folds `bytes` in.
    pub fn update(mut self, bytes: &[u8]) -> Self {
        for b in bytes {
            self.0 ^= *b as u64;
            self.0 = self.0.wrapping_mul(Self::PRIME);
        }
        self
    }

    /// The digest of `bytes` alone.
    pub fn of(bytes: &[u8]) -> u64 {
        Digest::new().update(bytes).0
    }
}

impl Default for Digest {
    fn default() -> Self {
        Digest::new()
    }
}

impl Emit for Digest {
    fn emit(&mut self, bytes: &[u8]) {
        *self = self.update(bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_fnv1a_64_reference_values() {
        // The FNV reference test vectors (Noll): "" and "a" and "foobar".
        assert_eq!(Digest::of(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(Digest::of(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(Digest::of(b"foobar"), 0x8594_4171_f739_67e8);
        // Streaming equals one shot.
        let mut d = Digest::new();
        d.emit(b"foo");
        d.emit(b"bar");
        assert_eq!(d.0, Digest::of(b"foobar"));
    }
}
