//! Serialisation of a flat parameter vector with a small versioned header.
//!
//! Layout (little-endian): magic `RWSP`, format version `u16`, scalar size `u8` (4 or 8), one
//! reserved byte, the number of tensors `u32`, then per tensor its name (`u16` length + UTF-8)
//! and shape (`u8` rank + `u64` dimensions); then the number of values `u64`, a checksum `u64`
//! (FNV-1a over the value bytes), and the values. Decoding checks every field against the
//! expected layout and names the first that does not match, tensor by tensor.

use super::Scalar;
use super::params::ParamLayout;
use crate::checksum::fnv1a;

const MAGIC: &[u8; 4] = b"RWSP";
const VERSION: u16 = 1;

/// Why a snapshot was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SnapshotError {
    /// Fewer bytes than the header or the values need.
    #[error("snapshot truncated: {got} bytes, need at least {need}")]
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
    /// Another network: a different number of tensors.
    #[error("snapshot has {found} tensors, this network has {expected}")]
    TensorCount {
        /// Tensors in the file.
        found: usize,
        /// Tensors expected.
        expected: usize,
    },
    /// Another network: a tensor with another name or shape.
    #[error("snapshot tensor {index} is {found}, this network expects {expected}")]
    Tensor {
        /// Position of the tensor.
        index: usize,
        /// `name [dims]` in the file.
        found: String,
        /// `name [dims]` expected.
        expected: String,
    },
    /// A header field that cannot be read (a name that is not UTF-8, a value count that
    /// disagrees with the shapes).
    #[error("snapshot header is malformed: {0}")]
    Malformed(String),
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

fn describe(name: &str, shape: &[usize]) -> String {
    format!("{name} {shape:?}")
}

/// Encodes `values` (laid out by `layout`) with the header.
///
/// # Panics
/// If `values` does not have the layout's length.
pub fn encode<T: Scalar>(layout: &ParamLayout, values: &[T]) -> Vec<u8> {
    assert_eq!(values.len(), layout.len(), "values do not match the layout");
    let mut out = Vec::with_capacity(64 + values.len() * T::BYTES);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(T::BYTES as u8);
    out.push(0);
    out.extend_from_slice(&(layout.params().len() as u32).to_le_bytes());
    for p in layout.params() {
        out.extend_from_slice(&(p.name.len() as u16).to_le_bytes());
        out.extend_from_slice(p.name.as_bytes());
        out.push(p.shape.len() as u8);
        for &d in &p.shape {
            out.extend_from_slice(&(d as u64).to_le_bytes());
        }
    }
    let mut data = Vec::with_capacity(values.len() * T::BYTES);
    for &v in values {
        v.put_le(&mut data);
    }
    out.extend_from_slice(&(values.len() as u64).to_le_bytes());
    out.extend_from_slice(&fnv1a(&data).to_le_bytes());
    out.extend_from_slice(&data);
    out
}

/// A cursor that turns running out of bytes into [`SnapshotError::Truncated`].
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], SnapshotError> {
        let need = self.at + n;
        if need > self.bytes.len() {
            return Err(SnapshotError::Truncated { got: self.bytes.len(), need });
        }
        let out = &self.bytes[self.at..need];
        self.at = need;
        Ok(out)
    }

    fn u64(&mut self) -> Result<u64, SnapshotError> {
        let mut w = [0u8; 8];
        w.copy_from_slice(self.take(8)?);
        Ok(u64::from_le_bytes(w))
    }
}

/// Decodes a snapshot of `layout`, rejecting anything else with the reason.
pub fn decode<T: Scalar>(layout: &ParamLayout, bytes: &[u8]) -> Result<Vec<T>, SnapshotError> {
    let mut r = Reader { bytes, at: 0 };
    let head = r.take(12)?;
    let mut magic = [0u8; 4];
    magic.copy_from_slice(&head[..4]);
    if &magic != MAGIC {
        return Err(SnapshotError::BadMagic { found: magic });
    }
    let version = u16::from_le_bytes([head[4], head[5]]);
    if version != VERSION {
        return Err(SnapshotError::Version { found: version });
    }
    if head[6] as usize != T::BYTES {
        return Err(SnapshotError::ScalarSize { found: head[6], expected: T::BYTES as u8 });
    }
    let count = u32::from_le_bytes([head[8], head[9], head[10], head[11]]) as usize;
    if count != layout.params().len() {
        return Err(SnapshotError::TensorCount { found: count, expected: layout.params().len() });
    }
    for (index, p) in layout.params().iter().enumerate() {
        let name_len = r.take(2)?;
        let name_len = u16::from_le_bytes([name_len[0], name_len[1]]) as usize;
        let name = std::str::from_utf8(r.take(name_len)?).map_err(|_| {
            SnapshotError::Malformed(format!("tensor {index} has a name that is not UTF-8"))
        })?;
        let rank = r.take(1)?[0] as usize;
        let mut shape = Vec::with_capacity(rank);
        for _ in 0..rank {
            shape.push(r.u64()? as usize);
        }
        if name != p.name || shape != p.shape {
            return Err(SnapshotError::Tensor {
                index,
                found: describe(name, &shape),
                expected: describe(&p.name, &p.shape),
            });
        }
    }
    let len = r.u64()?;
    if len != layout.len() as u64 {
        return Err(SnapshotError::Malformed(format!(
            "{len} values for shapes that hold {}",
            layout.len()
        )));
    }
    let checksum = r.u64()?;
    let data = r.take(layout.len() * T::BYTES)?;
    if r.at != bytes.len() {
        return Err(SnapshotError::Malformed(format!(
            "{} bytes after the values",
            bytes.len() - r.at
        )));
    }
    let computed = fnv1a(data);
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
        let last = flipped.len() - 3;
        flipped[last] ^= 0x10;
        assert!(matches!(decode::<f32>(&layout, &flipped), Err(SnapshotError::Checksum { .. })));
        let err = decode::<f32>(&layout, &bytes[..bytes.len() - 1]).unwrap_err();
        assert!(matches!(err, SnapshotError::Truncated { .. }), "{err}");
        let (other, _) = net(6);
        let err = decode::<f32>(&other, &bytes).unwrap_err();
        assert_eq!(
            err.to_string(),
            "snapshot tensor 0 is layer0.weight [5, 3], this network expects layer0.weight [6, 3]"
        );
        let deeper = Mlp::new(&[3, 5, 5, 2], Activation::Relu, Activation::Identity);
        let err = decode::<f32>(deeper.layout(), &bytes).unwrap_err();
        assert_eq!(err, SnapshotError::TensorCount { found: 4, expected: 6 });
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(decode::<f32>(&layout, &longer), Err(SnapshotError::Malformed(_))));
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
