"""Emulated servo buses on pseudo-terminals: the core (pty.py) and one codec per protocol."""
