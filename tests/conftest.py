"""Shared test setup: the repo root, importable however pytest is started; one core's threads per worker."""

import os
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

# pytest-xdist runs one worker per core, and each would start a thread per core for every torch op:
# on 2 cores, 4 spinning OpenMP threads took the suite from ~6 to ~8 minutes (measured). So each worker,
# and every process it starts, gets its share of the cores, unless OMP_NUM_THREADS says otherwise.
_workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _workers > 1:
    os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // _workers)))
