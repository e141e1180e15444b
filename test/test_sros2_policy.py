"""config/sros2/policy.xml (untested with DDS-Security here: the PyPI Fast DDS has none): only
the control enclave publishes motor_commands and serves the bridge's services; teleop may
publish e_stop and joy and set the controller's parameters; the observer only subscribes."""
import xml.etree.ElementTree as ET
from pathlib import Path

POLICY = Path(__file__).resolve().parent.parent / "config" / "sros2" / "policy.xml"


def _rules():
    root = ET.parse(POLICY).getroot()
    assert root.tag == "policy" and root.get("version") == "0.2.0"
    out = []                               # (enclave, node, kind, permission, name)
    for enclave in root.iter("enclave"):
        for profile in enclave.iter("profile"):
            for group in profile:
                if group.tag not in ("topics", "services"):
                    continue
                (permission, value), = group.attrib.items()
                assert value == "ALLOW"
                for item in group:
                    out.append((enclave.get("path"), profile.get("node"), group.tag, permission, item.text))
    return out


def test_enclaves_and_what_each_may_do():
    rules = _rules()
    assert {r[0] for r in rules} == {"/ebert/control", "/ebert/teleop", "/ebert/observer"}
    assert [r[:2] for r in rules
            if r[3] == "publish" and r[4] == "motor_commands"] == [("/ebert/control", "controller")]
    bridge = {r[4] for r in rules if r[1] == "hardware_bridge" and r[3] == "reply"}
    assert {"~/enable", "~/disable", "~/e_stop", "~/reset_e_stop", "~/change_state"} <= bridge
    servers = {(r[0], r[1]) for r in rules if r[3] == "reply"}
    assert servers == {("/ebert/control", "hardware_bridge")}
    callers = {(r[0], r[1], r[4]) for r in rules if r[3] == "request"}
    assert ("/ebert/teleop", "teleop", "controller/set_parameters") in callers
    assert all(enclave == "/ebert/control" for enclave, _, name in callers if name.startswith("hardware_bridge/"))
    teleop_pub = {r[4] for r in rules if r[0] == "/ebert/teleop" and r[3] == "publish"}
    assert teleop_pub == {"e_stop", "joy"}
    observer = [r for r in rules if r[0] == "/ebert/observer"]
    assert observer and {r[3] for r in observer} == {"subscribe"}


def test_every_profile_includes_the_common_node_permissions():
    text = POLICY.read_text()
    profiles = text.count("<profile ")
    assert profiles == text.count('policies/common/node.xml" xpointer="xpointer(/profile/*)"/>') and profiles >= 10
