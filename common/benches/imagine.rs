//! Speed of imagination (criterion): one env step's explore rollouts of the paper's size —
//! `N_t = 50` rollouts of `H = 5` steps through a 7-member 4×200 SiLU ensemble with `M = 2`
//! draws each, on HalfCheetah, actions from a 2×256 SAC policy. Throughput is in member
//! forward evaluations (inputs × members), the figure the issue asks for.
//!
//! `cargo bench -p rewsac-common --bench imagine` (pin with `taskset -c 1`).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rewsac_common::algo::imagine::{Actions, Imaginer, Rollouts, TransitionSets};
use rewsac_common::algo::model::DynamicsModel;
use rewsac_common::algo::sac::Sac;
use rewsac_common::config::{Preset, resolve};
use rewsac_common::env::make_task;
use rewsac_common::nn::with_gemm_threads;

fn rollouts(c: &mut Criterion) {
    let Ok(config) = resolve(Preset::Paper, &Default::default()) else {
        panic!("the paper preset resolves")
    };
    let Ok(mut task) = make_task("HalfCheetah") else { panic!("run deploy/setup.sh first") };
    let spec = task.spec().clone();
    let mut rng = StdRng::seed_from_u64(1);
    let model = DynamicsModel::new(spec.obs_dim, spec.act_dim, &config.model, &mut rng);
    let mut sac = Sac::<f32>::new(spec.obs_dim, spec.act_dim, &config.sac, &mut rng);
    let n = config.imagine.rollouts;
    let mut starts = Vec::new();
    for _ in 0..n {
        task.reset(&mut rng);
        starts.extend(task.observation().iter().map(|&x| x as f32));
    }
    let (h, m) = (config.imagine.horizon, config.imagine.samples_per_member);
    let evaluations = (n * h * config.model.members) as u64;
    let (mut imaginer, mut sets) = (Imaginer::default(), TransitionSets::default());
    let mut g = c.benchmark_group("imagine");
    g.throughput(Throughput::Elements(evaluations));
    g.bench_function("explore N50 H5 B7 M2 HalfCheetah", |b| {
        b.iter(|| {
            let actions = Actions::Explore { sac: &mut sac, temperature: 10.0 };
            imaginer.rollout(
                Rollouts { model: &model, task: task.as_ref(), horizon: h, per_member: m },
                &starts,
                actions,
                &mut rng,
                &mut sets,
            );
        })
    });
    g.bench_function("explore N50 H5 B7 M2 HalfCheetah 2 threads", |b| {
        b.iter(|| {
            with_gemm_threads(2, || {
                let actions = Actions::Explore { sac: &mut sac, temperature: 10.0 };
                let (task, out) = (task.as_ref(), &mut sets);
                imaginer.rollout(
                    Rollouts { model: &model, task, horizon: h, per_member: m },
                    &starts,
                    actions,
                    &mut rng,
                    out,
                )
            })
        })
    });
    g.finish();
}

criterion_group!(benches, rollouts);
criterion_main!(benches);
