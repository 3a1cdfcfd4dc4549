"""Corpus-based smoothing (Bradley & Stuart 1998, section 3): a posture graph of a genre's motion
capture, legality of transitions, whole-body and joint-wise bridges, records the choreographer edits.

Live use: ``open_model(genres, source, discretiser, period)`` (cached) then
``Smoother(model, source, keyframe_frames, Options(...)).bridge(prev, next) -> list[BridgePosture]``.
"""
