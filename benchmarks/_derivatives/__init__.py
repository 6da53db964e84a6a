"""The parts of ``benchmarks/derivatives.py``: the implementations and states (:mod:`.setup`), the
methods and their errors and costs (:mod:`.methods`), and the report rendered from the saved data
(:mod:`.report`)."""
