//! Every channel's payload carries its message bit for bit, and a payload of another layout
//! is refused with the reason: real rows from a real task, sets imagined by a fitted
//! ensemble, snapshots of networks made from other seeds.

use rewsac_common::algo::imagine::TransitionSets;
use rewsac_common::algo::reweight::{MetaStats, Reweighter};
use rewsac_common::algo::sac::Sac;
use rewsac_common::config::{Algo, Config, Overrides, Preset, resolve};
use rewsac_common::pipeline::codec::*;
use rewsac_common::replay::ReplayBuffer;
use rewsac_common::rng::{Role, stream};
use rewsac_common::train::actor::Actor;
use rewsac_common::train::imagination::Imagination;
use rewsac_common::train::real_batch::RealBatch;

fn config() -> Config {
    let overrides = Overrides {
        algo: Some(Algo::RewPeSac),
        task: Some("Hopper".into()),
        ..Overrides::default()
    };
    resolve(Preset::Smoke, &overrides).unwrap()
}

fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

/// 300 real steps of actor 0, and the sets a fitted ensemble imagines from them.
fn real_and_imagined(config: &Config) -> (RealBatch, TransitionSets, Sac<f32>) {
    let mut actor = Actor::new(config, 0).unwrap();
    let (obs, act) = (actor.spec().obs_dim, actor.spec().act_dim);
    let mut sac = Sac::initial(obs, act, &config.sac, 1);
    let mut real = RealBatch::new(obs, act);
    actor.collect(&mut sac, config, 0, 300, &mut real).unwrap();
    let mut replay = ReplayBuffer::new(obs, act, 1000).unwrap();
    real.push_into(&mut replay).unwrap();
    let mut imagination = Imagination::new(config, obs, act);
    imagination.refit(config, &replay);
    let task = rewsac_common::env::make_task("Hopper").unwrap();
    let mut sets = TransitionSets::default();
    imagination.imagine_train(config, 300, task.as_ref(), &replay, &mut sac, &mut sets).unwrap();
    (real, sets, sac)
}

#[test]
fn real_rows_and_transition_sets_round_trip_bit_for_bit() {
    let config = config();
    let (real, sets, _) = real_and_imagined(&config);
    let mut copy = RealBatch::new(11, 3);
    copy.extend_from_table(real.as_slice(), real.width()).unwrap();
    assert_eq!(bits(copy.as_slice()), bits(real.as_slice()));

    assert!(sets.len() > 1 && sets.depth.iter().any(|&h| h > 0), "a real rollout of sets");
    let mut payload = Vec::new();
    let rows = encode_sets(&sets, &mut payload);
    let dims = (sets.obs_dim, sets.act_dim, sets.samples);
    let width = sets_width(dims.0, dims.1, dims.2);
    assert_eq!(payload.len(), rows * width);
    let mut back = TransitionSets { rollout: vec![9; 3], ..TransitionSets::default() };
    decode_sets(&payload, (rows, width), dims, &mut back).unwrap();
    assert_eq!(back, sets);

    let wrong = decode_sets(&payload, (rows, width), (dims.0, dims.1, dims.2 + 1), &mut back);
    assert!(wrong.unwrap_err().to_string().contains("this run's sets are"), "another M·B");
    let short = decode_sets(&payload[..payload.len() - 1], (rows, width), dims, &mut back);
    assert!(short.unwrap_err().to_string().contains("ends after"));
}

