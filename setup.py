"""The compiled extension of plpipe; everything else is in pyproject.toml.

It is declared here rather than in pyproject's ``[tool.setuptools] ext-modules``
table, which setuptools still calls experimental and warns about on every
build. The FAST RLS engine's per-sample recursion in C (Python C API only, no
numpy headers) is optional: without a C compiler the build warns and goes on,
and plpipe runs the numpy kernel instead (plpipe/core/rls_kernel.py).
"""

from setuptools import Extension, setup

RLS_KERNEL = Extension(
    "plpipe.core._rls_kernel",
    sources=["pipeline/plpipe/core/_rls_kernel.c"],
    extra_compile_args=["-O3", "-funroll-loops", "-fno-math-errno", "-ffp-contract=off"],
    optional=True,
)

setup(ext_modules=[RLS_KERNEL])
