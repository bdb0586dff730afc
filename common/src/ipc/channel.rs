//! The pipeline's services (docs/design.md §2, §6) and their settings. Every process opens a
//! service through [`Channel::qos`], so all of them ask iceoryx2 for the same settings: the
//! iceoryx2 0.10 fixes a service's settings when it is first created, and a later opener that
//! asks for more (a deeper buffer, more subscribers) is refused.

use super::frame::Kind;

/// One publish–subscribe service of a run, with its event service of the same name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Actors → model-trainer, weight-meta, learner: real transitions, on one service per
    /// actor (`real/<actor>`), so that a consumer takes each actor's frames in turn and an
    /// actor can run ahead of a consumer by no more than its own buffer.
    Real,
    /// Learner → model-trainer, weight-meta: policy snapshots.
    Policy,
    /// Learner → actors: policy snapshots, of which an actor only ever wants the newest.
    ActorPolicy,
    /// Learner → weight-meta: critic snapshots.
    Critic,
    /// Model-trainer → weight-meta: the meta step's sets.
    ImaginedMeta,
    /// Model-trainer → learner, weight-meta: the iteration's training rollouts.
    ImaginedTrain,
    /// Model-trainer → learner: the diagnostic probe sets, one frame per temperature.
    ImaginedProbe,
    /// Weight-meta → learner: weight-network snapshots.
    Weights,
    /// Every process → supervisor: liveness and progress.
    Heartbeat,
    /// Supervisor → every process: commands.
    Control,
}

