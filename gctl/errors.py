"""The one error base of gctl, analysis and sim_backend.

``GctlError`` is raised on purpose by project code. Its subclass ``UserError`` is a problem
outside the code that the user can fix (their input, a file, a config, a plan, or a rig that
is unreachable or misbehaves): the CLI catches it in one place (gctl.cli.main) and prints one
line, exit code 2, no traceback. Anything else that escapes is a bug and may trace.

Leaf module: imports nothing from the project, so every layer may use it.
"""

from __future__ import annotations


class GctlError(Exception):
    """Base of every error the project raises on purpose."""


class UserError(GctlError):
    """A problem the user can fix (bad input, file, config, plan or rig): one line, exit 2."""


class RigError(UserError):
    """The rig did not answer, answered wrongly, refused, or faulted (the message says which)."""


class FitError(UserError):
    """Data that cannot be fitted (an ellipse, a Delta nu_0 scan); the message says where."""
