"""Rendering with Mitsuba 3: start-up (libLLVM discovery, variant choice), scene export and the emulator's passes.

``mitsuba_dict(scene, mode, glass)`` (``glaresim.render.scene_export``) turns a Scene into a Mitsuba dict;
``load_user_xml(path)`` (``glaresim.render.user_xml``) reads a user's Mitsuba XML. Both load lazily, so that
``import glaresim.render`` stays light.
"""

from typing import Any

from glaresim.render.backend import LLVMChoice, MitsubaSetup, find_libllvm, llvm_version, setup_mitsuba

__all__ = ["LLVMChoice", "MitsubaSetup", "find_libllvm", "llvm_version", "load_user_xml", "mitsuba_dict",
           "setup_mitsuba"]

_LAZY = {"mitsuba_dict": "glaresim.render.scene_export", "load_user_xml": "glaresim.render.user_xml"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    msg = f"module 'glaresim.render' has no attribute {name!r}"
    raise AttributeError(msg)
