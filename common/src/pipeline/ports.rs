//! A process's ports on the channels that carry a role's inputs and outputs, each pairing a
//! publisher or subscriber with its payload's codec: a binary moves frames between them and
//! its role, and holds no layout of its own.

use crate::algo::imagine::TransitionSets;
use crate::algo::reweight::{MetaStats, ReweightState};
use crate::algo::sac::SacState;
use crate::config::Config;
use crate::ipc::{Channel, Endpoint, FramePublisher, FrameSubscriber, IpcError, Stamp};
use crate::train::learner::Learner;
use crate::train::model_trainer::Imagined;
use crate::train::schedule::Due;

use super::codec::{
    decode_critic, decode_policy, decode_sets_frame, decode_weights, encode_critic, encode_policy,
    encode_sets, encode_weights, max_payload, set_samples,
};
use super::intake::{Freshness, SnapshotReader, recv_at};

/// The task's widths: states, actions.
pub type Dims = (usize, usize);

/// A publisher of `channel`, its segments sized for the channel's longest payload.
fn publisher(
    endpoint: &Endpoint,
    config: &Config,
    (obs, act): Dims,
    channel: Channel,
) -> Result<FramePublisher<f32>, IpcError> {
    endpoint.publisher::<f32>(channel, max_payload(config, obs, act, channel), 0)
}

/// An `imagined/*` channel as its producer, the model-trainer, writes it.
pub struct SetsOut {
    publisher: FramePublisher<f32>,
    payload: Vec<f32>,
}

impl SetsOut {
    /// The publisher of `channel`.
    ///
    /// # Errors
    /// If it cannot be made.
    pub fn new(
        endpoint: &Endpoint,
        config: &Config,
        dims: Dims,
        channel: Channel,
    ) -> Result<Self, IpcError> {
        Ok(Self { publisher: publisher(endpoint, config, dims, channel)?, payload: Vec::new() })
    }

    /// Connects it.
    ///
    /// # Errors
    /// If the connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.publisher.connect()
    }

    /// Sends `sets` as iteration `iteration`'s, numbered `version` (a probe's temperature
    /// index, else 0).
    ///
    /// # Errors
    /// If the frame cannot be sent.
    pub fn send(
        &mut self,
        sets: &TransitionSets,
        version: u64,
        iteration: u64,
    ) -> Result<(), IpcError> {
        let rows = encode_sets(sets, &mut self.payload) as u64;
        self.publisher.send(Stamp { version, iteration, rows }, &self.payload)
    }
}

/// An `imagined/*` channel as a consumer reads it.
pub struct SetsIn {
    subscriber: FrameSubscriber<f32>,
    dims: (usize, usize, usize),
}

impl SetsIn {
    /// The subscriber of `channel`.
    ///
    /// # Errors
    /// If it cannot be made.
    pub fn new(
        endpoint: &Endpoint,
        config: &Config,
        (obs, act): Dims,
        channel: Channel,
    ) -> Result<Self, IpcError> {
        let subscriber = endpoint.subscriber::<f32>(channel)?;
        Ok(Self { subscriber, dims: (obs, act, set_samples(config)) })
    }

    /// Connects it.
    ///
    /// # Errors
    /// If the connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.subscriber.connect()
    }

    /// Iteration `iteration`'s next frame, which must be numbered `version`, into `sets`.
    ///
    /// # Errors
    /// If none arrives in time, it is another iteration's or number's, or it is malformed.
    pub fn receive(
        &self,
        iteration: u64,
        version: u64,
        sets: &mut TransitionSets,
    ) -> anyhow::Result<()> {
        let frame = recv_at(&self.subscriber, iteration)?;
        let found = frame.header().version;
        if found != version {
            anyhow::bail!(
                "{}: set {found} arrived where set {version} was due",
                self.subscriber.service()
            );
        }
        decode_sets_frame(&frame, self.dims, sets)?;
        Ok(())
    }
}

/// The learner's networks as a process other than the learner reads them: the policy, and
/// the critics too for weight-meta.
pub struct NetworksIn {
    policy: SnapshotReader,
    critic: Option<SnapshotReader>,
}

impl NetworksIn {
    /// The subscribers: of `policy` (an actor reads `actor-policy`), and of `critic` when
    /// `critics`.
    ///
    /// # Errors
    /// If one cannot be made.
    pub fn new(
        endpoint: &Endpoint,
        config: &Config,
        policy: Channel,
        critics: bool,
    ) -> Result<Self, IpcError> {
        let freshness = Freshness::of(config, policy == Channel::ActorPolicy);
        let reader = |c| Ok::<_, IpcError>(SnapshotReader::new(endpoint.subscriber(c)?, freshness));
        let critic = match critics {
            true => Some(reader(Channel::Critic)?),
            false => None,
        };
        Ok(Self { policy: reader(policy)?, critic })
    }

