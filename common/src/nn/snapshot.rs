//! Serialisation of a flat parameter vector with a small versioned header.
//!
//! Layout (little-endian): magic `RWSP`, format version `u16`, scalar size `u8` (4 or 8), one
//! reserved byte, number of values `u64`, layout fingerprint `u64` (FNV-1a over every tensor's
//! name and shape), checksum `u64` (FNV-1a over the value bytes), then the values. Decoding
//! checks each field against the expected layout and names the first that does not match.

use super::Real;
use super::params::ParamLayout;

const MAGIC: &[u8; 4] = b"RWSP";
const VERSION: u16 = 1;
const HEADER: usize = 4 + 2 + 1 + 1 + 8 + 8 + 8;

/// Why a snapshot was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SnapshotError {
    /// Fewer bytes than the header or the values need.
    #[error("snapshot truncated: {got} bytes, need {need}")]
    Truncated {
        /// Bytes present.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// Not a rewsac parameter snapshot.
    #[error("not a rewsac parameter snapshot (magic {found:?}, expected \"RWSP\")")]
    BadMagic {
        /// The first four bytes.
        found: [u8; 4],
    },
    /// Written by another format version.
    #[error("snapshot format version {found}, this build reads version {VERSION}")]
    Version {
        /// Version in the file.
        found: u16,
    },
    /// f32 vs f64.
    #[error("snapshot holds {found}-byte scalars, expected {expected}-byte")]
    ScalarSize {
        /// Size in the file.
        found: u8,
        /// Size asked for.
        expected: u8,
    },
    /// Another network (different tensor names or shapes).
    #[error(
        "snapshot is of another network: {found_len} values (fingerprint {found:#018x}), expected {expected_len} values (fingerprint {expected:#018x})"
    )]
    Layout {
        /// Fingerprint in the file.
        found: u64,
        /// Fingerprint of the expected layout.
        expected: u64,
        /// Values in the file.
        found_len: u64,
        /// Values expected.
        expected_len: u64,
    },
    /// The values were altered after writing.
    #[error(
        "snapshot checksum mismatch (file {found:#018x}, values {computed:#018x}): the data is corrupted"
    )]
    Checksum {
        /// Checksum in the header.
        found: u64,
        /// Checksum of the values read.
        computed: u64,
    },
}

fn fnv1a(state: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(state, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3))
}

const FNV_OFFSET: u64 = 0xCBF2_9CE4_8422_2325;

/// The fingerprint of a layout: FNV-1a over tensor names and shapes.
pub fn fingerprint(layout: &ParamLayout) -> u64 {
    layout.params().iter().fold(FNV_OFFSET, |h, p| {
        let h = fnv1a(h, p.name.as_bytes());
        p.shape.iter().fold(fnv1a(h, &[0xFF]), |h, d| fnv1a(h, &(*d as u64).to_le_bytes()))
    })
}

/// Encodes `values` (laid out by `layout`) with the header.
///
/// # Panics
/// If `values` does not have the layout's length.
pub fn encode<T: Real>(layout: &ParamLayout, values: &[T]) -> Vec<u8> {
    assert_eq!(values.len(), layout.len(), "values do not match the layout");
    let mut data = Vec::with_capacity(values.len() * T::BYTES);
    for &v in values {
        v.put_le(&mut data);
    }
    let mut out = Vec::with_capacity(HEADER + data.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(T::BYTES as u8);
    out.push(0);
    out.extend_from_slice(&(values.len() as u64).to_le_bytes());
    out.extend_from_slice(&fingerprint(layout).to_le_bytes());
    out.extend_from_slice(&fnv1a(FNV_OFFSET, &data).to_le_bytes());
    out.extend_from_slice(&data);
    out
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

/// Decodes a snapshot of `layout`, rejecting anything else with the reason.
pub fn decode<T: Real>(layout: &ParamLayout, bytes: &[u8]) -> Result<Vec<T>, SnapshotError> {
    if bytes.len() < HEADER {
        return Err(SnapshotError::Truncated { got: bytes.len(), need: HEADER });
    }
    let mut magic = [0u8; 4];
    magic.copy_from_slice(&bytes[..4]);
    if &magic != MAGIC {
        return Err(SnapshotError::BadMagic { found: magic });
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != VERSION {
        return Err(SnapshotError::Version { found: version });
    }
    if bytes[6] as usize != T::BYTES {
        return Err(SnapshotError::ScalarSize { found: bytes[6], expected: T::BYTES as u8 });
    }
    let (len, print, checksum) = (u64_at(bytes, 8), u64_at(bytes, 16), u64_at(bytes, 24));
    let expected = fingerprint(layout);
    if print != expected || len != layout.len() as u64 {
        return Err(SnapshotError::Layout {
            found: print,
            expected,
            found_len: len,
            expected_len: layout.len() as u64,
        });
    }
    let need = HEADER + layout.len() * T::BYTES;
    if bytes.len() != need {
        return Err(SnapshotError::Truncated { got: bytes.len(), need });
    }
    let data = &bytes[HEADER..];
    let computed = fnv1a(FNV_OFFSET, data);
    if computed != checksum {
        return Err(SnapshotError::Checksum { found: checksum, computed });
    }
    Ok(data.chunks_exact(T::BYTES).map(T::get_le).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Activation, Mlp};

    fn net(hidden: usize) -> (ParamLayout, Vec<f32>) {
        let mlp = Mlp::new(&[3, hidden, 2], Activation::Relu, Activation::Identity);
        let values = (0..mlp.num_params()).map(|i| (i as f32 * 0.37).sin()).collect();
        (mlp.layout().clone(), values)
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let (layout, mut values) = net(5);
        values[3] = f32::from_bits(0x7FC0_0001); // a NaN payload survives too
        let back: Vec<f32> = decode(&layout, &encode(&layout, &values)).unwrap();
        assert!(back.iter().zip(&values).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn corrupted_or_mismatched_snapshots_are_rejected() {
        let (layout, values) = net(5);
        let bytes = encode(&layout, &values);
        let mut flipped = bytes.clone();
        flipped[HEADER + 7] ^= 0x10;
        assert!(matches!(decode::<f32>(&layout, &flipped), Err(SnapshotError::Checksum { .. })));
        let err = decode::<f32>(&layout, &bytes[..bytes.len() - 1]).unwrap_err();
        assert!(matches!(err, SnapshotError::Truncated { .. }), "{err}");
        let (other, _) = net(6);
        let err = decode::<f32>(&other, &bytes).unwrap_err();
        assert!(err.to_string().starts_with("snapshot is of another network"), "{err}");
        assert!(matches!(
            decode::<f64>(&layout, &bytes),
            Err(SnapshotError::ScalarSize { found: 4, expected: 8 })
        ));
        let mut magic = bytes.clone();
        magic[0] = b'X';
        assert!(matches!(decode::<f32>(&layout, &magic), Err(SnapshotError::BadMagic { .. })));
        let mut version = bytes;
        version[4] = 9;
        assert!(matches!(
            decode::<f32>(&layout, &version),
            Err(SnapshotError::Version { found: 9 })
        ));
    }
}
