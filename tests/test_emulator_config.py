"""The emulator's settings module: config hashes kept across the split, revisions as data, their errors."""

from __future__ import annotations

import dataclasses
import hashlib
import pickle
import typing

import pytest

from glaresim.dataset.format import canonical_json, jsonable
from glaresim.errors import ConfigError
from glaresim.render.emulator import EmulatorConfig, ProjectorConfig, revision_config, with_resolution
from glaresim.render.emulator_config import REVISION_OVERRIDES, FromField

# sha256 of canonical_json(config) as commit 4d515e1 (before the emulator was split) computed them, with
# revision3_config / revision4_config there; dataset manifests and pipeline caches hold hashes made of these.
HASHES_AT_4D515E1 = {
    (848, 480, (), 5): "8811a1cdc825a1d29d21211f00f042ef48f83f6f5e7a5572a7c25f268e4519f1",
    (848, 480, (), 4): "46077d0be0530857a111838da8edac4f37665de06797c8a1fe9e10c7ae023674",
    (848, 480, (), 3): "217ad0a4a9423306b0e41feff7b60145bed2cea996ebc00d0342bdc3e67bef78",
    (424, 240, (("rgb_width", 200),), 5): "79560e6bc7b96091f26ab145330362af24b9e915d8d57a7e98d2a363efa30adc",
    (424, 240, (("rgb_width", 200),), 4): "3eca3da52cde35b8ac51e1f523365464a6659406979594c9a3d3979acac14e0c",
    (424, 240, (("rgb_width", 200),), 3): "728851997f6fd4898b6fb08b0073be590a9a57c524823b96012bb3aeb8099d11",
}


@pytest.mark.parametrize("case", sorted(HASHES_AT_4D515E1))
def test_config_hashes_are_those_of_the_emulator_before_the_split(case):
    w, h, extra, revision = case
    config = revision_config(revision, dataclasses.replace(with_resolution(EmulatorConfig(), w, h), **dict(extra)))
    assert hashlib.sha256(canonical_json(config).encode()).hexdigest() == HASHES_AT_4D515E1[case]


def test_the_config_classes_keep_their_public_module():
    """``__type__`` in config hashes names the class's module: the classes say glaresim.render.emulator, where
    they are re-exported; pickling (process-pool jobs) and get_type_hints (sim2real's JSON configs) work."""
    c = EmulatorConfig()
    assert jsonable(c)["__type__"] == "glaresim.render.emulator.EmulatorConfig"
    assert jsonable(c)["projector"]["__type__"] == "glaresim.render.emulator.ProjectorConfig"
    assert pickle.loads(pickle.dumps(c)) == c
    hints = typing.get_type_hints(EmulatorConfig)
    assert hints["projector"] is ProjectorConfig and set(hints) == {f.name for f in dataclasses.fields(c)}


def test_revision_overrides_are_data_applied_on_top_of_the_defaults():
    c = with_resolution(EmulatorConfig(), 1280, 720)
    r4, r3 = revision_config(4, c), revision_config(3, c)
    # FromField: the depth's width capped at 424 (revision 4), uncapped (revision 3); max_depth for the RGB
    assert (r4.rgb_width, r3.rgb_width, r4.rgb_max_depth, r3.rgb_max_depth) == (424, 1280, 5, 5)
    assert (r4.lamp_pass.samples, r3.lamp_pass.samples) == (1, 2)
    assert REVISION_OVERRIDES[3]["rgb_width"] == FromField("sensor.width")
    # everything the table does not name is the base's
    changed = {k.split(".")[0] for k in REVISION_OVERRIDES[3]}
    for f in dataclasses.fields(c):
        if f.name not in changed:
            assert getattr(r3, f.name) == getattr(c, f.name), f.name
    assert revision_config(4) == revision_config(4, EmulatorConfig())
    with pytest.raises(TypeError):
        REVISION_OVERRIDES[4]["rgb_width"] = 320  # type: ignore[index]


def test_a_bad_revision_or_override_is_a_config_error(monkeypatch):
    with pytest.raises(ConfigError, match=r"emulator revision 7 is not available: known revisions are \[3, 4, 5, 6\]"):
        revision_config(7)
    import glaresim.render.emulator_config as ec

    monkeypatch.setattr(ec, "REVISION_OVERRIDES", {4: {"lamp_pass.rays.lobe_kee": "pixel"}})
    with pytest.raises(ConfigError, match=r"ProjectorPassConfig has no field 'lobe_kee' \(revision override "
                                          r"'lamp_pass.rays.lobe_kee'\)") as info:
        ec.revision_config(4)
    assert info.value.key == "lamp_pass.rays.lobe_kee"
