#!/usr/bin/env python3
r"""PyTorch reference for kerb's PPO and CPO update benchmarks (optional; needs Debian's python3-torch).

What is timed: one policy update plus the critics' regressions, on synthetic lane-keeping-sized data
(2 observations, 1 action), with the networks kerb uses (2 x 100 ELU hidden layers, linear output;
policy mean = centre + half_range tanh(z_mu) with the action bounds +-0.785, std = 1e-3 +
softplus(z_sigma + bias), bias so that std = 0.2 at z_sigma = 0). The same work as the C++ benchmarks
in bench/algorithms_bench.cpp, under names that map onto them:

  ppo_update_with_value_fit   <->  BM_PpoUpdateWithValueFit/batch:B/float:F      (B = 64, 1024)
      Advantages standardized; 10 epochs of a fresh random permutation in minibatches of 64 of the
      clipped surrogate (clip 0.2), Adam lr 1e-4 with the gradient norm clipped to 0.5; then the mean
      KL, the entropy and the clipped surrogate on the whole batch (no gradients); then the value
      critic fitted to its targets: 0.5 mean squared error, Adam lr 1e-3, 10 epochs of minibatches
      of 64, and its loss on the whole batch.

  cpo_update_with_critics     <->  BM_CpoUpdateWithCritics/batch:B/threads:T/float:F/auto:0
                                                                     (B = 64, 1024, 16384)
      Reward advantages standardized, risk advantages centred, c = J_risk - limit = 0.9 - 1.0; one
      forward pass; g and b, the gradients of mean(rho A) and mean(rho A_risk); two conjugate-gradient
      solves (F + 0.1 I) x = g and (F + 0.1 I) p = b of exactly 15 iterations from 0 (no early stop);
      q, r, s and CPO's linearized step (all 5 cases of the dual, ported from
      algorithms/src/cpo_step.cpp); a backtracking line search (fractions 0.8^j, up to 15) on the
      exact surrogates and mean KL, accepted when KL <= delta = 1e-3, the risk surrogate rose by at
      most max(-c, 0) and (cases 2-4) the reward surrogate did not fall: on this data the first trial
      is accepted, as in the C++ benchmark; then the value and risk critics each fitted as above.

  F v, the Fisher-vector product, is exact. Default (--fvp hessian): the Hessian of the mean KL
  KL(pi_old || pi_theta) at theta_old by double backprop (omnisafe's form), with the forward pass and
  the KL gradient's graph built once per update and reused by all 30 products (kerb likewise reuses
  one forward pass per chunk). --fvp jmj: the J^T M J form (J the Jacobian of (mean, std), M =
  diag(1/std^2, 2/std^2) / B), J v by the double-vjp trick; the same matrix at theta_old, and with
  this torch about 2-2.5 times faster per CPO update (ELU's double backward is slow), so say which
  form a ratio is against.

Each update starts from the same policy parameters (as in the C++ loop); the optimizers' state and the
critics' parameters carry over between updates, as there. Data: torch.manual_seed(1) per benchmark;
states uniform in [-1, 1), actions sampled from the initial policy, advantages, risk advantages and
critic targets uniform in [-1, 1) (PPO: risk advantages zero). Initialization as kerb's Mlp::init:
normal weights with gain sqrt(2) / sqrt(fan_in) (output layer: 0.01 / sqrt(fan_in) for the policy,
1 / sqrt(fan_in) for the critics), zero biases.

Timing: for each benchmark --warmup untimed updates (default 1), then --repetitions updates timed
one by one with time.perf_counter; the table gives the median (and min, max) milliseconds per
update. The C++ figures are Google Benchmark's means over many iterations per repetition, so compare
medians over repetitions of each. Threads: torch.set_num_threads(T) (intra-op threads); compare
--threads 1 with the C++ threads:1 rows and --threads 2 with threads:2 (the C++ PPO benchmark has no
thread argument: 1 thread). A CPO update at batch 16384 takes 10-15 s here, so a full run at
--repetitions 5 takes about 1.5-2 minutes; --filter and --warmup 0 shorten it.

Where this differs from the C++ benchmark (none of it changes the networks' work much):
  * float32 here is float32 throughout; kerb's float:1 runs the network passes in float but keeps
    the parameters, Adam's moments and the conjugate-gradient vectors in double.
  * The diagnostics after the update are computed from one forward pass without gradients; kerb's
    PPO makes three full-batch forward passes and one reverse pass for them, and its CPO one more
    forward pass (the Fisher products' chunks) and one for the entropy.
  * kerb splits CPO's Fisher products and line search into chunks of 256 samples for its thread
    pool; here every operation is on the whole batch, threaded inside torch.
  * kerb's Fisher product is a forward-mode Jacobian-vector product and one reverse pass; torch
    here uses double backprop (either form above).
  * The random streams are torch's, not kerb's Rng: the same distributions, not the same numbers.

Before timing, light checks in float64 on a batch of 64 (skip with --no-check): F v against a
central finite difference of the KL gradient, both F v forms against each other, and that the CPO
step's predicted 1/2 x^T (F + 0.1 I) x equals delta (to 1e-3 relative) and its measured KL is about
delta (1e-3); the timed CPO runs are also checked for 30 Fisher products, one accepted line-search
trial and a KL in (0.5 delta, delta].

Run (Debian's python3-torch installs for /usr/bin/python3; nice it on a shared machine):
  apt-get install python3-torch
  nice -n 19 /usr/bin/python3 bench/torch_reference.py --repetitions 5 --json torch_reference.json
  /usr/bin/python3 bench/torch_reference.py --threads 2 --filter 'cpo.*batch:(1024|16384)'
  /usr/bin/python3 bench/torch_reference.py --float64          # the C++ float:0 rows
and the C++ side: build/release/bench/kerb_bench --benchmark_filter='Ppo|Cpo' --benchmark_repetitions=3
--benchmark_report_aggregates_only=true.

The JSON file (--json FILE) is a list with one object per benchmark: {"name", "batch", "dtype",
"threads", "ms_median", "ms_min", "ms_max", "repetitions", "torch_version"}.

BLAS: PyTorch's speed here depends on the BLAS it is linked to. Debian's python3-torch calls the
system libblas.so.3, which is the reference (netlib) BLAS unless an optimized one is installed (on
the development machine: 3 GFLOP/s for a 1024 x 100 by 100 x 100 float product, against 80 with
OpenBLAS), and that inflates the PyTorch times (about 2-4 times here) and so kerb's ratio. For a fair
reference install OpenBLAS (`apt-get install libopenblas0-pthread`, which takes over libblas.so.3
through update-alternatives), or, without changing the system, unpack its package and point the
loader at it:
  apt-get download libopenblas0-pthread && dpkg-deb -x libopenblas0-pthread_*.deb /tmp/openblas
  LD_LIBRARY_PATH=/tmp/openblas/usr/lib/x86_64-linux-gnu/openblas-pthread \
      /usr/bin/python3 bench/torch_reference.py
The header of the table names the library in use and warns about the netlib one. The script sets
OPENBLAS_NUM_THREADS to --threads unless it is already set.

Exit status: 0 on success, 1 if a check fails, 2 if PyTorch is missing or the arguments are bad.
"""
import argparse
import json
import math
import os
import re
import statistics
import sys
import time

