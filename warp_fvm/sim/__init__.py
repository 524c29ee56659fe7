"""Running models: ``Simulation`` (stepping, graphs, diagnostics, checks), the run loop and its
recorders, whole runs into a folder (``runner``) and batched sweeps (``sweep``)."""
