"""Public import path of the shipped models; it lives in srs_drake.plant.models."""

from srs_drake.plant.models import (  # noqa: F401
    ARM,
    ARM_ELBOW_OFFSET,
    PACKAGE_NAME,
    add_model_package,
    model_path,
    models_dir,
)
