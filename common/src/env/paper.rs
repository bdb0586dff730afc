//! The paper's six tasks (the model-based RL benchmark of Wang et al. 2019, docs/design.md §4).
//!
//! Horizon 1000, no early termination, Gymnasium's MJCF files and reset noise. The observation
//! is `qpos[skip..] ++ qvel`, and the reward is evaluated on the next observation `s'`:
//!
//! | task | obs | r(s, a, s') |
//! |---|---|---|
//! | HalfCheetah | `qpos[1:] + qvel = 17` | `s'[8] − 0.1‖a‖²` |
//! | Walker2d | `qpos[1:] + qvel = 17` | `s'[8] − 3(s'[0]−1.3)² − 0.1‖a‖² + 1` |
//! | Hopper | `qpos[1:] + qvel = 11` | `s'[5] − 3(s'[0]−1.3)² − 0.1‖a‖² + 1` |
//! | Swimmer | `qpos[2:] + qvel = 8` | `s'[3] − 0.0001‖a‖²` |
//! | Ant | `qpos[2:] + qvel = 27` | `s'[13] − 3(s'[0]−0.57)² − 0.1‖a‖² + 1` |
//! | SlimHumanoid | `qpos[2:] + qvel = 45` | `(0.25/0.015)·s'[22] − 0.1‖a‖² + 5·[1 ≤ s'[0] ≤ 2]` |
//!
//! `s'[k]` at the first velocity index is the forward velocity `qvel[0]`; `s'[0]` is the torso
//! height. `step` computes exactly these functions on its own observations.

use super::mujoco_task::{Config, Definition, Noise, concat_into, squared_norm};
use super::simulation::Simulation;

/// Observation `qpos[skip..] ++ qvel` of the paper's tasks.
fn observe_joints(sim: &Simulation, skip: usize, obs: &mut [f64]) {
    concat_into(obs, &[&sim.data.qpos()[skip..], sim.data.qvel()]);
}

fn joints_dim(sim: &Simulation, skip: usize) -> usize {
    sim.init_qpos.len() - skip + sim.init_qvel.len()
}

/// Declares a paper task: its config, the number of skipped positions, and its reward.
macro_rules! paper_task {
    ($(#[$doc:meta])* $ty:ident, $name:literal, $xml:literal, fs = $fs:literal, skip = $skip:literal,
     qpos_noise = $qn:expr, qvel_noise = $vn:expr, reward = |$s:ident, $a:ident, $sn:ident| $reward:expr) => {
        $(#[$doc])*
        pub(crate) struct $ty;

        impl Definition for $ty {
            const CONFIG: Config = Config {
                name: $name,
                xml: $xml,
                frame_skip: $fs,
                horizon: 1000,
                qpos_noise: $qn,
                qvel_noise: $vn,
                rne_post_constraint: false,
                model_functions_exact: true,
            };

            fn obs_dim(&self, sim: &Simulation) -> usize {
                joints_dim(sim, $skip)
            }

            fn observe(&self, sim: &Simulation, obs: &mut [f64]) {
                observe_joints(sim, $skip, obs)
            }

            fn reward(&self, $s: &[f64], $a: &[f64], $sn: &[f64]) -> f64 {
                $reward
            }

            fn is_terminal(&self, _s_next: &[f64]) -> bool {
                false
            }
        }
    };
}

paper_task!(
    /// HalfCheetah: forward velocity minus 0.1‖a‖².
    HalfCheetah, "HalfCheetah", "half_cheetah.xml", fs = 5, skip = 1,
    qpos_noise = Noise::Uniform(0.1), qvel_noise = Noise::Normal(0.1),
    reward = |_s, a, sn| sn[8] - 0.1 * squared_norm(a)
);

paper_task!(
    /// Walker2d: forward velocity, a height penalty around 1.3, action cost, alive bonus.
    Walker2d, "Walker2d", "walker2d.xml", fs = 4, skip = 1,
    qpos_noise = Noise::Uniform(0.005), qvel_noise = Noise::Uniform(0.005),
    reward = |_s, a, sn| sn[8] - 3.0 * (sn[0] - 1.3).powi(2) - 0.1 * squared_norm(a) + 1.0
);

paper_task!(
    /// Hopper: forward velocity, a height penalty around 1.3, action cost, alive bonus.
    Hopper, "Hopper", "hopper.xml", fs = 4, skip = 1,
    qpos_noise = Noise::Uniform(0.005), qvel_noise = Noise::Uniform(0.005),
    reward = |_s, a, sn| sn[5] - 3.0 * (sn[0] - 1.3).powi(2) - 0.1 * squared_norm(a) + 1.0
);

paper_task!(
    /// Swimmer: forward velocity minus 0.0001‖a‖².
    Swimmer, "Swimmer", "swimmer.xml", fs = 4, skip = 2,
    qpos_noise = Noise::Uniform(0.1), qvel_noise = Noise::Uniform(0.1),
    reward = |_s, a, sn| sn[3] - 0.0001 * squared_norm(a)
);

paper_task!(
    /// Ant: forward velocity, a height penalty around 0.57, action cost, alive bonus.
    Ant, "Ant", "ant.xml", fs = 5, skip = 2,
    qpos_noise = Noise::Uniform(0.1), qvel_noise = Noise::Normal(0.1),
    reward = |_s, a, sn| sn[13] - 3.0 * (sn[0] - 0.57).powi(2) - 0.1 * squared_norm(a) + 1.0
);

paper_task!(
    /// SlimHumanoid: scaled forward velocity, action cost, and 5 while the torso is at 1–2 m.
    SlimHumanoid, "SlimHumanoid", "humanoid.xml", fs = 5, skip = 2,
    qpos_noise = Noise::Uniform(0.01), qvel_noise = Noise::Uniform(0.01),
    reward = |_s, a, sn| {
        let alive = if (1.0..=2.0).contains(&sn[0]) { 5.0 } else { 0.0 };
        (0.25 / 0.015) * sn[22] - 0.1 * squared_norm(a) + alive
    }
);
