#!/usr/bin/env python
"""Export a config's controller as self-contained C for vehicle firmware.

    python codegen/export_controller.py CONFIG --out DIR [--precision double|float]
                                        [--target host|cortex-m4f] [--no-measure] [--verify]

The same as ``regiontrack codegen``: a thin entry point over
:func:`regiontrack.export.main` (options) and
:func:`regiontrack.export.export_controller` (the work).  See codegen/README.md.
Exit status: 0 on success, 1 if a build or check failed, 2 for bad arguments or an invalid config.
"""

from __future__ import annotations

import sys
from typing import Sequence

from regiontrack.export import build_parser, export_controller  # noqa: F401  (re-exported for callers)
from regiontrack.export import main as _main


def main(argv: Sequence[str] | None = None) -> int:
    """Run the exporter with command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    return _main(argv)


if __name__ == "__main__":
    sys.exit(main())
