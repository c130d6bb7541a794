"""Times a vectorised NumPy GLI against the Rust kernel in one run, on the same data.

The Rust example ``rust/core/examples/gli_bench.rs`` generates the seeded synthetic
ExPI-layout sequence (10,000 frames by default), times the batched 6 x 6 cross-person
kernel (f32 and f64, one thread) and dumps the sequence and its f32 result. This script then
times two NumPy implementations of the same per-segment-pair formula on that very data
(float32, batches of 25-200 frames, one thread):

- ``levitt``: the paper's four-arcsine formula (appendix A.1), 225 segment pairs per frame;
- ``atan2``: the formulation the Rust kernel uses (signed area of the spherical
  quadrilateral, unit vectors shared between segment pairs, one arctan2 per pair);

checks both against the Rust result and prints frames per second of thread CPU time (and of
wall-clock time) and the Rust / best-NumPy ratio. CPU time is the primary figure because the
build machine is shared; both sides are timed the same way (best of ``--reps``).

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

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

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


def _soa(x):
    """[B, J, 3] -> three contiguous [J, B] coordinate arrays (gathers along J are rows)."""
    t = np.ascontiguousarray(x.transpose(2, 1, 0))
    return t[0], t[1], t[2]


def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _unit(x, y, z):
    n = np.sqrt(x * x + y * y + z * z)
    inv = np.divide(1.0, n, out=np.zeros_like(n), where=n > 0)
    return x * inv, y * inv, z * inv


def gli_levitt(a, b, pairs: Pairs):
    """Appendix A.1: Ω = Σ arcsin(n_i · n_j), signed by (r_cd × r_ab) · r_ac; / 4π.

    Structure of arrays: every quantity is a [225, B] float32 array per coordinate.
    """
    ax, ay, az = _soa(a)
    bx, by, bz = _soa(b)
    pa = ax[pairs.ia0], ay[pairs.ia0], az[pairs.ia0]
    pb = ax[pairs.ia1], ay[pairs.ia1], az[pairs.ia1]
    pc = bx[pairs.ib0], by[pairs.ib0], bz[pairs.ib0]
    pd = bx[pairs.ib1], by[pairs.ib1], bz[pairs.ib1]
    r_ac = [c - a_ for c, a_ in zip(pc, pa, strict=True)]
    r_ad = [d - a_ for d, a_ in zip(pd, pa, strict=True)]
    r_bc = [c - b_ for c, b_ in zip(pc, pb, strict=True)]
    r_bd = [d - b_ for d, b_ in zip(pd, pb, strict=True)]
    na = _unit(*_cross(*r_ac, *r_ad))
    nb = _unit(*_cross(*r_ad, *r_bd))
    nc = _unit(*_cross(*r_bd, *r_bc))
    nd = _unit(*_cross(*r_bc, *r_ac))

    def asin_dot(u, v):
        return np.arcsin(np.clip(u[0] * v[0] + u[1] * v[1] + u[2] * v[2], -1.0, 1.0))

    omega = asin_dot(na, nb) + asin_dot(nb, nc) + asin_dot(nc, nd) + asin_dot(nd, na)
    # (r_cd × r_ab) · r_ac = (r_ac × r_ad) · r_ab: reuse the first cross product.
    n_ac_ad = _cross(*r_ac, *r_ad)
    orient = (
        n_ac_ad[0] * (pb[0] - pa[0])
        + n_ac_ad[1] * (pb[1] - pa[1])
        + n_ac_ad[2] * (pb[2] - pa[2])
    )
    w = np.copysign(omega, orient) * (orient != 0) * np.float32(1.0 / (4.0 * np.pi))
    return (pairs.reduce.T @ w).T


def gli_atan2(a, b, pairs: Pairs):
    """The Rust kernel's formula: two Van Oosterom-Strackee triangles, one arctan2."""
    ax, ay, az = _soa(a)
    bx, by, bz = _soa(b)
    # Unit vectors for every joint pair: [Ja, Jb, B] per coordinate, shared by segment pairs.
    ux, uy, uz = _unit(
        bx[None, :, :] - ax[:, None, :],
        by[None, :, :] - ay[:, None, :],
        bz[None, :, :] - az[:, None, :],
    )

    def gather(i, j):
        return ux[i, j], uy[i, j], uz[i, j]

    u1 = gather(pairs.ia0, pairs.ib0)
    u2 = gather(pairs.ia0, pairs.ib1)
    u3 = gather(pairs.ia1, pairs.ib1)
    u4 = gather(pairs.ia1, pairs.ib0)

    def dot(u, v):
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    d13 = dot(u1, u3)
    e1 = 1.0 + dot(u1, u2) + d13 + dot(u2, u3)
    e2 = 1.0 + d13 + dot(u1, u4) + dot(u3, u4)
    n1 = dot(u1, _cross(*u2, *u3))
    n2 = dot(u1, _cross(*u3, *u4))
    y = n1 * e2 + n2 * e1
    x = e1 * e2 - n1 * n2
    w = np.arctan2(y, x) * (y != 0) * np.float32(-0.5 / np.pi)
    return (pairs.reduce.T @ w).T


