//! Gymnasium 1.4.0's MuJoCo v5 tasks with default arguments, bit-identical to Python.
//!
//! Observations, rewards and terminations follow `gymnasium/envs/mujoco/*_v5.py` operation by
//! operation: the same MuJoCo calls in the same order, the same f64 arithmetic in the same
//! association, and NumPy's summation order for `np.sum` ([`super::numpy_sum`]). A parity test
//! runs the Python reference and compares with `==`.
//!
//! Gymnasium's locomotion rewards use the finite-difference velocity of a position the
//! observation excludes (`(x_after − x_before) / dt`), and Hopper's health check reads
//! unclipped velocities. Their `step` therefore reads the simulator; their [`Task::reward`]
//! is the same formula with the observation's end-of-step velocity in place of the finite
//! difference (what a model-based learner can evaluate), and their `model_functions_exact` is
//! false. `InvertedPendulum-v5` rewards and terminates on the observation alone and is exact.
//!
//! One deliberate difference: `step` clips actions to `ctrlrange` before anything else, so the
//! control cost is charged on the applied action; Gymnasium charges it on the action as passed.
//! For actions inside the action space the two agree.
//!
//! [`Task::reward`]: super::Task::reward

use super::mujoco_task::{Config, Definition, Noise, concat_into};
use super::numpy_sum::{clip, sum, sum_of_clipped_squares, sum_of_squares};
use super::simulation::Simulation;

/// `healthy_reward` of Gymnasium: `is_healthy * weight` (a bool times a float).
fn healthy_bonus(healthy: bool, weight: f64) -> f64 {
    if healthy { weight } else { 0.0 }
}

/// `(after - before) / dt`, Gymnasium's `x_velocity`.
fn finite_difference(before: f64, after: f64, dt: f64) -> f64 {
    (after - before) / dt
}

/// Observation `qpos[skip..] ++ clip(qvel, ±limit)` (Hopper, Walker2d) or unclipped (others).
fn observe_joints(sim: &Simulation, skip: usize, velocity_limit: Option<f64>, obs: &mut [f64]) {
    let qpos = &sim.data.qpos()[skip..];
    let qvel = sim.data.qvel();
    obs[..qpos.len()].copy_from_slice(qpos);
    let vel = &mut obs[qpos.len()..qpos.len() + qvel.len()];
    match velocity_limit {
        Some(l) => vel.iter_mut().zip(qvel).for_each(|(o, &v)| *o = clip(v, -l, l)),
        None => vel.copy_from_slice(qvel),
    }
}

fn joints_dim(sim: &Simulation, skip: usize) -> usize {
    sim.init_qpos.len() - skip + sim.init_qvel.len()
}

/// `HalfCheetah-v5`: `x_velocity − 0.1·Σa²`, never terminates.
pub(crate) struct HalfCheetahV5;

impl Definition for HalfCheetahV5 {
    const CONFIG: Config = Config {
        name: "HalfCheetah-v5",
        xml: "half_cheetah.xml",
        frame_skip: 5,
        horizon: 1000,
        qpos_noise: Noise::Uniform(0.1),
        qvel_noise: Noise::Normal(0.1),
        rne_post_constraint: false,
        model_functions_exact: false,
    };

    fn obs_dim(&self, sim: &Simulation) -> usize {
        joints_dim(sim, 1)
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f64]) {
        observe_joints(sim, 1, None, obs)
    }

    fn before_step(&self, sim: &Simulation) -> f64 {
        sim.data.qpos()[0]
    }

    fn outcome(
        &self,
        before: f64,
        sim: &Simulation,
        _s: &[f64],
        a: &[f64],
        _sn: &[f64],
    ) -> (f64, bool) {
        let x_velocity = finite_difference(before, sim.data.qpos()[0], sim.dt());
        (1.0 * x_velocity - 0.1 * sum_of_squares(a), false)
    }

    fn reward(&self, _s: &[f64], a: &[f64], s_next: &[f64]) -> f64 {
        1.0 * s_next[8] - 0.1 * sum_of_squares(a)
    }

    fn is_terminal(&self, _s_next: &[f64]) -> bool {
        false
    }
}

/// `Swimmer-v5`: `x_velocity − 1e-4·Σa²`, never terminates.
pub(crate) struct SwimmerV5;

impl Definition for SwimmerV5 {
    const CONFIG: Config = Config {
        name: "Swimmer-v5",
        xml: "swimmer.xml",
        frame_skip: 4,
        horizon: 1000,
        qpos_noise: Noise::Uniform(0.1),
        qvel_noise: Noise::Uniform(0.1),
        rne_post_constraint: false,
        model_functions_exact: false,
    };