/// The settings of a channel's service, fixed by the run's topology.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples a late subscriber receives (the newest ones).
    pub history: usize,
    /// Samples a subscriber holds before the publisher waits (or overwrites).
    pub buffer: usize,
    /// Whether a full buffer loses its oldest sample (snapshots: only the newest matters)
    /// instead of making the publisher wait (data: nothing may be lost).
    pub overwrite_oldest: bool,
    /// Publishers at most.
    pub publishers: usize,
    /// Subscribers at most.
    pub subscribers: usize,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Channel; 10] = [
        Channel::Real,
        Channel::Policy,
        Channel::ActorPolicy,
        Channel::Critic,
        Channel::ImaginedMeta,
        Channel::ImaginedTrain,
        Channel::ImaginedProbe,
        Channel::Weights,
        Channel::Heartbeat,
        Channel::Control,
    ];

    /// The last part of the service name `rewsac/<run-id>/<name>`.
    pub fn name(self) -> &'static str {
        match self {
            Channel::Real => "real",
            Channel::Policy => "policy",
            Channel::ActorPolicy => "policy/actors",
            Channel::Critic => "critic",
            Channel::ImaginedMeta => "imagined/meta",
            Channel::ImaginedTrain => "imagined/train",
            Channel::ImaginedProbe => "imagined/probe",
            Channel::Weights => "weights",
            Channel::Heartbeat => "heartbeat",
            Channel::Control => "control",
        }
    }

    /// The frame kind the channel carries.
    pub fn kind(self) -> Kind {
        match self {
            Channel::Real => Kind::Real,
            Channel::Policy | Channel::ActorPolicy => Kind::Policy,
            Channel::Critic => Kind::Critic,
            Channel::ImaginedMeta => Kind::ImaginedMeta,
            Channel::ImaginedTrain => Kind::ImaginedTrain,
            Channel::ImaginedProbe => Kind::ImaginedProbe,
            Channel::Weights => Kind::Weights,
            Channel::Heartbeat => Kind::Heartbeat,
            Channel::Control => Kind::Control,
        }
    }

    /// Whether each producer publishes on a service of its own ([`Channel::Real`]).
    pub fn per_producer(self) -> bool {
        self == Channel::Real
    }

    /// The full service name of the channel in run `run_id`, for producer `producer` where
    /// the channel has a service per producer.
    pub fn service_name(self, run_id: &str, producer: u32) -> String {
        match self.per_producer() {
            true => format!("rewsac/{run_id}/{}/{producer}", self.name()),
            false => format!("rewsac/{run_id}/{}", self.name()),
        }
    }

    /// The processes that subscribe to the channel: each subscriber's buffer is a part of
    /// every publisher's segment, so a channel keeps room for its own readers only.
    fn subscribers(self, actors: usize) -> usize {
        match self {
            // The model-trainer, weight-meta and the learner.
            Channel::Real => 3,
            // The model-trainer and weight-meta.
            Channel::Policy => 2,
            Channel::ActorPolicy => actors,
            // Weight-meta.
            Channel::Critic | Channel::ImaginedMeta => 1,
            // The learner and weight-meta.
            Channel::ImaginedTrain => 2,
            // The learner.
            Channel::ImaginedProbe | Channel::Weights => 1,
            // The supervisor.
            Channel::Heartbeat => 1,
            // Every process.
            Channel::Control => actors + 3,
        }
    }

    /// The channel's settings in a run with `actors` actors whose consumers may lag
    /// `max_staleness` iterations behind their producers.
    pub fn qos(self, actors: usize, max_staleness: usize) -> Qos {
        // Every process, the supervisor included, and one spare.
        let everyone = actors + 4;
        // A consumer may fall behind its producer: `max_staleness` iterations, and a few more
        // while the learner and the actors run through the random steps without the
        // model-trainer and weight-meta. Nothing a consumer needs may be overwritten, so a
        // producer that is that far ahead waits (its peers' inputs are all made by then, so
        // this cannot deadlock).
        let lag = 4 * (max_staleness + 2);
        let data = Qos {
            history: 0,
            buffer: lag,
            overwrite_oldest: false,
            publishers: 1,
            subscribers: self.subscribers(actors),
        };
        match self {
            Channel::Real | Channel::Policy | Channel::Critic | Channel::Weights => data,
            // Actors never wait for the learner, so the learner must never wait for an actor
            // (an actor held up by a slow consumer of `real` would stall the learner, and
            // through it that consumer). The newest snapshot overwrites the older: in `sync`
            // mode an actor is never more than one snapshot behind, so nothing it needs is
            // lost.
            Channel::ActorPolicy => Qos { history: 1, buffer: 2, overwrite_oldest: true, ..data },
            Channel::ImaginedMeta | Channel::ImaginedTrain => data,
            // All of an iteration's temperatures arrive before the learner reads the first.
            Channel::ImaginedProbe => Qos { buffer: 16 * lag, ..data },
            // Only the newest heartbeats matter; a slow supervisor must not block a process.
            Channel::Heartbeat => {
                Qos { buffer: 16 * everyone, overwrite_oldest: true, publishers: everyone, ..data }
            }
            Channel::Control => Qos { history: 1, buffer: 8, ..data },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_distinct_and_carry_the_run_id() {
        let names: std::collections::HashSet<String> =
            Channel::ALL.iter().map(|c| c.service_name("run-7", 0)).collect();
        assert_eq!(names.len(), Channel::ALL.len());
        assert!(names.iter().all(|n| n.starts_with("rewsac/run-7/")));
        assert_eq!(Channel::ImaginedMeta.service_name("x", 3), "rewsac/x/imagined/meta");
        assert_eq!(Channel::Real.service_name("x", 3), "rewsac/x/real/3");
    }

    #[test]
    fn every_kind_but_the_policy_has_one_channel() {
        let kinds: std::collections::HashSet<u32> =
            Channel::ALL.iter().map(|c| c.kind() as u32).collect();
        assert_eq!(kinds.len(), Channel::ALL.len() - 1, "the actors' policy is a policy");
    }

    #[test]
    fn data_is_never_overwritten_and_each_actor_has_its_own_real_service() {
        let newest_only = [Channel::Heartbeat, Channel::ActorPolicy];
        for channel in Channel::ALL.into_iter().filter(|c| !newest_only.contains(c)) {
            assert!(!channel.qos(2, 0).overwrite_oldest, "{channel:?} would lose data");
        }
        assert_eq!(Channel::Real.qos(5, 0).publishers, 1);
        assert_eq!(Channel::Real.qos(5, 2).buffer, Channel::Policy.qos(5, 2).buffer);
        assert!(Channel::ImaginedTrain.qos(2, 3).buffer > 3, "a lag of 3 must fit the buffer");
    }
}