# kerb's settings (agents/include/kerb/agents/{policy,critic,adam}.hpp, algorithms/include/kerb/
# algorithms/{ppo,cpo,cpo_step}.hpp) and the benchmark's sizes (bench/algorithms_bench.cpp).
OBS_DIM = 2
ACT_DIM = 1
ACTION_LOW, ACTION_HIGH = -0.785, 0.785
HIDDEN = (100, 100)
INIT_STD = 0.2
STD_FLOOR = 1e-3
POLICY_OUTPUT_SCALE = 0.01
CRITIC_OUTPUT_SCALE = 1.0
HALF_LOG_TWO_PI = 0.91893853320467274178

PPO_CLIP = 0.2
PPO_LR = 1e-4
PPO_EPOCHS = 10
PPO_MINIBATCH = 64
PPO_MAX_GRAD_NORM = 0.5

CRITIC_LR = 1e-3
CRITIC_EPOCHS = 10
CRITIC_MINIBATCH = 64

CPO_MAX_KL = 1e-3
CPO_DAMPING = 0.1
CPO_CG_ITERATIONS = 15
CPO_LINE_SEARCH_STEPS = 15
CPO_LINE_SEARCH_RATIO = 0.8
CPO_RISK_ESTIMATE = 0.9
CPO_RISK_LIMIT = 1.0
S_SMALLEST = sys.float_info.min  # s below this (or 2 delta / s overflowing): no direction moves the risk
Q_NEGLIGIBLE = 1e-16
RELATIVE = 1e-12

PPO_BATCHES = (64, 1024)
CPO_BATCHES = (64, 1024, 16384)

