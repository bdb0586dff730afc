//! What the pipeline's processes share beyond the transport: the layout of every channel's
//! payload ([`codec`]).

pub mod codec;
