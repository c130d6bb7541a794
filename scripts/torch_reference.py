"""PyTorch reference of the TopoFormer network in rust/model, for the speed comparison.

The same architecture, configuration and shapes as `rust/model/examples/bench.rs` (the
paper's configuration for Kinect-15, `TopoFormerConfig::paper(15, 7)`, docs/model.md):

- TST embedding: NeRF TPE (L = 7) of the frame index t / 128 and NeRF FPE (L = 7) of the 60
  frame features -> MLP 7 x 256 + 50 (ReLU after every layer) ‖ one-hot class (7) ‖
  sinusoidal PE (256) -> Linear -> N_d = 256;
- 6 TopoFormer blocks, post-norm: SR-MSA with 4 heads and contextual srRPE (query, key and
  value tables of 91 buckets x 64, shared by the heads of a block), FFN 1024 with ReLU;
- decoder: 6 post-norm Transformer decoder layers (4 heads, FFN 1024 with GELU: Burn's
  `TransformerDecoder` default), queries = learned start token then
  `Linear(45 -> 256) -> ReLU -> Linear(256 -> 256)` of the previous follower frame, + the
  sinusoidal PE, causal mask; head `Linear(256 -> 45)`;
- dropout 0.1 everywhere Burn has it (attention weights, residual branches, decoder FFN);
- 11,975,903 parameters, as Burn.

Measured, with 2 intra-op threads and 1 inter-op thread (median of N runs after one
warm-up run; one JSON object per line):

- `train_step`: forward (teacher forcing, dropout on) + backward + Adam (lr 1e-4, Burn's
  defaults betas 0.9 / 0.999 and eps 1e-5; PyTorch's fused CPU kernel, `--adam`) at batch 6 for T = 50 and T = 100, with the project's default training loss
  (`network::root_relative_loss`, root joint 0, root weight 0.1);
- `inference_parallel`: encoder + one decoder pass with every query = the start token,
  batch 1, T = 100;
- `inference_autoregressive`: encoder + T decoder steps with a key/value cache, the
  algorithm of `rust/model/src/incremental.rs` (per step only the newest query row goes
  through each layer; self-attention reads the cached keys/values of the earlier frames,
  the cross-attention keys/values of the memory are projected once).

Run it on a quiet machine. PyTorch's CPU build parallelises with OpenMP, whose threads
wait for each other at the end of every parallel operator: with more runnable threads than
cores (other processes on the 2 cores), each of the ~3000 operators of a training step can
wait for a descheduled thread, and a run can be one or two orders of magnitude slower
(an earlier run at load average 7-10 measured 16.5 s for a 0.2 s step). The CPU use of
other processes is sampled before the run and printed on stderr, with a warning when the
machine is busy.

Usage:

    python scripts/torch_reference.py [N]        # benchmark, N runs per figure (default 3)
    python scripts/torch_reference.py --check    # self-test (fast, small shapes)
    python scripts/torch_reference.py --help
"""

import argparse
import itertools
import json
import math
import os
import statistics
import sys
import time


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="PyTorch reference of the TopoFormer network (rust/model) for the "
        "Burn-vs-PyTorch speed comparison: one JSON object per measurement on stdout.",
        epilog="Example: /work/torchenv/bin/python scripts/torch_reference.py 5",
    )
    parser.add_argument(
        "iters",
        nargs="?",
        type=int,
        default=3,
        help="timed runs per figure after one "
        "warm-up run; the median is reported (default 3)",
    )
    parser.add_argument(
        "--threads", type=int, default=2, help="intra-op threads (default 2)"
    )
    parser.add_argument(
        "--loss",
        choices=["root-relative", "mpjpe"],
        default="root-relative",
        help="training loss (default root-relative, the Burn bench's: TrainOptions::default)",
    )
    parser.add_argument(
        "--adam",
        choices=["fused", "foreach", "for-loop"],
        default="fused",
        help="PyTorch's Adam implementation (default fused, its fast CPU kernel)",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="run the self-test instead of the benchmark",
    )
    parser.add_argument(
        "--profile",
        action="store_true",
        help="print a torch.profiler table of one training step (batch 6, T = 50)",
    )
    parser.add_argument(
        "--flush-denormal",
        action="store_true",
        help="flush denormal floats to zero (default: PyTorch's default, kept; it made no "
        "measurable difference)",
    )
    return parser