torch = None  # imported in main(), after the arguments are parsed (so --help works without it)


def parse_args(argv):
    p = argparse.ArgumentParser(
        description="Time PyTorch versions of kerb's PPO and CPO updates (see the module docstring).")
    p.add_argument("--json", metavar="FILE", help="also write the results as JSON to FILE")
    p.add_argument("--repetitions", type=int, default=10, metavar="N",
                   help="timed updates per benchmark after one warm-up (default 10)")
    p.add_argument("--warmup", type=int, default=1, metavar="W",
                   help="untimed updates before the timed ones (default 1)")
    p.add_argument("--threads", type=int, default=1, metavar="T",
                   help="torch.set_num_threads(T), and OPENBLAS_NUM_THREADS unless set (default 1)")
    p.add_argument("--float64", action="store_true", help="double precision (default: float32)")
    p.add_argument("--fvp", choices=("hessian", "jmj"), default="hessian",
                   help="Fisher-vector product: Hessian of the mean KL by double backprop (default) "
                        "or the J^T M J form")
    p.add_argument("--filter", metavar="REGEX",
                   help="run only benchmarks whose 'name/batch:B' matches REGEX (re.search)")
    p.add_argument("--no-check", action="store_true", help="skip the float64 correctness checks")
    args = p.parse_args(argv)
    if args.repetitions < 1:
        p.error("--repetitions must be >= 1")
    if args.warmup < 0:
        p.error("--warmup must be >= 0")
    if args.threads < 1:
        p.error("--threads must be >= 1")
    if args.filter is not None:
        try:
            re.compile(args.filter)
        except re.error as e:
            p.error(f"--filter: {e}")
    return args


# ---------------------------------------------------------------------------------------------
# Networks and the Gaussian policy


def make_mlp(out_dim, output_scale, dtype):
    sizes = (OBS_DIM,) + HIDDEN + (out_dim,)
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1], dtype=dtype))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ELU())
    net = torch.nn.Sequential(*layers)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():  # kerb's Mlp::init
        for k, lin in enumerate(linears):
            gain = output_scale if k == len(linears) - 1 else math.sqrt(2.0)
            lin.weight.normal_(0.0, gain / math.sqrt(lin.in_features))
            lin.bias.zero_()
    return net


CENTRE = 0.5 * (ACTION_LOW + ACTION_HIGH)
HALF_RANGE = 0.5 * (ACTION_HIGH - ACTION_LOW)
# softplus^-1(init_std - floor) = x + log(1 - e^-x)
SIGMA_BIAS = (INIT_STD - STD_FLOOR) + math.log(-math.expm1(-(INIT_STD - STD_FLOOR)))


def distribution(policy, obs):
    """(mean, std), each B x act_dim, of the policy network's outputs."""
    z = policy(obs)
    mean = CENTRE + HALF_RANGE * torch.tanh(z[:, :ACT_DIM])
    std = STD_FLOOR + torch.nn.functional.softplus(z[:, ACT_DIM:] + SIGMA_BIAS)
    return mean, std


def log_prob(mean, std, actions):
    u = (actions - mean) / std
    return (-0.5 * u * u - torch.log(std) - HALF_LOG_TWO_PI).sum(-1)


def kl_per_sample(old_mean, old_std, mean, std):
    """KL(N(old_mean, old_std^2) || N(mean, std^2)), summed over the action entries."""
    return (torch.log(std / old_std) + (old_std * old_std + (old_mean - mean) ** 2) / (2.0 * std * std)
            - 0.5).sum(-1)


def entropy_per_sample(std):
    return (torch.log(std) + 0.5 + HALF_LOG_TWO_PI).sum(-1)


def flat(tensors):
    return torch.cat([t.reshape(-1) for t in tensors])


def set_flat(params, vector):
    with torch.no_grad():
        offset = 0
        for p in params:
            n = p.numel()
            p.copy_(vector[offset:offset + n].view_as(p))
            offset += n


def uniform(shape, dtype):
    return 2.0 * torch.rand(shape, dtype=dtype) - 1.0


