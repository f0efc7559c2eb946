"""Maps the top-level folders into the single `fleetsight` import package.

services/ is the package root (fleetsight.common, fleetsight.gateway, ...) and proto/ is
fleetsight.proto, so nothing generic such as `proto` or `services` lands in site-packages.
Everything else about the distribution lives in pyproject.toml.
"""

from setuptools import find_namespace_packages, setup

PACKAGE_ROOTS = {"fleetsight": "services", "fleetsight.proto": "proto"}


def _packages() -> list[str]:
    found = []
    for package, folder in PACKAGE_ROOTS.items():
        found.append(package)
        found += [
            f"{package}.{sub}"
            for sub in find_namespace_packages(folder, exclude=["*__pycache__*"])
            if not sub.startswith("schema")
        ]
    return found


setup(packages=_packages(), package_dir=PACKAGE_ROOTS)