if __name__ == "__main__" and {"-h", "--help"} & set(sys.argv[1:]):
    make_parser().parse_args()  # prints the help and exits, with or without PyTorch

try:
    import torch
    import torch.nn.functional as F
    from torch import nn
except ImportError as missing:
    sys.exit(
        f"torch_reference.py needs PyTorch's CPU build ({missing}): python3.11 -m venv "
        "ENV && ENV/bin/pip install torch numpy, then ENV/bin/python "
        "scripts/torch_reference.py (docs/benchmarks.md, 'Model')"
    )

# The paper configuration for Kinect-15 (TopoFormerConfig::paper(15, 7)).
J = 15  # joints
D_FEAT = J * 3 + 15  # pose + 15 intra-person GLIs = 60
CLASSES = 7
D = 256  # N_d
HEADS = 4
DH = D // HEADS
BLOCKS = 6
ENC_FF = 1024
DEC_LAYERS = 6
DEC_HEADS = 4
DEC_FF = 1024
QUERY_HIDDEN = 256
TST_HIDDEN, TST_LAYERS, TST_OUT = 256, 7, 50
L = 7  # NeRF frequencies of TPE and FPE
BUCKETS = 91  # srRPE beta + 1
MAX_FRAMES = 128
DROPOUT = 0.1
ROOT, ROOT_WEIGHT = 0, 0.1  # the default training loss (train/options.rs)
LR, ADAM_EPS = 1e-4, 1e-5  # Burn's AdamConfig default epsilon
BURN_PARAMS = 11_975_903


def nerf(x, freqs):
    """gamma(p) = (p, sin(2^k pi p), cos(2^k pi p))_{k<L} on the last axis: n -> n (1 + 2L)."""
    parts = [x]
    for k in range(freqs):
        s = x * (math.pi * 2**k)
        parts += [torch.sin(s), torch.cos(s)]
    return torch.cat(parts, -1)


def sinusoidal(t, d):
    """Standard sinusoidal positional encoding [t, d] (network::sinusoidal)."""
    pos = torch.arange(t, dtype=torch.float32)[:, None]
    i = torch.arange(d)[None, :]
    angle = pos / torch.pow(10000.0, 2 * (i // 2).float() / d)
    return torch.where(i % 2 == 0, torch.sin(angle), torch.cos(angle))


class Tst(nn.Module):
    """TstEmbedding: [MLP(TPE ‖ FPE) ‖ class] ‖ sinusoidal PE -> Linear -> N_d."""

    def __init__(self):
        super().__init__()
        widths = [(1 + 2 * L) + D_FEAT * (1 + 2 * L)]
        widths += [TST_HIDDEN] * TST_LAYERS + [TST_OUT]
        self.mlp = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))
        self.project = nn.Linear(TST_OUT + CLASSES + D, D)

    def forward(self, feats, cls):
        b, t, _ = feats.shape
        idx = torch.arange(1, t + 1, dtype=torch.float32) / MAX_FRAMES
        tpe = nerf(idx.view(1, t, 1).expand(b, t, 1), L)
        x = torch.cat([tpe, nerf(feats, L)], -1)
        for layer in self.mlp:
            x = torch.relu(layer(x))
        cls = cls[:, None, :].expand(b, t, CLASSES)
        pe = sinusoidal(t, D).expand(b, t, D)
        return self.project(torch.cat([x, cls, pe], -1))


