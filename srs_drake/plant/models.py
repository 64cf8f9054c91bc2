"""Where the shipped SDF models live, and how a Drake Parser finds them offline.

The models folder (models/ in a checkout, srs_drake/model_data/ inside an installed wheel)
holds a package.xml for the ROS-style package `srs_drake`, so `package://srs_drake/...`
resolves without a network; nothing refers to Drake's remote `drake_models` package.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_NAME = "srs_drake"
ARM = "srs_arm.sdf"
ARM_ELBOW_OFFSET = "srs_arm_elbow_offset.sdf"


def models_dir() -> Path:
    """The folder holding the SDF models and their package.xml."""
    package = Path(__file__).resolve().parent.parent  # srs_drake/
    candidates = (package / "model_data", package.parent / "models")
    for candidate in candidates:
        if (candidate / "package.xml").is_file():
            return candidate
    raise FileNotFoundError(
        f"srs-drake's models folder is missing (looked in {candidates[0]} and "
        f"{candidates[1]}); reinstall the package"
    )


def model_path(name: str = ARM) -> Path:
    """Absolute path of a shipped model file, e.g. model_path('srs_arm.sdf')."""
    path = models_dir() / name
    if not path.is_file():
        available = sorted(p.name for p in models_dir().glob("*.sdf"))
        raise FileNotFoundError(f"no model named {name!r}; available: {available}")
    return path


def add_model_package(parser) -> None:
    """Registers package://srs_drake with a pydrake Parser (idempotent)."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))