    fn obs_dim(&self, sim: &Simulation) -> usize {
        joints_dim(sim, 2)
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f64]) {
        observe_joints(sim, 2, None, obs)
    }

    fn before_step(&self, sim: &Simulation) -> f64 {
        sim.data.qpos()[0]
    }

    fn outcome(
        &self,
        before: f64,
        sim: &Simulation,
        _s: &[f64],
        a: &[f64],
        _sn: &[f64],
    ) -> (f64, bool) {
        let x_velocity = finite_difference(before, sim.data.qpos()[0], sim.dt());
        (1.0 * x_velocity - 1e-4 * sum_of_squares(a), false)
    }

    fn reward(&self, _s: &[f64], a: &[f64], s_next: &[f64]) -> f64 {
        1.0 * s_next[3] - 1e-4 * sum_of_squares(a)
    }

    fn is_terminal(&self, _s_next: &[f64]) -> bool {
        false
    }
}

/// `Hopper-v5`: `x_velocity + healthy − 1e-3·Σa²`; terminates when unhealthy (height ≤ 0.7,
/// |angle| ≥ 0.2, or any of `state[2:]` outside ±100).
pub(crate) struct HopperV5;

impl HopperV5 {
    /// Gymnasium's `is_healthy` on the full state `[qpos, qvel]`.
    fn healthy(qpos: &[f64], qvel: &[f64]) -> bool {
        let in_range = |x: &f64| -100.0 < *x && *x < 100.0;
        let state_ok = qpos[2..].iter().all(in_range) && qvel.iter().all(in_range);
        let (z, angle) = (qpos[1], qpos[2]);
        state_ok && 0.7 < z && z < f64::INFINITY && -0.2 < angle && angle < 0.2
    }
}

impl Definition for HopperV5 {
    const CONFIG: Config = Config {
        name: "Hopper-v5",
        xml: "hopper.xml",
        frame_skip: 4,
        horizon: 1000,
        qpos_noise: Noise::Uniform(0.005),
        qvel_noise: Noise::Uniform(0.005),
        rne_post_constraint: false,
        model_functions_exact: false,
    };

    fn obs_dim(&self, sim: &Simulation) -> usize {
        joints_dim(sim, 1)
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f64]) {
        observe_joints(sim, 1, Some(10.0), obs)
    }

    fn before_step(&self, sim: &Simulation) -> f64 {
        sim.data.qpos()[0]
    }

    fn outcome(
        &self,
        before: f64,
        sim: &Simulation,
        _s: &[f64],
        a: &[f64],
        _sn: &[f64],
    ) -> (f64, bool) {
        let x_velocity = finite_difference(before, sim.data.qpos()[0], sim.dt());
        let healthy = Self::healthy(sim.data.qpos(), sim.data.qvel());
        let rewards = 1.0 * x_velocity + healthy_bonus(healthy, 1.0);
        (rewards - 1e-3 * sum_of_squares(a), !healthy)
    }

    /// On the observation `[qpos[1:], clip(qvel, ±10)]`: clipped velocities never leave ±100,
    /// so only the height and angle checks can fire.
    fn reward(&self, _s: &[f64], a: &[f64], s_next: &[f64]) -> f64 {
        let healthy = !self.is_terminal(s_next);
        1.0 * s_next[5] + healthy_bonus(healthy, 1.0) - 1e-3 * sum_of_squares(a)
    }

    fn is_terminal(&self, s_next: &[f64]) -> bool {
        let in_range = |x: &f64| -100.0 < *x && *x < 100.0;
        let (z, angle) = (s_next[0], s_next[1]);
        let healthy = s_next[1..].iter().all(in_range) && 0.7 < z && -0.2 < angle && angle < 0.2;
        !healthy
    }
}

/// `Walker2d-v5`: `x_velocity + healthy − 1e-3·Σa²`; terminates unless 0.8 < height < 2 and
/// |angle| < 1.
pub(crate) struct Walker2dV5;

impl Walker2dV5 {
    fn healthy(z: f64, angle: f64) -> bool {
        0.8 < z && z < 2.0 && -1.0 < angle && angle < 1.0
    }
}

impl Definition for Walker2dV5 {
    const CONFIG: Config = Config {
        name: "Walker2d-v5",
        xml: "walker2d_v5.xml",
        frame_skip: 4,
        horizon: 1000,
        qpos_noise: Noise::Uniform(0.005),
        qvel_noise: Noise::Uniform(0.005),
        rne_post_constraint: false,
        model_functions_exact: false,
    };

