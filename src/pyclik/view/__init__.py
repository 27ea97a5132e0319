"""The 3-D view of runs: live in the browser (:mod:`.browser`) and as animations (:mod:`.animate`).

Both draw what :mod:`.scene` computes. The browser view needs the ``view`` extra (viser).
"""

DEFAULT_PORT = 8080
"""TCP port the browser view serves on unless told otherwise."""
