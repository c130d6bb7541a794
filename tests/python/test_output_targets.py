"""Outputs through a symbolic link or into a pipe keep the target what it is.

``write_interaction`` shares the library's one writer (``files::write_atomic``), which used
to rename a plain file over whatever the path named.
"""

from __future__ import annotations

import os
import sys
import threading

import pytest
import topoformer as tf

pytestmark = pytest.mark.skipif(
    sys.platform == "win32", reason="links and pipes are POSIX"
)


def test_write_interaction_through_a_link_keeps_the_link(tmp_path):
    real = tmp_path / "real.json"
    link = tmp_path / "link.json"
    link.symlink_to("real.json")
    tf.write_interaction(link, tf.synthetic_sample())
    assert link.is_symlink()
    sample = tf.synthetic_sample()
    assert tf.read(real)["leader"].shape == sample["leader"].shape


def test_write_interaction_into_a_pipe_keeps_the_pipe(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    tf.write_interaction(fifo, tf.synthetic_sample())
    reader.join(timeout=60)
    assert not reader.is_alive()
    assert got and got[0].startswith(b"{")
    assert fifo.is_fifo()


def test_every_model_property_is_documented():
    """docs/python.md's Model row names each public property (it once lacked networks)."""
    from conftest import REPO

    if not tf.has_model():
        pytest.skip("built without the model feature")
    doc = (REPO / "docs" / "python.md").read_text(encoding="utf-8")
    row = next(line for line in doc.splitlines() if line.startswith("| `Model(path)`"))
    props = [
        n
        for n, v in vars(tf.Model).items()
        if not n.startswith("_") and not callable(v)
    ]
    assert "networks" in props
    for name in props:
        assert f"`.{name}`" in row or f"`.{name}(" in row, name
