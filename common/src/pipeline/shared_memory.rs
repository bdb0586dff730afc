//! The shared memory a pipeline run's services take, from its config alone, and the check of
//! it against `/dev/shm` before any process starts: a run too big for it is one clear error
//! naming the largest services and the keys that size them, not a SIGBUS in the middle of
//! the run (a container's `/dev/shm` is often 64 MiB).
//!
//! Every publisher owns one data segment (iceoryx2's static allocation): room for
//! `subscribers · (buffer + borrowed) + history + loaned` samples, each the frame header and
//! the channel's longest payload ([`max_payload`]). Those segments are nearly all of it; the
//! services' configs and the connections between ports add a few KiB each.

use std::fmt;

use super::codec::max_payload;
use crate::config::Config;
use crate::ipc::{Channel, FrameHeader};
use crate::train::footprint::bytes as human_bytes;

/// Samples a subscriber may hold on to and a publisher may loan at once: iceoryx2's
/// defaults, which the pipeline keeps.
const BORROWED: u128 = 2;
const LOANED: u128 = 2;
/// iceoryx2's own header in front of each sample's user header, with room for alignment.
const SAMPLE_HEADER: u128 = 64;
/// A data segment's bookkeeping: a fixed part and a little per sample.
const SEGMENT_BASE: u128 = 512;
const SEGMENT_PER_SAMPLE: u128 = 8;
/// The static and dynamic configs of a service's publish–subscribe and event sides, and of
/// one publisher's connections and notifier.
const PER_SERVICE: u128 = 16 << 10;
const PER_PUBLISHER: u128 = 4 << 10;

/// One service of a run and the shared memory it takes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceMemory {
    /// The service's name below the run's, e.g. `imagined/train` or `real/0`.
    pub name: String,
    /// Its channel.
    pub channel: Channel,
    /// Its publishers.
    pub publishers: usize,
    /// Bytes of shared memory, all of its publishers' segments included.
    pub bytes: u128,
}

/// The config keys that size `channel`'s segments most, the ones to change when it is too big
/// (`pipeline.max_staleness` deepens every data channel's buffers).
pub fn sizing_keys(channel: Channel) -> &'static str {
    match channel {
        Channel::Real => "`pipeline.steps_per_actor`",
        Channel::Policy | Channel::ActorPolicy | Channel::Critic => "`sac.hidden`",
        Channel::ImaginedMeta => "`reweight.meta_rollouts`, `imagine.horizon`",
        Channel::ImaginedTrain => {
            "`imagine.rollouts`, `imagine.horizon`, `pipeline.actors`, `pipeline.steps_per_actor`"
        }
        Channel::ImaginedProbe => "`reweight.probe_rollouts`, `imagine.horizon`",
        Channel::Weights => "`reweight.gru_hidden`",
        Channel::Heartbeat | Channel::Control => "`pipeline.actors`",
    }
}

/// The channels process `process` (`actor-<i>`, `model-trainer`, `weight-meta`, `learner` or
/// `supervisor`) publishes on, with the producer id of a per-producer channel. Every process
/// but the supervisor also sends heartbeats.
fn published_by(process: &str) -> Vec<(Channel, u32)> {
    let mut channels = match process {
        "learner" => vec![Channel::Policy, Channel::ActorPolicy, Channel::Critic],
        "model-trainer" => {
            vec![Channel::ImaginedMeta, Channel::ImaginedTrain, Channel::ImaginedProbe]
        }
        "weight-meta" => vec![Channel::Weights],
        "supervisor" => return vec![(Channel::Control, 0)],
        actor => match actor.strip_prefix("actor-").and_then(|id| id.parse().ok()) {
            Some(id) => return vec![(Channel::Real, id), (Channel::Heartbeat, 0)],
            None => Vec::new(),
        },
    };
    channels.push(Channel::Heartbeat);
    channels.into_iter().map(|c| (c, 0)).collect()
}

/// Bytes of one publisher's data segment on `channel` in `config`'s run.
fn segment_bytes(config: &Config, obs_dim: usize, act_dim: usize, channel: Channel) -> u128 {
    let p = &config.pipeline;
    let qos = channel.qos(p.actors, p.max_staleness as usize);
    let samples =
        qos.subscribers as u128 * (qos.buffer as u128 + BORROWED) + qos.history as u128 + LOANED;
    let element: u128 = match channel {
        Channel::Heartbeat | Channel::Control => 1,
        _ => 4,
    };
    let payload = element * max_payload(config, obs_dim, act_dim, channel) as u128;
    let header = SAMPLE_HEADER + std::mem::size_of::<FrameHeader>() as u128;
    let sample = (header + payload).div_ceil(8) * 8;
    SEGMENT_BASE + samples * (sample + SEGMENT_PER_SAMPLE)
}

/// The services of `config`'s run whose processes are `processes` (the supervisor is added),
/// on a task of `obs_dim`-wide states and `act_dim` actions, each with its shared memory.
pub fn run_services(
    config: &Config,
    obs_dim: usize,
    act_dim: usize,
    processes: &[&str],
) -> Vec<ServiceMemory> {
    let mut services: Vec<ServiceMemory> = Vec::new();
    let publishers = processes.iter().copied().chain(["supervisor"]).flat_map(published_by);
    for (channel, producer) in publishers {
        let name = match channel.per_producer() {
            true => format!("{}/{producer}", channel.name()),
            false => channel.name().to_string(),
        };
        let segment = segment_bytes(config, obs_dim, act_dim, channel) + PER_PUBLISHER;
        match services.iter_mut().find(|s| s.name == name) {
            Some(s) => {
                s.publishers += 1;
                s.bytes += segment;
            }
            None => {
                let bytes = PER_SERVICE + segment;
                services.push(ServiceMemory { name, channel, publishers: 1, bytes });
            }
        }
    }
    services
}

