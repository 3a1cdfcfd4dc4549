"""One piece of a show as a keyframe source: variation stream -> corpus smoother -> retargeter.

Built before the show starts, so every problem with a piece (file, keyframes, mapping to the figure, corpus)
is a one-line error at load time, never at show time. The piece's keyframes are retargeted once up front
(continuity along the piece); a bridged transition's inserted corpus postures are retargeted as they come.
"""

from __future__ import annotations

import numpy as np

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.lyapunov import faithful_for
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.chaos.stream import VariationStream
from chaoperform.chaos.systems.base import get_system
from chaoperform.errors import InputError
from chaoperform.figure.retarget import Retargeter
from chaoperform.live.cues.base import Cue
from chaoperform.live.lookahead import Keyframe
from chaoperform.motion.io import load_motion
from chaoperform.motion.keyframes import select_keyframes
from chaoperform.show import PieceSpec, VariationSpec


class PieceSource:
    """The live variation of one piece on one figure (a KeyframeSource for the look-ahead)."""

    def __init__(self, spec: PieceSpec, variation: VariationSpec, figure) -> None:
        self.name = spec.name
        self.spec = spec
        where = f"pieces.{spec.name}"
        self.motion = load_motion(spec.source)
        self.frames = select_keyframes(self.motion, spec.keyframes, source=f"{where}.keyframes")
        if len(self.frames) < 2:
            raise InputError(spec.source, f"{where}.keyframes", "a variation needs at least 2 keyframes")
        self.keys = self.motion.select(self.frames)
        self.retargeter = Retargeter(figure, self.motion.skeleton, source=str(spec.source))
        self.angles = np.asarray(self.retargeter.retarget_motion(self.keys), dtype=float)
        system = get_system(variation.system)
        sampling = Sampling(system, variation.params, variation.step, variation.transient, variation.skip)
        self.partition = AttractorPartition(len(self.frames), sampling)
        # a show takes the nearest achievable K (the show log's header records the perturbation used)
        self.perturbation = (faithful_for(self.partition, variation.faithful_for, tolerance=None).perturbation
                             if variation.faithful_for is not None else variation.perturbation)
        self.systems = variation.systems
        self.own_system = system.name
        self.params = variation.params
        self.stream = VariationStream(self.partition, self.perturbation)
        self.smoother = self._smoother(variation.seed) if spec.smoothing != "none" else None
        self.prev: int | None = None

    @property
    def keyframe_period_s(self) -> float:
        return float(np.median(np.diff(self.frames))) * self.motion.frame_time

    def _smoother(self, seed: int):
        from chaoperform.corpus.discretise import Cluster
        from chaoperform.corpus.discretise.cluster import DEFAULT_THRESHOLD_DEG
        from chaoperform.corpus.options import open_model
        from chaoperform.corpus.smoother import Options, Smoother
        from chaoperform.corpus.sources import Genre

        genres = [Genre(self.name, [str(p) for p in self.spec.corpus])]
        model, _ = open_model(genres, self.motion, Cluster(DEFAULT_THRESHOLD_DEG, None), self.keyframe_period_s)
        return Smoother(model, self.motion, self.frames, Options(method=self.spec.smoothing, seed=seed),
                        period_s=self.keyframe_period_s)

    # --- KeyframeSource ----------------------------------------------------------------------------
    def produce(self) -> list[Keyframe]:
        index = int(next(self.stream))
        out: list[Keyframe] = []
        if self.prev is not None and self.smoother is not None and index != self.prev:
            transition = self.smoother.transition(self.prev, index)
            if transition.postures:
                self.retargeter.reset(self.angles[self.prev])    # continuity from where the figure is
            for posture in transition.postures:
                out.append(Keyframe(self.retargeter.retarget(posture.rotations), self.name, None,
                                    None, True, {"file": posture.file, "frame": posture.frame,
                                                 "method": posture.method}))
            if transition.fallback == "hold":
                out.append(Keyframe(self.angles[self.prev], self.name, self.prev, None, False,
                                    {"fallback": "hold", "reason": transition.unresolved}))
        out.append(Keyframe(self.angles[index], self.name, index, index))
        self.prev = index
        return out

    def apply(self, cue: Cue) -> None:
        if cue.name == "perturb":
            self.stream.perturb(float(cue.value))
        elif cue.name == "original":
            self.stream.return_to_original()
        elif cue.name == "system":
            name = str(cue.value)       # a declared system, resolved at load: no import here
            if name not in self.systems:
                raise InputError("cue", "system", f"{name!r} is not among the show's systems")
            self.stream.set_system(self.systems[name], self.params if name == self.own_system else None)
        else:
            raise InputError("cue", cue.name, "not a stream cue")

    def enter(self, previous: Keyframe | None) -> None:
        self.prev = None

def load_pieces(show, figure) -> dict[str, PieceSource]:
    """Every piece of the show, built (and so validated) before anything moves."""
    return {name: PieceSource(spec, show.variation, figure) for name, spec in show.pieces.items()}
