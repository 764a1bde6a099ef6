#!/usr/bin/python3
"""TD3+BC on a D4RL Maze2D dataset plus RTDiff's synthetic transitions, streamed from a running
rtdiff coordinator into the replay buffer while the agent trains (docs/python.md).

A compact version of CORL's td3_bc.py (Fujimoto & Gu 2021): deterministic tanh actor, twin
critics, target networks with Polyak averaging, target policy smoothing, delayed actor updates,
the BC term weighted by alpha / mean|Q|, states normalised by the real data's mean and std. Each
batch takes `--synthetic-ratio` of its rows from the synthetic transitions received so far (none
until the first arrive). Evaluation is D4RL's, on rtdiff's MuJoCo Maze2D (rtdiff.evaluate).

    /usr/bin/python3 examples/python/td3bc_stream.py --server 127.0.0.1:50051 --model umaze \\
        --data out/quickstart/umaze.hdf5 --synthetic 100000 --updates 50000

Prints one line per evaluation and a JSON object last.
"""
import argparse
import copy
import json
import sys
import threading
import time

import h5py
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import rtdiff


def load_d4rl(path):
    """observations, actions, rewards, next_observations, dones from a D4RL-layout file (the next
    observation of a row is the next row's, as d4rl.qlearning_dataset; the last row of each
    episode is dropped when the file has no next_observations)."""
    with h5py.File(path, "r") as f:
        obs = f["observations"][()].astype(np.float32)
        act = f["actions"][()].astype(np.float32)
        rew = f["rewards"][()].astype(np.float32).reshape(-1)
        term = f["terminals"][()].astype(np.float32).reshape(-1)
        timeouts = f["timeouts"][()].astype(bool) if "timeouts" in f else np.zeros(len(obs), bool)
        if "next_observations" in f:
            nxt = f["next_observations"][()].astype(np.float32)
            keep = np.ones(len(obs), bool)
        else:
            nxt = np.concatenate([obs[1:], obs[-1:]])
            keep = ~timeouts
            keep[-1] = False
    return obs[keep], act[keep], rew[keep], nxt[keep], term[keep]


class SyntheticBuffer:
    """Rows appended by the streaming thread, sampled by the trainer; `size` only grows."""

    def __init__(self, capacity, obs_dim, action_dim):
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros((capacity, action_dim), np.float32)
        self.rew = np.zeros(capacity, np.float32)
        self.nxt = np.zeros((capacity, obs_dim), np.float32)
        self.done = np.zeros(capacity, np.float32)
        self.size = 0
        self.error = None

    def fill(self, stream):
        try:
            for b in stream:
                n, at = len(b["rewards"]), self.size
                self.obs[at:at + n] = b["observations"]
                self.act[at:at + n] = b["actions"]
                self.rew[at:at + n] = b["rewards"]
                self.nxt[at:at + n] = b["next_observations"]
                self.done[at:at + n] = b["terminals"]
                self.size = at + n  # published after the rows are written
        except rtdiff.RtdiffError as e:
            self.error = e


class Actor(nn.Module):
    def __init__(self, obs_dim, action_dim, hidden):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(obs_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                                 nn.ReLU(), nn.Linear(hidden, action_dim), nn.Tanh())

    def forward(self, s):
        return self.net(s)


