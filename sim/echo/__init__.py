"""Echo synthesizers: SceneState + RadarConfig -> raw ADC frames. Registry in ``sim.echo.base``."""
