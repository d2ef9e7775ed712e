"""Exceptions raised by blade_cam.

Every error a user can cause derives from :class:`BladeCamError`; the CLI turns each into a
one-line message and exit code 2.
"""

from __future__ import annotations


class BladeCamError(Exception):
    """Base class of every error blade_cam raises on purpose."""


class BladeCamInputError(BladeCamError, ValueError):
    """Bad input: the message names the file or parameter and what was expected."""


class RegistrationError(BladeCamError, RuntimeError):
    """A fit (alignment, ICP, reconstruction) failed or cannot be trusted."""


class ToolpathGougeError(BladeCamError, RuntimeError):
    """A cutting move would remove material below the target surface."""


class MachineLimitError(BladeCamError, ValueError):
    """A move is outside the machine's travel, rotary or feed limits."""


class ToolpathFormatError(BladeCamError, ValueError):
    """A toolpath file (CLDATA, G-code) has a malformed or unusable line."""


class BladeCamInternalError(BladeCamError, RuntimeError):
    """A value blade_cam computed is invalid (e.g. NaN in a report): a bug.

    Such a value is refused rather than written to a file or a program.
    """