class Critic(nn.Module):
    def __init__(self, obs_dim, action_dim, hidden):
        super().__init__()

        def q():
            return nn.Sequential(nn.Linear(obs_dim + action_dim, hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.q1, self.q2 = q(), q()

    def forward(self, s, a):
        sa = torch.cat([s, a], 1)
        return self.q1(sa), self.q2(sa)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--server", required=True, help="coordinator host:port")
    p.add_argument("--model", required=True, help="model name or name@version")
    p.add_argument("--data", required=True, help="the real dataset (D4RL-layout HDF5)")
    p.add_argument("--env", default="maze2d-umaze")
    p.add_argument("--synthetic", type=int, default=100000, help="synthetic transitions (0: none)")
    p.add_argument("--synthetic-ratio", type=float, default=0.25)
    p.add_argument("--synthesis-seed", type=int, default=1)
    p.add_argument("--sampling-steps", type=int, default=None, help="Heun steps (server default)")
    p.add_argument("--updates", type=int, default=50000)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--eval-every", type=int, default=5000)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rtdiff", default=None, help="the rtdiff binary (default: RTDIFF_BIN, PATH)")
    p.add_argument("--token-file", default=None)
    p.add_argument("--tls-ca", default=None)
    p.add_argument("--tls-cert", default=None)
    p.add_argument("--tls-key", default=None)
    a = p.parse_args(argv)

    torch.set_num_threads(1)  # small networks: one thread is fastest on these machines
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    obs, act, rew, nxt, done = load_d4rl(a.data)
    obs_dim, action_dim = obs.shape[1], act.shape[1]
    mean, std = obs.mean(0), obs.std(0) + 1e-3

    token = open(a.token_file).read().strip() if a.token_file else None
    client = rtdiff.Client(a.server, token=token, tls_ca=a.tls_ca, tls_cert=a.tls_cert,
                           tls_key=a.tls_key)
    synthetic = SyntheticBuffer(max(a.synthetic, 1), obs_dim, action_dim)
    filler = None
    if a.synthetic > 0:
        options = {} if a.sampling_steps is None else {"sampling_steps": a.sampling_steps}
        stream = client.synthesize(a.model, a.synthetic, seed=a.synthesis_seed, **options)
        filler = threading.Thread(target=synthetic.fill, args=(stream,), daemon=True)
        filler.start()

    actor = Actor(obs_dim, action_dim, a.hidden)
    critic = Critic(obs_dim, action_dim, a.hidden)
    actor_target, critic_target = copy.deepcopy(actor), copy.deepcopy(critic)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    critic_opt = torch.optim.Adam(critic.parameters(), lr=3e-4)
    gamma, tau, alpha, policy_noise, noise_clip, policy_freq = 0.99, 0.005, 2.5, 0.2, 0.5, 2
    t_mean, t_std = torch.from_numpy(mean), torch.from_numpy(std)

    def batch():
        n_syn = int(round(a.batch * a.synthetic_ratio)) if synthetic.size > 0 else 0
        i = rng.integers(0, len(obs), a.batch - n_syn)
        j = rng.integers(0, synthetic.size, n_syn) if n_syn else np.zeros(0, np.int64)
        cat = lambda real, syn: torch.from_numpy(np.concatenate([real[i], syn[j]]))  # noqa: E731
        s = (cat(obs, synthetic.obs) - t_mean) / t_std
        s2 = (cat(nxt, synthetic.nxt) - t_mean) / t_std
        return s, cat(act, synthetic.act), cat(rew, synthetic.rew)[:, None], s2, \
            cat(done, synthetic.done)[:, None]

    def policy(o):
        with torch.no_grad():
            s = (torch.from_numpy(o.astype(np.float32)) - t_mean) / t_std
            return actor(s[None])[0].numpy()

    curve = []
    start = time.monotonic()
    for step in range(1, a.updates + 1):
        s, u, r, s2, d = batch()
        with torch.no_grad():
            noise = (torch.randn_like(u) * policy_noise).clamp(-noise_clip, noise_clip)
            u2 = (actor_target(s2) + noise).clamp(-1, 1)
            q1t, q2t = critic_target(s2, u2)
            target = r + gamma * (1 - d) * torch.min(q1t, q2t)
        q1, q2 = critic(s, u)
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        critic_opt.zero_grad()
        critic_loss.backward()
        critic_opt.step()
        if step % policy_freq == 0:
            pi = actor(s)
            q = critic(s, pi)[0]
            lmbda = alpha / q.abs().mean().detach()
            actor_loss = -lmbda * q.mean() + F.mse_loss(pi, u)
            actor_opt.zero_grad()
            actor_loss.backward()
            actor_opt.step()
            with torch.no_grad():
                for net, tgt in ((actor, actor_target), (critic, critic_target)):
                    for w, wt in zip(net.parameters(), tgt.parameters()):
                        wt.mul_(1 - tau).add_(tau * w)
        if step % a.eval_every == 0 or step == a.updates:
            report = rtdiff.evaluate(policy, a.env, episodes=a.eval_episodes, seed=a.seed,
                                     binary=a.rtdiff)
            curve.append({"updates": step, "normalized_score": report["normalized_score"],
                          "normalized_stderr": report["normalized_stderr"],
                          "synthetic_transitions": synthetic.size})
            print("updates %d: normalized score %.1f ± %.1f, %d synthetic transitions so far, "
                  "%.0f updates/s" % (step, report["normalized_score"],
                                      report["normalized_stderr"], synthetic.size,
                                      step / (time.monotonic() - start)), flush=True)
    if filler is not None:
        filler.join()
    if synthetic.error is not None:
        print("synthesis failed: %s" % synthetic.error, file=sys.stderr)
        return 1
    print(json.dumps({"final_score": curve[-1]["normalized_score"], "curve": curve,
                      "updates": a.updates, "real_transitions": len(obs),
                      "synthetic_transitions": synthetic.size,
                      "updates_per_s": a.updates / (time.monotonic() - start)}))
    client.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