class Setup:
    """One benchmark's networks and synthetic samples (torch.manual_seed(1), as the C++ Rng(1))."""

    def __init__(self, batch, dtype, risk):
        torch.manual_seed(1)
        self.dtype = dtype
        self.policy = make_mlp(2 * ACT_DIM, POLICY_OUTPUT_SCALE, dtype)
        self.params = list(self.policy.parameters())
        self.value = make_mlp(1, CRITIC_OUTPUT_SCALE, dtype)
        self.risk = make_mlp(1, CRITIC_OUTPUT_SCALE, dtype) if risk else None
        self.obs = uniform((batch, OBS_DIM), dtype)
        with torch.no_grad():
            mean, std = distribution(self.policy, self.obs)
            self.actions = mean + std * torch.randn(mean.shape, dtype=dtype)
            self.old_mean, self.old_std = mean, std
            self.old_log_probs = log_prob(mean, std, self.actions)
        self.rewards = uniform((batch,), dtype)  # drawn as the C++ does; unused by the updates
        self.advantages = uniform((batch,), dtype)
        self.risk_advantages = uniform((batch,), dtype) if risk else torch.zeros(batch, dtype=dtype)
        self.targets = uniform((batch,), dtype)
        self.start = flat(self.params).detach().clone()

    def reset_policy(self):
        set_flat(self.params, self.start)


def standardized(x):
    mean = x.mean()
    sd = torch.sqrt(((x - mean) ** 2).mean())
    return (x - mean) / (sd + 1e-8)


# ---------------------------------------------------------------------------------------------
# Critic fit and PPO


def critic_fit(critic, optimizer, obs, targets, epochs=CRITIC_EPOCHS, minibatch=CRITIC_MINIBATCH):
    """kerb's Critic::fit: 0.5 mean squared error, fresh permutation per epoch; returns the final loss."""
    n = obs.shape[0]
    for _ in range(epochs):
        order = torch.randperm(n)
        for start in range(0, n, minibatch):
            idx = order[start:start + minibatch]
            prediction = critic(obs[idx]).squeeze(-1)
            loss = 0.5 * ((prediction - targets[idx]) ** 2).mean()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
    with torch.no_grad():
        return (0.5 * ((critic(obs).squeeze(-1) - targets) ** 2).mean()).item()


def clipped_surrogate(log_probs, old_log_probs, advantages):
    ratio = torch.exp(log_probs - old_log_probs)
    return torch.min(ratio * advantages,
                     torch.clamp(ratio, 1.0 - PPO_CLIP, 1.0 + PPO_CLIP) * advantages).mean()


def ppo_update(s, optimizer):
    """kerb's Ppo::update (entropy_coef 0, target_kl 0); returns its diagnostics."""
    adv = standardized(s.advantages)
    n = s.obs.shape[0]
    for _ in range(PPO_EPOCHS):
        order = torch.randperm(n)
        for start in range(0, n, PPO_MINIBATCH):
            idx = order[start:start + PPO_MINIBATCH]
            mean, std = distribution(s.policy, s.obs[idx])
            surrogate = clipped_surrogate(log_prob(mean, std, s.actions[idx]), s.old_log_probs[idx], adv[idx])
            optimizer.zero_grad(set_to_none=True)
            (-surrogate).backward()
            torch.nn.utils.clip_grad_norm_(s.params, PPO_MAX_GRAD_NORM)
            optimizer.step()
    with torch.no_grad():
        mean, std = distribution(s.policy, s.obs)
        kl = kl_per_sample(s.old_mean, s.old_std, mean, std).mean().item()
        entropy = entropy_per_sample(std).mean().item()
        surrogate = clipped_surrogate(log_prob(mean, std, s.actions), s.old_log_probs, adv).item()
    return {"kl": kl, "entropy": entropy, "surrogate_after": surrogate}


# ---------------------------------------------------------------------------------------------
# CPO


def fisher_operator(params, mean, std, form, damping=CPO_DAMPING):
    """v -> (F + damping I) v at the parameters of the forward pass that gave (mean, std), whose
    graph is kept and reused by every product."""
    n = mean.shape[0]
    if form == "hessian":
        kl = kl_per_sample(mean.detach(), std.detach(), mean, std).mean()
        kl_grad = flat(torch.autograd.grad(kl, params, create_graph=True))

        def apply(v):
            return flat(torch.autograd.grad(kl_grad @ v, params, retain_graph=True)) + damping * v
        return apply
    # J^T M J: J of out = (mean, std) by the double-vjp trick (J^T u is linear in u, so d/du of
    # (J^T u) . v is J v); M the Gaussian's Fisher metric in (mean, std), over the batch.
    out = torch.cat([mean, std], dim=-1)
    u = torch.zeros_like(out, requires_grad=True)
    jt_u = torch.autograd.grad(out, params, grad_outputs=u, create_graph=True)
    inv_var = 1.0 / (std.detach() ** 2)
    metric = torch.cat([inv_var, 2.0 * inv_var], dim=-1) / n
    shapes = [p.shape for p in params]
    sizes = [p.numel() for p in params]

    def apply(v):
        pieces = [piece.view(shape) for piece, shape in zip(torch.split(v, sizes), shapes)]
        jv = torch.autograd.grad(jt_u, u, grad_outputs=pieces, retain_graph=True)[0]
        product = torch.autograd.grad(out, params, grad_outputs=metric * jv, retain_graph=True)
        return flat(product) + damping * v
    return apply


