"""Reading a rewsac SAC trace (common/src/train/trace.rs) and measuring one run against another,
and SB3's tanh-Gaussian sample on given noise: what the lockstep tools share."""
import numpy as np
import torch as th


def values(trace, name, width, partial=False):
    """The rows of `trace/name.f64` (little-endian f64), `width` values each, memory-mapped. With
    `partial`, a file still being written is read up to its last whole row (otherwise a partial
    row is an error)."""
    flat = np.memmap(f"{trace}/{name}.f64", dtype="<f8", mode="r")
    if partial:
        flat = flat[:len(flat) // width * width]
    return flat.reshape(-1, width)


def relative(ours, theirs):
    """The largest difference over the largest value of `theirs`."""
    return float(np.max(np.abs(ours - theirs)) / max(np.max(np.abs(theirs)), 1e-300))


def sample_with_noise(actor, obs, noise):
    """SB3's `actor.action_log_prob(obs)` with the Gaussian noise `noise` instead of a draw."""
    mean, log_std, _ = actor.get_action_dist_params(obs)
    dist = actor.action_dist.proba_distribution(mean, log_std)
    dist.gaussian_actions = dist.distribution.loc + noise * dist.distribution.scale
    actions = th.tanh(dist.gaussian_actions)
    return actions, dist.log_prob(actions, dist.gaussian_actions)
