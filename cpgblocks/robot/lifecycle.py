"""Lifecycle of co-simulation units that own live resources (physics clients, connections).

The scheduler creates a unit's state with ``initial_state`` and never hands it back, so a unit
remembers the states it opened and :meth:`LiveUnit.close` (or ``with unit:``) closes them all.
"""

from __future__ import annotations

import contextlib
import logging

log = logging.getLogger(__name__)


class LiveUnit:
    """Mixin: ``_track(state)`` in ``initial_state``; ``close()`` closes every tracked state."""

    def _track(self, state):
        self.__dict__.setdefault("_live_states", []).append(state)
        return state

    def close(self, state=None) -> None:
        """Close ``state``, or every state this unit opened."""
        live = self.__dict__.setdefault("_live_states", [])
        targets = [state] if state is not None else list(live)
        for st in targets:
            try:
                st.close()
            finally:
                with contextlib.suppress(ValueError):
                    live.remove(st)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
