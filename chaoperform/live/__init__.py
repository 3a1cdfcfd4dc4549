"""The live layer: a show performed in real time, under cues, with nothing reaching a bus except through the gate.

  piece.py      one piece as a keyframe source: variation stream -> corpus smoother -> retargeter
  lookahead.py  the producer thread that keeps a few keyframes ready, so no tick waits
  driver.py     keyframes -> planner at the cued tempo; cues that shape motion (replay.py: a log instead)
  runtime.py    the control loop and its latched phases: soft start, run, stop sequence, re-arm
  clock.py      absolute-deadline pacing, lateness statistics, SCHED_FIFO and gc.freeze
  busworker.py  the thread that owns the bus during a show; takes SafeSetpoints only
  monitor.py    temperature / load / hardware errors -> warn, derate, stop
  cues/         cue inputs (OSC, MIDI, keyboard) posting to the CueBoard (base.py)
  log.py        the JSON-lines show log;  display.py  the operator's live status and summary
  session.py    what perform and replay share: bus, log, inputs, display, preview
"""
