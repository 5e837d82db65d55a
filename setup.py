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

from setuptools import find_namespace_packages, find_packages, setup

#: import name -> the repository folder that holds it
CODE = {"robotapp.drivers": "drivers", "robotapp.behaviors": "behaviors"}
DATA = {"robotapp.configs": "config", "robotapp.models": "models"}
#: what of the data folders ships (models/ keeps its training checkpoint out of the wheel)
CONFIG_FILES = ["*.toml", "*.service", "*.rules"]
MODEL_FILES = ["detector.onnx", "README.md"]

packages = find_packages(include=["robotapp", "robotapp.*"])
for name, folder in CODE.items():
    packages += [name, *(f"{name}.{sub}" for sub in find_packages(folder))]
config_packages = ["robotapp.configs"]
config_packages += [f"robotapp.configs.{sub}" for sub in find_namespace_packages("config")]
packages += [*config_packages, "robotapp.models"]
package_data = {name: CONFIG_FILES for name in config_packages}
package_data["robotapp.models"] = MODEL_FILES

setup(packages=packages, package_dir={**CODE, **DATA}, package_data=package_data)