    fn obs_dim(&self, sim: &Simulation) -> usize {
        joints_dim(sim, 1)
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f64]) {
        observe_joints(sim, 1, Some(10.0), obs)
    }

    fn before_step(&self, sim: &Simulation) -> f64 {
        sim.data.qpos()[0]
    }

    fn outcome(
        &self,
        before: f64,
        sim: &Simulation,
        _s: &[f64],
        a: &[f64],
        _sn: &[f64],
    ) -> (f64, bool) {
        let qpos = sim.data.qpos();
        let x_velocity = finite_difference(before, qpos[0], sim.dt());
        let healthy = Self::healthy(qpos[1], qpos[2]);
        let rewards = 1.0 * x_velocity + healthy_bonus(healthy, 1.0);
        (rewards - 1e-3 * sum_of_squares(a), !healthy)
    }

    fn reward(&self, _s: &[f64], a: &[f64], s_next: &[f64]) -> f64 {
        let healthy = Self::healthy(s_next[0], s_next[1]);
        1.0 * s_next[8] + healthy_bonus(healthy, 1.0) - 1e-3 * sum_of_squares(a)
    }

    fn is_terminal(&self, s_next: &[f64]) -> bool {
        !Self::healthy(s_next[0], s_next[1])
    }
}

/// `Ant-v5`: torso x-velocity + healthy − 0.5·Σa² − 5e-4·Σclip(cfrc_ext, ±1)²; the observation
/// is `qpos[2:] ++ qvel ++ clip(cfrc_ext[1:], ±1)` (105); terminates unless the state is finite
/// and 0.2 ≤ height ≤ 1.
pub(crate) struct AntV5;

impl AntV5 {
    const TORSO: usize = 1;

    fn healthy(z: f64, state_finite: bool) -> bool {
        state_finite && (0.2..=1.0).contains(&z)
    }
}

impl Definition for AntV5 {
    const CONFIG: Config = Config {
        name: "Ant-v5",
        xml: "ant.xml",
        frame_skip: 5,
        horizon: 1000,
        qpos_noise: Noise::Uniform(0.1),
        qvel_noise: Noise::Normal(0.1),
        rne_post_constraint: true,
        model_functions_exact: false,
    };

    fn obs_dim(&self, sim: &Simulation) -> usize {
        joints_dim(sim, 2) + (sim.data.cfrc_ext().len() - 1) * 6
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f64]) {
        let joints = joints_dim(sim, 2);
        observe_joints(sim, 2, None, &mut obs[..joints]);
        let forces = sim.data.cfrc_ext()[1..].as_flattened();
        for (o, &f) in obs[joints..].iter_mut().zip(forces) {
            *o = clip(f, -1.0, 1.0);
        }
    }

    fn before_step(&self, sim: &Simulation) -> f64 {
        sim.data.xpos()[Self::TORSO][0]
    }

    fn outcome(
        &self,
        before: f64,
        sim: &Simulation,
        _s: &[f64],
        a: &[f64],
        _sn: &[f64],
    ) -> (f64, bool) {
        let x_velocity = finite_difference(before, sim.data.xpos()[Self::TORSO][0], sim.dt());
        let qpos = sim.data.qpos();
        let finite = qpos.iter().chain(sim.data.qvel()).all(|x| x.is_finite());
        let healthy = Self::healthy(qpos[2], finite);
        let rewards = x_velocity * 1.0 + healthy_bonus(healthy, 1.0);
        let ctrl_cost = 0.5 * sum_of_squares(a);
        let contact_cost =
            5e-4 * sum_of_clipped_squares(sim.data.cfrc_ext().as_flattened(), -1.0, 1.0);
        (rewards - (ctrl_cost + contact_cost), !healthy)
    }

    /// On the observation: `s'[13]` is `qvel[0]`, the contact forces of the world body (zero)
    /// are left out of the sum.
    fn reward(&self, _s: &[f64], a: &[f64], s_next: &[f64]) -> f64 {
        let healthy = !self.is_terminal(s_next);
        let ctrl_cost = 0.5 * sum_of_squares(a);
        let contact_cost = 5e-4 * sum_of_squares(&s_next[27..]);
        s_next[13] * 1.0 + healthy_bonus(healthy, 1.0) - (ctrl_cost + contact_cost)
    }

    fn is_terminal(&self, s_next: &[f64]) -> bool {
        !Self::healthy(s_next[0], s_next[..27].iter().all(|x| x.is_finite()))
    }
}

/// `Humanoid-v5`: 1.25·(center-of-mass x-velocity) + 5·healthy − 0.1·Σctrl² −
/// min(5e-7·Σcfrc_ext², 10); the observation is `qpos[2:] ++ qvel ++ cinert[1:] ++ cvel[1:] ++
/// qfrc_actuator[6:] ++ cfrc_ext[1:]` (348); terminates unless 1 < height < 2.
pub(crate) struct HumanoidV5;

