"""RadarEye: liquid-level tracking with a TI IWR6843 mmWave radar during robotic pouring.

The pipeline that runs on the robot: RadarConfig (:mod:`radareye.config`), frame sources
(:mod:`radareye.io`, :mod:`radareye.hw`), the AoA-ToF beamformer and clutter filters (:mod:`radareye.dsp`),
surface-measurement stages (:mod:`radareye.measure`) and trackers (:mod:`radareye.track`), tied together by
:class:`radareye.pipeline.Pipeline` and the ``radareye`` command (:mod:`radareye.cli.main`).
"""

__version__ = "0.1.0"
