"""Cue inputs: base.py (Cue, CueBoard, the CueInput protocol), osc.py, midi.py, keyboard.py."""
