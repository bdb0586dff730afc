//! Seeded random streams, one per role.
//!
//! Every random draw in rewsac comes from a stream derived from `(seed, role, id)` (docs/design.md
//! §2): each actor by its id, the model trainer, weight-meta, the learner, evaluation. The same
//! triple always gives the same stream, in one process or across processes, which is what makes
//! runs reproducible and a multi-process run comparable with the single-process reference.

use rand::SeedableRng;
use rand::rngs::StdRng;

/// Who draws from a stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Resets of an actor's task instance.
    Reset,
    /// An actor's exploration noise / random actions.
    Actor,
    /// Ensemble initialisation, bootstrap resamples, minibatches.
    ModelTrainer,
    /// Imaginary rollouts.
    Imagine,
    /// Weight-network initialisation and meta minibatches.
    WeightMeta,
    /// SAC initialisation and minibatches.
    Learner,
    /// Evaluation episodes.
    Evaluation,
    /// The meta step's imaginary sets (rollouts along real action sequences).
    MetaImagine,
    /// Diagnostic probe sets (they never feed training).
    Probe,
}

impl Role {
    fn tag(self) -> u64 {
        match self {
            Role::Reset => 1,
            Role::Actor => 2,
            Role::ModelTrainer => 3,
            Role::Imagine => 4,
            Role::WeightMeta => 5,
            Role::Learner => 6,
            Role::Evaluation => 7,
            Role::MetaImagine => 8,
            Role::Probe => 9,
        }
    }
}

/// The id of the stream from which a role draws its networks' initial parameters (SAC's, the
/// ensemble's, the weight network's): above every iteration's and fit's id, so it is drawn
/// from no other stream.
pub const INITIAL: u64 = u64::MAX;

/// SplitMix64's finaliser: a bijective mix, so distinct inputs give distinct words.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The stream of `role` number `id` in the run seeded with `seed`.
pub fn stream(seed: u64, role: Role, id: u64) -> StdRng {
    let mut key = [0u8; 32];
    let words =
        [mix(seed), mix(seed ^ mix(role.tag())), mix(id ^ mix(role.tag() << 32)), mix(seed ^ id)];
    for (chunk, word) in key.chunks_exact_mut(8).zip(words) {
        chunk.copy_from_slice(&word.to_le_bytes());
    }
    StdRng::from_seed(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    fn first(seed: u64, role: Role, id: u64) -> [u64; 4] {
        let mut r = stream(seed, role, id);
        [r.random(), r.random(), r.random(), r.random()]
    }

    #[test]
    fn same_triple_same_stream_and_any_change_another() {
        assert_eq!(first(1, Role::Actor, 0), first(1, Role::Actor, 0));
        let base = first(1, Role::Actor, 0);
        assert_ne!(base, first(2, Role::Actor, 0));
        assert_ne!(base, first(1, Role::Actor, 1));
        assert_ne!(base, first(1, Role::Learner, 0));
        assert_ne!(
            first(0, Role::Reset, 1),
            first(1, Role::Reset, 0),
            "seed and id do not commute"
        );
    }
}