#[test]
fn snapshots_replace_exactly_what_their_consumer_needs() {
    let config = config();
    let (_, sets, learner) = real_and_imagined(&config);
    let mut replica = Sac::initial(11, 3, &config.sac, 2);
    assert_ne!(bits(&replica.state.policy), bits(&learner.state.policy));
    let mut payload = Vec::new();
    encode_policy(&learner.state, &mut payload);
    decode_policy(&payload, &mut replica.state).unwrap();
    assert_eq!(bits(&replica.state.policy), bits(&learner.state.policy));
    assert_ne!(bits(&replica.state.q), bits(&learner.state.q), "the policy alone");
    encode_critic(&learner.state, &mut payload);
    decode_critic(&payload, &mut replica.state).unwrap();
    assert_eq!(bits(&replica.state.q), bits(&learner.state.q));
    assert_eq!(bits(&replica.state.q_target), bits(&learner.state.q_target));
    assert_eq!(replica.state.log_alpha.to_bits(), learner.state.log_alpha.to_bits());
    let other = Sac::initial(11, 3, &config.sac, 2);
    let mut small = other.state.clone();
    small.q.pop();
    let refused = decode_critic(&payload, &mut small);
    assert!(refused.unwrap_err().to_string().contains("left over"), "a smaller critic");

    let mut master = Reweighter::new(11, 3, &config.reweight, &mut stream(1, Role::WeightMeta, 0));
    master.observe(&sets);
    let mut copy = Reweighter::new(11, 3, &config.reweight, &mut stream(2, Role::WeightMeta, 0));
    let stats = MetaStats {
        objective: 0.25,
        critic: 1.5,
        actor: -2.0,
        sets: 12,
        grad_norm: 1e-3,
        critic_step_rms: 2e-4,
        actor_step_rms: 3e-4,
        meta_weight_q25: 0.5,
        meta_weight_q50: 0.625,
        meta_weight_q75: 0.75,
        feature_scale: 1.25,
        feature_spread: 0.375,
        feature_spread_ratio: 0.3,
    };
    encode_weights(&master.state, &stats, &mut payload);
    assert_eq!(decode_weights(&payload, &mut copy.state).unwrap(), stats);
    assert_eq!(bits(&copy.state.theta_w), bits(&master.state.theta_w));
    assert_eq!(copy.state.features, master.state.features);
    assert_eq!((copy.state.version, copy.state.meta_steps), (master.state.version, 0));
    let (mut a, mut b) = (Vec::new(), Vec::new());
    master.score(&sets, &mut a).unwrap();
    copy.score(&sets, &mut b).unwrap();
    assert_eq!(bits(&a), bits(&b), "the replica weighs every set as the master");
    let before = copy.state.clone();
    let refused = decode_weights(&payload[1..], &mut copy.state);
    assert!(refused.unwrap_err().to_string().contains("snapshot has"));
    assert_eq!(copy.state, before, "a refused snapshot changes nothing");
}

/// The payload lengths the publishers are made for (and the shared memory is sized by) are
/// those of the real messages: a snapshot exactly, an iteration's sets at most.
#[test]
fn each_channel_is_made_for_its_longest_message() {
    use rewsac_common::ipc::Channel;
    let config = config();
    let (real, sets, learner) = real_and_imagined(&config);
    let longest = |channel| max_payload(&config, 11, 3, channel);
    let mut payload = Vec::new();
    encode_policy(&learner.state, &mut payload);
    assert_eq!(payload.len(), longest(Channel::Policy));
    assert_eq!(longest(Channel::ActorPolicy), longest(Channel::Policy));
    encode_critic(&learner.state, &mut payload);
    assert_eq!(payload.len(), longest(Channel::Critic));
    let master = Reweighter::new(11, 3, &config.reweight, &mut stream(1, Role::WeightMeta, 0));
    encode_weights(&master.state, &MetaStats::default(), &mut payload);
    assert_eq!(payload.len(), longest(Channel::Weights));
    let steps = config.pipeline.steps_per_actor as usize;
    assert_eq!(longest(Channel::Real), steps * real.width(), "one iteration of one actor");
    // An iteration's rollouts, `horizon` sets each unless a rollout ends early.
    let rows = encode_sets(&sets, &mut payload);
    let per_iteration = config.pipeline.steps_per_iteration() as usize;
    let most = config.imagine.rollouts * per_iteration * config.imagine.horizon;
    assert!(rows > 0 && rows <= most, "{rows} sets, at most {most}");
    let width = sets_width(11, 3, set_samples(&config));
    assert_eq!(longest(Channel::ImaginedTrain), most * width);
}
