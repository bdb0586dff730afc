//! Why a pipeline service could not be opened, written or read; every message names the
//! service, and the likely fix where there is one.

use std::time::Duration;

/// An IPC failure.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// iceoryx2 refused an operation (its own error in `detail`).
    #[error("{service}: cannot {action}: {detail}")]
    Iceoryx {
        /// The service (or node) concerned.
        service: String,
        /// What was attempted.
        action: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// Nothing arrived before the deadline: the producer is dead, hung or far too slow.
    #[error(
        "{service}: nothing arrived within {waited:.1?}; is its producer alive? (a slower machine may need a larger `pipeline.deadline_s`)"
    )]
    Timeout {
        /// The service waited on.
        service: String,
        /// How long.
        waited: Duration,
    },
    /// The process was asked to stop while it waited.
    #[error("{service}: stopped while waiting")]
    Stopped {
        /// The service waited on.
        service: String,
    },
    /// A frame whose header does not describe its payload, or from another run: shared
    /// memory written by something else, or a peer built from other code.
    #[error("{service}: malformed frame: {reason}")]
    Malformed {
        /// The service read.
        service: String,
        /// What is wrong.
        reason: String,
    },
    /// A frame whose payload does not have the checksum its header gives.
    #[error("{service}: corrupted frame (header checksum {found:#018x}, payload {computed:#018x})")]
    Corrupted {
        /// The service read.
        service: String,
        /// The header's checksum.
        found: u64,
        /// The payload's.
        computed: u64,
    },
    /// A payload longer than the publisher was created for.
    #[error("{service}: payload of {len} elements exceeds the publisher's maximum {max}")]
    TooLong {
        /// The service written.
        service: String,
        /// The payload's length.
        len: usize,
        /// The maximum.
        max: usize,
    },
}

impl IpcError {
    /// An iceoryx2 error `detail` while doing `action` on `service`.
    pub(crate) fn iceoryx(
        service: &str,
        action: &'static str,
        detail: impl std::fmt::Debug,
    ) -> Self {
        IpcError::Iceoryx { service: service.to_owned(), action, detail: format!("{detail:?}") }
    }
}