def run_batched(fn, a, b, pairs, batch):
    out = np.empty((a.shape[0], pairs.outputs), dtype=np.float32)
    for s in range(0, a.shape[0], batch):
        out[s : s + batch] = fn(a[s : s + batch], b[s : s + batch], pairs)
    return out


def best_time(fn, reps):
    """Best wall time and best thread CPU time of `reps` runs (seconds)."""
    fn()  # warm-up
    best_wall = best_cpu = float("inf")
    for _ in range(reps):
        cpu = time.thread_time()
        start = time.perf_counter()
        fn()
        best_wall = min(best_wall, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.thread_time() - cpu)
    return best_wall, best_cpu


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument(
        "--batch",
        default="25,50,100,200",
        help="comma-separated NumPy batch sizes (frames); each is timed, the best counts",
    )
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
    batches = [int(x) for x in args.batch.split(",")]
    results = []
    for name, fn in (("levitt", gli_levitt), ("atan2", gli_atan2)):
        err = float(np.max(np.abs(run_batched(fn, a, b, pairs, 100) - rust_gli)))
        for batch in batches:
            wall, cpu = best_time(
                lambda fn=fn, batch=batch: run_batched(fn, a, b, pairs, batch),
                args.reps,
            )
            results.append(
                {
                    "formula": name,
                    "batch": batch,
                    "wall_seconds": wall,
                    "cpu_seconds": cpu,
                    "frames_per_s": args.frames / wall,
                    "frames_per_cpu_s": args.frames / cpu,
                    "max_abs_diff_vs_rust": err,
                }
            )

    best = max(results, key=lambda r: r["frames_per_cpu_s"])
    ratio = rust["f32_frames_per_cpu_s"] / best["frames_per_cpu_s"]
    ratio_wall = rust["f32_frames_per_s"] / max(r["frames_per_s"] for r in results)
    print(
        f"data: {args.frames} frames, ExPI layout, {pairs.count} segment pairs per frame"
    )
    print(
        "figures: frames per second of thread CPU time (wall-clock in brackets), best of reps"
    )
    print(
        f"rust {rust['backend']}, 1 thread: f32 {rust['f32_frames_per_cpu_s']:,.0f} "
        f"({rust['f32_frames_per_s']:,.0f}), f64 {rust['f64_frames_per_cpu_s']:,.0f} "
        f"({rust['f64_frames_per_s']:,.0f})"
    )
    for r in results:
        print(
            f"numpy {r['formula']:6s} float32, batch {r['batch']:4d}, 1 thread: "
            f"{r['frames_per_cpu_s']:>9,.0f} ({r['frames_per_s']:>9,.0f})   "
            f"max |numpy - rust| = {r['max_abs_diff_vs_rust']:.2e}"
        )
    print(
        f"best numpy: {best['formula']} batch {best['batch']}, "
        f"{best['frames_per_cpu_s']:,.0f} frames per CPU second"
    )
    print(f"ratio rust f32 / best numpy: {ratio:.1f}x (wall-clock: {ratio_wall:.1f}x)")
    if args.json:
        print(
            json.dumps({"rust": rust, "numpy": results, "best": best, "ratio": ratio})
        )


if __name__ == "__main__":
    main()
