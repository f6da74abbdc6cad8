"""highrate: where the roller sits on a vibrating beam, from one accelerometer, in real time."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("highrate")
except PackageNotFoundError:  # running from a checkout that was not installed
    __version__ = "0.0.0+local"

__all__ = ["__version__"]
