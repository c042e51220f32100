"""Imported only by the forkserver of :mod:`dtlab.parallel`'s local pool (its preload list): on
Linux it asks the kernel to end the server when the process that started it dies, so that a
killed run's server, and through their own request its workers, end with it."""

from dtlab.parallel import _die_with_parent

_die_with_parent(exit_if_orphan=False)