impl HumanoidV5 {
    /// Gymnasium's `mass_center(...)[0]`: `einsum("b,bj->j", body_mass, xipos)` (a running sum
    /// over bodies) divided by `body_mass.sum()` (NumPy's pairwise order).
    fn mass_center_x(sim: &Simulation) -> f64 {
        let mass = sim.model.body_mass();
        let numerator = mass.iter().zip(sim.data.xipos()).fold(0.0, |acc, (m, x)| acc + m * x[0]);
        numerator / sum(mass)
    }

    fn healthy(z: f64) -> bool {
        1.0 < z && z < 2.0
    }
}

impl Definition for HumanoidV5 {
    const CONFIG: Config = Config {
        name: "Humanoid-v5",
        xml: "humanoid.xml",
        frame_skip: 5,
        horizon: 1000,
        qpos_noise: Noise::Uniform(0.01),
        qvel_noise: Noise::Uniform(0.01),
        rne_post_constraint: true,
        model_functions_exact: false,
    };

    fn obs_dim(&self, sim: &Simulation) -> usize {
        let bodies = sim.data.cfrc_ext().len() - 1;
        joints_dim(sim, 2) + bodies * (10 + 6 + 6) + sim.init_qvel.len() - 6
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f64]) {
        let d = &sim.data;
        concat_into(
            obs,
            &[
                &d.qpos()[2..],
                d.qvel(),
                d.cinert()[1..].as_flattened(),
                d.cvel()[1..].as_flattened(),
                &d.qfrc_actuator()[6..],
                d.cfrc_ext()[1..].as_flattened(),
            ],
        );
    }

    fn before_step(&self, sim: &Simulation) -> f64 {
        Self::mass_center_x(sim)
    }

    fn outcome(
        &self,
        before: f64,
        sim: &Simulation,
        _s: &[f64],
        _a: &[f64],
        _sn: &[f64],
    ) -> (f64, bool) {
        let x_velocity = finite_difference(before, Self::mass_center_x(sim), sim.dt());
        let healthy = Self::healthy(sim.data.qpos()[2]);
        let rewards = 1.25 * x_velocity + healthy_bonus(healthy, 5.0);
        // Gymnasium's Humanoid charges the control cost on `data.ctrl`, the applied action.
        let ctrl_cost = 0.1 * sum_of_squares(sim.data.ctrl());
        let contact_cost = (5e-7 * sum_of_squares(sim.data.cfrc_ext().as_flattened())).min(10.0);
        (rewards - (ctrl_cost + contact_cost), !healthy)
    }

    /// On the observation: `s'[22]` (`qvel[0]`, the root's velocity) stands in for the
    /// center-of-mass velocity; the contact forces are the observation's last 78 values.
    fn reward(&self, _s: &[f64], a: &[f64], s_next: &[f64]) -> f64 {
        let healthy = Self::healthy(s_next[0]);
        let ctrl_cost = 0.1 * sum_of_squares(a);
        let contact_cost = (5e-7 * sum_of_squares(&s_next[s_next.len() - 78..])).min(10.0);
        1.25 * s_next[22] + healthy_bonus(healthy, 5.0) - (ctrl_cost + contact_cost)
    }

    fn is_terminal(&self, s_next: &[f64]) -> bool {
        !Self::healthy(s_next[0])
    }
}

/// `InvertedPendulum-v5`: reward 1 while the pole stays within ±0.2 rad; terminates when it
/// leaves or the observation is not finite. Exact on observations.
pub(crate) struct InvertedPendulumV5;

impl Definition for InvertedPendulumV5 {
    const CONFIG: Config = Config {
        name: "InvertedPendulum-v5",
        xml: "inverted_pendulum.xml",
        frame_skip: 2,
        horizon: 1000,
        qpos_noise: Noise::Uniform(0.01),
        qvel_noise: Noise::Uniform(0.01),
        rne_post_constraint: false,
        model_functions_exact: true,
    };

    fn obs_dim(&self, sim: &Simulation) -> usize {
        joints_dim(sim, 0)
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f64]) {
        observe_joints(sim, 0, None, obs)
    }

    fn reward(&self, _s: &[f64], _a: &[f64], s_next: &[f64]) -> f64 {
        if self.is_terminal(s_next) { 0.0 } else { 1.0 }
    }

    fn is_terminal(&self, s_next: &[f64]) -> bool {
        !s_next.iter().all(|x| x.is_finite()) || s_next[1].abs() > 0.2
    }
}
