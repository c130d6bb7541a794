"""The sidebar panels draw without errors (with a recording stand-in for ``UILayout``)."""

import bpy


class Recorder:
    """Records UILayout calls; every container call returns another recorder."""

    def __init__(self, log):
        self.log = log
        self.enabled = True

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.log.append((name, args, kwargs))
            if name in {"row", "column", "box", "split"}:
                return Recorder(self.log)
            return None

        return call


class FakePanel:
    def __init__(self):
        self.log = []
        self.layout = Recorder(self.log)


def _draw(cls):
    panel = FakePanel()
    cls.draw(panel, bpy.context)
    return panel.log


def _props_drawn(log):
    return {args[1] for name, args, _ in log if name == "prop" and len(args) > 1}


def test_main_panel_draws_every_setting(scene, fixture_dir):
    bpy.ops.import_scene.topoformer_interaction(filepath=str(fixture_dir["sbu"]))
    log = _draw(bpy.types.TOPOFORMER_PT_main)
    drawn = _props_drawn(log)
    assert {
        "leader",
        "checkpoint",
        "action",
        "use_scene_range",
        "keep_follower_body",
        "show_interpenetrations",
    } <= drawn
    assert {"frame_start", "frame_end", "layout"} <= drawn
    ops = {args[0] for name, args, _ in log if name == "operator"}
    assert "topoformer.predict_reaction" in ops


def test_mapping_panel_draws_the_table(scene, fixture_dir):
    bpy.ops.import_scene.topoformer_interaction(filepath=str(fixture_dir["sbu"]))
    assert bpy.types.TOPOFORMER_PT_mapping.poll(bpy.context)
    log = _draw(bpy.types.TOPOFORMER_PT_mapping)
    assert any(name == "template_list" for name, _, _ in log)
    ops = {args[0] for name, args, _ in log if name == "operator"}
    assert {"topoformer.mapping_autofill", "topoformer.mapping_clear"} <= ops


def test_action_enum_without_checkpoint_is_explicit(scene, tmp_path):
    props = bpy.context.scene.topoformer
    props.checkpoint = str(tmp_path / "missing.safetensors")
    from topoformer_blender import properties

    items = properties._action_items(props, bpy.context)
    assert items == [
        ("NONE", "(no checkpoint)", "The checkpoint could not be loaded", 0)
    ]


def test_action_enum_lists_checkpoint_labels(scene, checkpoint, tf):
    props = bpy.context.scene.topoformer
    props.checkpoint = checkpoint
    from topoformer_blender import properties

    items = properties._action_items(props, bpy.context)
    assert [i[0] for i in items] == list(tf.Model(checkpoint).labels)


class RowRecorder:
    """Records, for each operator and property drawn, whether its row was enabled."""

    def __init__(self, drawn, parent=None):
        self.drawn, self.parent, self.enabled = drawn, parent, True

    def is_enabled(self):
        return self.enabled and (self.parent is None or self.parent.is_enabled())

    def __getattr__(self, name):
        def call(*args, **kwargs):
            if name in {"row", "column", "box", "split"}:
                return RowRecorder(self.drawn, self)
            if name == "operator":
                self.drawn[args[0]] = self.is_enabled()
            elif name == "prop" and len(args) > 1:
                self.drawn[args[1]] = self.is_enabled()
            elif name == "label":
                self.drawn.setdefault("labels", []).append(kwargs.get("text"))
            return None

        return call


def _enabled(cls):
    panel = FakePanel()
    drawn = {}
    panel.layout = RowRecorder(drawn)
    cls.draw(panel, bpy.context)
    return drawn


def test_buttons_that_cannot_act_are_greyed_out(scene, fixture_dir):
    drawn = _enabled(bpy.types.TOPOFORMER_PT_main)
    assert drawn["topoformer.predict_reaction"] is False
    assert drawn["show_interpenetrations"] is False
    assert "Choose the leader armature above" in drawn["labels"]
    bpy.ops.import_scene.topoformer_interaction(filepath=str(fixture_dir["sbu"]))
    drawn = _enabled(bpy.types.TOPOFORMER_PT_main)
    assert drawn["topoformer.predict_reaction"] is True
    assert drawn["show_interpenetrations"] is True
    assert "Choose the leader armature above" not in drawn.get("labels", [])
