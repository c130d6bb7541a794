"""The BVH HIERARCHY writer shared by the Python-module and Blender tests' fixtures (each
writes its own skeleton, units, channel order and MOTION rows)."""

from __future__ import annotations

Bone = tuple[str, str | None, tuple[float, float, float]]


def bvh_hierarchy(
    bones: list[Bone],
    *,
    root_channels: str,
    joint_channels: str,
    end_site: str,
    prefix: str = "",
    offset_format: str = "{}",
) -> tuple[list[str], list[int]]:
    """The HIERARCHY lines of one BVH skeleton (without the header line) and the order in
    which its joints' channels appear in a MOTION row. ``bones`` are (name, parent, offset)
    with parents before children; ``prefix`` is put before every joint name."""
    lines: list[str] = []
    order: list[int] = []

    def emit(i: int, depth: int) -> None:
        name, parent, off = bones[i]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {prefix}{name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {' '.join(offset_format.format(v) for v in off)}")
        channels = root_channels if parent is None else joint_channels
        lines.append(f"{pad}  CHANNELS {channels}")
        order.append(i)
        kids = [k for k, bone in enumerate(bones) if bone[1] == name]
        for k in kids:
            emit(k, depth + 1)
        if not kids:
            lines.extend(
                [
                    f"{pad}  End Site",
                    pad + "  {",
                    f"{pad}    OFFSET {end_site}",
                    pad + "  }",
                ]
            )
        lines.append(pad + "}")

    emit(0, 0)
    return lines, order