    /// Connects them.
    ///
    /// # Errors
    /// If a connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.policy.subscriber().connect()?;
        self.critic.iter().try_for_each(|c| c.subscriber().connect())
    }

    /// The networks the iteration `due` starts with (those of the one before, once the
    /// learner learned in it), into `sac`.
    ///
    /// # Errors
    /// If a snapshot does not arrive in time or is malformed.
    pub fn take(&mut self, due: &Due, sac: &mut SacState<f32>) -> anyhow::Result<()> {
        let Some(previous) = due.policy_of else { return Ok(()) };
        if let Some(frame) = self.policy.take(previous)? {
            decode_policy(frame.payload(), sac)?;
        }
        if let Some(critic) = &mut self.critic
            && let Some(frame) = critic.take(previous)?
        {
            decode_critic(frame.payload(), sac)?;
        }
        Ok(())
    }

    /// How many iterations older than the ones iteration `iteration` reads the snapshots in
    /// use are, at most.
    pub fn staleness(&self, iteration: u64) -> u64 {
        let due = iteration.saturating_sub(1);
        let critic = self.critic.as_ref().map_or(0, |c| c.staleness(due));
        self.policy.staleness(due).max(critic)
    }
}

/// The learner's networks as it publishes them: the policy on `policy` and `actor-policy`,
/// the critics on `critic`.
pub struct NetworksOut {
    policy: [FramePublisher<f32>; 2],
    critic: FramePublisher<f32>,
    payload: Vec<f32>,
}

impl NetworksOut {
    /// The publishers.
    ///
    /// # Errors
    /// If one cannot be made.
    pub fn new(endpoint: &Endpoint, config: &Config, dims: Dims) -> Result<Self, IpcError> {
        let make = |c| publisher(endpoint, config, dims, c);
        let policy = [make(Channel::Policy)?, make(Channel::ActorPolicy)?];
        Ok(Self { policy, critic: make(Channel::Critic)?, payload: Vec::new() })
    }

    /// Connects them.
    ///
    /// # Errors
    /// If a connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.policy.iter().chain([&self.critic]).try_for_each(FramePublisher::connect)
    }

    /// Publishes `sac`'s policy and critics as those of iteration `iteration`.
    ///
    /// # Errors
    /// If a frame cannot be sent.
    pub fn publish(&mut self, sac: &SacState<f32>, iteration: u64) -> Result<(), IpcError> {
        let stamp = Stamp { version: sac.updates, iteration, rows: 1 };
        encode_policy(sac, &mut self.payload);
        self.policy.iter().try_for_each(|p| p.send(stamp, &self.payload))?;
        encode_critic(sac, &mut self.payload);
        self.critic.send(stamp, &self.payload)
    }
}

/// The `weights` channel as weight-meta writes it.
pub struct WeightsOut {
    publisher: FramePublisher<f32>,
    payload: Vec<f32>,
}

impl WeightsOut {
    /// The publisher.
    ///
    /// # Errors
    /// If it cannot be made.
    pub fn new(endpoint: &Endpoint, config: &Config, dims: Dims) -> Result<Self, IpcError> {
        Ok(Self {
            publisher: publisher(endpoint, config, dims, Channel::Weights)?,
            payload: Vec::new(),
        })
    }

    /// Connects it.
    ///
    /// # Errors
    /// If the connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.publisher.connect()
    }

    /// Publishes the weight network after the meta step `meta` of iteration `iteration`.
    ///
    /// # Errors
    /// If the frame cannot be sent.
    pub fn send(
        &mut self,
        state: &ReweightState,
        meta: &MetaStats,
        iteration: u64,
    ) -> Result<(), IpcError> {
        encode_weights(state, meta, &mut self.payload);
        let stamp = Stamp { version: state.version, iteration, rows: 1 };
        self.publisher.send(stamp, &self.payload)
    }
}

/// The `weights` channel as the learner reads it.
pub struct WeightsIn {
    reader: SnapshotReader,
}

impl WeightsIn {
    /// The subscriber.
    ///
    /// # Errors
    /// If it cannot be made.
    pub fn new(endpoint: &Endpoint, config: &Config) -> Result<Self, IpcError> {
        let sub = endpoint.subscriber(Channel::Weights)?;
        Ok(Self { reader: SnapshotReader::new(sub, Freshness::of(config, false)) })
    }

