//! A pipeline process's place in its run: the resolved config, the run directory, its node,
//! the stop flag, and its side of the supervisor's conversation (the start barrier,
//! heartbeats, `Stop`). Every process binary opens one of these first.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::control::{Command, Heartbeat, ProcessState, decode, encode};
use crate::config::{Config, load_resolved};
use crate::ipc::{
    Channel, Endpoint, FramePublisher, FrameSubscriber, IpcError, Stamp, Topology, run_tag,
};
use crate::process::{ProcessArgs, init_logging, stop_on_signals};
use crate::train::RunDir;

/// The longest heartbeat or command, in bytes: a few times the longest heartbeat (tested),
/// since every sample of the heartbeat service's segments is this long.
pub const MESSAGE_MAX: usize = 512;
/// How often a running process sends a heartbeat.
const BEAT_EVERY: Duration = Duration::from_millis(500);

/// The prefix of a run's shared-memory files: one per run, so the supervisor can tell its
/// run's files from any other's and remove them all.
pub fn shm_prefix(run_id: &str) -> String {
    format!("rw{:08x}_", run_tag(run_id) as u32)
}

/// The services' topology of `config`'s run `run_id`.
pub fn topology(config: &Config, run_id: &str) -> Topology {
    let p = &config.pipeline;
    Topology {
        run_id: run_id.to_string(),
        actors: p.actors,
        max_staleness: p.max_staleness as usize,
        deadline: Duration::from_secs_f64(p.deadline_s),
        shm_prefix: Some(shm_prefix(run_id)),
    }
}

/// Whether a process whose last beat was `since_beat` ago, and whose env steps went from
/// `before` to `after` in an iteration of `per_iteration` env steps, sends a beat now: every
/// [`BEAT_EVERY`], and in the last iterations of the random steps. Those run through many
/// iterations a beat, and the first model fit after them can hold every process for minutes:
/// without these beats the supervisor would show the run at its start all that time.
fn beat_due(
    since_beat: Duration,
    (before, after): (u64, u64),
    per_iteration: u64,
    random_steps: u64,
) -> bool {
    since_beat >= BEAT_EVERY || (before < random_steps && after + per_iteration >= random_steps)
}

/// A running pipeline process.
pub struct ProcessContext {
    /// The run's resolved configuration.
    pub config: Config,
    /// The run directory.
    pub dir: RunDir,
    /// The process's node.
    pub endpoint: Endpoint,
    /// Raised by SIGINT, SIGTERM or the supervisor's `Stop`.
    pub stop: Arc<AtomicBool>,
    heartbeat: FramePublisher<u8>,
    control: FrameSubscriber<u8>,
    beat: Heartbeat,
    last_beat: Instant,
}

impl ProcessContext {
    /// Joins the run of `args` as process `name`: logs to `logs/<name>.log`, reads the
    /// resolved config, opens the node and its control ports.
    ///
    /// # Errors
    /// If the log, the config or the node cannot be opened.
    pub fn join(name: &str, args: &ProcessArgs) -> anyhow::Result<Self> {
        let dir = RunDir::at(&args.run_dir);
        std::fs::create_dir_all(dir.logs_dir())?;
        init_logging(Some(&dir.logs_dir().join(format!("{name}.log"))), "info")?;
        let config = load_resolved(&dir.config_path())?;
        let stop = stop_on_signals()?;
        let endpoint = Endpoint::new(name, topology(&config, &args.run_id), stop.clone())?;
        let heartbeat = endpoint.publisher::<u8>(Channel::Heartbeat, MESSAGE_MAX, 0)?;
        let control = endpoint.subscriber::<u8>(Channel::Control)?;
        tracing::info!(pid = std::process::id(), run_id = %args.run_id, "{name} joined");
        let beat = Heartbeat::new(name, ProcessState::Ready);
        Ok(Self {
            config,
            dir,
            endpoint,
            stop,
            heartbeat,
            control,
            beat,
            last_beat: Instant::now(),
        })
    }

