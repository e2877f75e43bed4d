#!/usr/bin/env python3
"""One SAC / CG-SAC learner update in eager PyTorch from Python: the reference of `server bench`.

Haarnoja et al., "Soft Actor-Critic Algorithms and Applications", arXiv:1812.05905 (2018), with
the CG-SAC temperature floor (paper section IV-B, Algorithm 1). The same mathematics as
server/src/learner/sac.rs, written the idiomatic CleanRL way (nn.Linear, two critic modules,
torch.optim.Adam, loss.backward()):

1. y = r + gamma (1 - d) (min_c Qtarget_c(s', a') - alpha log pi(a'|s')),  a' ~ pi(.|s')
2. critics: 1/2 mean (Q_c(s, a) - y)^2, c = 1, 2, one Adam step
3. actor: mean(alpha log pi(a|s) - min_c Q_c(s, a)), a = tanh(mu + sigma eps)
4. temperature: -log alpha (mean log pi + H), Adam, then log alpha >= log alpha_min
5. targets: phi_hat <- tau phi + (1 - tau) phi_hat

Sizes: actor 22 -> 256 -> 256 -> 14, critics 29 -> 256 -> 256 -> 1, batch 512 (paper table).
Prints `updates_per_s=<float>` as its last line.
"""

import argparse
import json
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

OBS, ACT = 22, 7
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
HALF_LN_2PI = 0.5 * math.log(2 * math.pi)


class Actor(nn.Module):
    def __init__(self, hidden):
        super().__init__()
        self.fc1 = nn.Linear(OBS, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.head = nn.Linear(hidden, 2 * ACT)

    def forward(self, obs):
        x = F.relu(self.fc1(obs))
        x = F.relu(self.fc2(x))
        out = self.head(x)
        return out[:, :ACT], out[:, ACT:].clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, obs, eps):
        mean, log_std = self(obs)
        u = mean + log_std.exp() * eps
        # log(1 - tanh^2 u) = 2 (log 2 - u - softplus(-2u))
        log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
        log_prob = (-0.5 * eps.pow(2) - log_std - HALF_LN_2PI - log_det).sum(1, keepdim=True)
        return torch.tanh(u), log_prob


def critic(hidden):
    return nn.Sequential(
        nn.Linear(OBS + ACT, hidden), nn.ReLU(),
        nn.Linear(hidden, hidden), nn.ReLU(),
        nn.Linear(hidden, 1),
    )


class Sac:
    def __init__(self, hidden=256, lr=3e-4, gamma=0.99, tau=0.005, alpha_min=0.05):
        self.actor = Actor(hidden)
        self.qf1, self.qf2 = critic(hidden), critic(hidden)
        self.qf1_target, self.qf2_target = critic(hidden), critic(hidden)
        self.qf1_target.load_state_dict(self.qf1.state_dict())
        self.qf2_target.load_state_dict(self.qf2.state_dict())
        self.q_optimizer = torch.optim.Adam(
            list(self.qf1.parameters()) + list(self.qf2.parameters()), lr=lr)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.log_alpha = torch.full((1,), math.log(0.2), requires_grad=True)
        self.a_optimizer = torch.optim.Adam([self.log_alpha], lr=lr)
        self.target_entropy = -float(ACT)
        self.gamma, self.tau, self.log_alpha_min = gamma, tau, math.log(alpha_min)

    def update(self, obs, actions, rewards, next_obs, dones):
        alpha = self.log_alpha.exp().item()
        eps_next = torch.randn(obs.shape[0], ACT)
        eps = torch.randn(obs.shape[0], ACT)
        with torch.no_grad():
            next_a, next_log_pi = self.actor.sample(next_obs, eps_next)
            sa_next = torch.cat([next_obs, next_a], 1)
            min_q_next = torch.min(self.qf1_target(sa_next), self.qf2_target(sa_next))
            y = rewards + (1 - dones) * self.gamma * (min_q_next - alpha * next_log_pi)

        sa = torch.cat([obs, actions], 1)
        qf1_a, qf2_a = self.qf1(sa), self.qf2(sa)
        qf1_loss = 0.5 * (qf1_a - y).pow(2).mean()
        qf2_loss = 0.5 * (qf2_a - y).pow(2).mean()
        self.q_optimizer.zero_grad()
        (qf1_loss + qf2_loss).backward()
        self.q_optimizer.step()

        pi, log_pi = self.actor.sample(obs, eps)
        sa_pi = torch.cat([obs, pi], 1)
        min_q_pi = torch.min(self.qf1(sa_pi), self.qf2(sa_pi))
        actor_loss = (alpha * log_pi - min_q_pi).mean()
        self.actor_optimizer.zero_grad()
        actor_loss.backward()
        self.actor_optimizer.step()

        alpha_loss = (-self.log_alpha * (log_pi.detach() + self.target_entropy)).mean()
        self.a_optimizer.zero_grad()
        alpha_loss.backward()
        self.a_optimizer.step()
        with torch.no_grad():
            self.log_alpha.clamp_(min=self.log_alpha_min)

        with torch.no_grad():
            for net, target in ((self.qf1, self.qf1_target), (self.qf2, self.qf2_target)):
                for p, tp in zip(net.parameters(), target.parameters()):
                    tp.data.mul_(1 - self.tau).add_(self.tau * p.data)
        return qf1_loss.item(), qf2_loss.item(), actor_loss.item()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--iters", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--replay", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)

    # A replay of random transitions; sampling is part of the timed update, as in the server.
    n = args.replay
    obs, next_obs = torch.randn(n, OBS), torch.randn(n, OBS)
    actions = torch.rand(n, ACT) * 2 - 1
    rewards = torch.rand(n, 1) - 0.5
    dones = (torch.rand(n, 1) < 0.02).float()
    sac = Sac()

    def step():
        idx = torch.randint(0, n, (args.batch,))
        sac.update(obs[idx], actions[idx], rewards[idx], next_obs[idx], dones[idx])

    for _ in range(args.warmup):
        step()
    t0 = time.perf_counter()
    for _ in range(args.iters):
        step()
    dt = time.perf_counter() - t0
    info = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "batch": args.batch,
        "iters": args.iters,
        "seconds": dt,
    }
    print(json.dumps(info))
    print(f"updates_per_s={args.iters / dt:.3f}")


if __name__ == "__main__":
    main()
