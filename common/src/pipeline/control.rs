//! The supervisor's conversation with its processes: commands on `control`, heartbeats on
//! `heartbeat`, both bincode in `[u8]` frames (small and rare, off the hot path).

use serde::{Deserialize, Serialize, de::DeserializeOwned};

/// A supervisor's command to every process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Command {
    /// Every process has made its ports: connect them to their peers'.
    Connect,
    /// Every port is connected: begin iteration 0.
    Start,
    /// Finish the iteration in flight and exit.
    Stop,
}

/// Where a process is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ProcessState {
    /// Its ports exist.
    Ready,
    /// Its ports are connected.
    Connected,
    /// Iterating.
    Running,
    /// Finished the run and wrote its results.
    Done,
}

/// A process's liveness and progress, sent on state changes and about twice a second.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Heartbeat {
    /// `actor-<id>`, `model-trainer`, `weight-meta` or `learner`.
    pub process: String,
    /// Its state.
    pub state: ProcessState,
    /// Iterations finished.
    pub iterations: u64,
    /// Env steps of the iterations finished.
    pub env_steps: u64,
    /// Gradient updates taken (learner), fits (model-trainer), meta steps (weight-meta).
    pub updates: u64,
    /// Return of the last finished training episode (learner).
    pub last_return: Option<f64>,
    /// The largest staleness of an input it used, in iterations.
    pub max_staleness: u64,
    /// Its time in the transport so far.
    pub ipc: crate::ipc::IpcTimes,
}

impl Heartbeat {
    /// A heartbeat of `process` in `state`, nothing done yet.
    pub fn new(process: &str, state: ProcessState) -> Self {
        Self {
            process: process.to_string(),
            state,
            iterations: 0,
            env_steps: 0,
            updates: 0,
            last_return: None,
            max_staleness: 0,
            ipc: crate::ipc::IpcTimes::default(),
        }
    }
}

/// The bincode bytes of a message.
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    // Serialising these plain types into a Vec cannot fail.
    bincode::serde::encode_to_vec(message, bincode::config::standard()).unwrap_or_default()
}

/// A message from its bincode bytes.
///
/// # Errors
/// If the bytes are not such a message.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, bincode::error::DecodeError> {
    bincode::serde::decode_from_slice(bytes, bincode::config::standard()).map(|(m, _)| m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_and_garbage_is_an_error() {
        let mut beat = Heartbeat::new("actor-1", ProcessState::Running);
        beat.last_return = Some(-3.5);
        assert_eq!(decode::<Heartbeat>(&encode(&beat)).unwrap(), beat);
        assert_eq!(decode::<Command>(&encode(&Command::Stop)).unwrap(), Command::Stop);
        assert!(decode::<Command>(&[200, 1, 2]).is_err());
    }

    #[test]
    fn the_longest_heartbeat_fits_a_message_with_room_to_spare() {
        let mut beat = Heartbeat::new("actor-4294967295", ProcessState::Connected);
        (beat.iterations, beat.env_steps, beat.updates, beat.max_staleness) =
            (u64::MAX, u64::MAX, u64::MAX, u64::MAX);
        beat.last_return = Some(f64::MIN);
        let len = encode(&beat).len();
        assert!(4 * len <= crate::pipeline::context::MESSAGE_MAX, "{len} bytes");
    }
}
