"""Rendering with Mitsuba 3: start-up (libLLVM discovery, variant choice) and the emulator's passes."""

from glaresim.render.backend import LLVMChoice, MitsubaSetup, find_libllvm, llvm_version, setup_mitsuba

__all__ = ["LLVMChoice", "MitsubaSetup", "find_libllvm", "llvm_version", "setup_mitsuba"]
