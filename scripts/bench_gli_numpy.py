#!/usr/bin/env python3
"""Times a vectorised NumPy GLI against the Rust kernel in one run, on the same data.

The Rust example ``rust/core/examples/gli_bench.rs`` generates the seeded synthetic
ExPI-layout sequence (10,000 frames by default), times the batched 6 x 6 cross-person
kernel (f32 and f64, one thread) and dumps the sequence and its f32 result. This script then
times two NumPy implementations of the same per-segment-pair formula on that very data
(float32, batches of ~100 frames, one thread):

- ``levitt``: the paper's four-arcsine formula (appendix A.1), 225 segment pairs per frame;
- ``atan2``: the formulation the Rust kernel uses (signed area of the spherical
  quadrilateral, unit vectors shared between segment pairs, one arctan2 per pair);

checks both against the Rust result and prints frames/s and the Rust / best-NumPy ratio.

    .venv/bin/python scripts/bench_gli_numpy.py [--frames 10000] [--batch 100] [--reps 10]
"""

from __future__ import annotations

import os

# Single-threaded NumPy: must be set before numpy is imported.
for _var in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def build_rust_example() -> Path:
    res = subprocess.run(
        [
            "cargo",
            "build",
            "--release",
            "-q",
            "-p",
            "topoformer-core",
            "--example",
            "gli_bench",
            "--message-format=json-render-diagnostics",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
    )
    if res.returncode != 0:
        sys.exit(f"cargo build failed:\n{res.stderr}")
    for line in res.stdout.splitlines():
        msg = json.loads(line)
        if (
            msg.get("reason") == "compiler-artifact"
            and msg.get("executable")
            and msg["target"]["name"] == "gli_bench"
        ):
            return Path(msg["executable"])
    sys.exit("cargo did not report the gli_bench executable")


class Pairs:
    """Index arrays of the 225 segment pairs of the 6 x 6 chain matrix."""

    def __init__(self, chains: list[list[int]]):
        ia0, ia1, ib0, ib1, col = [], [], [], [], []
        for i, ca in enumerate(chains):
            for j, cb in enumerate(chains):
                for p in range(len(ca) - 1):
                    for q in range(len(cb) - 1):
                        ia0.append(ca[p])
                        ia1.append(ca[p + 1])
                        ib0.append(cb[q])
                        ib1.append(cb[q + 1])
                        col.append(i * len(chains) + j)
        self.ia0, self.ia1 = np.array(ia0), np.array(ia1)
        self.ib0, self.ib1 = np.array(ib0), np.array(ib1)
        self.outputs = len(chains) ** 2
        # Sum of segment pairs into chain pairs as one small matrix product.
        self.reduce = np.zeros((len(col), self.outputs), dtype=np.float32)
        self.reduce[np.arange(len(col)), col] = 1.0
        self.count = len(col)


def _dot(u, v):
    return np.einsum("...k,...k->...", u, v)


def gli_levitt(a, b, pairs: Pairs):
    """Appendix A.1: Ω = Σ arcsin(n_i · n_j), signed by (r_cd × r_ab) · r_ac; / 4π."""
    pa, pb = a[:, pairs.ia0], a[:, pairs.ia1]
    pc, pd = b[:, pairs.ib0], b[:, pairs.ib1]
    r_ac, r_ad, r_bc, r_bd = pc - pa, pd - pa, pc - pb, pd - pb

    def unit(v):
        n = np.linalg.norm(v, axis=-1, keepdims=True)
        return np.divide(v, n, out=np.zeros_like(v), where=n > 0)

    na = unit(np.cross(r_ac, r_ad))
    nb = unit(np.cross(r_ad, r_bd))
    nc = unit(np.cross(r_bd, r_bc))
    nd = unit(np.cross(r_bc, r_ac))
    omega = (
        np.arcsin(np.clip(_dot(na, nb), -1, 1))
        + np.arcsin(np.clip(_dot(nb, nc), -1, 1))
        + np.arcsin(np.clip(_dot(nc, nd), -1, 1))
        + np.arcsin(np.clip(_dot(nd, na), -1, 1))
    )
    sign = np.sign(_dot(np.cross(pd - pc, pb - pa), r_ac))
    w = (omega * sign).astype(np.float32) * np.float32(1.0 / (4.0 * np.pi))
    return w @ pairs.reduce


def gli_atan2(a, b, pairs: Pairs):
    """The Rust kernel's formula: two Van Oosterom-Strackee triangles, one arctan2."""
    diff = b[:, None, :, :] - a[:, :, None, :]  # [B, Ja, Jb, 3]
    r2 = _dot(diff, diff)
    inv = np.zeros_like(r2)
    np.divide(1.0, np.sqrt(r2), out=inv, where=r2 > 0)
    u = diff * inv[..., None]
    u1 = u[:, pairs.ia0, pairs.ib0]
    u2 = u[:, pairs.ia0, pairs.ib1]
    u3 = u[:, pairs.ia1, pairs.ib1]
    u4 = u[:, pairs.ia1, pairs.ib0]
    d13 = _dot(u1, u3)
    e1 = 1.0 + _dot(u1, u2) + d13 + _dot(u2, u3)
    e2 = 1.0 + d13 + _dot(u1, u4) + _dot(u3, u4)
    n1 = _dot(u1, np.cross(u2, u3))
    n2 = _dot(u1, np.cross(u3, u4))
    y = n1 * e2 + n2 * e1
    x = e1 * e2 - n1 * n2
    w = np.where(y == 0, np.float32(0), np.arctan2(y, x))
    return (w * np.float32(-0.5 / np.pi)).astype(np.float32) @ pairs.reduce


def run_batched(fn, a, b, pairs, batch):
    out = np.empty((a.shape[0], pairs.outputs), dtype=np.float32)
    for s in range(0, a.shape[0], batch):
        out[s : s + batch] = fn(a[s : s + batch], b[s : s + batch], pairs)
    return out


def best_time(fn, reps):
    fn()  # warm-up
    best = float("inf")
    for _ in range(reps):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument(
        "--reps", type=int, default=10, help="timed repetitions (best kept)"
    )
    ap.add_argument("--rust-reps", type=int, default=50)
    ap.add_argument(
        "--backend", default="auto", help="Rust backend: auto|portable|avx2|avx512"
    )
    ap.add_argument(
        "--json", action="store_true", help="print one JSON object at the end"
    )
    args = ap.parse_args()

    exe = build_rust_example()
    with tempfile.TemporaryDirectory() as tmp:
        res = subprocess.run(
            [
                str(exe),
                "--frames",
                str(args.frames),
                "--reps",
                str(args.rust_reps),
                "--backend",
                args.backend,
                "--dump",
                tmp,
            ],
            capture_output=True,
            text=True,
            check=False,
        )
        if res.returncode != 0:
            sys.exit(f"gli_bench failed:\n{res.stderr}")
        rust = json.loads(res.stdout)
        meta = json.loads((Path(tmp) / "meta.json").read_text())
        shape = (meta["frames"], meta["joints"], 3)
        a = np.fromfile(Path(tmp) / "leader.f32", dtype="<f4").reshape(shape)
        b = np.fromfile(Path(tmp) / "follower.f32", dtype="<f4").reshape(shape)
        rust_gli = np.fromfile(Path(tmp) / "gli_f32.f32", dtype="<f4").reshape(
            meta["frames"], -1
        )

    pairs = Pairs(meta["chains"])
    results = {}
    for name, fn in (("levitt", gli_levitt), ("atan2", gli_atan2)):
        out = run_batched(fn, a, b, pairs, args.batch)
        err = float(np.max(np.abs(out - rust_gli)))
        t = best_time(lambda fn=fn: run_batched(fn, a, b, pairs, args.batch), args.reps)
        results[name] = {
            "seconds": t,
            "frames_per_s": args.frames / t,
            "max_abs_diff_vs_rust": err,
        }

    best_np = max(r["frames_per_s"] for r in results.values())
    ratio = rust["f32_frames_per_s"] / best_np
    print(
        f"data: {args.frames} frames, ExPI layout, {pairs.count} segment pairs per frame"
    )
    print(
        f"rust ({rust['backend']}, 1 thread): f32 {rust['f32_frames_per_s']:,.0f} frames/s, "
        f"f64 {rust['f64_frames_per_s']:,.0f} frames/s"
    )
    for name, r in results.items():
        print(
            f"numpy {name:6s} (float32, batch {args.batch}, 1 thread): "
            f"{r['frames_per_s']:,.0f} frames/s, max |numpy - rust| = "
            f"{r['max_abs_diff_vs_rust']:.2e}"
        )
    print(f"ratio rust f32 / best numpy: {ratio:.1f}x")
    if args.json:
        print(json.dumps({"rust": rust, "numpy": results, "ratio": ratio}))


if __name__ == "__main__":
    main()