    /// The start barrier: reports `Ready`, waits for `Connect`, runs `connect` (which connects
    /// the process's own ports), reports `Connected` and waits for `Start`. Every publisher
    /// and subscriber of the run exists before any is connected, so no frame is lost.
    ///
    /// # Errors
    /// If the supervisor does not answer in time, says `Stop`, or a port cannot connect.
    pub fn start(&mut self, connect: impl FnOnce() -> Result<(), IpcError>) -> anyhow::Result<()> {
        self.send(ProcessState::Ready)?;
        self.await_command(Command::Connect)?;
        connect()?;
        self.heartbeat.connect()?;
        self.control.connect()?;
        self.send(ProcessState::Connected)?;
        self.await_command(Command::Start)?;
        self.send(ProcessState::Running)
    }

    fn await_command(&self, expected: Command) -> anyhow::Result<()> {
        loop {
            let frame = self.control.recv()?;
            match decode::<Command>(frame.payload())? {
                c if c == expected => return Ok(()),
                Command::Stop => {
                    self.stop.store(true, Ordering::Relaxed);
                    anyhow::bail!("the supervisor stopped the run before it started");
                }
                _ => {}
            }
        }
    }

    /// Updates the progress and sends a heartbeat if one is due.
    ///
    /// # Errors
    /// If the heartbeat cannot be sent.
    pub fn progress(&mut self, update: impl FnOnce(&mut Heartbeat)) -> Result<(), IpcError> {
        let before = self.beat.env_steps;
        update(&mut self.beat);
        let (after, random_steps) = (self.beat.env_steps, self.config.sac.random_steps);
        let per_iteration = self.config.pipeline.steps_per_iteration();
        if beat_due(self.last_beat.elapsed(), (before, after), per_iteration, random_steps) {
            self.send_beat()?;
        }
        Ok(())
    }

    /// Fails with [`IpcError::Stopped`] if the process should stop: a signal, or the
    /// supervisor's `Stop` (looked for without waiting). Called between iterations.
    ///
    /// # Errors
    /// `Stopped`, or a malformed frame on the control channel.
    pub fn check_stop(&self) -> Result<(), IpcError> {
        while let Some(frame) = self.control.try_recv()? {
            if matches!(decode::<Command>(frame.payload()), Ok(Command::Stop)) {
                self.stop.store(true, Ordering::Relaxed);
            }
        }
        match self.stop.load(Ordering::Relaxed) {
            true => Err(IpcError::Stopped { service: self.control.service().to_string() }),
            false => Ok(()),
        }
    }

    /// Reports that the process finished its run.
    ///
    /// # Errors
    /// If the heartbeat cannot be sent.
    pub fn finish(&mut self) -> anyhow::Result<()> {
        self.send(ProcessState::Done)
    }

    fn send(&mut self, state: ProcessState) -> anyhow::Result<()> {
        self.beat.state = state;
        Ok(self.send_beat()?)
    }

    fn send_beat(&mut self) -> Result<(), IpcError> {
        self.last_beat = Instant::now();
        self.beat.ipc = crate::ipc::ipc_times();
        self.heartbeat.send(Stamp { rows: 1, ..Stamp::default() }, &encode(&self.beat))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_beat_goes_out_when_due_and_as_the_random_steps_end() {
        let soon = BEAT_EVERY / 10;
        assert!(!beat_due(soon, (100, 200), 100, 5000), "mid random steps, not yet due");
        assert!(beat_due(soon, (4800, 4900), 100, 5000), "the last iteration before learning");
        assert!(beat_due(soon, (4900, 5000), 100, 5000), "the random steps' last iteration");
        assert!(!beat_due(soon, (5000, 5100), 100, 5000), "learning, not yet due");
        assert!(beat_due(BEAT_EVERY, (5000, 5100), 100, 5000), "due by time");
        assert!(!beat_due(soon, (0, 100), 100, 0), "no random steps: none to end");
    }
}