    /// Connects it.
    ///
    /// # Errors
    /// If the connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.reader.subscriber().connect()
    }

    /// The weight network after iteration `iteration`'s meta step, into `state`, and the
    /// step's statistics; `None` when `async` keeps the one in use.
    ///
    /// # Errors
    /// If the snapshot does not arrive in time or is malformed.
    pub fn take(
        &mut self,
        iteration: u64,
        state: &mut ReweightState,
    ) -> anyhow::Result<Option<MetaStats>> {
        let Some(frame) = self.reader.take(iteration)? else { return Ok(None) };
        Ok(Some(decode_weights(frame.payload(), state)?))
    }

    /// How many iterations older than `iteration` the snapshot in use is.
    pub fn staleness(&self, iteration: u64) -> u64 {
        self.reader.staleness(iteration)
    }
}

/// What the learner reads of the model-based processes: the weights after a meta step, the
/// training rollouts and the probes.
pub struct ImaginedIn {
    weights: WeightsIn,
    train: SetsIn,
    probe: SetsIn,
    sets: TransitionSets,
    probes: Vec<TransitionSets>,
}

impl ImaginedIn {
    /// The subscribers.
    ///
    /// # Errors
    /// If one cannot be made.
    pub fn new(endpoint: &Endpoint, config: &Config, dims: Dims) -> Result<Self, IpcError> {
        Ok(Self {
            weights: WeightsIn::new(endpoint, config)?,
            train: SetsIn::new(endpoint, config, dims, Channel::ImaginedTrain)?,
            probe: SetsIn::new(endpoint, config, dims, Channel::ImaginedProbe)?,
            sets: TransitionSets::default(),
            probes: vec![TransitionSets::default(); config.reweight.probe_temperatures.len()],
        })
    }

    /// Connects them.
    ///
    /// # Errors
    /// If a connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.weights.connect()?;
        self.train.connect()?;
        self.probe.connect()
    }

    /// Hands `learner` the model-based inputs of the learning iteration `due`, in
    /// [`Learner`]'s order; returns how stale the weights in use are.
    ///
    /// # Errors
    /// If an input does not arrive in time or is malformed, or the learner refuses it.
    pub fn feed(&mut self, due: &Due, learner: &mut Learner) -> anyhow::Result<u64> {
        let t = due.iteration;
        let mut meta = None;
        if due.meta
            && let Some(state) = learner.weights_mut()
        {
            meta = self.weights.take(t, state)?;
        }
        if learner.is_model_based() {
            self.train.receive(t, 0, &mut self.sets)?;
            learner.take_train_sets(&mut self.sets, meta)?;
        }
        if due.probes {
            for (k, sets) in self.probes.iter_mut().enumerate() {
                self.probe.receive(t, k as u64, sets)?;
            }
            learner.take_probes(&self.probes)?;
        }
        Ok(self.weights.staleness(t))
    }
}

/// The model-trainer's three `imagined/*` channels.
pub struct ImaginedOut {
    meta: SetsOut,
    train: SetsOut,
    probe: SetsOut,
}

impl ImaginedOut {
    /// The publishers.
    ///
    /// # Errors
    /// If one cannot be made.
    pub fn new(endpoint: &Endpoint, config: &Config, dims: Dims) -> Result<Self, IpcError> {
        Ok(Self {
            meta: SetsOut::new(endpoint, config, dims, Channel::ImaginedMeta)?,
            train: SetsOut::new(endpoint, config, dims, Channel::ImaginedTrain)?,
            probe: SetsOut::new(endpoint, config, dims, Channel::ImaginedProbe)?,
        })
    }

    /// Connects them.
    ///
    /// # Errors
    /// If a connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        [&self.meta, &self.train, &self.probe].iter().try_for_each(|p| p.connect())
    }

    /// Sends what the model-trainer imagined in iteration `iteration`: the meta sets when
    /// there are, the training rollouts `train`, the probes when there are.
    ///
    /// # Errors
    /// If a frame cannot be sent.
    pub fn send(
        &mut self,
        imagined: &Imagined<'_>,
        train: &TransitionSets,
        iteration: u64,
    ) -> Result<(), IpcError> {
        if let Some(sets) = imagined.meta {
            self.meta.send(sets, 0, iteration)?;
        }
        self.train.send(train, 0, iteration)?;
        for (k, sets) in imagined.probes.unwrap_or_default().iter().enumerate() {
            self.probe.send(sets, k as u64, iteration)?;
        }
        Ok(())
    }
}
