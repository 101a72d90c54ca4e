"""Errors the user can fix. The command line prints them as one line with exit status 2."""

from __future__ import annotations


class UserError(Exception):
    """A problem with the user's input (bad option, missing file): one line, exit status 2."""
