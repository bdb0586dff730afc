//! The bytes of an event file: a `tensorflow.Event` in protobuf wire format, and the
//! CRC-32C of TFRecord framing.

use super::flat_row::FlatRow;

/// Serializes a `tensorflow.Event` into `out` (cleared first): `wall_time` (field 1, double),
/// `step` (2, int64), `file_version` (3, string) if given, and a `summary` (5) of one
/// `Summary.Value { tag (1), simple_value (2, float) }` per value of `row`, if it has any.
pub(super) fn encode_event(
    wall_time: f64,
    step: i64,
    file_version: Option<&str>,
    row: &FlatRow,
    out: &mut Vec<u8>,
) {
    out.clear();
    proto::fixed64(out, 1, wall_time.to_bits());
    proto::varint_field(out, 2, step as u64);
    if let Some(version) = file_version {
        proto::bytes(out, 3, version.as_bytes());
    }
    let value_len = |tag: &str| proto::bytes_len(1, tag.len()) + proto::fixed32_len(2);
    let summary_len: usize = row.values().map(|(tag, _)| proto::bytes_len(1, value_len(tag))).sum();
    if summary_len > 0 {
        proto::key(out, 5, proto::LEN);
        proto::varint(out, summary_len as u64);
        for (tag, value) in row.values() {
            proto::key(out, 1, proto::LEN);
            proto::varint(out, value_len(tag) as u64);
            proto::bytes(out, 1, tag.as_bytes());
            proto::fixed32(out, 2, value.to_bits());
        }
    }
}

/// The few protobuf wire-format pieces an `Event` needs.
mod proto {
    /// Wire type of varints.
    pub const VARINT: u8 = 0;
    /// Wire type of 64-bit fixed fields.
    pub const I64: u8 = 1;
    /// Wire type of length-delimited fields.
    pub const LEN: u8 = 2;
    /// Wire type of 32-bit fixed fields.
    pub const I32: u8 = 5;

    /// Appends `v` as a base-128 varint.
    pub fn varint(out: &mut Vec<u8>, mut v: u64) {
        while v >= 0x80 {
            out.push((v as u8) | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }

    /// The bytes of `v` as a varint.
    pub fn varint_len(v: u64) -> usize {
        (64 - (v | 1).leading_zeros() as usize).div_ceil(7)
    }

    /// Appends a field's key: its number and wire type.
    pub fn key(out: &mut Vec<u8>, field: u32, wire: u8) {
        varint(out, (u64::from(field) << 3) | u64::from(wire));
    }

    fn key_len(field: u32) -> usize {
        varint_len(u64::from(field) << 3)
    }

    /// Appends a varint field (`int64`, `uint64`, …).
    pub fn varint_field(out: &mut Vec<u8>, field: u32, v: u64) {
        key(out, field, VARINT);
        varint(out, v);
    }

    /// Appends a 64-bit fixed field (`double`).
    pub fn fixed64(out: &mut Vec<u8>, field: u32, bits: u64) {
        key(out, field, I64);
        out.extend_from_slice(&bits.to_le_bytes());
    }

    /// Appends a 32-bit fixed field (`float`).
    pub fn fixed32(out: &mut Vec<u8>, field: u32, bits: u32) {
        key(out, field, I32);
        out.extend_from_slice(&bits.to_le_bytes());
    }

    /// The encoded length of a 32-bit fixed field.
    pub fn fixed32_len(field: u32) -> usize {
        key_len(field) + 4
    }

    /// Appends a length-delimited field (`string`, `bytes`, a message).
    pub fn bytes(out: &mut Vec<u8>, field: u32, data: &[u8]) {
        key(out, field, LEN);
        varint(out, data.len() as u64);
        out.extend_from_slice(data);
    }

    /// The encoded length of a length-delimited field of `len` bytes.
    pub fn bytes_len(field: u32, len: usize) -> usize {
        key_len(field) + varint_len(len as u64) + len
    }
}

/// The CRC-32C (Castagnoli) table, reflected polynomial 0x82F63B78.
const CRC32C_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = i as u32;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0x82F6_3B78 } else { crc >> 1 };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// The CRC-32C (Castagnoli) of `data`, the checksum of TFRecord framing.
pub fn crc32c(data: &[u8]) -> u32 {
    !data
        .iter()
        .fold(!0u32, |crc, &b| CRC32C_TABLE[((crc ^ u32::from(b)) & 0xff) as usize] ^ (crc >> 8))
}

/// The masked CRC-32C that TFRecord framing stores: `((crc >> 15) | (crc << 17)) + 0xa282ead8`.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let crc = crc32c(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::tensorboard::FILE_VERSION;

    #[test]
    fn crc32c_matches_the_test_vector() {
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
        // RFC 3720 B.4: 32 bytes of zeros.
        assert_eq!(crc32c(&[0; 32]), 0x8A91_36AA);
    }

    #[test]
    fn the_mask_rotates_and_adds() {
        // ((0xE3069283 >> 15) | (0xE3069283 << 17)) + 0xa282ead8, as TensorBoard's own
        // masked_crc32c gives it.
        assert_eq!(masked_crc32c(b"123456789"), 0xC78A_B0E5);
    }

    #[test]
    fn varints_and_their_lengths() {
        for (v, bytes) in [
            (0u64, vec![0u8]),
            (1, vec![1]),
            (127, vec![0x7f]),
            (128, vec![0x80, 0x01]),
            (300, vec![0xac, 0x02]),
            (u64::MAX, vec![0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01]),
        ] {
            let mut out = Vec::new();
            proto::varint(&mut out, v);
            assert_eq!(out, bytes, "{v}");
            assert_eq!(proto::varint_len(v), bytes.len(), "{v}");
        }
    }

    #[test]
    fn events_encode_the_fields() {
        let mut row = FlatRow::default();
        assert!(row.read("s", br#"{"env_step":300,"x":0.25}"#));
        let mut out = Vec::new();
        encode_event(1.5, 300, None, &row, &mut out);
        let mut expected = vec![0x09];
        expected.extend_from_slice(&1.5f64.to_bits().to_le_bytes());
        expected.extend_from_slice(&[0x10, 0xac, 0x02]);
        // summary: two values, "s/env_step" (10 bytes) and "s/x" (3 bytes).
        let v1 = 2 + 10 + 5;
        let v2 = 2 + 3 + 5;
        expected.extend_from_slice(&[0x2a, (2 + v1 + 2 + v2) as u8]);
        expected.extend_from_slice(&[0x0a, v1 as u8, 0x0a, 10]);
        expected.extend_from_slice(b"s/env_step");
        expected.push(0x15);
        expected.extend_from_slice(&300f32.to_bits().to_le_bytes());
        expected.extend_from_slice(&[0x0a, v2 as u8, 0x0a, 3]);
        expected.extend_from_slice(b"s/x");
        expected.push(0x15);
        expected.extend_from_slice(&0.25f32.to_bits().to_le_bytes());
        assert_eq!(out, expected);

        encode_event(2.0, 0, Some(FILE_VERSION), &FlatRow::default(), &mut out);
        let mut expected = vec![0x09];
        expected.extend_from_slice(&2.0f64.to_bits().to_le_bytes());
        expected.extend_from_slice(&[0x10, 0x00, 0x1a, 13]);
        expected.extend_from_slice(FILE_VERSION.as_bytes());
        assert_eq!(out, expected);
    }
}
