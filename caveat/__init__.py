"""caveat: recurrent multimodal diffusion planning for mapless aerial exploration.

The package follows the data flow of ``docs/architecture.md``:
``sim`` -> ``expert`` -> ``data`` -> ``train`` -> ``models`` -> ``inference`` -> ``eval``,
with ``geometry`` holding the spatial kernels shared by ``sim``, ``expert`` and ``inference``.
Importing ``caveat`` has no side effects (no GL context, no downloads, no global state).
"""

__version__ = "0.1.0"
