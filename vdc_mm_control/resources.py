"""Locate the package's installed data files (URDF, configs) in every way it can be installed."""

from pathlib import Path
import sys

PACKAGE = 'vdc_mm_control'


def share_dir() -> Path:
    """
    Return the package's share directory.

    Order: the ament index (colcon install or apt), ``<sys.prefix>/share/vdc_mm_control`` (a pip
    wheel install), then the source tree this module lives in (editable install, repo checkout).
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # noqa: B902 - not in the ament index: try the other layouts
        pass
    prefix_share = Path(sys.prefix) / 'share' / PACKAGE
    if (prefix_share / 'urdf').is_dir():
        return prefix_share
    return Path(__file__).resolve().parent.parent


def share_file(*parts: str) -> str:
    """Return the path of a data file of the package, given its path parts under share."""
    return str(share_dir().joinpath(*parts))


def default_urdf() -> str:
    """Return the path of the default robot description."""
    return share_file('urdf', 'vdc_mobile_manipulator.urdf')
