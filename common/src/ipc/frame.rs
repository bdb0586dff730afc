//! What travels on a pipeline service: a `[f32]` payload behind a `#[repr(C)]` header that
//! says what the payload is, whose run it belongs to, and a checksum of its bits.

use iceoryx2::prelude::ZeroCopySend;

pub use crate::checksum::checksum;

/// What a frame's payload holds; its number is the header's `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum Kind {
    /// An actor's real transitions of one iteration.
    Real = 1,
    /// The policy's parameters `θ_π`.
    Policy = 2,
    /// The critics' parameters `θ_q`, their targets and `log α`.
    Critic = 3,
    /// The meta step's imaginary sets (along real action sequences).
    ImaginedMeta = 4,
    /// The training rollouts of one iteration (explore policy).
    ImaginedTrain = 5,
    /// The weight network's parameters `θ_w` and its input statistics.
    Weights = 6,
    /// A process's liveness and progress (bincode).
    Heartbeat = 7,
    /// A supervisor's command (bincode).
    Control = 8,
    /// Diagnostic probe sets of one explore temperature.
    ImaginedProbe = 9,
}

impl Kind {
    /// Every kind, in number order.
    pub const ALL: [Kind; 9] = [
        Kind::Real,
        Kind::Policy,
        Kind::Critic,
        Kind::ImaginedMeta,
        Kind::ImaginedTrain,
        Kind::Weights,
        Kind::Heartbeat,
        Kind::Control,
        Kind::ImaginedProbe,
    ];

    /// The kind numbered `code`, if any.
    pub fn from_code(code: u32) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| *k as u32 == code)
    }
}

/// The header of every frame. Fixed layout (`repr(C)`, 64 bytes), so every process reads it
/// the same way; the type name is explicit so that separately compiled binaries agree on it.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rewsac::FrameHeader")]
#[repr(C)]
pub struct FrameHeader {
    /// [`Kind`] as a number.
    pub kind: u32,
    /// Who produced the frame: the actor id for `real`, 0 for the other roles.
    pub producer: u32,
    /// [`run_tag`] of the run id: a frame from another run is refused.
    pub run: u64,
    /// Version of the parameters or data (the number of updates that produced them).
    pub version: u64,
    /// Iteration of Algorithm 1 the frame belongs to.
    pub iteration: u64,
    /// Rows of the payload (transitions, sets), or 1 for a parameter vector.
    pub rows: u64,
    /// Floats per row; `rows · width` is the payload's length.
    pub width: u64,
    /// [`checksum`] of the payload.
    pub checksum: u64,
    /// Reserved, zero.
    pub reserved: u64,
}

/// A 64-bit tag of a run id, carried in every header.
pub fn run_tag(run_id: &str) -> u64 {
    crate::checksum::fnv1a(run_id.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_layout_is_fixed() {
        assert_eq!(std::mem::size_of::<FrameHeader>(), 64);
        assert_eq!(std::mem::align_of::<FrameHeader>(), 8);
    }

    #[test]
    fn kinds_round_trip_through_their_codes() {
        for kind in Kind::ALL {
            assert_eq!(Kind::from_code(kind as u32), Some(kind));
        }
        assert_eq!(Kind::from_code(0), None);
        assert_eq!(Kind::from_code(99), None);
    }

    #[test]
    fn checksum_sees_every_value_and_the_length() {
        let base: Vec<f32> = (0..37).map(|i| i as f32 * 0.25 - 3.0).collect();
        let h = checksum(&base);
        for i in 0..base.len() {
            let mut changed = base.clone();
            changed[i] = f32::from_bits(changed[i].to_bits() ^ 1);
            assert_ne!(checksum(&changed), h, "a flipped low bit of value {i} went unseen");
        }
        assert_ne!(checksum(&base[..36]), h);
        let mut swapped = base.clone();
        swapped.swap(0, 1);
        assert_ne!(checksum(&swapped), h, "a swap of two values went unseen");
        assert_ne!(checksum(&[]), checksum(&[0.0]));
        assert_eq!(checksum(&base), h);
    }
}
