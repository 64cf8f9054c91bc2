"""srs-drake: whole-arm collision avoidance for 7-DoF S-R-S arms with a repulsive reaction
vector generator (Luo, Ko, Chung, Chatila), built on Drake."""

__version__ = "0.1.0"

__all__ = ["build_diagram", "load_scenario", "run_scenario"]


def __getattr__(name):
    # Lazy, so that `import srs_drake.core.kinematics` does not load the systems framework.
    if name == "load_scenario":
        from srs_drake.assembly.scenario import load_scenario

        return load_scenario
    if name == "build_diagram":
        from srs_drake.assembly.diagram import build_diagram

        return build_diagram
    if name == "run_scenario":
        from srs_drake.assembly.simulate import run_scenario

        return run_scenario
    raise AttributeError(f"module 'srs_drake' has no attribute {name!r}")
