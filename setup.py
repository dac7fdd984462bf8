"""Build of invqp's compiled cycle kernels (invqp/kernels/_kernel.c); everything else is in
pyproject.toml."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "invqp.kernels._kernel",
            ["invqp/kernels/_kernel.c"],
            extra_compile_args=["-O3", "-std=c99"],
        )
    ]
)
