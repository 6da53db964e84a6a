"""The parts of ``benchmarks/speed.py``: what every section shares (:mod:`.common`), the pure C
loop (:mod:`.cloop`), the sections that measure (:mod:`.per_step`, :mod:`.build`,
:mod:`.end_to_end`, :mod:`.scaling`), and the report and figures rendered from the saved data
(:mod:`.report`, :mod:`.figures`)."""
