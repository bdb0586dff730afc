//! Deterministic evaluation: episodes of `tanh μ(s)` on a separate task instance, and a check
//! of the critics against what those episodes earned ([`CriticCheck`]).

use serde::{Deserialize, Serialize};

use crate::algo::sac::Sac;
use crate::env::Task;
use crate::rng::{Role, stream};

/// Returns and lengths of one evaluation (a row of `metrics/eval.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Env steps of training when it ran.
    pub env_step: u64,
    /// Mean episode return.
    pub return_mean: f64,
    /// Population standard deviation of the returns.
    pub return_std: f64,
    /// Mean episode length.
    pub length_mean: f64,
    /// Every episode's return.
    pub returns: Vec<f64>,
    /// Every episode's length.
    pub lengths: Vec<u64>,
}

/// The critics' estimate against the return actually earned, over an evaluation's visited
/// states: `min(Q₁, Q₂)(s_t, a_t)` and the discounted return-to-go `G_t = Σ_k γᵏ r_{t+k}` of the
/// deterministic policy. States whose return-to-go a time limit cut off (the missing tail
/// would weigh more than 1 %, `γ^{T−t} > 0.01`) are left out; after a termination every state
/// counts. `q_mean − return_to_go_mean` is the critics' bias plus what soft Q adds for the
/// stochastic policy's entropy (about `α · H / (1 − γ)`: large early, while α is large). A gap
/// that is large while α is small is overestimation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CriticCheck {
    /// Mean `min(Q₁, Q₂)(s_t, a_t)` over the counted states.
    pub q_mean: f64,
    /// Mean discounted return-to-go over the same states.
    pub return_to_go_mean: f64,
    /// States counted.
    pub states: u64,
}

/// The visited states of one episode, for the [`CriticCheck`].
#[derive(Default)]
struct Visited {
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f64>,
    q: Vec<f32>,
}

/// Sums of the [`CriticCheck`] over episodes.
#[derive(Default)]
struct CriticSums {
    q: f64,
    return_to_go: f64,
    states: u64,
}

impl CriticSums {
    /// Adds an episode's counted states (`terminated`: it did not end at a time limit).
    fn add_episode(&mut self, sac: &mut Sac<f32>, v: &mut Visited, gamma: f64, terminated: bool) {
        let len = v.rewards.len();
        let counted = if terminated {
            len
        } else {
            // γ^{T−t} ≤ 0.01 ⇔ T − t ≥ ln 0.01 / ln γ.
            let tail = if gamma < 1.0 { (0.01f64.ln() / gamma.ln()).ceil() as usize } else { len };
            len.saturating_sub(tail)
        };
        if counted == 0 {
            return;
        }
        // Only the counted states need their Q (they are the episode's first `counted`).
        v.q.resize(counted, 0.0);
        sac.q_min(&v.obs, &v.actions, counted, &mut v.q);
        let mut to_go = 0.0;
        for t in (0..len).rev() {
            to_go = v.rewards[t] + gamma * to_go;
            if t < counted {
                self.q += f64::from(v.q[t]);
                self.return_to_go += to_go;
            }
        }
        self.states += counted as u64;
    }

    fn check(&self) -> Option<CriticCheck> {
        (self.states > 0).then(|| CriticCheck {
            q_mean: self.q / self.states as f64,
            return_to_go_mean: self.return_to_go / self.states as f64,
            states: self.states,
        })
    }
}

