"""The paper's whole study for a preset as one command (``cadence experiment``): the data stages,
the depth networks, every (policy, seed) as a Ray Tune trial, the report. :mod:`.plan` says what
is trained, :mod:`.run` runs it, :mod:`.cluster` holds everything that touches Ray, :mod:`.smoke`
runs it on a sliver at a preset's shapes and prices the whole study (``--smoke``)."""
