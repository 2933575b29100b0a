#!/usr/bin/env python3
"""A small PyTorch implementation of DreamerV2's losses, written for maps' parity tests.

It mirrors crates/maps-agent (spec §2) with plain, unfused PyTorch code: the world-model loss
(encoder, RSSM with LayerNorm GRU, decoder, reward and discount heads, KL balancing) and the
imagination actor-critic losses (both actor alignments). Sampling uses inverse-CDF one-hot
samples driven by uniform noise that is saved with the fixtures, so that the Rust code draws
identical samples.

Usage:
  python3 python/dreamer_reference.py                 # rewrite crates/maps-agent/tests/fixtures
  python3 python/dreamer_reference.py --out DIR --seed N
      # fresh fixtures elsewhere; then MAPS_AGENT_FIXTURES=DIR cargo nextest run -p maps-agent --test parity

bench/agent_bench.py imports the modules below to time the same update.
"""

import argparse
import json
import math
import os
import struct

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)

# ---------------------------------------------------------------------------------------------
# safetensors, read and written with numpy (the format: u64 header size, JSON header, bytes).

_DTYPES = {"F32": np.float32, "F64": np.float64, "I64": np.int64, "U8": np.uint8, "BF16": None}


def save_safetensors(path, tensors):
    header, chunks, offset = {}, [], 0
    for name in sorted(tensors):
        t = tensors[name]
        if isinstance(t, torch.Tensor):
            t = t.detach().cpu().contiguous().numpy()
        t = np.ascontiguousarray(t)
        dtype = {np.dtype(np.float32): "F32", np.dtype(np.int64): "I64", np.dtype(np.uint8): "U8",
                 np.dtype(np.float64): "F64"}[t.dtype]
        data = t.tobytes()
        header[name] = {"dtype": dtype, "shape": list(t.shape), "data_offsets": [offset, offset + len(data)]}
        chunks.append(data)
        offset += len(data)
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * ((8 - len(text) % 8) % 8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for c in chunks:
            f.write(c)
    os.replace(tmp, path)


def load_safetensors(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        body = f.read()
    out = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        a, b = info["data_offsets"]
        arr = np.frombuffer(body[a:b], dtype=_DTYPES[info["dtype"]]).reshape(info["shape"])
        out[name] = torch.from_numpy(arr.copy())
    return out


# ---------------------------------------------------------------------------------------------
# Networks. Parameter names follow the module tree, exactly as in Rust.

def glorot_(weight, fan_in, fan_out, gen):
    bound = math.sqrt(6.0 / (fan_in + fan_out))
    with torch.no_grad():
        weight.copy_(torch.rand(weight.shape, generator=gen) * 2 * bound - bound)


class Linear(nn.Module):
    def __init__(self, inputs, outputs, gen):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(outputs, inputs))
        self.bias = nn.Parameter(torch.zeros(outputs))
        glorot_(self.weight, inputs, outputs, gen)

    def forward(self, x):
        return F.linear(x, self.weight, self.bias)


class Mlp(nn.Module):
    """`layers` Linear+ELU layers, then an optional linear output layer."""

    def __init__(self, inputs, layers, units, outputs, gen):
        super().__init__()
        self.layers = nn.ModuleList()
        width = inputs
        for _ in range(layers):
            self.layers.append(Linear(width, units, gen))
            width = units
        self.out = Linear(width, outputs, gen) if outputs is not None else None

    def forward(self, x):
        for layer in self.layers:
            x = F.elu(layer(x))
        return self.out(x) if self.out is not None else x


# Tile layers (kernel = stride) as matrix products instead of F.conv2d / F.conv_transpose2d:
# the same maths, another summation order (bench/agent_bench.py's second PyTorch baseline).
TILES_AS_PRODUCTS = os.environ.get("MAPS_REF_TILES_AS_PRODUCTS") == "1"


class Conv(nn.Module):
    def __init__(self, cin, cout, k, stride, transposed, gen):
        super().__init__()
        shape = (cin, cout, k, k) if transposed else (cout, cin, k, k)
        self.weight = nn.Parameter(torch.empty(shape))
        self.bias = nn.Parameter(torch.zeros(cout))
        self.stride = stride
        self.transposed = transposed
        glorot_(self.weight, cin * k * k, cout * k * k, gen)

    def forward(self, x):
        k = self.weight.shape[2]
        if TILES_AS_PRODUCTS and k == self.stride:
            return self.tiles(x, k)
        if self.transposed:
            return F.conv_transpose2d(x, self.weight, self.bias, stride=self.stride)
        return F.conv2d(x, self.weight, self.bias, stride=self.stride)

    def tiles(self, x, k):
        """The same layer as one matrix product over non-overlapping k x k tiles (kernel =
        stride), as a PyTorch user would write it to avoid the strided convolution kernels:
        bench/agent_bench.py's fairer baseline for tile models (MAPS_REF_TILES_AS_PRODUCTS=1)."""
        n, c, h, w = x.shape
        if self.transposed:
            cout = self.weight.shape[1]
            y = x.permute(0, 2, 3, 1).reshape(-1, c) @ self.weight.reshape(c, -1)
            y = y.reshape(n, h, w, cout, k, k).permute(0, 3, 1, 4, 2, 5).reshape(n, cout, h * k, w * k)
            return y + self.bias.reshape(1, -1, 1, 1)
        cout = self.weight.shape[0]
        oh, ow = h // k, w // k
        t = x[:, :, : oh * k, : ow * k].reshape(n, c, oh, k, ow, k).permute(0, 2, 4, 1, 3, 5)
        y = t.reshape(-1, c * k * k) @ self.weight.reshape(cout, -1).t() + self.bias
        return y.reshape(n, oh, ow, cout).permute(0, 3, 1, 2)


def conv_strides(section):
    """One stride per kernel: the config's `conv_strides`, DreamerV2's 2 each when absent."""
    kernels = section["conv_kernels"]
    strides = section.get("conv_strides", [2] * len(kernels))
    assert len(strides) == len(kernels), f"one stride per kernel: {kernels} against {strides}"
    return strides


class ConvEncoder(nn.Module):
    """"Valid" convolutions of `depth * 2**i` channels with the given kernels and strides, each
    followed by ELU, flattened in PyTorch's [C, H, W] order."""

    def __init__(self, channels, image, depth, kernels, strides, gen):
        super().__init__()
        self.convs = nn.ModuleList()
        cin, size = channels, image
        for i, (k, s) in enumerate(zip(kernels, strides)):
            self.convs.append(Conv(cin, depth * 2 ** i, k, s, False, gen))
            cin, size = depth * 2 ** i, (size - k) // s + 1
        self.embed = cin * size * size

    def forward(self, x):
        for conv in self.convs:
            x = F.elu(conv(x))
        return x.flatten(1)


class ConvDecoder(nn.Module):
    """A linear layer to a `start_channels`-channel image of side `start_size` (DreamerV2: 1x1
    of 32 * depth channels), then transposed convolutions of `depth * 2**(L - i - 2)` channels
    with ELU, the last to the image's channels without activation."""

    def __init__(self, inputs, channels, depth, kernels, strides, start_size, start_channels, gen):
        super().__init__()
        self.first = start_channels or 32 * depth
        self.side = start_size
        self.linear = Linear(inputs, self.first * start_size * start_size, gen)
        self.deconvs = nn.ModuleList()
        cin, n = self.first, len(kernels)
        for i, (k, s) in enumerate(zip(kernels, strides)):
            cout = channels if i == n - 1 else depth * 2 ** (n - i - 2)
            self.deconvs.append(Conv(cin, cout, k, s, True, gen))
            cin = cout

    def forward(self, feat):
        x = self.linear(feat).reshape(-1, self.first, self.side, self.side)
        for i, deconv in enumerate(self.deconvs):
            x = deconv(x)
            if i != len(self.deconvs) - 1:
                x = F.elu(x)
        return x


class Gru(nn.Module):
    def __init__(self, inputs, deter, eps, gen):
        super().__init__()
        self.linear = Linear(inputs + deter, 3 * deter, gen)
        self.norm = nn.LayerNorm(3 * deter, eps=eps)

    def forward(self, x, h):
        parts = self.norm(self.linear(torch.cat([x, h], -1)))
        reset, cand, update = parts.chunk(3, -1)
        reset = torch.sigmoid(reset)
        cand = torch.tanh(reset * cand)
        update = torch.sigmoid(update - 1)
        return update * cand + (1 - update) * h


class Head2(nn.Module):
    """`hidden` Linear+ELU then `logits` Linear (the RSSM's prior and posterior)."""

    def __init__(self, inputs, hidden, outputs, gen):
        super().__init__()
        self.hidden = Linear(inputs, hidden, gen)
        self.logits = Linear(hidden, outputs, gen)

    def forward(self, x):
        return self.logits(F.elu(self.hidden(x)))


def sample_onehot_st(logits, u):
    probs = torch.softmax(logits, -1)
    cdf = probs.detach().cumsum(-1)
    index = (cdf < u.unsqueeze(-1)).sum(-1).clamp(max=logits.shape[-1] - 1)
    onehot = F.one_hot(index, logits.shape[-1]).float()
    return onehot + probs - probs.detach()


def categorical_kl(p_logits, q_logits):
    log_p = torch.log_softmax(p_logits, -1)
    log_q = torch.log_softmax(q_logits, -1)
    return (log_p.exp() * (log_p - log_q)).sum(-1)


def normal_log_prob(mean, x):
    return -0.5 * (x - mean) ** 2 - HALF_LOG_2PI


class Rssm(nn.Module):
    def __init__(self, c, actions, embed, gen):
        super().__init__()
        self.c = c
        sc = c["stoch"] * c["classes"]
        self.img_in = Linear(sc + actions, c["hidden"], gen)
        self.gru = Gru(c["hidden"], c["deter"], c["layer_norm_eps"], gen)
        self.prior = Head2(c["deter"], c["hidden"], sc, gen)
        self.posterior = Head2(c["deter"] + embed, c["hidden"], sc, gen)

    def img_step(self, stoch, deter, action, u):
        x = F.elu(self.img_in(torch.cat([stoch, action], -1)))
        deter = self.gru(x, deter)
        logits = self.prior(deter).reshape(*deter.shape[:-1], self.c["stoch"], self.c["classes"])
        stoch = sample_onehot_st(logits, u).flatten(-2)
        return stoch, deter

    def observe(self, embed, action, is_first, u):
        t_len, b = embed.shape[:2]
        sc = self.c["stoch"] * self.c["classes"]
        stoch = torch.zeros(b, sc)
        deter = torch.zeros(b, self.c["deter"])
        out = {"stoch": [], "deter": [], "post": [], "prior": []}
        for t in range(t_len):
            keep = (1 - is_first[t]).unsqueeze(-1)
            stoch, deter, act = stoch * keep, deter * keep, action[t] * keep
            x = F.elu(self.img_in(torch.cat([stoch, act], -1)))
            deter = self.gru(x, deter)
            prior = self.prior(deter).reshape(b, self.c["stoch"], self.c["classes"])
            post = self.posterior(torch.cat([deter, embed[t]], -1)).reshape(b, self.c["stoch"], self.c["classes"])
            stoch = sample_onehot_st(post, u[t]).flatten(-2)
            for k, v in (("stoch", stoch), ("deter", deter), ("post", post), ("prior", prior)):
                out[k].append(v)
        return {k: torch.stack(v, 0) for k, v in out.items()}


class WorldModel(nn.Module):
    def __init__(self, c, gen):
        super().__init__()
        self.c = c
        if c["encoder"]["kind"] == "conv":
            h, w, ch = c["obs_shape"]
            e = c["encoder"]
            self.encoder = ConvEncoder(ch, h, e["conv_depth"], e["conv_kernels"], conv_strides(e), gen)
            embed = self.encoder.embed
        else:
            obs_len = int(np.prod(c["obs_shape"]))
            e = c["encoder"]
            self.encoder = Mlp(obs_len, e["mlp_layers"], e["mlp_units"], None, gen)
            embed = e["mlp_units"] if e["mlp_layers"] > 0 else obs_len
        self.rssm = Rssm(c["rssm"], c["actions"], embed, gen)
        feat = c["rssm"]["stoch"] * c["rssm"]["classes"] + c["rssm"]["deter"]
        d = c["decoder"]
        if c["encoder"]["kind"] == "conv":
            self.decoder = ConvDecoder(feat, c["obs_shape"][2], d["conv_depth"], d["conv_kernels"], conv_strides(d),
                                       d.get("conv_start_size", 1), d.get("conv_start_channels", 0), gen)
        else:
            self.decoder = Mlp(feat, d["mlp_layers"], d["mlp_units"], int(np.prod(c["obs_shape"])), gen)
        hd = c["heads"]
        self.reward = Mlp(feat, hd["layers"], hd["units"], 1, gen)
        self.discount = Mlp(feat, hd["layers"], hd["units"], 1, gen)

    def preprocess(self, obs):
        x = obs.transpose(0, 1).float() / 255.0 - 0.5
        if self.c["encoder"]["kind"] == "conv":
            return x.permute(0, 1, 4, 2, 3)
        return x.flatten(2)

    def encode(self, x):
        if self.c["encoder"]["kind"] == "conv":
            t, b = x.shape[:2]
            return self.encoder(x.flatten(0, 1)).reshape(t, b, -1)
        return self.encoder(x)

    def decode(self, feat):
        if self.c["encoder"]["kind"] == "conv":
            t, b = feat.shape[:2]
            img = self.decoder(feat.flatten(0, 1))
            return img.reshape(t, b, *img.shape[1:])
        return self.decoder(feat)

    def loss(self, batch, u):
        lc = self.c["loss"]
        x = self.preprocess(batch["obs"])
        embed = self.encode(x)
        tm = lambda t: t.transpose(0, 1)
        post = self.rssm.observe(embed, tm(batch["action"]), tm(batch["is_first"]), u)
        kl_prior = categorical_kl(post["post"].detach(), post["prior"]).sum(-1).mean()
        kl_post = categorical_kl(post["post"], post["prior"].detach()).sum(-1).mean()
        kl_loss = lc["kl_balance"] * kl_prior.clamp(min=lc["kl_free"]) + (1 - lc["kl_balance"]) * kl_post.clamp(
            min=lc["kl_free"])
        feat = torch.cat([post["stoch"], post["deter"]], -1)
        mean = self.decode(feat)
        image = -normal_log_prob(mean, x).sum(dim=tuple(range(2, x.dim()))).mean()
        reward_t = torch.tanh(tm(batch["reward"])) if lc["reward_transform"] == "tanh" else tm(batch["reward"])
        reward = -normal_log_prob(self.reward(feat).squeeze(-1), reward_t).mean()
        disc_t = (1 - tm(batch["is_terminal"])) * self.c["discount"]
        logits = self.discount(feat).squeeze(-1)
        discount = F.binary_cross_entropy_with_logits(logits, disc_t, reduction="none").mean()
        loss = (lc["kl_scale"] * kl_loss + lc["image_scale"] * image + lc["reward_scale"] * reward
                + lc["discount_scale"] * discount)
        return {"loss": loss, "kl_loss": kl_loss, "kl_value": kl_post.detach(), "image": image, "reward": reward,
                "discount": discount, "post": post}


class ActorCritic(nn.Module):
    def __init__(self, c, gen):
        super().__init__()
        feat = c["rssm"]["stoch"] * c["rssm"]["classes"] + c["rssm"]["deter"]
        hd = c["heads"]
        self.actor = Mlp(feat, hd["layers"], hd["units"], c["actions"], gen)
        self.critic = Mlp(feat, hd["layers"], hd["units"], 1, gen)
        self.slow_critic = Mlp(feat, hd["layers"], hd["units"], 1, gen)


def lambda_return(reward, value, pcont, bootstrap, lam):
    next_values = torch.cat([value[1:], bootstrap[None]], 0)
    inputs = reward + pcont * next_values * (1 - lam)
    out, agg = [], bootstrap
    for t in reversed(range(reward.shape[0])):
        agg = inputs[t] + pcont[t] * lam * agg
        out.append(agg)
    return torch.stack(out[::-1], 0)


def behavior_losses(wm, ac, c, start_stoch, start_deter, start_terminal, u_action, u_stoch):
    """Imagination from detached start states [N, ...] and the actor and critic losses."""
    bc = c["behavior"]
    horizon, gamma, lam, eta = bc["horizon"], c["discount"], bc["lambda"], bc["actor_entropy"]
    actions_n = c["actions"]
    release = bc["actor_alignment"] == "release"
    with torch.no_grad():
        stoch, deter = start_stoch, start_deter
        feats, acts = [torch.cat([stoch, deter], -1)], []
        if release:
            # H states; the action taken at state k is stored at k; the last successor is dropped.
            for k in range(horizon):
                a = sample_onehot_st(ac.actor(feats[-1]), u_action[k])
                acts.append(a)
                if k < horizon - 1:
                    stoch, deter = wm.rssm.img_step(stoch, deter, a, u_stoch[k])
                    feats.append(torch.cat([stoch, deter], -1))
        else:
            # H + 1 states; the action that led to state k is stored at k (zeros at 0).
            acts.append(torch.zeros(start_stoch.shape[0], actions_n))
            for k in range(horizon):
                a = sample_onehot_st(ac.actor(feats[-1]), u_action[k])
                acts.append(a)
                stoch, deter = wm.rssm.img_step(stoch, deter, a, u_stoch[k])
                feats.append(torch.cat([stoch, deter], -1))
        feat = torch.stack(feats, 0)
        action = torch.stack(acts, 0)
        reward = wm.reward(feat).squeeze(-1)
        disc = torch.sigmoid(wm.discount(feat).squeeze(-1))
        if not release:
            disc = torch.cat([((1 - start_terminal) * gamma)[None], disc[1:]], 0)
        value = ac.slow_critic(feat).squeeze(-1)
        target = lambda_return(reward[:-1], value[:-1], disc[:-1], value[-1], lam)
        weight = torch.cumprod(torch.cat([torch.ones_like(disc[:1]), disc[:-1]], 0), 0)
    if release:
        logits = ac.actor(feat)
        logp = (torch.log_softmax(logits, -1) * action).sum(-1)[:-1]
        ent = -(torch.softmax(logits, -1) * torch.log_softmax(logits, -1)).sum(-1)[:-1]
        baseline = ac.critic(feat[:-1]).squeeze(-1).detach()
        objective = logp * (target - baseline) + eta * ent
        actor_loss = -(weight[:-1] * objective).mean()
    else:
        logits = ac.actor(feat[:-2])
        logp = (torch.log_softmax(logits, -1) * action[1:-1]).sum(-1)
        ent = -(torch.softmax(logits, -1) * torch.log_softmax(logits, -1)).sum(-1)
        baseline = value[:-2]
        objective = logp * (target[1:] - baseline) + eta * ent
        actor_loss = -(weight[:-2] * objective).mean()
    critic_loss = -(normal_log_prob(ac.critic(feat[:-1]).squeeze(-1), target) * weight[:-1]).mean()
    return {"actor_loss": actor_loss, "critic_loss": critic_loss, "target": target, "weight": weight,
            "feat": feat, "action": action}


# ---------------------------------------------------------------------------------------------
# Fixtures.

def base_config():
    return {
        "actions": 4,
        "discount": 0.99,
        "rssm": {"hidden": 16, "deter": 16, "stoch": 4, "classes": 5, "layer_norm_eps": 1e-3},
        "encoder": {"kind": "mlp", "mlp_layers": 1, "mlp_units": 10, "conv_depth": 2, "conv_kernels": [4, 4, 4, 4],
                    "conv_strides": [2, 2, 2, 2]},
        "decoder": {"mlp_layers": 1, "mlp_units": 12, "conv_depth": 2, "conv_kernels": [5, 5, 6, 6],
                    "conv_strides": [2, 2, 2, 2], "conv_start_size": 1, "conv_start_channels": 0},
        "heads": {"layers": 1, "units": 8},
        "loss": {"kl_scale": 1.0, "kl_balance": 0.8, "kl_free": 0.0, "image_scale": 1.0, "reward_scale": 1.0,
                 "discount_scale": 5.0, "reward_transform": "tanh"},
        "behavior": {"horizon": 5, "lambda": 0.95, "actor_entropy": 3e-3, "actor_alignment": "release"},
    }


# The cases the Rust parity test reads; keep in sync with crates/maps-agent/tests/parity.rs.
CASES = {
    "mlp_release": dict(batch=3, length=6, obs_shape=[7, 7, 3], alignment="release", kind="mlp"),
    "mlp_tf": dict(batch=3, length=6, obs_shape=[7, 7, 3], alignment="tf", kind="mlp"),
    "conv_release": dict(batch=2, length=3, obs_shape=[64, 64, 3], alignment="release", kind="conv"),
    # A tile model (the macrogrid-cpu preset's geometry, small): one conv of kernel and stride 8,
    # a linear layer to an 8x8 image of 5 channels, a 1x1 transposed conv, one of kernel and
    # stride 8. maps runs these layers as products over tiles and the image likelihood by hand.
    "conv_tiles": dict(batch=3, length=4, obs_shape=[64, 64, 3], alignment="release", kind="conv",
                       encoder=dict(conv_depth=4, conv_kernels=[8], conv_strides=[8]),
                       decoder=dict(conv_depth=8, conv_kernels=[1, 8], conv_strides=[1, 8], conv_start_size=8,
                                    conv_start_channels=5)),
}


def make_case(name, spec, seed):
    c = base_config()
    c["obs_shape"] = spec["obs_shape"]
    c["encoder"]["kind"] = spec["kind"]
    c["encoder"].update(spec.get("encoder", {}))
    c["decoder"].update(spec.get("decoder", {}))
    c["behavior"]["actor_alignment"] = spec["alignment"]
    gen = torch.Generator().manual_seed(seed)
    wm = WorldModel(c, gen)
    ac = ActorCritic(c, gen)
    b, t = spec["batch"], spec["length"]
    s, a, h = c["rssm"]["stoch"], c["actions"], c["behavior"]["horizon"]
    rng = np.random.default_rng(seed)
    obs = torch.from_numpy(rng.integers(0, 256, size=[b, t, *spec["obs_shape"]], dtype=np.uint8))
    action_index = torch.from_numpy(rng.integers(0, a, size=[b, t]))
    is_first = torch.zeros(b, t)
    is_first[:, 0] = 1
    is_first[0, t // 2] = 1  # an episode boundary inside a sequence
    is_terminal = torch.zeros(b, t)
    is_terminal[0, t // 2 - 1] = 1
    action = F.one_hot(action_index, a).float() * (1 - is_first).unsqueeze(-1)
    reward = torch.from_numpy(rng.normal(size=[b, t]).astype(np.float32)) * (1 - is_first)
    batch = {"obs": obs, "action_index": action_index, "action": action, "reward": reward,
             "is_first": is_first, "is_terminal": is_terminal}
    u_wm = torch.from_numpy(rng.random([t, b, s], dtype=np.float32))
    n = b * (t - 1)
    u_action = torch.from_numpy(rng.random([h, n], dtype=np.float32))
    u_stoch = torch.from_numpy(rng.random([h, n, s], dtype=np.float32))

    params = {f"world_model.{k}": v for k, v in wm.named_parameters()}
    params.update({k: v for k, v in ac.named_parameters()})
    out = wm.loss(batch, u_wm)
    wm.zero_grad()
    out["loss"].backward()
    fixture = {f"param.{k}": v for k, v in params.items()}
    fixture.update({f"grad.{k}": v.grad for k, v in params.items() if k.startswith("world_model.")})
    for k in ("obs", "action_index", "reward", "is_first", "is_terminal"):
        fixture[f"input.{k}"] = batch[k]
    fixture.update({"noise.wm": u_wm, "noise.imag_action": u_action, "noise.imag_stoch": u_stoch})
    for k in ("loss", "kl_loss", "kl_value", "image", "reward", "discount"):
        fixture[f"out.wm.{k}"] = out[k].detach().reshape(1)

    post = out["post"]
    start_stoch = post["stoch"][:-1].transpose(0, 1).reshape(n, -1).detach()
    start_deter = post["deter"][:-1].transpose(0, 1).reshape(n, -1).detach()
    start_terminal = is_terminal[:, :-1].reshape(n)
    beh = behavior_losses(wm, ac, c, start_stoch, start_deter, start_terminal, u_action, u_stoch)
    ac.zero_grad()
    beh["actor_loss"].backward()
    fixture.update({f"grad.actor.{k}": v.grad.clone() for k, v in ac.actor.named_parameters()})
    beh["critic_loss"].backward()
    fixture.update({f"grad.critic.{k}": v.grad.clone() for k, v in ac.critic.named_parameters()})
    for k in ("actor_loss", "critic_loss"):
        fixture[f"out.behavior.{k}"] = beh[k].detach().reshape(1)
    fixture["out.behavior.target"] = beh["target"]
    fixture["out.behavior.weight"] = beh["weight"]
    return fixture


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    default_out = os.path.join(here, "..", "crates", "maps-agent", "tests", "fixtures")
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=default_out, help="directory for the fixtures")
    ap.add_argument("--seed", type=int, default=0, help="seed of weights, batch and noise")
    args = ap.parse_args()
    torch.set_num_threads(1)
    os.makedirs(args.out, exist_ok=True)
    for i, (name, spec) in enumerate(CASES.items()):
        fixture = make_case(name, spec, args.seed * 1000 + i)
        path = os.path.join(args.out, f"{name}.safetensors")
        save_safetensors(path, fixture)
        size = os.path.getsize(path)
        print(f"dreamer_reference: wrote {path} ({len(fixture)} tensors, {size // 1024} KiB, "
              f"wm loss {fixture['out.wm.loss'].item():.6f}, actor {fixture['out.behavior.actor_loss'].item():.6f}, "
              f"critic {fixture['out.behavior.critic_loss'].item():.6f})")


if __name__ == "__main__":
    main()
