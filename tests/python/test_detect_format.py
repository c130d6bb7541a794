"""``detect_format``: the core's format detection for the add-on, which must not guess BVH
from the extension, and the palette constants as the stub types them."""

from __future__ import annotations

import inspect

import pytest
from module_fixtures import write_bvh, write_chi3d, write_expi, write_sbu


def test_detect_format_is_the_cores_detection(tf, tmp_path):
    assert "detect_format" in tf.__all__
    assert list(inspect.signature(tf.detect_format).parameters) == ["path"]
    bvh = write_bvh(tmp_path / "take.bvh")
    cases = {
        "expi": write_expi(tmp_path / "A" / "mocap_cleaned.tsv"),
        "chi3d": write_chi3d(tmp_path / "s02" / "joints3d_25" / "Hug 1.json"),
        "sbu": write_sbu(tmp_path / "s01s02" / "03" / "001" / "skeleton_pos.txt"),
        "bvh": bvh,
    }
    interchange = tmp_path / "take.json"
    tf.write_interaction(interchange, tf.synthetic_sample())
    cases["interchange"] = interchange
    for want, path in cases.items():
        assert tf.detect_format(path) == want, path
        assert tf.detect_format(str(path)) == want, path
    # A BVH is one by its HIERARCHY header, whatever it is called.
    sniffed = tmp_path / "take.mocap"
    sniffed.write_bytes(bvh.read_bytes())
    assert tf.detect_format(sniffed) == "bvh"
    # As read() detects it: the detected format reads the file.
    for path in cases.values():
        if tf.detect_format(path) != "bvh":
            assert tf.read(path, tf.detect_format(path))["leader"].ndim == 3


def test_detect_format_names_the_file_it_cannot_tell(tf, tmp_path):
    # Missing: OSError, also for a name whose extension alone would give a format.
    for name in ("nothere.json", "nothere.bvh", "nothere.tsv", "nothere.txt"):
        missing = tmp_path / name
        with pytest.raises(OSError) as info:
            tf.detect_format(missing)
        assert str(missing) in str(info.value)
    with pytest.raises(tf.TopoformerError, match="is a folder, not a file"):
        tf.detect_format(tmp_path)
    odd = tmp_path / "notes.txt"
    odd.write_text("just some words\n")
    with pytest.raises(tf.TopoformerError) as info:
        tf.detect_format(odd)
    assert str(odd) in str(info.value) and "cannot tell the format" in str(info.value)
    bad = tmp_path / "other.json"
    bad.write_text('{"something": 1}')
    with pytest.raises(tf.TopoformerError) as info:
        tf.detect_format(bad)
    assert str(bad) in str(info.value)


def test_palette_constants_are_rgba_tuples_as_typed(tf):
    # The stub: dict[str, list[tuple[float, float, float, float]]] and
    # tuple[float, float, float, float].
    assert set(tf.CHAIN_COLORS) == {"leader", "follower"}
    for colors in tf.CHAIN_COLORS.values():
        assert isinstance(colors, list) and len(colors) == tf.CHAINS
        for c in colors:
            assert isinstance(c, tuple) and len(c) == 4
            assert all(isinstance(v, float) for v in c)
    assert isinstance(tf.FLAG_COLOR, tuple) and tf.FLAG_COLOR == (1.0, 0.0, 0.0, 1.0)
