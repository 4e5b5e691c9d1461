"""The compiled extensions of plpipe; everything else is in pyproject.toml.

They are declared here rather than in pyproject's ``[tool.setuptools] ext-modules``
table, which setuptools still calls experimental and warns about on every
build. All are C with the Python C API only (no numpy headers), and all are
optional: without a C compiler the build warns and goes on, and plpipe runs
their numpy code instead. The FAST RLS engine's per-sample recursion
(plpipe/core/rls_kernel.py) and the forward kinematics with the resolution
covariance (plpipe/core/kinematics_kernel.py) and the maximum-likelihood fusion
(plpipe/core/fusion.py), which must give numpy's bits:
hence -ffp-contract=off (no fused multiply-add) and no -ffast-math; and the
first extremes of the report's envelope buckets (plpipe/report/decimate.py),
comparisons only.
"""

from setuptools import Extension, setup

COMPILE_ARGS = ["-O3", "-funroll-loops", "-fno-math-errno", "-ffp-contract=off"]

KERNELS = ("_rls_kernel", "_kinematics_kernel", "_fusion_kernel", "_extremes_kernel")  # in plpipe/core, each <name>.c


def kernel(name: str) -> Extension:
    """The optional extension ``plpipe.core.<name>``, built from its one C file."""
    return Extension(f"plpipe.core.{name}", sources=[f"pipeline/plpipe/core/{name}.c"], extra_compile_args=COMPILE_ARGS,
                     optional=True)


setup(ext_modules=[kernel(name) for name in KERNELS])
