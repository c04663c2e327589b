"""Settings every test process shares.

`make test` runs the tests on parallel xdist workers. Ray starts the processes of its workers (and
so the runs a Ray sweep trains) at nice 15; beside the tests of another xdist worker, at nice 0,
they would get a few per cent of a core and the Ray tests would run out of time. The tests start
their Rays at the tests' own priority instead (Ray reads its setting `worker_niceness` from this
variable)."""

import os

os.environ.setdefault("RAY_worker_niceness", "0")
