"""Run the benchmarks: ``python -m bench [NAME ...]`` (``./run bench``); names are bench_<NAME>.py.

Each module's ``main()`` prints its table and returns Markdown for docs/performance.md, which
is rewritten section by section (a section is replaced only when its benchmark ran).
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys
from pathlib import Path

from bench.report import update_performance_doc


def main() -> int:
    # A SIGTERM (a CI time-out, kill) unwinds like Ctrl-C: the benchmarks' finally blocks shut
    # down the suites and load processes they started, which its default action left running.
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    modules = pkgutil.iter_modules([str(Path(__file__).parent)])
    available = sorted(m.name[len('bench_'):] for m in modules if m.name.startswith('bench_'))
    parser = argparse.ArgumentParser(prog='python -m bench', description=__doc__)
    parser.add_argument('names', nargs='*', metavar='NAME',
                        help=f'benchmarks to run (default: all of {", ".join(available)})')
    parser.add_argument('--no-write', action='store_true', help='do not update docs/performance.md')
    options = parser.parse_args()
    unknown = sorted(set(options.names) - set(available))
    if unknown:
        parser.error(f'unknown benchmark {unknown[0]!r} (have {", ".join(available)})')
    for name in options.names or available:
        module = importlib.import_module(f'bench.bench_{name}')
        print(f'== {name} ==', flush=True)
        section = module.main()
        if not options.no_write:
            update_performance_doc(name, section)
    return 0


if __name__ == '__main__':
    sys.exit(main())