/// Runs `episodes` episodes of the deterministic policy; with `critic_gamma = Some(γ)` it also
/// checks the critics against the earned returns (see [`CriticCheck`]). Episode `e` of
/// evaluation number `eval_id` resets from the stream `(seed, Evaluation, eval_id · 2¹⁶ + e)`,
/// so evaluations never touch the training streams and repeat exactly.
pub fn evaluate(
    task: &mut dyn Task,
    sac: &mut Sac<f32>,
    episodes: usize,
    seed: u64,
    eval_id: u64,
    env_step: u64,
    critic_gamma: Option<f64>,
) -> anyhow::Result<(EvalResult, Option<CriticCheck>)> {
    let spec = task.spec().clone();
    let (mut obs, mut unit) = (vec![0.0f32; spec.obs_dim], vec![0.0f32; spec.act_dim]);
    let mut action = vec![0.0f64; spec.act_dim];
    let (mut returns, mut lengths) = (Vec::with_capacity(episodes), Vec::with_capacity(episodes));
    let (mut visited, mut critic) = (Visited::default(), CriticSums::default());
    for e in 0..episodes {
        task.reset(&mut stream(seed, Role::Evaluation, (eval_id << 16) + e as u64));
        let (mut ret, mut len) = (0.0, 0u64);
        visited.obs.clear();
        visited.actions.clear();
        visited.rewards.clear();
        loop {
            task.observation_f32(&mut obs);
            sac.act(&obs, 1, None, 1.0, &mut unit);
            spec.action_from_unit(&unit, &mut action);
            let step = task.step(&action)?;
            if critic_gamma.is_some() {
                visited.obs.extend_from_slice(&obs);
                visited.actions.extend_from_slice(&unit);
                visited.rewards.push(step.reward);
            }
            ret += step.reward;
            len += 1;
            if step.terminated || step.truncated {
                if let Some(gamma) = critic_gamma {
                    critic.add_episode(sac, &mut visited, gamma, step.terminated);
                }
                break;
            }
        }
        returns.push(ret);
        lengths.push(len);
    }
    let n = episodes.max(1) as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
    let result = EvalResult {
        env_step,
        return_mean: mean,
        return_std: var.sqrt(),
        length_mean: lengths.iter().sum::<u64>() as f64 / n,
        returns,
        lengths,
    };
    Ok((result, critic.check()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Overrides, Preset, resolve};

    fn episode(len: usize, obs_dim: usize, act_dim: usize) -> Visited {
        let wave = |i: usize| ((i as f32) * 0.37).sin();
        Visited {
            obs: (0..len * obs_dim).map(wave).collect(),
            actions: (0..len * act_dim).map(|i| 0.5 * wave(i + 7)).collect(),
            rewards: (0..len).map(|t| 1.0 + t as f64).collect(),
            q: Vec::new(),
        }
    }

    #[test]
    fn critic_check_follows_the_return_to_go_formula() {
        let config = resolve(Preset::Smoke, &Overrides::default()).unwrap();
        let (obs_dim, act_dim) = (3, 2);
        let mut sac = Sac::<f32>::initial(obs_dim, act_dim, &config.sac, 1);
        let (len, gamma) = (10, 0.5f64);
        let mut v = episode(len, obs_dim, act_dim);
        let mut q = vec![0.0f32; len];
        sac.q_min(&v.obs, &v.actions, len, &mut q);
        let to_go =
            |t: usize| (t..len).map(|k| gamma.powi((k - t) as i32) * (1.0 + k as f64)).sum::<f64>();
        let mean = |n: usize, f: &dyn Fn(usize) -> f64| (0..n).map(f).sum::<f64>() / n as f64;

        // A terminated episode: every state counts.
        let mut sums = CriticSums::default();
        sums.add_episode(&mut sac, &mut v, gamma, true);
        let check = sums.check().unwrap();
        assert_eq!(check.states, 10);
        assert!((check.return_to_go_mean - mean(len, &to_go)).abs() < 1e-12);
        assert!((check.q_mean - mean(len, &|t| f64::from(q[t]))).abs() < 1e-6);

        // Cut off by a time limit: 0.5⁷ < 0.01 < 0.5⁶, so the last 7 states are left out.
        let mut sums = CriticSums::default();
        sums.add_episode(&mut sac, &mut v, gamma, false);
        let check = sums.check().unwrap();
        assert_eq!(check.states, 3);
        assert!((check.return_to_go_mean - mean(3, &to_go)).abs() < 1e-12);

        // Too short to count anything.
        let mut short = episode(5, obs_dim, act_dim);
        let mut sums = CriticSums::default();
        sums.add_episode(&mut sac, &mut short, gamma, false);
        assert_eq!(sums.check(), None);
    }
}
