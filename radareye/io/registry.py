"""Name -> frame-source registry.

Entries name their class as ``"module:Class"`` and are imported only when used, so ``--source replay``
never loads a simulator and a hardware run never loads torch. Adding a source is one module and one line
here. Each source class provides:

- ``add_arguments(parser)`` (classmethod): its own command-line options;
- ``from_args(args)`` (classmethod): build it from parsed options;
- ``config`` (a :class:`radareye.config.RadarConfig`), ``__iter__`` yielding
  :class:`radareye.frame.RadarFrame`, ``close()``, and the context-manager protocol.

The ``sim`` entry points into the ``sim`` package: it is a plugin looked up by name at run time, the
``radareye`` package itself never imports ``sim``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class SourceSpec:
    """A registered source: name, ``module:Class`` target and a one-line description."""

    name: str
    target: str
    help: str


SOURCES: dict[str, SourceSpec] = {}


def register_source(name: str, target: str, help: str) -> None:
    """Register a source class by import path (``"package.module:Class"``)."""
    SOURCES[name] = SourceSpec(name, target, help)


def load_source_class(name: str) -> type:
    """Import and return the class registered as ``name``; unknown names raise ``KeyError``."""
    try:
        spec = SOURCES[name]
    except KeyError:
        raise KeyError(f"unknown source {name!r}; known: {', '.join(sorted(SOURCES))}") from None
    module, _, cls = spec.target.partition(":")
    return getattr(importlib.import_module(module), cls)


register_source("replay", "radareye.io.replay:ReplaySource", "recorded DCA1000 raw capture (.bin + .cfg)")
register_source("h5", "radareye.io.export:H5Source", "HDF5 cube written by `radareye export --format h5`")
register_source("iwr6843", "radareye.hw.live:IWR6843Source", "live IWR6843 over the CLI port + DCA1000 UDP")
register_source("iwr6843-tlv", "radareye.hw.live:TlvSource", "live IWR6843 demo data port (range profile only)")
register_source("sim", "sim.source:SimSource", "the MuJoCo pouring scene + echo synthesizer, streamed")