class SrMsa(nn.Module):
    """SR-MSA with contextual srRPE (network::SrMsa):

    attn_ij = (q_i.k_j + q_i.r^q_b(i,j) + k_j.r^k_b(i,j)) / sqrt(N_h)
    y_i     = sum_j softmax_j(attn_ij) (v_j + r^v_b(i,j))
    """

    def __init__(self):
        super().__init__()
        self.q, self.k, self.v, self.o = (nn.Linear(D, D) for _ in range(4))
        self.tq, self.tk, self.tv = (
            nn.Parameter(torch.randn(BUCKETS, DH) * 0.02) for _ in range(3)
        )
        self.drop = nn.Dropout(DROPOUT)

    def forward(self, x, idx, idx_t, key_padding=None):
        """x [B,T,D]; idx [B,H,T,T] the buckets b(i,j) (expanded over heads), idx_t its
        transpose; key_padding [B,1,1,T] bool (True = padding) or None."""
        b, t, _ = x.shape

        def split(y):
            return y.view(b, t, HEADS, DH).transpose(1, 2)

        q, k, v = split(self.q(x)), split(self.k(x)), split(self.v(x))
        scores = q @ k.transpose(2, 3)
        # q_i . r^q_b(i,j): project q on every bucket once ([B,H,T,K]), gather per (i, j).
        scores = scores + torch.gather(q @ self.tq.T, 3, idx)
        # k_j . r^k_b(i,j): row j of k r^k gathered at b(j, i), then transposed to [i, j].
        scores = scores + torch.gather(k @ self.tk.T, 3, idx_t).transpose(2, 3)
        scores = scores / math.sqrt(DH)
        if key_padding is not None:
            scores = scores.masked_fill(key_padding, -1.0e9)
        attn = self.drop(torch.softmax(scores, -1))
        y = attn @ v
        # sum_j a_ij r^v_b(i,j) = sum_k (sum_{j: b(i,j)=k} a_ij) r^v_k
        per_bucket = attn.new_zeros(b, HEADS, t, BUCKETS).scatter_add(3, idx, attn)
        y = y + per_bucket @ self.tv
        return self.o(y.transpose(1, 2).reshape(b, t, D))


class Block(nn.Module):
    """TopoFormerBlock: x = LN(x + SRMSA(x)); x = LN(x + FFN(x))."""

    def __init__(self):
        super().__init__()
        self.attn, self.n1, self.n2 = SrMsa(), nn.LayerNorm(D), nn.LayerNorm(D)
        self.ff = nn.Sequential(nn.Linear(D, ENC_FF), nn.ReLU(), nn.Linear(ENC_FF, D))
        self.drop = nn.Dropout(DROPOUT)

    def forward(self, x, idx, idx_t, key_padding):
        x = self.n1(x + self.drop(self.attn(x, idx, idx_t, key_padding)))
        return self.n2(x + self.drop(self.ff(x)))


class TopoFormer(nn.Module):
    def __init__(self):
        super().__init__()
        self.tst = Tst()
        self.blocks = nn.ModuleList(Block() for _ in range(BLOCKS))
        self.query = nn.Sequential(
            nn.Linear(J * 3, QUERY_HIDDEN), nn.ReLU(), nn.Linear(QUERY_HIDDEN, D)
        )
        self.start = nn.Parameter(torch.randn(D) * 0.02)
        layer = nn.TransformerDecoderLayer(
            D, DEC_HEADS, DEC_FF, DROPOUT, activation="gelu", batch_first=True
        )
        self.decoder = nn.TransformerDecoder(layer, DEC_LAYERS)
        self.head = nn.Linear(D, J * 3)

    # -- encoder ---------------------------------------------------------------------------
    def encode(self, feats, cls, buckets, padding=None):
        """feats [B,T,60], cls [B,7], buckets [B,T,T] int64, padding [B,T] bool or None."""
        b, t, _ = feats.shape
        idx = buckets[:, None].expand(b, HEADS, t, t)
        idx_t = idx.transpose(2, 3)
        key_padding = None if padding is None else padding.view(b, 1, 1, t)
        x = self.tst(feats, cls)
        for blk in self.blocks:
            x = blk(x, idx, idx_t, key_padding)
        return x

    # -- decoder, full pass ----------------------------------------------------------------
    def queries(self, previous, t, b):
        """Start token, then the query MLP of follower frames 0..T'-1, padded with the start
        token up to t (parallel decoding); plus the sinusoidal PE."""
        start = self.start.view(1, 1, D)
        tokens = [start.expand(b, 1, D)]
        if previous is not None and previous.shape[1] > 0:
            tokens.append(self.query(previous))
        have = 1 + (0 if previous is None else previous.shape[1])
        if have < t:
            tokens.append(start.expand(b, t - have, D))
        return torch.cat(tokens, 1) + sinusoidal(t, D)

    def decode_full(self, memory, previous, padding=None):
        b, t, _ = memory.shape
        q = self.queries(previous, t, b)
        mask = nn.Transformer.generate_square_subsequent_mask(t)
        y = self.decoder(
            q,
            memory,
            tgt_mask=mask,
            tgt_is_causal=True,
            memory_key_padding_mask=padding,
        )
        return self.head(y)

    def forward(self, feats, cls, buckets, follower, padding=None):
        """Training pass (teacher forcing): frame t sees follower frames < t."""
        memory = self.encode(feats, cls, buckets, padding)
        t = feats.shape[1]
        return self.decode_full(memory, follower[:, : t - 1], padding)

    # -- inference -------------------------------------------------------------------------
    @torch.inference_mode()
    def infer_parallel(self, feats, cls, buckets, padding=None):
        memory = self.encode(feats, cls, buckets, padding)
        return self.decode_full(memory, None, padding)

    @torch.inference_mode()
    def infer_autoregressive(self, feats, cls, buckets, padding=None):
        memory = self.encode(feats, cls, buckets, padding)
        b, t, _ = memory.shape
        positions = sinusoidal(t, D)
        decoder = IncrementalDecoder(self.decoder, memory, padding)
        token = self.start.view(1, 1, D).expand(b, 1, D)
        outputs = []
        for i in range(t):
            pose = self.head(decoder.step(token + positions[i]))
            token = self.query(pose)
            outputs.append(pose)
        return torch.cat(outputs, 1)


