"""cartesio: Cartesian control of redundant, multi-legged, floating-base robots.

The package is layered bottom-up (see docs/architecture.md): ``robot`` (Pinocchio model),
``stack`` (YAML problem description), ``tasks`` and ``solver`` (hierarchical QP),
``controllers`` (CartesianInterface implementations), ``backends``, ``runtime`` and the CLI.
"""

from cartesio_cli.errors import CartesioError

__all__ = ["CartesioError"]
__version__ = "0.1.0"
