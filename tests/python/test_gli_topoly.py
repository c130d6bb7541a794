"""The Rust GLI against an independent implementation, PyPI ``topoly`` (``topoly.gln``).

The Rust side runs through the test-only example ``rust/core/examples/gli_json.rs`` (built
once per session with ``cargo build --release``, the profile ``scripts/test.sh`` uses), so
this test does not need the ``topoformer`` Python module. topoly is approximate for nearly
coplanar segment pairs, so values are compared within 1e-3; every pair where the two differ
by more than 1e-4 is also integrated numerically (Gauss-Legendre double integral of eq. 1 of
the paper), which must agree with the Rust value to 1e-6 and arbitrates beyond 1e-3.
"""

from __future__ import annotations

import itertools
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
TOL_TOPOLY = 1e-3
TOL_NUMERIC = 1e-6
TOL_CHECK = 1e-4


@pytest.fixture(scope="session")
def topoly():
    return pytest.importorskip(
        "topoly", reason="PyPI 'topoly' is not importable: pip install topoly"
    )


@pytest.fixture(scope="session")
def rust_gli():
    """A function pairs -> dict of GLI lists, backed by the gli_json example binary."""
    cargo = shutil.which("cargo")
    if cargo is None:
        pytest.skip("cargo is not on PATH: cannot build the gli_json example")
    build = subprocess.run(
        [
            cargo,
            "build",
            "--release",
            "-q",
            "-p",
            "topoformer-core",
            "--example",
            "gli_json",
            "--message-format=json-render-diagnostics",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
    )
    assert build.returncode == 0, f"cargo build failed:\n{build.stderr}"
    exe = None
    for line in build.stdout.splitlines():
        msg = json.loads(line)
        if (
            msg.get("reason") == "compiler-artifact"
            and msg.get("executable")
            and msg["target"]["name"] == "gli_json"
        ):
            exe = msg["executable"]
    assert exe, "cargo did not report the gli_json executable"

    def run(pairs):
        payload = json.dumps(
            {
                "pairs": [
                    [np.asarray(p).tolist(), np.asarray(q).tolist()] for p, q in pairs
                ]
            }
        )
        res = subprocess.run(
            [exe], input=payload, capture_output=True, text=True, check=False
        )
        assert res.returncode == 0, res.stderr
        return json.loads(res.stdout)

    return run


def _gauss_legendre(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1.0) / 2.0, w / 2.0


def numeric_gli(p, q, n=200):
    """Eq. 1 by Gauss-Legendre quadrature on every segment pair (n x n nodes)."""
    s, w = _gauss_legendre(n)
    total = 0.0
    for a, b in itertools.pairwise(p):
        t1 = b - a
        pts1 = a + s[:, None] * t1
        for c, d in itertools.pairwise(q):
            t2 = d - c
            pts2 = c + s[:, None] * t2
            r = pts1[:, None, :] - pts2[None, :, :]
            integrand = (r @ np.cross(t1, t2)) / np.linalg.norm(r, axis=2) ** 3
            total += w @ integrand @ w
    return total / (4.0 * np.pi)


def min_distance(p, q, samples=60):
    s = np.linspace(0.0, 1.0, samples)[:, None]
    pts1 = np.concatenate([a + s * (b - a) for a, b in itertools.pairwise(p)])
    pts2 = np.concatenate([c + s * (d - c) for c, d in itertools.pairwise(q)])
    return np.min(np.linalg.norm(pts1[:, None, :] - pts2[None, :, :], axis=2))


def random_pairs(seed, count, flatten=1.0):
    """Skeleton-like chains (2-4 segments of ~0.3 m) placed so that they tangle."""
    rng = np.random.default_rng(seed)
    pairs = []
    while len(pairs) < count:
        n1, n2 = rng.integers(3, 6, size=2)
        p = np.cumsum(rng.normal(scale=0.25, size=(n1, 3)), axis=0)
        q = np.cumsum(rng.normal(scale=0.25, size=(n2, 3)), axis=0)
        q += p.mean(axis=0) - q.mean(axis=0) + rng.normal(scale=0.1, size=3)
        p[:, 2] *= flatten
        q[:, 2] *= flatten
        # Keep the quadrature resolvable: no near-touching chains.
        if min_distance(p, q) < 0.03:
            continue
        pairs.append((p, q))
    return pairs


def _compare(pairs, topoly, rust_gli):
    """Returns (pairs within 1e-3 of topoly, pairs the numerical integral arbitrated).

    Every pair where Rust and topoly differ by more than TOL_CHECK is also integrated
    numerically, and the Rust value must match that integral to TOL_NUMERIC; beyond
    TOL_TOPOLY only that check makes the pair pass.
    """
    rust = rust_gli(pairs)
    assert len(rust["gli"]) == len(pairs)
    direct = 0
    worst = 0.0
    checked = 0
    arbitrated = []
    for k, (p, q) in enumerate(pairs):
        r = rust["gli"][k]
        assert abs(r - rust["gli_levitt"][k]) < 1e-9, (k, r, rust["gli_levitt"][k])
        assert abs(r - rust["gli_f32"][k]) < 1e-5, (k, r, rust["gli_f32"][k])
        t = float(topoly.gln(p.tolist(), q.tolist(), precision_output=6))
        worst = max(worst, abs(r - t))
        if abs(r - t) <= TOL_TOPOLY:
            direct += 1
        if abs(r - t) <= TOL_CHECK:
            continue
        num = numeric_gli(p, q)
        finer = numeric_gli(p, q, n=400)
        assert abs(num - finer) < 1e-8, f"pair {k}: quadrature not converged"
        assert abs(r - num) < TOL_NUMERIC, (
            f"pair {k}: Rust {r} vs numeric {num} (topoly {t})"
        )
        checked += 1
        if abs(r - t) > TOL_TOPOLY:
            arbitrated.append((k, r, t, num))
    print(
        f"max |Rust - topoly| = {worst:.2e} over {len(pairs)} pairs; "
        f"{checked} pairs beyond {TOL_CHECK:g} matched the numerical integral, "
        f"{len(arbitrated)} of them beyond {TOL_TOPOLY:g}"
    )
    return direct, arbitrated


def test_random_chains_agree_with_topoly(topoly, rust_gli):
    pairs = random_pairs(seed=1, count=300)
    direct, arbitrated = _compare(pairs, topoly, rust_gli)
    # Most pairs must agree directly, or the comparison says nothing about topoly.
    assert direct >= 0.9 * len(pairs), (direct, arbitrated[:5])
    rust = rust_gli(pairs)
    assert np.max(np.abs(rust["gli"])) > 0.2, "random chains never tangled"


def test_nearly_coplanar_chains_numeric_arbitrates(topoly, rust_gli):
    # Flattened chains: where topoly's approximation is weakest.
    pairs = random_pairs(seed=2, count=150, flatten=0.02)
    direct, arbitrated = _compare(pairs, topoly, rust_gli)
    # Every pair beyond topoly's tolerance was checked against the integral in _compare;
    # the set must still be one where the comparison says something: mostly agreeing
    # with topoly directly, and with GLIs far above the tolerances (flattened chains
    # wind little about each other: the largest is about 0.07 here).
    assert direct >= 0.5 * len(pairs), (direct, arbitrated[:5])
    rust = rust_gli(pairs)
    assert np.max(np.abs(rust["gli"])) > 0.02, "every GLI near zero: nothing compared"
    print(f"nearly coplanar: {direct} agree with topoly, {len(arbitrated)} arbitrated")


def test_numeric_integral_spot_check(rust_gli):
    """Independent of topoly: the Rust GLI equals the numerical integral."""
    pairs = random_pairs(seed=3, count=25)
    rust = rust_gli(pairs)
    for k, (p, q) in enumerate(pairs):
        num = numeric_gli(p, q)
        assert abs(rust["gli"][k] - num) < TOL_NUMERIC, (k, rust["gli"][k], num)
