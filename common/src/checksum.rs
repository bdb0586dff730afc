//! The two checksums of the project, below every layer that uses them: FNV-1a over bytes
//! (snapshots, checkpoints, run tags, `[u8]` frames), and a fast four-lane hash over `f32`
//! bits (`[f32]` frames and the parameter checksums of `summary.json`).

/// FNV-1a, the checksum of snapshots and checkpoints.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xCBF2_9CE4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3))
}

/// The checksum of a payload: four interleaved multiply–xorshift lanes over its bits, so that
/// a megabyte costs tens of microseconds, not the milliseconds of a byte-serial hash.
pub fn checksum(payload: &[f32]) -> u64 {
    const K: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut lanes = [
        0x243F_6A88_85A3_08D3u64,
        0x1319_8A2E_0370_7344,
        0xA409_3822_299F_31D0,
        0x082E_FA98_EC4E_6C89,
    ];
    let mut chunks = payload.chunks_exact(8);
    for chunk in &mut chunks {
        for (lane, pair) in lanes.iter_mut().zip(chunk.chunks_exact(2)) {
            let word = u64::from(pair[0].to_bits()) | (u64::from(pair[1].to_bits()) << 32);
            *lane = (*lane ^ word).wrapping_mul(K);
            *lane ^= *lane >> 29;
        }
    }
    let mut tail = lanes[0];
    for x in chunks.remainder() {
        tail = (tail ^ u64::from(x.to_bits())).wrapping_mul(K);
        tail ^= tail >> 29;
    }
    lanes[0] = tail;
    let mut h = payload.len() as u64;
    for lane in lanes {
        h = (h.rotate_left(23) ^ lane).wrapping_mul(K);
    }
    h ^ (h >> 32)
}
