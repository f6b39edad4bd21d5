"""Root conftest: the plugin for running the suite in worker processes (tests/workers_plugin.py: a module's tests
that share a module fixture in one worker, the tests marked ``timing`` alone), for every test path (tests/ and
examples/hil/)."""

pytest_plugins = ["tests.workers_plugin"]
