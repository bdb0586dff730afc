"""rewsac's flat parameter layout, mapped onto Stable-Baselines3's SAC modules.

An MLP's parameters are, layer by layer, its weight (out x in, column-major) then its bias; the
twin critics are two such blocks, one after the other; the policy's last layer holds the mean rows,
then the log-std rows (SB3 keeps them as two Linear modules, `mu` and `log_std`).
"""
import numpy as np
import torch as th


def layer_dims(inp, hidden, out):
    dims = [inp] + list(hidden) + [out]
    return list(zip(dims[:-1], dims[1:]))


def mlp_len(inp, hidden, out):
    return sum(i * o + o for i, o in layer_dims(inp, hidden, out))


def linears(flat, inp, hidden, out):
    """[(W, b)] of an MLP from its flat parameters; W is out x in."""
    at, res = 0, []
    for fan_in, fan_out in layer_dims(inp, hidden, out):
        w = flat[at:at + fan_in * fan_out].reshape(fan_in, fan_out).T
        at += fan_in * fan_out
        res.append((w, flat[at:at + fan_out]))
        at += fan_out
    return res


def flatten(pairs):
    return np.concatenate([np.concatenate([w.T.reshape(-1), b]) for w, b in pairs])


def critic_linears(critic):
    return [[m for m in q if isinstance(m, th.nn.Linear)] for q in critic.q_networks]


def policy_linears(actor):
    return [m for m in actor.latent_pi if isinstance(m, th.nn.Linear)], actor.mu, actor.log_std


def critic_flat(critic):
    return np.concatenate([flatten([(m.weight.detach().numpy(), m.bias.detach().numpy()) for m in mods])
                           for mods in critic_linears(critic)])


def policy_flat(actor):
    latent, mu, log_std = policy_linears(actor)
    pairs = [(m.weight.detach().numpy(), m.bias.detach().numpy()) for m in latent]
    w = th.cat([mu.weight, log_std.weight]).detach().numpy()
    b = th.cat([mu.bias, log_std.bias]).detach().numpy()
    return flatten(pairs + [(w, b)])


def _copy(module, w, b):
    module.weight.copy_(th.as_tensor(np.array(w), dtype=module.weight.dtype))
    module.bias.copy_(th.as_tensor(np.array(b), dtype=module.bias.dtype))


def load_critic(critic, twin_flat, inp, hidden):
    """Writes rewsac's twin-critic vector [theta_Q1 | theta_Q2] into an SB3 critic."""
    per = mlp_len(inp, hidden, 1)
    with th.no_grad():
        for i, mods in enumerate(critic_linears(critic)):
            for m, (w, b) in zip(mods, linears(twin_flat[i * per:(i + 1) * per], inp, hidden, 1)):
                _copy(m, w, b)


def load_policy(actor, flat, obs_dim, act_dim, hidden):
    """Writes rewsac's policy vector into an SB3 actor."""
    latent, mu, log_std = policy_linears(actor)
    pairs = linears(flat, obs_dim, hidden, 2 * act_dim)
    with th.no_grad():
        for m, (w, b) in zip(latent, pairs[:-1]):
            _copy(m, w, b)
        w, b = pairs[-1]
        _copy(mu, w[:act_dim], b[:act_dim])
        _copy(log_std, w[act_dim:], b[act_dim:])
