"""Griffe extension for the docs: ``iamp_jax.kernels`` is installed from the top-level
``kernels/`` folder (pyproject's package-dir), which static analysis of ``iamp_jax/`` does
not see. Load that folder and attach it to ``iamp_jax`` as ``kernels``."""

from __future__ import annotations

from pathlib import Path

import griffe

_KERNELS = Path(__file__).resolve().parents[2] / "kernels"


class KernelsSubpackage(griffe.Extension):
    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs) -> None:
        if (
            pkg.name != "iamp_jax"
            or "kernels" in pkg.members
            and not pkg.members["kernels"].is_alias
        ):
            return
        sub = griffe.GriffeLoader(
            extensions=loader.extensions,
            docstring_parser=loader.docstring_parser,
            docstring_options=loader.docstring_options,
        )
        kernels = sub.load(_KERNELS, submodules=True)
        pkg.set_member("kernels", kernels)
