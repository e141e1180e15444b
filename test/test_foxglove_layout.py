"""config/foxglove/ebert.json: every panel in the mosaic is configured, every topic it reads is
one the recorder records by default, and every message path names fields of that topic's type."""
import json
import re
from pathlib import Path

from ebert_control.recording.bag import STACK_TOPICS, typestore

LAYOUT = Path(__file__).resolve().parent.parent / "config" / "foxglove" / "ebert.json"
TOPICS = {"/" + t.lstrip("/"): msgtype for t, msgtype in STACK_TOPICS.items()}


def _panels(node):
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def _resolve(store, msgtype: str, fields: list[str]) -> str:
    """The type at the end of a field path ('position[1]' indexes a sequence); KeyError if absent."""
    for name in fields:
        m = re.fullmatch(r"(\w+)(\[\d+\])?", name)
        assert m, name
        spec = dict(store.fielddefs[msgtype][1])[m.group(1)]   # KeyError: no such field
        kind, detail = spec
        if kind == 1:                                          # a base type
            msgtype = detail[0]
        elif kind == 2:                                        # a named message
            msgtype = detail
        else:                                                  # array / sequence of (kind, detail)
            assert m.group(2), f"{name}: a sequence needs an index"
            inner_kind, inner = detail[0]
            msgtype = inner[0] if inner_kind == 1 else inner
    return msgtype


def test_layout_panels_topics_and_fields():
    layout = json.loads(LAYOUT.read_text())
    panels = _panels(layout["layout"])
    assert set(panels) == set(layout["configById"]), "every configured panel is in the mosaic and vice versa"
    assert any(p.startswith("3D!") for p in panels)
    store = typestore()
    paths = []
    for cfg in layout["configById"].values():
        paths += [p["value"] for p in cfg.get("paths", [])]
        for layer in cfg.get("layers", {}).values():
            if layer.get("sourceType") == "topic":
                assert TOPICS[layer["topic"]] == "std_msgs/msg/String"
        if "topicToRender" in cfg:
            assert cfg["topicToRender"] in TOPICS
    assert len(paths) >= 10
    for value in paths:
        topic, *fields = value.split(".")
        assert topic in TOPICS, f"{value}: {topic} is not recorded by default"
        _resolve(store, TOPICS[topic], fields)
    titles = " ".join(cfg.get("title", "") for cfg in layout["configById"].values())
    for needed in ("tau_z", "xd_b", "theta", "switch"):
        assert needed in titles


def test_a_wrong_field_is_caught():
    import pytest

    with pytest.raises(KeyError):
        _resolve(typestore(), "ebert_msgs/msg/ControlSignal", ["tau_zz"])
