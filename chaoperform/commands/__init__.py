"""CLI subcommands, loaded lazily: ``chaoperform COMMAND`` imports only that command's module.

A command is a module here defining ``configure(parser)`` and ``run(args) -> int``; its docstring is
the command's ``--help`` description. ``COMMANDS`` maps each command name to its module and its
one-line help (what ``chaoperform --help`` lists without importing anything). To add a command, write
``chaoperform/commands/my_command.py`` and add one line::

    "my-command": ("my_command", "what it does, in one line"),
"""

COMMANDS: dict[str, tuple[str, str]] = {
    "analyze": ("analyze", "resemblance metrics of a variation record beside random and block-shuffle baselines"),
    "calibrate": ("calibrate", "measure a figure's servo zero offsets, directions and ranges (torque off, pose by hand)"),
    "check": ("check", "report joint-limit and self-collision violations of a piece on a figure, before and after "
                       "the gate"),
    "edit": ("edit", "list, approve, discard or replace the corpus postures inserted by smooth"),
    "emulate": ("emulate", "serve an emulated servo bus on a pty (prints its path) until stopped"),
    "perform": ("perform", "perform a show live on a servo figure (simulated by default), with OSC/MIDI/keyboard cues"),
    "plot-attractor": ("plot_attractor", "draw the trajectory, generators, 3-D Voronoi labelling and a variation's "
                                         "itinerary to a PNG"),
    "preview": ("preview", "render a piece or variation on a figure to .mp4, .gif or a contact-sheet .png "
                           "(or the viewer)"),
    "replay": ("replay", "play a show log back on any back end (through the safety gate again)"),
    "scan": ("scan", "list the servos answering on a Dynamixel or Feetech bus"),
    "smooth": ("smooth", "bridge a variation's abrupt transitions with corpus postures (record + optional BVH)"),
    "vary": ("vary", "make a chaotic variation of a piece: record (JSON) and optionally a playable BVH"),
}

__all__ = ["COMMANDS"]
