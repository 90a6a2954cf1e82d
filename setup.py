"""The one compiled part of the Python package: the orchestrator's C step loop.

``src/lanekeep/system/step_loop.c`` is built at install (``pip install``, wheels) into
``lanekeep/system/_step_loop<ext suffix>``, a plain C library that ``system.native_loop``
loads with ctypes (no Python API: no module init function to export). The build stamps it
with the SHA-256 of the source, so a checkout whose source changed after the install
compiles the loop afresh instead of using the stale build. Everything else is in
pyproject.toml.
"""

import hashlib
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

SOURCE = Path("src/lanekeep/system/step_loop.c")


#: C99, warnings on, FMA contraction off (``t0 + k*dt`` as Python computes it)
FLAGS = {"msvc": ["/O2", "/fp:precise"],
         "unix": ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-ffp-contract=off"]}


class BuildPlainLibrary(build_ext):
    """build_ext for a ctypes library: no ``PyInit_`` symbol is required or exported, and
    the flags are the compiler's."""

    def get_export_symbols(self, ext):
        return []

    def build_extensions(self):
        flags = FLAGS.get(self.compiler.compiler_type, FLAGS["unix"])
        for ext in self.extensions:
            ext.extra_compile_args = list(flags)
        super().build_extensions()


setup(
    ext_modules=[Extension(
        "lanekeep.system._step_loop", sources=[str(SOURCE)],
        define_macros=[("LK_SOURCE_SHA256",
                        '"' + hashlib.sha256(SOURCE.read_bytes()).hexdigest() + '"')],
    )],
    cmdclass={"build_ext": BuildPlainLibrary},
)
