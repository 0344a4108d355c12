"""The rig's test markers."""


def pytest_configure(config):
    """``slow``: a run in real time (speed 1); `make test` runs it, ``-m 'not slow'`` skips it."""
    config.addinivalue_line('markers', 'slow: a scenario played in real time (speed 1)')
