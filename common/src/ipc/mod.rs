//! The pipeline's transport (docs/design.md §6): iceoryx2 publish–subscribe services named
//! `rewsac/<run-id>/<channel>`, each frame a `[f32]` (or bincode `[u8]`) payload behind a
//! `#[repr(C)]` [`FrameHeader`], and an event service of the same name that wakes blocked
//! subscribers.
//!
//! - [`Channel`]: the services and their settings ([`Channel::qos`], one function for all
//!   processes).
//! - [`Endpoint`]: a process's node in a run; makes every publisher and subscriber.
//! - [`FramePublisher`] / [`FrameSubscriber`]: send and receive checked frames; every wait
//!   has a deadline, so a dead peer is noticed.
//! - [`WordWriter`] / [`WordReader`]: integers and f64 values bit-exactly in `[f32]` payloads.

mod channel;
mod endpoint;
mod error;
mod frame;
mod publisher;
mod stats;
mod subscriber;
mod words;

pub use channel::{Channel, Qos};
pub use endpoint::{Element, Endpoint, Topology};
pub use error::IpcError;
pub use frame::{FrameHeader, Kind, checksum, run_tag};
pub use publisher::{FramePublisher, Stamp};
pub use stats::{IpcTimes, ipc_times};
pub use subscriber::{Frame, FrameSubscriber};
pub use words::{DecodeError, WordReader, WordWriter};
