"""The registries that bind a task's or a limit's kind to the module holding its kernel.

The compiled step dispatches on kinds (:mod:`pyclik.stack.dispatch`): each task file calls
:func:`pyclik.tasks.base.register_task`, each file of a limit that gives rows
:func:`pyclik.limits.base.register_limit`, both a :class:`KernelRegistry`.
"""

from __future__ import annotations

from pyclik.errors import InvalidInputError


class KernelRegistry:
    """Kinds bound to modules, in the order of registration.

    Args:
        caller: The registering function's name, for messages.
    """

    def __init__(self, caller: str) -> None:
        self.caller = caller
        self._modules: dict[str, str] = {}

    def register(self, kind: str, module: str) -> None:
        """Bind ``kind`` to ``module``; registering a kind again with the same module is a no-op.

        Raises:
            InvalidInputError: ``kind`` is not an identifier, or is registered to another
                module.
        """
        if not kind.isidentifier():
            raise InvalidInputError(f"{self.caller}: expected an identifier as kind, got {kind!r}")
        known = self._modules.get(kind)
        if known is not None and known != module:
            raise InvalidInputError(
                f"{self.caller}: kind {kind!r} is registered to {known} already, not {module}"
            )
        self._modules[kind] = module

    def kinds(self) -> tuple[tuple[str, str], ...]:
        """Every registered ``(kind, module)``, in the order of registration."""
        return tuple(self._modules.items())