def conjugate_gradient(apply, b, iterations=CPO_CG_ITERATIONS):
    """kerb's conjugate_gradient with tolerance 0: `iterations` products unless rr reaches 0 or the
    curvature is not positive. Returns (x, finite, products)."""
    x = torch.zeros_like(b)
    r = b.clone()
    d = b.clone()
    rr = (r @ r).item()
    finite = True
    products = 0
    for _ in range(iterations):
        if not rr > 0.0:
            break
        ad = apply(d)
        products += 1
        curvature = (d @ ad).item()
        if not (math.isfinite(curvature) and curvature > 0.0):
            finite = math.isfinite(curvature)
            break
        alpha = rr / curvature
        x += alpha * d
        r -= alpha * ad
        rr_next = (r @ r).item()
        d = r + (rr_next / rr) * d
        rr = rr_next
    finite = finite and math.isfinite(rr) and bool(torch.isfinite(x).all())
    return x, finite, products


def _minimize_region(a, b, constant, lo, hi):
    """min of 1/2 (a / lambda + b lambda) + constant over lambda in [lo, hi]: (exists, lambda, dual)."""
    free = math.sqrt(a / b) if b > 0.0 else math.inf
    lam = min(max(free, lo), hi)
    if lam == 0.0:
        return True, 0.0, constant
    if math.isinf(lam):
        return False, lam, math.inf
    return True, lam, 0.5 * (a / lam + b * lam) + constant


def linearized_step(q, r, s, c, delta, b_norm_sq):
    """CPO's linearized step, ported from algorithms/src/cpo_step.cpp (the maximization form).
    Returns dict(case, coef_g, coef_b, lam, nu); case 0 recovery, 1 infeasible dual, 2 partly
    feasible, 3 wholly feasible, 4 no constraint, 5 no step, 6 invalid."""
    out = {"case": 6, "coef_g": 0.0, "coef_b": 0.0, "lam": 0.0, "nu": 0.0}
    if not all(math.isfinite(v) for v in (q, r, s, c, delta, b_norm_sq)) or not delta > 0.0:
        return out
    if q < 0.0 or s < 0.0 or b_norm_sq < 0.0:
        return out

    def trust_region(case):
        if q <= Q_NEGLIGIBLE:
            return dict(out, case=5)
        return dict(out, case=case, coef_g=math.sqrt(2.0 * delta / q), lam=math.sqrt(q / (2.0 * delta)))

    two_delta = 2.0 * delta
    if not s >= S_SMALLEST or not math.isfinite(two_delta / s):
        return dict(out, case=5) if c > 0.0 else trust_region(4)
    big_b = two_delta - c * c / s
    if c < 0.0 and big_b < 0.0:
        return trust_region(3)
    if c >= 0.0 and big_b < 0.0:
        return dict(out, case=0, coef_b=-math.sqrt(two_delta / s))
    if c >= 0.0 and big_b <= RELATIVE * two_delta:
        return dict(out, case=1, coef_b=-c / s, lam=math.inf, nu=math.inf)
    case = 1 if c >= 0.0 else 2
    big_a = q - r * r / s
    if big_a <= RELATIVE * q:
        big_a = 0.0
    qq = 0.0 if q <= Q_NEGLIGIBLE else q
    none = (False, 0.0, math.inf)
    a, b = none, none
    rc_over_s = r * c / s
    if c < 0.0:
        split = -r / c
        if r > 0.0:
            a = _minimize_region(big_a, big_b, -rc_over_s, 0.0, split)
        b = _minimize_region(qq, two_delta, 0.0, max(split, 0.0), math.inf)
    elif c > 0.0:
        split = -r / c
        a = _minimize_region(big_a, big_b, -rc_over_s, max(split, 0.0), math.inf)
        if r < 0.0:
            b = _minimize_region(qq, two_delta, 0.0, 0.0, split)
    elif r > 0.0:
        a = _minimize_region(big_a, big_b, 0.0, 0.0, math.inf)
    else:
        b = _minimize_region(qq, two_delta, 0.0, 0.0, math.inf)
    if not a[0] and not b[0]:
        return dict(out, case=5)
    if a[0] and (not b[0] or a[2] <= b[2]):
        lam = a[1]
        if lam == 0.0:
            return dict(out, case=case, coef_b=-c / s, nu=max(0.0, r / s))
        nu = max(0.0, (lam * c + r) / s)
        return dict(out, case=case, coef_g=1.0 / lam, coef_b=-nu / lam, lam=lam, nu=nu)
    if b[1] == 0.0:
        return dict(out, case=5)
    return dict(out, case=case, coef_g=1.0 / b[1], lam=b[1])


