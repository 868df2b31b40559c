"""Store-specific refinements of the project's exceptions (:mod:`evopolctl.errors`)."""

from evopolctl.errors import StoreError, StoreInputError


class RolloutIndexConflict(StoreError):
    """A rollout's index is not its run's next one: it would double or skip a rollout."""


class RolloutNotFound(StoreInputError):
    """No rollout with the given index in the run."""


class DuplicateRunName(StoreInputError):
    """Another run already has the name."""


class TraceCorrupted(StoreError):
    """A stored trace does not decode or does not match its checksum."""


class RunLeased(StoreInputError):
    """Another live process holds the run's lease (it is learning the run now)."""


class LeaseLost(StoreError):
    """This process's lease on a run was taken over (its heartbeat went stale)."""


class RunDeleted(LeaseLost):
    """The run this process learns was deleted by another command (``runs delete``)."""

    def __init__(self, run_id: int):
        super().__init__(f"run {run_id} was deleted by another command (evopolctl runs delete) while this process "
                         "learned it; nothing more is stored")
