"""Frame sources behind one registry: ``replay`` (DCA1000 files), ``iwr6843`` (live), ``sim``, ..."""

from radareye.io.registry import SOURCES, SourceSpec, load_source_class, register_source

__all__ = ["SOURCES", "SourceSpec", "load_source_class", "register_source"]
