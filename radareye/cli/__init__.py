"""The ``radareye`` command line. Each subcommand lives in its own module (``cmd_*.py``)."""
