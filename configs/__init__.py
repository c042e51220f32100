"""dtlab's shipped configs, as package data: ``reproduce*.yaml``, ``heuristics.yaml``,
``methods/`` (one file per learned method, ``methods/slew``, ``methods/constellation``) and
``ablations/``. Commands take a path or a shipped config's name (``--config qlearning``)."""