def cpo_update(s, form):
    """kerb's Cpo::update on one learner's samples; returns its diagnostics."""
    adv = standardized(s.advantages)
    radv = s.risk_advantages - s.risk_advantages.mean()
    c = CPO_RISK_ESTIMATE - CPO_RISK_LIMIT
    params = s.params
    # One forward pass for g, b and every Fisher-vector product.
    mean, std = distribution(s.policy, s.obs)
    ratio = torch.exp(log_prob(mean, std, s.actions) - s.old_log_probs)  # 1, with rho's gradient
    g = flat(torch.autograd.grad((ratio * adv).mean(), params, retain_graph=True))
    b = flat(torch.autograd.grad((ratio * radv).mean(), params, retain_graph=True))
    b_norm_sq = (b @ b).item()
    fvp = fisher_operator(params, mean, std, form)
    x_g, finite_g, products = conjugate_gradient(fvp, g)
    if b_norm_sq > 0.0:
        p, finite_b, more = conjugate_gradient(fvp, b)
        products += more
    else:
        p, finite_b = torch.zeros_like(b), True
    del fvp  # frees the retained graph
    q, r, s_ = (g @ x_g).item(), (g @ p).item(), (b @ p).item()
    if finite_g and finite_b:
        step = linearized_step(q, r, s_, c, CPO_MAX_KL, b_norm_sq)
    else:
        step = {"case": 6, "coef_g": 0.0, "coef_b": 0.0, "lam": 0.0, "nu": 0.0}
    diag = {"case": step["case"], "q": q, "r": r, "s": s_, "fisher_products": products,
            "trials": 0, "fraction": 0.0, "kl": 0.0, "reward_change": 0.0, "risk_change": 0.0}
    direction = None
    if step["coef_g"] != 0.0 or step["coef_b"] != 0.0:
        direction = step["coef_g"] * x_g + step["coef_b"] * p
        diag["direction"] = direction
        theta = flat(params).detach().clone()
        allowance = max(-c, 0.0)
        needs_gain = step["case"] in (2, 3, 4)
        scale = 1.0
        with torch.no_grad():
            for _ in range(CPO_LINE_SEARCH_STEPS):
                set_flat(params, theta + scale * direction)
                diag["trials"] += 1
                new_mean, new_std = distribution(s.policy, s.obs)
                ratio = torch.exp(log_prob(new_mean, new_std, s.actions) - s.old_log_probs)
                reward_change = ((ratio - 1.0) * adv).mean().item()
                risk_change = ((ratio - 1.0) * radv).mean().item()
                kl = kl_per_sample(s.old_mean, s.old_std, new_mean, new_std).mean().item()
                diag.update(kl=kl, reward_change=reward_change, risk_change=risk_change)
                ok = (math.isfinite(reward_change) and math.isfinite(risk_change) and math.isfinite(kl)
                      and kl <= CPO_MAX_KL and risk_change <= allowance
                      and not (needs_gain and reward_change < 0.0))
                if ok:
                    diag["fraction"] = scale
                    diag["entropy"] = entropy_per_sample(new_std).mean().item()
                    break
                scale *= CPO_LINE_SEARCH_RATIO
            if diag["fraction"] == 0.0:
                set_flat(params, theta)
    if "entropy" not in diag:
        with torch.no_grad():
            diag["entropy"] = entropy_per_sample(distribution(s.policy, s.obs)[1]).mean().item()
    return diag


# ---------------------------------------------------------------------------------------------
# Benchmarks


