"""Plant scale: many jobs planned on a Dask cluster (``coordplan batch``) and layout studies over
them (``coordplan study``); docs/batch.md."""

from coordplan.batch.jobs import JobSpec, discover
from coordplan.batch.runner import BatchResult, BatchSettings, run_batch
from coordplan.batch.task import Outcome

__all__ = ["BatchResult", "BatchSettings", "JobSpec", "Outcome", "discover", "run_batch"]
