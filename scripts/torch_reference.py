"""PyTorch reference of the TopoFormer architecture in rust/model, for the speed comparison.

Same shapes and configuration as `rust/model/examples/bench.rs` (the paper's configuration,
Kinect-15: J = 15, 60 frame features, 7 classes, N_d = 256, 6 SR-MSA blocks with 4 heads and
srRPE query/key/value tables of 91 buckets, 6-layer Transformer decoder, FFN 1024).

    python scripts/torch_reference.py [iters]     # prints one JSON object per measurement

Times, with 2 threads: one training step (forward + backward + Adam) at batch 6 for
T = 50 and T = 100, and inference at batch 1, T = 100, parallel and autoregressive (the
autoregressive loop re-runs the decoder on the growing prefix; PyTorch's decoder has no
key/value cache).
"""

import itertools
import json
import math
import sys
import time

import torch
from torch import nn

J, D_FEAT, CLASSES, D, HEADS, BLOCKS, DEC_LAYERS, D_FF, BUCKETS, L, MAX_FRAMES = (
    15,
    60,
    7,
    256,
    4,
    6,
    6,
    1024,
    91,
    7,
    128,
)


def nerf(x, freqs):
    parts = [x]
    for k in range(freqs):
        s = x * (math.pi * 2**k)
        parts += [torch.sin(s), torch.cos(s)]
    return torch.cat(parts, -1)


def sinusoidal(t, d):
    pos = torch.arange(t, dtype=torch.float32)[:, None]
    i = torch.arange(d)[None, :]
    angle = pos / torch.pow(10000.0, 2 * (i // 2).float() / d)
    return torch.where(i % 2 == 0, torch.sin(angle), torch.cos(angle))


class Tst(nn.Module):
    def __init__(self):
        super().__init__()
        widths = [(1 + 2 * L) + D_FEAT * (1 + 2 * L)] + [256] * 7 + [50]
        self.mlp = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))
        self.project = nn.Linear(50 + CLASSES + D, D)

    def forward(self, feats, cls):
        b, t, _ = feats.shape
        idx = (torch.arange(1, t + 1, dtype=torch.float32) / MAX_FRAMES).view(1, t, 1)
        x = torch.cat([nerf(idx.expand(b, t, 1), L), nerf(feats, L)], -1)
        for layer in self.mlp:
            x = torch.relu(layer(x))
        pe = sinusoidal(t, D).expand(b, t, D)
        return self.project(
            torch.cat([x, cls[:, None, :].expand(b, t, CLASSES), pe], -1)
        )


class SrMsa(nn.Module):
    def __init__(self):
        super().__init__()
        self.q, self.k, self.v, self.o = (nn.Linear(D, D) for _ in range(4))
        dh = D // HEADS
        self.tq, self.tk, self.tv = (
            nn.Parameter(torch.randn(BUCKETS, dh) * 0.02) for _ in range(3)
        )

    def forward(self, x, buckets):
        b, t, _ = x.shape
        dh = D // HEADS

        def split(y):
            return y.view(b, t, HEADS, dh).transpose(1, 2)

        q, k, v = split(self.q(x)), split(self.k(x)), split(self.v(x))
        idx = buckets[:, None].expand(b, HEADS, t, t)
        scores = q @ k.transpose(2, 3)
        scores = scores + torch.gather(q @ self.tq.T, 3, idx)
        scores = scores + torch.gather(k @ self.tk.T, 3, idx.transpose(2, 3)).transpose(
            2, 3
        )
        attn = torch.softmax(scores / math.sqrt(dh), -1)
        y = attn @ v
        per_bucket = torch.zeros(b, HEADS, t, BUCKETS).scatter_add(3, idx, attn)
        y = y + per_bucket @ self.tv
        return self.o(y.transpose(1, 2).reshape(b, t, D))


class Block(nn.Module):
    def __init__(self):
        super().__init__()
        self.attn, self.n1, self.n2 = SrMsa(), nn.LayerNorm(D), nn.LayerNorm(D)
        self.ff = nn.Sequential(nn.Linear(D, D_FF), nn.ReLU(), nn.Linear(D_FF, D))
        self.drop = nn.Dropout(0.1)

    def forward(self, x, buckets):
        x = self.n1(x + self.drop(self.attn(x, buckets)))
        return self.n2(x + self.drop(self.ff(x)))


