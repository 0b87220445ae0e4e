"""Package discovery: every granhydro*/dsmc* package, plus cases/ shipped as granhydro.cases.

All other metadata is in pyproject.toml.
"""
from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["granhydro", "granhydro.*", "dsmc", "dsmc.*"]) + ["granhydro.cases"],
    package_dir={"granhydro.cases": "cases"},
)