def make_ppo(batch, dtype, form):
    s = Setup(batch, dtype, risk=False)
    policy_opt = torch.optim.Adam(s.params, lr=PPO_LR)
    value_opt = torch.optim.Adam(s.value.parameters(), lr=CRITIC_LR)

    def update():
        s.reset_policy()  # every update starts from the same policy
        d = ppo_update(s, policy_opt)
        d["value_loss"] = critic_fit(s.value, value_opt, s.obs, s.targets)
        return d

    def note(d):
        return f"KL {d['kl']:.2e}, clipped surrogate {d['surrogate_after']:+.3f}"
    return update, note, None


def make_cpo(batch, dtype, form):
    s = Setup(batch, dtype, risk=True)
    value_opt = torch.optim.Adam(s.value.parameters(), lr=CRITIC_LR)
    risk_opt = torch.optim.Adam(s.risk.parameters(), lr=CRITIC_LR)

    def update():
        s.reset_policy()
        d = cpo_update(s, form)
        d.pop("direction", None)
        d["value_loss"] = critic_fit(s.value, value_opt, s.obs, s.targets)
        d["risk_loss"] = critic_fit(s.risk, risk_opt, s.obs, s.targets)
        return d

    def note(d):
        return (f"case {d['case']}, {d['fisher_products']} F v, {d['trials']} line-search trial(s), "
                f"KL {d['kl']:.3e}")

    def check(d):
        problems = []
        if d["fisher_products"] != 2 * CPO_CG_ITERATIONS:
            problems.append(f"{d['fisher_products']} Fisher products, not {2 * CPO_CG_ITERATIONS}")
        if d["trials"] != 1 or d["fraction"] != 1.0:
            problems.append(f"{d['trials']} line-search trials, accepted fraction {d['fraction']}")
        if not 0.5 * CPO_MAX_KL < d["kl"] <= CPO_MAX_KL:
            problems.append(f"KL {d['kl']:.3e} not in (0.5, 1] x delta")
        return problems
    return update, note, check


BENCHMARKS = [("ppo_update_with_value_fit", b, make_ppo) for b in PPO_BATCHES] + \
             [("cpo_update_with_critics", b, make_cpo) for b in CPO_BATCHES]

CPP_NAMES = {"ppo_update_with_value_fit": "BM_PpoUpdateWithValueFit/batch:{b}/float:{f}",
             "cpo_update_with_critics": "BM_CpoUpdateWithCritics/batch:{b}/threads:{t}/float:{f}/auto:0"}


def run_checks():
    """Light correctness checks in float64 on a batch of 64; returns a list of failure messages."""
    dtype = torch.float64
    failures = []
    s = Setup(64, dtype, risk=True)
    params = s.params
    mean, std = distribution(s.policy, s.obs)
    gen = torch.Generator().manual_seed(7)
    v = torch.randn(s.start.shape, dtype=dtype, generator=gen)
    v /= v.norm()
    products = {form: fisher_operator(params, mean, std, form)(v) for form in ("hessian", "jmj")}

    def kl_grad_at(theta):
        set_flat(params, theta)
        m, sd = distribution(s.policy, s.obs)
        kl = kl_per_sample(s.old_mean, s.old_std, m, sd).mean()
        return flat(torch.autograd.grad(kl, params))

    eps = 1e-5
    fd = (kl_grad_at(s.start + eps * v) - kl_grad_at(s.start - eps * v)) / (2 * eps) + CPO_DAMPING * v
    s.reset_policy()
    for form, fv in products.items():
        err = ((fv - fd).norm() / fd.norm()).item()
        print(f"check: F v ({form}) vs central finite difference of the KL gradient: "
              f"relative error {err:.1e}")
        if not err < 1e-6:
            failures.append(f"F v ({form}) differs from the finite difference by {err:.1e}")
    err = ((products["hessian"] - products["jmj"]).norm() / products["jmj"].norm()).item()
    print(f"check: F v, Hessian of the KL vs J^T M J: relative difference {err:.1e}")
    if not err < 1e-10:
        failures.append(f"the two F v forms differ by {err:.1e}")

    for form in ("hessian", "jmj"):
        s.reset_policy()
        d = cpo_update(s, form)
        line = (f"check: CPO step ({form}): case {d['case']}, {d['trials']} line-search trial(s), "
                f"KL {d['kl']:.4e} (delta {CPO_MAX_KL:g})")
        if "direction" in d:
            s.reset_policy()
            m, sd = distribution(s.policy, s.obs)
            x = d["direction"]
            predicted = 0.5 * (x @ fisher_operator(params, m, sd, form)(x)).item()
            line += f", predicted 1/2 x^T (F + 0.1 I) x {predicted:.6e}"
            # Exactly delta for a CG iterate from 0 in exact arithmetic (x_k^T H x_k = g^T x_k);
            # 15 iterations on an ill-conditioned H lose a little of that in rounding.
            if d["case"] in (3, 4) and not abs(predicted - CPO_MAX_KL) < 1e-3 * CPO_MAX_KL:
                failures.append(f"CPO ({form}): 1/2 x^T H x = {predicted:.6e}, not delta")
        print(line)
        if not (d["trials"] == 1 and d["fraction"] == 1.0 and 0.5 * CPO_MAX_KL < d["kl"] <= CPO_MAX_KL):
            failures.append(f"CPO ({form}): {d['trials']} trials, fraction {d['fraction']}, KL {d['kl']:.3e}")
    s.reset_policy()
    return failures


