//! Speed of the meta step (criterion): one meta step of the paper's size — `N_e = 32` rollouts
//! of `H = 5` steps along real action sequences through a 7-member ensemble with `M = 2`
//! draws each (160 sets of 14 transitions), `N_v = 256` real transitions, 2×256 SAC networks
//! and a 64-unit GRU — beside one weighted SAC update of batch 256 on the same networks, so
//! that the meta step's cost reads as a fraction of an iteration's `K = 20` updates. On the
//! paper's Hopper, whose rollouts never terminate.
//!
//! `cargo bench -p rewsac-common --bench reweight` (pin with `taskset -c 1`).

use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::algo::imagine::{Actions, Imaginer, Rollouts, TransitionSets};
use rewsac_common::algo::model::DynamicsModel;
use rewsac_common::algo::reweight::Reweighter;
use rewsac_common::algo::sac::{Sac, SacBatch};
use rewsac_common::config::{Preset, resolve};
use rewsac_common::env::make_task;
use rewsac_common::nn::with_gemm_threads;
use rewsac_common::replay::{Batch, ReplayBuffer, SequenceBatch, Transition};

fn meta_step(c: &mut Criterion) {
    let Ok(config) = resolve(Preset::Paper, &Default::default()) else {
        panic!("the paper preset resolves")
    };
    let Ok(mut task) = make_task("Hopper") else { panic!("run deploy/setup.sh first") };
    let spec = task.spec().clone();
    let (obs, act) = (spec.obs_dim, spec.act_dim);
    let mut rng = StdRng::seed_from_u64(1);
    // Real data: random actions from reset states.
    let mut replay = ReplayBuffer::new(obs, act, 5000).unwrap_or_else(|e| panic!("{e}"));
    task.reset(&mut rng);
    let (mut s, mut next) = (vec![0.0f32; obs], vec![0.0f32; obs]);
    let (mut unit, mut action) = (vec![0.0f32; act], vec![0.0f64; act]);
    for _ in 0..5000 {
        task.observation_f32(&mut s);
        unit.iter_mut().for_each(|u| *u = rng.random_range(-1.0..1.0));
        spec.action_from_unit(&unit, &mut action);
        let step = task.step(&action).unwrap_or_else(|e| panic!("{e}"));
        task.observation_f32(&mut next);
        let t = Transition {
            obs: &s,
            action: &unit,
            reward: step.reward as f32,
            next_obs: &next,
            terminated: step.terminated,
            truncated: step.truncated,
        };
        replay.push(t).unwrap_or_else(|e| panic!("{e}"));
        if step.terminated || step.truncated {
            task.reset(&mut rng);
        }
    }
    let model = DynamicsModel::new(obs, act, &config.model, &mut rng);
    let sac = Sac::<f32>::new(obs, act, &config.sac, &mut rng);
    let mut learner = sac.clone();
    let mut reweighter = Reweighter::new(obs, act, &config.reweight, &mut rng);
    let (r, im) = (&config.reweight, &config.imagine);
    let mut sequences = SequenceBatch::default();
    replay
        .sample_subsequences(im.horizon, r.meta_rollouts, &mut rng, &mut sequences)
        .unwrap_or_else(|e| panic!("{e}"));
    let starts: Vec<f32> = (0..sequences.n)
        .flat_map(|k| sequences.obs[k * im.horizon * obs..][..obs].to_vec())
        .collect();
    let mut sets = TransitionSets::default();
    Imaginer::default().rollout(
        Rollouts {
            model: &model,
            task: task.as_ref(),
            horizon: im.horizon,
            per_member: im.samples_per_member,
        },
        &starts,
        Actions::Replayed(&sequences.actions),
        &mut rng,
        &mut sets,
    );
    assert_eq!(sets.len(), r.meta_rollouts * im.horizon, "the paper's Hopper never terminates");
    let mut real = Batch::default();
    replay.sample(r.meta_batch, &mut rng, &mut real).unwrap_or_else(|e| panic!("{e}"));
    let mut minibatch = Batch::default();
    replay
        .sample(config.sac.batch_size, &mut rng, &mut minibatch)
        .unwrap_or_else(|e| panic!("{e}"));
    let weights: Vec<f32> = (0..minibatch.n).map(|_| rng.random_range(0.1..1.0)).collect();

    let mut g = c.benchmark_group("reweight");
    for threads in [1, 2] {
        let suffix = if threads == 2 { " 2 threads" } else { "" };
        g.bench_function(format!("meta step Ne32 H5 B7 M2 Nv256 Hopper{suffix}"), |b| {
            b.iter(|| {
                with_gemm_threads(threads, || reweighter.meta_step(&sac, &sets, &real, &mut rng))
            })
        });
        g.bench_function(format!("weighted SAC update b256 Hopper{suffix}"), |b| {
            b.iter(|| {
                with_gemm_threads(threads, || {
                    learner.update(&SacBatch::from(&minibatch), Some(&weights), &mut rng)
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, meta_step);
criterion_main!(benches);
