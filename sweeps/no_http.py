"""A worker plugin that keeps a LocalCluster's workers without an HTTP endpoint."""
from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin


class NoHTTP(WorkerPlugin):
    """Stops a worker's HTTP server when it starts, and again in every worker a nanny
    restarts (a worker that died under a point comes back with a server of its own)."""

    name = "periodic-oc-no-http"

    def setup(self, worker) -> None:
        server = getattr(worker, "http_server", None)
        if server is not None:
            server.stop()