def blas_in_use():
    """(the BLAS shared libraries mapped into this process after a matrix product, or '?'; whether
    one of them is Debian's reference netlib BLAS)."""
    a = torch.ones(8, 8)
    _ = a @ a
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f
                     if "/" in line and "blas" in os.path.basename(line.split()[-1]).lower()}
    except OSError:
        return "?", False
    names = sorted({os.path.realpath(p) for p in paths})
    netlib = any("/blas/libblas.so" in n for n in names)  # Debian's libblas3 lives in .../blas/
    return (", ".join(names) if names else "none found (statically linked?)"), netlib


def main(argv):
    args = parse_args(argv)
    global torch
    # An OpenBLAS behind libblas.so.3 reads its thread count when it is loaded, before torch can set it.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", str(args.threads))
    try:
        import torch as _torch
    except ImportError:
        print(f"torch_reference.py: PyTorch is not installed for {sys.executable}.\n"
              "Install Debian's package:  apt-get install python3-torch\n"
              "(it installs for Debian's /usr/bin/python3: run this script with /usr/bin/python3).",
              file=sys.stderr)
        return 2
    torch = _torch
    torch.set_num_threads(args.threads)
    dtype = torch.float64 if args.float64 else torch.float32
    dtype_name = "float64" if args.float64 else "float32"

    if not args.no_check:
        failures = run_checks()
        if failures:
            for f in failures:
                print(f"check FAILED: {f}", file=sys.stderr)
            return 1

    selected = [(n, b, m) for n, b, m in BENCHMARKS
                if args.filter is None or re.search(args.filter, f"{n}/batch:{b}")]
    if not selected:
        print(f"torch_reference.py: no benchmark matches --filter {args.filter!r}", file=sys.stderr)
        return 2

    print(f"torch {torch.__version__}, {dtype_name}, {torch.get_num_threads()} thread(s), "
          f"F v: {'Hessian of the mean KL (double backprop)' if args.fvp == 'hessian' else 'J^T M J'}, "
          f"{args.repetitions} repetitions after {args.warmup} warm-up update(s)")
    blas, netlib = blas_in_use()
    print(f"BLAS: {blas} (OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')})")
    if netlib:
        print("warning: this is the reference (netlib) BLAS, several times slower at matrix products than an "
              "optimized one: install libopenblas0-pthread for a fair reference (see the module docstring)")
    header = (f"{'benchmark':<27} {'batch':>6} {'ms median':>11} {'min':>10} {'max':>10}"
              "  C++ benchmark; last update")
    print(header)
    print("-" * len(header))
    results, problems = [], []
    for name, batch, make in selected:
        update, note, check = make(batch, dtype, args.fvp)
        for _ in range(args.warmup):
            d = update()
        times = []
        for _ in range(args.repetitions):
            t0 = time.perf_counter()
            d = update()
            times.append(1e3 * (time.perf_counter() - t0))
        if check is not None:
            problems += [f"{name}/batch:{batch}: {p}" for p in check(d)]
        rec = {"name": name, "batch": batch, "dtype": dtype_name, "threads": args.threads,
               "ms_median": statistics.median(times), "ms_min": min(times), "ms_max": max(times),
               "repetitions": args.repetitions, "torch_version": torch.__version__}
        results.append(rec)
        cpp = CPP_NAMES[name].format(b=batch, t=args.threads, f=0 if args.float64 else 1)
        print(f"{name:<27} {batch:>6} {rec['ms_median']:>11.2f} {rec['ms_min']:>10.2f} {rec['ms_max']:>10.2f}"
              f"  {cpp}; {note(d)}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
            f.write("\n")
        print(f"wrote {args.json}")
    for p in problems:
        print(f"check FAILED: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
