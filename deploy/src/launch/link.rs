//! The supervisor's side of the conversation with its processes, on a thread of its own
//! (iceoryx2 ports stay on the thread that made them): commands go out on `control`,
//! heartbeats come back on `heartbeat` and into the async supervisor through a channel.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{self, TryRecvError};
use std::thread::JoinHandle;
use std::time::Duration;

use rewsac_common::ipc::{Channel, Endpoint, IpcError, Stamp, Topology};
use rewsac_common::pipeline::context::MESSAGE_MAX;
use rewsac_common::pipeline::control::{Command, Heartbeat, decode, encode};

/// The open link.
pub struct Link {
    commands: mpsc::Sender<Command>,
    /// Every heartbeat, as it arrives.
    pub heartbeats: tokio::sync::mpsc::UnboundedReceiver<Heartbeat>,
    thread: JoinHandle<Result<(), IpcError>>,
}

impl Link {
    /// Opens the supervisor's node and ports in the run of `topology`.
    ///
    /// # Errors
    /// If the node or a port cannot be made.
    pub fn open(topology: Topology) -> anyhow::Result<Self> {
        let (commands, command_rx) = mpsc::channel::<Command>();
        let (beat_tx, heartbeats) = tokio::sync::mpsc::unbounded_channel();
        let (opened_tx, opened_rx) = mpsc::channel();
        let thread = std::thread::spawn(move || {
            let opened = (|| {
                let endpoint =
                    Endpoint::new("supervisor", topology, Arc::new(AtomicBool::new(false)))?;
                let control = endpoint.publisher::<u8>(Channel::Control, MESSAGE_MAX, 0)?;
                let beats = endpoint.subscriber::<u8>(Channel::Heartbeat)?;
                Ok::<_, IpcError>((endpoint, control, beats))
            })();
            let (_endpoint, control, beats) = match opened {
                Ok(ports) => {
                    let _ = opened_tx.send(Ok(()));
                    ports
                }
                Err(e) => {
                    let _ = opened_tx.send(Err(e));
                    return Ok(());
                }
            };
            loop {
                match command_rx.try_recv() {
                    Ok(command) => {
                        control.send(Stamp { rows: 1, ..Stamp::default() }, &encode(&command))?
                    }
                    Err(TryRecvError::Disconnected) => return Ok(()),
                    Err(TryRecvError::Empty) => {}
                }
                match beats.recv_within(Duration::from_millis(50)) {
                    Ok(frame) => {
                        // A heartbeat that does not decode is a peer of another build: skip it.
                        if let Ok(beat) = decode::<Heartbeat>(frame.payload()) {
                            let _ = beat_tx.send(beat);
                        }
                    }
                    Err(IpcError::Timeout { .. }) => {}
                    Err(e) => return Err(e),
                }
            }
        });
        match opened_rx.recv() {
            Ok(Ok(())) => Ok(Self { commands, heartbeats, thread }),
            Ok(Err(e)) => Err(e.into()),
            Err(_) => anyhow::bail!("the supervisor's IPC thread ended before it opened its ports"),
        }
    }

    /// Sends `command` to every process.
    pub fn send(&self, command: Command) {
        // The thread only ends on an IPC error, which `close` reports.
        let _ = self.commands.send(command);
    }

    /// Closes the ports and ends the thread.
    ///
    /// # Errors
    /// The IPC error that ended the thread early, if one did.
    pub fn close(self) -> anyhow::Result<()> {
        drop(self.commands);
        match self.thread.join() {
            Ok(result) => Ok(result?),
            Err(_) => anyhow::bail!("the supervisor's IPC thread panicked"),
        }
    }
}
