"""What pyproject.toml cannot say: the compiled step loop and the FMUs' sources in the package.

``src/lanekeep/system/step_loop.c`` is built at install (``pip install``, wheels) into
``lanekeep/system/_step_loop<ext suffix>``, a plain C library that ``system.native_loop``
loads with ctypes (no Python API: no module init function to export). The build stamps it
with the SHA-256 of the source, so a checkout whose source changed after the install
compiles the loop afresh instead of using the stale build.

The FMUs' C and pythonfmu sources (``fmu_src/``, ``plant_models/``, the ``ssp/`` files) are
copied into the package as ``lanekeep/_sources/``, so an installed wheel builds and exports
FMUs outside a checkout. Everything else is in pyproject.toml.
"""

import hashlib
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

SOURCE = Path("src/lanekeep/system/step_loop.c")


#: C99, warnings on, FMA contraction off (``t0 + k*dt`` as Python computes it)
FLAGS = {"msvc": ["/O2", "/fp:precise"],
         "unix": ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-ffp-contract=off"]}


class BuildPlainLibrary(build_ext):
    """build_ext for a ctypes library: no ``PyInit_`` symbol is required or exported, and
    the flags are the compiler's. Without a compiler the install stops here, saying so (the
    package never finds out at run time)."""

    def _missing_compiler(self):
        """The compiler command that is not on PATH, or None (MSVC is found by setuptools)."""
        cmd = getattr(self.compiler, "compiler_so", None) or getattr(self.compiler, "compiler",
                                                                     None)
        if not cmd:
            return None
        return None if shutil.which(cmd[0]) else cmd[0]

    def get_export_symbols(self, ext):
        return []

    def build_extensions(self):
        missing = self._missing_compiler()
        if missing:
            raise SystemExit(
                f"lanekeep: no C compiler to build its step loop ({missing!r} not found): "
                "install one (e.g. `apt install gcc`, Xcode's command line tools, MSVC "
                "Build Tools) or set CC, or install a prebuilt lanekeep wheel")
        flags = FLAGS.get(self.compiler.compiler_type, FLAGS["unix"])
        for ext in self.extensions:
            ext.extra_compile_args = list(flags)
        super().build_extensions()


#: what ``lanekeep export``, ``sweep`` and ``build_fmu.py`` build the FMUs from, carried by the
#: package as ``lanekeep/_sources/`` (a checkout uses its own: native_build.project_root)
SOURCE_TREES = ("fmu_src", "plant_models", "ssp")
SOURCE_SUFFIXES = {".c", ".h", ".py", ".md", ".csv", ".ssd", ".ssv"}


class BuildWithSources(build_py):
    """build_py that also copies the FMUs' sources into the package (not in editable
    installs, which run from the checkout)."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        for tree in SOURCE_TREES:
            for path in sorted(Path(tree).rglob("*")):
                if path.is_file() and path.suffix in SOURCE_SUFFIXES \
                        and "__pycache__" not in path.parts:
                    dst = Path(self.build_lib) / "lanekeep" / "_sources" / path
                    self.mkpath(str(dst.parent))
                    self.copy_file(str(path), str(dst))


setup(
    ext_modules=[Extension(
        "lanekeep.system._step_loop", sources=[str(SOURCE)],
        define_macros=[("LK_SOURCE_SHA256",
                        '"' + hashlib.sha256(SOURCE.read_bytes()).hexdigest() + '"')],
    )],
    cmdclass={"build_ext": BuildPlainLibrary, "build_py": BuildWithSources},
)
