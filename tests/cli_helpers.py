"""The CLI in a fresh interpreter, as a user starts it: which modules it imported, and what
a smaller install (some modules unimportable) would see."""

from __future__ import annotations

import subprocess
import sys

#: the wrapper: block the named top-level modules, run the CLI, print the top-level modules
#: imported, exit with the CLI's status
RUN = ("import sys, runpy\nblocked = set(sys.argv[1].split(',')) - {''}\n"
       "class Block:\n"
       "    def find_spec(self, name, path=None, target=None):\n"
       "        if name.split('.')[0] in blocked:\n"
       "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
       "sys.meta_path.insert(0, Block())\n"
       "sys.argv = ['lanekeep', *sys.argv[2:]]\n"
       "code = 0\n"
       "try:\n    runpy.run_module('lanekeep.cli', run_name='__main__')\n"
       "except SystemExit as e:\n    code = e.code or 0\n"
       "print('MODULES:' + ','.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
       "sys.exit(code)\n")


def run_cli_process(args: list[str], cwd, blocked: tuple[str, ...] = ()):
    """``lanekeep <args>`` in a fresh interpreter with ``blocked`` unimportable."""
    return subprocess.run([sys.executable, "-c", RUN, ",".join(blocked), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def imported_modules(stdout: str) -> set[str]:
    """The top-level modules the run imported (from :data:`RUN`'s last line)."""
    line = next(x for x in reversed(stdout.splitlines()) if x.startswith("MODULES:"))
    return set(filter(None, line.removeprefix("MODULES:").split(",")))