class IncrementalDecoder:
    """Post-norm decoder fed one query row per step with a key/value cache (the algorithm of
    rust/model/src/incremental.rs), on the weights of the nn.TransformerDecoderLayer modules.
    Inference only (no dropout)."""

    def __init__(self, decoder, memory, padding=None):
        b, t, _ = memory.shape
        self.layers = list(decoder.layers)
        self.step_index = 0
        # Cross-attention mask [B,1,1,S]: True = may attend (SDPA's boolean convention).
        self.memory_mask = None if padding is None else (~padding).view(b, 1, 1, t)
        self.caches = []
        for layer in self.layers:
            assert not layer.norm_first
            w, bias = (
                layer.multihead_attn.in_proj_weight,
                layer.multihead_attn.in_proj_bias,
            )
            mk = F.linear(memory, w[D : 2 * D], bias[D : 2 * D])
            mv = F.linear(memory, w[2 * D :], bias[2 * D :])
            self.caches.append(
                {
                    "mk": self._heads(mk),
                    "mv": self._heads(mv),
                    # Self-attention keys/values of up to t frames, filled step by step.
                    "sk": memory.new_empty(b, DEC_HEADS, t, D // DEC_HEADS),
                    "sv": memory.new_empty(b, DEC_HEADS, t, D // DEC_HEADS),
                }
            )

    @staticmethod
    def _heads(x):
        b, s, _ = x.shape
        return x.view(b, s, DEC_HEADS, D // DEC_HEADS).transpose(1, 2)

    @staticmethod
    def _merge(x):
        b, _, s, _ = x.shape
        return x.transpose(1, 2).reshape(b, s, D)

    def step(self, x):
        """x [B,1,D] (positional encoding included) -> decoder output [B,1,D]."""
        i = self.step_index
        for layer, c in zip(self.layers, self.caches, strict=True):
            # Self-attention over this frame and the cached earlier ones.
            sa = layer.self_attn
            q, k, v = F.linear(x, sa.in_proj_weight, sa.in_proj_bias).chunk(3, -1)
            c["sk"][:, :, i : i + 1] = self._heads(k)
            c["sv"][:, :, i : i + 1] = self._heads(v)
            ctx = F.scaled_dot_product_attention(
                self._heads(q), c["sk"][:, :, : i + 1], c["sv"][:, :, : i + 1]
            )
            x = layer.norm1(x + sa.out_proj(self._merge(ctx)))
            # Cross-attention to the encoder memory (keys/values projected once).
            ca = layer.multihead_attn
            q = F.linear(x, ca.in_proj_weight[:D], ca.in_proj_bias[:D])
            ctx = F.scaled_dot_product_attention(
                self._heads(q), c["mk"], c["mv"], attn_mask=self.memory_mask
            )
            x = layer.norm2(x + ca.out_proj(self._merge(ctx)))
            # Feed-forward.
            x = layer.norm3(x + layer.linear2(layer.activation(layer.linear1(x))))
        self.step_index += 1
        return x


def root_relative_loss(pred, target, valid, root=ROOT, root_weight=ROOT_WEIGHT):
    """network::root_relative_loss: root-relative MPJPE + root_weight x root error."""
    b, t, _ = pred.shape
    p = pred.view(b, t, J, 3)
    g = target.view(b, t, J, 3)
    p_root, g_root = p[:, :, root : root + 1], g[:, :, root : root + 1]
    rel = ((p - p_root) - (g - g_root)).pow(2).sum(-1).add(1e-9).sqrt()
    rel = rel.sum(-1) / max(J - 1, 1)
    rootd = (p_root - g_root).pow(2).sum(-1).add(1e-9).sqrt().view(b, t)
    per_frame = rel + root_weight * rootd
    return (per_frame * valid).sum() / valid.sum().clamp_min(1.0)


def mpjpe_loss(pred, target, valid):
    """network::mpjpe_loss (selectable with --loss mpjpe)."""
    b, t, _ = pred.shape
    dist = (pred - target).view(b, t, J, 3).pow(2).sum(-1).add(1e-9).sqrt().mean(-1)
    return (dist * valid).sum() / valid.sum().clamp_min(1.0)


def inputs(b, t, seed=1):
    """The inputs of bench.rs: N(0, 0.5) features and follower, class i % 7, buckets
    (i * 7919) % 91, no padding."""
    g = torch.Generator().manual_seed(seed)
    feats = torch.randn(b, t, D_FEAT, generator=g) * 0.5
    cls = torch.zeros(b, CLASSES)
    cls[torch.arange(b), torch.arange(b) % CLASSES] = 1.0
    buckets = (torch.arange(b * t * t) * 7919 % BUCKETS).view(b, t, t)
    follower = torch.randn(b, t, J * 3, generator=g) * 0.5
    return feats, cls, buckets, follower


def timed(fn, iters):
    """Median wall time of `iters` calls after one warm-up call."""
    fn()
    times = []
    for _ in range(iters):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def emit(what, batch, frames, seconds):
    row = {
        "backend": "pytorch",
        "torch": torch.__version__,
        "what": what,
        "batch": batch,
        "frames": frames,
        "median_s": round(seconds, 5),
    }
    print(json.dumps(row), flush=True)


def adam(model, kind):
    """Adam with Burn's defaults (betas 0.9 / 0.999, eps 1e-5). `fused` is PyTorch's fused CPU
    kernel (same update), `foreach` its multi-tensor one, `for-loop` the per-tensor default."""
    options = {"fused": {"fused": True}, "foreach": {"foreach": True}, "for-loop": {}}
    return torch.optim.Adam(model.parameters(), lr=LR, eps=ADAM_EPS, **options[kind])


def train_step_fn(model, opt, loss_fn, b, t):
    feats, cls, buckets, follower = inputs(b, t)
    valid = torch.ones(b, t)

    def step():
        opt.zero_grad(set_to_none=True)
        loss = loss_fn(model(feats, cls, buckets, follower), follower, valid)
        loss.backward()
        opt.step()

    return step


def busy_cores(seconds=0.5):
    """Cores kept busy by other processes over `seconds` (this one sleeps), from
    /proc/stat; None where that is not available."""

    def sample():
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return sum(v), v[3] + v[4]  # total, idle + iowait

    try:
        total0, idle0 = sample()
        time.sleep(seconds)
        total1, idle1 = sample()
    except (OSError, ValueError, IndexError):
        return None
    total = max(total1 - total0, 1)
    return (1 - (idle1 - idle0) / total) * (os.cpu_count() or 1)


def bench(args):
    torch.manual_seed(0)
    model = TopoFormer()
    params = sum(p.numel() for p in model.parameters())
    print(
        f"# torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"{params:,} parameters (Burn: {BURN_PARAMS:,}), loss {args.loss}, "
        f"Adam {args.adam}, flush denormals {args.flush_denormal}",
        file=sys.stderr,
    )
    busy = busy_cores()
    if busy is not None:
        print(
            f"# other processes kept {busy:.2f} of {os.cpu_count()} cores busy",
            file=sys.stderr,
        )
        if busy > 0.25:
            print(
                "# WARNING: the machine is busy; the figures will be too slow (see the "
                "module docstring)",
                file=sys.stderr,
            )
    loss_fn = root_relative_loss if args.loss == "root-relative" else mpjpe_loss
    opt = adam(model, args.adam)
    model.train()
    for t in (50, 100):
        emit(
            "train_step",
            6,
            t,
            timed(train_step_fn(model, opt, loss_fn, 6, t), args.iters),
        )
    model.eval()
    feats, cls, buckets, _ = inputs(1, 100)
    emit(
        "inference_parallel",
        1,
        100,
        timed(lambda: model.infer_parallel(feats, cls, buckets), args.iters),
    )
    emit(
        "inference_autoregressive",
        1,
        100,
        timed(lambda: model.infer_autoregressive(feats, cls, buckets), args.iters),
    )


def check():
    """Self-test: parameter count, srRPE formulation, cached autoregressive decoding."""
    torch.manual_seed(0)
    model = TopoFormer().eval()
    ok = True

    params = sum(p.numel() for p in model.parameters())
    good = params == BURN_PARAMS
    ok &= good
    print(
        f"parameters: {params:,} (Burn {BURN_PARAMS:,}) {'ok' if good else 'MISMATCH'}"
    )

    # The gather/scatter srRPE equals the direct per-pair formula.
    b, t = 2, 12
    x = torch.randn(b, t, D)
    buckets = torch.randint(0, BUCKETS, (b, t, t))
    attn = model.blocks[0].attn
    with torch.inference_mode():
        idx = buckets[:, None].expand(b, HEADS, t, t)
        fast = attn(x, idx, idx.transpose(2, 3))

        def split(y):
            return y.view(b, t, HEADS, DH).transpose(1, 2)

        q, k, v = split(attn.q(x)), split(attn.k(x)), split(attn.v(x))
        rq, rk, rv = attn.tq[buckets], attn.tk[buckets], attn.tv[buckets]  # [B,T,T,dh]
        s = q @ k.transpose(2, 3)
        s = s + torch.einsum("bhid,bijd->bhij", q, rq)
        s = s + torch.einsum("bhjd,bijd->bhij", k, rk)
        a = torch.softmax(s / math.sqrt(DH), -1)
        y = a @ v + torch.einsum("bhij,bijd->bhid", a, rv)
        direct = attn.o(y.transpose(1, 2).reshape(b, t, D))
    err = (fast - direct).abs().max().item()
    good = err < 1e-5
    ok &= good
    print(
        f"srRPE gather/scatter vs direct formula: max |diff| {err:.2e} "
        f"{'ok' if good else 'FAIL'}"
    )

    # Cached autoregressive decoding equals a teacher-forced pass on its own outputs,
    # with and without memory padding.
    for t, pad in ((30, 0), (24, 5)):
        feats, cls, buckets, _ = inputs(2, t, seed=3)
        padding = torch.zeros(2, t, dtype=torch.bool)
        padding[1, t - pad :] = True
        padding = padding if pad else None
        with torch.inference_mode():
            ar = model.infer_autoregressive(feats, cls, buckets, padding)
            memory = model.encode(feats, cls, buckets, padding)
            tf = model.decode_full(memory, ar[:, : t - 1], padding)
        err = (ar - tf).abs().max().item()
        good = err < 1e-4
        ok &= good
        print(
            f"autoregressive (KV cache) vs teacher-forced on its outputs, T={t}, "
            f"padding {pad}: max |diff| {err:.2e} {'ok' if good else 'FAIL'}"
        )

    # Gradients flow to every parameter in a training step.
    model.train()
    feats, cls, buckets, follower = inputs(2, 10)
    loss = root_relative_loss(
        model(feats, cls, buckets, follower), follower, torch.ones(2, 10)
    )
    loss.backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None]
    good = not missing
    ok &= good
    print(
        f"gradients reach every parameter: {'ok' if good else 'FAIL ' + str(missing)}"
    )
    print("check: " + ("PASS" if ok else "FAIL"))
    return ok


def profile(args):
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    torch.manual_seed(0)
    model = TopoFormer().train()
    opt = adam(model, args.adam)
    step = train_step_fn(model, opt, root_relative_loss, 6, 50)
    step()
    with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
        step()
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=25))


def main():
    parser = make_parser()
    args = parser.parse_args()
    if args.iters < 1:
        parser.error("iters must be >= 1")
    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)
    if args.flush_denormal:
        torch.set_flush_denormal(True)
    if args.check:
        sys.exit(0 if check() else 1)
    if args.profile:
        profile(args)
        return
    bench(args)


if __name__ == "__main__":
    main()
