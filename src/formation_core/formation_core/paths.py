"""Where installed things are, found through the ament index (no rclpy)."""

import os


def executable(package, name):
    """Path of an installed node executable: the file ``ros2 run <package> <name>`` runs.

    Parameters
    ----------
    package : str
        ROS package name.
    name : str
        Executable name under ``lib/<package>``.

    Raises
    ------
    FileNotFoundError
        When the package is not in the ament index or the file is not executable.
    """
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise FileNotFoundError(f'package {package} is not installed: run make setup') from None
    path = os.path.join(prefix, 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an installed executable: run make setup')
    return path


def share_directory(package):
    """The ``share/<package>`` directory of an installed package.

    Parameters
    ----------
    package : str
        ROS package name.
    """
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        return get_package_share_directory(package)
    except PackageNotFoundError:
        raise FileNotFoundError(f'package {package} is not installed: run make setup') from None
