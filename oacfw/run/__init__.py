"""The run layer: one episode (:mod:`~oacfw.run.runner`), its trace
(:mod:`~oacfw.run.trace`, stored as :mod:`~oacfw.run.trace_storage` says), its result
(:mod:`~oacfw.run.results`), its directory and claim (:mod:`~oacfw.run.rundir`,
:mod:`~oacfw.run.files`) and the checks on what plugins hand it (:mod:`~oacfw.run.guard`).
Imports the contracts and the model, never the sweep, CLI or reporting layers."""
