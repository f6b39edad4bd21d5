"""Root conftest: the plugin that runs the tests marked ``timing`` alone when the suite runs in worker processes
(tests/timing_lock.py), for every test path (tests/ and examples/hil/)."""

pytest_plugins = ["tests.timing_lock"]
