"""The live layer: a show performed in real time, under cues, with nothing reaching a bus except through the gate.

  piece.py      one piece as a keyframe source: variation stream -> corpus smoother -> retargeter
  lookahead.py  the producer thread that keeps a few keyframes ready, so no tick waits
  driver.py     keyframes -> planner at the cued tempo; cues that shape motion (replay.py: a log instead)
  runtime.py    the control loop: soft start, run, stop sequence, re-arm, one gate
  phases.py     the Phase enum and its transition table;  settings.py  what the runtime is told
  stops.py      stop requests and their kinds;  supervisor.py  bus, servo and log watch -> stops, derate
  cuedesk.py    the cues of each tick, logged;  signals.py  SIGINT/SIGTERM/SIGHUP -> a safe stop
  motion.py     ramps and the brake;  start.py  the start check;  summary.py  read-back verdict, exit code
  clock.py      absolute-deadline pacing, lateness statistics, SCHED_FIFO and gc.freeze
  busworker.py  the thread that owns the bus during a show; takes SafeSetpoints only
  monitor.py    temperature / load / hardware errors -> warn, derate, stop
  cues/         cue inputs (OSC, MIDI, keyboard) posting to the CueBoard (base.py)
  log.py        the JSON-lines show log;  display.py  the operator's live status and summary
  session.py    what perform and replay share: bus, log, inputs, display, preview
"""
