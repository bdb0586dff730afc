//! Bit-exact packing of integers and f64 values into `[f32]` payloads: each 32-bit word is
//! carried as the f32 with those bits. Nothing on the way does arithmetic on a payload, so
//! every bit arrives (x86-64 moves keep even NaN payloads).

/// Appends words to a payload.
pub struct WordWriter<'a> {
    out: &'a mut Vec<f32>,
}

impl<'a> WordWriter<'a> {
    /// Appends to `out`.
    pub fn new(out: &'a mut Vec<f32>) -> Self {
        Self { out }
    }

    /// f32 values as they are.
    pub fn f32s(&mut self, values: &[f32]) {
        self.out.extend_from_slice(values);
    }

    /// A u32 in one word.
    pub fn u32(&mut self, value: u32) {
        self.out.push(f32::from_bits(value));
    }

    /// A u64 in two words, low half first.
    pub fn u64(&mut self, value: u64) {
        self.u32(value as u32);
        self.u32((value >> 32) as u32);
    }

    /// f64 values, two words each.
    pub fn f64s(&mut self, values: &[f64]) {
        values.iter().for_each(|v| self.u64(v.to_bits()));
    }
}

/// Why a payload could not be unpacked.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The payload ended early.
    #[error("{what}: the payload ends after {have} words, {need} are needed")]
    Short {
        /// What was being read.
        what: &'static str,
        /// Words needed.
        need: usize,
        /// Words present.
        have: usize,
    },
    /// Words left over: a payload of another layout.
    #[error("{what}: {left} words left over after the last field (a peer of another layout?)")]
    Trailing {
        /// What was being read.
        what: &'static str,
        /// Words left.
        left: usize,
    },
    /// A field that does not fit this run.
    #[error("{what}: {reason}")]
    Mismatch {
        /// What was being read.
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Reads words off a payload, front to back.
pub struct WordReader<'a> {
    words: &'a [f32],
    at: usize,
    what: &'static str,
}

impl<'a> WordReader<'a> {
    /// Reads `words`, a payload of `what` (named in errors).
    pub fn new(words: &'a [f32], what: &'static str) -> Self {
        Self { words, at: 0, what }
    }

    /// The next `n` f32 values.
    ///
    /// # Errors
    /// [`DecodeError::Short`] if fewer are left.
    pub fn f32s(&mut self, n: usize) -> Result<&'a [f32], DecodeError> {
        let end = self.at + n;
        if end > self.words.len() {
            return Err(DecodeError::Short { what: self.what, need: end, have: self.words.len() });
        }
        let out = &self.words[self.at..end];
        self.at = end;
        Ok(out)
    }

    /// The next u32.
    ///
    /// # Errors
    /// [`DecodeError::Short`] at the end.
    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(self.f32s(1)?[0].to_bits())
    }

    /// The next u64.
    ///
    /// # Errors
    /// [`DecodeError::Short`] at the end.
    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        let w = self.f32s(2)?;
        Ok(u64::from(w[0].to_bits()) | (u64::from(w[1].to_bits()) << 32))
    }

    /// The next `n` f64 values into `out` (replacing its contents).
    ///
    /// # Errors
    /// [`DecodeError::Short`] if fewer are left.
    pub fn f64s_into(&mut self, n: usize, out: &mut Vec<f64>) -> Result<(), DecodeError> {
        let w = self.f32s(2 * n)?;
        out.clear();
        out.extend(w.chunks_exact(2).map(|p| {
            f64::from_bits(u64::from(p[0].to_bits()) | (u64::from(p[1].to_bits()) << 32))
        }));
        Ok(())
    }

    /// A mismatch error naming what is read.
    pub fn mismatch(&self, reason: String) -> DecodeError {
        DecodeError::Mismatch { what: self.what, reason }
    }

    /// Checks that every word was read.
    ///
    /// # Errors
    /// [`DecodeError::Trailing`] otherwise.
    pub fn finish(self) -> Result<(), DecodeError> {
        match self.words.len() - self.at {
            0 => Ok(()),
            left => Err(DecodeError::Trailing { what: self.what, left }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bit_survives_including_nan_payloads() {
        let ints = [0u64, 1, u64::MAX, 0x7FC0_0001_FF80_0001];
        let floats =
            [0.1f64, -0.0, f64::NAN, f64::from_bits(0x7FF0_0000_0000_0001), f64::MIN_POSITIVE];
        let mut payload = Vec::new();
        let mut w = WordWriter::new(&mut payload);
        ints.iter().for_each(|&i| w.u64(i));
        w.f64s(&floats);
        w.u32(0x7F80_0001);
        // Through a copy, as shared memory carries it.
        let carried = payload.clone();
        let mut r = WordReader::new(&carried, "test");
        for &i in &ints {
            assert_eq!(r.u64().unwrap(), i);
        }
        let mut back = Vec::new();
        r.f64s_into(floats.len(), &mut back).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&floats));
        assert_eq!(r.u32().unwrap(), 0x7F80_0001);
        r.finish().unwrap();
    }

    #[test]
    fn short_and_trailing_payloads_are_named() {
        let payload = [0.0f32; 3];
        let mut r = WordReader::new(&payload, "critic snapshot");
        assert_eq!(r.f32s(2).unwrap().len(), 2);
        let err = r.u64().unwrap_err();
        assert_eq!(err, DecodeError::Short { what: "critic snapshot", need: 4, have: 3 });
        let r = WordReader::new(&payload, "weights");
        assert!(r.finish().unwrap_err().to_string().contains("3 words left over"));
    }
}
