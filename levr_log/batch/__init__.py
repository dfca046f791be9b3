"""One task per item (session, shard), run in this process, a local process pool or on a Ray cluster.

`engine(ray=None, workers=1)` picks the executor; see engine.py for what every executor promises.
"""

from levr_log.batch.engine import BatchRefused, Engine, Task, engine, map_on

__all__ = ["BatchRefused", "Engine", "Task", "engine", "map_on"]