class TopoFormer(nn.Module):
    def __init__(self):
        super().__init__()
        self.tst = Tst()
        self.blocks = nn.ModuleList(Block() for _ in range(BLOCKS))
        self.query = nn.Sequential(nn.Linear(J * 3, 256), nn.ReLU(), nn.Linear(256, D))
        self.start = nn.Parameter(torch.randn(D) * 0.02)
        layer = nn.TransformerDecoderLayer(D, HEADS, D_FF, 0.1, batch_first=True)
        self.decoder = nn.TransformerDecoder(layer, DEC_LAYERS)
        self.head = nn.Linear(D, J * 3)

    def encode(self, feats, cls, buckets):
        x = self.tst(feats, cls)
        for blk in self.blocks:
            x = blk(x, buckets)
        return x

    def decode(self, memory, previous, t):
        b = memory.shape[0]
        tokens = [self.start.view(1, 1, D).expand(b, 1, D)]
        if previous is not None and previous.shape[1] > 0:
            tokens.append(self.query(previous))
        q = torch.cat(tokens, 1)
        if q.shape[1] < t:
            q = torch.cat([q, self.start.view(1, 1, D).expand(b, t - q.shape[1], D)], 1)
        q = q + sinusoidal(t, D)
        mask = nn.Transformer.generate_square_subsequent_mask(t)
        return self.head(self.decoder(q, memory, tgt_mask=mask))

    def forward(self, feats, cls, buckets, follower):
        memory = self.encode(feats, cls, buckets)
        t = feats.shape[1]
        return self.decode(memory, follower[:, : t - 1], t)

    @torch.no_grad()
    def infer(self, feats, cls, buckets, parallel):
        memory = self.encode(feats, cls, buckets)
        t = feats.shape[1]
        if parallel:
            return self.decode(memory, None, t)
        out = []
        for i in range(1, t + 1):
            prev = torch.cat(out, 1) if out else None
            y = self.decode(memory, prev, i)
            out.append(y[:, i - 1 : i])
        return torch.cat(out, 1)


def mpjpe(pred, target):
    b, t, _ = pred.shape
    return (pred - target).view(b, t, J, 3).norm(dim=-1).mean()


def inputs(b, t):
    feats = torch.randn(b, t, D_FEAT) * 0.5
    cls = torch.zeros(b, CLASSES)
    cls[torch.arange(b), torch.arange(b) % CLASSES] = 1.0
    buckets = (torch.arange(b * t * t) * 7919 % BUCKETS).view(b, t, t)
    follower = torch.randn(b, t, J * 3) * 0.5
    return feats, cls, buckets, follower


def median(v):
    return sorted(v)[len(v) // 2]


def main():
    iters = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    torch.set_num_threads(2)
    torch.manual_seed(0)
    model = TopoFormer()
    params = sum(p.numel() for p in model.parameters())
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    for t in (50, 100):
        feats, cls, buckets, follower = inputs(6, t)
        model.train()
        times = []
        for i in range(iters + 1):
            start = time.perf_counter()
            opt.zero_grad()
            loss = mpjpe(model(feats, cls, buckets, follower), follower)
            loss.backward()
            opt.step()
            if i > 0:
                times.append(time.perf_counter() - start)
        print(
            json.dumps(
                {
                    "backend": f"torch-{torch.__version__}",
                    "what": "train_step",
                    "batch": 6,
                    "frames": t,
                    "median_s": round(median(times), 4),
                    "params": params,
                }
            )
        )
    model.eval()
    feats, cls, buckets, _ = inputs(1, 100)
    for parallel in (True, False):
        times = []
        for i in range(iters + 1):
            start = time.perf_counter()
            model.infer(feats, cls, buckets, parallel)
            if i > 0:
                times.append(time.perf_counter() - start)
        what = "inference_parallel" if parallel else "inference_autoregressive"
        print(
            json.dumps(
                {
                    "backend": f"torch-{torch.__version__}",
                    "what": what,
                    "batch": 1,
                    "frames": 100,
                    "median_s": round(median(times), 4),
                }
            )
        )


if __name__ == "__main__":
    main()
