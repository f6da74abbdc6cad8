"""Text from files and users, made safe to print on one line of a terminal."""

from __future__ import annotations


def printable(text: str) -> str:
    """``text`` with its control characters escaped (``\\n``, ``\\x1b``): a crafted name or
    cell cannot start a line of its own or send an escape sequence to the terminal."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in text)
