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
