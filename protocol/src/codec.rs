//! The one envelope shared by radio frames and flash records:
//! `[version u8] [postcard body] [CRC-32 little-endian over everything before it]`.
//!
//! postcard is not self-describing, so the version byte comes first and is
//! checked before anything else is interpreted; the checksum is checked before
//! postcard sees a single byte of the body.

use crate::wire::{DecodeError, EncodeError};
use serde::{Serialize, de::DeserializeOwned};

/// Bytes of the trailing checksum.
pub(crate) const CHECKSUM_LEN: usize = 4;

/// Bytes of the leading version.
pub(crate) const VERSION_LEN: usize = 1;

/// CRC-32/ISO-HDLC (the zlib / Ethernet CRC): check value 0xCBF43926, so any
/// other implementation can verify our bytes. The 1 KiB table is built at
/// compile time and lives in flash.
static CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// The checksum of `bytes`.
pub(crate) fn checksum(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}

/// Writes `[version] [postcard(value)] [crc]` into `buf`; returns the length.
pub(crate) fn seal<T: Serialize>(version: u8, value: &T, buf: &mut [u8]) -> Result<usize, EncodeError> {
    let (head, rest) = buf.split_first_mut().ok_or(EncodeError::BufferTooSmall)?;
    *head = version;
    let body_len = postcard::to_slice(value, rest)
        .map_err(|_| EncodeError::BufferTooSmall)?
        .len();
    let sealed_len = VERSION_LEN + body_len;
    let (covered, tail) = buf
        .split_at_mut_checked(sealed_len)
        .ok_or(EncodeError::BufferTooSmall)?;
    let crc_slot = tail.get_mut(..CHECKSUM_LEN).ok_or(EncodeError::BufferTooSmall)?;
    crc_slot.copy_from_slice(&checksum(covered).to_le_bytes());
    Ok(sealed_len + CHECKSUM_LEN)
}

/// Checks version and checksum of `bytes` and decodes the body, which must
/// use every byte between the version and the checksum.
pub(crate) fn open<T: DeserializeOwned>(version: u8, bytes: &[u8]) -> Result<T, DecodeError> {
    if bytes.len() < VERSION_LEN + CHECKSUM_LEN {
        return Err(DecodeError::TooShort);
    }
    let crc_at = bytes.len().saturating_sub(CHECKSUM_LEN);
    let (covered, crc_bytes) = bytes.split_at_checked(crc_at).ok_or(DecodeError::TooShort)?;
    let (&found_version, body) = covered.split_first().ok_or(DecodeError::TooShort)?;
    // Version first: a future version may change the checksum or the layout.
    if found_version != version {
        return Err(DecodeError::WrongVersion(found_version));
    }
    let expected = u32::from_le_bytes(crc_bytes.try_into().map_err(|_| DecodeError::TooShort)?);
    if checksum(covered) != expected {
        return Err(DecodeError::BadChecksum);
    }
    let (value, unused) = postcard::take_from_bytes::<T>(body).map_err(|_| DecodeError::Malformed)?;
    if !unused.is_empty() {
        return Err(DecodeError::TrailingBytes);
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_checksum_is_crc32_iso_hdlc() {
        assert_eq!(checksum(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn test_seal_reports_small_buffer() {
        let mut buf = [0u8; 5];
        assert_eq!(seal(1, &7u8, &mut buf), Err(EncodeError::BufferTooSmall));
        assert_eq!(seal(1, &7u8, &mut []), Err(EncodeError::BufferTooSmall));
        let mut buf = [0u8; 6];
        assert_eq!(seal(1, &7u8, &mut buf), Ok(6));
        assert_eq!(open::<u8>(1, &buf), Ok(7));
    }

    #[test]
    fn test_open_an_empty_body_is_malformed_and_shorter_is_too_short() {
        // Version and a valid checksum over it, and no body: long enough to
        // be checked, so the verdict is the body's, not the length's.
        let mut frame = [1u8, 0, 0, 0, 0];
        let crc = checksum(&frame[..1]).to_le_bytes();
        frame[1..].copy_from_slice(&crc);
        assert_eq!(open::<u8>(1, &frame), Err(DecodeError::Malformed));
        for len in 0..frame.len() {
            assert_eq!(open::<u8>(1, &frame[..len]), Err(DecodeError::TooShort), "{len} bytes");
        }
    }
}
