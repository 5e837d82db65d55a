"""Packaging beyond pyproject.toml: which folders of the repository become which packages.

The repository keeps its top-level folders (drivers/, behaviors/, config/, models/), but
installed everything lives under the one import name ``robotapp`` (no generic top-level
``drivers`` or ``behaviors`` in site-packages):

    drivers/    -> robotapp.drivers      behaviors/ -> robotapp.behaviors
    config/     -> robotapp/configs/     models/    -> robotapp/models/   (package data)

The package data is what a deployment needs: the shipped detector and its card, the
configurations, tracking parameters and scenarios, the systemd unit and the udev rules
(``robotapp.resources`` finds them). pyproject.toml holds everything else.
"""

from setuptools import find_packages, setup

#: import name -> the repository folder that holds it
CODE = {"robotapp.drivers": "drivers", "robotapp.behaviors": "behaviors"}
DATA = {"robotapp.configs": "config", "robotapp.models": "models"}
PACKAGE_DATA = {
    "robotapp.configs": [
        "*.toml",
        "robotapp.service",
        "params/*.toml",
        "scenarios/*.toml",
        "scenarios/*/*.toml",
        "udev/*.rules",
    ],
    "robotapp.models": ["detector.onnx", "README.md"],
}

packages = find_packages(include=["robotapp", "robotapp.*"])
for name, folder in CODE.items():
    packages += [name, *(f"{name}.{sub}" for sub in find_packages(folder))]
packages += list(DATA)

setup(packages=packages, package_dir={**CODE, **DATA}, package_data=PACKAGE_DATA)