/// What `/dev/shm` (or the directory a run's shared memory lives in) can take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SharedMemorySpace {
    /// Bytes free to an unprivileged writer.
    pub free: u128,
    /// Its size.
    pub size: u128,
}

impl SharedMemorySpace {
    /// `/dev/shm`'s, or `None` where it cannot be read (then nothing is checked).
    pub fn dev_shm() -> Option<Self> {
        let path = std::ffi::CString::new("/dev/shm").ok()?;
        // SAFETY: statvfs(3) fills the zeroed struct it is given for a valid C string.
        let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
        if unsafe { libc::statvfs(path.as_ptr(), &mut s) } != 0 {
            return None;
        }
        let block = u128::from(s.f_frsize);
        Some(Self { free: u128::from(s.f_bavail) * block, size: u128::from(s.f_blocks) * block })
    }
}

/// A run whose services do not fit in the shared memory there is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SharedMemoryTooSmall {
    needed: u128,
    space: SharedMemorySpace,
    largest: Vec<ServiceMemory>,
}

impl fmt::Display for SharedMemoryTooSmall {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the run's services need about {} of shared memory, more than the {} free in \
             /dev/shm (of {}): ",
            human_bytes(self.needed),
            human_bytes(self.space.free),
            human_bytes(self.space.size)
        )?;
        let parts: Vec<String> = (self.largest.iter())
            .map(|s| format!("{} {} ({})", s.name, human_bytes(s.bytes), sizing_keys(s.channel)))
            .collect();
        write!(
            f,
            "{}; lower those keys or `pipeline.max_staleness` (every data channel buffers \
             4·(max_staleness + 2) frames), or give /dev/shm more room (docker run \
             --shm-size=1g, or as root: mount -o remount,size=1G /dev/shm)",
            parts.join(", ")
        )
    }
}

impl std::error::Error for SharedMemoryTooSmall {}

/// Checks that `services` fit in `space`.
///
/// # Errors
/// With the shared memory needed and free, and the three largest services with their keys.
pub fn check(
    services: &[ServiceMemory],
    space: SharedMemorySpace,
) -> Result<(), SharedMemoryTooSmall> {
    let needed: u128 = services.iter().map(|s| s.bytes).sum();
    if needed <= space.free {
        return Ok(());
    }
    let mut largest = services.to_vec();
    largest.sort_by_key(|s| std::cmp::Reverse(s.bytes));
    largest.truncate(3);
    Err(SharedMemoryTooSmall { needed, space, largest })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Algo, Overrides, Preset, resolve};

    fn config(algo: Algo) -> Config {
        let overrides = Overrides { algo: Some(algo), ..Overrides::default() };
        resolve(Preset::Fast, &overrides).unwrap_or_else(|e| panic!("{e}"))
    }

    const REW: [&str; 5] = ["actor-0", "actor-1", "model-trainer", "weight-meta", "learner"];

    #[test]
    fn every_process_publishes_its_channels_and_beats() {
        let services = run_services(&config(Algo::RewPeSac), 17, 6, &REW);
        let names: Vec<&str> = services.iter().map(|s| s.name.as_str()).collect();
        for expected in ["real/0", "real/1", "imagined/train", "weights", "policy", "control"] {
            assert!(names.contains(&expected), "{expected} in {names:?}");
        }
        let heartbeat = services.iter().find(|s| s.name == "heartbeat").map(|s| s.publishers);
        assert_eq!(heartbeat, Some(5), "one heartbeat publisher a process");
        let sac = run_services(&config(Algo::Sac), 17, 6, &["actor-0", "learner"]);
        assert!(sac.iter().all(|s| !s.name.starts_with("imagined")));
    }

    #[test]
    fn staleness_and_rollouts_grow_the_imagined_sets_service() {
        let base = config(Algo::RewPeSac);
        let train = |c: &Config| {
            let services = run_services(c, 17, 6, &REW);
            services.iter().find(|s| s.name == "imagined/train").map_or(0, |s| s.bytes)
        };
        let mut stale = base.clone();
        stale.pipeline.max_staleness = 4;
        assert!(train(&stale) > 2 * train(&base), "buffers deepen with the staleness");
        let mut more = base.clone();
        more.imagine.rollouts *= 4;
        assert!(train(&more) > 3 * train(&base), "frames widen with the rollouts");
    }

    #[test]
    fn a_run_too_big_for_dev_shm_names_its_largest_services_and_their_keys() {
        let services = run_services(&config(Algo::RewPeSac), 17, 6, &REW);
        let needed: u128 = services.iter().map(|s| s.bytes).sum();
        let roomy = SharedMemorySpace { free: needed, size: needed };
        assert_eq!(check(&services, roomy), Ok(()));
        let small = SharedMemorySpace { free: 16 << 20, size: 20 << 20 };
        let message = check(&services, small).unwrap_err().to_string();
        assert!(message.contains("16.0 MiB free in /dev/shm (of 20.0 MiB)"), "{message}");
        assert!(message.contains("imagined/train") && message.contains("`imagine.rollouts`"));
        assert!(message.contains("--shm-size"), "{message}");
    }
}
