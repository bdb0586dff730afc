//! SAC's updates, acting and critic queries at the trainer's shapes allocate nothing once
//! their buffers are sized, on one thread and on two (the helper thread included). One test,
//! so that the all-threads count sees no other test's work.

mod counting_alloc;

use counting_alloc::allocations_on_all_threads_during;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::algo::sac::{Sac, SacBatch};
use rewsac_common::config::{Overrides, Preset, SacConfig, resolve};

#[test]
fn sac_updates_allocate_nothing_in_steady_state() {
    let (obs, act, n) = (11, 3, 256);
    let mut rng = StdRng::seed_from_u64(5);
    let mut draw = |len: usize| (0..len).map(|_| rng.random_range(-1.0..1.0)).collect::<Vec<f32>>();
    let (o, a, r, o2) = (draw(obs * n), draw(act * n), draw(n), draw(obs * n));
    let terminated: Vec<f32> = (0..n).map(|i| (i % 9 == 0) as u8 as f32).collect();
    let weights = vec![0.5f32; n];
    let batch =
        SacBatch { n, obs: &o, actions: &a, rewards: &r, next_obs: &o2, terminated: &terminated };
    let paper = resolve(Preset::Paper, &Overrides::default()).expect("the paper preset resolves");
    assert_eq!(paper.sac.hidden, [256, 256]);
    for threads in [1, 2] {
        // The paper preset's SAC (docs/design.md §5) on the trainer's shapes.
        let cfg = SacConfig { batch_size: n, threads, ..paper.sac.clone() };
        let mut sac = Sac::<f32>::new(obs, act, &cfg, &mut StdRng::seed_from_u64(6));
        let mut noise = StdRng::seed_from_u64(7);
        let (mut actions, mut q) = (vec![0.0f32; act * n], vec![0.0f32; n]);
        let allocations = allocations_on_all_threads_during(&mut || {
            // Which critic attains min(Q₁, Q₂) varies by update, and with it the share of the
            // batch each critic backpropagates: several updates meet several shares.
            for k in 0..6 {
                sac.update(&batch, (k % 2 == 1).then_some(&weights[..]), &mut noise);
            }
            sac.act(&o, n, Some(&mut noise), 1.0, &mut actions);
            sac.act(&o[..obs], 1, None, 1.0, &mut actions[..act]);
            sac.q_min(&o, &actions, n, &mut q);
        });
        assert_eq!(allocations, 0, "{threads} thread(s): {allocations} allocations");
    }
}
