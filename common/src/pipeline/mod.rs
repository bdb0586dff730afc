//! What the pipeline's processes share beyond the transport: the layout of every channel's
//! payload ([`codec`]), the supervisor's commands and the heartbeats ([`control`]), and a
//! process's place in its run ([`context`]), and the `sync` intake of an iteration's frames
//! ([`intake`]), and a run's checkpoint in parts ([`parts`]).

pub mod cleanup;
pub mod codec;
pub mod context;
pub mod control;
pub mod intake;
pub mod parts;
pub mod ports;
pub mod shared_memory;
