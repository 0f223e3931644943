"""The versions an output was made with: this package and the libraries its results hang on.

Every output records them (a run's summary and log header, a study's CSV and JSON, a policy
file), so a figure can be traced to the code and the physics that made it.
"""

from __future__ import annotations

from functools import cache
from importlib import metadata

# distribution names of the package and the libraries whose behaviour shapes a result
DISTRIBUTIONS = {
    "skills": "skills",
    "mujoco": "mujoco",
    "py_trees": "py_trees",
    "numpy": "numpy",
    "opencv": "opencv-python-headless",
}


@cache
def versions() -> dict[str, str]:
    """Return {name: version} of the package, mujoco, py_trees, numpy and opencv."""
    found = {}
    for name, distribution in DISTRIBUTIONS.items():
        try:
            found[name] = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def versions_line() -> str:
    """Return the versions as one line: ``skills 0.2.0, mujoco 4.1.0, ...``."""
    return ", ".join(f"{name} {version}" for name, version in versions().items())
